//! The fault schedule: which fault, into what, at which deployment time — drawn from the seed
//! alone, so the same seed gives the same faults at the same deployment times.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use strata_interfaces::msg::FaultKind;

/// A kind of fault `strata chaos` injects (`--faults`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// SIGKILL a process.
    Kill,
    /// SIGSTOP a process and leave it stopped: the supervisor must see the hang.
    Stop,
    /// A panic or an abort inside a process.
    Crash,
    /// A process's loop stalls for less than its heartbeat timeout.
    Slow,
    /// The simulator's sensors misbehave (scans dropped or NaN, the pose frozen or jumping).
    Sensor,
    /// A rogue publisher writes random bytes into a topic.
    Corrupt,
    /// SIGKILL `strata up` itself, then start it again.
    Supervisor,
    /// The simulator carries the robot 1–3 m away and turns it: the localizer must notice and
    /// find it again.
    Kidnap,
}

impl Class {
    /// Every class, in `--faults` order.
    pub const ALL: [Class; 8] = [
        Class::Kill,
        Class::Stop,
        Class::Crash,
        Class::Slow,
        Class::Sensor,
        Class::Corrupt,
        Class::Supervisor,
        Class::Kidnap,
    ];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Class::Kill => "kill",
            Class::Stop => "stop",
            Class::Crash => "crash",
            Class::Slow => "slow",
            Class::Sensor => "sensor",
            Class::Corrupt => "corrupt",
            Class::Supervisor => "supervisor",
            Class::Kidnap => "kidnap",
        }
    }

    /// Parses `--faults kill,stop,…`; the error names the unknown kind and the known ones.
    pub fn parse_list(text: &str) -> Result<Vec<Class>, String> {
        let mut out = Vec::new();
        for part in text.split(',').map(str::trim) {
            let class = Class::ALL
                .into_iter()
                .find(|c| c.name() == part)
                .ok_or_else(|| {
                    format!(
                        "unknown fault kind `{part}`; the kinds are {}",
                        Class::ALL.map(Class::name).join(", ")
                    )
                })?;
            if !out.contains(&class) {
                out.push(class);
            }
        }
        Ok(out)
    }
}

/// Topics the corrupt fault writes into: the sensor and command streams whose receivers must
/// check what they read. Goals, cancels and the emergency stop are left out: random bytes that
/// happen to form a valid command cannot be told from a real one without an integrity field.
pub const CORRUPT_TOPICS: [&str; 6] = [
    "cmd_vel",
    "wheel_cmd",
    "wheel_state",
    "scan",
    "pose",
    "odom",
];

/// What exactly is injected.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Action {
    /// SIGKILL `process`.
    Kill {
        /// The process.
        process: String,
    },
    /// SIGSTOP `process`.
    Stop {
        /// The process.
        process: String,
    },
    /// A panic or an abort in `process`.
    Crash {
        /// The process.
        process: String,
        /// Whether it aborts (SIGABRT) rather than panics.
        abort: bool,
    },
    /// `process`'s loop stalls for `stall_ms` (wall time).
    Slow {
        /// The process.
        process: String,
        /// How long.
        stall_ms: u32,
    },
    /// A sensor fault in the simulator.
    Sensor {
        /// The simulator process.
        process: String,
        /// Which.
        fault: String,
        /// How long, deployment milliseconds.
        duration_ms: u32,
        /// The pose jump, millimetres (0 for the others).
        magnitude_mm: u32,
        /// The jump's direction.
        seed: u64,
    },
    /// `messages` random messages into `topic`, one every 10 ms.
    Corrupt {
        /// The topic.
        topic: String,
        /// How many.
        messages: u32,
        /// The bytes' seed.
        seed: u64,
    },
    /// SIGKILL the supervisor and start it again.
    Supervisor,
    /// The simulator carries the robot off.
    Kidnap {
        /// The simulator process.
        process: String,
        /// How far, millimetres.
        distance_mm: u32,
        /// The direction and the turn.
        seed: u64,
    },
}

