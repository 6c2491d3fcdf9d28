//! `strata-sim`: the simulated robot.
//!
//! Physics at `physics_hz` in deployment time (several steps per wake-up at a raised time
//! scale), deterministic given the seed and the commands: a differential-drive plant with motor
//! dynamics and the systematic errors UMBmark measures (driven by `wheel_cmd`), or a kinematic
//! unicycle (driven by `cmd_vel`). Sensors: encoders (`wheel_state`), a ray-cast laser (`scan`),
//! bumpers; a localization stand-in (`pose`); ground truth with collisions and clearance. A motor
//! driver watchdog brakes the wheels when `wheel_cmd` goes stale.

#![warn(missing_docs)]

pub mod plant;
pub mod sensors;

use std::path::PathBuf;
use std::time::Duration;

use rand::SeedableRng;
use serde::Deserialize;
use strata_interfaces::catalogue::{
    BUMPER, CAR_DRIVE, CMD_VEL, GROUND_TRUTH, POSE, SCAN, WHEEL_CMD, WHEEL_STATE,
};
use strata_interfaces::msg::{
    Bumper, GroundTruth, Header, Pose2D, PoseEstimate, Twist2D, WheelCommandMode, WheelState,
};
use strata_interfaces::Flag;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

use crate::plant::{
    CarParams, CarPlant, DiffDriveGeometry, DiffDrivePlant, Motor, Unicycle, WheelInput,
};
use crate::sensors::{Encoders, LaserConfig, Localization};
use strata_core::robot::{MotionLimits, RobotDescription};
use strata_core::world::{self, World};

/// Which plant to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// Differential drive with motors, driven by `wheel_cmd` (the default).
    #[default]
    DiffDrive,
    /// Kinematic unicycle driven by `cmd_vel` directly (no motion tier needed).
    Unicycle,
    /// Car-like robot (Qu, Wang & Plaisted 2004) driven by `car_drive` (speed, steering rate) from motion.
    Car,
}

/// Systematic errors of the simulated robot relative to the robot description.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Errors {
    /// Right wheel diameter over left, minus 1, in percent (0.5: right 0.5 % larger; the mean
    /// diameter stays nominal).
    pub wheel_diameter_ratio_pct: f64,
    /// Actual wheelbase over nominal, minus 1, in percent.
    pub wheelbase_pct: f64,
}

impl Default for Errors {
    fn default() -> Self {
        Self {
            wheel_diameter_ratio_pct: 0.0,
            wheelbase_pct: 0.0,
        }
    }
}

/// `[process.config]` of a sim process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// World file (TOML world or Moving AI `.map`), relative to the manifest. None: open space.
    pub world: Option<PathBuf>,
    /// The plant.
    pub plant: PlantKind,
    /// Physics rate, Hz (deployment time).
    pub physics_hz: f64,
    /// Ground truth and bumper rate, Hz.
    pub publish_hz: f64,
    /// Encoder rate, Hz.
    pub encoder_hz: f64,
    /// A wheel (or cmd_vel) command older than this brakes the wheels, ms.
    pub command_timeout_ms: u64,
    /// Start pose x, metres.
    pub start_x_m: f64,
    /// Start pose y, metres.
    pub start_y_m: f64,
    /// Start heading, radians.
    pub start_theta_rad: f64,
    /// Random seed (noise).
    pub seed: u64,
    /// Motors.
    pub motor: Motor,
    /// Encoder counts per wheel revolution.
    pub ticks_per_rev: u32,
    /// Standard deviation of the jitter of each encoder reading, counts (does not accumulate).
    pub encoder_noise_ticks: f64,
    /// Systematic errors.
    pub errors: Errors,
    /// Laser.
    pub laser: LaserConfig,
    /// Localization stand-in.
    pub localization: Localization,
    /// Car-like plant parameters.
    pub car: CarParams,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            world: None,
            plant: PlantKind::DiffDrive,
            physics_hz: 1000.0,
            publish_hz: 50.0,
            encoder_hz: 200.0,
            command_timeout_ms: 250,
            start_x_m: 0.0,
            start_y_m: 0.0,
            start_theta_rad: 0.0,
            seed: 1,
            motor: Motor {
                no_load_speed_radps: 30.0,
                time_constant_s: 0.05,
            },
            ticks_per_rev: 4096,
            encoder_noise_ticks: 0.5,
            errors: Errors::default(),
            laser: LaserConfig::default(),
            localization: Localization::default(),
            car: CarParams::default(),
        }
    }
}

