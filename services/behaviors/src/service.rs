//! The behaviors process: runs the [`Navigator`] at a fixed rate on `pose`, `odom`, `scan`,
//! `path` and `behavior_cmd`; publishes `cmd_vel`, `behavior_status` and, from its laser
//! tracker, `tracked_obstacles`.

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;
use strata_core::grid::{DistanceField, OccupancyGrid};
use strata_core::pose_history::PoseHistory;
use strata_core::robot::{MotionLimits, RobotDescription};
use strata_interfaces::catalogue::{
    BEHAVIOR_CMD, BEHAVIOR_STATUS, CAR_CMD, CMD_VEL, LOCALIZATION_STATUS, LOCAL_TRAJECTORY, ODOM,
    PATH, POSE, REPLAY_STEP, SCAN, TRACKED_OBSTACLES,
};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{
    BehaviorCommand, BehaviorKind, BehaviorState, BehaviorStatus, CarCommand, GoalKind, Header,
    LaserScan, LocalMethod, LocalTrajectory, LocalizationState, LocalizationStatus, Odometry, Path,
    Point2D, Pose2D, PoseEstimate, StepDone, TrackedObstacle, TrackedObstacles, Twist2D,
    VelocityCommand,
};
use strata_interfaces::{EnumField, Flag};
use strata_runtime::clock::ReplayClock;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, Node, ProcessContext, Publisher, Subscriber, Wake};

use crate::chained::{CarNavigator, Obstacle as CarObstacle};
use crate::dwa::MovingDisc;
use crate::local::Avoidance;
use crate::navigator::{Inputs, NavParams, Navigator, Output, Task};
use crate::tracker::{clusters, Tracker, TrackerParams};

/// `[process.config]` of a behaviors process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The static map the tracker explains laser points with (any world file the simulator
    /// reads, relative to the manifest). Without one every point is unexplained.
    pub map: Option<PathBuf>,
    /// Map resolution for the tracker's distance field, metres.
    pub map_resolution_m: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Local obstacle avoidance that follows the path: `dwa` (the dynamic window), `vfh`
    /// (VFH+), `potential` (the potential field) or `bug2`.
    pub avoidance: Avoidance,
    /// Cruise speed, m/s (at most the robot's top speed).
    pub max_speed_mps: f64,
    /// Yaw-rate limit, rad/s (at most the robot's).
    pub max_yaw_rate_radps: f64,
    /// Look-ahead distance at cruise speed, metres.
    pub lookahead_m: f64,
    /// Final approach within this of the goal, metres.
    pub approach_radius_m: f64,
    /// Distance kept from obstacles beyond the footprint, metres.
    pub safety_margin_m: f64,
    /// A blockage must persist this long before it is reported, seconds.
    pub blocked_debounce_s: f64,
    /// How far ahead along the path blockage is looked for, metres.
    pub blocked_lookahead_m: f64,
    /// A pose older than this stops the robot, milliseconds.
    pub pose_timeout_ms: u64,
    /// A laser silent this long (deployment time since the newest scan's stamp) stops the
    /// robot until scans come again, milliseconds: the tracker's people stay where they were
    /// last seen and the avoidance's points go stale, so passive safety would judge an old
    /// picture. Not applied in lock step (the replay decides what the tier sees).
    pub scan_timeout_ms: u64,
    /// Goal tolerance when the command gives none, metres.
    pub default_tolerance_m: f64,
    /// The base behaviors drive.
    pub drive: Drive,
    /// The car's parameters, for `drive = "car"`.
    pub car: CarConfig,
    /// Lock-step replay (`strata replay --step`): no clock of its own; one cycle per
    /// `replay_step` request, at the request's replay time, answered when it is done.
    pub lockstep: bool,
    /// The slow turn in place of a robot whose localizer stays lost during a goal (Nav2's
    /// spin recovery; differential drive only).
    pub spin_recovery: crate::spin::SpinConfig,
}

