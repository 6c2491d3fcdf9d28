//! The supervisor's navigation duty (docs/design.md, docs/replanning.md): it runs the replanning
//! rules ([`ReplanRules`]) on what behaviors, the executive and the planner publish; asks the
//! planner for a new path from the current pose when the path is blocked (with the blockage
//! marked), there is no progress or the robot left the path; tells the executive to recover
//! when the replanning budget is spent and to abort when planning or recovery fails.
//!
//! What it decides is written down by [`MissionRecord`] (the summary, the plot), which alone
//! reads the simulator's ground truth; no decision here depends on it.

use crate::duty::{Duty, Progress};
use crate::record::MissionRecord;
pub use crate::record::{GoalReport, MissionSummary, Outcome, Reason, ReplanTriggers, Track};
use crate::replan::{Decision, Failure, Observation, ReplanConfig, ReplanRules, Trigger};
use strata_core::polyline::distance_to_path;
use strata_interfaces::catalogue::{
    BEHAVIOR_STATUS, LOCALIZATION_STATUS, MAP, MISSION_STATUS, NAVIGATION_EVENTS, PATH, PLAN, POSE,
};
use strata_interfaces::msg::{
    AbortReason, BehaviorKind, BehaviorState, BehaviorStatus, Cell, GridInfo, LocalMethod,
    LocalizationStatus, MissionState, MissionStatus, NavigationAction, NavigationEvent, Path,
    PlanFailure, PlanReason, PlanRequest, PlanResponse, PlannerKind, Point2D, Pose2D,
};
use strata_interfaces::{EnumField, IntEnum};
use strata_runtime::node::{PendingRequest, SliceSubscriber};
use strata_runtime::{Node, Publisher, Subscriber};

struct Active {
    goal_id: u64,
    goal: Pose2D,
    started_s: f64,
    recovering: bool,
    plan_ids: Vec<u64>,
    path: Vec<(f64, f64)>,
    replans: u32,
    done: bool,
    n_succeeded_before: u32,
}

/// The navigation supervisor's state and ports.
pub struct NavSupervisor {
    rules: ReplanRules,
    behavior: Subscriber<BehaviorStatus>,
    mission: Subscriber<MissionStatus>,
    poses: Subscriber<strata_interfaces::msg::PoseEstimate>,
    localization: Subscriber<LocalizationStatus>,
    /// Since when localization has not trusted the pose (deployment seconds).
    untrusted_since_s: Option<f64>,
    paths: Subscriber<Path>,
    map: SliceSubscriber<GridInfo>,
    planner: strata_runtime::node::Client<PlanRequest, PlanResponse>,
    events: Publisher<NavigationEvent>,
    frame: Option<GridInfo>,
    active: Option<Active>,
    pending: Option<(PendingRequest<PlanRequest, PlanResponse>, u32)>,
    last_status: Option<BehaviorStatus>,
    /// When behaviors first reported the current blockage (deployment seconds).
    blocked_since_s: Option<f64>,
    pose: Option<Pose2D>,
    last_eval_s: f64,
    /// What happened, for the summary and plot.
    record: MissionRecord,
    n_goals: u32,
    mission_done: bool,
    /// The newest path for a goal not yet seen running (the planner answered before the
    /// mission status told of the goal), taken once it is.
    early_path: Option<Box<Path>>,
}

/// The cells of `frame` within `radius_m` of `centre`, nearest first, at most `max`.
///
/// The work is bounded whatever the radius and centre (they come from another process): only
/// the square that can hold the `max` nearest cells, clipped to the grid, is visited.
pub fn cells_around(frame: &GridInfo, centre: Point2D, radius_m: f64, max: usize) -> Vec<Cell> {
    let res = frame.resolution_m;
    if !(res > 0.0
        && radius_m.is_finite()
        && radius_m >= 0.0
        && centre.x_m.is_finite()
        && centre.y_m.is_finite())
    {
        return Vec::new();
    }
    // A disc of n cells' radius holds about π n² cells: past that the nearest `max` are found.
    let span = ((max as f64 / std::f64::consts::PI).sqrt().ceil() as i64).saturating_add(2);
    let n = ((radius_m / res).ceil() as i64).min(span);
    // Saturating casts: a centre far outside the grid clips to an empty range below.
    let c0 = ((centre.x_m - frame.origin.x_m) / res).floor() as i64;
    let r0 = ((centre.y_m - frame.origin.y_m) / res).floor() as i64;
    let (c_lo, c_hi) = (
        c0.saturating_sub(n).max(0),
        c0.saturating_add(n).min(i64::from(frame.width_cells) - 1),
    );
    let (r_lo, r_hi) = (
        r0.saturating_sub(n).max(0),
        r0.saturating_add(n).min(i64::from(frame.height_cells) - 1),
    );
    let mut cells = Vec::new();
    for r in r_lo..=r_hi {
        for c in c_lo..=c_hi {
            let (dc, dr) = ((c - c0) as f64, (r - r0) as f64);
            let d = dc.hypot(dr) * res;
            if d <= radius_m {
                cells.push((
                    d,
                    Cell {
                        col: c as i32,
                        row: r as i32,
                    },
                ));
            }
        }
    }
    cells.sort_by(|a, b| a.0.total_cmp(&b.0));
    cells.into_iter().take(max).map(|(_, c)| c).collect()
}

