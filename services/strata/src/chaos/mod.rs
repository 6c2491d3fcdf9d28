//! `strata chaos`: runs a deployment's mission while it injects seeded faults, watches the
//! robot throughout, and reports whether each invariant held.
//!
//! The deployment runs as a child `strata up --exit-when-done` with `STRATA_CHAOS=1`, the only
//! way its processes listen on the `fault` topic. `strata chaos` watches it from a node of its
//! own on the deployment's prefix: `health` (pids, states, restarts, refusals), the
//! simulator's ground truth (collisions, speeds, the driver's brake), the wheel commands and
//! odometry (gaps), and the mission's status. Process faults are signals (kill, stop) or
//! `fault` messages (crash, slow, sensor); corrupt faults are its own rogue publisher; the
//! supervisor fault kills `strata up` and starts it again, which resumes the mission from its
//! journal.
//!
//! With `--count`, the mission is driven in laps (its goals sent again as it nears its end)
//! until the faults are spent; a run without faults first (same seed, one lap) gives the
//! mission time to compare.

mod report;
mod schedule;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use strata_core::MotionLimits;
use strata_interfaces::catalogue::{
    self, TopicVisitor, FAULT, GOAL, GROUND_TRUTH, HEALTH, LOCALIZATION_STATUS, MISSION_STATUS,
    ODOM, POSE, WHEEL_CMD,
};
use strata_interfaces::msg::{
    DeploymentHealth, Fault, FaultKind, Goal, GoalKind, GroundTruth, LocalizationState,
    LocalizationStatus, MissionState, MissionStatus, Odometry, Pose2D, PoseEstimate,
    SupervisedState, WheelCommand,
};
use strata_interfaces::{EnumField, Name};
use strata_runtime::clock::{monotonic_ns, wait_until};
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::{Clock, Manifest, Node, Publisher, Subscriber};

use report::{Report, Stats};
pub use schedule::Class;
use schedule::{Action, Plan, Planned};

