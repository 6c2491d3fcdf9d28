//! The behaviors tier's decision for one control cycle: which behavior runs, the velocity
//! command it gives, and the progress and blockage it reports. Pure: the pose, the speed, the
//! laser points, the tracked obstacles, the path and `now` come in.
//!
//! - `follow_path`: the dynamic window steers towards a look-ahead point on the path (pure
//!   pursuit's carrot), with the speed capped near turns and the goal; within
//!   [`NavParams::approach_radius_m`] the polar controller of docs/kinematics.md takes over.
//! - `rotate_in_place`, `back_off`: the recovery manoeuvres.
//! - Blockage: a laser point not belonging to a moving track within the robot's radius (plus a
//!   margin) of the path in the next [`NavParams::blocked_lookahead_m`], or no admissible
//!   command but stopping, for longer than the debounce.

use std::f64::consts::{FRAC_PI_2, TAU};

use strata_interfaces::msg::{BehaviorKind, BehaviorState, Pose2D, Twist2D};

use crate::dwa::{self, DwaLimits, MovingDisc, Objective};
use crate::follow::{polar_control, pure_pursuit_curvature, PolarGains};
use crate::geom::{dist, wrap};
use strata_core::robot::MotionLimits;

use crate::lanes::Lanes;
use crate::local::{self, Avoidance, Bug2Sensor, VfhSteering};
use crate::route::Route;

/// Parameters of the navigator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavParams {
    /// Robot footprint radius, metres.
    pub radius_m: f64,
    /// Extra distance kept from obstacles by the dynamic window, metres.
    pub safety_margin_m: f64,
    /// Behaviors' own top speed and yaw rate (at most the robot's) and the robot's
    /// accelerations and braking.
    pub limits: MotionLimits,
    /// Control period, seconds.
    pub dt_s: f64,
    /// Look-ahead distance at top speed, metres (at least half of it at rest).
    pub lookahead_m: f64,
    /// Final approach (polar controller) within this of the goal, metres.
    pub approach_radius_m: f64,
    /// Speed cap per unit curvature to the carrot: v ≤ v_max / (1 + k·|κ|).
    pub turn_slowdown: f64,
    /// How far ahead along the path blockage is looked for, metres.
    pub blocked_lookahead_m: f64,
    /// A blockage must persist this long to be reported, seconds.
    pub blocked_debounce_s: f64,
    /// No admissible command but stopping for this long counts as blocked, seconds.
    pub stuck_s: f64,
    /// Laser points farther than this are ignored by the dynamic window, metres.
    pub obstacle_range_m: f64,
    /// Tracks faster than this are moving obstacles (predicted, not blockage), m/s.
    pub moving_speed_mps: f64,
    /// Heading tolerance for pose goals, radians.
    pub heading_tolerance_rad: f64,
    /// Distance backed off in recovery, metres.
    pub back_off_m: f64,
    /// Moving obstacles block where they will be within this, seconds.
    pub sweep_s: f64,
    /// Extra berth given to moving obstacles (people), metres: the laser sees only their near
    /// side, so their tracked radius is short.
    pub mover_margin_m: f64,
    /// The local method that follows the path.
    pub avoidance: Avoidance,
    /// Passive safety: the fastest a person near the robot is assumed to walk, in any
    /// direction, m/s.
    pub person_speed_mps: f64,
    /// The least radius a person is given (the laser sees only their near side), metres.
    pub person_radius_m: f64,
    /// How old what the robot knows of people may be when its command takes effect (scan
    /// period, tracking, one control cycle), seconds.
    pub reaction_s: f64,
    /// Passive safety for a person walking on where people have walked ([`Lanes::walks_on`]):
    /// the most they change velocity per second, any way, m/s².
    pub person_accel_mps2: f64,
    /// ... and how far off their tracked velocity may be, m/s.
    pub person_velocity_error_mps: f64,
}

impl Default for NavParams {
    fn default() -> Self {
        Self {
            radius_m: 0.25,
            safety_margin_m: 0.05,
            limits: MotionLimits {
                max_speed_mps: 0.6,
                max_reverse_speed_mps: 0.2,
                max_yaw_rate_radps: 1.5,
                max_accel_mps2: 1.0,
                max_decel_mps2: 1.5,
                max_yaw_accel_radps2: 4.0,
            },
            dt_s: 0.05,
            lookahead_m: 0.8,
            approach_radius_m: 0.4,
            turn_slowdown: 0.6,
            blocked_lookahead_m: 2.0,
            blocked_debounce_s: 0.3,
            stuck_s: 2.0,
            obstacle_range_m: 3.0,
            moving_speed_mps: 0.15,
            heading_tolerance_rad: 0.1,
            back_off_m: 0.3,
            sweep_s: 2.0,
            mover_margin_m: 0.1,
            avoidance: Avoidance::Dwa,
            person_speed_mps: 0.7,
            person_radius_m: 0.25,
            reaction_s: 0.2,
            person_accel_mps2: 1.5,
            person_velocity_error_mps: 0.2,
        }
    }
}