/// Which base behaviors drive, and so which navigator runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drive {
    /// A differential drive: the path follower with the local method, on `cmd_vel` (the
    /// default).
    #[default]
    Differential,
    /// A car-like base: Qu, Wang & Plaisted's analytic method among moving obstacles, on
    /// `car_cmd` (motion must run `drive = "car"` too).
    Car,
}

impl std::fmt::Display for Drive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Drive::Differential => "differential",
            Drive::Car => "car",
        })
    }
}

/// `car = { ... }` of a behaviors process.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CarConfig {
    /// Distance between the axles, metres (the simulator's `car.axle_distance_m`).
    pub axle_distance_m: f64,
    /// Steering angle limit, radians.
    pub max_steering_rad: f64,
    /// Re-planning period Ts, seconds.
    pub replan_period_s: f64,
    /// Obstacles farther than this (centre to centre) are ignored, metres.
    pub sensing_range_m: f64,
    /// Speed that sets the planned arrival time, m/s.
    pub nominal_speed_mps: f64,
    /// Added to tracked obstacles' radii, metres.
    pub obstacle_margin_m: f64,
}

impl Default for CarConfig {
    fn default() -> Self {
        Self {
            axle_distance_m: 0.4,
            max_steering_rad: 0.6,
            replan_period_s: 0.5,
            sensing_range_m: 4.0,
            nominal_speed_mps: 0.3,
            obstacle_margin_m: 0.2,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            map: None,
            map_resolution_m: 0.05,
            rate_hz: 20.0,
            avoidance: Avoidance::Dwa,
            max_speed_mps: 0.6,
            max_yaw_rate_radps: 1.5,
            lookahead_m: 0.8,
            approach_radius_m: 0.4,
            safety_margin_m: 0.12,
            blocked_debounce_s: 0.3,
            blocked_lookahead_m: 2.0,
            pose_timeout_ms: 500,
            scan_timeout_ms: 500,
            default_tolerance_m: 0.1,
            drive: Drive::Differential,
            car: CarConfig::default(),
            lockstep: false,
            spin_recovery: crate::spin::SpinConfig::default(),
        }
    }
}

impl Config {
    fn validate(&self, robot: &RobotDescription) -> Result<(), String> {
        let c = &self.car;
        strata_core::config::positive(&[
            ("car.axle_distance_m", c.axle_distance_m),
            ("car.max_steering_rad", c.max_steering_rad),
            ("car.replan_period_s", c.replan_period_s),
            ("car.sensing_range_m", c.sensing_range_m),
            ("car.nominal_speed_mps", c.nominal_speed_mps),
        ])?;
        strata_core::config::non_negative(&[("car.obstacle_margin_m", c.obstacle_margin_m)])?;
        strata_core::config::positive(&[
            ("rate_hz", self.rate_hz),
            ("max_speed_mps", self.max_speed_mps),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("lookahead_m", self.lookahead_m),
            ("approach_radius_m", self.approach_radius_m),
            ("map_resolution_m", self.map_resolution_m),
            ("default_tolerance_m", self.default_tolerance_m),
        ])?;
        strata_core::config::non_negative(&[
            ("safety_margin_m", self.safety_margin_m),
            ("blocked_debounce_s", self.blocked_debounce_s),
            ("blocked_lookahead_m", self.blocked_lookahead_m),
        ])?;
        self.spin_recovery.validate(self.max_yaw_rate_radps)?;
        if self.max_speed_mps > robot.limits.max_speed_mps {
            return Err(format!(
                "max_speed_mps {} exceeds the robot's max_speed_mps {}",
                self.max_speed_mps, robot.limits.max_speed_mps
            ));
        }
        if self.max_yaw_rate_radps > robot.limits.max_yaw_rate_radps {
            return Err(format!(
                "max_yaw_rate_radps {} exceeds the robot's max_yaw_rate_radps {}",
                self.max_yaw_rate_radps, robot.limits.max_yaw_rate_radps
            ));
        }
        Ok(())
    }

