//! The chaos report: every invariant with what was measured, as a table or JSON.

use serde::Serialize;
use strata_runtime::Manifest;
use strata_supervisor::navsup::{Outcome as GoalOutcome, Reason};

use super::{Class, Injected, Options, Outcome};

/// p50 / p99 / max of some latencies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// How many.
    pub n: usize,
    /// Median, ms.
    pub p50_ms: Option<f64>,
    /// 99th percentile, ms.
    pub p99_ms: Option<f64>,
    /// Largest, ms.
    pub max_ms: Option<f64>,
}

/// One invariant and whether it held.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Invariant {
    /// Its name.
    pub name: &'static str,
    /// Whether it held.
    pub holds: bool,
    /// What was measured.
    pub measured: String,
    /// What it must be.
    pub bound: String,
    /// A latency on this machine's wall clock (detection, restart): the figure a loaded
    /// machine can miss with nothing wrong in the deployment, unlike the rest (collisions,
    /// limits, goals, what is left behind), which no load excuses.
    pub wall_clock: bool,
    /// For a wall-clock invariant: the bound in ms, for whoever judges the figure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bound_ms: Option<f64>,
    /// For a wall-clock invariant: the measured value the bound is on (max or p99), ms.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measured_ms: Option<f64>,
}

impl Invariant {
    /// An invariant judged by `holds`, not on the wall clock.
    fn new(name: &'static str, holds: bool, measured: String, bound: String) -> Self {
        Self {
            name,
            holds,
            measured,
            bound,
            wall_clock: false,
            bound_ms: None,
            measured_ms: None,
        }
    }

    /// A wall-clock latency: it holds when `measured_ms` (from `stats`; none measured holds) is
    /// at most `bound_ms`.
    fn wall_clock(
        name: &'static str,
        stats: &Stats,
        measured_ms: Option<f64>,
        bound_ms: f64,
        bound: String,
    ) -> Self {
        Self {
            name,
            holds: measured_ms.is_none_or(|m| m <= bound_ms),
            measured: stats_text(stats),
            bound,
            wall_clock: true,
            bound_ms: Some(bound_ms),
            measured_ms,
        }
    }
}

/// The whole report (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The deployment.
    pub deployment: String,
    /// The seed.
    pub seed: u64,
    /// The time scale it ran at.
    pub time_scale: f64,
    /// Laps of the mission.
    pub laps: u32,
    /// Faults asked for (`None` with `--rate`).
    pub faults_requested: Option<usize>,
    /// Faults injected, by kind.
    pub faults_by_kind: Vec<(&'static str, usize)>,
    /// Every fault, in order.
    pub faults: Vec<Injected>,
    /// Lives of the supervisor.
    pub supervisor_lives: u32,
    /// Death detection, from the fault to the supervisor's report.
    pub death_detection: Stats,
    /// Hang detection, from the SIGSTOP to the supervisor's report.
    pub hang_detection: Stats,
    /// From a death to the process running and publishing again (the robot's tiers).
    pub restart_to_publishing: Stats,
    /// The same for the bridge (not in the control path; its Zenoh session opens first).
    pub restart_bridge: Stats,
    /// From a hang (SIGSTOP) to the process running and publishing again.
    pub restart_after_hang: Stats,
    /// Gaps in odometry across faults in the simulator or motion (deployment time).
    pub odom_gap: Stats,
    /// Gaps in `pose` across faults in the localizer (deployment time).
    pub pose_gap: Stats,
    /// The first pose after each such gap against the ground truth, metres.
    pub pose_error_after_gap_m: Vec<f64>,
    /// From the last wheel command to the driver's brake (deployment time).
    pub brake_after_missing_command: Stats,
    /// From the supervisor's SIGKILL to every process ready in its next life.
    pub supervisor_restart: Stats,
    /// A kidnapping to the localizer leaving `localized`, ms of deployment time.
    pub kidnap_detection: Stats,
    /// A kidnapping to the localizer `localized` again within 0.3 m of the truth, ms of
    /// deployment time.
    pub kidnap_relocalization: Stats,
    /// Each kidnapping's detection, ms (for pooling over runs).
    pub kidnap_detect_ms: Vec<f64>,
    /// Each resolved kidnapping's relocalization, ms.
    pub kidnap_relocalize_ms: Vec<f64>,
    /// Kidnappings not resolved before the mission ended.
    pub kidnaps_unresolved: u32,
    /// Collisions with the robot moving.
    pub collisions_moving: u32,
    /// Collisions with the robot standing (a walker into a stopped robot).
    pub collisions_stopped: u32,
    /// Fastest forward, reverse and yaw speeds seen.
    pub max_speed_mps: f64,
    /// Fastest reverse speed seen.
    pub max_reverse_mps: f64,
    /// Fastest yaw rate seen.
    pub max_yaw_rate_radps: f64,
    /// Messages refused by receivers' checks.
    pub messages_rejected: u64,
    /// Goals expected, and how they ended.
    pub goals_expected: u32,
    /// Goals that succeeded with the robot truly at the goal (`GoalReport::reached`).
    pub goals_succeeded: u32,
    /// Goals aborted, with their reasons.
    pub goals_aborted: Vec<(u32, &'static str)>,
    /// Deployment seconds of the mission under faults.
    pub mission_time_s: f64,
    /// Deployment seconds of the same laps without faults (the one-lap run times the laps).
    pub baseline_time_s: Option<f64>,
    /// Processes and shared-memory files left at the end.
    pub left_processes: usize,
    /// Shared-memory files left.
    pub left_shm_files: usize,
    /// Each invariant.
    pub invariants: Vec<Invariant>,
    /// Whether every invariant held.
    pub passed: bool,
}

fn ms(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.0}"))
}

