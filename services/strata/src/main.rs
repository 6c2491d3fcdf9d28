//! `strata`: the front door. Supervisor (`strata up`), manifest checks, inspection of running
//! deployments, benchmarks — and every service as a subcommand (`strata service <name>`), so
//! that one binary is all a robot computer needs.

#![allow(
    clippy::disallowed_macros,
    reason = "the command line is what prints: reports, tables and JSON on stdout, errors on stderr"
)]

mod bench;
mod calibrate;
mod calibrate_sim;
mod chaos;
mod child;
mod crowd;
mod inspect;
mod localize;
mod mapgen;
mod mission_run;
mod plan;
mod plot;
mod progress;
mod record;
mod reference;
mod services;
mod up;
mod view;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Strata: a robotics runtime for mobile robots.
#[derive(Debug, Parser)]
#[command(name = "strata", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Start a deployment from its manifest and supervise it until Ctrl-C / SIGTERM.
    Up(up::Args),
    /// Run a deployment's mission while injecting seeded faults (kill, stop, crash, slow,
    /// sensor, corrupt, supervisor); report every invariant. Exit status 0 only if all held.
    Chaos(chaos::Options),
    /// Watch robots from this machine: a web page and a Foxglove WebSocket server showing every
    /// robot on the Zenoh network, with goals, cancel and e-stop where a robot takes commands.
    View(view::Args),
    /// Replay a recording into a fresh deployment of a manifest, in place of the processes it
    /// replaces (`--replace sim`: the recorded scans and poses, the planner and behaviors live;
    /// none: every process but bridges and recorders). Timed by deployment time.
    Replay(record::ReplayArgs),
    /// Validate a manifest and everything it references.
    Check {
        /// The deployment manifest.
        manifest: PathBuf,
    },
    /// Show the processes of a running deployment.
    Status(inspect::status::Args),
    /// Record a running deployment's topics into an MCAP file until Ctrl-C or `--duration`
    /// (`strata record info FILE`: what a recording holds; `--recover FILE`: rewrite a cut-off
    /// recording whole). For recording from the start, add a `[record]` table to the manifest.
    Record(record::RecordArgs),
    /// Inspect the topics of a running deployment.
    Topic {
        #[command(subcommand)]
        command: inspect::topic::Command,
    },
    /// Engage the emergency stop of a running deployment (latched in motion control), or
    /// release it.
    Estop(inspect::command::EstopArgs),
    /// Give a running hopper deployment's controller a new apex height (it leaves its profile).
    Hop(inspect::command::HopArgs),
    /// Queue a navigation goal with a running deployment's executive.
    Goal(inspect::command::GoalArgs),
    /// Cancel the current goal and the queue, or one goal by id.
    Cancel(inspect::command::CancelArgs),
    /// Run every scenario of a Moving AI benchmark with the grid A*; fails on any length that
    /// differs from the published optimum.
    Plan(plan::PlanOptions),
    /// Localize on a recorded log (Carmen or MCAP), offline.
    Localize {
        #[command(subcommand)]
        command: LocalizeCommand,
    },
    /// Maps: generated grid maps for planning benchmarks, and maps built from logs.
    Map {
        #[command(subcommand)]
        command: MapCommand,
    },
    /// Calibrate the robot (UMBmark odometry calibration).
    Calibrate {
        #[command(subcommand)]
        command: CalibrateCommand,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        command: bench::Command,
    },
    /// List the services this binary runs.
    Services,
    /// Run one service (started by `strata up`; reads its context from the environment).
    #[command(hide = true)]
    Service {
        /// The service.
        name: String,
    },
}

#[derive(Debug, Subcommand)]
enum CalibrateCommand {
    /// UMBmark (Borenstein & Feng): wheelbase and wheel-diameter corrections from a
    /// bidirectional square test.
    Umbmark(calibrate::UmbmarkOptions),
}

#[derive(Debug, Subcommand)]
enum MapCommand {
    /// Write a seeded maze, rooms or streets map in the Moving AI format, with a scenario file
    /// whose optimal lengths come from the `pathfinding` crate's Dijkstra.
    Generate(mapgen::Options),
    /// Build a map_server map (PGM + YAML) from a log whose poses are right (a corrected
    /// Carmen log, or a recording with its ground truth): occupancy mapping with known poses.
    FromLog(localize::FromLogOptions),
}

#[derive(Debug, Subcommand)]
enum LocalizeCommand {
    /// Run the localizer over a log, one estimate per scan.
    Run(localize::RunOptions),
    /// Tell a running deployment's localizer where the robot is (its particles start again
    /// around the pose); waits until the localizer takes it or refuses it (with `--remote`,
    /// the robot's bridge must list `initial_pose` in its `commands`).
    SetPose(inspect::command::SetPoseArgs),
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Up(args) => up::command(args),
        Command::View(args) => view::run(args),
        Command::Chaos(options) => Ok(if chaos::run(&options)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }),
        Command::Check { manifest } => services::check_command(&manifest),
        Command::Status(args) => inspect::status::run(args),
        Command::Record(args) => record::record(args),
        Command::Replay(args) => record::replay(args),
        Command::Topic { command } => inspect::topic::run(command),
        Command::Hop(args) => inspect::command::hop_command(args),
        Command::Goal(args) => inspect::command::goal_command(args),
        Command::Cancel(args) => inspect::command::cancel_command(args),
        Command::Estop(args) => inspect::command::estop_command(args),
        Command::Plan(options) => Ok(if plan::plan(&options)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }),
        Command::Map { command } => {
            match command {
                MapCommand::Generate(options) => mapgen::run(&options)?,
                MapCommand::FromLog(options) => localize::from_log(&options)?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Localize { command } => match command {
            LocalizeCommand::Run(options) => {
                localize::run(&options)?;
                Ok(ExitCode::SUCCESS)
            }
            LocalizeCommand::SetPose(args) => inspect::command::set_pose_command(args),
        },
        Command::Calibrate { command } => {
            match command {
                CalibrateCommand::Umbmark(options) => calibrate::umbmark(&options)?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { command } => {
            bench::run(command)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Services => {
            services::list();
            Ok(ExitCode::SUCCESS)
        }
        Command::Service { name } => services::run_service(&name),
    }
}

fn main() -> ExitCode {
    strata_runtime::telemetry::init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
