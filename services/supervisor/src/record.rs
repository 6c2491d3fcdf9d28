//! The mission's record: what the supervisor writes down about each goal for the summary of
//! `strata up --exit-when-done` and for `--plot` — its outcome, time, distance driven, closest
//! approach, replans, planners and local methods — from the simulator's ground truth, which
//! navigation never reads, and what the navigation duty tells it. It decides nothing: the
//! decisions are [`crate::navsup`]'s.
//!
//! The record is kept in the state folder, so that a mission resumed after the supervisor died
//! gets a summary covering every life.

use serde::{Deserialize, Serialize};
use strata_interfaces::catalogue::{GROUND_TRUTH, POSE};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{AbortReason, GroundTruth, MissionState, PoseEstimate};
use strata_runtime::{Node, Subscriber};

use crate::pose_error::{PoseErrorSummary, PoseErrors};
use crate::replan::Trigger;

/// How a goal ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Reached.
    Succeeded,
    /// Given up; the report's reason says why.
    Aborted,
    /// Cancelled by a command.
    Cancelled,
}

impl Outcome {
    /// The outcome a terminal mission state stands for (`None` while the goal runs).
    pub fn of(state: MissionState) -> Option<Self> {
        match state {
            MissionState::Succeeded => Some(Outcome::Succeeded),
            MissionState::Aborted => Some(Outcome::Aborted),
            MissionState::Cancelled => Some(Outcome::Cancelled),
            _ => None,
        }
    }

    /// Its name in the summary.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Succeeded => "succeeded",
            Outcome::Aborted => "aborted",
            Outcome::Cancelled => "cancelled",
        }
    }
}

/// Why a goal was aborted, in the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// Not aborted.
    None,
    /// The planner found no path.
    NoPath,
    /// Stuck after recovery.
    Stuck,
    /// The goal timed out.
    Timeout,
    /// Outside the map or in an obstacle.
    InvalidGoal,
    /// An emergency stop or a failed process stopped the mission.
    SafetyStop,
    /// Localization stayed lost longer than the budget.
    LocalizationLost,
    /// The goal's end was not seen (the executive restarted meanwhile), or its status was
    /// unreadable.
    Unknown,
}

impl Reason {
    /// The reason an `abort_reason` field holds; an unreadable one is [`Reason::Unknown`].
    pub fn of<E>(reason: Result<AbortReason, E>) -> Self {
        match reason {
            Ok(AbortReason::None) => Reason::None,
            Ok(AbortReason::NoPath) => Reason::NoPath,
            Ok(AbortReason::Stuck) => Reason::Stuck,
            Ok(AbortReason::Timeout) => Reason::Timeout,
            Ok(AbortReason::InvalidGoal) => Reason::InvalidGoal,
            Ok(AbortReason::SafetyStop) => Reason::SafetyStop,
            Ok(AbortReason::LocalizationLost) => Reason::LocalizationLost,
            Err(_) => Reason::Unknown,
        }
    }

    /// Its name in the summary.
    pub fn name(self) -> &'static str {
        match self {
            Reason::None => "none",
            Reason::NoPath => "no_path",
            Reason::Stuck => "stuck",
            Reason::Timeout => "timeout",
            Reason::InvalidGoal => "invalid_goal",
            Reason::SafetyStop => "safety_stop",
            Reason::LocalizationLost => "localization_lost",
            Reason::Unknown => "unknown",
        }
    }
}

/// How long one replan took, deployment time (at time scale 1, wall time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplanTiming {
    /// What asked for it: `blocked`, `no_progress` or `deviation`.
    pub trigger: String,
    /// When the supervisor decided to replan, deployment seconds.
    pub at_s: f64,
    /// From an appearing obstacle's appearance (the simulator's ground truth) to behaviors'
    /// first blockage report, ms; null when no obstacle had appeared before it.
    pub appeared_to_report_ms: Option<f64>,
    /// From behaviors' first blockage report to the supervisor's decision (the blockage
    /// confirmed: behaviors' and the rules' debounce), ms.
    pub report_to_decision_ms: Option<f64>,
    /// The planner's compute time for the new path, ms.
    pub compute_ms: Option<f64>,
    /// From the decision to behaviors' first command on the new path, ms: the confirmed
    /// blockage to the robot on its new path.
    pub decision_to_new_path_ms: Option<f64>,
}

