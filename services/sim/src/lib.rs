//! `strata-sim`: the simulated robot.
//!
//! Physics at `physics_hz` in deployment time (several steps per wake-up at a raised time
//! scale), deterministic given the seed and the commands: a differential-drive plant with motor
//! dynamics and the systematic errors UMBmark measures (driven by `wheel_cmd`), or a kinematic
//! unicycle (driven by `cmd_vel`). Sensors: encoders (`wheel_state`), a ray-cast laser (`scan`),
//! bumpers; a localization stand-in (`pose`); ground truth with collisions and clearance. A motor
//! driver watchdog brakes the wheels when `wheel_cmd` goes stale.
//!
//! Beside it, [`camera`]: a synthetic camera, the stand-in for an image driver.

#![warn(missing_docs)]

pub mod camera;
pub mod hopper;
pub mod plant;
pub mod sensors;
pub mod simulation;

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::{
    BUMPER, CAR_DRIVE, CMD_VEL, GROUND_TRUTH, HOPPER_CMD, HOPPER_SENSORS, HOPPER_STATE, POSE, SCAN,
    WHEEL_CMD, WHEEL_STATE,
};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{
    Bumper, FaultKind, GroundTruth, HopperSensors, HopperState, LaserScan, Pose2D, PoseEstimate,
    WheelCommandMode, WheelState,
};
use strata_runtime::config::FileError;
use strata_runtime::fault::InjectedFault;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Publisher, Wake};

use crate::plant::{CarParams, DiffDriveGeometry, Motor, WheelInput};
use crate::sensors::{LaserConfig, Localization};
use crate::simulation::{Command, CommandError, SimEvent, Simulation, Sink};
use strata_core::robot::RobotDescription;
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
    /// The one-legged hopper (Harbick & Sukhatme 2001), driven by `hopper_cmd` (see
    /// [`hopper`]); its settings are the `hopper` table.
    Hopper,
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

/// Where the `pose` topic comes from in a simulated deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// The simulator publishes the ground truth plus white noise (`localization`): an oracle
    /// no real robot has, for tests of other tiers that need a perfect pose. Never the default
    /// and in no example manifest.
    Oracle,
    /// The simulator publishes no pose, as a robot's drivers do not: a `localization`
    /// process estimates it from `odom` and `scan`.
    #[default]
    None,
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
    /// Whether the simulator publishes the oracle pose (`"oracle"`) or none (`"none"`: a
    /// `localization` process does).
    pub pose_source: PoseSource,
    /// The oracle pose's noise and rate (`pose_source = "oracle"`).
    pub localization: Localization,
    /// Car-like plant parameters.
    pub car: CarParams,
    /// The hopper plant's settings (`plant = "hopper"`).
    pub hopper: hopper::HopperConfig,
    /// Real-time scheduling (applied by the hopper plant's loop).
    pub realtime: strata_runtime::realtime::RealtimeConfig,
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
            pose_source: PoseSource::None,
            localization: Localization::default(),
            car: CarParams::default(),
            hopper: hopper::HopperConfig::default(),
            realtime: Default::default(),
        }
    }
}

