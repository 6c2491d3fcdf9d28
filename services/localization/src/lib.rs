//! `strata-localization`: where the robot is, from its own odometry and laser against the
//! static map — RoboX's Localization module. The methods, their sources and the worked numbers
//! the tests check are in `docs/localization.md`.
//!
//! - [`field`]: the likelihood field's exact distance table, once per map;
//! - [`motion`]: the sampled odometry motion model;
//! - [`kld`]: KLD-sampling's bound on the particle count;
//! - [`mcl`]: Monte Carlo localization (`Mcl`): predict, weigh, resample, recover, estimate;
//! - [`search`]: relocalization candidates by correlative scan matching over a pose lattice;
//! - [`localizer`]: the filter between odometry and map: the `map → odom` correction, scans
//!   placed at their stamps, odometry resets, the status;
//! - [`frames`]: `map → odom → base_link`, composed and inverted;
//! - [`carmen`]: Carmen laser logs (Radish's format), read and written;
//! - [`offline`]: the localizer over a recorded log, and odometry errors for tests;
//! - [`mapping`]: occupancy grid mapping with known poses, to map_server's PGM + YAML;
//! - [`lines`]: line features (split-and-merge, total least squares) and the line-based EKF
//!   update;
//! - [`ekf`]: `ekf_lines`, RoboX's line-based extended Kalman filter, on the map's segments;
//! - [`filter`]: the trait both methods implement, which the localizer drives.
//!
//! - [`service`]: the localization process — `odom` and `scan` in, `pose` out.
//!
//! Everything but [`service::run`] is pure: maps, odometry, scans and a seeded generator in,
//! estimates out.

#![warn(missing_docs)]

pub mod carmen;
pub mod ekf;
pub mod field;
pub mod filter;
pub mod frames;
pub mod kld;
pub mod lines;
pub mod localizer;
pub mod mapping;
pub mod mcl;
pub mod motion;
pub mod offline;
pub mod search;
#[cfg(feature = "service")]
pub mod service;

#[cfg(test)]
mod ekf_tests;
#[cfg(test)]
mod mcl_tests;
