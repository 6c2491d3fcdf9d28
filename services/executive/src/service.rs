//! The executive process: runs the [`Mission`] on `goal`, `cancel`, `behavior_status`,
//! `navigation_events` and the planner's answers; sends plan requests, publishes
//! `behavior_cmd` and `mission_status`.

use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::{
    BEHAVIOR_CMD, BEHAVIOR_STATUS, CANCEL, GOAL, GOAL_HISTORY, GOAL_VERDICT, LOCALIZATION_STATUS,
    MISSION_STATUS, NAVIGATION_EVENTS, PLAN, POSE,
};
use strata_interfaces::msg::{
    BehaviorCommand, BehaviorKind, Goal, GoalHistory, GoalKind, GoalRecord, GoalVerdict,
    LocalizationState, MissionStatus, PlanReason, PlanRequest, PlanResponse, PlannerKind, Pose2D,
};
use strata_interfaces::{EnumField, Flag, Text};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::node::{Client, PendingRequest};
use strata_runtime::{Executor, Flow, ProcessContext, Publisher, Wake};

use crate::journal::Journal;
pub use crate::mission::GoalConfig;
use crate::mission::{Action, GoalSpec, Mission};

/// `[process.config]` of an executive process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The mission: goals in order (more arrive on `goal`).
    pub goals: Vec<GoalConfig>,
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Tolerance of goals that give none, metres.
    pub default_tolerance_m: f64,
    /// Tolerance of waypoints that give none, metres.
    pub waypoint_tolerance_m: f64,
    /// A plan not answered within this is asked for again, milliseconds.
    pub plan_timeout_ms: u64,
    /// Plan requests per goal before it is aborted as timed out.
    pub plan_attempts: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            goals: Vec::new(),
            rate_hz: 10.0,
            default_tolerance_m: 0.1,
            waypoint_tolerance_m: 0.3,
            plan_timeout_ms: 5000,
            plan_attempts: 3,
        }
    }
}

impl Config {
    fn validate(&self) -> Result<(), String> {
        for (i, g) in self.goals.iter().enumerate() {
            let finite = g.x_m.is_finite()
                && g.y_m.is_finite()
                && g.theta_rad.is_none_or(f64::is_finite)
                && g.tolerance_m.is_none_or(|t| t.is_finite() && t > 0.0);
            if !finite {
                return Err(format!(
                    "goals[{i}]: coordinates must be finite and tolerance_m positive"
                ));
            }
        }
        strata_runtime::config::positive(&[
            ("rate_hz", self.rate_hz),
            ("default_tolerance_m", self.default_tolerance_m),
            ("waypoint_tolerance_m", self.waypoint_tolerance_m),
        ])?;
        if self.plan_timeout_ms == 0 || self.plan_attempts == 0 {
            return Err("plan_timeout_ms and plan_attempts must be positive".into());
        }
        Ok(())
    }

    /// The tolerance of a goal of `kind` that gives none.
    fn default_tolerance(&self, kind: GoalKind) -> f64 {
        if kind == GoalKind::Waypoint {
            self.waypoint_tolerance_m
        } else {
            self.default_tolerance_m
        }
    }

    fn goal_spec(&self, g: &GoalConfig) -> GoalSpec {
        let kind = if g.waypoint {
            GoalKind::Waypoint
        } else if g.theta_rad.is_some() {
            GoalKind::Pose
        } else {
            GoalKind::Position
        };
        GoalSpec {
            goal_id: 0,
            pose: Pose2D {
                x_m: g.x_m,
                y_m: g.y_m,
                theta_rad: g.theta_rad.unwrap_or(0.0),
            },
            tolerance_m: g.tolerance_m.unwrap_or(self.default_tolerance(kind)),
            kind,
        }
    }