    /// The navigator's parameters for this robot.
    pub fn nav_params(&self, robot: &RobotDescription) -> NavParams {
        NavParams {
            radius_m: robot.footprint_radius_m,
            safety_margin_m: self.safety_margin_m,
            limits: MotionLimits {
                max_speed_mps: self.max_speed_mps,
                max_yaw_rate_radps: self.max_yaw_rate_radps,
                ..robot.limits
            },
            dt_s: 1.0 / self.rate_hz,
            lookahead_m: self.lookahead_m,
            approach_radius_m: self.approach_radius_m,
            blocked_lookahead_m: self.blocked_lookahead_m,
            blocked_debounce_s: self.blocked_debounce_s,
            avoidance: self.avoidance,
            ..NavParams::default()
        }
    }
}

/// Parses and validates a behaviors process's configuration.
pub fn check_config(spec: &ProcessSpec, robot: &RobotDescription) -> Result<Config, FileError> {
    spec.parse_checked(|c: &Config| c.validate(robot))
}

/// The shortest usable range of `scan`, metres (infinite when none).
fn nearest_return(scan: &LaserScan) -> f64 {
    hits(scan).map(|(_, r)| r).fold(f64::INFINITY, f64::min)
}

/// The scan's usable hits: (beam index, range in metres), finite, at least the minimum and
/// short of the maximum (a no-return).
fn hits(scan: &LaserScan) -> impl Iterator<Item = (usize, f64)> + '_ {
    scan.ranges_m
        .as_slice()
        .unwrap_or_default()
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite() && **r >= scan.range_min_m && **r < scan.range_max_m)
        .map(|(i, &r)| (i, f64::from(r)))
}

/// The scan's hits as map-frame points.
pub fn scan_points(scan: &LaserScan, sensor: Pose2D) -> Vec<(f64, f64)> {
    hits(scan)
        .map(|(i, r)| {
            let a = sensor.theta_rad
                + f64::from(scan.angle_min_rad)
                + f64::from(scan.angle_increment_rad) * i as f64;
            (sensor.x_m + r * a.cos(), sensor.y_m + r * a.sin())
        })
        .collect()
}

fn task_of(cmd: &BehaviorCommand, default_tolerance_m: f64) -> Option<Task> {
    let behavior = cmd.behavior.get().ok()?;
    if behavior == BehaviorKind::Idle {
        return None;
    }
    Some(Task {
        goal_id: cmd.goal_id,
        behavior,
        goal: cmd.goal,
        tolerance_m: if cmd.tolerance_m > 0.0 {
            cmd.tolerance_m
        } else {
            default_tolerance_m
        },
        with_heading: cmd.goal_kind.get() == Ok(GoalKind::Pose),
    })
}

