//! The operator's side of Strata: `strata view`.
//!
//! It joins a Zenoh network, lists every robot whose bridge it hears (`strata/<robot_id>/...`,
//! `docs/wire.md`), and serves them twice: over the Foxglove WebSocket protocol (the official
//! `foxglove` crate; Foxglove's own schemas, JSON-encoded) and as a web page that speaks the
//! same protocol. What a client publishes (a goal, a cancel, an e-stop) goes to the robot's
//! bridge as a command, which the bridge validates before any tier sees it.
//!
//! - `strata_wire::scene`: Strata messages as Foxglove schemas (pure; the recorder uses it too);
//! - [`fleet`]: which robots are online, and how fresh their data is (pure);
//! - [`input`]: what a client may publish, read as a command (pure);
//! - [`service`]: the wiring (Zenoh, the WebSocket and HTTP servers, the loops).

pub mod fleet;
pub mod input;
pub mod service;