    /// A `goal` message as a mission goal, or why it is refused.
    pub fn goal_from_message(&self, g: &Goal) -> Result<GoalSpec, String> {
        let p = g.pose;
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite()) {
            return Err("goal pose must be finite".into());
        }
        let kind = g.kind.get().map_err(|e| e.to_string())?;
        if !(g.tolerance_m.is_finite() && g.tolerance_m >= 0.0) {
            return Err("goal tolerance must be finite and not negative".into());
        }
        let tolerance_m = if g.tolerance_m > 0.0 {
            g.tolerance_m
        } else {
            self.default_tolerance(kind)
        };
        Ok(GoalSpec {
            goal_id: g.goal_id,
            pose: p,
            tolerance_m,
            kind,
        })
    }
}

/// Parses and validates an executive process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(|c: &Config| c.validate())
}

fn status_message(m: &Mission) -> MissionStatus {
    let s = m.status();
    MissionStatus {
        goal_id: s.goal_id,
        goal_index: s.goal_index,
        n_goals: s.n_goals,
        state: EnumField::new(s.state),
        abort_reason: EnumField::new(s.abort_reason),
        replans: s.replans,
        n_succeeded: s.n_succeeded,
        distance_remaining_m: s.distance_remaining_m,
        ..Default::default()
    }
}

/// The last goals (ended ones, then the current one), at most `GoalHistory::MAX_RECORDS`.
fn history_message(m: &Mission, status: &MissionStatus) -> GoalHistory {
    let mut records: Vec<GoalRecord> = m
        .outcomes()
        .iter()
        .map(|o| GoalRecord {
            goal_id: o.goal.goal_id,
            index: o.index,
            replans: o.replans,
            pose: o.goal.pose,
            state: EnumField::new(o.state),
            abort_reason: EnumField::new(o.reason),
        })
        .collect();
    if let Some((goal, index)) = m.current_goal() {
        records.push(GoalRecord {
            goal_id: goal.goal_id,
            index,
            replans: status.replans,
            pose: goal.pose,
            state: status.state,
            abort_reason: status.abort_reason,
        });
    }
    let from = records.len().saturating_sub(GoalHistory::MAX_RECORDS);
    let mut msg = GoalHistory::default();
    let _ = msg.records.set(&records[from..]);
    msg
}

/// The mission: from the journal at `path` when there is one for this manifest's mission,
/// else the manifest's goals. A journal that cannot be read, or that belongs to another
/// mission, is set aside (kept as `<path>.unreadable`) and the mission starts afresh.
fn load_mission(config: &Config, path: &std::path::Path) -> Mission {
    let fresh = || {
        let mut m = Mission::new(config.plan_timeout_ms as f64 * 1e-3, config.plan_attempts);
        for g in &config.goals {
            m.push(config.goal_spec(g));
        }
        tracing::info!(goals = config.goals.len(), "mission loaded");
        m
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return fresh(),
        Err(e) => {
            tracing::warn!(path = %path.display(), error = %e, "mission journal unreadable; starting the mission afresh");
            return fresh();
        }
    };
    let resumed = Journal::parse(&bytes).and_then(|j| {
        if j.manifest_goals != config.goals {
            return Err("it is of another mission (the manifest's goals changed)".into());
        }
        j.snapshot()
    });
    match resumed {
        Ok(snapshot) => {
            tracing::info!(
                path = %path.display(),
                ended = snapshot.outcomes.len(),
                pending = snapshot.pending.len(),
                "resuming the mission from its journal"
            );
            Mission::resume(
                snapshot,
                config.plan_timeout_ms as f64 * 1e-3,
                config.plan_attempts,
            )
        }
        Err(why) => {
            let aside = strata_runtime::state::set_aside(path);
            tracing::warn!(
                path = %path.display(),
                reason = %why,
                set_aside = ?aside.as_ref().map(|p| p.display().to_string()),
                "mission journal not used; starting the mission afresh"
            );
            fresh()
        }
    }
}