/// Runs the behaviors process with its checked `config` until SIGTERM; `map` is the static map
/// for the tracker.
pub fn run(ctx: ProcessContext, config: Config, map: Option<OccupancyGrid>) -> anyhow::Result<()> {
    let node = ctx.node()?;
    let ports = Ports::open(&node)?;
    // Lock-step: the step server opens after every subscriber, so a replayer that reaches it
    // knows the inputs it publishes are heard.
    let steps = match config.lockstep {
        true => Some(node.server(REPLAY_STEP)?),
        false => None,
    };
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    match &steps {
        Some(server) => {
            exec.add_input(server, None);
        }
        None => {
            exec.tick_every(Duration::from_secs_f64(1.0 / config.rate_hz));
        }
    }
    tracing::info!(
        rate_hz = config.rate_hz,
        drive = %config.drive,
        avoidance = config.avoidance.name(),
        "behaviors ready"
    );
    let mut behaviors = Behaviors::new(&node, ports, config, *ctx.robot(), map);
    let Some(steps) = &steps else {
        exec.run(|wake| {
            if let Wake::Tick { now_ns } = wake {
                behaviors.cycle(now_ns, 0);
            }
            Flow::Continue
        })?;
        return Ok(());
    };
    // Lock-step: a cycle per step the replayer asks for, at the step's replay time, answered
    // once everything it publishes is out.
    let mut replay_clock = ReplayClock::new();
    let mut last_step: Option<u64> = None;
    exec.run(|wake| {
        if let Wake::Data(_) = wake {
            let served = steps.serve(|req| {
                let accepted = match replay_clock.advance_to(req.now_ns) {
                    // A step sent again (its answer was late) has run: it runs once.
                    Ok(_) if last_step == Some(req.step) => true,
                    Ok(now_ns) => {
                        last_step = Some(req.step);
                        behaviors.cycle(now_ns, now_ns);
                        true
                    }
                    Err(e) => {
                        tracing::warn!(step = req.step, error = %e, "lock-step request refused");
                        false
                    }
                };
                StepDone {
                    header: Header {
                        stamp_ns: req.now_ns.max(1),
                        ..Default::default()
                    },
                    now_ns: req.now_ns,
                    step: req.step,
                    accepted: Flag::new(accepted),
                    ..Default::default()
                }
            });
            if let Err(e) = served {
                tracing::warn!(error = %e, "lock-step requests not served");
            }
        }
        Flow::Continue
    })?;
    Ok(())
}

/// The process's topics.
struct Ports {
    cmd_vel: Publisher<VelocityCommand>,
    car_cmd: Publisher<CarCommand>,
    status: Publisher<BehaviorStatus>,
    tracks: Publisher<TrackedObstacles>,
    trajectory: Publisher<LocalTrajectory>,
    commands: Subscriber<BehaviorCommand>,
    paths: Subscriber<Path>,
    poses: Subscriber<PoseEstimate>,
    localization: Subscriber<LocalizationStatus>,
    odoms: Subscriber<Odometry>,
    scans: Subscriber<LaserScan>,
}

impl Ports {
    fn open(node: &Node) -> anyhow::Result<Self> {
        Ok(Self {
            cmd_vel: node.publisher(CMD_VEL)?,
            car_cmd: node.publisher(CAR_CMD)?,
            status: node.publisher(BEHAVIOR_STATUS)?,
            tracks: node.publisher(TRACKED_OBSTACLES)?,
            trajectory: node.publisher(LOCAL_TRAJECTORY)?,
            commands: node.subscriber(BEHAVIOR_CMD)?,
            paths: node.subscriber(PATH)?,
            poses: node.subscriber(POSE)?,
            localization: node.subscriber(LOCALIZATION_STATUS)?,
            odoms: node.subscriber(ODOM)?,
            scans: node.subscriber(SCAN)?,
        })
    }
}

/// The goal of a task the car drives to: those of the path-following behaviors only.
fn car_goal_of(task: Option<Task>) -> Option<(f64, f64)> {
    task.filter(|t| {
        matches!(
            t.behavior,
            BehaviorKind::FollowPath | BehaviorKind::ReachGoal
        )
    })
    .map(|t| (t.goal.x_m, t.goal.y_m))
}

