//! The types Strata's algorithms share, with no IPC and no process machinery: a planner, a
//! controller or the simulator's physics can be tested and reused with this crate and
//! `strata-interfaces` alone.
//!
//! - [`robot`]: the robot description, a sensor's mount pose, the motion limits;
//! - [`grid`]: the occupancy grid in the map frame, its distance field, the Moving AI `.map`
//!   reader, and the bounds every map must fit;
//! - [`world`]: world files (arenas of circles and polygons, Moving AI and ROS map_server grids,
//!   moving and appearing obstacles) and the queries on them (ray casts, distances, rasters);
//! - [`hopper`]: the one-legged hopper's model and its height controller;
//! - [`polyline`]: the closest point on a segment, the distance to a path;
//! - [`pose_history`]: recent poses by stamp, to place a reading with the pose of its time;
//! - [`stats`]: percentiles for reports and benchmarks;
//! - [`config`]: TOML through serde, and [`FileError`], the one error type for a file that cannot
//!   be read or does not match its format, naming the file, the line and the key.
//!
//! Layering: `interfaces` ← `core` ← `runtime` ← `services/*`. Nothing here reads a clock,
//! spawns, or talks to another process.

#![warn(missing_docs)]

pub mod config;
pub mod grid;
pub mod hopper;
pub mod polyline;
pub mod pose_history;
pub mod robot;
pub mod stats;
pub mod supervision;
pub mod world;

pub use config::FileError;
pub use grid::{DistanceField, OccupancyGrid};
pub use robot::{MotionLimits, MountPose, RobotDescription};