impl ReplanTiming {
    fn new(trigger: Trigger, at_s: f64) -> Self {
        Self {
            trigger: match trigger {
                Trigger::Blocked => "blocked",
                Trigger::NoProgress => "no_progress",
                Trigger::Deviation => "deviation",
            }
            .to_string(),
            at_s,
            appeared_to_report_ms: None,
            report_to_decision_ms: None,
            compute_ms: None,
            decision_to_new_path_ms: None,
        }
    }
}

/// One goal's line in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalReport {
    /// Index in the mission.
    pub index: u32,
    /// How it ended.
    pub outcome: Outcome,
    /// Why it was aborted (`none` otherwise).
    pub reason: Reason,
    /// Deployment seconds from its start to its end.
    pub time_s: f64,
    /// Distance driven, metres (ground truth).
    pub path_length_m: f64,
    /// Smallest clearance between the footprint and any obstacle, metres (ground truth; null
    /// in JSON when none was seen).
    #[serde(deserialize_with = "nan_if_null")]
    pub min_clearance_m: f64,
    /// Replans it needed.
    pub replans: u32,
    /// The replans the supervisor asked for, by trigger.
    pub replan_triggers: ReplanTriggers,
    /// Each replan's latencies, in order.
    #[serde(default)]
    pub replan_timings: Vec<ReplanTiming>,
    /// The planners whose paths it followed, in order of first use.
    pub planners: Vec<String>,
    /// The local methods behaviors drove it with, in order of first use.
    pub local_methods: Vec<String>,
    /// Where the robot truly was when the goal ended: its distance to the goal (the end of the
    /// goal's first path), metres (ground truth; null in JSON when the goal had no path). A
    /// goal the executive calls succeeded on a wrong pose ends far off.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub end_error_m: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// JSON has no NaN: serde_json writes it as null, and this reads null back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Replans asked for, by trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ReplanTriggers {
    /// The path was blocked.
    pub blocked: u32,
    /// No progress along the path.
    pub no_progress: u32,
    /// The robot left the path.
    pub deviation: u32,
}

/// The mission summary `strata up --exit-when-done` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionSummary {
    /// Goals in order.
    pub goals: Vec<GoalReport>,
    /// Collisions in which the robot moved (ground truth).
    pub collisions: u32,
    /// Collisions in which a walker ran into the standing robot (ground truth).
    #[serde(default)]
    pub collisions_while_stopped: u32,
    /// Smallest clearance between the footprint and any walker (a world's mover), metres
    /// (ground truth; null without walkers).
    #[serde(default)]
    pub min_walker_clearance_m: Option<f64>,
    /// The error of the pose navigation used (`pose`, the localizer's or the simulator's
    /// oracle) against the ground truth at each estimate's stamp, in this supervisor's life
    /// (null before any estimate was compared).
    #[serde(default)]
    pub pose_error: Option<PoseErrorSummary>,
}

/// A goal the executive calls succeeded counts only if the robot truly ended within this of it,
/// metres: a goal reached on a wrong pose (a corridor's mirror image) is no success.
pub const END_ERROR_BOUND_M: f64 = 1.0;

impl GoalReport {
    /// It succeeded, and the robot truly ended at the goal (within [`END_ERROR_BOUND_M`]; a
    /// goal whose end was not measured counts on the executive's word).
    pub fn reached(&self) -> bool {
        self.outcome == Outcome::Succeeded
            && (self.end_error_m.is_nan() || self.end_error_m <= END_ERROR_BOUND_M)
    }
}

impl MissionSummary {
    /// Every goal succeeded with the robot truly at it, and nothing was hit.
    pub fn success(&self) -> bool {
        self.collisions == 0 && self.goals.iter().all(GoalReport::reached)
    }
}