impl Action {
    /// The class it belongs to.
    pub fn class(&self) -> Class {
        match self {
            Action::Kill { .. } => Class::Kill,
            Action::Stop { .. } => Class::Stop,
            Action::Crash { .. } => Class::Crash,
            Action::Slow { .. } => Class::Slow,
            Action::Sensor { .. } => Class::Sensor,
            Action::Corrupt { .. } => Class::Corrupt,
            Action::Supervisor => Class::Supervisor,
            Action::Kidnap { .. } => Class::Kidnap,
        }
    }

    /// The process it aims at, if one.
    pub fn process(&self) -> Option<&str> {
        match self {
            Action::Kill { process }
            | Action::Stop { process }
            | Action::Crash { process, .. }
            | Action::Slow { process, .. }
            | Action::Sensor { process, .. }
            | Action::Kidnap { process, .. } => Some(process),
            _ => None,
        }
    }
}

/// One planned fault: `gap_s` deployment seconds after the one before (or after the
/// deployment came up, for the first fault of each life of the supervisor).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Planned {
    /// Deployment seconds after the previous fault.
    pub gap_s: f64,
    /// What.
    pub action: Action,
}

/// What the schedule draws from.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The seed.
    pub seed: u64,
    /// Kinds to inject; every one appears at least once when `count` allows.
    pub classes: Vec<Class>,
    /// How many faults.
    pub count: usize,
    /// Mean deployment seconds between faults (each gap is drawn in [0.5, 1.5] x this).
    pub mean_gap_s: f64,
    /// Processes faults may aim at.
    pub processes: Vec<String>,
    /// The simulator process (sensor faults), if any.
    pub sim: Option<String>,
    /// The heartbeat timeout, ms: stalls stay below it, less two beats.
    pub heartbeat_timeout_ms: u64,
}

/// Why no schedule can be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// No fault kinds.
    #[error("no fault kinds to inject")]
    EmptyKinds,
    /// Zero faults.
    #[error("the fault count must be at least 1")]
    ZeroCount,
    /// Process faults but no process to aim at.
    #[error("no process to aim process faults at")]
    EmptyTargets,
    /// Sensor or kidnap faults without a simulator.
    #[error("sensor and kidnap faults need a simulator process (service `sim`)")]
    SensorWithoutSimulator,
}

