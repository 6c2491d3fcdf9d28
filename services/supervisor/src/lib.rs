//! The Strata supervisor (`strata up`), in layers:
//! - [`policy`]: pure — events in (spawned, beat, exited), commands out (spawn, kill,
//!   escalate), time as an argument; restart types, the [`budget`], startup and heartbeat
//!   deadlines, restart groups with OTP's strategies, stop order;
//! - [`process`]: starting a child (`strata service <name>`), signals, reaping, its output;
//! - [`deployment`]: the loop on iceoryx2 that feeds the policy heartbeats and exits, carries
//!   its commands out, publishes `health`, tells systemd ([`notify`]) and runs the deployment's
//!   duties, which it knows only as [`duty::Duty`]s;
//! - [`replan`]: the replanning rules (docs/replanning.md), pure, with their settings from the
//!   manifest's `[supervisor] replan`;
//! - [`navsup`]: the navigation duty (the replanning rules on what the tiers publish);
//! - [`record`]: the mission's ground-truth record for the summary and plot, apart from the
//!   decisions;
//! - [`hopper`]: the hopper's record (apexes against targets, loop latency, missed deadlines),
//!   a duty too.
//!
//! No tier depends on this crate, and it depends on no tier.

pub mod budget;
pub mod deployment;
pub mod duty;
pub mod hopper;
pub mod navsup;
pub mod notify;
pub mod policy;
pub mod pose_error;
pub mod process;
pub mod record;
pub mod replan;

pub use deployment::{run, Outcome, RunOptions};
pub use duty::{Duty, Progress};