/// What the executive asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Task {
    /// Goal served.
    pub goal_id: u64,
    /// Behavior.
    pub behavior: BehaviorKind,
    /// Goal pose.
    pub goal: Pose2D,
    /// Position tolerance, metres.
    pub tolerance_m: f64,
    /// Whether the final heading matters.
    pub with_heading: bool,
}

/// What the navigator sees this cycle.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    /// Now, seconds.
    pub now_s: f64,
    /// Map-frame pose estimate.
    pub pose: Pose2D,
    /// Laser points, map frame.
    pub points: &'a [(f64, f64)],
    /// Tracked obstacles (moving or not), map frame.
    pub tracks: &'a [MovingDisc],
    /// People: tracks that move or have moved (a walker who paused is one), map frame. The
    /// robot keeps passively safe from them: see [`Navigator::passive_limit`].
    pub people: &'a [MovingDisc],
}

/// The navigator's output for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Velocity command.
    pub twist: Twist2D,
    /// State of the behavior.
    pub state: BehaviorState,
    /// Remaining path length, metres.
    pub remaining_m: f64,
    /// Where the path is blocked, when it is.
    pub blocked_at: (f64, f64),
    /// Radius to treat as blocked around `blocked_at`, metres.
    pub blocked_radius_m: f64,
}

/// The navigator's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Navigator {
    params: NavParams,
    task: Option<Task>,
    route: Route,
    plan_id: u64,
    last: Twist2D,
    blocked_since_s: Option<f64>,
    stuck_since_s: Option<f64>,
    done: bool,
    /// Rotate in place: yaw turned so far and the previous yaw.
    turned_rad: f64,
    last_yaw: Option<f64>,
    /// Back off: where it started.
    back_off_from: Option<(f64, f64)>,
    /// Laser points seen while rotating in place (5 cm cells, map frame): the laser does not
    /// see behind the robot, so backing off checks against what the turn showed.
    seen_around: std::collections::BTreeSet<(i64, i64)>,
    /// VFH+'s hysteresis, when it is the local method.
    vfh: VfhSteering,
    /// Bug2's boundary walk, when it is the local method.
    bug: Bug2Sensor,
    /// Where people have walked lately: who among them walks on predictably.
    lanes: Lanes,
}

/// How fast the uncertainty of a mover's predicted position grows, m/s: its tracked velocity
/// lags when it turns (a person pacing a lane reverses at each end).
const MOVER_SPREAD_MPS: f64 = 0.15;

/// In a tight place (a door with little to spare), the least clearance the dynamic window keeps
/// from what the laser sees, metres: the safety margin gives way to it at [`TIGHT_SPEED_MPS`].
pub const TIGHT_MARGIN_M: f64 = 0.03;

/// The speed through a tight place, m/s.
pub const TIGHT_SPEED_MPS: f64 = 0.15;

/// At or below this speed the robot counts as standing (a contact then is the walker's), m/s.
pub const STANDING_MPS: f64 = 0.04;

/// The discs `movers` sweep over the next `horizon_s`, as standing discs every 0.25 s, each
/// grown by the prediction's uncertainty at its time.
fn sweep(movers: &[MovingDisc], horizon_s: f64) -> Vec<MovingDisc> {
    let n = (horizon_s / 0.25).ceil() as usize;
    movers
        .iter()
        .flat_map(|m| {
            (0..=n).map(move |k| {
                let t = horizon_s * k as f64 / n.max(1) as f64;
                MovingDisc {
                    position: m.at(t),
                    velocity: (0.0, 0.0),
                    radius_m: m.radius_m + MOVER_SPREAD_MPS * t,
                }
            })
        })
        .collect()
}

impl Navigator {
    /// Idle.
    pub fn new(params: NavParams) -> Self {
        Self {
            params,
            task: None,
            route: Route::default(),
            plan_id: 0,
            last: Twist2D::default(),
            blocked_since_s: None,
            stuck_since_s: None,
            done: false,
            turned_rad: 0.0,
            last_yaw: None,
            back_off_from: None,
            seen_around: Default::default(),
            vfh: VfhSteering::new(params.radius_m, params.safety_margin_m),
            bug: Bug2Sensor::new(
                params.radius_m + params.safety_margin_m + 0.1,
                params.radius_m + params.safety_margin_m,
            ),
            lanes: Lanes::default(),
        }
    }

    /// The current task, if any.
    pub fn task(&self) -> Option<Task> {
        self.task
    }

    /// The plan being followed.
    pub fn plan_id(&self) -> u64 {
        self.plan_id
    }

    /// Caps the window's starting speed at what odometry measures (plus a little), so the
    /// command does not wind up while something else (the protective stop) holds the robot.
    pub fn limit_speed_to(&mut self, measured_v_mps: f64) {
        if measured_v_mps.is_finite() {
            self.last.v_mps = self.last.v_mps.min(measured_v_mps.max(0.0) + 0.1);
        }
    }