/// Parses and validates a sim process's configuration, and loads its world.
pub fn check_config(spec: &ProcessSpec) -> Result<(Config, World), FileError> {
    let config: Config = spec.parse_config()?;
    let bad = |m: &str| spec.config_error(m.to_string());
    if !(config.physics_hz.is_finite() && config.physics_hz >= 100.0) {
        return Err(bad("physics_hz must be at least 100"));
    }
    for (name, hz) in [
        ("publish_hz", config.publish_hz),
        ("encoder_hz", config.encoder_hz),
        ("laser.rate_hz", config.laser.rate_hz),
        ("localization.rate_hz", config.localization.rate_hz),
    ] {
        if !(hz.is_finite() && hz > 0.0 && hz <= config.physics_hz) {
            return Err(bad(&format!(
                "{name} must be positive and at most physics_hz"
            )));
        }
    }
    if ![config.start_x_m, config.start_y_m, config.start_theta_rad]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(bad("the start pose must hold finite numbers"));
    }
    let m = config.motor;
    if !(m.no_load_speed_radps > 0.0
        && m.time_constant_s > 0.0
        && m.no_load_speed_radps.is_finite()
        && m.time_constant_s.is_finite())
    {
        return Err(bad(
            "motor.no_load_speed_radps and motor.time_constant_s must be positive",
        ));
    }
    let e = config.errors;
    if !(e.wheel_diameter_ratio_pct.abs() < 20.0 && e.wheelbase_pct.abs() < 20.0) {
        return Err(bad("errors must be within ±20 %"));
    }
    if config.ticks_per_rev == 0
        || !(config.encoder_noise_ticks.is_finite() && config.encoder_noise_ticks >= 0.0)
    {
        return Err(bad(
            "ticks_per_rev must be positive and encoder_noise_ticks not negative",
        ));
    }
    config.laser.validate().map_err(|m| bad(&m))?;
    config.localization.validate().map_err(|m| bad(&m))?;
    let world = match &config.world {
        Some(path) => world::load(&spec.resolve(path))?,
        None => World::open_space(),
    };
    Ok((config, world))
}

/// The robot's actual geometry given the nominal description and the errors.
pub fn actual_geometry(robot: &RobotDescription, e: &Errors) -> DiffDriveGeometry {
    let ratio = 1.0 + e.wheel_diameter_ratio_pct / 100.0;
    let r = robot.wheel_radius_m;
    DiffDriveGeometry {
        left_radius_m: 2.0 * r / (1.0 + ratio),
        right_radius_m: 2.0 * r * ratio / (1.0 + ratio),
        wheelbase_m: robot.wheelbase_m * (1.0 + e.wheelbase_pct / 100.0),
    }
}

enum Plant {
    Diff(DiffDrivePlant),
    Uni(Unicycle, MotionLimits),
    Car(CarPlant, MotionLimits),
}

impl Plant {
    fn pose(&self) -> Pose2D {
        match self {
            Plant::Diff(p) => p.pose(),
            Plant::Uni(p, _) => p.pose(),
            Plant::Car(p, _) => p.pose(),
        }
    }
    fn twist(&self) -> Twist2D {
        match self {
            Plant::Diff(p) => p.twist(),
            Plant::Uni(p, _) => p.twist(),
            Plant::Car(p, _) => p.twist(),
        }
    }
}