/// What `--plot` draws.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// Every path planned, in order.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// The driven trajectory (ground truth).
    pub trajectory: Vec<(f64, f64)>,
    /// Goals as they started.
    pub goals: Vec<(f64, f64)>,
    /// Where the robot was (its pose estimate) when a replan was asked for.
    pub replans: Vec<(f64, f64)>,
    /// Deployment time of the last ground truth, seconds.
    pub end_s: f64,
}

/// The record half of the goal under way.
#[derive(Debug, Clone)]
struct GoalLog {
    index: u32,
    started_s: f64,
    driven_m: f64,
    min_clearance_m: f64,
    triggers: ReplanTriggers,
    timings: Vec<ReplanTiming>,
    /// The replan under way: the plan it made, once answered.
    replan_plan_id: Option<u64>,
    planners: Vec<&'static str>,
    methods: Vec<&'static str>,
}

fn note(list: &mut Vec<&'static str>, name: &'static str) {
    if !list.contains(&name) {
        list.push(name);
    }
}

/// The mission's record, across the lives of the supervisor.
pub struct MissionRecord {
    truth: Subscriber<GroundTruth>,
    /// The pose navigation used, judged against the ground truth.
    poses: Subscriber<PoseEstimate>,
    pose_errors: PoseErrors,
    last_truth: Option<GroundTruth>,
    /// Collisions counted by simulators that have since restarted (each counts from 0).
    collisions_of_past_sims: u32,
    /// The same for collisions with the robot standing.
    stopped_collisions_of_past_sims: u32,
    /// Smallest walker clearance any simulator reported.
    min_walker_clearance_m: f64,
    goal: Option<GoalLog>,
    reports: Vec<GoalReport>,
    /// What earlier lives of the deployment recorded (after its supervisor died), and where
    /// this life keeps its own record for the next.
    earlier: MissionSummary,
    file: Option<std::path::PathBuf>,
    recorded: Option<MissionSummary>,
    track: Track,
}

impl MissionRecord {
    /// Opens the ground truth on `node`. With `file`, the record is kept there and an earlier
    /// life's record for the mission being resumed is carried on.
    pub fn open(node: &Node, file: Option<std::path::PathBuf>) -> anyhow::Result<Self> {
        let earlier = file
            .as_deref()
            .and_then(earlier_lives)
            .unwrap_or(MissionSummary {
                goals: Vec::new(),
                collisions: 0,
                collisions_while_stopped: 0,
                min_walker_clearance_m: None,
                pose_error: None,
            });
        Ok(Self {
            truth: node.subscriber(GROUND_TRUTH)?,
            poses: node.subscriber(POSE)?,
            pose_errors: PoseErrors::default(),
            last_truth: None,
            collisions_of_past_sims: 0,
            stopped_collisions_of_past_sims: 0,
            min_walker_clearance_m: f64::INFINITY,
            goal: None,
            reports: Vec::new(),
            earlier,
            file,
            recorded: None,
            track: Track::default(),
        })
    }

    /// Reads the ground truth that came since: distance, clearance, trajectory, collisions.
    pub fn read_truth(&mut self) {
        while let Ok(Some(t)) = self.truth.receive() {
            let here = (t.pose.x_m, t.pose.y_m);
            if let Some(g) = self.goal.as_mut() {
                if let Some(prev) = self.last_truth {
                    let step = (here.0 - prev.pose.x_m).hypot(here.1 - prev.pose.y_m);
                    // More than a metre between two samples is a restarted simulator putting
                    // the robot back at its start, not driving.
                    if step < 1.0 {
                        g.driven_m += step;
                    }
                }
                g.min_clearance_m = g.min_clearance_m.min(t.clearance_m);
                if self
                    .track
                    .trajectory
                    .last()
                    .is_none_or(|l| (l.0 - here.0).hypot(l.1 - here.1) > 0.02)
                {
                    self.track.trajectory.push(here);
                }
            }
            self.track.end_s = t.header.stamp_ns as f64 * 1e-9;
            if let Some(prev) = self.last_truth.filter(|p| {
                t.n_collisions < p.n_collisions
                    || t.n_collisions_while_stopped < p.n_collisions_while_stopped
            }) {
                // A restarted simulator counts from 0 again: keep what the last one counted.
                self.collisions_of_past_sims += prev.n_collisions;
                self.stopped_collisions_of_past_sims += prev.n_collisions_while_stopped;
            }
            self.min_walker_clearance_m = self.min_walker_clearance_m.min(t.min_mover_clearance_m);
            self.last_truth = Some(t);
            self.pose_errors.truth(t.header.stamp_ns, t.pose);
        }
        while let Ok(Some(p)) = self.poses.receive() {
            if p.check().is_ok() {
                self.pose_errors.estimate(p.header.stamp_ns, p.pose);
            }
        }
    }

