//! Remote commands: goal, cancel, estop, initial_pose. Parsing and validation, pure (`docs/wire.md`).
//!
//! A command is a Zenoh query on `strata/<robot_id>/cmd/<kind>` whose payload is one JSON
//! object, at most [`MAX_COMMAND_BYTES`]. Every command carries the sender's id and a sequence
//! number; the reply (the query's answer) names the outcome. A sender retries until it has a
//! reply; a retry of a command already decided gets the same reply again and is not carried out
//! twice. Nothing that fails here reaches a tier.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use strata_interfaces::msg::GridInfo;

/// The largest command payload accepted, bytes.
pub const MAX_COMMAND_BYTES: usize = 1024;

/// A command kind, as named in the bridge's `commands` list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Permission {
    /// Send goals.
    Goal,
    /// Cancel goals.
    Cancel,
    /// Engage the emergency stop.
    Estop,
    /// Release the emergency stop (a separate permission: off even where `estop` is on).
    EstopRelease,
    /// Tell the localizer where the robot is (its particles start again around the pose).
    InitialPose,
}

/// `strata/<robot_id>/cmd/goal`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalCommand {
    /// Sequence number of the sender's commands.
    pub seq: u64,
    /// Who sends it (an id of the sender's choosing, logged).
    pub sender: String,
    /// Goal x, metres (map frame).
    pub x_m: f64,
    /// Goal y, metres.
    pub y_m: f64,
    /// Heading to reach, radians (none: position only).
    #[serde(default)]
    pub theta_rad: Option<f64>,
    /// Position tolerance, metres (none: the executive's default).
    #[serde(default)]
    pub tolerance_m: Option<f64>,
}

/// `strata/<robot_id>/cmd/cancel`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CancelCommand {
    /// Sequence number.
    pub seq: u64,
    /// Who sends it.
    pub sender: String,
    /// The goal to cancel (0 or none: the current goal and the queue).
    #[serde(default)]
    pub goal_id: u64,
}

/// `strata/<robot_id>/cmd/estop`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstopCommand {
    /// Sequence number.
    pub seq: u64,
    /// Who sends it.
    pub sender: String,
    /// True engages, false releases.
    pub engage: bool,
}

/// `strata/<robot_id>/cmd/initial_pose`: where the robot is, for the localizer.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialPoseCommand {
    /// Sequence number.
    pub seq: u64,
    /// Who sends it.
    pub sender: String,
    /// x, metres (map frame).
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading, radians.
    pub theta_rad: f64,
    /// Position standard deviation, metres (none: [`InitialPoseCommand::SIGMA_XY_M`]).
    #[serde(default)]
    pub sigma_xy_m: Option<f64>,
    /// Heading standard deviation, radians (none: [`InitialPoseCommand::SIGMA_THETA_RAD`]).
    #[serde(default)]
    pub sigma_theta_rad: Option<f64>,
}

impl InitialPoseCommand {
    /// The position spread when the sender gives none, metres (as `strata localize set-pose`).
    pub const SIGMA_XY_M: f64 = 0.25;
    /// The heading spread when the sender gives none, radians.
    pub const SIGMA_THETA_RAD: f64 = 0.2;
    /// The widest position spread taken, metres: wider is global localization, not a pose.
    pub const MAX_SIGMA_XY_M: f64 = 10.0;

    /// The position spread, metres.
    pub fn sigma_xy(&self) -> f64 {
        self.sigma_xy_m.unwrap_or(Self::SIGMA_XY_M)
    }

    /// The heading spread, radians.
    pub fn sigma_theta(&self) -> f64 {
        self.sigma_theta_rad.unwrap_or(Self::SIGMA_THETA_RAD)
    }
}

/// A parsed, checked command.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// A goal.
    Goal(GoalCommand),
    /// A cancel.
    Cancel(CancelCommand),
    /// An emergency stop or its release.
    Estop(EstopCommand),
    /// A pose for the localizer.
    InitialPose(InitialPoseCommand),
}

impl Command {
    /// Its sender and sequence number.
    pub fn id(&self) -> (&str, u64) {
        match self {
            Command::Goal(c) => (&c.sender, c.seq),
            Command::Cancel(c) => (&c.sender, c.seq),
            Command::Estop(c) => (&c.sender, c.seq),
            Command::InitialPose(c) => (&c.sender, c.seq),
        }
    }

    /// The permission it needs.
    pub fn permission(&self) -> Permission {
        match self {
            Command::Goal(_) => Permission::Goal,
            Command::Cancel(_) => Permission::Cancel,
            Command::Estop(c) if c.engage => Permission::Estop,
            Command::Estop(_) => Permission::EstopRelease,
            Command::InitialPose(_) => Permission::InitialPose,
        }
    }
}