/// The behaviors' state between cycles: the navigators, the tracker, and the newest inputs.
struct Behaviors<'n> {
    node: &'n Node,
    ports: Ports,
    config: Config,
    robot: RobotDescription,
    field: Option<DistanceField>,
    nav: Navigator,
    car_nav: CarNavigator,
    tracker: Tracker,
    tracker_params: TrackerParams,
    last_car_speed: f64,
    /// The newest scan's stamp, and whether the laser is silent now (said once each way).
    last_scan_ns: Option<u64>,
    blind: bool,
    pose: Option<(u64, Pose2D)>,
    localization_state: Option<LocalizationState>,
    /// Scans are placed with the pose of their stamp (the localizer publishes at the
    /// odometry's rate; the pose topic queues enough of it to reach back one scan period).
    history: PoseHistory,
    points: Vec<(f64, f64)>,
    command: Option<BehaviorCommand>,
    path: Option<Path>,
    measured_v: f64,
    last_debug_ns: u64,
    last_wait_log_ns: u64,
    spin: crate::spin::SpinRecovery,
    spin_turns: u32,
    /// The nearest laser return from the laser, metres, and how near one may be for a turn in
    /// place: the footprint (seen from the laser's mount) and the recovery's clearance.
    nearest_return_m: f64,
    turn_clearance_m: f64,
}

impl<'n> Behaviors<'n> {
    fn new(
        node: &'n Node,
        ports: Ports,
        config: Config,
        robot: RobotDescription,
        map: Option<OccupancyGrid>,
    ) -> Self {
        let car_nav = CarNavigator::new(
            config.car.axle_distance_m,
            robot.footprint_radius_m,
            config.car.replan_period_s,
            config.car.sensing_range_m,
            config.car.nominal_speed_mps,
            config.car.max_steering_rad,
        );
        let turn_clearance_m = robot.footprint_radius_m
            + robot.laser_mount.x_m.hypot(robot.laser_mount.y_m)
            + config.spin_recovery.clearance_m;
        Self {
            node,
            ports,
            nav: Navigator::new(config.nav_params(&robot)),
            car_nav,
            spin: crate::spin::SpinRecovery::new(config.spin_recovery),
            config,
            robot,
            field: map.map(|m| m.distance_field()),
            tracker: Tracker::default(),
            tracker_params: TrackerParams::default(),
            last_car_speed: 0.0,
            last_scan_ns: None,
            blind: false,
            pose: None,
            localization_state: None,
            history: PoseHistory::new(64),
            points: Vec::new(),
            command: None,
            path: None,
            measured_v: 0.0,
            last_debug_ns: 0,
            last_wait_log_ns: 0,
            spin_turns: 0,
            nearest_return_m: f64::INFINITY,
            turn_clearance_m,
        }
    }

    fn is_car(&self) -> bool {
        self.config.drive == Drive::Car
    }