fn abort_reason(f: Failure) -> AbortReason {
    match f {
        Failure::NoPath => AbortReason::NoPath,
        Failure::Stuck => AbortReason::Stuck,
        Failure::Timeout => AbortReason::Timeout,
        Failure::LocalizationLost => AbortReason::LocalizationLost,
    }
}

/// What navigation supervision hands in at the end of a deployment.
#[derive(Debug, Clone)]
pub struct NavReport {
    /// Each goal's outcome and the mission's ground-truth record.
    pub summary: MissionSummary,
    /// What `--plot` draws.
    pub track: Track,
}

/// The supervisor's navigation duty: done when the mission has ended.
impl Duty for NavSupervisor {
    type Report = NavReport;

    fn poll(&mut self, now_s: f64) -> Progress {
        self.step(now_s);
        if self.mission_done() {
            Progress::Done
        } else {
            Progress::Going
        }
    }

    fn into_report(self) -> NavReport {
        NavReport {
            summary: self.summary(),
            track: self.track().clone(),
        }
    }
}

impl NavSupervisor {
    /// Opens the ports on `node`. With `record`, the summary so far is kept in that file (in
    /// the deployment's state folder) and a mission resumed after the supervisor died starts
    /// from what it says, so that the summary covers every life.
    pub fn new(
        node: &Node,
        config: ReplanConfig,
        record: Option<std::path::PathBuf>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            record: MissionRecord::open(node, record)?,
            rules: ReplanRules::new(config),
            behavior: node.subscriber(BEHAVIOR_STATUS)?,
            mission: node.subscriber(MISSION_STATUS)?,
            poses: node.subscriber(POSE)?,
            localization: node.subscriber(LOCALIZATION_STATUS)?,
            untrusted_since_s: None,
            paths: node.subscriber(PATH)?,
            map: node.slice_subscriber(MAP)?,
            planner: node.client(PLAN)?,
            events: node.publisher(NAVIGATION_EVENTS)?,
            frame: None,
            active: None,
            pending: None,
            last_status: None,
            blocked_since_s: None,
            pose: None,
            last_eval_s: f64::NEG_INFINITY,
            n_goals: 0,
            mission_done: false,
            early_path: None,
        })
    }

    /// The mission has ended: every goal it has had is finished and the executive has reported
    /// at least one.
    pub fn mission_done(&self) -> bool {
        self.mission_done
    }

    /// The summary so far. Goals the supervisor never saw running (cancelled while queued)
    /// are listed as cancelled.
    pub fn summary(&self) -> MissionSummary {
        self.record.summary(self.n_goals)
    }

    /// What `--plot` draws.
    pub fn track(&self) -> &Track {
        self.record.track()
    }

    fn send(&self, goal_id: u64, action: NavigationAction, f: impl FnOnce(&mut NavigationEvent)) {
        let mut e = NavigationEvent {
            goal_id,
            action: EnumField::new(action),
            ..Default::default()
        };
        f(&mut e);
        if let Err(err) = self.events.publish(e) {
            tracing::warn!(error = %err, "navigation event not sent");
        }
    }

    fn on_mission(&mut self, now_s: f64, m: &MissionStatus) {
        let Ok(state) = m.state.get() else {
            return;
        };
        let outcome = Outcome::of(state);
        let terminal = outcome.is_some();
        let new_goal = m.goal_id != 0
            && self.active.as_ref().is_none_or(|a| a.goal_id != m.goal_id)
            && !(terminal && self.record.has_report(m.goal_index));
        if new_goal && !terminal {
            if let Some(old) = self.active.as_ref().filter(|a| !a.done) {
                // Its end was not seen; the mission's success count tells how it ended.
                let succeeded = m.n_succeeded > old.n_succeeded_before;
                let (outcome, reason) = if succeeded {
                    (Outcome::Succeeded, Reason::None)
                } else {
                    (Outcome::Aborted, Reason::Unknown)
                };
                let goal = (!old.plan_ids.is_empty()).then_some((old.goal.x_m, old.goal.y_m));
                self.record
                    .goal_ended(now_s, outcome, reason, old.replans, goal);
            }
            self.rules.new_goal(now_s);
            self.pending = None;
            self.last_status = None;
            self.active = Some(Active {
                goal_id: m.goal_id,
                goal: Pose2D::default(),
                started_s: now_s,
                recovering: false,
                plan_ids: Vec::new(),
                path: Vec::new(),
                replans: 0,
                done: false,
                n_succeeded_before: m.n_succeeded,
            });
            self.record.goal_started(m.goal_index, now_s);
            if let Some(early) = self.early_path.take().filter(|p| p.goal_id == m.goal_id) {
                self.on_path(now_s, &early);
            }
            tracing::info!(
                goal_id = m.goal_id,
                index = m.goal_index,
                "supervising goal"
            );
        }
        if let (true, Some(outcome)) = (new_goal, outcome) {
            // A goal that ended before we saw it running (aborted at once).
            self.record.goal_ended_unseen(
                m.goal_index,
                outcome,
                Reason::of(m.abort_reason.get()),
                m.replans,
            );
        }
        if let Some(a) = self
            .active
            .as_mut()
            .filter(|a| a.goal_id == m.goal_id && !a.done)
        {
            a.replans = a.replans.max(m.replans);
            if state == MissionState::Recovering {
                a.recovering = true;
            } else if a.recovering && !terminal {
                a.recovering = false;
                self.rules.recovered(now_s);
            }
            if let Some(outcome) = outcome {
                a.done = true;
                let reason = Reason::of(m.abort_reason.get());
                let goal = (!a.plan_ids.is_empty()).then_some((a.goal.x_m, a.goal.y_m));
                self.record
                    .goal_ended(now_s, outcome, reason, m.replans, goal);
                tracing::info!(
                    goal_id = a.goal_id,
                    outcome = state.name(),
                    reason = ?m.abort_reason.get(),
                    time_s = now_s - a.started_s,
                    "goal ended"
                );
            }
        }
        self.n_goals = self.n_goals.max(m.n_goals);
        self.mission_done = terminal && m.goal_index + 1 >= m.n_goals;
    }

    fn on_path(&mut self, now_s: f64, p: &Path) {
        let Ok(points) = p.points.as_slice() else {
            return;
        };
        if self.active.as_ref().is_none_or(|a| a.goal_id != p.goal_id) {
            self.early_path = Some(Box::new(*p));
            return;
        }
        let pts: Vec<(f64, f64)> = points.iter().map(|q| (q.x_m, q.y_m)).collect();
        let Some(a) = self
            .active
            .as_mut()
            .filter(|a| a.goal_id == p.goal_id && !a.done)
        else {
            return;
        };
        if a.plan_ids.contains(&p.plan_id) || p.failure.get() != Ok(PlanFailure::None) {
            return;
        }
        let first = a.plan_ids.is_empty();
        if first {
            if let Some(&g) = pts.last() {
                a.goal = Pose2D {
                    x_m: g.0,
                    y_m: g.1,
                    theta_rad: 0.0,
                };
            }
        }
        a.plan_ids.push(p.plan_id);
        a.path = pts.clone();
        self.record
            .path_planned(pts, first, p.planner.get().ok().map(|k| k.name()));
        let _ = self.rules.planned(now_s, Some(p.length_m));
    }

    fn decide(&mut self, now_s: f64, d: Decision) {
        let Some(a) = self.active.as_ref().filter(|a| !a.done) else {
            return;
        };
        let goal_id = a.goal_id;
        match d {
            Decision::Replan { trigger, n } => {
                let Some(start) = self.pose else {
                    return;
                };
                let reported = self.blocked_since_s.filter(|_| trigger == Trigger::Blocked);
                self.record
                    .replan_asked(trigger, (start.x_m, start.y_m), now_s, reported);
                let Some(a) = self.active.as_ref() else {
                    return;
                };
                let reason = match trigger {
                    Trigger::Blocked => PlanReason::Blocked,
                    Trigger::NoProgress => PlanReason::NoProgress,
                    Trigger::Deviation => PlanReason::Deviation,
                };
                let mut req = PlanRequest {
                    goal_id,
                    start,
                    goal: a.goal,
                    reason: EnumField::new(reason),
                    planner: EnumField::new(PlannerKind::Default),
                    ..Default::default()
                };
                if let (Trigger::Blocked, Some(s), Some(frame)) =
                    (trigger, self.last_status, self.frame)
                {
                    let cells = cells_around(
                        &frame,
                        s.blocked_at,
                        s.blocked_radius_m,
                        PlanRequest::MAX_BLOCKED_CELLS,
                    );
                    let _ = req.blocked_cells.set(&cells);
                }
                tracing::info!(
                    goal_id,
                    trigger = ?trigger,
                    n,
                    blocked_cells = req.blocked_cells.raw_len(),
                    "replanning"
                );
                match self.planner.request(req) {
                    Ok(p) => self.pending = Some((p, n)),
                    Err(e) => tracing::warn!(error = %e, "replan request not sent"),
                }
            }
            Decision::Recover => {
                tracing::info!(goal_id, "replanning budget spent: recovery");
                self.send(goal_id, NavigationAction::Recover, |_| {});
            }
            Decision::Fail(f) => {
                tracing::warn!(goal_id, failure = ?f, "goal cannot be reached");
                self.send(goal_id, NavigationAction::Abort, |e| {
                    e.abort_reason = EnumField::new(abort_reason(f));
                });
            }
            Decision::Continue | Decision::Plan | Decision::Succeeded => {}
        }
    }

    /// Reads everything new and applies the rules (at most every 100 ms).
    pub fn step(&mut self, now_s: f64) {
        self.record.read_truth();
        self.read_and_apply(now_s);
        self.record.keep();
    }

    fn read_and_apply(&mut self, now_s: f64) {
        let _ = self.map.for_each(|info, _| self.frame = Some(*info));
        if let Some(p) = self
            .poses
            .take_latest()
            .ok()
            .flatten()
            .filter(|p| strata_interfaces::check::Check::check(p).is_ok())
        {
            self.pose = Some(p.pose);
        }
        while let Ok(Some(m)) = self.mission.receive() {
            self.on_mission(now_s, &m);
        }
        while let Ok(Some(p)) = self.paths.receive() {
            self.on_path(now_s, &p);
        }
        while let Ok(Some(s)) = self.behavior.receive() {
            let current = self.active.as_ref().is_some_and(|a| a.goal_id == s.goal_id);
            if let (true, Ok(method)) = (current, s.method.get()) {
                if method != LocalMethod::None {
                    self.record.method_used(method.name());
                }
            }
            if current && s.behavior.get() == Ok(BehaviorKind::FollowPath) {
                let stamp_s = s.header.stamp_ns as f64 * 1e-9;
                if s.state.get() == Ok(BehaviorState::Blocked) {
                    self.blocked_since_s.get_or_insert(stamp_s);
                } else {
                    self.blocked_since_s = None;
                }
                self.record.plan_followed(s.plan_id, stamp_s);
                self.last_status = Some(s);
            }
        }
        if let Some((p, n)) = &self.pending {
            match p.try_response() {
                Ok(Some(r)) => {
                    let n = *n;
                    self.pending = None;
                    let goal_id = r.path.goal_id;
                    if r.path.failure.get() == Ok(PlanFailure::None) {
                        self.record.replan_answered(r.path.plan_id, r.compute_us);
                        self.send(goal_id, NavigationAction::Replanned, |e| {
                            e.plan_id = r.path.plan_id;
                            e.replans = n;
                        });
                        // The same path arrives on `path` too; take it now so the rules see
                        // the new plan at once.
                        self.on_path(now_s, &r.path);
                    } else {
                        let d = self.rules.planned(now_s, None);
                        self.decide(now_s, d);
                    }
                }
                Ok(None) if !p.is_connected() => self.pending = None,
                _ => {}
            }
        }
        if now_s - self.last_eval_s < 0.1 {
            return;
        }
        self.last_eval_s = now_s;
        let Some(a) = self
            .active
            .as_ref()
            .filter(|a| !a.done && !a.plan_ids.is_empty())
        else {
            return;
        };
        if let Some(s) = self
            .localization
            .take_latest()
            .ok()
            .flatten()
            .filter(|s| strata_interfaces::check::Check::check(s).is_ok())
        {
            let untrusted = s.state.get().is_ok_and(|s| !s.trusts_pose());
            self.untrusted_since_s = match (untrusted, self.untrusted_since_s) {
                (true, None) => {
                    tracing::warn!(goal_id = a.goal_id, state = ?s.state.get(), "localization does not trust the pose: the robot holds");
                    Some(now_s)
                }
                (true, since) => since,
                (false, Some(_)) => {
                    tracing::info!(goal_id = a.goal_id, "localization trusts the pose again");
                    None
                }
                (false, None) => None,
            };
        }
        if let Some(since) = self.untrusted_since_s {
            let d = self.rules.pose_untrusted(now_s, since);
            self.decide(now_s, d);
            return;
        }
        let status = self.last_status;
        let obs = Observation {
            blocked: status.is_some_and(|s| s.state.get() == Ok(BehaviorState::Blocked)),
            remaining_m: status.map_or(f64::INFINITY, |s| s.distance_remaining_m),
            cross_track_m: self
                .pose
                .map_or(0.0, |p| distance_to_path((p.x_m, p.y_m), &a.path)),
            goal_reached: false,
        };
        let d = self.rules.evaluate(now_s, obs);
        self.decide(now_s, d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_cells_are_the_disc_nearest_first() {
        let frame = GridInfo {
            width_cells: 100,
            height_cells: 100,
            resolution_m: 0.1,
            ..Default::default()
        };
        let c = cells_around(
            &frame,
            Point2D {
                x_m: 5.05,
                y_m: 5.05,
            },
            0.2,
            256,
        );
        // Radius 2 cells: the 13-cell disc, its centre first.
        assert_eq!(c.len(), 13);
        assert_eq!(c[0], Cell { col: 50, row: 50 });
        assert_eq!(
            cells_around(
                &frame,
                Point2D {
                    x_m: 5.05,
                    y_m: 5.05
                },
                1.0,
                20
            )
            .len(),
            20
        );
        assert!(cells_around(
            &frame,
            Point2D {
                x_m: f64::NAN,
                y_m: 0.0
            },
            1.0,
            20
        )
        .is_empty());
        // At the map's corner only the inside counts.
        assert_eq!(
            cells_around(
                &frame,
                Point2D {
                    x_m: 0.05,
                    y_m: 0.05
                },
                0.1,
                256
            )
            .len(),
            3
        );
    }

    #[test]
    fn hostile_radii_and_centres_are_bounded_work() {
        let frame = GridInfo {
            width_cells: 4000,
            height_cells: 4000,
            resolution_m: 0.05,
            ..Default::default()
        };
        let at = |x_m, y_m| Point2D { x_m, y_m };
        // A radius of 1e30 m would be an endless loop; it is the `max` nearest cells.
        let c = cells_around(&frame, at(100.0, 100.0), 1e30, 256);
        assert_eq!(c.len(), 256);
        assert_eq!(
            c[0],
            Cell {
                col: 2000,
                row: 2000
            }
        );
        // Far outside the grid (saturating casts): nothing, and no overflow.
        assert!(cells_around(&frame, at(1e300, -1e300), 1e30, 256).is_empty());
        assert!(cells_around(&frame, at(0.0, 0.0), -1.0, 256).is_empty());
        assert!(cells_around(&frame, at(0.0, 0.0), f64::INFINITY, 256).is_empty());
    }

    proptest::proptest! {
        #[test]
        fn cells_are_inside_the_grid_within_the_radius_and_nearest_first(
            x in -50.0f64..50.0, y in -50.0f64..50.0, radius in 0.0f64..1e6, max in 0usize..300,
        ) {
            let frame = GridInfo {
                width_cells: 200,
                height_cells: 100,
                resolution_m: 0.1,
                ..Default::default()
            };
            let cells = cells_around(&frame, Point2D { x_m: x, y_m: y }, radius, max);
            proptest::prop_assert!(cells.len() <= max);
            let (c0, r0) = ((x / 0.1).floor(), (y / 0.1).floor());
            let mut last = 0.0;
            for c in &cells {
                proptest::prop_assert!(c.col >= 0 && c.col < 200 && c.row >= 0 && c.row < 100);
                let d = (f64::from(c.col) - c0).hypot(f64::from(c.row) - r0) * 0.1;
                proptest::prop_assert!(d <= radius + 1e-9 && d + 1e-9 >= last);
                last = d;
            }
        }
    }
}