/// The answer to a command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The command's sequence number (0 when it could not be read).
    pub seq: u64,
    /// `accepted` or `refused`.
    pub outcome: Outcome,
    /// Why it was refused (empty when accepted).
    pub reason: String,
    /// The goal id an accepted goal got.
    pub goal_id: Option<u64>,
    /// For a goal: the executive's own answer, when it gave one in time.
    #[serde(default)]
    pub verdict: Option<Box<Verdict>>,
    /// Where the bridge saw the command come from (as it logged it).
    #[serde(default)]
    pub origin: Option<Box<crate::Origin>>,
}

/// The executive's answer to a goal (from its `goal_verdict` topic), in a goal's [`Reply`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Whether the executive took the goal into its mission.
    pub accepted: bool,
    /// The id the goal runs under.
    pub goal_id: u64,
    /// Goals ahead of it when it was taken (0: next or current).
    pub goals_ahead: u32,
    /// Why it was refused (empty when taken).
    pub reason: String,
}

/// Accepted or refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Carried out (for an e-stop: motion control reports it latched).
    Accepted,
    /// Not carried out; `reason` says why.
    Refused,
}

impl Reply {
    /// A refusal of command `seq`.
    pub fn refused(seq: u64, reason: impl Into<String>) -> Self {
        Self {
            seq,
            outcome: Outcome::Refused,
            reason: reason.into(),
            goal_id: None,
            verdict: None,
            origin: None,
        }
    }

    /// An acceptance of command `seq`.
    pub fn accepted(seq: u64, goal_id: Option<u64>) -> Self {
        Self {
            seq,
            outcome: Outcome::Accepted,
            reason: String::new(),
            goal_id,
            verdict: None,
            origin: None,
        }
    }
}

impl Reply {
    /// The reply to goal command `seq` once the executive has judged the goal: accepted under
    /// the id it runs as, or refused with the executive's reason.
    pub fn from_verdict(seq: u64, v: &strata_interfaces::msg::GoalVerdict) -> Self {
        let accepted = v.accepted.get() == Ok(true);
        let reason = v.reason.as_str().unwrap_or("unreadable reason").to_string();
        let mut reply = if accepted {
            Reply::accepted(seq, Some(v.goal_id))
        } else {
            Reply::refused(seq, format!("the executive refused the goal: {reason}"))
        };
        reply.verdict = Some(Box::new(Verdict {
            accepted,
            goal_id: v.goal_id,
            goals_ahead: v.goals_ahead,
            reason,
        }));
        reply
    }
}

fn finite(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some((k, _)) => Err(format!("{k} must be a finite number")),
        None => Ok(()),
    }
}

/// Reads and checks a command of `kind` (the key's last chunk). `Err` is the refusal to send.
pub fn parse(kind: &str, payload: &[u8]) -> Result<Command, Reply> {
    if payload.len() > MAX_COMMAND_BYTES {
        return Err(Reply::refused(
            0,
            format!(
                "command of {} bytes, at most {MAX_COMMAND_BYTES}",
                payload.len()
            ),
        ));
    }
    let bad = |e: serde_json::Error| Reply::refused(0, format!("malformed {kind} command: {e}"));
    let command = match kind {
        "goal" => Command::Goal(serde_json::from_slice(payload).map_err(bad)?),
        "cancel" => Command::Cancel(serde_json::from_slice(payload).map_err(bad)?),
        "estop" => Command::Estop(serde_json::from_slice(payload).map_err(bad)?),
        "initial_pose" => Command::InitialPose(serde_json::from_slice(payload).map_err(bad)?),
        other => {
            return Err(Reply::refused(
                0,
                format!("unknown command `{other}`; known: goal, cancel, estop, initial_pose"),
            ))
        }
    };
    validate(command)
}

/// The checks every command passes however it came (JSON on `cmd/<kind>`, a ROS 2 message):
/// its sender, finite numbers, tolerances and spreads within their bounds.
pub fn validate(command: Command) -> Result<Command, Reply> {
    let (sender, seq) = command.id();
    if sender.is_empty() || sender.len() > 47 || sender.chars().any(char::is_control) {
        return Err(Reply::refused(
            seq,
            "sender must be 1 to 47 bytes, no control characters",
        ));
    }
    if let Command::Goal(g) = &command {
        finite(&[("x_m", g.x_m), ("y_m", g.y_m)]).map_err(|m| Reply::refused(seq, m))?;
        if g.theta_rad.is_some_and(|t| !t.is_finite()) {
            return Err(Reply::refused(seq, "theta_rad must be a finite number"));
        }
        if g.tolerance_m
            .is_some_and(|t| !(t.is_finite() && (0.0..=10.0).contains(&t)))
        {
            return Err(Reply::refused(seq, "tolerance_m must be between 0 and 10"));
        }
    }
    if let Command::InitialPose(p) = &command {
        finite(&[("x_m", p.x_m), ("y_m", p.y_m), ("theta_rad", p.theta_rad)])
            .map_err(|m| Reply::refused(seq, m))?;
        let (xy, th) = (p.sigma_xy(), p.sigma_theta());
        if !(xy.is_finite() && xy > 0.0 && xy <= InitialPoseCommand::MAX_SIGMA_XY_M) {
            return Err(Reply::refused(
                seq,
                format!(
                    "sigma_xy_m must be above 0 and at most {}",
                    InitialPoseCommand::MAX_SIGMA_XY_M
                ),
            ));
        }
        if !(th.is_finite() && th > 0.0 && th <= std::f64::consts::PI) {
            return Err(Reply::refused(
                seq,
                "sigma_theta_rad must be above 0 and at most pi",
            ));
        }
    }
    Ok(command)
}