    /// One control cycle at deployment time `now_ns`; what it publishes is stamped `stamp_ns`
    /// (0: the publisher stamps it with the deployment clock).
    fn cycle(&mut self, now_ns: u64, stamp_ns: u64) {
        let header = Header {
            stamp_ns,
            ..Default::default()
        };
        self.take_inputs();
        let now_s = now_ns as f64 * 1e-9;
        // A pose the localizer does not trust (lost, or starting over after a restart) is no
        // pose: the robot holds where it is.
        let trusted = self
            .localization_state
            .is_none_or(LocalizationState::trusts_pose);
        let pose_timeout_ns = self.config.pose_timeout_ms * 1_000_000;
        let fresh = self
            .pose
            .filter(|(stamp, _)| now_ns.saturating_sub(*stamp) <= pose_timeout_ns)
            .filter(|_| trusted);
        let scan = self.ports.scans.latest_checked(self.node);
        self.watch_laser(now_ns, scan.as_ref());
        if let (Some(scan), Some((_, p))) = (scan, fresh) {
            self.place_scan(now_s, &scan, p, header);
        }
        let task = self
            .command
            .as_ref()
            .and_then(|c| task_of(c, self.config.default_tolerance_m));
        self.nav.set_task(task);
        if self.is_car() {
            self.car_nav.set_goal(car_goal_of(task));
        }
        self.follow_new_path(task);
        // Lost during a goal: hold, and if the scans have not decided after a while, turn
        // slowly in place (never with something within the footprint and a margin).
        let lost = self.localization_state == Some(LocalizationState::Lost)
            && task.is_some()
            && !self.is_car();
        let clear = self.nearest_return_m > self.turn_clearance_m;
        let spin_radps = self.spin.step(now_s, lost, clear);
        if self.spin.turns() != self.spin_turns {
            self.spin_turns = self.spin.turns();
            tracing::info!(
                turns = self.spin_turns,
                "localization lost: turning in place"
            );
        }
        let Some((_, here)) = fresh.filter(|_| !self.blind) else {
            self.hold(header, spin_radps);
            return;
        };
        let discs = |keep: fn(&crate::tracker::Track) -> bool| -> Vec<MovingDisc> {
            self.tracker
                .tracks()
                .iter()
                .filter(|t| keep(t))
                .map(|t| t.disc())
                .collect()
        };
        let tracks = discs(|t| t.n_updates >= 3);
        let people = discs(|t| t.moved);
        let out = if self.is_car() {
            self.drive_car(now_ns, here, task, &tracks, &people, header)
        } else {
            self.nav.limit_speed_to(self.measured_v);
            let out = self.nav.step(&Inputs {
                now_s,
                pose: here,
                points: &self.points,
                tracks: &tracks,
                people: &people,
            });
            if let Err(e) = self.ports.cmd_vel.publish(VelocityCommand {
                header,
                twist: out.twist,
            }) {
                tracing::warn!(error = %e, "cmd_vel not sent");
            }
            out
        };
        if now_ns.saturating_sub(self.last_debug_ns) >= 1_000_000_000 {
            self.last_debug_ns = now_ns;
            tracing::debug!(
                x_m = here.x_m,
                y_m = here.y_m,
                theta_rad = here.theta_rad,
                v_mps = out.twist.v_mps,
                omega_radps = out.twist.omega_radps,
                measured_v_mps = self.measured_v,
                state = ?out.state,
                remaining_m = out.remaining_m,
                tracks = tracks.len(),
                "cycle"
            );
        }
        self.publish_status(here, task, &out, header);
    }

    /// The newest of every input.
    fn take_inputs(&mut self) {
        while let Ok(Some(p)) = self.ports.poses.receive() {
            match p.check() {
                Ok(()) => self.history.push(p.header.stamp_ns, p.pose),
                Err(e) => self.node.reject(POSE.name, &e),
            }
        }
        if let Some(latest) = self.history.latest() {
            self.pose = Some(latest);
        }
        if let Some(o) = self.ports.odoms.latest_checked(self.node) {
            self.measured_v = o.twist.v_mps;
        }
        if let Ok(Some(c)) = self.ports.commands.take_latest() {
            self.command = Some(c);
        }
        if let Ok(Some(p)) = self.ports.paths.take_latest() {
            self.path = Some(p);
        }
        if let Some(s) = self.ports.localization.latest_checked(self.node) {
            let state = s.state.get().ok();
            if state != self.localization_state {
                tracing::info!(state = ?state, "localization");
                self.localization_state = state;
            }
        }
    }

    /// The nearest return, and whether the laser has gone silent (or come back).
    fn watch_laser(&mut self, now_ns: u64, scan: Option<&LaserScan>) {
        if let Some(s) = scan {
            self.nearest_return_m = nearest_return(s);
            self.last_scan_ns = Some(self.last_scan_ns.unwrap_or(0).max(s.header.stamp_ns));
        }
        let scan_timeout_ns = self.config.scan_timeout_ms * 1_000_000;
        let silent = !self.config.lockstep
            && self
                .last_scan_ns
                .is_some_and(|t| now_ns.saturating_sub(t) > scan_timeout_ns);
        if silent != self.blind {
            self.blind = silent;
            if self.blind {
                tracing::warn!(
                    timeout_ms = self.config.scan_timeout_ms,
                    "the laser is silent: holding until scans come again"
                );
            } else {
                tracing::info!("scans again: driving on");
            }
        }
    }

