//! One motion-control cycle as a pure state machine: commands, stops and measurements in,
//! the actuation out, with `now` as an argument (docs/kinematics.md). The process
//! (`crate::service`) only moves messages.
//!
//! The order of authority, highest first:
//! 1. the **emergency stop**: latched by the `estop` topic or a bumper, released only by the
//!    topic; while latched the output is zero at once (the wheels are braked), whatever else says.
//!    With `bumper.mode = "hold"` a bumper stops the robot the same way only while pressed and
//!    for `hold_ms` after;
//! 2. the **dead-man**: a command older than `cmd_timeout_ms` is replaced by zero, reached at the
//!    braking limit (a controlled stop);
//! 3. the **protective stop**: forward speed is capped so that the robot can brake before what
//!    the laser sees ahead, keeping a margin; no planner can override it;
//! 4. the **limits**: speed, yaw rate, acceleration and braking of the robot description;
//! 5. inverse kinematics and, for efforts, the wheel-speed **PID** with feed-forward.

use std::path::PathBuf;

use serde::Deserialize;
use strata_core::robot::RobotDescription;
use strata_interfaces::msg::{CarCommand, LaserScan, Twist2D, WheelCommand, WheelCommandMode};
use strata_interfaces::EnumField;

use crate::kinematics::DiffDrive;
use crate::odometry::Integration;
use crate::pid::{Pid, PidGains};
use crate::safety::{protective_limit, Limiter};

/// How wheel commands are produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// Wheel-speed PID on the measured speeds, sending efforts (the default).
    #[default]
    Pid,
    /// Send speed setpoints to a driver with its own speed loop.
    Speed,
}

/// Which kind of base motion control drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Drive {
    /// Differential drive: `cmd_vel` in, `wheel_cmd` out (the default).
    #[default]
    Differential,
    /// Car-like (Qu, Wang & Plaisted 2004): `car_cmd` (speed, steering rate) in, `car_drive` out, with the same
    /// limits, dead-man and stops.
    Car,
}

/// `[protective_stop]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtectiveStop {
    /// Whether the laser may stop the robot.
    pub enabled: bool,
    /// Extra distance kept beyond the braking distance, metres.
    pub margin_m: f64,
    /// A laser silent this long (deployment time since the newest scan's stamp) stops the
    /// robot until scans come again: a protective stop cannot protect on a stale scan, ms.
    pub scan_timeout_ms: u64,
}

impl Default for ProtectiveStop {
    fn default() -> Self {
        Self {
            enabled: true,
            margin_m: 0.10,
            scan_timeout_ms: 500,
        }
    }
}

/// What a bumper contact does (`bumper = { mode = ..., hold_ms = ... }`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BumperMode {
    /// Latch the emergency stop, released only by the `estop` topic (an operator).
    #[default]
    Latch,
    /// Stop at once, and stay stopped while pressed and for `hold_ms` after the contact
    /// clears; then drive again (a protective stop that resets itself, as a robot among people
    /// needs when someone walks into it).
    Hold,
}

/// `[bumper]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BumperStop {
    /// Latch or hold.
    pub mode: BumperMode,
    /// With `hold`: how long the robot stays stopped after the contact cleared, ms.
    pub hold_ms: u64,
}

impl Default for BumperStop {
    fn default() -> Self {
        Self {
            mode: BumperMode::Latch,
            hold_ms: 1000,
        }
    }
}

/// `[process.config]` of a motion process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Differential or car-like base.
    pub drive: Drive,
    /// Steering rate limit of a car-like base, rad/s.
    pub max_steering_rate_radps: f64,
    /// Distance between the axles of a car-like base, metres: its encoders ride the rear axle,
    /// and its odometry is of the guide point half this ahead (the simulator's `car.axle_distance_m`).
    pub axle_distance_m: f64,
    /// PID or speed setpoints.
    pub control: Control,
    /// Wheel-speed PID gains (effort per rad/s of error).
    pub pid: PidGains,
    /// Feed-forward effort per rad/s of setpoint (1 / the motor's no-load speed).
    pub feedforward_per_radps: f64,
    /// A `cmd_vel` older than this brings the robot to a controlled stop, ms.
    pub cmd_timeout_ms: u64,
    /// Calibration file (from `strata calibrate umbmark`), relative to the manifest.
    pub calibration_file: Option<PathBuf>,
    /// Odometry integration rule.
    pub odometry: Integration,
    /// Laser-based protective stop.
    pub protective_stop: ProtectiveStop,
    /// What a bumper contact does.
    pub bumper: BumperStop,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            drive: Drive::Differential,
            max_steering_rate_radps: 1.0,
            axle_distance_m: 0.4,
            control: Control::Pid,
            pid: PidGains {
                kp: 0.05,
                ki: 1.0,
                kd: 0.0,
                output_limit: 1.0,
            },
            feedforward_per_radps: 1.0 / 30.0,
            cmd_timeout_ms: 300,
            calibration_file: None,
            odometry: Integration::ExactArc,
            protective_stop: ProtectiveStop::default(),
            bumper: BumperStop::default(),
        }
    }
}

