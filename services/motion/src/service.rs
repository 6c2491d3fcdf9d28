//! The motion-control process: `cmd_vel` → limits → inverse kinematics → wheel PID → `wheel_cmd`;
//! encoders → odometry → `odom`; dead-man stop, latched emergency stop (topic and bumpers), and
//! a protective stop from the laser that no planner can override.

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;
use strata_core::robot::RobotDescription;
use strata_interfaces::catalogue::{
    BUMPER, CAR_CMD, CAR_DRIVE, CMD_VEL, ESTOP, ODOM, SCAN, WHEEL_CMD, WHEEL_STATE,
};
use strata_interfaces::msg::{
    CarCommand, LaserScan, Odometry, Twist2D, WheelCommand, WheelCommandMode, WheelState,
};
use strata_interfaces::EnumField;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

use crate::kinematics::DiffDrive;
use crate::odometry::{Integration, Odometer, OdometryParams};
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
}

impl Default for ProtectiveStop {
    fn default() -> Self {
        Self {
            enabled: true,
            margin_m: 0.10,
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
}

impl Default for Config {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            drive: Drive::Differential,
            max_steering_rate_radps: 1.0,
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
        }
    }
}

/// Calibrated odometry parameters, as `strata calibrate umbmark` writes them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Wheelbase, metres.
    pub wheelbase_m: f64,
    /// Left wheel diameter, metres.
    pub left_diameter_m: f64,
    /// Right wheel diameter, metres.
    pub right_diameter_m: f64,
}

/// Parses and validates a motion process's configuration and its calibration file.
pub fn check_config(
    spec: &ProcessSpec,
    robot: &RobotDescription,
) -> Result<(Config, CalibrationFile), FileError> {
    let config: Config = spec.parse_config()?;
    if !(config.rate_hz.is_finite() && (10.0..=2000.0).contains(&config.rate_hz)) {
        return Err(spec.config_error("rate_hz must be between 10 and 2000"));
    }
    let g = config.pid;
    if ![
        g.kp,
        g.ki,
        g.kd,
        g.output_limit,
        config.feedforward_per_radps,
    ]
    .iter()
    .all(|v| v.is_finite() && *v >= 0.0)
    {
        return Err(spec.config_error(
            "pid gains, output_limit and feedforward must be finite and not negative",
        ));
    }
    if config.cmd_timeout_ms == 0 {
        return Err(spec.config_error("cmd_timeout_ms must be positive"));
    }
    let calibration = match &config.calibration_file {
        Some(file) => {
            let base = spec
                .config_source
                .parent()
                .unwrap_or(std::path::Path::new("."));
            let path = base.join(file);
            let c: CalibrationFile = strata_runtime::config::load(&path)?;
            if ![c.wheelbase_m, c.left_diameter_m, c.right_diameter_m]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
            {
                return Err(FileError::new(path, "calibration values must be positive"));
            }
            c
        }
        None => CalibrationFile {
            wheelbase_m: robot.wheelbase_m,
            left_diameter_m: 2.0 * robot.wheel_radius_m,
            right_diameter_m: 2.0 * robot.wheel_radius_m,
        },
    };
    Ok((config, calibration))
}

