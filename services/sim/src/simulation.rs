//! One simulated robot in its world, stepped at the physics rate: the plant, the motor driver's
//! watchdog, appearing obstacles, contacts, and the sensors on their schedules. Pure: commands
//! and the deployment time come in as arguments, readings go out through a [`Sink`], and the
//! random generator is seeded from the config. The process (`crate::run`) only moves messages.

use rand::rngs::StdRng;
use rand::SeedableRng;
use strata_core::robot::{MotionLimits, MountPose, RobotDescription};
use strata_core::world::World;
use strata_interfaces::msg::{
    Bumper, GroundTruth, Header, LaserScan, Point2D, Pose2D, PoseEstimate, Twist2D, WheelState,
};
use strata_interfaces::Flag;

use crate::plant::{CarPlant, DiffDrivePlant, Unicycle, WheelInput};
use crate::sensors::{self, ContactMonitor, Encoders};
use crate::{actual_geometry, Config, PlantKind};

/// The most deployment time one [`Simulation::advance_to`] catches up, nanoseconds. A process
/// that was stalled longer (stopped, starved of CPU) skips the rest instead of spending
/// unbounded time in one wake-up: 0.1 s is 100 steps at 1 kHz, 10 000 at 100 kHz.
pub const MAX_CATCH_UP_NS: u64 = 100_000_000;

/// The fastest physics rate a config may ask for, Hz (stance phases of a hopper need 100 kHz).
pub const MAX_PHYSICS_HZ: f64 = 200_000.0;

/// What drives the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `wheel_cmd` for the differential drive: speeds (rad/s) or efforts.
    Wheels(WheelInput),
    /// `cmd_vel` for the unicycle.
    Twist(Twist2D),
    /// `car_drive` for the car: speed (m/s) and steering rate (rad/s).
    Car {
        /// Speed, m/s.
        speed_mps: f64,
        /// Steering rate, rad/s.
        steering_rate_radps: f64,
    },
}

impl Command {
    fn is_finite(&self) -> bool {
        match *self {
            Command::Wheels(WheelInput::Speed(l, r) | WheelInput::Effort(l, r)) => {
                l.is_finite() && r.is_finite()
            }
            Command::Twist(t) => t.v_mps.is_finite() && t.omega_radps.is_finite(),
            Command::Car {
                speed_mps,
                steering_rate_radps,
            } => speed_mps.is_finite() && steering_rate_radps.is_finite(),
        }
    }
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    /// A NaN or infinite number: the motors brake instead.
    #[error("command holds a non-finite number: braking")]
    NotFinite,
    /// A command for another plant (a `cmd_vel` to a differential drive, say): ignored.
    #[error("command is for another plant: ignored")]
    WrongPlant,
}

/// Something worth telling the operator, from one advance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimEvent {
    /// Appearing obstacle `index` appeared.
    Appeared {
        /// Its index in the world file.
        index: usize,
    },
    /// The last command is older than the timeout: the motor driver brakes.
    WatchdogTripped,
    /// The footprint touched an obstacle (a new contact).
    Collision(sensors::Contact),
    /// The process fell behind by more than [`MAX_CATCH_UP_NS`]: this much deployment time was
    /// skipped (the world jumped forward, the robot did not move in it).
    Skipped {
        /// Deployment time skipped, nanoseconds.
        ns: u64,
    },
}

/// Where readings go. The process publishes them; tests record them.
pub trait Sink {
    /// Encoder readings.
    fn wheel_state(&mut self, msg: WheelState);
    /// A laser scan, written in place by `fill` (it is large).
    fn scan(&mut self, fill: &mut dyn FnMut(&mut LaserScan));
    /// The localization stand-in's estimate.
    fn pose(&mut self, msg: PoseEstimate);
    /// Ground truth.
    fn ground_truth(&mut self, msg: GroundTruth);
    /// Bumper contacts.
    fn bumper(&mut self, msg: Bumper);
    /// An event.
    fn event(&mut self, event: SimEvent);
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

    fn carry_to(&mut self, pose: Pose2D) {
        match self {
            Plant::Diff(p) => p.carry_to(pose),
            Plant::Uni(p, _) => p.carry_to(pose),
            Plant::Car(p, _) => p.carry_to(pose),
        }
    }

    fn twist(&self) -> Twist2D {
        match self {
            Plant::Diff(p) => p.twist(),
            Plant::Uni(p, _) => p.twist(),
            Plant::Car(p, _) => p.twist(),
        }
    }