/// What the cycle sends to the base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuation {
    /// Wheel speeds or efforts, for a differential drive.
    Wheels(WheelCommand),
    /// Speed and steering rate, for a car-like base.
    Car(CarCommand),
}

/// Something worth telling the operator, from one call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlEvent {
    /// The emergency stop latched.
    EstopEngaged,
    /// The emergency stop was released.
    EstopReleased,
    /// A bumper latched the emergency stop.
    BumperEngaged,
    /// A bumper stopped the robot until the contact clears (`hold`).
    BumperHeld,
    /// The contact cleared and the hold time passed: driving again.
    BumperCleared,
    /// The command went stale: controlled stop.
    CommandStale,
    /// The protective stop engaged (`n`-th time).
    ProtectiveEngaged {
        /// Engagements so far.
        n: u64,
    },
}

/// A command with a NaN or an infinity: ignored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("command holds a non-finite number: ignored")]
pub struct NotFinite;

/// The controller's state between cycles.
#[derive(Debug, Clone)]
pub struct MotionController {
    config: Config,
    robot: RobotDescription,
    kinematics: DiffDrive,
    dt_s: f64,
    timeout_ns: u64,
    pids: (Pid, Pid),
    limiter: Limiter,
    command: Twist2D,
    steering_rate_radps: f64,
    command_ns: Option<u64>,
    stale_reported: bool,
    estop_latched: bool,
    /// `hold`: pressed now, or stopped until this deployment time after it cleared.
    bumper_pressed: bool,
    bumper_hold_until_ns: Option<u64>,
    scan: Option<LaserScan>,
    measured_radps: (f64, f64),
    protective_active: bool,
    n_protective: u64,
}

impl MotionController {
    /// At rest, not latched, with no command yet. `config` must have passed `check_config`.
    pub fn new(config: &Config, robot: &RobotDescription) -> Self {
        Self {
            config: config.clone(),
            robot: *robot,
            kinematics: DiffDrive {
                wheel_radius_m: robot.wheel_radius_m,
                wheelbase_m: robot.wheelbase_m,
            },
            dt_s: 1.0 / config.rate_hz,
            timeout_ns: config.cmd_timeout_ms.saturating_mul(1_000_000),
            pids: (Pid::new(config.pid), Pid::new(config.pid)),
            limiter: Limiter::new(&robot.limits),
            command: Twist2D::default(),
            steering_rate_radps: 0.0,
            command_ns: None,
            stale_reported: false,
            estop_latched: false,
            bumper_pressed: false,
            bumper_hold_until_ns: None,
            scan: None,
            measured_radps: (0.0, 0.0),
            protective_active: false,
            n_protective: 0,
        }
    }

