//! The replanning rules (docs/replanning.md) as one pure state machine: inputs and `now` in,
//! one decision out. No clock, no IO. Their settings are the manifest's `[supervisor] replan`
//! table ([`ReplanConfig::from_table`]).

use serde::Deserialize;
use std::path::Path;

use strata_core::config::FileError;

/// Rule parameters (the defaults are docs/replanning.md's).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplanConfig {
    /// A blockage must persist this long before it counts, seconds.
    pub debounce_s: f64,
    /// Minimum time between two replans (a new goal is exempt), seconds.
    pub min_interval_s: f64,
    /// Replans allowed within `budget_window_s`; one more means recovery.
    pub budget: u32,
    /// The budget's window, seconds.
    pub budget_window_s: f64,
    /// No progress: the remaining length fell by less than this over `no_progress_window_s`.
    pub no_progress_min_m: f64,
    /// The no-progress window, seconds.
    pub no_progress_window_s: f64,
    /// Cross-track error that counts as a deviation, metres.
    pub deviation_m: f64,
    /// Nominal speed for the goal timeout, m/s.
    pub nominal_speed_mps: f64,
    /// Goal timeout = 2 · path length / nominal speed + this, seconds.
    pub timeout_margin_s: f64,
    /// Recoveries allowed per goal; the next need for one fails the goal as stuck.
    pub max_recoveries: u32,
    /// Localization lost (or starting over) this long fails the goal as
    /// `localization_lost`, seconds; meanwhile the robot holds and the other rules pause.
    pub localization_lost_s: f64,
}

impl Default for ReplanConfig {
    fn default() -> Self {
        Self {
            debounce_s: 1.0,
            min_interval_s: 2.0,
            budget: 3,
            budget_window_s: 60.0,
            no_progress_min_m: 0.2,
            no_progress_window_s: 10.0,
            deviation_m: 1.0,
            nominal_speed_mps: 0.5,
            timeout_margin_s: 30.0,
            max_recoveries: 1,
            localization_lost_s: 30.0,
        }
    }
}

impl ReplanConfig {
    /// The manifest's `[supervisor] replan` table (the defaults without one), checked; errors
    /// name the manifest at `path` and the key.
    pub fn from_table(path: &Path, table: Option<&toml::Table>) -> Result<Self, FileError> {
        let Some(table) = table else {
            return Ok(Self::default());
        };
        let config: Self = strata_core::config::from_table(path, None, "supervisor.replan", table)?;
        config
            .validate()
            .map_err(|m| FileError::new(path, m).at_key("supervisor.replan".to_string()))?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        strata_core::config::non_negative(&[
            ("debounce_s", self.debounce_s),
            ("min_interval_s", self.min_interval_s),
            ("budget_window_s", self.budget_window_s),
            ("no_progress_min_m", self.no_progress_min_m),
            ("no_progress_window_s", self.no_progress_window_s),
            ("deviation_m", self.deviation_m),
            ("timeout_margin_s", self.timeout_margin_s),
        ])?;
        if !(self.nominal_speed_mps.is_finite() && self.nominal_speed_mps > 0.0) {
            return Err("nominal_speed_mps must be greater than 0".into());
        }
        Ok(())
    }
}

/// Why a replan is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// The path is blocked (debounced).
    Blocked,
    /// No progress along the path.
    NoProgress,
    /// The robot left the path.
    Deviation,
}

/// Why a goal failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// The planner found no path.
    NoPath,
    /// Recovery did not help.
    Stuck,
    /// The goal timeout passed.
    Timeout,
    /// Localization stayed lost beyond `localization_lost_s`.
    LocalizationLost,
}

/// What to do now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Nothing: keep executing (or waiting).
    Continue,
    /// Ask the planner for a path (new goal, or after a recovery).
    Plan,
    /// Ask for a new path from the current pose; `n` counts replans in the budget window.
    Replan {
        /// Why.
        trigger: Trigger,
        /// Replans within the window, this one included.
        n: u32,
    },
    /// Run the bounded recovery (stop, turn in place, back off), then report it done.
    Recover,
    /// The goal succeeded.
    Succeeded,
    /// The goal failed.
    Fail(Failure),
}

/// What the rules observe each evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Behaviors (or the costmap) see the path blocked right now (not debounced).
    pub blocked: bool,
    /// Remaining length along the path, metres.
    pub remaining_m: f64,
    /// Cross-track error, metres.
    pub cross_track_m: f64,
    /// The goal is reached (position within tolerance).
    pub goal_reached: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Planning,
    Executing,
    Recovering,
    Done,
}

/// The rules' state for one goal.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplanRules {
    config: ReplanConfig,
    phase: Phase,
    deadline_s: f64,
    blocked_since_s: Option<f64>,
    last_replan_s: f64,
    replan_times_s: Vec<f64>,
    progress_ref: (f64, f64),
    recoveries: u32,
    /// The last evaluation at which the pose was not to be trusted.
    untrusted_at_s: Option<f64>,
}