    /// Sets the task; the same task again changes nothing.
    pub fn set_task(&mut self, task: Option<Task>) {
        if self.task == task {
            return;
        }
        if self.task.map(|t| t.goal_id) != task.map(|t| t.goal_id) {
            // Another goal: the old path is not its path.
            self.route = Route::default();
            self.plan_id = 0;
        }
        if task.is_some_and(|t| t.behavior == BehaviorKind::RotateInPlace) {
            // A fresh look around.
            self.seen_around.clear();
        }
        self.task = task;
        self.done = false;
        self.blocked_since_s = None;
        self.stuck_since_s = None;
        self.turned_rad = 0.0;
        self.last_yaw = None;
        self.back_off_from = None;
        self.vfh.reset();
        self.bug.reset();
    }

    /// Sets the path to follow (plan `plan_id`, map-frame points); a new plan restarts the
    /// progress along it.
    pub fn set_path(&mut self, plan_id: u64, points: &[(f64, f64)]) {
        if plan_id == self.plan_id {
            return;
        }
        self.plan_id = plan_id;
        self.route = Route::new(points);
        self.blocked_since_s = None;
        self.stuck_since_s = None;
        self.vfh.reset();
        self.bug.reset();
    }

    fn stop(&mut self, state: BehaviorState, remaining_m: f64) -> Output {
        self.last = Twist2D::default();
        self.output(state, remaining_m)
    }

    /// One control cycle.
    pub fn step(&mut self, inp: &Inputs) -> Output {
        self.lanes.observe(inp.now_s, inp.people);
        let Some(task) = self.task else {
            return self.stop(BehaviorState::Idle, 0.0);
        };
        if self.done {
            return self.stop(BehaviorState::Succeeded, 0.0);
        }
        match task.behavior {
            BehaviorKind::Idle => self.stop(BehaviorState::Idle, 0.0),
            BehaviorKind::RotateInPlace => self.rotate(inp),
            BehaviorKind::BackOff => self.back_off(inp),
            BehaviorKind::FollowPath | BehaviorKind::ReachGoal => self.follow(inp, task),
        }
    }

    fn rotate(&mut self, inp: &Inputs) -> Output {
        let cell = Self::SEEN_CELL_M;
        self.seen_around.extend(
            inp.points
                .iter()
                .map(|q| ((q.0 / cell).round() as i64, (q.1 / cell).round() as i64)),
        );
        let yaw = inp.pose.theta_rad;
        if let Some(prev) = self.last_yaw {
            self.turned_rad += wrap(yaw - prev).abs();
        }
        self.last_yaw = Some(yaw);
        if self.turned_rad >= TAU {
            self.done = true;
            return self.stop(BehaviorState::Succeeded, 0.0);
        }
        let w = (self.last.omega_radps
            + self.params.limits.max_yaw_accel_radps2 * self.params.dt_s)
            .min(self.params.limits.max_yaw_rate_radps * 0.6);
        self.last = Twist2D {
            v_mps: 0.0,
            omega_radps: w,
        };
        self.output(BehaviorState::Running, 0.0)
    }

    /// Cell size of the points remembered from a turn in place, metres.
    const SEEN_CELL_M: f64 = 0.05;

    /// Backs off straight for [`NavParams::back_off_m`], or less where something the laser sees
    /// now or saw during the last turn in place is in the way: it then ends there.
    fn back_off(&mut self, inp: &Inputs) -> Output {
        let p = self.params;
        let here = (inp.pose.x_m, inp.pose.y_m);
        let from = *self.back_off_from.get_or_insert(here);
        let left = p.back_off_m - dist(from, here);
        // Where the next 10 cm (or what is left) back would take the centre.
        let th = inp.pose.theta_rad;
        let probe = (0..=4).map(|k| {
            let s = left.clamp(0.0, 0.1) * f64::from(k) / 4.0;
            (here.0 - s * th.cos(), here.1 - s * th.sin())
        });
        let cell = Self::SEEN_CELL_M;
        let remembered = self
            .seen_around
            .iter()
            .map(|&(i, j)| (i as f64 * cell, j as f64 * cell));
        let obstacles: Vec<(f64, f64)> = inp.points.iter().copied().chain(remembered).collect();
        let clear = p.radius_m + 0.03;
        let in_the_way = probe
            .skip(1)
            .any(|c| obstacles.iter().any(|&o| dist(o, c) < clear));
        if left <= 0.0 || in_the_way {
            self.done = true;
            return self.stop(BehaviorState::Succeeded, 0.0);
        }
        self.last = Twist2D {
            v_mps: -0.1,
            omega_radps: 0.0,
        };
        self.output(BehaviorState::Running, 0.0)
    }

    fn output(&self, state: BehaviorState, remaining_m: f64) -> Output {
        Output {
            twist: self.last,
            state,
            remaining_m,
            blocked_at: (0.0, 0.0),
            blocked_radius_m: 0.0,
        }
    }

