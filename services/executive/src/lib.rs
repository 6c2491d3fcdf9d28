//! `strata-executive`: the executive tier.
//!
//! - [`mission`]: the goal queue and each goal's life — planning, execution, recovery when the
//!   supervisor asks for it, and the outcome (succeeded, aborted with a reason, cancelled);
//!   (The replanning rules are the supervisor's: `strata_supervisor::replan`. The executive
//!   owns goals and outcomes; the supervisor decides replans, recovery and aborts.)
//! - [`journal`]: the mission kept on disk, so that it outlives the executive and the
//!   supervisor;
//! - [`service`]: the executive process.

#![warn(missing_docs)]

pub mod journal;
pub mod mission;
#[cfg(feature = "service")]
pub mod service;