/// `strata chaos` options.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The deployment manifest.
    pub manifest: PathBuf,
    /// The seed: the same seed gives the same faults at the same deployment times.
    #[arg(long)]
    pub seed: u64,
    /// Fault kinds, comma-separated.
    #[arg(long, default_value = "kill,stop,crash,slow,sensor,corrupt,supervisor")]
    pub faults: String,
    /// How many faults (the mission is driven in laps until they are spent). Default 20.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "rate")]
    pub count: Option<i64>,
    /// Faults per deployment minute instead, for one lap of the mission.
    #[arg(long, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Processes faults may aim at, comma-separated (default: every process).
    #[arg(long)]
    pub targets: Option<String>,
    /// Overrides the manifest's time scale.
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Laps of the mission, sent at the start (default with `--count`: another lap whenever the
    /// mission nears its end and faults remain).
    #[arg(long)]
    pub laps: Option<u32>,
    /// Skip the run without faults (no mission-time comparison).
    #[arg(long)]
    pub no_baseline: bool,
    /// Give up after this many wall seconds.
    #[arg(long, default_value_t = 1800.0)]
    pub timeout_s: f64,
    /// Keep the deployment's logs here (default: removed when every invariant held).
    #[arg(long)]
    pub keep_logs: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Mean deployment seconds between faults with `--count`.
const MEAN_GAP_S: f64 = 4.0;

/// Runs `strata chaos`; the exit code says whether every invariant held.
pub fn run(options: &Options) -> anyhow::Result<bool> {
    let manifest = load(options)?;
    let sim = manifest.processes.iter().find(|p| p.service == "sim");
    let executive = manifest
        .processes
        .iter()
        .find(|p| p.service == "executive")
        .with_context(|| {
            format!(
                "{}: strata chaos runs the deployment's mission, and it has no `executive` process",
                manifest.path.display()
            )
        })?;
    let goals = strata_executive::service::check_config(executive)?.goals;
    if goals.is_empty() {
        bail!("{}: the mission has no goals", manifest.path.display());
    }
    let classes = Class::parse_list(&options.faults).map_err(anyhow::Error::msg)?;
    let localizes = manifest
        .processes
        .iter()
        .any(|p| p.service == "localization");
    if classes.contains(&Class::Kidnap) && !localizes {
        bail!(
            "{}: kidnap faults need a `localization` process (on the simulator's oracle pose nothing could notice a kidnapping)",
            manifest.path.display()
        );
    }
    let count = fault_count(options)?;
    let processes = target_processes(options, &manifest)?;
    let sim_config = match sim {
        Some(s) => Some(strata_sim::check_config(s)?.0),
        None => None,
    };
    let mean_gap_s = options.rate.map_or(MEAN_GAP_S, |r| 60.0 / r);
    let plan = Plan {
        seed: options.seed,
        classes: classes.clone(),
        // With --rate: as many as the mission has room for.
        count: count.unwrap_or(10_000),
        mean_gap_s,
        processes,
        sim: sim.map(|s| s.name.clone()),
        heartbeat_timeout_ms: manifest.supervisor.heartbeat_timeout_ms,
    };
    let faults = schedule::draw(&plan)?;

    let dir = std::env::temp_dir().join(format!("strata-chaos-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    strata_runtime::signals::install()?;
    let base = format!("chaos{}", std::process::id() % 100_000);

    let baseline = if options.no_baseline {
        None
    } else {
        let prefix = format!("{base}b_");
        let run = Run::new(&manifest, &prefix, &dir, &goals, 1, false)?;
        Some(baseline(&run, options, sim_config.as_ref())?)
    };
    // With --count and no --laps, laps are added while faults remain.
    let (laps, more_laps) = match (options.laps, count) {
        (Some(l), _) => (l, false),
        (None, Some(_)) => (1, true),
        (None, None) => (1, false),
    };
    eprintln!(
        "strata chaos: {} faults ({}) into {}, laps of {} goals, seed {}",
        count.map_or("rate-limited".into(), |n| n.to_string()),
        classes
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(","),
        manifest.name,
        goals.len(),
        options.seed
    );
    let prefix = format!("{base}_");
    let mut run = Run::new(&manifest, &prefix, &dir, &goals, laps, true)?;
    run.more_laps = more_laps;
    let outcome = run.drive(&faults, options.timeout_s, sim_config.as_ref())?;
    let laps = outcome.laps;
    let report = Report::build(
        &manifest,
        options,
        &classes,
        count,
        laps,
        goals.len() as u32 * laps,
        baseline.map(|b| Baseline {
            time_s: b.time_s * f64::from(laps),
            succeeded: b.succeeded * laps,
        }),
        &outcome,
    );
    if options.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        report.print_table();
    }
    let passed = report.passed;
    keep_logs(options, &dir, passed)?;
    Ok(passed)
}

/// The deployment of `--manifest`, checked, resolved and at `--time-scale`; refused when it has
/// no simulator and does not allow chaos on a real robot.
fn load(options: &Options) -> anyhow::Result<Manifest> {
    let mut manifest = Manifest::load(&options.manifest)?;
    manifest.path = std::fs::canonicalize(&manifest.path)
        .with_context(|| format!("cannot resolve {}", manifest.path.display()))?;
    crate::services::check_manifest(&manifest)?;
    if let Some(scale) = options.time_scale {
        strata_runtime::Clock::with_epoch(0, scale)
            .map_err(|e| anyhow::anyhow!("--time-scale: {e}"))?;
        manifest.time_scale = scale;
    }
    let has_sim = manifest.processes.iter().any(|p| p.service == "sim");
    if !has_sim && !manifest.chaos_allowed {
        bail!(
            "{}: no simulator in this deployment, so the faults would hit a real robot; set `chaos_allowed = true` in [deployment] if that is what you want",
            manifest.path.display()
        );
    }
    Ok(manifest)
}

/// The mission without faults, one lap: its time and the goals it reached.
fn baseline(
    run: &Run,
    options: &Options,
    sim_config: Option<&strata_sim::Config>,
) -> anyhow::Result<Baseline> {
    eprintln!("strata chaos: the mission without faults first (one lap)");
    let outcome = run.drive(&[], options.timeout_s, sim_config)?;
    let succeeded = outcome
        .summary
        .as_ref()
        .map_or(0, |s| s.goals.iter().filter(|g| g.reached()).count() as u32);
    Ok(Baseline {
        time_s: outcome.mission_time_s,
        succeeded,
    })
}

/// How many faults `--count` or `--rate` asks for (`None`: as many as the rate fits), with
/// `--laps` checked too.
fn fault_count(options: &Options) -> anyhow::Result<Option<usize>> {
    let count = match (options.count, options.rate) {
        (Some(n), _) if n <= 0 => bail!("--count must be at least 1, got {n}"),
        (Some(n), _) => Some(n as usize),
        (None, Some(r)) if !(r.is_finite() && r > 0.0) => {
            bail!("--rate must be a positive number of faults per minute, got {r}")
        }
        (None, Some(_)) => None,
        (None, None) => Some(20),
    };
    if options.laps == Some(0) {
        bail!("--laps must be at least 1");
    }
    Ok(count)
}

/// The processes `--targets` names (each checked against the manifest), or every process.
fn target_processes(options: &Options, manifest: &Manifest) -> anyhow::Result<Vec<String>> {
    Ok(match &options.targets {
        Some(list) => {
            let names: Vec<String> = list.split(',').map(|s| s.trim().to_string()).collect();
            for n in &names {
                if manifest.process(n).is_none() {
                    bail!(
                        "--targets: no process `{n}` in {}; its processes are {}",
                        manifest.path.display(),
                        manifest
                            .processes
                            .iter()
                            .map(|p| p.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
            }
            names
        }
        None => manifest.processes.iter().map(|p| p.name.clone()).collect(),
    })
}

/// `--keep-logs`: the run's logs copied there; otherwise removed when every invariant held,
/// kept (and said where) when one did not.
fn keep_logs(options: &Options, dir: &Path, passed: bool) -> anyhow::Result<()> {
    match &options.keep_logs {
        Some(keep) => {
            std::fs::create_dir_all(keep)?;
            for entry in std::fs::read_dir(dir)?.flatten() {
                if entry.path().is_file() {
                    let _ = std::fs::copy(entry.path(), keep.join(entry.file_name()));
                }
            }
            let _ = std::fs::remove_dir_all(dir);
        }
        None if passed => {
            let _ = std::fs::remove_dir_all(dir);
        }
        None => eprintln!("strata chaos: logs kept in {}", dir.display()),
    }
    Ok(())
}

/// The mission without faults (one lap), as `strata chaos` judges the faulted run against it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    /// Deployment seconds of the mission.
    pub time_s: f64,
    /// Goals that succeeded with the robot truly at the goal ([`GoalReport::reached`]).
    ///
    /// [`GoalReport::reached`]: strata_supervisor::record::GoalReport::reached
    pub succeeded: u32,
}

/// One chaos (or baseline) run of the deployment.
struct Run<'a> {
    manifest: &'a Manifest,
    prefix: String,
    dir: &'a Path,
    goals: &'a [strata_executive::service::GoalConfig],
    laps: u32,
    /// Send another lap whenever the mission nears its end and faults remain.
    more_laps: bool,
    chaos: bool,
}

/// What was seen during a run.
#[derive(Debug, Default)]
pub struct Outcome {
    /// Faults injected, with the life of the supervisor and the deployment time.
    pub injected: Vec<Injected>,
    /// Death detection latencies, ms.
    pub death_ms: Vec<f64>,
    /// Hang detection latencies (from the SIGSTOP), ms.
    pub hang_ms: Vec<f64>,
    /// A death to the process publishing again (its first heartbeat), ms: the robot's tiers.
    pub restart_ms: Vec<f64>,
    /// The same for the bridge, whose Zenoh session takes most of its start.
    pub restart_bridge_ms: Vec<f64>,
    /// A hang (SIGSTOP) to the process publishing again, ms.
    pub restart_after_hang_ms: Vec<f64>,
    /// Gaps in odometry across a fault in the simulator or motion, ms (deployment time).
    pub odom_gap_ms: Vec<f64>,
    /// Gaps in `pose` across a fault in the localizer, ms (deployment time).
    pub pose_gap_ms: Vec<f64>,
    /// The first pose after such a gap against the ground truth then, metres.
    pub pose_error_after_gap_m: Vec<f64>,
    /// A missing wheel command to the driver's brake, ms (deployment time).
    pub brake_ms: Vec<f64>,
    /// Missing commands the brake did not answer in time.
    pub brake_late: u32,
    /// The bound brake latencies are held to, ms.
    pub brake_bound_ms: f64,
    /// Supervisor killed to every process ready again, ms.
    pub supervisor_restart_ms: Vec<f64>,
    /// Collisions with the robot moving (summed over simulator lives).
    pub collisions_moving: u32,
    /// Collisions with the robot standing.
    pub collisions_stopped: u32,
    /// Ground-truth samples over the robot's limits.
    pub limit_violations: u32,
    /// The fastest ground-truth speeds seen: forward, reverse, yaw rate.
    pub max_speed: (f64, f64, f64),
    /// Stalls the deployment rode out (no restart) and those it did not.
    pub stalls_ridden: (u32, u32),
    /// Processes restarted within 2 s of a corrupt fault (receivers that crashed on it).
    pub corrupt_restarts: u32,
    /// Messages refused by the receivers' checks (summed over processes and lives).
    pub rejected: u64,
    /// The mission summary of the last life.
    pub summary: Option<strata_supervisor::navsup::MissionSummary>,
    /// Deployment seconds from the first ready to the mission's end, over every life.
    pub mission_time_s: f64,
    /// Whether the mission ended (rather than the timeout).
    pub finished: bool,
    /// Processes of the deployment alive at the end.
    pub processes_left: usize,
    /// Shared-memory files of the deployment left at the end.
    pub shm_files_left: usize,
    /// Kidnappings to the localizer leaving `localized`, ms of deployment time.
    pub kidnap_detect_ms: Vec<f64>,
    /// Kidnappings to the localizer `localized` again within 0.3 m of the truth, ms of
    /// deployment time.
    pub kidnap_relocalize_ms: Vec<f64>,
    /// Kidnappings the mission ended before they were resolved (counted against the
    /// invariants), and those a killed supervisor cut short (not judged).
    pub kidnaps_unresolved: u32,
    /// Kidnappings cut short by a killed supervisor.
    pub kidnaps_interrupted: u32,
    /// Lives of the supervisor.
    pub lives: u32,
    /// Laps of the mission driven.
    pub laps: u32,
}

/// A fault as injected.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Injected {
    /// Life of the supervisor (from 1).
    pub life: u32,
    /// Deployment seconds into that life.
    pub at_s: f64,
    /// What.
    #[serde(flatten)]
    pub action: Action,
    /// Why it could not be injected, if so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// A fault whose detection and restart are being timed.
#[derive(Debug)]
struct Watch {
    process: String,
    old_pid: u32,
    since_ns: u64,
    hang: bool,
    detected: bool,
}

/// A kidnapping being timed, deployment nanoseconds (the ground truth's stamps).
#[derive(Debug)]
struct Kidnapped {
    at_ns: u64,
    detected_ns: Option<u64>,
}

/// Relocalized means `localized` with the estimate this near the ground truth, metres.
const RELOCALIZED_M: f64 = 0.3;

/// A stall or corrupt fault whose aftermath is being checked.
#[derive(Debug)]
struct Aftermath {
    until_ns: u64,
    restarts_before: u32,
    process: Option<String>,
}

/// What a run keeps across the supervisor's lives: the fault plan and how far it got, the
/// laps sent, and every process it saw (to check that none is left).
struct Course<'f> {
    faults: &'f [Planned],
    deadline_ns: u64,
    next: usize,
    laps_sent: u32,
    all_pids: HashSet<u32>,
    up_pids: Vec<u32>,
}

/// The chaos node's ports on the deployment, for one life of the supervisor.
struct Ports {
    health: Subscriber<DeploymentHealth>,
    truth: Subscriber<GroundTruth>,
    wheel_cmd: Subscriber<WheelCommand>,
    odom: Subscriber<Odometry>,
    status: Subscriber<MissionStatus>,
    fault_pub: Publisher<Fault>,
    goal_pub: Publisher<Goal>,
    loc_status: Subscriber<LocalizationStatus>,
    estimates: Subscriber<PoseEstimate>,
    /// Dropped after its ports.
    node: Node,
}

impl Ports {
    fn open(iox: &IoxConfig, scale: f64) -> anyhow::Result<Self> {
        let node = Node::create("chaos", iox, Clock::start(scale)?)?;
        Ok(Self {
            health: node.subscriber(HEALTH)?,
            truth: node.subscriber(GROUND_TRUTH)?,
            wheel_cmd: node.subscriber(WHEEL_CMD)?,
            odom: node.subscriber(ODOM)?,
            status: node.subscriber(MISSION_STATUS)?,
            fault_pub: node.publisher(FAULT)?,
            goal_pub: node.publisher(GOAL)?,
            loc_status: node.subscriber(LOCALIZATION_STATUS)?,
            estimates: node.subscriber(POSE)?,
            node,
        })
    }
}

/// What is watched in one life of the supervisor, from the moment all its processes run.
struct Life {
    number: u32,
    ready_ns: u64,
    scale: f64,
    pids: HashMap<String, u32>,
    restarts: HashMap<String, u32>,
    rejected: u64,
    kidnaps: Vec<Kidnapped>,
    last_truth: Option<(u64, Pose2D)>,
    loc_state: Option<LocalizationState>,
    last_fault_ns: u64,
    watches: Vec<Watch>,
    aftermaths: Vec<Aftermath>,
    truth_seen: TruthSeen,
    last_cmd_ns: Option<u64>,
    last_odom_ns: Option<u64>,
    odom_gap_pending: bool,
    last_pose_ns: Option<u64>,
    pose_gap_pending: bool,
    braking: bool,
    supervisor_killed: bool,
    done: bool,
}

impl Life {
    /// Deployment seconds of this life at monotonic time `now`.
    fn dep_s(&self, now: u64) -> f64 {
        now.saturating_sub(self.ready_ns) as f64 * 1e-9 * self.scale
    }

    /// Health: pids, restarts, refusals; a watched fault detected, or its process back.
    fn on_health(
        &mut self,
        h: &DeploymentHealth,
        manifest: &Manifest,
        all_pids: &mut HashSet<u32>,
        out: &mut Outcome,
    ) {
        let now = monotonic_ns();
        let new_pids = pids_of(h);
        all_pids.extend(new_pids.values().copied().filter(|&p| p != 0));
        self.rejected = self.rejected.max(rejected_of(h));
        for w in &mut self.watches {
            let pid = new_pids.get(&w.process).copied().unwrap_or(0);
            let state = state_of(h, &w.process);
            if !w.detected && (pid != w.old_pid || state != Some(SupervisedState::Running)) {
                w.detected = true;
                let ms = now.saturating_sub(w.since_ns) as f64 * 1e-6;
                if w.hang {
                    out.hang_ms.push(ms);
                } else {
                    out.death_ms.push(ms);
                }
            }
        }
        self.watches.retain(|w| {
            let pid = new_pids.get(&w.process).copied().unwrap_or(0);
            let back = w.detected
                && pid != 0
                && pid != w.old_pid
                && state_of(h, &w.process) == Some(SupervisedState::Running);
            if back {
                let ms = now.saturating_sub(w.since_ns) as f64 * 1e-6;
                let bridge = manifest
                    .process(&w.process)
                    .is_some_and(|p| p.service == "bridge");
                if w.hang {
                    out.restart_after_hang_ms.push(ms);
                } else if bridge {
                    out.restart_bridge_ms.push(ms);
                } else {
                    out.restart_ms.push(ms);
                }
            }
            !back
        });
        self.pids = new_pids;
        self.restarts = restarts_of(h);
    }

    /// The aftermath of stalls and corruption, once over: whether anybody restarted meanwhile.
    fn settle_aftermaths(&mut self, now: u64, out: &mut Outcome) {
        let restarts = &self.restarts;
        self.aftermaths.retain(|a| {
            if now < a.until_ns {
                return true;
            }
            let total: u32 = match &a.process {
                Some(p) => restarts.get(p).copied().unwrap_or(0),
                None => restarts.values().sum(),
            };
            let restarted = total > a.restarts_before;
            match a.process {
                Some(_) if restarted => out.stalls_ridden.1 += 1,
                Some(_) => out.stalls_ridden.0 += 1,
                None if restarted => out.corrupt_restarts += 1,
                None => {}
            }
            false
        });
    }

    /// Odometry: the gap after a fault of its source.
    fn on_odom(&mut self, stamp_ns: u64, out: &mut Outcome) {
        if let (true, Some(last)) = (self.odom_gap_pending, self.last_odom_ns) {
            out.odom_gap_ms
                .push(stamp_ns.saturating_sub(last) as f64 * 1e-6);
            self.odom_gap_pending = false;
        }
        self.last_odom_ns = Some(stamp_ns);
    }

    /// Ground truth: collisions, limits, the driver's brake.
    fn on_truth(&mut self, gt: &GroundTruth, r: &MotionLimits, out: &mut Outcome) {
        self.truth_seen.add(gt, out);
        self.last_truth = Some((gt.header.stamp_ns, gt.pose));
        let v = gt.twist.v_mps;
        let w = gt.twist.omega_radps.abs();
        out.max_speed.0 = out.max_speed.0.max(v);
        out.max_speed.1 = out.max_speed.1.max(-v);
        out.max_speed.2 = out.max_speed.2.max(w);
        if v > r.max_speed_mps * 1.05 + 0.02
            || -v > r.max_reverse_speed_mps * 1.05 + 0.02
            || w > r.max_yaw_rate_radps * 1.05 + 0.05
            || !v.is_finite()
        {
            out.limit_violations += 1;
        }
        let now_braking = gt.watchdog_braking.get() == Ok(true);
        if let Some(last) = self.last_cmd_ns {
            let silent_ms = gt.header.stamp_ns.saturating_sub(last) as f64 * 1e-6;
            if now_braking && !self.braking {
                out.brake_ms.push(silent_ms);
            }
            if !now_braking && silent_ms > out.brake_bound_ms && v.abs() > 0.05 {
                out.brake_late += 1;
                // Counted once per silence.
                self.last_cmd_ns = None;
            }
        }
        self.braking = now_braking;
    }

    /// Kidnappings: the localizer leaves `localized`.
    fn on_localization(&mut self, ls: &LocalizationStatus, out: &mut Outcome) {
        self.loc_state = ls.state.get().ok();
        if self.loc_state != Some(LocalizationState::Localized) {
            for k in self.kidnaps.iter_mut().filter(|k| k.detected_ns.is_none()) {
                if ls.header.stamp_ns >= k.at_ns {
                    k.detected_ns = Some(ls.header.stamp_ns);
                    out.kidnap_detect_ms
                        .push((ls.header.stamp_ns - k.at_ns) as f64 * 1e-6);
                }
            }
        }
    }

    /// The pose: the gap after a killed localizer, and a kidnapped robot found again.
    fn on_estimate(&mut self, e: &PoseEstimate, out: &mut Outcome) {
        if let (true, Some(last)) = (self.pose_gap_pending, self.last_pose_ns) {
            out.pose_gap_ms
                .push(e.header.stamp_ns.saturating_sub(last) as f64 * 1e-6);
            if let Some((_, t)) = self.last_truth {
                out.pose_error_after_gap_m
                    .push((e.pose.x_m - t.x_m).hypot(e.pose.y_m - t.y_m));
            }
            self.pose_gap_pending = false;
        }
        self.last_pose_ns = Some(e.header.stamp_ns);
        let (Some((_, t)), Some(LocalizationState::Localized)) = (self.last_truth, self.loc_state)
        else {
            return;
        };
        if (e.pose.x_m - t.x_m).hypot(e.pose.y_m - t.y_m) > RELOCALIZED_M {
            return;
        }
        self.kidnaps.retain(|k| match k.detected_ns {
            Some(d) if e.header.stamp_ns > d => {
                out.kidnap_relocalize_ms
                    .push((e.header.stamp_ns - k.at_ns) as f64 * 1e-6);
                false
            }
            _ => true,
        });
    }
}

/// What a run left behind: processes of every life, and shared memory; counted, then cleaned.
fn leftovers(prefix: &str, iox_config: &IoxConfig, course: &Course, out: &mut Outcome) {
    wait_until(Duration::from_secs(5), || {
        course
            .all_pids
            .iter()
            .all(|&p| !crate::child::pid_alive(p))
            .then_some(())
    });
    let everyone = || course.all_pids.iter().chain(course.up_pids.iter());
    out.processes_left = everyone().filter(|&&p| crate::child::pid_alive(p)).count();
    out.shm_files_left = iox::shm_files(prefix).len();
    if out.processes_left > 0 || out.shm_files_left > 0 {
        tracing::warn!(
            processes = out.processes_left,
            shm_files = out.shm_files_left,
            "the deployment left things behind; cleaning them"
        );
        for &p in everyone() {
            if crate::child::pid_alive(p) {
                crate::child::signal_pid(p, libc::SIGKILL);
            }
        }
        iox::cleanup_dead_nodes(iox_config);
        let _ = iox::remove_all(iox_config);
    }
}

impl<'a> Run<'a> {
    fn new(
        manifest: &'a Manifest,
        prefix: &str,
        dir: &'a Path,
        goals: &'a [strata_executive::service::GoalConfig],
        laps: u32,
        chaos: bool,
    ) -> anyhow::Result<Self> {
        strata_runtime::manifest::validate_prefix(prefix).map_err(anyhow::Error::msg)?;
        Ok(Self {
            manifest,
            prefix: prefix.to_string(),
            dir,
            goals,
            laps,
            more_laps: false,
            chaos,
        })
    }

    fn start_up(&self, life: u32) -> anyhow::Result<Child> {
        let tag = if self.chaos { "chaos" } else { "baseline" };
        let out = std::fs::File::create(self.dir.join(format!("{tag}-summary-{life}.json")))?;
        let log = std::fs::File::create(self.dir.join(format!("{tag}-up-{life}.log")))?;
        let mut cmd = Command::new(std::env::current_exe()?);
        cmd.arg("up")
            .arg(&self.manifest.path)
            .args(["--prefix", &self.prefix])
            .args(["--time-scale", &self.manifest.time_scale.to_string()])
            .args(["--exit-when-done", "--json"])
            .args(["--zenoh-listen", "tcp/127.0.0.1:0"])
            .env("XDG_STATE_HOME", self.dir.join(format!("{tag}-state")))
            .env_remove("NOTIFY_SOCKET")
            // An injected panic must end the process as a panic on the robot does: a
            // backtrace resolved from debug symbols (RUST_BACKTRACE=1) takes hundreds of
            // milliseconds in a debug build, which would count as time to die.
            .env("RUST_BACKTRACE", "0")
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(log);
        if self.chaos {
            cmd.env(strata_runtime::fault::ENV_CHAOS, "1");
        } else {
            cmd.env_remove(strata_runtime::fault::ENV_CHAOS);
        }
        cmd.spawn().context("cannot start strata up")
    }

    /// Runs the mission, injecting `faults`; returns what was seen.
    fn drive(
        &self,
        faults: &[Planned],
        timeout_s: f64,
        sim: Option<&strata_sim::Config>,
    ) -> anyhow::Result<Outcome> {
        let iox_config = IoxConfig::for_prefix(&self.prefix)?;
        let mut out = Outcome {
            brake_bound_ms: sim.map_or(f64::NAN, |s| {
                // The driver's timeout, one physics step, and one ground-truth period in which
                // the brake may already hold unseen.
                s.command_timeout_ms as f64 + 1e3 / s.physics_hz + 1e3 / s.publish_hz
            }),
            ..Default::default()
        };
        // Whatever way this ends, the prefix is left clean (after our own node is gone).
        let _clean = PrefixGuard(iox_config.clone());
        let mut course = Course {
            faults,
            deadline_ns: monotonic_ns() + (timeout_s * 1e9) as u64,
            next: 0,
            laps_sent: self.laps,
            all_pids: HashSet::new(),
            up_pids: Vec::new(),
        };
        let mut number = 1u32;
        let mut child = self.start_up(number)?;
        course.up_pids.push(child.id());
        let mut mission_s = 0.0f64;
        loop {
            // One life of the supervisor.
            let ports = Ports::open(&iox_config, self.manifest.time_scale)?;
            let killed_at = monotonic_ns();
            let mut life = self.come_up(&ports, &mut child, number, &mut course)?;
            if number > 1 {
                out.supervisor_restart_ms
                    .push(life.ready_ns.saturating_sub(killed_at) as f64 * 1e-6);
            }
            if number == 1 && self.laps > 1 {
                self.send_first_laps(&ports)?;
            }
            self.watch(&mut life, &ports, &mut child, &mut course, &mut out)?;
            out.rejected += life.rejected;
            mission_s += life.dep_s(monotonic_ns());
            if life.supervisor_killed {
                out.kidnaps_interrupted += life.kidnaps.len() as u32;
            } else {
                out.kidnaps_unresolved += life.kidnaps.len() as u32;
            }
            // Leave the prefix before the supervisor cleans it.
            drop(ports);
            if life.supervisor_killed {
                let _ = child.wait();
                // Its children die with it (parent-death signal).
                wait_until(Duration::from_secs(5), || {
                    life.pids
                        .values()
                        .all(|&p| p == 0 || !crate::child::pid_alive(p))
                        .then_some(())
                });
                number += 1;
                child = self.start_up(number)?;
                course.up_pids.push(child.id());
                continue;
            }
            // The mission ended: the supervisor stops by itself (--exit-when-done).
            let exited = wait_until(Duration::from_secs(30), || child.try_wait().ok().flatten());
            if exited.is_none() {
                crate::child::signal_pid(child.id(), libc::SIGINT);
                if wait_until(Duration::from_secs(20), || child.try_wait().ok().flatten()).is_none()
                {
                    let _ = child.kill();
                    let _ = child.wait();
                }
            }
            break;
        }
        out.lives = number;
        out.laps = course.laps_sent;
        out.mission_time_s = mission_s;
        let text = std::fs::read_to_string(self.dir.join(format!(
            "{}-summary-{number}.json",
            if self.chaos { "chaos" } else { "baseline" }
        )))
        .unwrap_or_default();
        out.summary = text
            .lines()
            .rev()
            .find_map(|l| serde_json::from_str(l).ok());
        leftovers(&self.prefix, &iox_config, &course, &mut out);
        Ok(out)
    }

    /// Waits until every process of a life runs (60 s at most), and starts watching it.
    fn come_up(
        &self,
        ports: &Ports,
        child: &mut Child,
        number: u32,
        course: &mut Course,
    ) -> anyhow::Result<Life> {
        let ready = wait_until(Duration::from_secs(60), || {
            if strata_runtime::signals::termination_requested() {
                return Some(None);
            }
            let h = ports.health.take_latest().ok().flatten()?;
            all_running(&h).then_some(Some(h))
        })
        .flatten();
        let Some(h) = ready else {
            stop_up(child);
            bail!(
                "the deployment did not come up within 60 s (life {number}); see {}",
                self.dir.display()
            );
        };
        let ready_ns = monotonic_ns();
        let pids = pids_of(&h);
        course.all_pids.extend(pids.values().copied());
        Ok(Life {
            number,
            ready_ns,
            scale: self.manifest.time_scale,
            pids,
            restarts: restarts_of(&h),
            rejected: 0,
            kidnaps: Vec::new(),
            last_truth: None,
            loc_state: None,
            last_fault_ns: ready_ns,
            watches: Vec::new(),
            aftermaths: Vec::new(),
            truth_seen: TruthSeen::default(),
            last_cmd_ns: None,
            last_odom_ns: None,
            odom_gap_pending: false,
            last_pose_ns: None,
            pose_gap_pending: false,
            braking: false,
            supervisor_killed: false,
            done: false,
        })
    }

    /// Sends laps 1.. of a mission driven in laps, and waits until the executive counts them.
    fn send_first_laps(&self, ports: &Ports) -> anyhow::Result<()> {
        for lap in 1..self.laps {
            self.send_lap(&ports.goal_pub, lap)?;
        }
        let want = self.goals.len() as u32 * self.laps;
        wait_until(Duration::from_secs(10), || {
            ports
                .status
                .take_latest()
                .ok()
                .flatten()
                .filter(|s| s.n_goals >= want)
        })
        .with_context(|| format!("the executive did not count the {want} goals of the laps"))?;
        Ok(())
    }

    /// Watches one life until the mission ends, the supervisor is killed, or time runs out.
    fn watch(
        &self,
        life: &mut Life,
        ports: &Ports,
        child: &mut Child,
        course: &mut Course,
        out: &mut Outcome,
    ) -> anyhow::Result<()> {
        while !life.done {
            if strata_runtime::signals::termination_requested() {
                stop_up(child);
                bail!("interrupted");
            }
            if monotonic_ns() > course.deadline_ns {
                tracing::error!("strata chaos: timed out; stopping the deployment");
                break;
            }
            if let Ok(Some(h)) = ports.health.take_latest() {
                life.on_health(&h, self.manifest, &mut course.all_pids, out);
            }
            life.settle_aftermaths(monotonic_ns(), out);
            while let Ok(Some(c)) = ports.wheel_cmd.receive() {
                life.last_cmd_ns = Some(c.header.stamp_ns);
            }
            while let Ok(Some(o)) = ports.odom.receive() {
                life.on_odom(o.header.stamp_ns, out);
            }
            while let Ok(Some(gt)) = ports.truth.receive() {
                life.on_truth(&gt, &self.manifest.robot.limits, out);
            }
            while let Ok(Some(ls)) = ports.loc_status.receive() {
                life.on_localization(&ls, out);
            }
            while let Ok(Some(e)) = ports.estimates.receive() {
                life.on_estimate(&e, out);
            }
            if let Ok(Some(s)) = ports.status.take_latest() {
                self.on_mission(&s, life, &ports.goal_pub, course, out)?;
            }
            // The supervisor ended by itself: the mission ended (or it gave up).
            if let Ok(Some(_)) = child.try_wait() {
                life.done = true;
                out.finished = true;
            }
            if !life.done && course.next < course.faults.len() {
                self.inject_when_due(life, ports, child.id(), course, out);
            }
            if !life.done {
                strata_runtime::clock::pause(Duration::from_millis(2));
            }
        }
        Ok(())
    }

    /// The mission's status: one more lap while faults remain and the mission nears its end;
    /// done once its last goal is over.
    fn on_mission(
        &self,
        s: &MissionStatus,
        life: &mut Life,
        goal_pub: &Publisher<Goal>,
        course: &mut Course,
        out: &mut Outcome,
    ) -> anyhow::Result<()> {
        let expected_goals = self.goals.len() as u32 * course.laps_sent;
        if self.more_laps
            && course.next < course.faults.len()
            && course.laps_sent < 50
            && s.n_goals >= expected_goals
            && s.n_goals.saturating_sub(s.goal_index) <= 2
        {
            self.send_lap(goal_pub, course.laps_sent)?;
            course.laps_sent += 1;
        }
        let expected_goals = self.goals.len() as u32 * course.laps_sent;
        let terminal = matches!(
            s.state.get(),
            Ok(MissionState::Succeeded | MissionState::Aborted | MissionState::Cancelled)
        );
        if terminal && s.goal_index + 1 >= s.n_goals && s.n_goals >= expected_goals {
            life.done = true;
            out.finished = true;
        }
        Ok(())
    }

    /// Injects the next fault once its gap since the last one has passed, and starts timing
    /// what it should cause.
    fn inject_when_due(
        &self,
        life: &mut Life,
        ports: &Ports,
        supervisor_pid: u32,
        course: &mut Course,
        out: &mut Outcome,
    ) {
        let faults = course.faults;
        let f = &faults[course.next];
        let due = life.last_fault_ns + (f.gap_s / self.manifest.time_scale * 1e9) as u64;
        if monotonic_ns() < due {
            return;
        }
        course.next += 1;
        life.last_fault_ns = monotonic_ns();
        let at_s = life.dep_s(life.last_fault_ns);
        let skipped = self.inject(
            f,
            &life.pids,
            &life.restarts,
            &ports.fault_pub,
            &ports.node,
            supervisor_pid,
            &mut life.watches,
            &mut life.aftermaths,
        );
        if let Some(p) = f.action.process() {
            let service = self.manifest.process(p).map(|s| s.service.as_str());
            // Killed or stopped, the localizer publishes nothing more (a crash is a message
            // it may publish a little after: not timed).
            if service == Some("localization")
                && skipped.is_none()
                && matches!(f.action.class(), Class::Kill | Class::Stop)
            {
                // What it published before the fault is not the gap.
                while let Ok(Some(e)) = ports.estimates.receive() {
                    life.last_pose_ns = Some(e.header.stamp_ns);
                }
                life.pose_gap_pending = true;
            }
            if matches!(service, Some("sim" | "motion"))
                && matches!(f.action.class(), Class::Kill | Class::Stop | Class::Crash)
            {
                life.odom_gap_pending = true;
            }
        }
        if f.action == Action::Supervisor && skipped.is_none() {
            life.supervisor_killed = true;
            life.done = true;
        }
        if let (Class::Kidnap, None, Some((t, _))) = (f.action.class(), &skipped, life.last_truth) {
            life.kidnaps.push(Kidnapped {
                at_ns: t,
                detected_ns: None,
            });
        }
        out.injected.push(Injected {
            life: life.number,
            at_s,
            action: f.action.clone(),
            skipped,
        });
    }

    /// Sends the mission's goals again, as lap `lap` (from 1; lap 0 is the manifest's).
    fn send_lap(
        &self,
        publisher: &strata_runtime::Publisher<Goal>,
        lap: u32,
    ) -> anyhow::Result<()> {
        for (k, g) in self.goals.iter().enumerate() {
            let msg = Goal {
                goal_id: 1_000_000 + u64::from(lap) * 1_000 + k as u64,
                pose: Pose2D {
                    x_m: g.x_m,
                    y_m: g.y_m,
                    theta_rad: g.theta_rad.unwrap_or(0.0),
                },
                tolerance_m: g.tolerance_m.unwrap_or(0.0),
                kind: EnumField::new(if g.waypoint {
                    GoalKind::Waypoint
                } else if g.theta_rad.is_some() {
                    GoalKind::Pose
                } else {
                    GoalKind::Position
                }),
                ..Default::default()
            };
            wait_until(Duration::from_secs(5), || {
                publisher.publish(msg).ok().filter(|&n| n > 0)
            })
            .context("the executive took no goal")?;
        }
        Ok(())
    }

    /// Injects one fault; `Some(why)` when it could not be.
    #[allow(clippy::too_many_arguments)]
    fn inject(
        &self,
        fault: &Planned,
        pids: &HashMap<String, u32>,
        restarts: &HashMap<String, u32>,
        fault_pub: &strata_runtime::Publisher<Fault>,
        node: &Node,
        supervisor_pid: u32,
        watches: &mut Vec<Watch>,
        aftermaths: &mut Vec<Aftermath>,
    ) -> Option<String> {
        let now = monotonic_ns();
        let pid_of = |p: &str| pids.get(p).copied().filter(|&pid| pid != 0);
        let send = |process: &str, kind: FaultKind, duration_ms: u32, magnitude: u32, seed: u64| {
            let msg = Fault {
                process: Name::new(process).unwrap_or_default(),
                kind: EnumField::new(kind),
                duration_ms,
                magnitude,
                seed,
                ..Default::default()
            };
            fault_pub
                .publish(msg)
                .map(|_| ())
                .map_err(|e| format!("fault not delivered: {e}"))
        };
        let watch = |process: &str, pid: u32, hang: bool| Watch {
            process: process.to_string(),
            old_pid: pid,
            since_ns: now,
            hang,
            detected: false,
        };
        match &fault.action {
            Action::Kill { process } | Action::Stop { process } => {
                let Some(pid) = pid_of(process) else {
                    return Some(format!("`{process}` was not running"));
                };
                let stop = matches!(fault.action, Action::Stop { .. });
                crate::child::signal_pid(pid, if stop { libc::SIGSTOP } else { libc::SIGKILL });
                watches.push(watch(process, pid, stop));
                None
            }
            Action::Crash { process, abort } => {
                let Some(pid) = pid_of(process) else {
                    return Some(format!("`{process}` was not running"));
                };
                let kind = if *abort {
                    FaultKind::Abort
                } else {
                    FaultKind::Panic
                };
                if let Err(e) = send(process, kind, 0, 0, 0) {
                    return Some(e);
                }
                watches.push(watch(process, pid, false));
                None
            }
            Action::Slow { process, stall_ms } => {
                if pid_of(process).is_none() {
                    return Some(format!("`{process}` was not running"));
                }
                if let Err(e) = send(process, FaultKind::Stall, *stall_ms, 0, 0) {
                    return Some(e);
                }
                aftermaths.push(Aftermath {
                    until_ns: now + u64::from(*stall_ms) * 1_000_000 + 1_000_000_000,
                    restarts_before: restarts.get(process).copied().unwrap_or(0),
                    process: Some(process.clone()),
                });
                None
            }
            Action::Sensor {
                process,
                fault,
                duration_ms,
                magnitude_mm,
                seed,
            } => send(
                process,
                sensor_kind(fault),
                *duration_ms,
                *magnitude_mm,
                *seed,
            )
            .err(),
            Action::Corrupt {
                topic,
                messages,
                seed,
            } => {
                let result = corrupt(node, topic, *messages, *seed);
                aftermaths.push(Aftermath {
                    until_ns: monotonic_ns() + 2_000_000_000,
                    restarts_before: restarts.values().sum(),
                    process: None,
                });
                result.err()
            }
            Action::Supervisor => {
                crate::child::signal_pid(supervisor_pid, libc::SIGKILL);
                None
            }
            Action::Kidnap {
                process,
                distance_mm,
                seed,
            } => send(process, FaultKind::Kidnap, 0, *distance_mm, *seed).err(),
        }
    }
}

/// The sensor fault named `fault` (`FaultKind::None` for a name that is none).
fn sensor_kind(fault: &str) -> FaultKind {
    [
        FaultKind::ScanDrop,
        FaultKind::ScanNan,
        FaultKind::PoseFreeze,
        FaultKind::PoseJump,
    ]
    .into_iter()
    .find(|k| k.to_string() == fault)
    .unwrap_or(FaultKind::None)
}

/// Publishes `messages` corrupted samples (drawn from `seed`) on `topic`, as a rogue
/// publisher would.
fn corrupt(node: &Node, topic: &str, messages: u32, seed: u64) -> Result<(), String> {
    let mut rogue = Rogue {
        node,
        messages,
        rng: StdRng::seed_from_u64(seed),
        result: Err("unknown topic".into()),
    };
    catalogue::visit_topic(topic, &mut rogue);
    rogue.result
}

/// Stops a `strata up` child: SIGINT (it stops its processes and cleans up), SIGKILL after 20 s.
fn stop_up(child: &mut Child) {
    crate::child::signal_pid(child.id(), libc::SIGINT);
    if wait_until(Duration::from_secs(20), || child.try_wait().ok().flatten()).is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// Cleans a prefix on drop, once no node is alive on it.
struct PrefixGuard(IoxConfig);

impl Drop for PrefixGuard {
    fn drop(&mut self) {
        wait_until(Duration::from_secs(5), || {
            iox::alive_nodes(&self.0).is_empty().then_some(())
        });
        if iox::alive_nodes(&self.0).is_empty() {
            iox::cleanup_dead_nodes(&self.0);
            let _ = iox::remove_all(&self.0);
        }
    }
}

/// Writes random bytes into a topic's messages (the corrupt fault).
struct Rogue<'n> {
    node: &'n Node,
    messages: u32,
    rng: StdRng,
    result: Result<(), String>,
}

impl TopicVisitor for Rogue<'_> {
    fn visit<T: catalogue::Message>(&mut self, topic: catalogue::Topic<T>) {
        let publisher = match self.node.publisher(topic) {
            Ok(p) => p,
            Err(e) => {
                self.result = Err(format!("rogue publisher on `{}`: {e}", topic.name));
                return;
            }
        };
        let mut bytes = vec![0u8; std::mem::size_of::<T>()];
        for _ in 0..self.messages {
            self.rng.fill(&mut bytes[..]);
            // SAFETY: every catalogue message is valid for any bit pattern (integers, floats,
            // byte arrays; enums, flags and lengths behind checked accessors).
            let _ = unsafe { publisher.publish_bytes(&bytes) };
            strata_runtime::clock::pause(Duration::from_millis(10));
        }
        self.result = Ok(());
    }
    fn visit_slice<H: catalogue::Message>(&mut self, topic: catalogue::SliceTopic<H, u8>) {
        self.result = Err(format!("`{}` is a slice topic; not corrupted", topic.name));
    }
}

/// Ground-truth counters across simulator lives (a restarted simulator counts from 0).
#[derive(Debug, Default)]
struct TruthSeen {
    last: Option<(u32, u32)>,
}

impl TruthSeen {
    fn add(&mut self, gt: &strata_interfaces::msg::GroundTruth, out: &mut Outcome) {
        let now = (gt.n_collisions, gt.n_collisions_while_stopped);
        let (m0, s0) = match self.last {
            Some((m, s)) if now.0 >= m && now.1 >= s => (m, s),
            // A new simulator (or the first sample): it counts from 0.
            _ => (0, 0),
        };
        out.collisions_moving += now.0 - m0;
        out.collisions_stopped += now.1 - s0;
        self.last = Some(now);
    }
}

fn all_running(h: &DeploymentHealth) -> bool {
    let ps = h.processes.as_slice().unwrap_or(&[]);
    !ps.is_empty()
        && ps
            .iter()
            .all(|p| p.state.get() == Ok(SupervisedState::Running))
}

fn pids_of(h: &DeploymentHealth) -> HashMap<String, u32> {
    h.processes
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .filter_map(|p| Some((p.process.as_str().ok()?.to_string(), p.pid)))
        .collect()
}

fn restarts_of(h: &DeploymentHealth) -> HashMap<String, u32> {
    h.processes
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .filter_map(|p| Some((p.process.as_str().ok()?.to_string(), p.n_restarts)))
        .collect()
}

fn rejected_of(h: &DeploymentHealth) -> u64 {
    h.processes
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|p| p.n_rejected)
        .sum()
}

fn state_of(h: &DeploymentHealth, process: &str) -> Option<SupervisedState> {
    h.processes
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .find(|p| p.process.as_str() == Ok(process))
        .and_then(|p| p.state.get().ok())
}

impl Stats {
    /// p50, p99 and max of `values` (ms).
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| (!v.is_empty()).then(|| strata_core::stats::percentile(&v, p));
        Self {
            n: v.len(),
            p50_ms: q(50.0),
            p99_ms: q(99.0),
            max_ms: v.last().copied(),
        }
    }
}