/// Runs the sim process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let (config, world) = check_config(&ctx.process)?;
    let robot = *ctx.robot();
    let node = ctx.node()?;
    let wheel_cmd = node.subscriber(WHEEL_CMD)?;
    let cmd_vel = node.subscriber(CMD_VEL)?;
    let car_drive = node.subscriber(CAR_DRIVE)?;
    let wheel_state = node.publisher(WHEEL_STATE)?;
    let scan = node.publisher(SCAN)?;
    let bumper = node.publisher(BUMPER)?;
    let ground_truth = node.publisher(GROUND_TRUTH)?;
    let pose = node.publisher(POSE)?;

    let start = Pose2D {
        x_m: config.start_x_m,
        y_m: config.start_y_m,
        theta_rad: config.start_theta_rad,
    };
    let mut plant = match config.plant {
        PlantKind::DiffDrive => Plant::Diff(DiffDrivePlant::new(
            actual_geometry(&robot, &config.errors),
            config.motor,
            start,
        )),
        PlantKind::Unicycle => Plant::Uni(
            Unicycle::at(start.x_m, start.y_m, start.theta_rad),
            robot.limits,
        ),
        PlantKind::Car => Plant::Car(CarPlant::new(config.car, start), robot.limits),
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(config.seed);
    let mut encoders = Encoders::new(config.ticks_per_rev, config.encoder_noise_ticks);
    let mut contact = sensors::ContactMonitor::new(robot.footprint_radius_m);
    let mut appeared = vec![false; world.appearing.len()];

    let step_ns = (1e9 / config.physics_hz) as u64;
    let every = |hz: f64| (1e9 / hz) as u64;
    let (truth_every, enc_every, scan_every, pose_every) = (
        every(config.publish_hz),
        every(config.encoder_hz),
        every(config.laser.rate_hz),
        every(config.localization.rate_hz),
    );
    let timeout_ns = config.command_timeout_ms * 1_000_000;

    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    // Wake every 2 ms of wall time and run as many physics steps as deployment time advanced.
    let tick = ctx
        .clock
        .to_deployment(Duration::from_millis(2))
        .max(Duration::from_nanos(step_ns));
    exec.tick_every(tick);
    let wheel_input = exec.add_input(&wheel_cmd, None);
    let vel_input = exec.add_input(&cmd_vel, None);
    let car_input = exec.add_input(&car_drive, None);
    let mut car_cmd = (0.0, 0.0);

    let t0 = node.clock().now_ns();
    let mut sim_ns = t0;
    let mut input = WheelInput::Speed(0.0, 0.0);
    let mut twist_cmd = Twist2D::default();
    let mut command_ns: Option<u64> = None;
    let mut watchdog_tripped = false;
    let (mut next_truth, mut next_enc, mut next_scan, mut next_pose) =
        (sim_ns, sim_ns, sim_ns, sim_ns);
    tracing::info!(plant = ?config.plant, physics_hz = config.physics_hz, "simulation running");
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == wheel_input => {
                if let Ok(Some(msg)) = wheel_cmd.take_latest() {
                    input = match msg.mode.get() {
                        Ok(WheelCommandMode::Speed) => WheelInput::Speed(msg.left, msg.right),
                        Ok(WheelCommandMode::Effort) => WheelInput::Effort(msg.left, msg.right),
                        Err(e) => {
                            tracing::warn!(error = %e, "wheel_cmd with an invalid mode: braking");
                            WheelInput::Speed(0.0, 0.0)
                        }
                    };
                    command_ns = Some(node.clock().now_ns());
                    watchdog_tripped = false;
                }
            }
            Wake::Data(id) if id == vel_input => {
                if let Ok(Some(msg)) = cmd_vel.take_latest() {
                    if matches!(plant, Plant::Uni(..)) {
                        twist_cmd = msg.twist;
                        command_ns = Some(node.clock().now_ns());
                        watchdog_tripped = false;
                    }
                }
            }
            Wake::Data(id) if id == car_input => {
                if let Ok(Some(msg)) = car_drive.take_latest() {
                    if matches!(plant, Plant::Car(..)) {
                        car_cmd = (msg.speed_mps, msg.steering_rate_radps);
                        command_ns = Some(node.clock().now_ns());
                        watchdog_tripped = false;
                    }
                }
            }
            Wake::Tick { now_ns } => {
                while sim_ns + step_ns <= now_ns {
                    sim_ns += step_ns;
                    let fresh = command_ns.is_some_and(|t| sim_ns.saturating_sub(t) <= timeout_ns);
                    if !fresh && command_ns.is_some() && !watchdog_tripped {
                        watchdog_tripped = true;
                        tracing::warn!("motor driver watchdog: command stale, braking");
                    }
                    let dt = step_ns as f64 * 1e-9;
                    match &mut plant {
                        Plant::Diff(p) => p.step(
                            if fresh {
                                input
                            } else {
                                WheelInput::Speed(0.0, 0.0)
                            },
                            dt,
                        ),
                        Plant::Uni(p, lim) => {
                            p.step(if fresh { twist_cmd } else { Twist2D::default() }, dt, lim)
                        }
                        Plant::Car(p, lim) => {
                            let (v, u2) = if fresh { car_cmd } else { (0.0, 0.0) };
                            p.step(v, u2, dt, lim)
                        }
                    }
                    let t_s = (sim_ns - t0) as f64 * 1e-9;
                    let truth = plant.pose();
                    for (k, a) in world.appearing.iter().enumerate() {
                        if !appeared[k] && sensors::triggered(&a.trigger, t_s, truth) {
                            appeared[k] = true;
                            tracing::info!(obstacle = k, "obstacle appeared");
                        }
                    }
                    let dynamic = sensors::dynamic_obstacles(&world, t_s, &appeared);
                    contact.update(&world, truth, plant.twist(), &dynamic);
                    let header = Header {
                        stamp_ns: sim_ns,
                        seq: 0,
                    };
                    if sim_ns >= next_enc {
                        next_enc += enc_every;
                        if let Plant::Diff(p) = &plant {
                            let (l, r) = encoders.read(p.wheel_angles(), &mut rng);
                            let (wl, wr) = p.wheel_speeds();
                            let _ = wheel_state.publish(WheelState {
                                header,
                                left_ticks: l,
                                right_ticks: r,
                                ticks_per_rev: config.ticks_per_rev,
                                left_radps: wl,
                                right_radps: wr,
                                ..Default::default()
                            });
                        }
                    }
                    if sim_ns >= next_scan {
                        next_scan += scan_every;
                        let _ = scan.publish_with(|msg| {
                            config.laser.scan(
                                &world,
                                truth,
                                robot.laser_mount,
                                &dynamic,
                                &mut rng,
                                msg,
                            );
                            msg.header = header;
                        });
                    }
                    if sim_ns >= next_pose {
                        next_pose += pose_every;
                        let _ = pose.publish(PoseEstimate {
                            header,
                            pose: config.localization.estimate(truth, &mut rng),
                            sigma_xy_m: config.localization.sigma_xy_m,
                            sigma_theta_rad: config.localization.sigma_theta_rad,
                        });
                    }
                    if sim_ns >= next_truth {
                        next_truth += truth_every;
                        let _ = ground_truth.publish(GroundTruth {
                            header,
                            pose: truth,
                            twist: plant.twist(),
                            n_collisions: contact.n_collisions,
                            n_collisions_while_stopped: contact.n_collisions_while_stopped,
                            min_clearance_m: contact.min_clearance_m.min(f64::MAX),
                            clearance_m: contact.clearance_m.min(f64::MAX),
                            in_collision: Flag::new(contact.in_contact),
                            ..Default::default()
                        });
                        let _ = bumper.publish(Bumper {
                            header,
                            contact_bits: contact.bumper_bits,
                        });
                    }
                }
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

#[cfg(test)]
mod tests;