impl ReplanRules {
    /// No goal yet.
    pub fn new(config: ReplanConfig) -> Self {
        Self {
            config,
            phase: Phase::Idle,
            deadline_s: f64::INFINITY,
            blocked_since_s: None,
            last_replan_s: f64::NEG_INFINITY,
            replan_times_s: Vec::new(),
            progress_ref: (0.0, f64::INFINITY),
            recoveries: 0,
            untrusted_at_s: None,
        }
    }

    /// A new goal at `now_s`: plan it.
    pub fn new_goal(&mut self, _now_s: f64) -> Decision {
        *self = Self::new(self.config);
        self.phase = Phase::Planning;
        Decision::Plan
    }

    /// The planner answered. The first plan of a goal starts its timeout.
    pub fn planned(&mut self, now_s: f64, path_length_m: Option<f64>) -> Decision {
        let Some(length) = path_length_m else {
            self.phase = Phase::Done;
            return Decision::Fail(Failure::NoPath);
        };
        if self.deadline_s.is_infinite() {
            self.deadline_s = now_s
                + 2.0 * length / self.config.nominal_speed_mps.max(1e-6)
                + self.config.timeout_margin_s;
        }
        self.phase = Phase::Executing;
        self.blocked_since_s = None;
        // No-progress windows start at the latest (re)plan.
        self.progress_ref = (now_s, length);
        Decision::Continue
    }

    /// The recovery manoeuvre finished: plan again.
    pub fn recovered(&mut self, _now_s: f64) -> Decision {
        self.phase = Phase::Planning;
        Decision::Plan
    }

    /// The goal timeout (absolute), once the first plan has arrived.
    pub fn deadline_s(&self) -> f64 {
        self.deadline_s
    }

    /// Localization has not trusted the pose since `since_s` (lost, or starting over): the
    /// robot holds, so the other rules pause — the no-progress window restarts, the timeout
    /// moves on by the time held — and past `localization_lost_s` the goal fails.
    pub fn pose_untrusted(&mut self, now_s: f64, since_s: f64) -> Decision {
        if matches!(self.phase, Phase::Idle | Phase::Done) {
            return Decision::Continue;
        }
        if now_s - since_s >= self.config.localization_lost_s - 1e-9 {
            self.phase = Phase::Done;
            return Decision::Fail(Failure::LocalizationLost);
        }
        if let Some(prev) = self.untrusted_at_s {
            if self.deadline_s.is_finite() {
                self.deadline_s += now_s - prev;
            }
        }
        self.untrusted_at_s = Some(now_s);
        self.progress_ref.0 = now_s;
        self.blocked_since_s = None;
        Decision::Continue
    }

    /// Evaluates the rules at `now_s` (call at 2 Hz or faster).
    pub fn evaluate(&mut self, now_s: f64, obs: Observation) -> Decision {
        self.untrusted_at_s = None;
        if matches!(self.phase, Phase::Idle | Phase::Done) {
            return Decision::Continue;
        }
        if obs.goal_reached && self.phase == Phase::Executing {
            self.phase = Phase::Done;
            return Decision::Succeeded;
        }
        if now_s >= self.deadline_s {
            self.phase = Phase::Done;
            return Decision::Fail(Failure::Timeout);
        }
        if self.phase != Phase::Executing {
            return Decision::Continue;
        }
        let c = self.config;
        // Debounce the blockage.
        if obs.blocked {
            self.blocked_since_s.get_or_insert(now_s);
        } else {
            self.blocked_since_s = None;
        }
        let blocked = self
            .blocked_since_s
            .is_some_and(|t| now_s - t >= c.debounce_s - 1e-9);
        // No progress over the window since the latest reference.
        let (t_ref, len_ref) = self.progress_ref;
        let no_progress = now_s - t_ref >= c.no_progress_window_s - 1e-9
            && len_ref - obs.remaining_m < c.no_progress_min_m;
        if now_s - t_ref >= c.no_progress_window_s - 1e-9 && !no_progress {
            self.progress_ref = (now_s, obs.remaining_m);
        }
        let deviation = obs.cross_track_m > c.deviation_m;
        let trigger = if blocked {
            Trigger::Blocked
        } else if no_progress {
            Trigger::NoProgress
        } else if deviation {
            Trigger::Deviation
        } else {
            return Decision::Continue;
        };
        if now_s - self.last_replan_s < c.min_interval_s - 1e-9 {
            return Decision::Continue;
        }
        self.replan_times_s
            .retain(|&t| now_s - t < c.budget_window_s);
        if self.replan_times_s.len() as u32 >= c.budget {
            if self.recoveries >= c.max_recoveries {
                self.phase = Phase::Done;
                return Decision::Fail(Failure::Stuck);
            }
            self.recoveries += 1;
            self.replan_times_s.clear();
            self.blocked_since_s = None;
            self.phase = Phase::Recovering;
            return Decision::Recover;
        }
        self.replan_times_s.push(now_s);
        self.last_replan_s = now_s;
        self.blocked_since_s = None;
        self.phase = Phase::Planning;
        Decision::Replan {
            trigger,
            n: self.replan_times_s.len() as u32,
        }
    }
}

#[cfg(test)]
mod tests;
