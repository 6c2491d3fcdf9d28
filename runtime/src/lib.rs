//! The library every Strata process links: node and typed topics over iceoryx2, the work loop,
//! the deployment clock, configuration and manifests, health, signals and telemetry.
//!
//! Layering: `interfaces` ← `core` ← `runtime` ← `services/*`. Only [`clock`] reads the OS clock.

#![warn(missing_docs)]

pub mod clock;
/// Configuration files (re-exported from `strata-core`, where the algorithms' readers use it).
pub use strata_core::config;
pub mod context;
pub mod exec;
pub mod fault;
pub mod iox;
pub mod manifest;
pub mod node;
pub mod realtime;
pub mod signals;
pub mod state;
pub mod telemetry;
pub mod temp;
pub mod thread;

pub use clock::Clock;
pub use context::ProcessContext;
pub use exec::{Executor, Flow, InputId, LoopExit, Wake};
pub use manifest::Manifest;
pub use node::{Node, Publisher, Subscriber};

#[cfg(test)]
mod tests;