/// Parses and validates a sim process's configuration, and loads its world.
pub fn check_config(spec: &ProcessSpec) -> Result<(Config, World), FileError> {
    let config: Config = spec.parse_config()?;
    let bad = |m: &str| spec.config_error(m.to_string());
    if !(config.physics_hz.is_finite()
        && (100.0..=simulation::MAX_PHYSICS_HZ).contains(&config.physics_hz))
    {
        return Err(bad(&format!(
            "physics_hz must be between 100 and {}",
            simulation::MAX_PHYSICS_HZ
        )));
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
    if config.plant == PlantKind::Hopper {
        config.hopper.validate().map_err(|m| bad(&m))?;
    }
    config.realtime.validate().map_err(|m| bad(&m))?;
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

/// Publishes what the simulation produces; a failed send is counted by the node.
struct Publishers {
    wheel_state: Publisher<WheelState>,
    scan: Publisher<LaserScan>,
    /// The oracle pose; `None` with `pose_source = "none"`.
    pose: Option<Publisher<PoseEstimate>>,
    ground_truth: Publisher<GroundTruth>,
    bumper: Publisher<Bumper>,
    /// A sensor fault `strata chaos` injected, while it lasts.
    fault: Option<SensorFault>,
    /// Wheel radius, metres: a pose jump without an oracle pose is a wheel slip this far.
    wheel_radius_m: f64,
    /// Encoder counts the wheels slipped by (pose jumps on a deployment that localizes),
    /// added to every reading from the slip on: odometry does not get them back.
    slip_ticks: i64,
}

/// A sensor fault under way: what the laser and the localization publish instead. Where the
/// simulator gives no pose (a `localization` process estimates it), the pose faults act on
/// that estimate's inputs: a frozen pose is a laser that repeats its last scan (a stuck
/// driver), a jump a wheel slip (the odometry jumps; the wheels' speed loop is not fooled for
/// longer than one reading).
#[derive(Debug, Clone)]
struct SensorFault {
    kind: FaultKind,
    until_ns: u64,
    /// The pose a frozen estimate repeats (the last one before the fault).
    frozen: Option<PoseEstimate>,
    /// The scan a stuck laser repeats (with new stamps).
    frozen_scan: Option<Box<LaserScan>>,
    /// Whether this jump's slip was applied.
    slipped: bool,
    /// The offset a jumped estimate carries, metres.
    jump: (f64, f64),
}

impl Publishers {
    fn inject(&mut self, fault: InjectedFault, now_ns: u64) {
        let angle = (fault.seed % 3600) as f64 * std::f64::consts::TAU / 3600.0;
        let d = f64::from(fault.magnitude) * 1e-3;
        tracing::warn!(kind = %fault.kind, duration_ms = fault.duration_ms, "strata chaos: sensor fault");
        self.fault = Some(SensorFault {
            kind: fault.kind,
            until_ns: now_ns + u64::from(fault.duration_ms) * 1_000_000,
            frozen: None,
            frozen_scan: None,
            slipped: false,
            jump: (d * angle.cos(), d * angle.sin()),
        });
    }

    /// The fault still under way at `stamp_ns`.
    fn active(&mut self, stamp_ns: u64) -> Option<&mut SensorFault> {
        if self.fault.as_ref().is_some_and(|f| stamp_ns >= f.until_ns) {
            tracing::info!("strata chaos: sensor fault over");
            self.fault = None;
        }
        self.fault.as_mut()
    }
}

impl Sink for Publishers {
    fn wheel_state(&mut self, mut msg: WheelState) {
        let oracle = self.pose.is_some();
        let radius = self.wheel_radius_m;
        let mut slip = 0;
        if let (false, Some(fault)) = (oracle, self.active(msg.header.stamp_ns)) {
            if fault.kind == FaultKind::PoseJump && !fault.slipped {
                fault.slipped = true;
                let d = fault.jump.0.hypot(fault.jump.1);
                let revs = d / (std::f64::consts::TAU * radius.max(1e-3));
                slip = (revs * f64::from(msg.ticks_per_rev)).round() as i64;
            }
        }
        self.slip_ticks += slip;
        msg.left_ticks += self.slip_ticks;
        msg.right_ticks += self.slip_ticks;
        let _ = self.wheel_state.publish(msg);
    }
    fn scan(&mut self, fill: &mut dyn FnMut(&mut LaserScan)) {
        let kind = self.fault.as_ref().map(|f| f.kind);
        let oracle = self.pose.is_some();
        match kind {
            Some(FaultKind::PoseFreeze) if !oracle => {
                let mut scan = LaserScan::default();
                fill(&mut scan);
                let header = scan.header;
                let Some(fault) = self.active(header.stamp_ns) else {
                    let _ = self.scan.publish(scan);
                    return;
                };
                let frozen = fault.frozen_scan.get_or_insert_with(|| Box::new(scan));
                let mut stuck = **frozen;
                stuck.header = header;
                let _ = self.scan.publish(stuck);
            }
            Some(FaultKind::ScanDrop) | Some(FaultKind::ScanNan) => {
                let mut scan = LaserScan::default();
                fill(&mut scan);
                let Some(fault) = self.active(scan.header.stamp_ns) else {
                    let _ = self.scan.publish(scan);
                    return;
                };
                if fault.kind == FaultKind::ScanNan {
                    if let Ok(ranges) = scan.ranges_m.as_mut_slice() {
                        ranges.iter_mut().step_by(2).for_each(|r| *r = f32::NAN);
                    }
                    let _ = self.scan.publish(scan);
                }
            }
            _ => {
                let _ = self.scan.publish_with(fill);
            }
        }
    }
    fn pose(&mut self, mut msg: PoseEstimate) {
        if let Some(fault) = self.active(msg.header.stamp_ns) {
            match fault.kind {
                FaultKind::PoseFreeze => {
                    let frozen = *fault.frozen.get_or_insert(msg);
                    msg.pose = frozen.pose;
                }
                FaultKind::PoseJump => {
                    msg.pose.x_m += fault.jump.0;
                    msg.pose.y_m += fault.jump.1;
                }
                _ => {}
            }
        }
        if let Some(p) = &self.pose {
            let _ = p.publish(msg);
        }
    }
    fn ground_truth(&mut self, msg: GroundTruth) {
        let _ = self.ground_truth.publish(msg);
    }
    fn bumper(&mut self, msg: Bumper) {
        let _ = self.bumper.publish(msg);
    }
    fn event(&mut self, event: SimEvent) {
        match event {
            SimEvent::Appeared { index } => tracing::info!(obstacle = index, "obstacle appeared"),
            SimEvent::Collision(c) => {
                let (ox, oy, ovx, ovy) = c.obstacle.map_or((f64::NAN, f64::NAN, 0.0, 0.0), |o| {
                    (o.centre.x_m, o.centre.y_m, o.velocity.0, o.velocity.1)
                });
                // Bearing of the obstacle from the robot's heading, degrees (0: ahead).
                let bearing = (oy - c.robot.y_m).atan2(ox - c.robot.x_m) - c.robot.theta_rad;
                tracing::warn!(
                    robot_moving = c.robot_moving,
                    x_m = c.robot.x_m,
                    y_m = c.robot.y_m,
                    speed_mps = c.speed_mps,
                    mover = c.mover.map_or(-1, |k| k as i64),
                    bearing_deg = bearing.sin().atan2(bearing.cos()).to_degrees(),
                    obstacle_vx_mps = ovx,
                    obstacle_vy_mps = ovy,
                    "collision"
                )
            }
            SimEvent::WatchdogTripped => {
                tracing::warn!("motor driver watchdog: command stale, braking")
            }
            SimEvent::Skipped { ns } => tracing::warn!(
                skipped_ms = ns as f64 * 1e-6,
                "the simulation fell behind: deployment time skipped"
            ),
        }
    }
}

/// Runs the sim process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let (config, world) = check_config(&ctx.process)?;
    if config.plant == PlantKind::Hopper {
        return run_hopper(ctx, &config);
    }
    let robot = *ctx.robot();
    let node = ctx.node()?;
    let wheel_cmd = node.subscriber(WHEEL_CMD)?;
    let cmd_vel = node.subscriber(CMD_VEL)?;
    let car_drive = node.subscriber(CAR_DRIVE)?;
    let mut out = Publishers {
        wheel_state: node.publisher(WHEEL_STATE)?,
        scan: node.publisher(SCAN)?,
        pose: match config.pose_source {
            PoseSource::Oracle => Some(node.publisher(POSE)?),
            PoseSource::None => None,
        },
        ground_truth: node.publisher(GROUND_TRUTH)?,
        bumper: node.publisher(BUMPER)?,
        fault: None,
        wheel_radius_m: robot.wheel_radius_m,
        slip_ticks: 0,
    };
    // A restarted simulator finds the robot where the last one left it (a real robot does not
    // move when its driver restarts); a new deployment's state folder has no such file.
    let pose_path = ctx.state_dir.join(strata_runtime::state::SIM_POSE);
    let mut config = config;
    if let Some(p) = std::fs::read(&pose_path)
        .ok()
        .and_then(|b| serde_json::from_slice::<Pose2D>(&b).ok())
        .filter(|p| p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite())
    {
        tracing::info!(
            x_m = p.x_m,
            y_m = p.y_m,
            "the robot stands where the last simulator left it"
        );
        config.start_x_m = p.x_m;
        config.start_y_m = p.y_m;
        config.start_theta_rad = p.theta_rad;
    }
    let mut sim = Simulation::new(&config, &robot, world, node.clock().now_ns());
    let mut next_pose_write_ns = 0u64;

    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    // Wake every 2 ms of wall time and run as many physics steps as deployment time advanced.
    let tick = ctx
        .clock
        .to_deployment(Duration::from_millis(2))
        .max(Duration::from_nanos(sim.step_ns()));
    exec.tick_every(tick);
    let wheel_input = exec.add_input(&wheel_cmd, None);
    let vel_input = exec.add_input(&cmd_vel, None);
    let car_input = exec.add_input(&car_drive, None);

    tracing::info!(plant = ?config.plant, physics_hz = config.physics_hz, "simulation running");
    let command = |sim: &mut Simulation, c: Command, topic: &str| match sim
        .command(c, node.clock().now_ns())
    {
        Ok(()) | Err(CommandError::WrongPlant) => {}
        Err(e) => node.reject(topic, &e),
    };
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == wheel_input => {
                // A refused command is not one: the driver's watchdog brakes if no valid
                // command follows in time.
                if let Some(msg) = wheel_cmd.latest_checked(&node) {
                    let input = match msg.mode.get() {
                        Ok(WheelCommandMode::Effort) => WheelInput::Effort(msg.left, msg.right),
                        _ => WheelInput::Speed(msg.left, msg.right),
                    };
                    command(&mut sim, Command::Wheels(input), "wheel_cmd");
                }
            }
            Wake::Data(id) if id == vel_input => {
                if let Some(msg) = cmd_vel.latest_checked(&node) {
                    command(&mut sim, Command::Twist(msg.twist), "cmd_vel");
                }
            }
            Wake::Data(id) if id == car_input => {
                if let Ok(Some(msg)) = car_drive.take_latest() {
                    let c = Command::Car {
                        speed_mps: msg.speed_mps,
                        steering_rate_radps: msg.steering_rate_radps,
                    };
                    command(&mut sim, c, "car_drive");
                }
            }
            Wake::Tick { now_ns } => {
                sim.advance_to(now_ns, &mut out);
                if now_ns >= next_pose_write_ns {
                    next_pose_write_ns = now_ns + 100_000_000;
                    keep_pose(&pose_path, sim.pose());
                }
            }
            Wake::Fault(fault) if fault.kind == FaultKind::Kidnap => {
                let distance_m = f64::from(fault.magnitude) * 1e-3;
                match sim.kidnap(distance_m, fault.seed) {
                    Some((from, to)) => tracing::warn!(
                        from_x_m = from.x_m,
                        from_y_m = from.y_m,
                        to_x_m = to.x_m,
                        to_y_m = to.y_m,
                        to_theta_rad = to.theta_rad,
                        "strata chaos: the robot is kidnapped"
                    ),
                    None => tracing::warn!(
                        distance_m,
                        "strata chaos: no free place to carry the robot to; not kidnapped"
                    ),
                }
            }
            Wake::Fault(fault) => out.inject(fault, node.clock().now_ns()),
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

/// Writes where the robot stands for the next simulator's life.
fn keep_pose(path: &std::path::Path, pose: Pose2D) {
    let written = serde_json::to_vec(&pose)
        .map_err(std::io::Error::other)
        .and_then(|bytes| strata_runtime::state::write_replace(path, &bytes));
    if let Err(e) = written {
        tracing::debug!(path = %path.display(), error = %e, "robot pose not kept");
    }
}

/// Publishes what the hopper plant produces.
struct HopperPublishers {
    sensors: Publisher<HopperSensors>,
    state: Publisher<HopperState>,
}

impl hopper::HopperSink for HopperPublishers {
    fn sensors(&mut self, msg: HopperSensors) {
        let _ = self.sensors.publish(msg);
    }
    fn state(&mut self, msg: HopperState) {
        let _ = self.state.publish(msg);
    }
    fn event(&mut self, event: hopper::HopperEvent) {
        match event {
            hopper::HopperEvent::WatchdogHolding => {
                tracing::warn!("leg actuator watchdog: no fresh command, holding the leg")
            }
            hopper::HopperEvent::WatchdogReleased => tracing::info!("leg actuator commanded again"),
            hopper::HopperEvent::BottomedOut => {
                tracing::warn!("the hopper's leg hit its lower stop")
            }
        }
    }
}

/// The hopper plant's loop: physics to now and a sensor sample at every tick (`sensor_hz`),
/// each command applied the moment it arrives.
fn run_hopper(ctx: ProcessContext, config: &Config) -> anyhow::Result<()> {
    let node = ctx.node()?;
    let commands = node.subscriber(HOPPER_CMD)?;
    let mut out = HopperPublishers {
        sensors: node.publisher(HOPPER_SENSORS)?,
        state: node.publisher(HOPPER_STATE)?,
    };
    let mut plant = hopper::HopperPlant::new(&config.hopper, config.seed, node.clock().now_ns());
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_nanos(plant.sample_period_ns()));
    let command_input = exec.add_input(&commands, None);
    let period = plant.sample_period_ns();
    let mut last_sample_ns: Option<u64> = None;
    strata_runtime::realtime::apply(&config.realtime);
    tracing::info!(
        physics_hz = config.hopper.physics_hz,
        sensor_hz = config.hopper.sensor_hz,
        "hopper simulation running"
    );
    let apply = |plant: &mut hopper::HopperPlant, out: &mut HopperPublishers| {
        let now = node.clock().now_ns();
        plant.advance_to(now, out);
        while let Ok(Some(cmd)) = commands.receive() {
            if let Err(e) = cmd.check() {
                node.reject("hopper_cmd", &e);
                continue;
            }
            if let Err(e) = plant.command(&cmd, now, out) {
                node.reject("hopper_cmd", &e);
            }
        }
        now
    };
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == command_input => {
                apply(&mut plant, &mut out);
            }
            Wake::Tick { .. } => {
                // A command that arrived with the tick (one wake-up) is applied before the
                // sample, as it arrived first.
                let now = apply(&mut plant, &mut out);
                // The interval keeps a fixed grid, so a late tick is followed at once by the
                // next: that one takes no sample (samples stay at least half a period apart,
                // and the controller has time to answer each).
                if last_sample_ns.is_none_or(|last| now >= last + period / 2) {
                    plant.sample(&mut out);
                    last_sample_ns = Some(now);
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
