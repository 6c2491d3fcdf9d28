//! `strata-behaviors`: the behaviors tier. The algorithms are described, with their sources and
//! worked cases, in `docs/local-avoidance.md`, `docs/kinematics.md` and
//! `docs/moving-obstacles.md`.
//!
//! - [`follow`]: pure pursuit and the polar goal-reaching controller;
//! - [`tracker`]: moving obstacles from the laser (clusters of unexplained points, constant-velocity tracks);
//! - [`dwa`]: the dynamic window approach, with Fox et al.'s normalised objective and the cost
//!   form of the classic reference scenario;
//! - [`vfh`], [`potential`], [`bug2`]: VFH+, the potential field and Bug2 among polygons, with
//!   their worked cases;
//! - [`local`]: those three as local methods on the laser — each a heading to drive;
//! - [`route`]: progress along a path and the point ahead.
//! - [`lanes`]: where people have walked lately, and holding short of a busy lane across the
//!   route;
//! - [`chained`]: Qu, Wang & Plaisted's moving-obstacle method for the car-like robot: chained
//!   form, the polynomial family, time and geometric criteria, the choice of a6, steering;
//! - [`navigator`]: one control cycle of the active behavior — path following with the
//!   configured local method, the final approach, the recovery manoeuvres, progress and blockage;
//! - [`service`]: the behaviors process.
//!
//! Everything but [`service::run`] is pure: poses, obstacles and limits in, velocity commands out.

#![warn(missing_docs)]

pub mod bug2;
pub mod chained;
pub mod dwa;
pub mod follow;
mod geom;
pub mod lanes;
pub mod local;
pub mod navigator;
pub mod potential;
pub mod route;
#[cfg(feature = "service")]
pub mod service;
pub mod spin;
pub mod tracker;
pub mod vfh;