    /// Whether goal `index` has its line already.
    pub fn has_report(&self, index: u32) -> bool {
        self.reports.iter().any(|r| r.index == index)
    }

    /// Goal `index` started at `now_s`.
    pub fn goal_started(&mut self, index: u32, now_s: f64) {
        self.goal = Some(GoalLog {
            index,
            started_s: now_s,
            driven_m: 0.0,
            min_clearance_m: f64::INFINITY,
            triggers: ReplanTriggers::default(),
            timings: Vec::new(),
            replan_plan_id: None,
            planners: Vec::new(),
            methods: Vec::new(),
        });
    }

    /// The goal under way ended at `now_s`; `goal` is where it was (none: it had no path).
    pub fn goal_ended(
        &mut self,
        now_s: f64,
        outcome: Outcome,
        reason: Reason,
        replans: u32,
        goal: Option<(f64, f64)>,
    ) {
        let Some(g) = self.goal.take() else {
            return;
        };
        let end_error_m = match (goal, self.last_truth) {
            (Some((x, y)), Some(t)) => (t.pose.x_m - x).hypot(t.pose.y_m - y),
            _ => f64::NAN,
        };
        self.reports.push(GoalReport {
            index: g.index,
            outcome,
            reason,
            time_s: now_s - g.started_s,
            path_length_m: g.driven_m,
            min_clearance_m: g.min_clearance_m,
            replans,
            replan_triggers: g.triggers,
            replan_timings: g.timings,
            planners: g.planners.iter().map(|s| s.to_string()).collect(),
            local_methods: g.methods.iter().map(|s| s.to_string()).collect(),
            end_error_m,
        });
    }

    /// Goal `index` ended before it was seen running (aborted at once).
    pub fn goal_ended_unseen(
        &mut self,
        index: u32,
        outcome: Outcome,
        reason: Reason,
        replans: u32,
    ) {
        self.reports.push(GoalReport {
            index,
            outcome,
            reason,
            time_s: 0.0,
            path_length_m: 0.0,
            min_clearance_m: self.last_truth.map_or(f64::NAN, |t| t.clearance_m),
            replans,
            replan_triggers: ReplanTriggers::default(),
            replan_timings: Vec::new(),
            planners: Vec::new(),
            local_methods: Vec::new(),
            end_error_m: f64::NAN,
        });
    }

    /// A path for the goal under way: its points, whether it is the goal's first, and the
    /// planner that made it.
    pub fn path_planned(
        &mut self,
        points: Vec<(f64, f64)>,
        first: bool,
        planner: Option<&'static str>,
    ) {
        if first {
            if let Some(&g) = points.last() {
                self.track.goals.push(g);
            }
        }
        if let (Some(g), Some(name)) = (self.goal.as_mut(), planner) {
            note(&mut g.planners, name);
        }
        self.track.paths.push(points);
    }

