//! The spin recovery of a lost robot (Nav2's `Spin` behavior): the robot holds while the
//! localizer searches; if the scans have not decided after a while, it turns slowly in place,
//! one whole turn, so that a laser that sees less than a full circle looks everywhere and the
//! search's particles spread in heading; then it holds again, and turns again while still lost.
//! Pure: the localizer's state, the time and whether the way is clear in, a yaw rate out.

use serde::Deserialize;

/// `spin_recovery = { ... }` of a behaviors process.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpinConfig {
    /// Lost and standing this long before the (next) turn, seconds.
    pub after_s: f64,
    /// The turn's yaw rate, rad/s (0: no spin recovery).
    pub speed_radps: f64,
    /// How far one turn goes, radians.
    pub turn_rad: f64,
    /// No turn while a tracked person is within this of the footprint, metres: a turning
    /// robot with a person at arm's length is not what passive safety means.
    pub clearance_m: f64,
}

impl Default for SpinConfig {
    fn default() -> Self {
        Self {
            after_s: 3.0,
            speed_radps: 0.4,
            turn_rad: std::f64::consts::TAU,
            clearance_m: 0.3,
        }
    }
}

impl SpinConfig {
    /// Checks the values, naming the key (`spin_recovery.…`) that is wrong.
    pub fn validate(&self, max_yaw_rate_radps: f64) -> Result<(), String> {
        strata_core::config::positive(&[
            ("spin_recovery.after_s", self.after_s),
            ("spin_recovery.turn_rad", self.turn_rad),
        ])?;
        strata_core::config::non_negative(&[
            ("spin_recovery.speed_radps", self.speed_radps),
            ("spin_recovery.clearance_m", self.clearance_m),
        ])?;
        if self.speed_radps > max_yaw_rate_radps {
            return Err(format!(
                "spin_recovery.speed_radps {} exceeds max_yaw_rate_radps {max_yaw_rate_radps}",
                self.speed_radps
            ));
        }
        Ok(())
    }
}

/// Where the recovery stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Localized (or not lost): nothing to do.
    Idle,
    /// Lost; the next turn starts at this time unless the scans decide first.
    Holding { turn_at_s: f64 },
    /// Turning; this much of the turn is left, radians.
    Turning { left_rad: f64, last_s: f64 },
}

/// The spin recovery's state.
#[derive(Debug, Clone, PartialEq)]
pub struct SpinRecovery {
    config: SpinConfig,
    phase: Phase,
    turns: u32,
}

impl SpinRecovery {
    /// Not lost yet.
    pub fn new(config: SpinConfig) -> Self {
        Self {
            config,
            phase: Phase::Idle,
            turns: 0,
        }
    }

    /// Turns begun so far.
    pub fn turns(&self) -> u32 {
        self.turns
    }