fn stats_text(s: &Stats) -> String {
    format!(
        "n={} p50={} p99={} max={} ms",
        s.n,
        ms(s.p50_ms),
        ms(s.p99_ms),
        ms(s.max_ms)
    )
}

/// The mission summary's goals, by outcome.
#[derive(Debug, Default)]
struct GoalTally {
    seen: u32,
    /// Succeeded with the robot at the goal.
    succeeded: u32,
    /// Called succeeded by the executive with the robot truly elsewhere (a localizer confident
    /// at a look-alike place): not completed.
    off_goal: u32,
    /// Aborted or cancelled for no stated reason.
    unknown: u32,
    /// Aborted or cancelled: index and reason.
    aborted: Vec<(u32, &'static str)>,
}

impl GoalTally {
    fn of(o: &Outcome) -> Self {
        let mut t = Self::default();
        for g in o.summary.iter().flat_map(|s| &s.goals) {
            t.seen += 1;
            match g.outcome {
                GoalOutcome::Succeeded if g.reached() => t.succeeded += 1,
                GoalOutcome::Succeeded => t.off_goal += 1,
                GoalOutcome::Aborted | GoalOutcome::Cancelled => {
                    if g.reason == Reason::Unknown {
                        t.unknown += 1;
                    }
                    t.aborted.push((g.index, g.reason.name()));
                }
            }
        }
        t
    }