/// Draws the schedule.
pub fn draw(plan: &Plan) -> Result<Vec<Planned>, PlanError> {
    if plan.classes.is_empty() {
        return Err(PlanError::EmptyKinds);
    }
    if plan.count == 0 {
        return Err(PlanError::ZeroCount);
    }
    let needs_process = plan
        .classes
        .iter()
        .any(|c| matches!(c, Class::Kill | Class::Stop | Class::Crash | Class::Slow));
    if needs_process && plan.processes.is_empty() {
        return Err(PlanError::EmptyTargets);
    }
    let needs_sim = plan.classes.contains(&Class::Sensor) || plan.classes.contains(&Class::Kidnap);
    if needs_sim && plan.sim.is_none() {
        return Err(PlanError::SensorWithoutSimulator);
    }
    let mut rng = StdRng::seed_from_u64(plan.seed);
    // Every kind once first (in a seeded order), then any kind.
    let mut first: Vec<Class> = plan.classes.clone();
    for i in (1..first.len()).rev() {
        first.swap(i, rng.random_range(0..=i));
    }
    let stall_max_ms = plan.heartbeat_timeout_ms.saturating_mul(3) / 5;
    let mut out = Vec::with_capacity(plan.count);
    for k in 0..plan.count {
        let class = match first.get(k) {
            Some(&c) => c,
            None => plan.classes[rng.random_range(0..plan.classes.len())],
        };
        let gap_s = plan.mean_gap_s * rng.random_range(0.5..1.5);
        let pick =
            |rng: &mut StdRng| plan.processes[rng.random_range(0..plan.processes.len())].clone();
        let action = match class {
            Class::Kill => Action::Kill {
                process: pick(&mut rng),
            },
            Class::Stop => Action::Stop {
                process: pick(&mut rng),
            },
            Class::Crash => Action::Crash {
                process: pick(&mut rng),
                abort: rng.random_bool(0.5),
            },
            Class::Slow => Action::Slow {
                process: pick(&mut rng),
                stall_ms: rng.random_range(50..=stall_max_ms.max(51)) as u32,
            },
            Class::Sensor => {
                let fault = [
                    FaultKind::ScanDrop,
                    FaultKind::ScanNan,
                    FaultKind::PoseFreeze,
                    FaultKind::PoseJump,
                ][rng.random_range(0..4)];
                Action::Sensor {
                    process: plan.sim.clone().unwrap_or_default(),
                    fault: fault.to_string(),
                    duration_ms: rng.random_range(300..=2000),
                    magnitude_mm: if fault == FaultKind::PoseJump {
                        rng.random_range(200..=1000)
                    } else {
                        0
                    },
                    seed: rng.random(),
                }
            }
            Class::Corrupt => Action::Corrupt {
                topic: CORRUPT_TOPICS[rng.random_range(0..CORRUPT_TOPICS.len())].into(),
                messages: rng.random_range(5..=30),
                seed: rng.random(),
            },
            Class::Supervisor => Action::Supervisor,
            Class::Kidnap => Action::Kidnap {
                process: plan.sim.clone().unwrap_or_default(),
                distance_mm: rng.random_range(1000..=3000),
                seed: rng.random(),
            },
        };
        out.push(Planned { gap_s, action });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(seed: u64, count: usize) -> Plan {
        Plan {
            seed,
            classes: Class::ALL.to_vec(),
            count,
            mean_gap_s: 4.0,
            processes: [
                "sim",
                "motion",
                "planner",
                "behaviors",
                "executive",
                "bridge",
            ]
            .map(String::from)
            .to_vec(),
            sim: Some("sim".into()),
            heartbeat_timeout_ms: 400,
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_schedule_and_another_seed_another() {
        assert_eq!(draw(&plan(7, 50)), draw(&plan(7, 50)));
        assert_ne!(draw(&plan(7, 50)), draw(&plan(8, 50)));
    }

    #[test]
    fn every_kind_comes_first_then_any() {
        let s = draw(&plan(3, 50)).unwrap();
        let mut first: Vec<Class> = s[..8].iter().map(|p| p.action.class()).collect();
        first.sort();
        assert_eq!(first, Class::ALL.to_vec());
        assert_eq!(s.len(), 50);
    }

    #[test]
    fn gaps_stalls_and_durations_stay_in_their_ranges() {
        for p in draw(&plan(11, 500)).unwrap() {
            assert!((2.0..6.0).contains(&p.gap_s), "{p:?}");
            match p.action {
                // Below the 400 ms timeout by two 80 ms beats.
                Action::Slow { stall_ms, .. } => assert!((50..=240).contains(&stall_ms)),
                Action::Sensor {
                    duration_ms,
                    magnitude_mm,
                    ref fault,
                    ..
                } => {
                    assert!((300..=2000).contains(&duration_ms));
                    assert_eq!(magnitude_mm > 0, fault == "pose_jump");
                }
                Action::Corrupt {
                    ref topic,
                    messages,
                    ..
                } => {
                    assert!(CORRUPT_TOPICS.contains(&topic.as_str()));
                    assert!((5..=30).contains(&messages));
                }
                Action::Kidnap { distance_mm, .. } => {
                    assert!((1000..=3000).contains(&distance_mm))
                }
                _ => {}
            }
        }
    }

    #[test]
    fn bad_requests_are_named() {
        assert_eq!(
            Class::parse_list("kill,melt").unwrap_err(),
            "unknown fault kind `melt`; the kinds are kill, stop, crash, slow, sensor, corrupt, supervisor, kidnap"
        );
        assert_eq!(
            Class::parse_list("kill, stop,kill").unwrap(),
            vec![Class::Kill, Class::Stop]
        );
        let mut p = plan(1, 0);
        assert_eq!(draw(&p), Err(PlanError::ZeroCount));
        p.count = 3;
        p.sim = None;
        assert_eq!(draw(&p), Err(PlanError::SensorWithoutSimulator));
        p.classes = Vec::new();
        assert_eq!(draw(&p), Err(PlanError::EmptyKinds));
    }
}
