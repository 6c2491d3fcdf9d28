//! Process-level tests: real deployments started with `strata up`, one at a time.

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
mod supervision;
mod view;
