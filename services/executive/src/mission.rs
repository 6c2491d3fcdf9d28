//! The mission: a queue of goals, each carried from planning through execution (and
//! recovery, when the supervisor asks for it) to its outcome. Pure: events and `now` in,
//! actions out; the process sends them.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use strata_interfaces::msg::{
    AbortReason, BehaviorKind, BehaviorState, BehaviorStatus, GoalKind, MissionState,
    NavigationAction, NavigationEvent, Path, PlanFailure, PlanReason, Pose2D,
};

/// One goal of the manifest's mission.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GoalConfig {
    /// Target x, metres (map frame).
    pub x_m: f64,
    /// Target y, metres.
    pub y_m: f64,
    /// Final heading, radians; given means the heading matters.
    pub theta_rad: Option<f64>,
    /// Position tolerance, metres (default: the process's `default_tolerance_m`).
    pub tolerance_m: Option<f64>,
    /// Pass through without stopping.
    #[serde(default)]
    pub waypoint: bool,
}

/// One goal of the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalSpec {
    /// Identifier (unique within the mission).
    pub goal_id: u64,
    /// Target pose, map frame.
    pub pose: Pose2D,
    /// Position tolerance, metres.
    pub tolerance_m: f64,
    /// Position, pose or waypoint.
    pub kind: GoalKind,
}

/// How a goal ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The goal.
    pub goal: GoalSpec,
    /// Its index in the mission.
    pub index: u32,
    /// Succeeded, aborted or cancelled.
    pub state: MissionState,
    /// Why it was aborted.
    pub reason: AbortReason,
    /// Replans it needed.
    pub replans: u32,
}

/// A mission's state as [`Mission::snapshot`] takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Goals ended so far, in order.
    pub outcomes: Vec<Outcome>,
    /// Goals not ended, in order (the current one first).
    pub pending: Vec<GoalSpec>,
    /// Goals in the mission so far.
    pub n_goals: u32,
    /// The next id to give a goal that asks for none.
    pub next_id: u64,
}

/// What the process must do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Ask the planner for a path to `goal` from the current pose.
    Plan {
        /// The goal.
        goal: GoalSpec,
        /// Why.
        reason: PlanReason,
    },
    /// Activate `behavior` for `goal` (plan `plan_id`).
    Behave {
        /// The goal.
        goal: GoalSpec,
        /// The behavior.
        behavior: BehaviorKind,
        /// The path to follow, when following.
        plan_id: u64,
    },
    /// Stop: no goal is active.
    Idle,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Waiting for the planner since `since_s`, attempt `attempt`.
    Planning { since_s: f64, attempt: u32 },
    /// Following plan `plan_id`.
    Active { plan_id: u64 },
    /// Recovery: turning in place.
    Rotating,
    /// Recovery: backing off.
    BackingOff,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Current {
    goal: GoalSpec,
    index: u32,
    phase: Phase,
    replans: u32,
    remaining_m: f64,
}

/// The mission's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    queue: VecDeque<GoalSpec>,
    current: Option<Current>,
    outcomes: Vec<Outcome>,
    n_goals: u32,
    next_id: u64,
    plan_timeout_s: f64,
    plan_attempts: u32,
}

impl Mission {
    /// An empty mission; a plan that does not arrive within `plan_timeout_s` is asked for
    /// again, `plan_attempts` times in all.
    pub fn new(plan_timeout_s: f64, plan_attempts: u32) -> Self {
        Self {
            queue: VecDeque::new(),
            current: None,
            outcomes: Vec::new(),
            n_goals: 0,
            next_id: 1,
            plan_timeout_s,
            plan_attempts: plan_attempts.max(1),
        }
    }

    /// Appends a goal; a `goal_id` of 0 (or one already used) gets a fresh id. Returns the id.
    pub fn push(&mut self, mut goal: GoalSpec) -> u64 {
        let used = |id: u64, m: &Mission| {
            m.queue.iter().any(|g| g.goal_id == id)
                || m.current.is_some_and(|c| c.goal.goal_id == id)
                || m.outcomes.iter().any(|o| o.goal.goal_id == id)
        };
        if goal.goal_id == 0 || used(goal.goal_id, self) {
            while used(self.next_id, self) {
                self.next_id += 1;
            }
            goal.goal_id = self.next_id;
        }
        self.next_id = self.next_id.max(goal.goal_id + 1);
        self.queue.push_back(goal);
        self.n_goals += 1;
        goal.goal_id
    }

