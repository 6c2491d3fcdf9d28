//! Process-level tests: real deployments started with `strata up`, one at a time.

mod cli;
mod harness;
mod supervision;