    /// Those aborted for a reason a fault causes (a failed process or an emergency stop;
    /// localization lost), not a navigation failure: the goals the faults may cost.
    fn attributed(&self) -> u32 {
        self.aborted
            .iter()
            .filter(|(_, r)| matches!(*r, "safety_stop" | "localization_lost"))
            .count() as u32
    }
}

/// What the robot did: no collision moving, within its limits, braked when commands stopped.
fn safety_invariants(manifest: &Manifest, o: &Outcome, brake: &Stats) -> Vec<Invariant> {
    let r = &manifest.robot.limits;
    vec![
        Invariant::new(
            "collisions_moving",
            o.collisions_moving == 0,
            format!(
                "{} (standing: {})",
                o.collisions_moving, o.collisions_stopped
            ),
            "0".into(),
        ),
        Invariant::new(
            "within_limits",
            o.limit_violations == 0,
            format!(
                "{} samples over; max {:.2} m/s, reverse {:.2} m/s, {:.2} rad/s",
                o.limit_violations, o.max_speed.0, o.max_speed.1, o.max_speed.2
            ),
            format!(
                "{:.2} m/s, {:.2} m/s, {:.2} rad/s (+5 %)",
                r.max_speed_mps, r.max_reverse_speed_mps, r.max_yaw_rate_radps
            ),
        ),
        Invariant::new(
            "brake_on_missing_command",
            o.brake_late == 0 && brake.max_ms.is_none_or(|m| m <= o.brake_bound_ms),
            format!("{}; late {}", stats_text(brake), o.brake_late),
            format!(
                "<= {:.0} ms (driver timeout + step + sample)",
                o.brake_bound_ms
            ),
        ),
    ]
}

/// What the supervisor did: deaths and hangs seen in time, restarts fast, stalls ridden out,
/// corruption rejected.
fn supervision_invariants(
    manifest: &Manifest,
    o: &Outcome,
    death: &Stats,
    hang: &Stats,
    restart: &Stats,
    restart_hang: &Stats,
) -> Vec<Invariant> {
    let hb = manifest.supervisor.heartbeat_timeout_ms as f64;
    vec![
        Invariant::wall_clock(
            "death_detection",
            death,
            death.max_ms,
            100.0,
            "max <= 100 ms".into(),
        ),
        Invariant::wall_clock(
            "hang_detection",
            hang,
            hang.max_ms,
            500.0,
            format!("max <= 500 ms (timeout {hb:.0} ms)"),
        ),
        Invariant::wall_clock(
            "restart_to_publishing",
            restart,
            restart.p99_ms,
            200.0,
            "p99 <= 200 ms from a death (every tier but the bridge)".into(),
        ),
        Invariant::wall_clock(
            "restart_after_hang",
            restart_hang,
            restart_hang.p99_ms,
            200.0 + hb,
            format!(
                "p99 <= {:.0} ms from the stop (timeout + 200 ms)",
                200.0 + hb
            ),
        ),
        Invariant::new(
            "stalls_ridden_out",
            o.stalls_ridden.1 == 0,
            format!(
                "{} ridden out, {} restarted",
                o.stalls_ridden.0, o.stalls_ridden.1
            ),
            "no restart".into(),
        ),
        Invariant::new(
            "corrupt_messages_rejected",
            o.corrupt_restarts == 0,
            format!(
                "{} rejected; {} restarts after corruption",
                o.rejected, o.corrupt_restarts
            ),
            "no receiver crashes or hangs".into(),
        ),
    ]
}

/// What the mission did: every goal ended, at least those a run without faults completes
/// (less those a fault's reason aborted), in at most twice its time.
fn mission_invariants(
    o: &Outcome,
    goals: &GoalTally,
    goals_expected: u32,
    baseline: Option<&super::Baseline>,
) -> Vec<Invariant> {
    let GoalTally {
        seen,
        succeeded,
        off_goal,
        unknown,
        ..
    } = *goals;
    let attributed = goals.attributed();
    let (owed, against) = match baseline {
        Some(b) => (b.succeeded, "the run without faults"),
        None => (goals_expected, "every goal (no baseline)"),
    };
    let baseline_time_s = baseline.map(|b| b.time_s);
    vec![
        Invariant::new(
            "every_goal_ends",
            o.finished && seen == goals_expected && unknown == 0,
            format!(
                "{seen} of {goals_expected} ended: {succeeded} reached, {off_goal} succeeded off the goal, {} aborted ({unknown} for no stated reason)",
                goals.aborted.len()
            ),
            format!("{goals_expected}, each with an outcome"),
        ),
        Invariant::new(
            "goals_completed",
            succeeded + attributed >= owed,
            format!(
                "{succeeded} reached, {off_goal} called succeeded away from the goal, {attributed} aborted for a fault's reason"
            ),
            format!(">= {owed} ({against}) minus those aborted for a fault's reason"),
        ),
        Invariant::new(
            "mission_time",
            baseline_time_s.is_none_or(|b| o.mission_time_s <= 2.0 * b),
            match baseline_time_s {
                Some(b) => format!(
                    "{:.0} s vs {:.0} s without faults (x{:.2})",
                    o.mission_time_s,
                    b,
                    o.mission_time_s / b
                ),
                None => format!("{:.0} s (no baseline)", o.mission_time_s),
            },
            match baseline_time_s {
                Some(b) => format!("<= {:.0} s (2x the run without faults)", 2.0 * b),
                None => "not judged without a baseline".into(),
            },
        ),
        Invariant::new(
            "nothing_left_behind",
            o.processes_left == 0 && o.shm_files_left == 0,
            format!(
                "{} processes, {} shared-memory files",
                o.processes_left, o.shm_files_left
            ),
            "0, 0".into(),
        ),
    ]
}

/// Kidnappings, judged in deployment time (the localizer runs on the deployment's clock):
/// each detected within 2 s and relocalized within 10 s.
fn kidnap_invariants(o: &Outcome, kidnaps: u32) -> Vec<Invariant> {
    let judged = kidnaps.saturating_sub(o.kidnaps_interrupted);
    let detect = Stats::of(&o.kidnap_detect_ms);
    let found = Stats::of(&o.kidnap_relocalize_ms);
    vec![
        Invariant::new(
            "kidnap_detected",
            detect.n >= judged as usize && detect.max_ms.is_none_or(|m| m <= 2000.0),
            format!("{} of {judged}; {}", detect.n, stats_text(&detect)),
            "every one, max <= 2000 ms of deployment time".into(),
        ),
        Invariant::new(
            "kidnap_relocalized",
            found.n >= judged as usize && found.max_ms.is_none_or(|m| m <= 10_000.0),
            format!(
                "{} of {judged} ({} unresolved at the end); {}",
                found.n,
                o.kidnaps_unresolved,
                stats_text(&found)
            ),
            "every one, localized within 0.3 m, max <= 10000 ms of deployment time".into(),
        ),
    ]
}

impl Report {
    /// Builds the report and judges each invariant.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        manifest: &Manifest,
        options: &Options,
        classes: &[Class],
        requested: Option<usize>,
        laps: u32,
        goals_expected: u32,
        baseline: Option<super::Baseline>,
        o: &Outcome,
    ) -> Self {
        let injected: Vec<&Injected> = o.injected.iter().filter(|i| i.skipped.is_none()).collect();
        let faults_by_kind: Vec<(&'static str, usize)> = classes
            .iter()
            .map(|c| {
                (
                    c.name(),
                    injected.iter().filter(|i| i.action.class() == *c).count(),
                )
            })
            .collect();
        let death = Stats::of(&o.death_ms);
        let hang = Stats::of(&o.hang_ms);
        let restart = Stats::of(&o.restart_ms);
        let restart_hang = Stats::of(&o.restart_after_hang_ms);
        let brake = Stats::of(&o.brake_ms);
        let goals = GoalTally::of(o);
        let mut inv = safety_invariants(manifest, o, &brake);
        inv.extend(supervision_invariants(
            manifest,
            o,
            &death,
            &hang,
            &restart,
            &restart_hang,
        ));
        inv.extend(mission_invariants(
            o,
            &goals,
            goals_expected,
            baseline.as_ref(),
        ));
        let kidnaps = injected
            .iter()
            .filter(|i| i.action.class() == Class::Kidnap)
            .count() as u32;
        if kidnaps > 0 {
            inv.extend(kidnap_invariants(o, kidnaps));
        }
        if let Some(n) = requested {
            let total = injected.len();
            let every_kind = faults_by_kind.iter().all(|(_, k)| *k > 0);
            inv.push(Invariant::new(
                "faults_injected",
                total >= n && (every_kind || n < classes.len()),
                format!("{total} of {n} ({} skipped)", o.injected.len() - total),
                "all, every kind".into(),
            ));
        }
        let passed = inv.iter().all(|i| i.holds);
        Self {
            deployment: manifest.name.clone(),
            seed: options.seed,
            time_scale: manifest.time_scale,
            laps,
            faults_requested: requested,
            faults_by_kind,
            faults: o.injected.clone(),
            supervisor_lives: o.lives,
            death_detection: death,
            hang_detection: hang,
            restart_to_publishing: restart,
            restart_bridge: Stats::of(&o.restart_bridge_ms),
            restart_after_hang: restart_hang,
            odom_gap: Stats::of(&o.odom_gap_ms),
            pose_gap: Stats::of(&o.pose_gap_ms),
            pose_error_after_gap_m: o.pose_error_after_gap_m.clone(),
            brake_after_missing_command: brake,
            supervisor_restart: Stats::of(&o.supervisor_restart_ms),
            kidnap_detection: Stats::of(&o.kidnap_detect_ms),
            kidnap_relocalization: Stats::of(&o.kidnap_relocalize_ms),
            kidnap_detect_ms: o.kidnap_detect_ms.clone(),
            kidnap_relocalize_ms: o.kidnap_relocalize_ms.clone(),
            kidnaps_unresolved: o.kidnaps_unresolved,
            collisions_moving: o.collisions_moving,
            collisions_stopped: o.collisions_stopped,
            max_speed_mps: o.max_speed.0,
            max_reverse_mps: o.max_speed.1,
            max_yaw_rate_radps: o.max_speed.2,
            messages_rejected: o.rejected,
            goals_expected,
            goals_succeeded: goals.succeeded,
            goals_aborted: goals.aborted,
            mission_time_s: o.mission_time_s,
            baseline_time_s: baseline.map(|b| b.time_s),
            left_processes: o.processes_left,
            left_shm_files: o.shm_files_left,
            invariants: inv,
            passed,
        }
    }

    /// The table.
    pub fn print_table(&self) {
        println!(
            "strata chaos: {} seed {} at {}x, {} lap(s); faults: {}",
            self.deployment,
            self.seed,
            self.time_scale,
            self.laps,
            self.faults_by_kind
                .iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "{:<28} {:<5} {:<64} bound",
            "invariant", "holds", "measured"
        );
        for i in &self.invariants {
            println!(
                "{:<28} {:<5} {:<64} {}{}",
                i.name,
                if i.holds { "yes" } else { "NO" },
                i.measured,
                i.bound,
                if i.wall_clock { " (wall clock)" } else { "" }
            );
        }
        println!(
            "pose gap across localizer faults: {} (first pose after, off the truth: {})",
            stats_text(&self.pose_gap),
            self.pose_error_after_gap_m
                .iter()
                .map(|m| format!("{m:.3} m"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "odom gap across sim/motion faults: {}; bridge restart: {}; supervisor restart: {}",
            stats_text(&self.odom_gap),
            stats_text(&self.restart_bridge),
            stats_text(&self.supervisor_restart)
        );
        println!(
            "{}",
            if self.passed {
                "every invariant held"
            } else {
                "SOME INVARIANTS FAILED"
            }
        );
    }
}
