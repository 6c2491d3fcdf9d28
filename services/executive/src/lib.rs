//! `strata-executive`: the executive tier.
//!
//! - [`mission`]: the goal queue and each goal's life — planning, execution, recovery when the
//!   supervisor asks for it, and the outcome (succeeded, aborted with a reason, cancelled);
//! - [`replan`]: the rules of docs/replanning.md — debounced blockage, no progress, deviation,
//!   minimum interval between replans, replanning budget, bounded recovery, goal timeout — as
//!   one pure state machine. The supervisor runs it; the executive owns goals and outcomes;
//! - [`journal`]: the mission kept on disk, so that it outlives the executive and the
//!   supervisor;
//! - [`service`]: the executive process.

#![warn(missing_docs)]

pub mod journal;
pub mod mission;
pub mod replan;
pub mod service;