/// Runs the motion process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let robot = *ctx.robot();
    let (config, calibration) = check_config(&ctx.process, &robot)?;
    let node = ctx.node()?;
    let cmd_vel = node.subscriber(CMD_VEL)?;
    let wheel_state = node.subscriber(WHEEL_STATE)?;
    let estop = node.subscriber(ESTOP)?;
    let bumper = node.subscriber(BUMPER)?;
    let scan = node.subscriber(SCAN)?;
    let wheel_cmd = node.publisher(WHEEL_CMD)?;
    let odom = node.publisher(ODOM)?;
    let car_cmd = node.subscriber(CAR_CMD)?;
    let car_drive = node.publisher(CAR_DRIVE)?;
    let mut steering_rate = 0.0f64;

    let kinematics = DiffDrive {
        wheel_radius_m: robot.wheel_radius_m,
        wheelbase_m: robot.wheelbase_m,
    };
    let mut odo_params = OdometryParams {
        left_diameter_m: calibration.left_diameter_m,
        right_diameter_m: calibration.right_diameter_m,
        wheelbase_m: calibration.wheelbase_m,
        ticks_per_rev: 0.0,
        integration: config.odometry,
    };
    tracing::info!(
        wheelbase_m = calibration.wheelbase_m,
        left_diameter_m = calibration.left_diameter_m,
        right_diameter_m = calibration.right_diameter_m,
        "odometry parameters"
    );
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let dt = period.as_secs_f64();
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(period);
    let in_cmd = exec.add_input(&cmd_vel, None);
    let in_wheels = exec.add_input(&wheel_state, Some(Duration::from_millis(200)));
    let in_estop = exec.add_input(&estop, None);
    let in_bumper = exec.add_input(&bumper, None);
    let in_scan = exec.add_input(&scan, None);
    let in_car = exec.add_input(&car_cmd, None);

    let mut pids = (Pid::new(config.pid), Pid::new(config.pid));
    let mut limiter = Limiter::new(&robot.limits);
    let mut odometer = Odometer::default();
    let mut last_ticks: Option<(i64, i64)> = None;
    let mut measured = (0.0, 0.0);
    let mut command = Twist2D::default();
    let mut command_ns: Option<u64> = None;
    let mut estop_latched = false;
    let mut latest_scan: Option<LaserScan> = None;
    let mut stale_reported = false;
    // Protective-stop engagements, reported at most every 5 s (deployment time).
    let (mut protective_active, mut protective_count) = (false, 0u64);
    let mut protective_logged_ns: Option<u64> = None;
    let timeout_ns = config.cmd_timeout_ms * 1_000_000;

    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == in_cmd => {
                if let Ok(Some(msg)) = cmd_vel.take_latest() {
                    if msg.twist.v_mps.is_finite() && msg.twist.omega_radps.is_finite() {
                        command = msg.twist;
                        command_ns = Some(node.clock().now_ns());
                        stale_reported = false;
                    } else {
                        tracing::warn!("cmd_vel with non-finite numbers ignored");
                    }
                }
            }
            Wake::Data(id) if id == in_car => {
                if let Ok(Some(msg)) = car_cmd.take_latest() {
                    if config.drive == Drive::Car
                        && msg.speed_mps.is_finite()
                        && msg.steering_rate_radps.is_finite()
                    {
                        command = Twist2D {
                            v_mps: msg.speed_mps,
                            omega_radps: 0.0,
                        };
                        steering_rate = msg.steering_rate_radps;
                        command_ns = Some(node.clock().now_ns());
                        stale_reported = false;
                    }
                }
            }
            Wake::Data(id) if id == in_estop => {
                while let Ok(Some(msg)) = estop.receive() {
                    match msg.engage.get() {
                        Ok(true) | Err(_) => {
                            if !estop_latched {
                                tracing::warn!(
                                    source = msg.source.as_str().unwrap_or("?"),
                                    "emergency stop engaged"
                                );
                            }
                            estop_latched = true;
                        }
                        Ok(false) => {
                            if estop_latched {
                                tracing::info!(
                                    source = msg.source.as_str().unwrap_or("?"),
                                    "emergency stop released"
                                );
                            }
                            estop_latched = false;
                        }
                    }
                }
            }
            Wake::Data(id) if id == in_bumper => {
                if let Ok(Some(msg)) = bumper.take_latest() {
                    if msg.any_pressed() && !estop_latched {
                        tracing::warn!(
                            bits = msg.contact_bits,
                            "bumper pressed: emergency stop engaged"
                        );
                        estop_latched = true;
                    }
                }
            }
            Wake::Data(id) if id == in_scan => {
                if let Ok(Some(msg)) = scan.take_latest() {
                    latest_scan = Some(msg);
                }
            }
            Wake::Data(id) if id == in_wheels => {
                let _ = wheel_state.for_each(|msg: &WheelState| {
                    measured = (msg.left_radps, msg.right_radps);
                    odo_params.ticks_per_rev = f64::from(msg.ticks_per_rev.max(1));
                    if let Some((l0, r0)) = last_ticks {
                        odometer.update(
                            &odo_params,
                            (msg.left_ticks - l0) as f64,
                            (msg.right_ticks - r0) as f64,
                        );
                    }
                    last_ticks = Some((msg.left_ticks, msg.right_ticks));
                    let (v, w) = kinematics.forward(crate::kinematics::WheelSpeeds {
                        left_radps: msg.left_radps,
                        right_radps: msg.right_radps,
                    });
                    let _ = odom.publish(Odometry {
                        header: strata_interfaces::msg::Header {
                            stamp_ns: msg.header.stamp_ns,
                            seq: 0,
                        },
                        pose: odometer.pose,
                        twist: Twist2D {
                            v_mps: v,
                            omega_radps: w,
                        },
                        distance_m: odometer.distance_m,
                    });
                });
            }
            Wake::Stale(id) if id == in_wheels => {
                // No encoder data: nothing to close the loop on. Command zero.
                measured = (0.0, 0.0);
            }
            Wake::Tick { now_ns } => {
                let fresh = command_ns.is_some_and(|t| now_ns.saturating_sub(t) <= timeout_ns);
                if !fresh && command_ns.is_some() && !stale_reported {
                    stale_reported = true;
                    tracing::warn!("cmd_vel stale: controlled stop");
                }
                let mut target = if fresh && !estop_latched {
                    command
                } else {
                    Twist2D::default()
                };
                let current_v = limiter.current().v_mps;
                if config.protective_stop.enabled {
                    if let Some(s) = &latest_scan {
                        let limited = protective_limit(
                            s,
                            &robot,
                            current_v,
                            target.v_mps,
                            config.protective_stop.margin_m,
                        );
                        if limited != target.v_mps && !protective_active {
                            protective_active = true;
                            protective_count += 1;
                            if protective_logged_ns
                                .is_none_or(|t| now_ns.saturating_sub(t) >= 5_000_000_000)
                            {
                                protective_logged_ns = Some(now_ns);
                                tracing::warn!(
                                    engagements = protective_count,
                                    "protective stop: obstacle inside the stopping distance"
                                );
                            }
                        } else if limited == target.v_mps {
                            protective_active = false;
                        }
                        target.v_mps = limited;
                    }
                }
                let out = if estop_latched {
                    limiter.stop_now()
                } else {
                    limiter.step(target, dt)
                };
                if config.drive == Drive::Car {
                    let rate = if fresh && !estop_latched {
                        steering_rate.clamp(
                            -config.max_steering_rate_radps,
                            config.max_steering_rate_radps,
                        )
                    } else {
                        0.0
                    };
                    let _ = car_drive.publish(CarCommand {
                        speed_mps: out.v_mps,
                        steering_rate_radps: rate,
                        ..Default::default()
                    });
                    return Flow::Continue;
                }
                let refs = kinematics.inverse(out.v_mps, out.omega_radps);
                let msg = match config.control {
                    Control::Speed => WheelCommand {
                        mode: EnumField::new(WheelCommandMode::Speed),
                        left: refs.left_radps,
                        right: refs.right_radps,
                        ..Default::default()
                    },
                    Control::Pid => {
                        if estop_latched
                            || (out.v_mps == 0.0
                                && out.omega_radps == 0.0
                                && measured.0.abs() < 0.05
                                && measured.1.abs() < 0.05)
                        {
                            pids.0.reset();
                            pids.1.reset();
                        }
                        let ff = config.feedforward_per_radps;
                        let l =
                            ff * refs.left_radps + pids.0.step(refs.left_radps - measured.0, dt);
                        let r =
                            ff * refs.right_radps + pids.1.step(refs.right_radps - measured.1, dt);
                        WheelCommand {
                            mode: EnumField::new(WheelCommandMode::Effort),
                            left: l.clamp(-1.0, 1.0),
                            right: r.clamp(-1.0, 1.0),
                            ..Default::default()
                        }
                    }
                };
                let _ = wheel_cmd.publish(msg);
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}
