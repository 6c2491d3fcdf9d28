//! `strata-behaviors`: the behaviors tier (so far: its algorithms).
//!
//! - [`follow`]: pure pursuit (algorithms.md §2.2) and the polar goal-reaching controller (§2.3);
//! - [`tracker`]: moving obstacles from the laser (clusters of unexplained points, constant-velocity tracks);
//! - [`dwa`]: the dynamic window approach (§4.1), with the seed's normalised objective and the
//!   cost form of the classic reference scenario.
//!
//! Everything here is pure: poses, obstacles and limits in, velocity commands out.

#![warn(missing_docs)]

pub mod bug2;
pub mod dwa;
pub mod follow;
pub mod potential;
pub mod tracker;
pub mod vfh;