/// Runs the executive process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let node = ctx.node()?;
    let planner = node.client(PLAN)?;
    let commands = node.publisher(BEHAVIOR_CMD)?;
    let status_pub = node.publisher(MISSION_STATUS)?;
    let history_pub = node.publisher(GOAL_HISTORY)?;
    let verdict_pub = node.publisher(GOAL_VERDICT)?;
    let goals = node.subscriber(GOAL)?;
    let cancels = node.subscriber(CANCEL)?;
    let behavior = node.subscriber(BEHAVIOR_STATUS)?;
    let navigation = node.subscriber(NAVIGATION_EVENTS)?;
    let poses = node.subscriber(POSE)?;
    let localization = node.subscriber(LOCALIZATION_STATUS)?;
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_secs_f64(1.0 / config.rate_hz));
    exec.add_input(&goals, None);
    exec.add_input(&cancels, None);

    // A restarted executive (or a restarted deployment, after its supervisor died) carries the
    // mission on from its journal: ended goals stay ended and none is driven twice.
    let mut journal = JournalWriter {
        path: ctx.state_dir.join(strata_runtime::state::MISSION_JOURNAL),
        written: None,
        failing: false,
    };
    let mut mission = load_mission(&config, &journal.path);
    let mut pose: Option<Pose2D> = None;
    // The localizer's state, where one publishes it (none with an oracle pose).
    let mut localized: Option<LocalizationState> = None;
    let mut started_any = false;
    let mut waiting_said = false;
    let mut pending: Vec<PendingRequest<PlanRequest, PlanResponse>> = Vec::new();
    let mut last_status: Option<MissionStatus> = None;

    exec.run(|wake| {
        let now_ns = node.clock().now_ns();
        let now_s = now_ns as f64 * 1e-9;
        let mut actions = Vec::new();
        if let Some(p) = poses.latest_checked(&node) {
            pose = Some(p.pose);
        }
        if let Some(s) = localization.latest_checked(&node) {
            localized = s.state.get().ok();
        }
        while let Ok(Some(g)) = goals.receive() {
            queue_goal(&config, &mut mission, &g, &verdict_pub);
        }
        while let Ok(Some(c)) = cancels.receive() {
            tracing::info!(goal_id = c.goal_id, "cancel");
            actions.extend(mission.cancel(c.goal_id));
        }
        while let Ok(Some(s)) = behavior.receive() {
            actions.extend(mission.behavior(now_s, &s));
        }
        while let Ok(Some(e)) = navigation.receive() {
            tracing::info!(goal_id = e.goal_id, action = ?e.action.get(), reason = ?e.abort_reason.get(), "navigation event");
            actions.extend(mission.navigation(&e));
        }
        pending.retain(|p| match p.try_response() {
            Ok(Some(r)) => {
                actions.extend(mission.planned(&r.path));
                false
            }
            Ok(None) => p.is_connected(),
            Err(_) => false,
        });
        // A goal that just ended is reported for one cycle before the next one starts.
        let ended = actions.contains(&Action::Idle);
        // A goal starts on a pose the localizer trusts: the first once it is localized, later
        // ones unless it is lost or starting over.
        let trusted = localized.is_none_or(|s| {
            s == LocalizationState::Localized || (started_any && s.trusts_pose())
        });
        let hold = !trusted && !mission.has_current();
        if hold && !waiting_said && mission.unfinished() > 0 {
            waiting_said = true;
            tracing::info!(state = ?localized, "the next goal waits for localization");
        }
        if matches!(wake, Wake::Tick { .. }) && !ended && !hold {
            waiting_said = false;
            actions.extend(mission.tick(now_s));
            started_any |= mission.has_current();
            // A behaviors process that joined since (restarted) gets the latched command now,
            // not only at the next change: the goal under way carries on once it is back.
            commands.update_connections();
        }
        for a in actions {
            carry_out(a, pose, &mission, &planner, &commands, &mut pending);
        }
        let status = status_message(&mission);
        let changed = last_status.is_none_or(|l| MissionStatus { header: l.header, ..status } != l);
        if changed || matches!(wake, Wake::Tick { .. }) {
            let _ = status_pub.publish(status);
            let _ = history_pub.publish(history_message(&mission, &status));
            last_status = Some(status);
        }
        journal.keep(&mission, &config.goals);
        Flow::Continue
    })?;
    Ok(())
}

