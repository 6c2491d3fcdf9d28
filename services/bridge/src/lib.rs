//! `strata-bridge`: a robot's topics on Zenoh, for remote viewers and tools.
//!
//! The bridge is a supervised process like every tier. It reads the local iceoryx2 topics its
//! configuration names, encodes each sample once (the wire format of `docs/wire.md`), and puts
//! it on Zenoh under `strata/<robot_id>/<topic>`. It never slows the robot: the iceoryx2 side
//! only copies samples out into a bounded drop-oldest queue; a separate thread does the Zenoh
//! puts, all with congestion control `Drop`.
//!
//! The wire format, the remote commands and the Zenoh session's settings are `strata-wire`'s,
//! shared with the viewer and the tools.
//!
//! - [`queue`]: the bounded drop-oldest queue between the two sides;
//! - [`origin`]: where a command came from (its session, the users that could have sent it);
//! - [`limit`]: per-topic rate limits and the per-robot byte budget (large streams drop first);
//! - [`ros2`]: the ROS 2 topics (rmw_zenoh's dialect), slots like the others;
//! - [`service`]: the process.
//!
//! Everything but [`service`] and [`ros2`]'s slots is pure.

#![warn(missing_docs)]

pub mod limit;
pub mod origin;
pub mod queue;
pub mod ros2;
pub mod service;
