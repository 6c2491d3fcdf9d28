//! `strata-executive`: the executive tier (so far: the replanning rules).
//!
//! [`replan`] holds the rules of algorithms.md §8 — debounced blockage, no progress, deviation,
//! minimum interval between replans, replanning budget, bounded recovery, goal timeout — as one
//! pure state machine. The supervisor runs it; the executive owns goals and their outcomes.

#![warn(missing_docs)]

pub mod replan;
