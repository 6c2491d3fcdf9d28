//! `strata`: the front door. Supervisor (`strata up`), manifest checks, inspection of running
//! deployments, benchmarks — and every service as a subcommand (`strata service <name>`), so
//! that one binary is all a robot computer needs.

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
mod tools;
mod up;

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
        /// Exit when the mission ends (status 0 only if every goal succeeded without a
        /// collision) or a process declares the job done (the hopper: status 0 only if every
        /// step of its profile settled within 5 hops); prints a summary.
        #[arg(long)]
        exit_when_done: bool,
        /// Print the summary as one JSON object on stdout (logs go to stderr).
        #[arg(long, requires = "exit_when_done")]
        json: bool,
        /// Draw the world, the planned paths and the driven trajectory into this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Use this robot id instead of the manifest's (Zenoh keys strata/<robot_id>/...).
        #[arg(long)]
        robot_id: Option<String>,
        /// The bridge listens on this Zenoh endpoint instead of its config's (repeatable;
        /// `tcp/127.0.0.1:0` picks a free port).
        #[arg(long)]
        zenoh_listen: Vec<String>,
    },
    /// Run a deployment's mission while injecting seeded faults (kill, stop, crash, slow,
    /// sensor, corrupt, supervisor); report every invariant. Exit status 0 only if all held.
    Chaos(chaos::Options),
    /// Watch robots from this machine: a web page and a Foxglove WebSocket server showing every
    /// robot on the Zenoh network, with goals, cancel and e-stop where a robot takes commands.
    View {
        /// Zenoh endpoints to connect to: robots' bridges or a router, such as
        /// `tcp/192.168.1.20:7447` (repeatable; none: multicast scouting on the LAN).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Zenoh endpoints to listen on, for robots that connect to the viewer (repeatable).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// A Zenoh configuration file (JSON5) for authentication, access control or TLS.
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// Where the page is served (port 0: any free port).
        #[arg(long, default_value = "127.0.0.1:8080")]
        http: std::net::SocketAddr,
        /// Where the Foxglove WebSocket server listens (port 0: any free port). It has no
        /// authentication of its own: keep it on loopback, or behind a tunnel.
        #[arg(long, default_value = "127.0.0.1:8765")]
        foxglove: std::net::SocketAddr,
        /// Print the addresses as one JSON object on stdout once both servers listen, then one
        /// JSON object per change of a robot's presence (`{"robot_id", "presence"}`).
        #[arg(long)]
        json: bool,
    },
    /// Replay a recording into a fresh deployment of a manifest, in place of the processes it
    /// replaces (`--replace sim`: the recorded scans and poses, the planner and behaviors live;
    /// none: every process but bridges and recorders). Timed by deployment time.
    Replay {
        /// The recording (`strata record`, or a `recorder` process).
        file: PathBuf,
        /// The deployment's manifest.
        #[arg(long)]
        manifest: PathBuf,
        /// Processes the recording stands in for, comma-separated.
        #[arg(long, value_delimiter = ',')]
        replace: Vec<String>,
        /// Replay at this time scale (the deployment's, so live processes keep pace).
        #[arg(long)]
        speed: Option<f64>,
        /// Start again at the end, until Ctrl-C.
        #[arg(long = "loop")]
        repeat: bool,
        /// Skip the recording's first seconds.
        #[arg(long, default_value_t = 0.0)]
        start: f64,
        /// Lock-step: behaviors run one cycle per command they gave in the recording, at its
        /// recorded time, each finished before the next step's inputs go out; the replay ends
        /// at the recording's end. Deterministic when every input of behaviors is replayed
        /// (`--replace sim,motion,planner,executive`).
        #[arg(long)]
        step: bool,
        /// Lock-step: write each step's command (and the recorded one) here, a JSON object per
        /// line.
        #[arg(long, value_name = "FILE", requires = "step")]
        commands: Option<PathBuf>,
        /// Use this iceoryx2 prefix instead of the manifest's.
        #[arg(long)]
        prefix: Option<String>,
        /// Exit when the mission ends, as `strata up --exit-when-done`.
        #[arg(long)]
        exit_when_done: bool,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// The bridge listens on this Zenoh endpoint instead of its config's (repeatable).
        #[arg(long, value_name = "ENDPOINT")]
        zenoh_listen: Vec<String>,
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
        /// Ask this robot's bridge over Zenoh instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
    },
    /// Record a running deployment's topics into an MCAP file until Ctrl-C or `--duration`
    /// (`strata record info FILE`: what a recording holds; `--recover FILE`: rewrite a cut-off
    /// recording whole). For recording from the start, add a `[record]` table to the manifest.
    Record(RecordArgs),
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
        /// Send it to this robot's bridge over Zenoh instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
    },
    /// Give a running hopper deployment's controller a new apex height (it leaves its profile).
    Hop {
        #[command(flatten)]
        target: tools::Target,
        /// The apex height, metres.
        apex_m: f64,
    },
    /// Queue a navigation goal with a running deployment's executive.
    Goal {
        #[command(flatten)]
        target: tools::Target,
        /// Goal x, metres (map frame).
        #[arg(allow_hyphen_values = true)]
        x: f64,
        /// Goal y, metres.
        #[arg(allow_hyphen_values = true)]
        y: f64,
        /// Final heading, radians (omit: any heading).
        #[arg(allow_hyphen_values = true)]
        theta: Option<f64>,
        /// Position tolerance, metres (0: the executive's default).
        #[arg(long, default_value_t = 0.0)]
        tolerance: f64,
        /// Send it to this robot's bridge over Zenoh instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
    },
    /// Cancel the current goal and the queue, or one goal by id.
    Cancel {
        #[command(flatten)]
        target: tools::Target,
        /// The goal to cancel (default: the current goal and every queued one).
        #[arg(long, default_value_t = 0)]
        goal: u64,
        /// Send it to this robot's bridge over Zenoh instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
    },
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
enum TopicCommand {
    /// List the deployment's topics (with `--remote`: what a robot's bridge carries, with rates).
    List {
        #[command(flatten)]
        target: tools::Target,
        /// Over Zenoh, from this robot's bridge instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Print a topic's messages as JSON lines (from a robot over Zenoh with `--remote`).
    Echo {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: tools::Target,
        /// Read the topic from this robot's bridge over Zenoh instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to, such as `tcp/192.168.1.20:7447`
        /// (repeatable; none: multicast scouting on the LAN).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
        /// Stop after this many messages.
        #[arg(long, short = 'n')]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Measure a topic's rate (with `--remote`: as it arrives over Zenoh).
    Hz {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: tools::Target,
        /// Over Zenoh, from this robot's bridge instead (its `robot_id`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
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
    /// around the pose); waits until the localizer takes it or refuses it.
    SetPose {
        #[command(flatten)]
        target: tools::Target,
        /// x, metres (map frame).
        #[arg(allow_hyphen_values = true)]
        x: f64,
        /// y, metres.
        #[arg(allow_hyphen_values = true)]
        y: f64,
        /// Heading, radians.
        #[arg(allow_hyphen_values = true)]
        theta: f64,
        /// Position standard deviation, metres.
        #[arg(long, default_value_t = 0.25)]
        sigma_xy: f64,
        /// Heading standard deviation, radians.
        #[arg(long, default_value_t = 0.2)]
        sigma_theta: f64,
        /// Send it to this robot's bridge over Zenoh instead (its `robot_id`; the bridge must
        /// list `initial_pose` in its `commands`).
        #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
        remote: Option<String>,
        /// With `--remote`: Zenoh endpoints to connect to (repeatable; none: scouting).
        #[arg(long, value_name = "ENDPOINT", requires = "remote")]
        connect: Vec<String>,
    },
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

fn seconds(s: f64, what: &str) -> anyhow::Result<Duration> {
    if !(s.is_finite() && s > 0.0) {
        anyhow::bail!("{what} must be a positive number of seconds, got {s}");
    }
    Ok(Duration::from_secs_f64(s))
}

fn print_summary(s: &strata_supervisor::navsup::MissionSummary) {
    println!(
        "{:>5}  {:<10} {:<12} {:>8} {:>9} {:>13} {:>7}",
        "goal", "outcome", "reason", "time_s", "driven_m", "clearance_m", "replans"
    );
    for g in &s.goals {
        println!(
            "{:>5}  {:<10} {:<12} {:>8.1} {:>9.2} {:>13.3} {:>7}",
            g.index,
            g.outcome.name(),
            g.reason.name(),
            g.time_s,
            g.path_length_m,
            g.min_clearance_m,
            g.replans
        );
    }
    println!(
        "collisions: {}; mission {}",
        s.collisions,
        if s.success() { "succeeded" } else { "failed" }
    );
}

fn print_hopper(h: &strata_supervisor::hopper::HopperSummary) {
    println!(
        "{:>4}  {:>8}  {:>8}  {:>9}  {:>6}  {:>4}  {:>8}",
        "hop", "apex m", "target m", "error mm", "missed", "held", "stall ms"
    );
    for (i, hop) in h.hops.iter().enumerate() {
        let (missed, held, stall) = (
            hop.missed_deadlines,
            hop.watchdog_holds,
            hop.longest_stall_ms,
        );
        match (hop.target_m, hop.error_mm) {
            (Some(t), Some(e)) => println!(
                "{i:>4}  {:>8.5}  {t:>8.3}  {e:>9.3}  {missed:>6}  {held:>4}  {stall:>8.1}",
                hop.apex_m
            ),
            _ => println!(
                "{i:>4}  {:>8.5}  {:>8}  {:>9}  {missed:>6}  {held:>4}  {stall:>8.1}",
                hop.apex_m, "-", "-"
            ),
        }
    }
    for s in &h.steps {
        let settled = s
            .settled_after_hops
            .map_or("never".to_string(), |n| format!("after {n} hops"));
        println!(
            "target {:.3} m: {} hops, within 1 mm {settled}",
            s.target_m, s.hops
        );
    }
    let l = &h.loop_latency;
    println!(
        "loop latency (sample to command applied): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {} commands; {} missed deadlines",
        l.p50_us, l.p99_us, l.max_us, l.n, h.n_missed_deadlines
    );
    let p = &h.sample_period;
    println!(
        "sensor sample period: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        p.p50_us, p.p99_us, p.max_us
    );
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Up {
            manifest,
            prefix,
            time_scale,
            exit_when_done,
            json,
            plot,
            robot_id,
            zenoh_listen,
        } => {
            let outcome = up::up(&up::UpOptions {
                manifest,
                prefix,
                time_scale,
                exit_when_done,
                plot,
                robot_id,
                zenoh_listen,
            })?;
            report_outcome(outcome, json)
        }
        Command::View {
            connect,
            listen,
            zenoh_config,
            http,
            foxglove,
            json,
        } => {
            strata_runtime::signals::install()?;
            let options = strata_viewer::service::Options {
                connect,
                listen,
                config_file: zenoh_config,
                http,
                foxglove,
            };
            strata_viewer::service::run(
                &options,
                &strata_runtime::signals::termination_requested,
                |ready| {
                    if json {
                        println!("{}", serde_json::to_string(ready).unwrap_or_default());
                    } else {
                        println!(
                            "strata view: open {} (Foxglove: connect to {})",
                            ready.http, ready.foxglove
                        );
                    }
                },
                |robot| {
                    // One line per change of a robot's presence (online, stale, offline). A
                    // closed stdout is no reason to stop viewing: write errors are ignored.
                    use std::io::Write;
                    let presence = serde_json::to_value(robot.presence).unwrap_or_default();
                    let line = if json {
                        serde_json::json!({ "robot_id": robot.robot_id, "presence": presence })
                            .to_string()
                    } else {
                        format!(
                            "robot {}: {}",
                            robot.robot_id,
                            presence.as_str().unwrap_or("?")
                        )
                    };
                    let mut out = std::io::stdout().lock();
                    let _ = writeln!(out, "{line}").and_then(|()| out.flush());
                },
            )?;
            Ok(ExitCode::SUCCESS)
        }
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
        Command::Status {
            target,
            json,
            remote,
            connect,
        } => {
            match remote {
                Some(robot_id) => tools::status_remote(&tools::Remote { robot_id, connect }, json)?,
                None => tools::status(&target, json)?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Record(args) => record_command(args),
        Command::Replay {
            file,
            manifest,
            replace,
            speed,
            repeat,
            start,
            step,
            commands,
            prefix,
            exit_when_done,
            json,
            zenoh_listen,
        } => {
            anyhow::ensure!(
                start.is_finite() && start >= 0.0,
                "--start must be a non-negative number of seconds"
            );
            let file = std::fs::canonicalize(&file)
                .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", file.display()))?;
            // Read it now: a bad file is refused before anything starts.
            record::file::info(&file)?;
            let text = std::fs::read_to_string(&manifest)
                .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", manifest.display()))?;
            // Relative to where the command runs, as a user expects of an output path.
            let commands = match &commands {
                Some(c) if c.is_relative() => Some(std::env::current_dir()?.join(c)),
                c => c.clone(),
            };
            let derived = record::replay::replay_manifest(
                &text,
                &record::replay::ReplayOptions {
                    file: &file,
                    replace: &replace,
                    repeat,
                    start_s: start,
                    step,
                    commands_out: commands.as_deref(),
                },
                &services::published_by,
            )?;
            // Beside the original, so that its relative paths (worlds, configs) still resolve.
            let stem = manifest
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("manifest");
            let replay_path =
                manifest.with_file_name(format!(".{stem}.replay-{}.toml", std::process::id()));
            std::fs::write(&replay_path, derived)
                .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", replay_path.display()))?;
            let outcome = up::up(&up::UpOptions {
                manifest: replay_path.clone(),
                prefix,
                time_scale: speed,
                exit_when_done,
                plot: None,
                robot_id: None,
                zenoh_listen,
            });
            let _ = std::fs::remove_file(&replay_path);
            report_outcome(outcome?, json)
        }
        Command::Topic { command } => {
            strata_runtime::signals::install()?;
            match command {
                TopicCommand::List {
                    remote: Some(robot_id),
                    connect,
                    json,
                    ..
                } => tools::topic_list_remote(&tools::Remote { robot_id, connect }, json)?,
                TopicCommand::List {
                    target,
                    json,
                    remote: None,
                    ..
                } => tools::topic_list(&target, json)?,
                TopicCommand::Hz {
                    topic,
                    remote: Some(robot_id),
                    connect,
                    window_s,
                    json,
                    ..
                } => {
                    let remote = tools::Remote { robot_id, connect };
                    let window = seconds(window_s, "--window-s")?;
                    let rate = tools::topic_hz_remote(&remote, &topic, window)?;
                    if json {
                        println!("{}", serde_json::to_string(&rate)?);
                    } else {
                        println!(
                            "{topic}: {} messages, {:.2} Hz (wall), {:.2} Hz (deployment time), \
                             {:.0} bytes/s",
                            rate.messages, rate.wall_hz, rate.deployment_hz, rate.bytes_per_s
                        );
                    }
                }
                TopicCommand::Echo {
                    topic,
                    remote: Some(robot_id),
                    connect,
                    count,
                    timeout_s,
                    ..
                } => {
                    let timeout = timeout_s.map(|s| seconds(s, "--timeout-s")).transpose()?;
                    let remote = tools::Remote { robot_id, connect };
                    tools::topic_echo_remote(&remote, &topic, count, timeout)?
                }
                TopicCommand::Echo {
                    topic,
                    target,
                    remote: None,
                    count,
                    timeout_s,
                    ..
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
                    remote: None,
                    ..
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
        Command::Hop { target, apex_m } => {
            tools::hop(&target, apex_m)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Goal {
            remote: Some(robot_id),
            connect,
            x,
            y,
            theta,
            tolerance,
            ..
        } => {
            let mut body = serde_json::Map::new();
            body.insert("x_m".into(), x.into());
            body.insert("y_m".into(), y.into());
            if let Some(t) = theta {
                body.insert("theta_rad".into(), t.into());
            }
            if tolerance > 0.0 {
                body.insert("tolerance_m".into(), tolerance.into());
            }
            tools::remote_command(&tools::Remote { robot_id, connect }, "goal", body)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Goal {
            target,
            x,
            y,
            theta,
            tolerance,
            ..
        } => {
            tools::goal(&target, x, y, theta, tolerance)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Cancel {
            remote: Some(robot_id),
            connect,
            goal,
            ..
        } => {
            let mut body = serde_json::Map::new();
            body.insert("goal_id".into(), goal.into());
            tools::remote_command(&tools::Remote { robot_id, connect }, "cancel", body)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Cancel { target, goal, .. } => {
            tools::cancel(&target, goal)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Estop {
            remote: Some(robot_id),
            connect,
            release,
            ..
        } => {
            let mut body = serde_json::Map::new();
            body.insert("engage".into(), (!release).into());
            tools::remote_command(&tools::Remote { robot_id, connect }, "estop", body)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Estop {
            target, release, ..
        } => {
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
        Command::Map { command } => {
            match command {
                MapCommand::Generate(options) => mapgen::run(&options)?,
                MapCommand::FromLog(options) => localize::from_log(&options)?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Localize { command } => {
            match command {
                LocalizeCommand::Run(options) => localize::run(&options)?,
                LocalizeCommand::SetPose {
                    remote: Some(robot_id),
                    connect,
                    x,
                    y,
                    theta,
                    sigma_xy,
                    sigma_theta,
                    ..
                } => {
                    let mut body = serde_json::Map::new();
                    for (key, value) in [
                        ("x_m", x),
                        ("y_m", y),
                        ("theta_rad", theta),
                        ("sigma_xy_m", sigma_xy),
                        ("sigma_theta_rad", sigma_theta),
                    ] {
                        body.insert(key.into(), value.into());
                    }
                    let remote = tools::Remote { robot_id, connect };
                    tools::remote_command(&remote, "initial_pose", body)?;
                }
                LocalizeCommand::SetPose {
                    target,
                    x,
                    y,
                    theta,
                    sigma_xy,
                    sigma_theta,
                    ..
                } => tools::set_pose(&target, x, y, theta, sigma_xy, sigma_theta)?,
            }
            Ok(ExitCode::SUCCESS)
        }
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

/// `strata record`'s arguments.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
struct RecordArgs {
    #[command(subcommand)]
    command: Option<RecordCommand>,
    /// The running deployment's manifest (its iceoryx2 prefix, robot id and configuration go
    /// into the file).
    #[arg(long, required_unless_present = "recover")]
    manifest: Option<PathBuf>,
    /// The deployment's iceoryx2 prefix, if it was started with `--prefix`.
    #[arg(long)]
    prefix: Option<String>,
    /// Topics to record, comma-separated (default: every catalogue topic but heartbeat and
    /// fault).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// The file to write.
    #[arg(short = 'o', long, default_value = "strata.mcap")]
    output: PathBuf,
    /// Stop after this many seconds (wall time).
    #[arg(long)]
    duration: Option<f64>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t)]
    compression: record::Compression,
    /// Start a new file once the current one reaches this size (`1GiB`, `512MiB`): the
    /// output, then `<stem>_001.mcap`, `<stem>_002.mcap` ..., each whole on its own.
    #[arg(long, value_name = "SIZE")]
    split_size: Option<record::ByteSize>,
    /// Rewrite this cut-off or damaged recording whole into `--output` (the input is only read).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["manifest", "topics", "duration", "split_size"])]
    recover: Option<PathBuf>,
    /// Print the totals as one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Subcommand)]
enum RecordCommand {
    /// What a recording holds: topics, counts, rates, duration, drops, attachments.
    Info {
        /// The MCAP file.
        file: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write a recording in another format.
    Export {
        /// The MCAP file.
        file: PathBuf,
        /// As a Carmen log: `scan` as ROBOTLASER1 lines with the ground truth as the robot
        /// pose (a corrected log), `odom` as ODOM lines.
        #[arg(long, value_name = "OUT")]
        carmen: PathBuf,
    },
}

fn record_command(args: RecordArgs) -> anyhow::Result<ExitCode> {
    if let Some(RecordCommand::Info { file, json }) = &args.command {
        let info = record::file::info(file)?;
        if *json {
            println!("{}", serde_json::to_string(&info)?);
        } else {
            print_record_info(&info);
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(RecordCommand::Export { file, carmen }) = &args.command {
        let (scans, odometry) = localize::export_carmen(file, carmen)?;
        println!(
            "{}: {scans} scans and {odometry} odometry samples written to {}",
            file.display(),
            carmen.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(input) = &args.recover {
        let (n, damage) = record::file::recover(input, &args.output)?;
        println!(
            "{}: {n} messages recovered into {}{}",
            input.display(),
            args.output.display(),
            damage.map_or(String::new(), |d| format!(" (reading stopped at: {d})"))
        );
        return Ok(ExitCode::SUCCESS);
    }
    let Some(manifest_path) = &args.manifest else {
        anyhow::bail!("name the deployment with --manifest <file>");
    };
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds"
        );
    }
    let mut manifest = strata_runtime::Manifest::load(manifest_path)?;
    if let Some(prefix) = &args.prefix {
        strata_runtime::manifest::validate_prefix(prefix).map_err(anyhow::Error::msg)?;
        manifest.prefix = prefix.clone();
    }
    let config = record::RecordConfig {
        output: args.output.clone(),
        topics: args.topics.clone(),
        compression: args.compression,
        split_size: args.split_size,
        ..Default::default()
    };
    config.validate().map_err(anyhow::Error::msg)?;
    strata_runtime::signals::install()?;
    let iox = strata_runtime::iox::IoxConfig::for_prefix(&manifest.prefix)?;
    let node = strata_runtime::Node::create(
        &format!("record-{}", std::process::id()),
        &iox,
        strata_runtime::Clock::start(1.0)?,
    )?;
    let totals = record::record_running(
        &node,
        &manifest,
        &config,
        args.duration.map(std::time::Duration::from_secs_f64),
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&totals)?);
    } else {
        let recorded: u64 = totals.recorded.values().sum();
        let dropped: u64 = totals.dropped.values().sum();
        println!(
            "{}: {recorded} samples recorded, {dropped} dropped",
            totals.files.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn print_record_info(info: &record::file::Info) {
    println!(
        "{}: {} bytes, {} messages over {:.1} s{}",
        info.file,
        info.bytes,
        info.messages,
        info.duration_s,
        if info.complete {
            ""
        } else {
            " (cut off: no summary section; `strata record --recover` rewrites it whole)"
        }
    );
    for (k, v) in &info.deployment {
        println!("  {k}: {v}");
    }
    println!(
        "  {:<28} {:<28} {:>8} {:>9}",
        "topic", "schema", "messages", "rate_hz"
    );
    for c in &info.channels {
        println!(
            "  {:<28} {:<28} {:>8} {:>9.2}",
            c.topic, c.schema, c.messages, c.rate_hz
        );
    }
    match &info.drops {
        Some(d) => println!("  dropped: {}", d.values().sum::<u64>()),
        None => println!("  dropped: unknown (the recorder did not finish)"),
    }
    println!("  attachments: {}", info.attachments.join(", "));
}

/// Prints how a deployment ended and turns it into the exit status of `strata up`.
fn report_outcome(outcome: strata_supervisor::Outcome, json: bool) -> anyhow::Result<ExitCode> {
    Ok(match outcome {
        strata_supervisor::Outcome::MissionDone { summary } => {
            if json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                print_summary(&summary);
            }
            if summary.success() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        strata_supervisor::Outcome::JobDone {
            process,
            success,
            hopper,
            ..
        } => {
            let ok = success && hopper.as_ref().is_none_or(|h| h.success());
            if json {
                let report = serde_json::json!({
                    "job_done": process,
                    "success": ok,
                    "hopper": hopper,
                });
                println!("{report}");
            } else if let Some(h) = &hopper {
                print_hopper(h);
            } else {
                println!("{process} declared the job done");
            }
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        strata_supervisor::Outcome::Stopped => ExitCode::SUCCESS,
        strata_supervisor::Outcome::AllExited { success: true } => ExitCode::SUCCESS,
        strata_supervisor::Outcome::AllExited { success: false } => ExitCode::from(1),
        strata_supervisor::Outcome::BudgetExhausted { .. } => ExitCode::from(2),
    })
}