    /// Goals finished so far, in order.
    pub fn outcomes(&self) -> &[Outcome] {
        &self.outcomes
    }

    /// The goal being carried out and its index, if any.
    pub fn current_goal(&self) -> Option<(GoalSpec, u32)> {
        self.current.map(|c| (c.goal, c.index))
    }

    /// What a restarted executive needs to carry the mission on: the outcomes so far, the
    /// goals not finished (the current one first), the goal count and the next free id.
    /// Timers and phases are not kept: a resumed current goal is planned afresh.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            outcomes: self.outcomes.clone(),
            pending: self
                .current
                .map(|c| c.goal)
                .into_iter()
                .chain(self.queue.iter().copied())
                .collect(),
            n_goals: self.n_goals,
            next_id: self.next_id,
        }
    }

    /// A mission carried on from `snapshot` (see [`Mission::snapshot`]).
    pub fn resume(snapshot: Snapshot, plan_timeout_s: f64, plan_attempts: u32) -> Self {
        let mut m = Self::new(plan_timeout_s, plan_attempts);
        m.outcomes = snapshot.outcomes;
        m.queue = snapshot.pending.into_iter().collect();
        m.n_goals = snapshot.n_goals;
        m.next_id = snapshot.next_id.max(1);
        m
    }

    /// Goals not finished yet: the current one and those queued.
    pub fn unfinished(&self) -> usize {
        self.queue.len() + usize::from(self.current.is_some())
    }

    /// Whether a goal is under way (planning, active or recovering).
    pub fn has_current(&self) -> bool {
        self.current.is_some()
    }

    /// Whether nothing is active or queued.
    pub fn is_idle(&self) -> bool {
        self.current.is_none() && self.queue.is_empty()
    }

    fn finish(&mut self, state: MissionState, reason: AbortReason) -> Vec<Action> {
        if let Some(c) = self.current.take() {
            self.outcomes.push(Outcome {
                goal: c.goal,
                index: c.index,
                state,
                reason,
                replans: c.replans,
            });
        }
        vec![Action::Idle]
    }

    /// Cancels goal `goal_id` (0: the current goal and the whole queue).
    pub fn cancel(&mut self, goal_id: u64) -> Vec<Action> {
        if goal_id == 0 {
            let queued: Vec<GoalSpec> = self.queue.drain(..).collect();
            let first = self.n_goals - queued.len() as u32;
            for (index, goal) in (first..).zip(queued) {
                self.outcomes.push(Outcome {
                    goal,
                    index,
                    state: MissionState::Cancelled,
                    reason: AbortReason::None,
                    replans: 0,
                });
            }
            // The current goal ends first in the record.
            let actions = self.finish(MissionState::Cancelled, AbortReason::None);
            self.outcomes.sort_by_key(|o| o.index);
            return actions;
        }
        if self.current.is_some_and(|c| c.goal.goal_id == goal_id) {
            return self.finish(MissionState::Cancelled, AbortReason::None);
        }
        let before = self.n_goals - self.queue.len() as u32;
        if let Some(k) = self.queue.iter().position(|g| g.goal_id == goal_id) {
            let goal = self.queue.remove(k).expect("found");
            self.outcomes.push(Outcome {
                goal,
                index: before + k as u32,
                state: MissionState::Cancelled,
                reason: AbortReason::None,
                replans: 0,
            });
        }
        Vec::new()
    }

    /// Periodic work at `now_s`: start the next goal, retry a plan that did not come.
    pub fn tick(&mut self, now_s: f64) -> Vec<Action> {
        match self.current {
            None => {
                let Some(goal) = self.queue.pop_front() else {
                    return Vec::new();
                };
                let index = self.n_goals - self.queue.len() as u32 - 1;
                self.current = Some(Current {
                    goal,
                    index,
                    phase: Phase::Planning {
                        since_s: now_s,
                        attempt: 1,
                    },
                    replans: 0,
                    remaining_m: f64::NAN,
                });
                vec![Action::Plan {
                    goal,
                    reason: PlanReason::NewGoal,
                }]
            }
            Some(mut c) => {
                let Phase::Planning { since_s, attempt } = c.phase else {
                    return Vec::new();
                };
                if now_s - since_s < self.plan_timeout_s {
                    return Vec::new();
                }
                if attempt >= self.plan_attempts {
                    return self.finish(MissionState::Aborted, AbortReason::Timeout);
                }
                c.phase = Phase::Planning {
                    since_s: now_s,
                    attempt: attempt + 1,
                };
                self.current = Some(c);
                vec![Action::Plan {
                    goal: c.goal,
                    reason: PlanReason::Resume,
                }]
            }
        }
    }

    /// The planner answered a request of ours.
    pub fn planned(&mut self, path: &Path) -> Vec<Action> {
        let Some(mut c) = self.current else {
            return Vec::new();
        };
        if path.goal_id != c.goal.goal_id || !matches!(c.phase, Phase::Planning { .. }) {
            return Vec::new();
        }
        match path.failure.get() {
            Ok(PlanFailure::None) => {
                c.phase = Phase::Active {
                    plan_id: path.plan_id,
                };
                c.remaining_m = path.length_m;
                self.current = Some(c);
                vec![Action::Behave {
                    goal: c.goal,
                    behavior: BehaviorKind::FollowPath,
                    plan_id: path.plan_id,
                }]
            }
            Ok(PlanFailure::GoalOccupied | PlanFailure::InvalidRequest) => {
                self.finish(MissionState::Aborted, AbortReason::InvalidGoal)
            }
            // No path within the search budget: for the mission, no path.
            _ => self.finish(MissionState::Aborted, AbortReason::NoPath),
        }
    }

    /// A status report of the behaviors tier, received at `now_s`.
    pub fn behavior(&mut self, now_s: f64, s: &BehaviorStatus) -> Vec<Action> {
        let Some(mut c) = self.current else {
            return Vec::new();
        };
        if s.goal_id != c.goal.goal_id {
            return Vec::new();
        }
        let (Ok(kind), Ok(state)) = (s.behavior.get(), s.state.get()) else {
            return Vec::new();
        };
        match (c.phase, kind, state) {
            (Phase::Active { .. }, BehaviorKind::FollowPath, BehaviorState::Succeeded) => {
                self.finish(MissionState::Succeeded, AbortReason::None)
            }
            (Phase::Active { .. }, BehaviorKind::FollowPath, _) => {
                c.remaining_m = s.distance_remaining_m;
                self.current = Some(c);
                Vec::new()
            }
            (Phase::Rotating, BehaviorKind::RotateInPlace, BehaviorState::Succeeded) => {
                c.phase = Phase::BackingOff;
                self.current = Some(c);
                vec![Action::Behave {
                    goal: c.goal,
                    behavior: BehaviorKind::BackOff,
                    plan_id: 0,
                }]
            }
            (Phase::BackingOff, BehaviorKind::BackOff, BehaviorState::Succeeded) => {
                c.phase = Phase::Planning {
                    since_s: now_s,
                    attempt: 1,
                };
                self.current = Some(c);
                vec![Action::Plan {
                    goal: c.goal,
                    reason: PlanReason::Recovery,
                }]
            }
            _ => Vec::new(),
        }
    }

    /// A decision of the supervisor's replanning rules.
    pub fn navigation(&mut self, e: &NavigationEvent) -> Vec<Action> {
        let Some(mut c) = self.current else {
            return Vec::new();
        };
        if e.goal_id != c.goal.goal_id {
            return Vec::new();
        }
        match e.action.get() {
            Ok(NavigationAction::Replanned) => {
                c.replans = c.replans.max(e.replans);
                if let Phase::Active { plan_id } = &mut c.phase {
                    *plan_id = e.plan_id;
                }
                self.current = Some(c);
                Vec::new()
            }
            Ok(NavigationAction::Recover) => {
                c.phase = Phase::Rotating;
                self.current = Some(c);
                vec![Action::Behave {
                    goal: c.goal,
                    behavior: BehaviorKind::RotateInPlace,
                    plan_id: 0,
                }]
            }
            Ok(NavigationAction::Abort) => {
                let reason = e.abort_reason.get().unwrap_or(AbortReason::Stuck);
                self.finish(MissionState::Aborted, reason)
            }
            _ => Vec::new(),
        }
    }

    /// The mission as `mission_status` reports it.
    pub fn status(&self) -> Status {
        match self.current {
            Some(c) => Status {
                goal_id: c.goal.goal_id,
                goal_index: c.index,
                n_goals: self.n_goals,
                state: match c.phase {
                    Phase::Planning { .. } => MissionState::Planning,
                    Phase::Active { .. } => MissionState::Active,
                    Phase::Rotating | Phase::BackingOff => MissionState::Recovering,
                },
                abort_reason: AbortReason::None,
                replans: c.replans,
                n_succeeded: self.n_succeeded(),
                distance_remaining_m: if c.remaining_m.is_finite() {
                    c.remaining_m
                } else {
                    0.0
                },
            },
            None => match self.outcomes.last() {
                Some(o) => Status {
                    goal_id: o.goal.goal_id,
                    goal_index: o.index,
                    n_goals: self.n_goals,
                    state: o.state,
                    abort_reason: o.reason,
                    replans: o.replans,
                    n_succeeded: self.n_succeeded(),
                    distance_remaining_m: 0.0,
                },
                None => Status {
                    n_goals: self.n_goals,
                    ..Status::default()
                },
            },
        }
    }

    fn n_succeeded(&self) -> u32 {
        self.outcomes
            .iter()
            .filter(|o| o.state == MissionState::Succeeded)
            .count() as u32
    }
}

