//! The mission journal: what the executive keeps on disk so that the mission outlives the
//! executive and the supervisor (`<state_dir>/mission.json`, written atomically by
//! `runtime::state`). A restarted executive carries the mission on from it: goals that ended
//! stay ended, the current goal is planned afresh, the queue follows. Timers are not kept.
//!
//! The journal also records the mission the manifest gave: when the manifest's goals have
//! changed since, the journal belongs to another mission and is set aside, not resumed.

use serde::{Deserialize, Serialize};
use strata_interfaces::msg::{AbortReason, GoalKind, MissionState, Pose2D};
use strata_interfaces::{EnumField, IntEnum};

use crate::mission::GoalConfig;
use crate::mission::{GoalSpec, Outcome, Snapshot};

/// The journal's format version.
pub const VERSION: u32 = 1;

/// The file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Journal {
    /// Format version ([`VERSION`]).
    pub version: u32,
    /// The goals the manifest gave the mission.
    pub manifest_goals: Vec<GoalConfig>,
    /// Goals in the mission so far.
    pub n_goals: u32,
    /// The next free goal id.
    pub next_id: u64,
    /// Goals ended, in order.
    pub ended: Vec<Ended>,
    /// Goals not ended, in order (the current one first).
    pub pending: Vec<Goal>,
}

/// A goal in the journal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// Its id.
    pub goal_id: u64,
    /// Its pose, map frame.
    pub pose: Pose2D,
    /// Position tolerance, metres.
    pub tolerance_m: f64,
    /// Position, pose or waypoint.
    pub kind: EnumField<GoalKind>,
}

/// An ended goal in the journal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ended {
    /// The goal.
    pub goal: Goal,
    /// Its index in the mission.
    pub index: u32,
    /// How it ended.
    pub state: EnumField<MissionState>,
    /// Why it was aborted.
    pub reason: EnumField<AbortReason>,
    /// Replans it needed.
    pub replans: u32,
}

impl Goal {
    fn of(g: &GoalSpec) -> Self {
        Self {
            goal_id: g.goal_id,
            pose: g.pose,
            tolerance_m: g.tolerance_m,
            kind: EnumField::new(g.kind),
        }
    }

    fn spec(&self) -> Result<GoalSpec, String> {
        let p = self.pose;
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite()) {
            return Err(format!("goal {}: pose not finite", self.goal_id));
        }
        if !(self.tolerance_m.is_finite() && self.tolerance_m >= 0.0) {
            return Err(format!("goal {}: bad tolerance", self.goal_id));
        }
        if self.goal_id == 0 {
            return Err("a goal with id 0".into());
        }
        Ok(GoalSpec {
            goal_id: self.goal_id,
            pose: p,
            tolerance_m: self.tolerance_m,
            kind: self
                .kind
                .get()
                .map_err(|e| format!("goal {}: {e}", self.goal_id))?,
        })
    }
}

impl Journal {
    /// The journal of `snapshot`, for the mission the manifest gave as `manifest_goals`.
    pub fn of(snapshot: &Snapshot, manifest_goals: &[GoalConfig]) -> Self {
        Self {
            version: VERSION,
            manifest_goals: manifest_goals.to_vec(),
            n_goals: snapshot.n_goals,
            next_id: snapshot.next_id,
            ended: snapshot
                .outcomes
                .iter()
                .map(|o| Ended {
                    goal: Goal::of(&o.goal),
                    index: o.index,
                    state: EnumField::new(o.state),
                    reason: EnumField::new(o.reason),
                    replans: o.replans,
                })
                .collect(),
            pending: snapshot.pending.iter().map(Goal::of).collect(),
        }
    }

    /// Reads a journal; `Err` names what is wrong with it.
    pub fn parse(bytes: &[u8]) -> Result<Self, String> {
        let j: Journal =
            serde_json::from_slice(bytes).map_err(|e| format!("not a journal: {e}"))?;
        if j.version != VERSION {
            return Err(format!(
                "journal version {}, this executive reads {VERSION}",
                j.version
            ));
        }
        Ok(j)
    }

