//! `strata`: the front door. Supervisor (`strata up`), manifest checks, inspection of running
//! deployments, benchmarks — and every service as a subcommand (`strata service <name>`), so
//! that one binary is all a robot computer needs.

mod bench_dwa;
mod bench_ipc;
mod bench_motion;
mod calibrate;
mod calibrate_sim;
mod child;
mod plan;
mod services;
mod supervisor;
mod tools;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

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
    Up {
        /// The deployment manifest.
        manifest: PathBuf,
        /// Use this iceoryx2 prefix instead of the manifest's (isolates parallel deployments).
        #[arg(long)]
        prefix: Option<String>,
        /// Use this time scale instead of the manifest's.
        #[arg(long)]
        time_scale: Option<f64>,
    },
    /// Validate a manifest and everything it references.
    Check {
        /// The deployment manifest.
        manifest: PathBuf,
    },
    /// Show the processes of a running deployment.
    Status {
        #[command(flatten)]
        target: tools::Target,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Inspect the topics of a running deployment.
    Topic {
        #[command(subcommand)]
        command: TopicCommand,
    },
    /// Engage the emergency stop of a running deployment (latched in motion control), or
    /// release it.
    Estop {
        #[command(flatten)]
        target: tools::Target,
        /// Release instead of engaging.
        #[arg(long)]
        release: bool,
    },
    /// Run every scenario of a Moving AI benchmark with the grid A*; fails on any length that
    /// differs from the published optimum.
    Plan(plan::PlanOptions),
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
enum TopicCommand {
    /// List the deployment's topics.
    List {
        #[command(flatten)]
        target: tools::Target,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Print a topic's messages as JSON lines.
    Echo {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: tools::Target,
        /// Stop after this many messages.
        #[arg(long, short = 'n')]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Measure a topic's rate.
    Hz {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: tools::Target,
        /// Measuring window, seconds.
        #[arg(long, default_value_t = 2.0)]
        window_s: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
enum CalibrateCommand {
    /// UMBmark (Borenstein & Feng): wheelbase and wheel-diameter corrections from a
    /// bidirectional square test.
    Umbmark(calibrate::UmbmarkOptions),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Cross-process ping-pong latency: Strata topics, raw iceoryx2, Zenoh over TCP, a Unix socket.
    Ipc(bench_ipc::Options),
    /// The dynamic window approach on the classic reference scenario: compute per cycle, time
    /// to the goal, path length, closest approach.
    Dwa(bench_dwa::Options),
    /// Grid A* per query: ours against the `pathfinding` crate's, same grid and rules.
    Planner(plan::PlanOptions),
    /// The motion-control loop's period across processes (p50 / p99 / max, overruns).
    Motion(bench_motion::Options),
    /// The echo side of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(bench_ipc::Options),
}

fn seconds(s: f64, what: &str) -> anyhow::Result<Duration> {
    if !(s.is_finite() && s > 0.0) {
        anyhow::bail!("{what} must be a positive number of seconds, got {s}");
    }
    Ok(Duration::from_secs_f64(s))
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Up {
            manifest,
            prefix,
            time_scale,
        } => {
            let outcome = supervisor::up(&supervisor::UpOptions {
                manifest,
                prefix,
                time_scale,
            })?;
            Ok(match outcome {
                supervisor::Outcome::Stopped => ExitCode::SUCCESS,
                supervisor::Outcome::AllExited { success: true } => ExitCode::SUCCESS,
                supervisor::Outcome::AllExited { success: false } => ExitCode::from(1),
                supervisor::Outcome::BudgetExhausted { .. } => ExitCode::from(2),
            })
        }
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
        Command::Status { target, json } => {
            tools::status(&target, json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Topic { command } => {
            strata_runtime::signals::install()?;
            match command {
                TopicCommand::List { target, json } => tools::topic_list(&target, json)?,
                TopicCommand::Echo {
                    topic,
                    target,
                    count,
                    timeout_s,
                } => {
                    let timeout = timeout_s.map(|s| seconds(s, "--timeout-s")).transpose()?;
                    let result = tools::topic_echo(&target, &topic, count, timeout);
                    tools::cleanup_if_unused(&target);
                    result?
                }
                TopicCommand::Hz {
                    topic,
                    target,
                    window_s,
                    json,
                } => {
                    let rate = tools::topic_hz(&target, &topic, seconds(window_s, "--window-s")?);
                    tools::cleanup_if_unused(&target);
                    let rate = rate?;
                    if json {
                        println!("{}", serde_json::to_string(&rate)?);
                    } else {
                        println!(
                            "{topic}: {} messages, {:.2} Hz (wall), {:.2} Hz (deployment time)",
                            rate.messages, rate.wall_hz, rate.deployment_hz
                        );
                    }
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Estop { target, release } => {
            tools::estop(&target, !release)?;
            println!(
                "emergency stop {}",
                if release { "released" } else { "engaged" }
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan(options) => Ok(if plan::plan(&options)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }),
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
                BenchCommand::Planner(options) => plan::bench(&options)?,
                BenchCommand::Dwa(options) => bench_dwa::run(&options)?,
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