/// A goal from `goal`: queued, or refused with the reason, and the verdict sent either way.
fn queue_goal(
    config: &Config,
    mission: &mut Mission,
    g: &Goal,
    verdict_pub: &Publisher<GoalVerdict>,
) {
    let mut verdict = GoalVerdict {
        requested_id: g.goal_id,
        ..Default::default()
    };
    match config.goal_from_message(g) {
        Ok(spec) => {
            verdict.goals_ahead = mission.unfinished() as u32;
            verdict.goal_id = mission.push(spec);
            verdict.accepted = Flag::TRUE;
            tracing::info!(
                goal_id = verdict.goal_id,
                x_m = spec.pose.x_m,
                y_m = spec.pose.y_m,
                "goal queued"
            );
        }
        Err(e) => {
            tracing::warn!(error = %e, "goal refused");
            verdict.reason = Text::truncated(&e);
        }
    }
    if let Err(e) = verdict_pub.publish(verdict) {
        tracing::warn!(error = %e, "goal verdict not sent");
    }
}

/// Carries out one of the mission's actions: a plan request from the current pose, a
/// behavior command, or idle.
fn carry_out(
    action: Action,
    pose: Option<Pose2D>,
    mission: &Mission,
    planner: &Client<PlanRequest, PlanResponse>,
    commands: &Publisher<BehaviorCommand>,
    pending: &mut Vec<PendingRequest<PlanRequest, PlanResponse>>,
) {
    match action {
        Action::Plan { goal, reason } => {
            let Some(start) = pose else {
                tracing::warn!("no pose yet: the plan request waits for a retry");
                return;
            };
            let req = PlanRequest {
                goal_id: goal.goal_id,
                start,
                goal: goal.pose,
                reason: EnumField::new(reason),
                planner: EnumField::new(PlannerKind::Default),
                ..Default::default()
            };
            match planner.request(req) {
                Ok(p) => pending.push(p),
                Err(e) => tracing::warn!(error = %e, "plan request not sent"),
            }
            if reason == PlanReason::NewGoal {
                tracing::info!(
                    goal_id = goal.goal_id,
                    x_m = goal.pose.x_m,
                    y_m = goal.pose.y_m,
                    "goal started"
                );
            }
        }
        Action::Behave {
            goal,
            behavior,
            plan_id,
        } => {
            let _ = commands.publish(BehaviorCommand {
                goal_id: goal.goal_id,
                plan_id,
                behavior: EnumField::new(behavior),
                goal_kind: EnumField::new(goal.kind),
                goal: goal.pose,
                tolerance_m: goal.tolerance_m,
                ..Default::default()
            });
        }
        Action::Idle => {
            if let Some(o) = mission.outcomes().last() {
                tracing::info!(
                    goal_id = o.goal.goal_id,
                    index = o.index,
                    outcome = ?o.state,
                    reason = ?o.reason,
                    replans = o.replans,
                    "goal ended"
                );
            }
            let _ = commands.publish(BehaviorCommand {
                behavior: EnumField::new(BehaviorKind::Idle),
                ..Default::default()
            });
        }
    }
}

/// The mission journal: rewritten (atomically) whenever the mission changes.
struct JournalWriter {
    path: std::path::PathBuf,
    /// The mission as last written.
    written: Option<crate::mission::Snapshot>,
    /// Whether the last write failed (said once, not every cycle).
    failing: bool,
}

impl JournalWriter {
    fn keep(&mut self, mission: &Mission, goals: &[GoalConfig]) {
        let snapshot = mission.snapshot();
        if self.written.as_ref() == Some(&snapshot) {
            return;
        }
        let journal = Journal::of(&snapshot, goals);
        let bytes = serde_json::to_vec_pretty(&journal).unwrap_or_default();
        match strata_runtime::state::write_atomic(&self.path, &bytes) {
            Ok(()) => {
                self.written = Some(snapshot);
                if std::mem::take(&mut self.failing) {
                    tracing::info!(path = %self.path.display(), "mission journal written again");
                }
            }
            // Retried on the next cycle; said once, not every cycle.
            Err(e) if !self.failing => {
                self.failing = true;
                tracing::warn!(path = %self.path.display(), error = %e, "mission journal not written");
            }
            Err(_) => {}
        }
    }
}