    /// The mission it holds, checked: every goal readable, every ended one ended, the indices
    /// in order and the counts consistent.
    pub fn snapshot(&self) -> Result<Snapshot, String> {
        let mut outcomes = Vec::with_capacity(self.ended.len());
        for e in &self.ended {
            let state = e
                .state
                .get()
                .map_err(|err| format!("ended goal {}: {err}", e.goal.goal_id))?;
            if !matches!(
                state,
                MissionState::Succeeded | MissionState::Aborted | MissionState::Cancelled
            ) {
                return Err(format!(
                    "goal {} is listed as ended but {}",
                    e.goal.goal_id,
                    state.name()
                ));
            }
            outcomes.push(Outcome {
                goal: e.goal.spec()?,
                index: e.index,
                state,
                reason: e
                    .reason
                    .get()
                    .map_err(|err| format!("ended goal {}: {err}", e.goal.goal_id))?,
                replans: e.replans,
            });
        }
        let pending = self
            .pending
            .iter()
            .map(Goal::spec)
            .collect::<Result<Vec<_>, _>>()?;
        let total = outcomes.len() + pending.len();
        if total != self.n_goals as usize {
            return Err(format!(
                "{} ended and {} pending goals, but n_goals is {}",
                outcomes.len(),
                pending.len(),
                self.n_goals
            ));
        }
        if outcomes.iter().any(|o| o.index >= self.n_goals) {
            return Err("an ended goal's index is past n_goals".into());
        }
        let max_id = outcomes
            .iter()
            .map(|o| o.goal.goal_id)
            .chain(pending.iter().map(|g| g.goal_id))
            .max()
            .unwrap_or(0);
        Ok(Snapshot {
            outcomes,
            pending,
            n_goals: self.n_goals,
            next_id: self.next_id.max(max_id + 1),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;

    fn goals() -> Vec<GoalConfig> {
        vec![
            GoalConfig {
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: None,
                tolerance_m: None,
                waypoint: false,
            },
            GoalConfig {
                x_m: 3.0,
                y_m: 4.0,
                theta_rad: Some(1.0),
                tolerance_m: Some(0.2),
                waypoint: false,
            },
        ]
    }

    fn spec(goal_id: u64, x: f64) -> GoalSpec {
        GoalSpec {
            goal_id,
            pose: Pose2D {
                x_m: x,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            tolerance_m: 0.3,
            kind: GoalKind::Position,
        }
    }

    fn snapshot() -> Snapshot {
        Snapshot {
            outcomes: vec![Outcome {
                goal: spec(1, 1.0),
                index: 0,
                state: MissionState::Succeeded,
                reason: AbortReason::None,
                replans: 2,
            }],
            pending: vec![spec(2, 3.0), spec(7, 5.0)],
            n_goals: 3,
            next_id: 8,
        }
    }

    #[test]
    fn a_journal_round_trips_through_json() {
        let j = Journal::of(&snapshot(), &goals());
        let bytes = serde_json::to_vec_pretty(&j).unwrap();
        let back = Journal::parse(&bytes).unwrap();
        assert_eq!(back, j);
        assert_eq!(back.snapshot().unwrap(), snapshot());
        // And a mission resumed from it gives the same journal again.
        let m = Mission::resume(back.snapshot().unwrap(), 5.0, 2);
        assert_eq!(Journal::of(&m.snapshot(), &goals()), j);
    }

    #[test]
    fn a_journal_that_lies_is_refused_with_what_is_wrong() {
        let good = Journal::of(&snapshot(), &goals());
        type Edit = fn(&mut Journal);
        let cases: [(Edit, &str); 6] = [
            (|j| j.version = 9, "version 9"),
            (|j| j.n_goals = 5, "n_goals is 5"),
            (|j| j.pending[0].tolerance_m = -1.0, "bad tolerance"),
            (|j| j.pending[1].goal_id = 0, "id 0"),
            (
                |j| j.ended[0].state = EnumField::new(MissionState::Active),
                "ended but active",
            ),
            (|j| j.ended[0].index = 3, "past n_goals"),
        ];
        for (edit, expect) in cases {
            let mut j = good.clone();
            edit(&mut j);
            let bytes = serde_json::to_vec(&j).unwrap();
            let err = Journal::parse(&bytes)
                .and_then(|j| j.snapshot().map(|_| ()))
                .expect_err(expect);
            assert!(err.contains(expect), "{err} (wanted {expect})");
        }
        for garbage in [&b""[..], b"{", b"[]", b"\xff\x00", br#"{"version":1}"#] {
            assert!(Journal::parse(garbage).is_err());
        }
    }
}