    fn follow(&mut self, inp: &Inputs, task: Task) -> Output {
        let p = self.params;
        let here = (inp.pose.x_m, inp.pose.y_m);
        let goal = (task.goal.x_m, task.goal.y_m);
        if self.route.is_empty() {
            return self.stop(BehaviorState::Running, dist(here, goal));
        }
        let (q, remaining) = self.route.advance(here);
        let to_goal = dist(here, goal);
        let heading_ok = !task.with_heading
            || wrap(task.goal.theta_rad - inp.pose.theta_rad).abs() < p.heading_tolerance_rad;
        if to_goal <= task.tolerance_m && heading_ok {
            self.done = true;
            return self.stop(BehaviorState::Succeeded, 0.0);
        }
        let moving: Vec<MovingDisc> = inp
            .tracks
            .iter()
            .filter(|t| t.velocity.0.hypot(t.velocity.1) >= p.moving_speed_mps)
            .map(|t| MovingDisc {
                radius_m: t.radius_m + p.mover_margin_m,
                ..*t
            })
            .collect();
        let near: Vec<(f64, f64)> = inp
            .points
            .iter()
            .copied()
            .filter(|&pt| dist(pt, here) <= p.obstacle_range_m)
            .collect();

        let blocking = self.blocking(q, remaining, &near, &moving);

        // Moving obstacles are predicted along each candidate arc in time (the window); when one
        // will reach the robot within `sweep_s` wherever it stands, it gets out of the way.
        let swept = sweep(&moving, p.sweep_s);
        // The window avoids both where movers will be along each arc and where they will be
        // soon (standing discs): it must not stop in a mover's way either.
        // A standing disc the robot is already in says nothing about where to go (it cannot
        // help being there): left out, or it would freeze the robot in a walker's lane, where
        // the walker then runs into it. Getting out of the way is the escape's.
        let avoid: Vec<MovingDisc> =
            moving
                .iter()
                .copied()
                .chain(sweep(&moving, p.sweep_s * 0.75).into_iter().filter(|d| {
                    dist(d.position, here) > d.radius_m + p.radius_m + p.safety_margin_m
                }))
                .collect();
        let threatened = swept
            .iter()
            .any(|d| dist(d.position, here) < d.radius_m + p.radius_m + p.safety_margin_m / 2.0);
        let goal_ward = self.route.ahead_of(q, p.lookahead_m);
        let (twist, admissible) = if threatened {
            (self.escape(inp.pose, goal_ward, &near, &moving), true)
        } else if remaining.min(to_goal) <= p.approach_radius_m {
            (self.approach(inp.pose, task, to_goal, &near, &avoid), true)
        } else {
            self.local(inp.pose, q, remaining, &near, &avoid)
        };
        let mut twist = self.passive_limit(inp.pose, twist, inp.people);
        if threatened && twist.v_mps.abs() <= STANDING_MPS {
            // Held standing where the escape wanted to move: turning round gets nobody out of
            // the way, and leaves the robot facing off its path when the way clears.
            let bearing = (goal_ward.1 - inp.pose.y_m).atan2(goal_ward.0 - inp.pose.x_m);
            let w_max = 0.6 * p.limits.max_yaw_rate_radps;
            let w = (2.0 * wrap(bearing - inp.pose.theta_rad)).clamp(-w_max, w_max);
            // Ramped from the last turn rate as every command is.
            twist.omega_radps = self
                .ramp(Twist2D {
                    omega_radps: w,
                    ..self.last
                })
                .omega_radps;
        }
        self.last = twist;
        self.judge_blockage(inp.now_s, blocking, admissible, q, remaining)
    }