/// Whether `command` is allowed by the bridge's `commands` list.
pub fn permitted(command: &Command, allowed: &[Permission]) -> Result<(), Reply> {
    let needed = command.permission();
    if allowed.contains(&needed) {
        Ok(())
    } else {
        Err(Reply::refused(
            command.id().1,
            format!("{needed:?} is not allowed on this robot (the bridge's `commands`)"),
        ))
    }
}

/// Whether a goal or a pose at (`x_m`, `y_m`) lies on the map's free cells.
pub fn on_free_cell(info: &GridInfo, cells: &[u8], x_m: f64, y_m: f64) -> Result<(), String> {
    let res = info.resolution_m;
    let (w, h) = (info.width_cells as usize, info.height_cells as usize);
    if !(res.is_finite() && res > 0.0) || cells.len() != w * h {
        return Err("the map is not readable".into());
    }
    let c = ((x_m - info.origin.x_m) / res).floor();
    let r = ((y_m - info.origin.y_m) / res).floor();
    if !(c >= 0.0 && r >= 0.0 && (c as usize) < w && (r as usize) < h) {
        return Err(format!("({x_m}, {y_m}) is outside the map"));
    }
    if cells[r as usize * w + c as usize] != GridInfo::FREE {
        return Err(format!("({x_m}, {y_m}) is inside an obstacle"));
    }
    Ok(())
}

/// Refused commands: counted per kind, and logged at most once per period (a flood of bad
/// commands must not flood the `log` topic and the supervisor's terminal); the next line logged
/// says how many were left out. Pure: the caller passes the time.
#[derive(Debug, Default)]
pub struct RefusalLog {
    last_logged_ns: Option<u64>,
    suppressed: u64,
    by_kind: std::collections::BTreeMap<String, u64>,
}

impl RefusalLog {
    /// At most one refusal line per this many nanoseconds.
    pub const PERIOD_NS: u64 = 1_000_000_000;

    /// The most kinds counted apart; the rest count under `other` (the kind is the sender's).
    pub const MAX_KINDS: usize = 16;

    /// Counts a refusal of a `kind` command at `now_ns`: `Some(n)` when it is to be logged, `n`
    /// refusals having been left out of the log since the last line; `None` to leave it out.
    pub fn refused(&mut self, kind: &str, now_ns: u64) -> Option<u64> {
        let key = if self.by_kind.contains_key(kind) || self.by_kind.len() < Self::MAX_KINDS {
            kind
        } else {
            "other"
        };
        *self.by_kind.entry(key.to_string()).or_insert(0) += 1;
        let due = self
            .last_logged_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= Self::PERIOD_NS);
        if due {
            self.last_logged_ns = Some(now_ns);
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }

    /// Refusals so far, per command kind.
    pub fn by_kind(&self) -> &std::collections::BTreeMap<String, u64> {
        &self.by_kind
    }

    /// Refusals so far.
    pub fn total(&self) -> u64 {
        self.by_kind.values().sum()
    }
}

/// The replies already given, per sender: a retry gets the same reply, an older sequence number
/// is refused.
#[derive(Debug, Default)]
pub struct Decided {
    last: HashMap<String, (u64, Reply)>,
}

impl Decided {
    /// The most senders remembered; the table is cleared past it (a sender then starts afresh).
    pub const MAX_SENDERS: usize = 256;

    /// The reply already given to this command, or a refusal when its number is older than the
    /// sender's last; `None` when it is new.
    pub fn earlier(&self, sender: &str, seq: u64) -> Option<Reply> {
        let (last, reply) = self.last.get(sender)?;
        if seq == *last {
            Some(reply.clone())
        } else if seq < *last {
            Some(Reply::refused(
                seq,
                format!("sequence number {seq} is older than {last}, this sender's last"),
            ))
        } else {
            None
        }
    }

    /// Remembers the reply to a new command.
    pub fn record(&mut self, sender: &str, seq: u64, reply: &Reply) {
        if self.last.len() >= Self::MAX_SENDERS && !self.last.contains_key(sender) {
            self.last.clear();
        }
        self.last.insert(sender.to_string(), (seq, reply.clone()));
    }
}

#[cfg(test)]
mod tests;