    /// A scan placed with the pose at its stamp: the points the local planners avoid, and the
    /// tracker's update, published as `tracked_obstacles`.
    fn place_scan(&mut self, now_s: f64, scan: &LaserScan, latest: Pose2D, header: Header) {
        let then = self.history.at(scan.header.stamp_ns).unwrap_or(latest);
        let sensor = self.robot.laser_mount.in_map(then);
        self.points = scan_points(scan, sensor);
        let field = self.field.as_ref();
        let seen = clusters(
            scan,
            sensor,
            |x, y| field.map_or(f64::INFINITY, |f| f.distance(x, y)),
            &self.tracker_params,
        );
        self.tracker.update(now_s, &seen, &self.tracker_params);
        let mut msg = TrackedObstacles {
            header,
            ..Default::default()
        };
        let list: Vec<TrackedObstacle> = self
            .tracker
            .tracks()
            .iter()
            .filter(|t| t.n_updates >= 3)
            .take(TrackedObstacles::MAX_OBSTACLES)
            .map(|t| TrackedObstacle {
                track_id: t.id,
                person: Flag::new(t.moved),
                position: Point2D {
                    x_m: t.position.0,
                    y_m: t.position.1,
                },
                vx_mps: t.velocity.0,
                vy_mps: t.velocity.1,
                radius_m: t.radius_m,
                ..Default::default()
            })
            .collect();
        if msg.obstacles.set(&list).is_ok() {
            let _ = self.ports.tracks.publish(msg);
        }
    }

    /// The latest path, when it is for the task's goal and not the plan already followed.
    fn follow_new_path(&mut self, task: Option<Task>) {
        let followed = if self.is_car() {
            self.car_nav.plan_id()
        } else {
            self.nav.plan_id()
        };
        let (Some(t), Some(p)) = (task, self.path.as_ref()) else {
            return;
        };
        if p.goal_id != t.goal_id || p.plan_id == followed {
            return;
        }
        if let Ok(pts) = p.points.as_slice() {
            let pts: Vec<(f64, f64)> = pts.iter().map(|q| (q.x_m, q.y_m)).collect();
            if self.is_car() {
                self.car_nav.set_path(p.plan_id, &pts);
            } else {
                self.nav.set_path(p.plan_id, &pts);
            }
        }
    }

    /// No current pose: hold still, or turn in place for the spin recovery; blind: hold still.
    fn hold(&mut self, header: Header, spin_radps: f64) {
        if self.is_car() {
            self.last_car_speed = 0.0;
            let _ = self.ports.car_cmd.publish(CarCommand {
                header,
                speed_mps: 0.0,
                steering_rate_radps: 0.0,
            });
        }
        let _ = self.ports.cmd_vel.publish(VelocityCommand {
            header,
            twist: Twist2D {
                v_mps: 0.0,
                omega_radps: if self.blind { 0.0 } else { spin_radps },
            },
        });
    }