    /// The static points near the route ahead of `q` that the footprint cannot pass even
    /// slowly (points within reach of a mover are the mover's, not a blockage).
    fn blocking(
        &self,
        q: (f64, f64),
        remaining: f64,
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> Vec<(f64, f64)> {
        let p = self.params;
        let ahead = self
            .route
            .samples(q, p.blocked_lookahead_m.min(remaining), 0.1);
        let clear_m = p.radius_m + TIGHT_MARGIN_M;
        near.iter()
            .copied()
            .filter(|&pt| {
                !moving
                    .iter()
                    .any(|m| dist(pt, m.position) <= m.radius_m + 0.2)
                    && ahead.iter().any(|&a| dist(a, pt) < clear_m)
            })
            .collect()
    }

    /// The running output at time `now`, `blocked` once points have blocked the route for
    /// `blocked_debounce_s` or no command was admissible for `stuck_s`, with where (the
    /// blocking points' centre, else just ahead on the route) and how wide.
    fn judge_blockage(
        &mut self,
        now: f64,
        blocking: Vec<(f64, f64)>,
        admissible: bool,
        q: (f64, f64),
        remaining: f64,
    ) -> Output {
        let p = self.params;
        if blocking.is_empty() {
            self.blocked_since_s = None;
        } else {
            self.blocked_since_s.get_or_insert(now);
        }
        if !admissible {
            self.stuck_since_s.get_or_insert(now);
        } else {
            self.stuck_since_s = None;
        }
        let blocked = self
            .blocked_since_s
            .is_some_and(|t| now - t >= p.blocked_debounce_s);
        let stuck = self.stuck_since_s.is_some_and(|t| now - t >= p.stuck_s);
        let mut out = self.output(BehaviorState::Running, remaining);
        if blocked || stuck {
            let pts = if blocking.is_empty() {
                vec![self.route.ahead_of(q, 0.5)]
            } else {
                blocking
            };
            let n = pts.len() as f64;
            let c = (
                pts.iter().map(|a| a.0).sum::<f64>() / n,
                pts.iter().map(|a| a.1).sum::<f64>() / n,
            );
            let spread = pts.iter().map(|&a| dist(a, c)).fold(0.0, f64::max);
            out.state = BehaviorState::Blocked;
            out.blocked_at = c;
            out.blocked_radius_m = spread + p.radius_m + TIGHT_MARGIN_M;
        }
        out
    }

    /// The final approach: polar controller, saturated and slowed near obstacles.
    fn approach(
        &self,
        pose: Pose2D,
        task: Task,
        to_goal: f64,
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> Twist2D {
        let p = &self.params;
        let goal = if task.with_heading {
            task.goal
        } else {
            // Position only: approach along the current bearing, so β stays near 0.
            Pose2D {
                theta_rad: (task.goal.y_m - pose.y_m).atan2(task.goal.x_m - pose.x_m),
                ..task.goal
            }
        };
        let (mut v, mut w) = if to_goal <= task.tolerance_m {
            // Position reached, heading not yet: turn in place.
            (0.0, 2.0 * wrap(task.goal.theta_rad - pose.theta_rad))
        } else {
            let (v, w) = polar_control(pose, goal, PolarGains::BOOK);
            let alpha = wrap((goal.y_m - pose.y_m).atan2(goal.x_m - pose.x_m) - pose.theta_rad);
            // Goal behind (an overshoot): turn before driving.
            (if alpha.abs() > FRAC_PI_2 { 0.0 } else { v }, w)
        };
        let front = near
            .iter()
            .map(|&q| dist(q, (pose.x_m, pose.y_m)) - p.radius_m)
            .fold(f64::INFINITY, f64::min);
        let v_cap = (0.4 * p.limits.max_speed_mps)
            .min((2.0 * p.limits.max_decel_mps2 * (front - p.safety_margin_m).max(0.0)).sqrt());
        v = v.clamp(-0.1, v_cap.max(0.0));
        w = w.clamp(-p.limits.max_yaw_rate_radps, p.limits.max_yaw_rate_radps);
        // Moving obstacles: no faster than what still brakes before where they will be.
        if v > 0.0 && !moving.is_empty() {
            let free = dwa::free_arc_length_among(
                pose,
                v,
                w,
                &[],
                moving,
                p.radius_m + p.safety_margin_m,
                1.0,
            );
            v = v.min((2.0 * p.limits.max_decel_mps2 * (free - 0.05).max(0.0)).sqrt());
        }
        self.ramp(Twist2D {
            v_mps: v,
            omega_radps: w,
        })
    }

    /// Out of a moving obstacle's way: among target commands over the whole forward velocity
    /// range, each reached from the current one at the acceleration limits and held, the one
    /// whose simulated motion keeps the largest distance from the movers over the sweep horizon
    /// without running into a static point; the command steps towards it. (Judging only what is
    /// reachable in one cycle and held would see no way out from a standstill.)
    fn escape(
        &self,
        pose: Pose2D,
        towards: (f64, f64),
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> Twist2D {
        let p = &self.params;
        let step = 0.1;
        let steps = (p.sweep_s / step).ceil() as usize;
        let mut best = (f64::NEG_INFINITY, self.last);
        for i in 0..=4 {
            // Forward only: the laser does not see behind the robot.
            let v_target = p.limits.max_speed_mps * f64::from(i) / 4.0;
            for j in 0..=8 {
                let w_target = p.limits.max_yaw_rate_radps * (f64::from(j) / 4.0 - 1.0);
                let (mut q, mut v, mut w) = (pose, self.last.v_mps, self.last.omega_radps);
                let mut margin = f64::INFINITY;
                let mut hits = false;
                for k in 1..=steps {
                    let dv = if v_target > v {
                        p.limits.max_accel_mps2
                    } else {
                        p.limits.max_decel_mps2
                    } * step;
                    v += (v_target - v).clamp(-dv, dv);
                    w += (w_target - w).clamp(
                        -p.limits.max_yaw_accel_radps2 * step,
                        p.limits.max_yaw_accel_radps2 * step,
                    );
                    q = dwa::arc_pose(q, v, w, step);
                    let here = (q.x_m, q.y_m);
                    if near.iter().any(|&o| dist(o, here) < p.radius_m) {
                        hits = true;
                        break;
                    }
                    let t = step * k as f64;
                    for m in moving {
                        margin = margin.min(dist(m.at(t), here) - m.radius_m - p.radius_m);
                    }
                }
                // Enough margin is enough: among the candidates that keep it, the one that
                // ends nearest `towards` (the path ahead), not the one that flees furthest (down
                // the mover's own way, ahead of it).
                let progress = -dist((q.x_m, q.y_m), towards);
                let score = margin.min(Self::ESCAPE_MARGIN_M) + 0.05 * progress;
                if !hits && score > best.0 {
                    best = (
                        score,
                        Twist2D {
                            v_mps: v_target,
                            omega_radps: w_target,
                        },
                    );
                }
            }
        }
        self.ramp(best.1)
    }

    /// Passive safety (Fraichard & Asama 2004; Bouraine, Fraichard & Salhi 2012): if the robot
    /// is hit, it is standing. A command is kept only if, driven for one cycle and then braked
    /// along the same arc, the robot is down to [`STANDING_MPS`] before any person could reach
    /// its footprint: each person is a disc round where it was last seen, growing at
    /// [`NavParams::person_speed_mps`] from [`NavParams::reaction_s`] ago, whichever way it
    /// walks (so a walker turning round, or setting off from a pause, is covered without
    /// trusting its tracked velocity) — unless it walks on where people have walked the same
    /// way, with no end of a walk within reach (see [`Self::passively_safe`] and
    /// [`crate::lanes`]). Otherwise the speed is lowered, on the same heading change, until it
    /// is kept; when no speed is, the robot brakes as hard as it can.
    pub fn passive_limit(&self, pose: Pose2D, twist: Twist2D, people: &[MovingDisc]) -> Twist2D {
        self.passive_limit_from(self.last, pose, twist, people)
    }

    /// [`Self::passive_limit`] for a robot whose last command was `last` (the car's, which
    /// this navigator does not drive).
    pub fn passive_limit_from(
        &self,
        last: Twist2D,
        pose: Pose2D,
        twist: Twist2D,
        people: &[MovingDisc],
    ) -> Twist2D {
        if people.is_empty() || self.passively_safe(last, pose, twist.v_mps, people) {
            return twist;
        }
        for k in (0..8).rev() {
            let v = twist.v_mps * f64::from(k) / 8.0;
            if self.passively_safe(last, pose, v, people) {
                return Twist2D {
                    v_mps: v,
                    omega_radps: twist.omega_radps,
                };
            }
        }
        let p = &self.params;
        let brake = p.limits.max_decel_mps2 * p.dt_s;
        Twist2D {
            v_mps: if last.v_mps > 0.0 {
                (last.v_mps - brake).max(0.0)
            } else {
                (last.v_mps + brake).min(0.0)
            },
            omega_radps: twist.omega_radps,
        }
    }

    /// Whether speed `v` (from the current speed, held one cycle, then braked) is passively safe
    /// from `people` (see [`Self::passive_limit`]). The arc's curvature is the last command's,
    /// and a circle turning in place sweeps nothing.
    ///
    /// A person walking on where people have walked the same way, with no end of a walk
    /// within reach ([`Lanes::walks_on`]), cannot be everywhere the all-round disc reaches: from
    /// where their tracked velocity takes them, they reach at most
    /// [`NavParams::person_velocity_error_mps`]·t + ½·[`NavParams::person_accel_mps2`]·t²
    /// farther. A place is unsafe only when both discs reach it.
    fn passively_safe(&self, last: Twist2D, pose: Pose2D, v: f64, people: &[MovingDisc]) -> bool {
        let p = &self.params;
        // Plan with 80 % of the braking limit: the wheels' loop lags the command.
        let decel = 0.8 * p.limits.max_decel_mps2;
        // The speed held over the next cycle is at least what the robot has now (it cannot shed
        // more than one cycle's braking).
        let start = if v.abs() < last.v_mps.abs() {
            let floor = (last.v_mps.abs() - p.limits.max_decel_mps2 * p.dt_s).max(0.0);
            v.abs().max(floor)
        } else {
            v.abs()
        };
        if start <= STANDING_MPS {
            return true;
        }
        let direction = if v != 0.0 {
            v.signum()
        } else {
            last.v_mps.signum()
        };
        let kappa = if last.v_mps.abs() > 1e-3 {
            (last.omega_radps / last.v_mps.abs()).clamp(-10.0, 10.0)
        } else {
            0.0
        };
        let brake_s = (start - STANDING_MPS) / decel;
        let horizon = p.dt_s + brake_s;
        // Who walks on predictably over the whole horizon (with what is not known of them
        // yet: the reaction time, and a margin for their own width), asked of the lane memory
        // only for someone the all-round disc reaches.
        let mut walking_on: Vec<Option<bool>> = vec![None; people.len()];
        let walks_on = |m: &MovingDisc| {
            let speed = m.velocity.0.hypot(m.velocity.1);
            self.lanes
                .walks_on(m, speed * (horizon + p.reaction_s) + p.person_radius_m)
        };
        let step = 0.02;
        let n = (horizon / step).ceil() as usize;
        (0..=n).all(|k| {
            let t = (k as f64 * step).min(horizon);
            // Arc length driven by `t`: held for one cycle, then braking.
            let s = if t <= p.dt_s {
                start * t
            } else {
                let tb = t - p.dt_s;
                start * p.dt_s + start * tb - 0.5 * decel * tb * tb
            };
            let q = dwa::arc_pose(pose, direction, kappa, s);
            let at = (q.x_m, q.y_m);
            let ahead = t + p.reaction_s;
            people.iter().zip(walking_on.iter_mut()).all(|(m, on)| {
                let bodies = p.radius_m + m.radius_m.max(p.person_radius_m);
                if dist(at, m.position) > bodies + p.person_speed_mps * ahead {
                    return true;
                }
                *on.get_or_insert_with(|| walks_on(m)) && {
                    let spread = p.person_velocity_error_mps * ahead
                        + 0.5 * p.person_accel_mps2 * ahead * ahead;
                    dist(at, m.at(ahead)) > bodies + spread
                }
            })
        })
    }

    /// The margin from movers beyond which the escape prefers progress, metres.
    const ESCAPE_MARGIN_M: f64 = 0.4;

    /// Limits the change from the last command to the acceleration limits.
    fn ramp(&self, t: Twist2D) -> Twist2D {
        let p = &self.params;
        let dv = p.limits.max_accel_mps2.max(p.limits.max_decel_mps2) * p.dt_s;
        let dw = p.limits.max_yaw_accel_radps2 * p.dt_s;
        Twist2D {
            v_mps: t.v_mps.clamp(self.last.v_mps - dv, self.last.v_mps + dv),
            omega_radps: t
                .omega_radps
                .clamp(self.last.omega_radps - dw, self.last.omega_radps + dw),
        }
    }

    /// Speed allowed by the sharpest turn of the path in the next 1.5 m: a sharp corner ahead
    /// is taken slowly, braking in time for it (speed adaptation near turns).
    fn corner_speed(&self, q: (f64, f64)) -> f64 {
        let p = &self.params;
        let pts = self.route.samples(q, 1.5, 0.1);
        let mut v = p.limits.max_speed_mps;
        let mut travelled = 0.0;
        for k in 1..pts.len().saturating_sub(3) {
            travelled += dist(pts[k - 1], pts[k]);
            let a = (pts[k].1 - pts[k - 1].1).atan2(pts[k].0 - pts[k - 1].0);
            let b = (pts[k + 3].1 - pts[k].1).atan2(pts[k + 3].0 - pts[k].0);
            let turn = wrap(b - a).abs();
            if turn > 0.5 {
                // Through the corner at a speed falling with its sharpness; before it, no faster
                // than what brakes down to that speed in the distance left.
                let v_in = (p.limits.max_speed_mps * (1.0 - turn / 1.8)).max(0.1);
                v = v.min((v_in * v_in + 2.0 * p.limits.max_decel_mps2 * 0.5 * travelled).sqrt());
            }
        }
        v
    }

    /// Pure pursuit's carrot (the look-ahead grows with speed) and the speed allowed towards it:
    /// capped by the curvature to it, the corners ahead and the distance left.
    fn carrot_and_speed(&self, pose: Pose2D, q: (f64, f64), remaining: f64) -> ((f64, f64), f64) {
        let p = &self.params;
        let speed_frac = (self.last.v_mps / p.limits.max_speed_mps).clamp(0.0, 1.0);
        let look = p.lookahead_m * (0.5 + 0.5 * speed_frac);
        let carrot = self.route.ahead_of(q, look);
        let kappa = pure_pursuit_curvature(pose, carrot.0, carrot.1);
        let v_turn = p.limits.max_speed_mps / (1.0 + p.turn_slowdown * kappa.abs());
        let v_goal = (2.0 * p.limits.max_decel_mps2 * 0.5 * remaining).sqrt();
        let v_corner = self.corner_speed(q);
        let v_max = p
            .limits
            .max_speed_mps
            .min(v_turn)
            .min(v_corner)
            .min(v_goal.max(0.1));
        (carrot, v_max)
    }

    /// The configured local method towards the carrot: the dynamic window ([`Self::window`]),
    /// or VFH+, the potential field or Bug2: the heading the method chooses,
    /// driven at the allowed speed, no faster than brakes before what the laser sees along the
    /// arc (moving obstacles where they will be). Returns the command and whether the method
    /// found a way (VFH+: a free sector; the field: no local minimum; Bug2: not trapped).
    fn local(
        &mut self,
        pose: Pose2D,
        q: (f64, f64),
        remaining: f64,
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> (Twist2D, bool) {
        let p = self.params;
        if p.avoidance == Avoidance::Dwa {
            return self.window(pose, q, remaining, near, moving);
        }
        let (carrot, v_max) = self.carrot_and_speed(pose, q, remaining);
        // The methods see points: moving obstacles are their discs' rims where they will be.
        let mut points = near.to_vec();
        for m in moving {
            let n = ((TAU * m.radius_m / 0.1).ceil() as usize).max(8);
            points.extend((0..n).map(|k| {
                let a = TAU * k as f64 / n as f64;
                (
                    m.position.0 + m.radius_m * a.cos(),
                    m.position.1 + m.radius_m * a.sin(),
                )
            }));
        }
        let bearing = (carrot.1 - pose.y_m).atan2(carrot.0 - pose.x_m);
        let (heading, v_cap, found) = match p.avoidance {
            Avoidance::Vfh => match self.vfh.heading(pose, &points, bearing) {
                Some(h) => (h, v_max, true),
                None => (pose.theta_rad, 0.0, false),
            },
            Avoidance::Potential => {
                let gains = local::field_gains(p.radius_m, p.safety_margin_m);
                match local::potential_heading(pose, carrot, &points, gains) {
                    Some(h) => (h, v_max, true),
                    None => (pose.theta_rad, 0.0, false),
                }
            }
            Avoidance::Dwa | Avoidance::Bug2 => {
                // (The dynamic window returned above.)
                let beyond = self.route.ahead_of(q, 2.5);
                let step = self.bug.step(pose, carrot, beyond, &points);
                let v = if step.following {
                    v_max.min(0.3)
                } else {
                    v_max
                };
                (step.heading_rad, v, !step.trapped)
            }
        };
        let err = wrap(heading - pose.theta_rad);
        let w = (2.5 * err).clamp(-p.limits.max_yaw_rate_radps, p.limits.max_yaw_rate_radps);
        // Turn first when the heading is far off.
        let mut v = if err.abs() > 1.2 {
            0.0
        } else {
            v_cap * err.cos().max(0.0)
        };
        if v > 0.0 {
            let free = dwa::free_arc_length_among(
                pose,
                v,
                w,
                near,
                moving,
                p.radius_m + p.safety_margin_m,
                3.0,
            );
            v = v.min((2.0 * 0.8 * p.limits.max_decel_mps2 * (free - 0.05).max(0.0)).sqrt());
        }
        let twist = self.ramp(Twist2D {
            v_mps: v,
            omega_radps: w,
        });
        (twist, found)
    }

    /// The dynamic window towards the carrot, keeping the safety margin; where no way forward
    /// keeps it (a tight place, such as a door with 0.15 m to spare each side), again
    /// keeping only [`TIGHT_MARGIN_M`] at no more than [`TIGHT_SPEED_MPS`]: slow through, not
    /// refused. Returns the command and whether any admissible command other than stopping
    /// existed.
    fn window(
        &self,
        pose: Pose2D,
        q: (f64, f64),
        remaining: f64,
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> (Twist2D, bool) {
        let p = &self.params;
        let (carrot, v_max) = self.carrot_and_speed(pose, q, remaining);
        let roomy = self.window_keeping(pose, carrot, v_max, p.safety_margin_m, near, moving);
        if roomy.0.v_mps > 1e-3 || p.safety_margin_m <= TIGHT_MARGIN_M {
            return roomy;
        }
        let tight = self.window_keeping(
            pose,
            carrot,
            v_max.min(TIGHT_SPEED_MPS),
            TIGHT_MARGIN_M,
            near,
            moving,
        );
        if tight.0.v_mps > 1e-3 {
            tight
        } else {
            roomy
        }
    }

    /// [`Self::window`] keeping `margin_m` at no more than `v_max`.
    fn window_keeping(
        &self,
        pose: Pose2D,
        carrot: (f64, f64),
        v_max: f64,
        margin_m: f64,
        near: &[(f64, f64)],
        moving: &[MovingDisc],
    ) -> (Twist2D, bool) {
        let p = &self.params;
        let dt = p.dt_s;
        let limits = DwaLimits {
            // Forward only, capped per cycle; the window also brakes at the acceleration
            // limit, as the navigator was tuned.
            motion: MotionLimits {
                max_speed_mps: v_max
                    .max(self.last.v_mps - p.limits.max_accel_mps2 * dt)
                    .max(0.0),
                max_reverse_speed_mps: 0.0,
                max_decel_mps2: p.limits.max_accel_mps2,
                ..p.limits
            },
            dt_s: dt,
            v_resolution_mps: (p.limits.max_accel_mps2 * dt / 2.0).max(0.005),
            omega_resolution_radps: (p.limits.max_yaw_accel_radps2 * dt / 4.0).max(0.01),
            horizon_s: 2.0,
            radius_m: p.radius_m + margin_m,
        };
        let objective = Objective::Normalised {
            alpha: 1.0,
            beta: 0.4,
            gamma: 0.3,
            dist_cap_m: 1.5,
            heading_after_s: 0.5,
        };
        // The window is centred on the last command, allowing braking at full deceleration.
        let mut candidates = dwa::evaluate_among(
            &limits,
            &objective,
            pose,
            self.last.v_mps.min(limits.motion.max_speed_mps),
            self.last.omega_radps,
            carrot,
            near,
            moving,
        );
        // Heading far off the carrot: turn first (only in-place candidates).
        let bearing = (carrot.1 - pose.y_m).atan2(carrot.0 - pose.x_m);
        if wrap(bearing - pose.theta_rad).abs() > 1.2 {
            // Brake as hard as the window allows, then turn in place.
            let v_floor = candidates
                .iter()
                .map(|c| c.v_mps)
                .fold(f64::INFINITY, f64::min)
                .max(0.0);
            let slow: Vec<_> = candidates
                .iter()
                .copied()
                .filter(|c| c.v_mps <= v_floor + 1e-9)
                .collect();
            if !slow.is_empty() {
                candidates = slow;
            }
        }
        let moving_ok = candidates
            .iter()
            .any(|c| c.v_mps > 1e-3 || c.omega_radps.abs() > 1e-3);
        match dwa::choose(&candidates) {
            Some(c) => (
                Twist2D {
                    v_mps: c.v_mps,
                    omega_radps: c.omega_radps,
                },
                moving_ok,
            ),
            None => {
                // Nothing admissible: brake.
                let v = (self.last.v_mps - p.limits.max_decel_mps2 * dt).max(0.0);
                (
                    Twist2D {
                        v_mps: v,
                        omega_radps: 0.0,
                    },
                    false,
                )
            }
        }
    }
}

#[cfg(test)]
mod tests;