/// The fields of `mission_status`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Status {
    /// Current (or last) goal.
    pub goal_id: u64,
    /// Its index.
    pub goal_index: u32,
    /// Goals so far.
    pub n_goals: u32,
    /// State.
    pub state: MissionState,
    /// Abort reason.
    pub abort_reason: AbortReason,
    /// Replans of the current goal.
    pub replans: u32,
    /// Goals that succeeded.
    pub n_succeeded: u32,
    /// Remaining path length.
    pub distance_remaining_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::EnumField;

    fn goal(x: f64) -> GoalSpec {
        GoalSpec {
            goal_id: 0,
            pose: Pose2D {
                x_m: x,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            tolerance_m: 0.1,
            kind: GoalKind::Position,
        }
    }

    fn path(goal_id: u64, plan_id: u64, failure: PlanFailure) -> Path {
        Path {
            goal_id,
            plan_id,
            failure: EnumField::new(failure),
            length_m: 3.0,
            ..Default::default()
        }
    }

    fn status(goal_id: u64, behavior: BehaviorKind, state: BehaviorState) -> BehaviorStatus {
        BehaviorStatus {
            goal_id,
            behavior: EnumField::new(behavior),
            state: EnumField::new(state),
            ..Default::default()
        }
    }

    fn event(goal_id: u64, action: NavigationAction, reason: AbortReason) -> NavigationEvent {
        NavigationEvent {
            goal_id,
            action: EnumField::new(action),
            abort_reason: EnumField::new(reason),
            ..Default::default()
        }
    }

    #[test]
    fn a_resumed_mission_keeps_its_outcomes_and_replans_the_current_goal_under_its_index() {
        let mut m = Mission::new(5.0, 2);
        let ids: Vec<u64> = (1..=3).map(|k| m.push(goal(k as f64))).collect();
        m.tick(0.0);
        m.planned(&path(ids[0], 10, PlanFailure::None));
        m.behavior(
            1.0,
            &status(ids[0], BehaviorKind::FollowPath, BehaviorState::Succeeded),
        );
        m.tick(2.0);
        m.planned(&path(ids[1], 11, PlanFailure::None));
        // The executive dies here, driving goal 2 of 3.
        let snap = m.snapshot();
        assert_eq!(snap.pending.len(), 2);
        let mut r = Mission::resume(snap.clone(), 5.0, 2);
        assert_eq!(r.snapshot(), snap, "nothing lost in the round trip");
        assert_eq!(r.outcomes().len(), 1);
        // Its current goal is planned again, under the same id and index.
        match r.tick(10.0)[..] {
            [Action::Plan { goal, reason }] => {
                assert_eq!((goal.goal_id, reason), (ids[1], PlanReason::NewGoal));
            }
            ref other => panic!("{other:?}"),
        }
        let st = r.status();
        assert_eq!(
            (st.goal_id, st.goal_index, st.n_goals, st.n_succeeded),
            (ids[1], 1, 3, 1)
        );
        // A new goal gets a fresh id, not one of the mission's.
        assert_eq!(r.push(goal(9.0)), 4);
    }

    #[test]
    fn goals_run_in_order_and_end_with_their_outcomes() {
        let mut m = Mission::new(5.0, 2);
        let a = m.push(goal(1.0));
        let b = m.push(goal(2.0));
        assert_eq!((a, b), (1, 2));
        assert!(matches!(
            m.tick(0.0)[..],
            [Action::Plan {
                reason: PlanReason::NewGoal,
                ..
            }]
        ));
        assert_eq!(m.status().state, MissionState::Planning);
        let acts = m.planned(&path(a, 10, PlanFailure::None));
        assert!(matches!(
            acts[..],
            [Action::Behave {
                behavior: BehaviorKind::FollowPath,
                plan_id: 10,
                ..
            }]
        ));
        assert_eq!(m.status().state, MissionState::Active);
        m.navigation(&NavigationEvent {
            replans: 1,
            plan_id: 11,
            ..event(a, NavigationAction::Replanned, AbortReason::None)
        });
        assert_eq!(m.status().replans, 1);
        // A stale status of another goal changes nothing.
        assert!(m
            .behavior(
                0.0,
                &status(9, BehaviorKind::FollowPath, BehaviorState::Succeeded)
            )
            .is_empty());
        assert_eq!(
            m.behavior(
                0.0,
                &status(a, BehaviorKind::FollowPath, BehaviorState::Succeeded)
            ),
            vec![Action::Idle]
        );
        assert_eq!(m.status().state, MissionState::Succeeded);
        // The second goal: no path.
        m.tick(1.0);
        m.planned(&path(b, 0, PlanFailure::NoPath));
        let st = m.status();
        assert_eq!(
            (st.state, st.abort_reason, st.goal_index),
            (MissionState::Aborted, AbortReason::NoPath, 1)
        );
        assert!(m.is_idle());
        let o = m.outcomes();
        assert_eq!(o.len(), 2);
        assert_eq!((o[0].state, o[0].replans), (MissionState::Succeeded, 1));
        assert_eq!(st.n_succeeded, 1);
    }

    #[test]
    fn recovery_turns_backs_off_and_plans_again() {
        let mut m = Mission::new(5.0, 2);
        let a = m.push(goal(1.0));
        m.tick(0.0);
        m.planned(&path(a, 1, PlanFailure::None));
        let acts = m.navigation(&event(a, NavigationAction::Recover, AbortReason::None));
        assert!(matches!(
            acts[..],
            [Action::Behave {
                behavior: BehaviorKind::RotateInPlace,
                ..
            }]
        ));
        assert_eq!(m.status().state, MissionState::Recovering);
        let acts = m.behavior(
            0.0,
            &status(a, BehaviorKind::RotateInPlace, BehaviorState::Succeeded),
        );
        assert!(matches!(
            acts[..],
            [Action::Behave {
                behavior: BehaviorKind::BackOff,
                ..
            }]
        ));
        let acts = m.behavior(
            0.0,
            &status(a, BehaviorKind::BackOff, BehaviorState::Succeeded),
        );
        assert!(matches!(
            acts[..],
            [Action::Plan {
                reason: PlanReason::Recovery,
                ..
            }]
        ));
        // The supervisor gives up.
        m.navigation(&event(a, NavigationAction::Abort, AbortReason::Stuck));
        assert_eq!(m.outcomes()[0].reason, AbortReason::Stuck);
    }

    #[test]
    fn an_unanswered_plan_is_retried_then_aborted_as_timed_out() {
        let mut m = Mission::new(5.0, 2);
        m.push(goal(1.0));
        m.tick(0.0);
        assert!(m.tick(4.0).is_empty());
        assert!(matches!(
            m.tick(5.0)[..],
            [Action::Plan {
                reason: PlanReason::Resume,
                ..
            }]
        ));
        assert_eq!(m.tick(10.0), vec![Action::Idle]);
        assert_eq!(m.outcomes()[0].reason, AbortReason::Timeout);
    }

    #[test]
    fn cancelling_ends_the_current_goal_and_empties_the_queue() {
        let mut m = Mission::new(5.0, 2);
        let a = m.push(goal(1.0));
        let b = m.push(goal(2.0));
        let c = m.push(goal(3.0));
        m.tick(0.0);
        // Cancel a queued goal by id, then everything.
        assert!(m.cancel(b).is_empty());
        assert_eq!(m.cancel(0), vec![Action::Idle]);
        let o: Vec<_> = m
            .outcomes()
            .iter()
            .map(|o| (o.goal.goal_id, o.index, o.state))
            .collect();
        assert_eq!(
            o,
            vec![
                (a, 0, MissionState::Cancelled),
                (b, 1, MissionState::Cancelled),
                (c, 2, MissionState::Cancelled)
            ]
        );
        assert!(m.is_idle());
        // Ids stay unique.
        assert_eq!(
            m.push(GoalSpec {
                goal_id: a,
                ..goal(4.0)
            }),
            4
        );
    }
}