    /// The car's cycle: its navigator among the tracked obstacles, under passive safety.
    fn drive_car(
        &mut self,
        now_ns: u64,
        here: Pose2D,
        task: Option<Task>,
        tracks: &[MovingDisc],
        people: &[MovingDisc],
        header: Header,
    ) -> Output {
        let car_goal = car_goal_of(task);
        let here3 = (here.x_m, here.y_m, here.theta_rad);
        let obstacles: Vec<CarObstacle> = tracks
            .iter()
            .map(|m| CarObstacle {
                position: m.position,
                velocity: m.velocity,
                // The laser sees a person's near side: its tracked radius is short.
                radius_m: m.radius_m + self.config.car.obstacle_margin_m,
            })
            .collect();
        let tolerance = task.map_or(self.config.default_tolerance_m, |t| t.tolerance_m);
        let now_s = now_ns as f64 * 1e-9;
        let mut car =
            self.car_nav
                .step(now_s, here3, &obstacles, &self.points, tolerance.max(0.15));
        // Passive safety as for the differential drive: the car's braking path is taken
        // as straight (short at its speeds).
        let limited = self.nav.passive_limit_from(
            Twist2D {
                v_mps: self.last_car_speed,
                omega_radps: 0.0,
            },
            here,
            Twist2D {
                v_mps: car.speed_mps,
                omega_radps: 0.0,
            },
            people,
        );
        if limited.v_mps.abs() < car.speed_mps.abs() {
            car.speed_mps = limited.v_mps;
        }
        self.last_car_speed = car.speed_mps;
        let _ = self.ports.car_cmd.publish(CarCommand {
            header,
            speed_mps: car.speed_mps,
            steering_rate_radps: car.steering_rate_radps,
        });
        // A car cannot turn in place; its recovery manoeuvres end at once (it stands).
        let recovery = task.is_some_and(|t| {
            matches!(
                t.behavior,
                BehaviorKind::RotateInPlace | BehaviorKind::BackOff
            )
        });
        // No feasible a6 means a moving obstacle is in every way: the car waits for it to
        // pass, as the differential drive gives way. That is not a blockage (there are no
        // cells to mark for the planner); a wait that lasts is the supervisor's
        // no-progress case.
        let state = match (car_goal, car.done) {
            _ if recovery => BehaviorState::Succeeded,
            (None, _) => BehaviorState::Idle,
            (_, true) => BehaviorState::Succeeded,
            _ => BehaviorState::Running,
        };
        if car.blocked && now_ns.saturating_sub(self.last_wait_log_ns) > 1_000_000_000 {
            self.last_wait_log_ns = now_ns;
            tracing::debug!("car waiting: no feasible a6 among the moving obstacles");
        }
        let remaining = car_goal.map_or(0.0, |g| (g.0 - here.x_m).hypot(g.1 - here.y_m));
        Output {
            twist: Twist2D {
                v_mps: car.speed_mps,
                omega_radps: 0.0,
            },
            state,
            remaining_m: if car.done { 0.0 } else { remaining },
            blocked_at: (here.x_m, here.y_m),
            blocked_radius_m: 0.0,
        }
    }

    /// The arc the chosen command drives over the next 2 s (for viewers), and the status.
    fn publish_status(&self, here: Pose2D, task: Option<Task>, out: &Output, header: Header) {
        let (goal_id, behavior) = task.map_or((0, BehaviorKind::Idle), |t| (t.goal_id, t.behavior));
        let horizon_s = 2.0;
        let arc = crate::follow::arc(here, out.twist, horizon_s, LocalTrajectory::MAX_POSES);
        let _ = self.ports.trajectory.publish_with(|msg| {
            msg.header = header;
            msg.goal_id = goal_id;
            msg.command = out.twist;
            msg.horizon_s = horizon_s;
            let _ = msg.poses.set(&arc);
        });
        let method = match (task.is_some(), self.config.drive, self.config.avoidance) {
            (false, ..) => LocalMethod::None,
            (true, Drive::Car, _) => LocalMethod::Car,
            (true, Drive::Differential, Avoidance::Dwa) => LocalMethod::Dwa,
            (true, Drive::Differential, Avoidance::Vfh) => LocalMethod::Vfh,
            (true, Drive::Differential, Avoidance::Potential) => LocalMethod::Potential,
            (true, Drive::Differential, Avoidance::Bug2) => LocalMethod::Bug2,
        };
        let _ = self.ports.status.publish(BehaviorStatus {
            header,
            goal_id,
            plan_id: self.nav.plan_id(),
            behavior: EnumField::new(behavior),
            state: EnumField::new(out.state),
            method: EnumField::new(method),
            distance_remaining_m: out.remaining_m,
            blocked_at: Point2D {
                x_m: out.blocked_at.0,
                y_m: out.blocked_at.1,
            },
            blocked_radius_m: out.blocked_radius_m,
            ..Default::default()
        });
    }
}