    /// A replan was asked for by `trigger`, with the robot (its estimate) at `at`.
    /// A replan asked for at `now_s` with the robot at `at`; `reported_s` is when behaviors
    /// first reported the blockage it confirms (for a blockage).
    pub fn replan_asked(
        &mut self,
        trigger: Trigger,
        at: (f64, f64),
        now_s: f64,
        reported_s: Option<f64>,
    ) {
        self.track.replans.push(at);
        let appeared_s = self
            .last_truth
            .map(|t| t.appeared_ns)
            .filter(|&ns| ns > 0)
            .map(|ns| ns as f64 * 1e-9);
        if let Some(g) = self.goal.as_mut() {
            let t = &mut g.triggers;
            match trigger {
                Trigger::Blocked => t.blocked += 1,
                Trigger::NoProgress => t.no_progress += 1,
                Trigger::Deviation => t.deviation += 1,
            }
            let mut timing = ReplanTiming::new(trigger, now_s);
            if let Some(r) = reported_s {
                timing.report_to_decision_ms = Some((now_s - r) * 1e3);
                // An obstacle that appeared during this goal, before the report.
                timing.appeared_to_report_ms = appeared_s
                    .filter(|&a| a >= g.started_s && a <= r)
                    .map(|a| (r - a) * 1e3);
            }
            g.timings.push(timing);
            g.replan_plan_id = None;
        }
    }

    /// The replan under way was answered with plan `plan_id`, computed in `compute_us`.
    pub fn replan_answered(&mut self, plan_id: u64, compute_us: u64) {
        if let Some(g) = self.goal.as_mut() {
            if let Some(t) = g.timings.last_mut() {
                t.compute_ms = Some(compute_us as f64 * 1e-3);
                g.replan_plan_id = Some(plan_id);
            }
        }
    }

    /// Behaviors followed plan `plan_id` in its cycle at `stamp_s`.
    pub fn plan_followed(&mut self, plan_id: u64, stamp_s: f64) {
        if let Some(g) = self.goal.as_mut() {
            if g.replan_plan_id == Some(plan_id) {
                g.replan_plan_id = None;
                if let Some(t) = g.timings.last_mut() {
                    t.decision_to_new_path_ms = Some((stamp_s - t.at_s) * 1e3);
                }
            }
        }
    }

    /// Behaviors drove the goal under way with local method `name`.
    pub fn method_used(&mut self, name: &'static str) {
        if let Some(g) = self.goal.as_mut() {
            note(&mut g.methods, name);
        }
    }

    /// The summary so far, for a mission of `n_goals`. Goals never seen running (cancelled
    /// while queued) are listed as cancelled.
    pub fn summary(&self, n_goals: u32) -> MissionSummary {
        let mut goals = self.recorded_goals();
        for index in 0..n_goals {
            if !goals.iter().any(|g| g.index == index) {
                goals.push(GoalReport {
                    index,
                    outcome: Outcome::Cancelled,
                    reason: Reason::None,
                    time_s: 0.0,
                    path_length_m: 0.0,
                    min_clearance_m: f64::NAN,
                    replans: 0,
                    replan_triggers: ReplanTriggers::default(),
                    replan_timings: Vec::new(),
                    planners: Vec::new(),
                    local_methods: Vec::new(),
                    end_error_m: f64::NAN,
                });
            }
        }
        goals.sort_by_key(|g| g.index);
        MissionSummary {
            goals,
            collisions: self.collisions(),
            collisions_while_stopped: self.collisions_while_stopped(),
            min_walker_clearance_m: self.min_walker_clearance(),
            pose_error: self.pose_errors.summary(),
        }
    }

    /// The goals that ended, in this life and the earlier ones (a goal this life saw end
    /// replaces an earlier life's line for it).
    fn recorded_goals(&self) -> Vec<GoalReport> {
        let mut goals: Vec<GoalReport> = self
            .earlier
            .goals
            .iter()
            .filter(|e| !self.has_report(e.index))
            .cloned()
            .collect();
        goals.extend(self.reports.iter().cloned());
        goals
    }

    fn collisions(&self) -> u32 {
        self.earlier.collisions
            + self.collisions_of_past_sims
            + self.last_truth.map_or(0, |t| t.n_collisions)
    }

