//! The motion-control process: `cmd_vel` → limits → inverse kinematics → wheel PID → `wheel_cmd`;
//! encoders → odometry → `odom`; dead-man stop, latched emergency stop (topic and bumpers), and
//! a protective stop from the laser that no planner can override.

use std::time::Duration;

use serde::Deserialize;
use strata_core::robot::RobotDescription;
use strata_interfaces::catalogue::{
    BUMPER, CAR_CMD, CAR_DRIVE, CMD_VEL, ESTOP, ESTOP_STATE, ODOM, SCAN, WHEEL_CMD, WHEEL_STATE,
};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{EstopState, Odometry, Twist2D, WheelState};
use strata_interfaces::{Flag, Name};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

use crate::control::{Actuation, ControlEvent, MotionController};
pub use crate::control::{Config, Control, Drive, ProtectiveStop};
use crate::kinematics::DiffDrive;
use crate::odometry::{Odometer, OdometryParams};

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
    if !(config.axle_distance_m.is_finite() && config.axle_distance_m > 0.0) {
        return Err(spec.config_error("axle_distance_m must be positive"));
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

    let mut wheels = WheelOdometry::new(&config, &robot, &calibration);
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(period);
    let in_cmd = exec.add_input(&cmd_vel, None);
    let in_wheels = exec.add_input(&wheel_state, Some(Duration::from_millis(200)));
    let in_estop = exec.add_input(&estop, None);
    let in_bumper = exec.add_input(&bumper, None);
    let in_scan = exec.add_input(&scan, None);
    let in_car = exec.add_input(&car_cmd, None);

    let mut controller = MotionController::new(&config, &robot);
    // Protective-stop engagements are reported at most every 5 s (deployment time).
    let mut protective_logged_ns: Option<u64> = None;
    // The e-stop as held here (latched): once at start, then on every change.
    let mut estop_out = EstopOut {
        publisher: node.publisher(ESTOP_STATE)?,
        next_update_ns: 0,
    };
    estop_out.publish(false, "start");
    exec.run(|wake| {
        let now_ns = node.clock().now_ns();
        match wake {
            Wake::Data(id) if id == in_cmd => {
                if let Some(msg) = cmd_vel.latest_checked(&node) {
                    if let Err(e) = controller.velocity_command(msg.twist, now_ns) {
                        node.reject("cmd_vel", &e);
                    }
                }
            }
            Wake::Data(id) if id == in_car => {
                if let Ok(Some(msg)) = car_cmd.take_latest() {
                    let (v, rate) = (msg.speed_mps, msg.steering_rate_radps);
                    if let Err(e) = controller.car_command(v, rate, now_ns) {
                        node.reject("car_cmd", &e);
                    }
                }
            }
            Wake::Data(id) if id == in_estop => {
                while let Ok(Some(msg)) = estop.receive() {
                    let source = msg.source.as_str().unwrap_or("?");
                    if let Some(event) = controller.estop(msg.engage.get()) {
                        tracing::info!(source, "emergency stop request");
                        report(Some(event), now_ns, &mut protective_logged_ns);
                        estop_out.publish(controller.estop_latched(), source);
                    }
                }
            }
            Wake::Data(id) if id == in_bumper => {
                if let Ok(Some(msg)) = bumper.take_latest() {
                    let event = controller.bumper(msg.any_pressed(), now_ns);
                    if event.is_some() {
                        tracing::warn!(bits = msg.contact_bits, "bumper contact");
                    }
                    if event == Some(ControlEvent::BumperEngaged) {
                        estop_out.publish(true, "bumper");
                    }
                    report(event, now_ns, &mut protective_logged_ns);
                }
            }
            Wake::Data(id) if id == in_scan => {
                if let Some(msg) = scan.latest_checked(&node) {
                    controller.scan(&msg);
                }
            }
            Wake::Data(id) if id == in_wheels => {
                let _ = wheel_state.for_each(|msg: &WheelState| {
                    if let Err(e) = msg.check() {
                        node.reject("wheel_state", &e);
                        return;
                    }
                    controller.measured(msg.left_radps, msg.right_radps);
                    let odometry = wheels.update(msg, &node);
                    let _ = odom.publish(odometry);
                });
            }
            Wake::Stale(id) if id == in_wheels => {
                // No encoder data: nothing to close the loop on.
                controller.measured(0.0, 0.0);
            }
            Wake::Tick { now_ns } => {
                estop_out.keep_latched(now_ns);
                let (actuation, event) = controller.tick(now_ns);
                report(event, now_ns, &mut protective_logged_ns);
                let _ = match actuation {
                    Actuation::Car(msg) => car_drive.publish(msg),
                    Actuation::Wheels(msg) => wheel_cmd.publish(msg),
                };
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

/// Logs a controller event; protective-stop engagements at most every 5 s (`logged`: when
/// one was last).
fn report(event: Option<ControlEvent>, now_ns: u64, logged: &mut Option<u64>) {
    match event {
        None => {}
        Some(ControlEvent::EstopEngaged) => tracing::warn!("emergency stop engaged"),
        Some(ControlEvent::EstopReleased) => tracing::info!("emergency stop released"),
        Some(ControlEvent::BumperEngaged) => {
            tracing::warn!("bumper pressed: emergency stop engaged")
        }
        Some(ControlEvent::BumperHeld) => {
            tracing::warn!("bumper pressed: stopped until the contact clears")
        }
        Some(ControlEvent::BumperCleared) => tracing::info!("bumper clear: driving again"),
        Some(ControlEvent::CommandStale) => tracing::warn!("cmd_vel stale: controlled stop"),
        Some(ControlEvent::ProtectiveEngaged { n })
            if logged.is_none_or(|t| now_ns.saturating_sub(t) >= 5_000_000_000) =>
        {
            *logged = Some(now_ns);
            tracing::warn!(
                engagements = n,
                "protective stop: obstacle inside the stopping distance"
            );
        }
        Some(ControlEvent::ProtectiveEngaged { .. }) => {}
    }
}

/// `estop_state`, latched: the e-stop as motion control holds it.
struct EstopOut {
    publisher: strata_runtime::Publisher<EstopState>,
    /// When connections are next updated, so that late subscribers get the held state.
    next_update_ns: u64,
}

impl EstopOut {
    /// Subscribers that joined since get the held state (latched) within 100 ms.
    fn keep_latched(&mut self, now_ns: u64) {
        if now_ns >= self.next_update_ns {
            self.publisher.update_connections();
            self.next_update_ns = now_ns + 100_000_000;
        }
    }

    fn publish(&self, latched: bool, source: &str) {
        let msg = EstopState {
            latched: Flag::new(latched),
            source: Name::new(source).unwrap_or_default(),
            ..Default::default()
        };
        if let Err(e) = self.publisher.publish(msg) {
            tracing::warn!(error = %e, "estop_state not published");
        }
    }
}

/// Odometry from the encoders: the calibrated dead reckoning (`odom → base_link`) and the
/// measured twist.
struct WheelOdometry {
    kinematics: DiffDrive,
    params: OdometryParams,
    odometer: Odometer,
    last_ticks: Option<(i64, i64)>,
    drive: Drive,
    axle_distance_m: f64,
}

impl WheelOdometry {
    fn new(config: &Config, robot: &RobotDescription, calibration: &CalibrationFile) -> Self {
        tracing::info!(
            wheelbase_m = calibration.wheelbase_m,
            left_diameter_m = calibration.left_diameter_m,
            right_diameter_m = calibration.right_diameter_m,
            "odometry parameters"
        );
        Self {
            kinematics: DiffDrive {
                wheel_radius_m: robot.wheel_radius_m,
                wheelbase_m: robot.wheelbase_m,
            },
            params: OdometryParams {
                left_diameter_m: calibration.left_diameter_m,
                right_diameter_m: calibration.right_diameter_m,
                wheelbase_m: calibration.wheelbase_m,
                ticks_per_rev: 0.0,
                integration: config.odometry,
            },
            odometer: Odometer::default(),
            last_ticks: None,
            drive: config.drive,
            axle_distance_m: config.axle_distance_m,
        }
    }

    /// One encoder reading in, the odometry at its stamp out.
    fn update(&mut self, msg: &WheelState, node: &strata_runtime::Node) -> Odometry {
        self.params.ticks_per_rev = f64::from(msg.ticks_per_rev.max(1));
        if let Some((l0, r0)) = self.last_ticks {
            let (dl, dr) = (
                msg.left_ticks.wrapping_sub(l0),
                msg.right_ticks.wrapping_sub(r0),
            );
            // More than ten wheel turns between two readings is no wheel: a restarted driver
            // counting from zero, or a corrupt message. Start counting again from this
            // reading, without a jump in odometry.
            let most = i64::from(msg.ticks_per_rev) * 10;
            if dl.abs() > most || dr.abs() > most {
                node.reject(
                    "wheel_state",
                    &format!("encoder jump of {dl}/{dr} ticks: counting from here"),
                );
            } else {
                self.odometer.update(&self.params, dl as f64, dr as f64);
            }
        }
        self.last_ticks = Some((msg.left_ticks, msg.right_ticks));
        let (v, w) = self.kinematics.forward(crate::kinematics::WheelSpeeds {
            left_radps: msg.left_radps,
            right_radps: msg.right_radps,
        });
        Odometry {
            header: strata_interfaces::msg::Header {
                stamp_ns: msg.header.stamp_ns,
                seq: 0,
            },
            pose: match self.drive {
                Drive::Differential => self.odometer.pose,
                Drive::Car => {
                    crate::odometry::ahead_of_axle(self.odometer.pose, self.axle_distance_m / 2.0)
                }
            },
            twist: Twist2D {
                v_mps: v,
                omega_radps: w,
            },
            distance_m: self.odometer.distance_m,
        }
    }
}
