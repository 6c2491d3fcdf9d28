//! Process-level tests: real deployments started with `strata up`, one at a time.

#![allow(
    clippy::disallowed_macros,
    reason = "a failing test prints what it saw (seeds to rerun, logs) on stderr"
)]

mod architecture;
mod calibrate;
mod chaos;
mod cli;
mod crowd;
mod harness;
mod hopper;
mod localization;
mod navigation;
mod plan;
mod record;
mod remote;
mod robot;
mod ros2;
mod supervision;
mod view;
