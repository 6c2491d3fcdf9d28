//! `strata`: the front door. Supervisor (`strata up`), manifest checks, inspection of running
//! deployments, benchmarks — and every service as a subcommand (`strata service <name>`), so
//! that one binary is all a robot computer needs.

mod bench_args;
mod bench_bridge;
mod bench_crowd;
mod bench_dwa;
mod bench_hopper;
mod bench_ipc;
mod bench_isolation;
mod bench_localization;
mod bench_missions;
mod bench_motion;
mod bench_paths;
mod bench_record;
mod bench_updown;
mod calibrate;
mod calibrate_sim;
mod camera;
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
mod temp;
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
    Replay(record::cli::ReplayArgs),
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
    Record(record::cli::RecordArgs),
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
        command: BenchCommand,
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

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Cross-process ping-pong latency: Strata topics, raw iceoryx2, Zenoh over TCP, a Unix socket.
    Ipc(bench_ipc::Options),
    /// The dynamic window approach on the classic reference scenario: compute per cycle, time
    /// to the goal, path length, closest approach.
    Dwa(bench_dwa::Options),
    /// Grid search per query and map: the jump point search and our A* against the
    /// `pathfinding` crate's A*, same grids and rules.
    Planner(plan::BenchOptions),
    /// The planner process's planning step on a world, per planner (A*, NF1, Theta*, Voronoi,
    /// the visibility graph): compute per query (p50 / p99), paths found, mean length and
    /// clearance.
    Paths(bench_paths::Options),
    /// The motion-control loop's period across processes (p50 / p99 / max, overruns).
    Motion(bench_motion::Options),
    /// What recording costs and writes: the motion loop's period with the recorder off and on
    /// (per compression), the recorder's CPU, MB/s, MB per minute, drops.
    Record(bench_record::Options),
    /// The Zenoh leg of the remote side: N synthetic robots (the bridge's default topic set,
    /// encoded and put as the bridge does) into one viewer: latency p50 / p99 of pose and scan,
    /// delivered and dropped samples, bytes per second per robot, CPU.
    Bridge(bench_bridge::Options),
    /// Whether the robot's loops notice the remote side: the motion period and the behaviors
    /// cycle with no bridge, with a viewer, with the viewer SIGSTOPped and with its link cut
    /// (network namespaces: needs root), and how soon the viewer is live after the link is back.
    Isolation(bench_isolation::Options),
    /// Start a deployment until every process is ready and stop it, N times: time to ready,
    /// to stop and per cycle (p50 / p99 / max), and processes and shared memory left behind.
    Updown(bench_updown::Options),
    /// The hopper's 1 kHz loop across processes (with and without real-time scheduling)
    /// against the same controller in one process: loop latency, missed deadlines, apex error.
    Hopper(bench_hopper::Options),
    /// Navigation among walkers over seeded halls and corridors, with the real processes:
    /// success, collisions (robot moving / standing), closest approach, time and path
    /// efficiency against the same route alone, replans.
    Crowd(bench_crowd::Options),
    /// Whole missions with the localizer in the loop on paired seeds, against the simulator's
    /// oracle pose: success, collisions, position and heading errors against the ground truth;
    /// the filter's CPU per update at fixed particle counts.
    Localization(bench_localization::Options),
    /// One manifest's mission over a seeded set of runs (plain, or under `strata chaos`):
    /// success, and collisions with the robot moving and standing, with each contact.
    Missions(bench_missions::Options),
    /// The echo side of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(bench_ipc::Options),
}

/// Whether process `pid` exists (a zombie counts until it is reaped).
pub(crate) fn pid_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    pid != 0 && unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
}

/// Sends `signal` to process `pid`.
pub(crate) fn signal_pid(pid: u32, signal: libc::c_int) {
    if pid != 0 {
        // SAFETY: plain syscall; a process that is gone gives ESRCH, ignored.
        unsafe {
            libc::kill(pid as libc::pid_t, signal);
        }
    }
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
        Command::Check { manifest } => {
            let m = strata_runtime::Manifest::load(&manifest)?;
            services::check_manifest(&m)?;
            println!(
                "{}: ok — deployment `{}`, {} processes in start order: {}",
                manifest.display(),
                m.name,
                m.processes.len(),
                m.processes
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Status(args) => inspect::status::run(args),
        Command::Record(args) => record::cli::record(args),
        Command::Replay(args) => record::cli::replay(args),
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
            match command {
                BenchCommand::Ipc(options) => bench_ipc::run(&options)?,
                BenchCommand::IpcPeer(options) => bench_ipc::peer(&options)?,
                BenchCommand::Motion(options) => bench_motion::run(&options)?,
                BenchCommand::Record(options) => bench_record::run(&options)?,
                BenchCommand::Bridge(options) => bench_bridge::run(&options)?,
                BenchCommand::Isolation(options) => bench_isolation::run(&options)?,
                BenchCommand::Updown(options) => bench_updown::run(&options)?,
                BenchCommand::Hopper(options) => bench_hopper::run(&options)?,
                BenchCommand::Planner(options) => plan::bench(&options)?,
                BenchCommand::Paths(options) => bench_paths::run(&options)?,
                BenchCommand::Dwa(options) => bench_dwa::run(&options)?,
                BenchCommand::Crowd(options) => bench_crowd::run(&options)?,
                BenchCommand::Localization(options) => bench_localization::run(&options)?,
                BenchCommand::Missions(options) => bench_missions::run(&options)?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Services => {
            for s in services::SERVICES {
                println!("{:<10} {}", s.name, s.summary);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Service { name } => {
            let entry =
                services::find(&name).ok_or_else(|| anyhow::anyhow!("unknown service `{name}`"))?;
            strata_runtime::signals::install()?;
            let ctx = strata_runtime::ProcessContext::from_env()?;
            let span = tracing::info_span!("service", name = %ctx.process.name);
            let _guard = span.enter();
            (entry.run)(ctx)?;
            tracing::info!("stopped");
            Ok(ExitCode::SUCCESS)
        }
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