    /// One control cycle at `now_s`: `lost` is the localizer's state, `clear` whether no person
    /// is near. Returns the yaw rate to command (0: hold still). A person near pauses a turn;
    /// being found again ends it at once.
    pub fn step(&mut self, now_s: f64, lost: bool, clear: bool) -> f64 {
        let c = self.config;
        if !lost || c.speed_radps <= 0.0 {
            self.phase = Phase::Idle;
            return 0.0;
        }
        match self.phase {
            Phase::Idle => {
                self.phase = Phase::Holding {
                    turn_at_s: now_s + c.after_s,
                };
                0.0
            }
            Phase::Holding { turn_at_s } if now_s >= turn_at_s && clear => {
                self.turns += 1;
                self.phase = Phase::Turning {
                    left_rad: c.turn_rad,
                    last_s: now_s,
                };
                c.speed_radps
            }
            Phase::Holding { .. } => 0.0,
            Phase::Turning { left_rad, last_s } => {
                // The turn commanded since the last cycle counts as done (a paused one as not).
                let left = left_rad - c.speed_radps * (now_s - last_s).max(0.0);
                if left <= 0.0 {
                    self.phase = Phase::Holding {
                        turn_at_s: now_s + c.after_s,
                    };
                    return 0.0;
                }
                if !clear {
                    // Paused: nothing turned from here on until it is clear again.
                    self.phase = Phase::Turning {
                        left_rad: left,
                        last_s: f64::INFINITY,
                    };
                    return 0.0;
                }
                self.phase = Phase::Turning {
                    left_rad: left,
                    last_s: now_s,
                };
                c.speed_radps
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `s` at 20 Hz from `t0` for `secs`; returns the yaw rates.
    fn run(s: &mut SpinRecovery, t0: f64, secs: f64, lost: bool, clear: bool) -> Vec<f64> {
        let n = (secs * 20.0).round() as usize;
        (0..n)
            .map(|k| s.step(t0 + k as f64 * 0.05, lost, clear))
            .collect()
    }

    #[test]
    fn a_lost_robot_holds_three_seconds_then_turns_once_round_and_holds_again() {
        let mut s = SpinRecovery::new(SpinConfig::default());
        let hold = run(&mut s, 0.0, 3.0, true, true);
        assert!(hold.iter().all(|&w| w == 0.0), "holds first");
        // One whole turn at 0.4 rad/s: 2π / 0.4 = 15.7 s of commands.
        let turn = run(&mut s, 3.0, 17.0, true, true);
        let turned: f64 = turn.iter().map(|w| w * 0.05).sum();
        assert!(
            (turned - std::f64::consts::TAU).abs() < 0.05,
            "one turn: {turned} rad"
        );
        assert_eq!(s.turns(), 1);
        // Then it holds for three seconds again and turns a second time.
        let again = run(&mut s, 20.0, 5.0, true, true);
        assert!(again.iter().any(|&w| w > 0.0));
        assert_eq!(s.turns(), 2);
    }

    #[test]
    fn found_again_the_turn_stops_at_once_and_a_person_near_pauses_it() {
        let mut s = SpinRecovery::new(SpinConfig::default());
        run(&mut s, 0.0, 3.5, true, true);
        assert!(s.step(3.5, true, true) > 0.0, "turning");
        assert_eq!(s.step(3.55, false, true), 0.0, "localized: stops");
        // Lost again: it holds three seconds before turning again.
        assert!(run(&mut s, 4.0, 2.9, true, true).iter().all(|&w| w == 0.0));
        // A person near: no turn starts, and one under way pauses without losing its rest.
        assert!(run(&mut s, 6.9, 2.0, true, false).iter().all(|&w| w == 0.0));
        assert!(s.step(8.9, true, true) > 0.0, "clear again: it turns");
        run(&mut s, 8.95, 5.0, true, true);
        assert!(run(&mut s, 13.95, 4.0, true, false)
            .iter()
            .all(|&w| w == 0.0));
        let rest: f64 = run(&mut s, 17.95, 20.0, true, true)
            .iter()
            .take_while(|&&w| w > 0.0)
            .map(|w| w * 0.05)
            .sum();
        // 5.05 s at 0.4 rad/s were turned before the pause; the rest follows it.
        assert!(
            (rest - (std::f64::consts::TAU - 0.4 * 5.05)).abs() < 0.1,
            "{rest}"
        );
        // Off: never a turn.
        let mut off = SpinRecovery::new(SpinConfig {
            speed_radps: 0.0,
            ..SpinConfig::default()
        });
        assert!(run(&mut off, 0.0, 30.0, true, true)
            .iter()
            .all(|&w| w == 0.0));
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = |c: SpinConfig| c.validate(1.5).unwrap_err();
        assert!(bad(SpinConfig {
            after_s: 0.0,
            ..SpinConfig::default()
        })
        .contains("spin_recovery.after_s"));
        assert!(bad(SpinConfig {
            speed_radps: 2.0,
            ..SpinConfig::default()
        })
        .contains("exceeds max_yaw_rate_radps 1.5"));
        assert!(bad(SpinConfig {
            speed_radps: f64::NAN,
            ..SpinConfig::default()
        })
        .contains("spin_recovery.speed_radps"));
    }
}