    fn brake(&self) -> Command {
        match self {
            Plant::Diff(_) => Command::Wheels(WheelInput::Speed(0.0, 0.0)),
            Plant::Uni(..) => Command::Twist(Twist2D::default()),
            Plant::Car(..) => Command::Car {
                speed_mps: 0.0,
                steering_rate_radps: 0.0,
            },
        }
    }

    fn accepts(&self, command: &Command) -> bool {
        matches!(
            (self, command),
            (Plant::Diff(_), Command::Wheels(_))
                | (Plant::Uni(..), Command::Twist(_))
                | (Plant::Car(..), Command::Car { .. })
        )
    }

    fn step(&mut self, command: Command, dt_s: f64) {
        match (self, command) {
            (Plant::Diff(p), Command::Wheels(input)) => p.step(input, dt_s),
            (Plant::Uni(p, limits), Command::Twist(t)) => p.step(t, dt_s, limits),
            (
                Plant::Car(p, limits),
                Command::Car {
                    speed_mps,
                    steering_rate_radps,
                },
            ) => p.step(speed_mps, steering_rate_radps, dt_s, limits),
            // `accepts` keeps other pairs out.
            _ => {}
        }
    }
}

/// A sensor's schedule: next due time and period, deployment nanoseconds.
#[derive(Debug, Clone, Copy)]
struct Every {
    next_ns: u64,
    period_ns: u64,
}

impl Every {
    fn new(start_ns: u64, hz: f64) -> Self {
        Self {
            next_ns: start_ns,
            period_ns: ((1e9 / hz) as u64).max(1),
        }
    }

    fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns += self.period_ns;
        if self.next_ns <= now_ns {
            // After a skip: no burst of stale readings.
            self.next_ns = now_ns + self.period_ns;
        }
        true
    }
}

