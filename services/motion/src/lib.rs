//! `strata-motion`: the motion-control tier.
//!
//! Pure algorithm modules — [`kinematics`], [`odometry`], [`pid`], [`umbmark`] — take their
//! inputs and time step as arguments; [`optiodom`] reads recorded calibration runs.

#![warn(missing_docs)]

pub mod control;
pub mod kinematics;
pub mod odometry;
pub mod optiodom;
pub mod pid;
pub mod safety;
#[cfg(feature = "service")]
pub mod service;
pub mod square;
pub mod umbmark;

#[cfg(feature = "service")]
pub use service::{check_config, run};