    /// Whether the emergency stop is latched.
    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }

    /// The last limited command (what the base is asked to do).
    pub fn current(&self) -> Twist2D {
        self.limiter.current()
    }

    /// A `cmd_vel`, received at `now_ns`.
    pub fn velocity_command(&mut self, twist: Twist2D, now_ns: u64) -> Result<(), NotFinite> {
        if !(twist.v_mps.is_finite() && twist.omega_radps.is_finite()) {
            return Err(NotFinite);
        }
        self.command = twist;
        self.fresh_command(now_ns);
        Ok(())
    }

    /// A `car_cmd` (speed, steering rate), received at `now_ns`; ignored by a differential drive.
    pub fn car_command(
        &mut self,
        speed_mps: f64,
        steering_rate_radps: f64,
        now_ns: u64,
    ) -> Result<(), NotFinite> {
        if !(speed_mps.is_finite() && steering_rate_radps.is_finite()) {
            return Err(NotFinite);
        }
        if self.config.drive == Drive::Car {
            self.command = Twist2D {
                v_mps: speed_mps,
                omega_radps: 0.0,
            };
            self.steering_rate_radps = steering_rate_radps;
            self.fresh_command(now_ns);
        }
        Ok(())
    }

    fn fresh_command(&mut self, now_ns: u64) {
        self.command_ns = Some(now_ns);
        self.stale_reported = false;
    }

    /// An `estop` message: `Ok(true)` engages, `Ok(false)` releases, and an unreadable request
    /// (`Err`) engages, failing safe.
    pub fn estop<E>(&mut self, engage: Result<bool, E>) -> Option<ControlEvent> {
        let engage = engage.unwrap_or(true);
        let changed = engage != self.estop_latched;
        self.estop_latched = engage;
        changed.then_some(if engage {
            ControlEvent::EstopEngaged
        } else {
            ControlEvent::EstopReleased
        })
    }

    /// A bumper reading at `now_ns`. `latch`: any contact latches the emergency stop (released
    /// only by `estop`). `hold`: the robot stops while pressed and for `hold_ms` after.
    pub fn bumper(&mut self, pressed: bool, now_ns: u64) -> Option<ControlEvent> {
        match self.config.bumper.mode {
            BumperMode::Latch => {
                if pressed && !self.estop_latched {
                    self.estop_latched = true;
                    return Some(ControlEvent::BumperEngaged);
                }
                None
            }
            BumperMode::Hold => {
                let was_stopped = self.bumper_stopped(now_ns);
                if !pressed && self.bumper_pressed {
                    let hold = self.config.bumper.hold_ms.saturating_mul(1_000_000);
                    self.bumper_hold_until_ns = Some(now_ns.saturating_add(hold));
                }
                self.bumper_pressed = pressed;
                (pressed && !was_stopped).then_some(ControlEvent::BumperHeld)
            }
        }
    }

    /// Whether a `hold` bumper stop holds the robot at `now_ns`.
    fn bumper_stopped(&self, now_ns: u64) -> bool {
        self.bumper_pressed || self.bumper_hold_until_ns.is_some_and(|t| now_ns < t)
    }

    /// The newest laser scan, for the protective stop.
    pub fn scan(&mut self, scan: &LaserScan) {
        self.scan = Some(*scan);
    }

    /// Measured wheel speeds, rad/s (non-finite readings count as 0: nothing to close on).
    pub fn measured(&mut self, left_radps: f64, right_radps: f64) {
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.measured_radps = (finite(left_radps), finite(right_radps));
    }

    /// One control cycle at `now_ns`: the actuation to send, and what is worth reporting.
    pub fn tick(&mut self, now_ns: u64) -> (Actuation, Option<ControlEvent>) {
        let mut event = None;
        let fresh = self
            .command_ns
            .is_some_and(|t| now_ns.saturating_sub(t) <= self.timeout_ns);
        if !fresh && self.command_ns.is_some() && !self.stale_reported {
            self.stale_reported = true;
            event = Some(ControlEvent::CommandStale);
        }
        if !self.bumper_pressed && self.bumper_hold_until_ns.is_some_and(|t| now_ns >= t) {
            self.bumper_hold_until_ns = None;
            event = event.or(Some(ControlEvent::BumperCleared));
        }
        let held = self.bumper_stopped(now_ns);
        let driving = fresh && !self.estop_latched && !held;
        let mut target = if driving {
            self.command
        } else {
            Twist2D::default()
        };
        if self.config.protective_stop.enabled {
            if let Some(scan) = &self.scan {
                let timeout_ns = self.config.protective_stop.scan_timeout_ms * 1_000_000;
                let silent = now_ns.saturating_sub(scan.header.stamp_ns) > timeout_ns;
                let limited = if silent {
                    0.0
                } else {
                    protective_limit(
                        scan,
                        &self.robot,
                        self.limiter.current().v_mps,
                        target.v_mps,
                        self.config.protective_stop.margin_m,
                    )
                };
                if limited != target.v_mps && !self.protective_active {
                    self.protective_active = true;
                    self.n_protective += 1;
                    event = event.or(Some(ControlEvent::ProtectiveEngaged {
                        n: self.n_protective,
                    }));
                } else if limited == target.v_mps {
                    self.protective_active = false;
                }
                target.v_mps = limited;
            }
        }
        let out = if self.estop_latched || held {
            self.limiter.stop_now()
        } else {
            self.limiter.step(target, self.dt_s)
        };
        if self.config.drive == Drive::Car {
            let limit = self.config.max_steering_rate_radps;
            let rate = if driving {
                self.steering_rate_radps.clamp(-limit, limit)
            } else {
                0.0
            };
            let car = CarCommand {
                speed_mps: out.v_mps,
                steering_rate_radps: rate,
                ..Default::default()
            };
            return (Actuation::Car(car), event);
        }
        let refs = self.kinematics.inverse(out.v_mps, out.omega_radps);
        let msg = match self.config.control {
            Control::Speed => WheelCommand {
                mode: EnumField::new(WheelCommandMode::Speed),
                left: refs.left_radps,
                right: refs.right_radps,
                ..Default::default()
            },
            Control::Pid => {
                let measured = self.measured_radps;
                let at_rest = out.v_mps == 0.0
                    && out.omega_radps == 0.0
                    && measured.0.abs() < 0.05
                    && measured.1.abs() < 0.05;
                if self.estop_latched || held || at_rest {
                    self.pids.0.reset();
                    self.pids.1.reset();
                }
                let ff = self.config.feedforward_per_radps;
                let dt = self.dt_s;
                let l = ff * refs.left_radps + self.pids.0.step(refs.left_radps - measured.0, dt);
                let r = ff * refs.right_radps + self.pids.1.step(refs.right_radps - measured.1, dt);
                WheelCommand {
                    mode: EnumField::new(WheelCommandMode::Effort),
                    left: l.clamp(-1.0, 1.0),
                    right: r.clamp(-1.0, 1.0),
                    ..Default::default()
                }
            }
        };
        (Actuation::Wheels(msg), event)
    }
}

#[cfg(test)]
mod tests;