/// How far `p` is from the lane a waypoint-following mover walks (its rim at the nearest
/// point of its route, the closing leg included when it cycles); infinite for a mover on a
/// constant velocity, whose way is not a lane.
fn lane_distance(m: &strata_core::world::Mover, p: Point2D) -> f64 {
    if m.velocity_mps.is_some() || m.waypoints.is_empty() {
        return f64::INFINITY;
    }
    let w = &m.waypoints;
    let closing = if m.cycle && w.len() > 2 { 1 } else { 0 };
    let legs = w.len().saturating_sub(1) + closing;
    let to_segment = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 {
            (((p.x_m - a[0]) * dx + (p.y_m - a[1]) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p.x_m - a[0] - t * dx).hypot(p.y_m - a[1] - t * dy)
    };
    let nearest = if legs == 0 {
        to_segment(w[0], w[0])
    } else {
        (0..legs)
            .map(|k| to_segment(w[k], w[(k + 1) % w.len()]))
            .fold(f64::INFINITY, f64::min)
    };
    nearest - m.radius_m
}

/// The simulated robot and its world.
pub struct Simulation {
    world: World,
    plant: Plant,
    rng: StdRng,
    encoders: Encoders,
    contact: ContactMonitor,
    appeared: Vec<bool>,
    /// When the latest appearing obstacle appeared (deployment time, ns; 0: none yet).
    appeared_ns: u64,
    laser: sensors::LaserConfig,
    localization: sensors::Localization,
    laser_mount: MountPose,
    ticks_per_rev: u32,
    step_ns: u64,
    t0_ns: u64,
    sim_ns: u64,
    command: Command,
    command_ns: Option<u64>,
    timeout_ns: u64,
    watchdog_tripped: bool,
    encoder: Every,
    scan: Every,
    pose: Every,
    truth: Every,
}

impl Simulation {
    /// The robot at its start pose at deployment time `t0_ns`, braked. `config` must have passed
    /// `check_config` (its rates are positive and at most [`MAX_PHYSICS_HZ`]).
    pub fn new(config: &Config, robot: &RobotDescription, world: World, t0_ns: u64) -> Self {
        let start = Pose2D {
            x_m: config.start_x_m,
            y_m: config.start_y_m,
            theta_rad: config.start_theta_rad,
        };
        let plant = match config.plant {
            PlantKind::DiffDrive => Plant::Diff(DiffDrivePlant::new(
                actual_geometry(robot, &config.errors),
                config.motor,
                start,
            )),
            // The hopper runs on its own plant (`hopper::HopperPlant`), never on this one; a
            // Simulation made for its configuration is a unicycle standing still.
            PlantKind::Unicycle | PlantKind::Hopper => Plant::Uni(
                Unicycle::at(start.x_m, start.y_m, start.theta_rad),
                robot.limits,
            ),
            PlantKind::Car => Plant::Car(
                CarPlant::new(config.car, actual_geometry(robot, &config.errors), start),
                robot.limits,
            ),
        };
        let command = plant.brake();
        Self {
            appeared: vec![false; world.appearing.len()],
            appeared_ns: 0,
            world,
            plant,
            rng: StdRng::seed_from_u64(config.seed),
            encoders: Encoders::new(config.ticks_per_rev, config.encoder_noise_ticks),
            contact: ContactMonitor::new(robot.footprint_radius_m),
            laser: config.laser,
            localization: config.localization,
            laser_mount: robot.laser_mount,
            ticks_per_rev: config.ticks_per_rev,
            step_ns: ((1e9 / config.physics_hz) as u64).max(1),
            t0_ns,
            sim_ns: t0_ns,
            command,
            command_ns: None,
            timeout_ns: config.command_timeout_ms.saturating_mul(1_000_000),
            watchdog_tripped: false,
            encoder: Every::new(t0_ns, config.encoder_hz),
            scan: Every::new(t0_ns, config.laser.rate_hz),
            pose: Every::new(t0_ns, config.localization.rate_hz),
            truth: Every::new(t0_ns, config.publish_hz),
        }
    }

    /// The physics step, nanoseconds.
    pub fn step_ns(&self) -> u64 {
        self.step_ns
    }

    /// The simulated time reached, deployment nanoseconds.
    pub fn now_ns(&self) -> u64 {
        self.sim_ns
    }

    /// The world simulated.
    #[cfg(test)]
    pub fn world_for_tests(&self) -> &World {
        &self.world
    }

    /// The true pose.
    pub fn pose(&self) -> Pose2D {
        self.plant.pose()
    }

    /// Kidnaps the robot: carries it `distance_m` away, in the direction `seed` draws (or the
    /// nearest of 36 directions round it that lands on an open place: the footprint and a
    /// 0.4 m margin clear of every obstacle and of the lanes people walk, inside the world's
    /// bounds, where navigation could have brought it), and
    /// turns it by an angle of 0.5–1.5 rad, either way, also from `seed`. The wheels keep
    /// turning as they did and the encoders see nothing: only the laser can tell. Returns the
    /// pose before and after, or `None` when no direction lands on a free place.
    pub fn kidnap(&mut self, distance_m: f64, seed: u64) -> Option<(Pose2D, Pose2D)> {
        const MARGIN_M: f64 = 0.4;
        let from = self.plant.pose();
        let heading = (seed % 3600) as f64 * std::f64::consts::TAU / 3600.0;
        let turn = 0.5 + ((seed / 3600) % 1000) as f64 * 1e-3;
        let turn = if (seed / 3_600_000).is_multiple_of(2) {
            turn
        } else {
            -turn
        };
        let t_s = (self.sim_ns - self.t0_ns) as f64 * 1e-9;
        let dynamic = sensors::dynamic_obstacles(&self.world, t_s, &self.appeared);
        let clear = self.contact.radius_m() + MARGIN_M;
        let to = (0..36).find_map(|k| {
            // 0, +10°, -10°, +20°, ...: the drawn direction first.
            let step = ((k + 1) / 2) as f64 * if k % 2 == 1 { 1.0 } else { -1.0 };
            let a = heading + step * std::f64::consts::TAU / 36.0;
            let p = Point2D {
                x_m: from.x_m + distance_m * a.cos(),
                y_m: from.y_m + distance_m * a.sin(),
            };
            let inside = self.world.bounds().is_none_or(|(lo, hi)| {
                p.x_m - clear >= lo.x_m
                    && p.y_m - clear >= lo.y_m
                    && p.x_m + clear <= hi.x_m
                    && p.y_m + clear <= hi.y_m
            });
            let free = inside
                && self.world.static_distance(p) >= clear
                && dynamic.iter().all(|c| {
                    (p.x_m - c.centre.x_m).hypot(p.y_m - c.centre.y_m) - c.radius_m >= clear
                })
                && self
                    .world
                    .movers
                    .iter()
                    .all(|m| lane_distance(m, p) >= clear);
            free.then_some(Pose2D {
                x_m: p.x_m,
                y_m: p.y_m,
                theta_rad: from.theta_rad + turn,
            })
        })?;
        self.plant.carry_to(to);
        Some((from, self.plant.pose()))
    }

    /// A new command, received at `now_ns`. A non-finite one brakes (and counts as fresh, so the
    /// robot stops at once rather than after the watchdog); one for another plant is ignored.
    pub fn command(&mut self, command: Command, now_ns: u64) -> Result<(), CommandError> {
        if !self.plant.accepts(&command) {
            return Err(CommandError::WrongPlant);
        }
        self.command_ns = Some(now_ns);
        self.watchdog_tripped = false;
        if command.is_finite() {
            self.command = command;
            Ok(())
        } else {
            self.command = self.plant.brake();
            Err(CommandError::NotFinite)
        }
    }

    /// Runs physics steps until the next would pass `now_ns`, catching up at most
    /// [`MAX_CATCH_UP_NS`] (the rest is skipped and reported). Returns the steps run.
    pub fn advance_to(&mut self, now_ns: u64, sink: &mut impl Sink) -> u64 {
        let behind_ns = now_ns.saturating_sub(self.sim_ns);
        if behind_ns > MAX_CATCH_UP_NS {
            let skip_ns = (behind_ns - MAX_CATCH_UP_NS) / self.step_ns * self.step_ns;
            self.sim_ns += skip_ns;
            sink.event(SimEvent::Skipped { ns: skip_ns });
        }
        let mut n_steps = 0;
        while self.sim_ns + self.step_ns <= now_ns {
            self.step(sink);
            n_steps += 1;
        }
        n_steps
    }

    fn step(&mut self, sink: &mut impl Sink) {
        self.sim_ns += self.step_ns;
        let sim_ns = self.sim_ns;
        let fresh = self
            .command_ns
            .is_some_and(|t| sim_ns.saturating_sub(t) <= self.timeout_ns);
        if !fresh && self.command_ns.is_some() && !self.watchdog_tripped {
            self.watchdog_tripped = true;
            sink.event(SimEvent::WatchdogTripped);
        }
        let command = if fresh {
            self.command
        } else {
            self.plant.brake()
        };
        self.plant.step(command, self.step_ns as f64 * 1e-9);

        let t_s = (sim_ns - self.t0_ns) as f64 * 1e-9;
        let truth = self.plant.pose();
        for (index, a) in self.world.appearing.iter().enumerate() {
            if !self.appeared[index] && sensors::triggered(&a.trigger, t_s, truth) {
                self.appeared[index] = true;
                self.appeared_ns = sim_ns;
                sink.event(SimEvent::Appeared { index });
            }
        }
        let dynamic = sensors::dynamic_obstacles(&self.world, t_s, &self.appeared);
        if let Some(contact) = self
            .contact
            .update(&self.world, truth, self.plant.twist(), &dynamic)
        {
            sink.event(SimEvent::Collision(contact));
        }
        let header = Header {
            stamp_ns: sim_ns,
            seq: 0,
        };
        if self.encoder.due(sim_ns) {
            let wheels = match &self.plant {
                Plant::Diff(p) => Some((p.wheel_angles(), p.wheel_speeds())),
                Plant::Car(p, _) => Some((p.wheel_angles(), p.wheel_speeds())),
                Plant::Uni(..) => None,
            };
            if let Some((angles, (left_radps, right_radps))) = wheels {
                let (left_ticks, right_ticks) = self.encoders.read(angles, &mut self.rng);
                sink.wheel_state(WheelState {
                    header,
                    left_ticks,
                    right_ticks,
                    ticks_per_rev: self.ticks_per_rev,
                    left_radps,
                    right_radps,
                    ..Default::default()
                });
            }
        }
        if self.scan.due(sim_ns) {
            let (world, laser, mount, rng) =
                (&self.world, &self.laser, self.laser_mount, &mut self.rng);
            sink.scan(&mut |msg| {
                laser.scan(world, truth, mount, &dynamic, rng, msg);
                msg.header = header;
            });
        }
        if self.pose.due(sim_ns) {
            sink.pose(PoseEstimate {
                header,
                pose: self.localization.estimate(truth, &mut self.rng),
                covariance: PoseEstimate::diagonal(
                    self.localization.sigma_xy_m,
                    self.localization.sigma_theta_rad,
                ),
            });
        }
        if self.truth.due(sim_ns) {
            let c = &self.contact;
            sink.ground_truth(GroundTruth {
                header,
                pose: truth,
                twist: self.plant.twist(),
                n_collisions: c.n_collisions,
                n_collisions_while_stopped: c.n_collisions_while_stopped,
                min_clearance_m: c.min_clearance_m.min(f64::MAX),
                min_mover_clearance_m: c.min_mover_clearance_m.min(f64::MAX),
                appeared_ns: self.appeared_ns,
                clearance_m: c.clearance_m.min(f64::MAX),
                in_collision: Flag::new(c.in_contact),
                watchdog_braking: Flag::new(!fresh && self.command_ns.is_some()),
                ..Default::default()
            });
            sink.bumper(Bumper {
                header,
                contact_bits: c.bumper_bits,
            });
        }
    }
}