    fn collisions_while_stopped(&self) -> u32 {
        self.earlier.collisions_while_stopped
            + self.stopped_collisions_of_past_sims
            + self.last_truth.map_or(0, |t| t.n_collisions_while_stopped)
    }

    /// The smallest walker clearance in this life and the earlier ones (`None` without walkers:
    /// the simulator reports `f64::MAX`).
    fn min_walker_clearance(&self) -> Option<f64> {
        let here = (self.min_walker_clearance_m < 1e300).then_some(self.min_walker_clearance_m);
        match (here, self.earlier.min_walker_clearance_m) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Writes the record when it changed (a goal ended, a collision).
    pub fn keep(&mut self) {
        let Some(path) = &self.file else {
            return;
        };
        let now = MissionSummary {
            goals: self.recorded_goals(),
            collisions: self.collisions(),
            collisions_while_stopped: self.collisions_while_stopped(),
            min_walker_clearance_m: self.min_walker_clearance(),
            // Each life judges its own poses; the file keeps goals and collisions.
            pose_error: None,
        };
        if self.recorded.as_ref() == Some(&now) {
            return;
        }
        let bytes = serde_json::to_vec_pretty(&now).unwrap_or_default();
        match strata_runtime::state::write_atomic(path, &bytes) {
            Ok(()) => self.recorded = Some(now),
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "mission record not written");
                // Not retried before the next change.
                self.recorded = Some(now);
            }
        }
    }

    /// What `--plot` draws.
    pub fn track(&self) -> &Track {
        &self.track
    }
}

/// The record an earlier life of the deployment left at `path`, if the mission it belongs to is
/// being resumed (its journal is still there); a record without a journal is stale and removed.
fn earlier_lives(path: &std::path::Path) -> Option<MissionSummary> {
    let bytes = std::fs::read(path).ok()?;
    let journal = path.with_file_name(strata_runtime::state::MISSION_JOURNAL);
    if !journal.exists() {
        let _ = std::fs::remove_file(path);
        return None;
    }
    match serde_json::from_slice::<MissionSummary>(&bytes) {
        Ok(summary) => {
            tracing::info!(
                goals = summary.goals.len(),
                collisions = summary.collisions,
                "carrying on the mission record of an earlier life"
            );
            Some(summary)
        }
        Err(e) => {
            tracing::warn!(path = %path.display(), error = %e, "mission record unreadable; set aside");
            let _ = strata_runtime::state::set_aside(path);
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn succeeded(end_error_m: f64) -> GoalReport {
        GoalReport {
            index: 0,
            outcome: Outcome::Succeeded,
            reason: Reason::None,
            time_s: 10.0,
            path_length_m: 5.0,
            min_clearance_m: 0.3,
            replans: 0,
            replan_triggers: ReplanTriggers::default(),
            replan_timings: Vec::new(),
            planners: Vec::new(),
            local_methods: Vec::new(),
            end_error_m,
        }
    }

    #[test]
    fn a_goal_reached_on_a_wrong_pose_is_no_success() {
        assert!(succeeded(0.12).reached());
        assert!(succeeded(END_ERROR_BOUND_M).reached());
        // A corridor's mirror image: the executive saw the goal, the robot was 11.8 m off.
        assert!(!succeeded(11.8).reached());
        // Not measured (no truth, no path): the executive's word.
        assert!(succeeded(f64::NAN).reached());
        let aborted = GoalReport {
            outcome: Outcome::Aborted,
            ..succeeded(0.0)
        };
        assert!(!aborted.reached());
    }

    #[test]
    fn the_end_error_reads_back_from_json_and_from_records_without_it() {
        let json = serde_json::to_value(succeeded(f64::NAN)).unwrap();
        assert!(json["end_error_m"].is_null());
        let back: GoalReport = serde_json::from_value(json.clone()).unwrap();
        assert!(back.end_error_m.is_nan());
        let mut old = json;
        old.as_object_mut().unwrap().remove("end_error_m");
        let back: GoalReport = serde_json::from_value(old).unwrap();
        assert!(back.end_error_m.is_nan() && back.reached());
    }
}
