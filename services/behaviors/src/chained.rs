//! Qu, Wang & Plaisted's (2004) moving-obstacle method for the car-like robot (docs/kinematics.md, docs/moving-obstacles.md): the
//! car in chained form, a polynomial family of feasible paths `z4 = p5(z1) + a6·G(z1)` that all
//! meet the boundary conditions, the time and geometric collision criteria that bound `a6`, and
//! the choice of `a6` closest to the shortest path. Re-planned every `Ts` with the obstacles'
//! newest constant-velocity estimates, the open-loop steering acts as feedback. Pure.
//!
//! This module reads the method as the pseudo-code says: `a6` is re-optimised at every
//! re-planning instant, also while no obstacle is within the sensing range (docs/moving-obstacles.md,
//! case Q2).

use crate::geom::wrap;
use crate::route::Route;

/// Car geometry: axle distance `l` and driving-wheel radius `rho`, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Car {
    /// Axle distance, metres.
    pub l: f64,
    /// Driving-wheel radius, metres.
    pub rho: f64,
}

/// A car state q = [x, y, θ, φ] (guide point = the robot's centre).
pub type CarState = [f64; 4];

/// Chained coordinates z = [z1, z2, z3, z4].
pub type Chained = [f64; 4];

impl Car {
    /// q → z (valid for |θ| < π/2, |φ| < π/2).
    pub fn to_chained(&self, q: CarState) -> Chained {
        let [x, y, th, phi] = q;
        let c = th.cos();
        [
            x - self.l / 2.0 * c,
            phi.tan() / (self.l * c.powi(3)),
            th.tan(),
            y - self.l / 2.0 * th.sin(),
        ]
    }

    /// z → q.
    pub fn from_chained(&self, z: Chained) -> CarState {
        let th = z[2].atan();
        let c = th.cos();
        let phi = (z[1] * self.l * c.powi(3)).atan();
        [
            z[0] + self.l / 2.0 * c,
            z[3] + self.l / 2.0 * th.sin(),
            th,
            phi,
        ]
    }

    /// The car inputs (u1 driving-wheel rate, u2 steering rate) giving chained inputs (v1, v2)
    /// at state `q`.
    pub fn inputs(&self, q: CarState, v1: f64, v2: f64) -> (f64, f64) {
        let [_, _, th, phi] = q;
        let (c, s) = (th.cos(), th.sin());
        let u1 = v1 / (self.rho * c);
        let u2 = -(3.0 * s * phi.sin().powi(2)) / (self.l * c * c) * v1
            + self.l * c.powi(3) * phi.cos().powi(2) * v2;
        (u1, u2)
    }

    /// The car model q̇ for inputs (u1, u2).
    pub fn derivative(&self, q: CarState, u1: f64, u2: f64) -> CarState {
        let [_, _, th, phi] = q;
        let r = self.rho;
        [
            r * th.cos() * u1 - r / 2.0 * th.sin() * phi.tan() * u1,
            r * th.sin() * u1 + r / 2.0 * th.cos() * phi.tan() * u1,
            r / self.l * phi.tan() * u1,
            u2,
        ]
    }
}

/// The path family from `z1 = a` to `z1 = b`: `z4 = p5(z1) + a6·G(z1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Family {
    /// Start of the z1 interval.
    pub a: f64,
    /// End of the z1 interval.
    pub b: f64,
    /// Quintic coefficients in s = z1 − a, lowest first.
    pub c: [f64; 6],
}

impl Family {
    /// The quintic meeting z4, z4' = z3 and z4'' = z2 at both ends (`from`, `to` in chained
    /// coordinates; `to[0] > from[0]`).
    pub fn new(from: Chained, to: Chained) -> Self {
        let (a, b) = (from[0], to[0]);
        let s = b - a;
        let (c0, c1, c2) = (from[3], from[2], from[1] / 2.0);
        // Remaining conditions at s: value, slope, curvature.
        let r0 = to[3] - (c0 + c1 * s + c2 * s * s);
        let r1 = to[2] - (c1 + 2.0 * c2 * s);
        let r2 = to[1] - 2.0 * c2;
        // [s³ s⁴ s⁵; 3s² 4s³ 5s⁴; 6s 12s² 20s³] [c3 c4 c5] = [r0 r1 r2]
        let (s2, s3) = (s * s, s * s * s);
        let c3 = (10.0 * r0 - 4.0 * r1 * s + 0.5 * r2 * s2) / s3;
        let c4 = (-15.0 * r0 + 7.0 * r1 * s - r2 * s2) / (s3 * s);
        let c5 = (6.0 * r0 - 3.0 * r1 * s + 0.5 * r2 * s2) / (s3 * s2);
        Self {
            a,
            b,
            c: [c0, c1, c2, c3, c4, c5],
        }
    }

    /// p5 and its first three derivatives at z1.
    pub fn p5(&self, z1: f64) -> [f64; 4] {
        let s = z1 - self.a;
        let c = &self.c;
        [
            c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5])))),
            c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5]))),
            2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5])),
            6.0 * c[3] + s * (24.0 * c[4] + s * 60.0 * c[5]),
        ]
    }

    /// G = (z1 − a)³ (z1 − b)³ and its first three derivatives.
    pub fn g(&self, z1: f64) -> [f64; 4] {
        let (u, w) = (z1 - self.a, z1 - self.b);
        [
            u.powi(3) * w.powi(3),
            3.0 * u * u * w * w * (u + w),
            6.0 * u * w * (u * u + 3.0 * u * w + w * w),
            6.0 * (u.powi(3) + 9.0 * u * u * w + 9.0 * u * w * w + w.powi(3)),
        ]
    }

    /// z4 and its derivatives for `a6`.
    pub fn z4(&self, z1: f64, a6: f64) -> [f64; 4] {
        let (p, g) = (self.p5(z1), self.g(z1));
        [
            p[0] + a6 * g[0],
            p[1] + a6 * g[1],
            p[2] + a6 * g[2],
            p[3] + a6 * g[3],
        ]
    }

    /// The largest |dz4/dz1| (= |tan θ|) along the path with `a6`, sampled at 64 points.
    pub fn max_slope(&self, a6: f64) -> f64 {
        (0..=64)
            .map(|k| {
                let z1 = self.a + (self.b - self.a) * f64::from(k) / 64.0;
                self.z4(z1, a6)[1].abs()
            })
            .fold(0.0, f64::max)
    }

    /// The path-length proxy J(a6) = ∫ (p5' + a6 G')² dz1 over the interval (Simpson, 2000
    /// panels).
    pub fn cost(&self, a6: f64) -> f64 {
        self.integrate(|z| {
            let d = self.p5(z)[1] + a6 * self.g(z)[1];
            d * d
        })
    }

    /// The unconstrained minimiser a6* = −∫p5'G' / ∫G'².
    pub fn best_a6(&self) -> f64 {
        let num = self.integrate(|z| self.p5(z)[1] * self.g(z)[1]);
        let den = self.integrate(|z| self.g(z)[1].powi(2));
        if den > 0.0 {
            -num / den
        } else {
            0.0
        }
    }

    fn integrate(&self, f: impl Fn(f64) -> f64) -> f64 {
        let n = 2000;
        let h = (self.b - self.a) / n as f64;
        let mut sum = f(self.a) + f(self.b);
        for k in 1..n {
            let w = if k % 2 == 1 { 4.0 } else { 2.0 };
            sum += w * f(self.a + h * k as f64);
        }
        sum * h / 3.0
    }
}

/// A disc obstacle moving at constant velocity, seen at the planning instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre now, map frame.
    pub position: (f64, f64),
    /// Velocity, m/s.
    pub velocity: (f64, f64),
    /// Radius, metres.
    pub radius_m: f64,
}

/// The feasible set of a6 for one obstacle: a6 ≤ `upper` (pass above) or a6 ≥ `lower` (pass
/// below); `None` when it cannot collide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Largest a6 passing above.
    pub upper: f64,
    /// Smallest a6 passing below.
    pub lower: f64,
}

/// The time window (τ from the planning instant) in which `z1` can be within `r` of the
/// obstacle's x (time criterion), clipped to [0, horizon].
pub fn time_window(z1: f64, v1: f64, o: &Obstacle, r: f64, horizon: f64) -> Option<(f64, f64)> {
    let rel = v1 - o.velocity.0;
    let (lo, hi) = if rel.abs() < 1e-12 {
        if (z1 - o.position.0).abs() < r {
            (0.0, horizon)
        } else {
            return None;
        }
    } else {
        let t1 = (o.position.0 - z1 - r) / rel;
        let t2 = (o.position.0 - z1 + r) / rel;
        (t1.min(t2), t1.max(t2))
    };
    let (lo, hi) = (lo.max(0.0), hi.min(horizon));
    (lo < hi).then_some((lo, hi))
}

/// The geometric criterion on the window, sampled at `samples` points: the a6 bounds that keep
/// (z1, z4) outside the disc of radius `r` around the obstacle. `z1` moves as `z1k + v1 τ`.
pub fn bounds(
    family: &Family,
    z1k: f64,
    v1: f64,
    o: &Obstacle,
    r: f64,
    window: (f64, f64),
    samples: usize,
) -> Bounds {
    let mut upper = f64::INFINITY;
    let mut lower = f64::NEG_INFINITY;
    for k in 0..samples {
        let tau = window.0 + (window.1 - window.0) * k as f64 / (samples - 1).max(1) as f64;
        let z1 = z1k + v1 * tau;
        let (xi, yi) = (
            o.position.0 + o.velocity.0 * tau,
            o.position.1 + o.velocity.1 * tau,
        );
        let d = r * r - (z1 - xi).powi(2);
        let g = family.g(z1)[0];
        if d < 0.0 || g.abs() < 1e-12 {
            continue;
        }
        let h = family.p5(z1)[0] - yi;
        let sd = d.sqrt();
        upper = upper.min((sd - h) / g);
        lower = lower.max((-sd - h) / g);
    }
    Bounds { upper, lower }
}

/// The a6 to use: the unconstrained minimiser when every obstacle allows it, else the feasible
/// boundary with the lowest cost; `None` when no a6 is feasible.
pub fn choose_a6(family: &Family, constraints: &[Bounds]) -> Option<f64> {
    let feasible = |a: f64| {
        constraints
            .iter()
            .all(|b| a <= b.upper + 1e-15 || a >= b.lower - 1e-15)
    };
    let best = family.best_a6();
    if feasible(best) {
        return Some(best);
    }
    constraints
        .iter()
        .flat_map(|b| [b.upper, b.lower])
        .filter(|a| a.is_finite() && feasible(*a))
        .min_by(|x, y| family.cost(*x).total_cmp(&family.cost(*y)))
}

/// One plan at a re-planning instant: the family from `z` to `goal`, v1, and a6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// The path family.
    pub family: Family,
    /// Forward chained speed.
    pub v1: f64,
    /// The chosen a6.
    pub a6: f64,
}

/// Plans at `t_s` (the time left to the arrival time is `arrival_s − t_s`) among `obstacles`
/// within `sensing_m` of the robot's centre `centre`; the collision radius is
/// `r0 + r_i + l/2` (the (z1, z4) point is l/2 from the centre).
#[allow(clippy::too_many_arguments)]
pub fn plan(
    car: &Car,
    z: Chained,
    goal: Chained,
    t_s: f64,
    arrival_s: f64,
    centre: (f64, f64),
    robot_radius_m: f64,
    obstacles: &[Obstacle],
    sensing_m: f64,
    samples: usize,
) -> Option<Plan> {
    let left = arrival_s - t_s;
    if left <= 1e-9 || goal[0] <= z[0] {
        return None;
    }
    let v1 = (goal[0] - z[0]) / left;
    let family = Family::new(z, goal);
    let constraints: Vec<Bounds> = obstacles
        .iter()
        .filter(|o| (o.position.0 - centre.0).hypot(o.position.1 - centre.1) <= sensing_m)
        .filter_map(|o| {
            let r = robot_radius_m + o.radius_m + car.l / 2.0;
            let w = time_window(z[0], v1, o, r, left)?;
            Some(bounds(&family, z[0], v1, o, r, w, samples))
        })
        .collect();
    let a6 = choose_a6(&family, &constraints)?;
    Some(Plan { family, v1, a6 })
}

impl Plan {
    /// The state and car inputs τ after the planning instant (z1 = z1k + v1 τ).
    pub fn steer(&self, car: &Car, tau: f64) -> (CarState, (f64, f64)) {
        let z1 = self.family.a + self.v1 * tau;
        let z4 = self.family.z4(z1, self.a6);
        let z = [z1, z4[2], z4[1], z4[0]];
        let q = car.from_chained(z);
        let v2 = z4[3] * self.v1;
        (q, car.inputs(q, self.v1, v2))
    }
}

/// What the car navigator asks for this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarCommandOut {
    /// Driving speed ρ·u1, m/s.
    pub speed_mps: f64,
    /// Steering rate u2, rad/s.
    pub steering_rate_radps: f64,
    /// Reached the goal.
    pub done: bool,
    /// No feasible a6 even with the longest arrival time: stopped.
    pub blocked: bool,
}

/// Drives the car along a route to a goal with the analytic method, re-planning every
/// `period_s` among the moving obstacles within `sensing_m`.
///
/// Each plan is made in a frame at the car's current pose whose +x axis points at a sub-goal
/// [`CarNavigator::LOOKAHEAD_M`] ahead on the route (the planner's path, which keeps clear of the
/// static obstacles; without one, the goal itself), so the chained form's |θ| < π/2 holds
/// wherever the route turns. A chosen a6 must keep |θ| within [`CarNavigator::MAX_HEADING_RAD`]
/// of that axis, or the car would loop; when the car itself points further off the axis (a sharp
/// turn, or just after one) it first turns towards it at full lock and reduced speed. The steering
/// angle, which the pose does not carry, is integrated from the commanded rates within
/// `max_steering_rad`.
#[derive(Debug, Clone, PartialEq)]
pub struct CarNavigator {
    car: Car,
    radius_m: f64,
    period_s: f64,
    sensing_m: f64,
    nominal_speed_mps: f64,
    max_steering_rad: f64,
    goal: Option<(f64, f64)>,
    route: Route,
    plan_id: u64,
    plan: Option<(f64, Plan)>,
    /// Turning towards the frame axis: the sign of the steering to hold, and since when.
    turning: Option<(f64, f64)>,
    phi: f64,
    last_s: Option<f64>,
    last_rate: f64,
}

impl CarNavigator {
    /// How far ahead on the route the sub-goal of each plan lies, metres.
    pub const LOOKAHEAD_M: f64 = 2.5;
    /// The nearest the sub-goal may be, metres.
    pub const MIN_LOOKAHEAD_M: f64 = 0.8;
    /// The largest heading off the plan's axis a path may have, radians.
    pub const MAX_HEADING_RAD: f64 = 1.1;

    /// A navigator for `car` (its `rho` is 1: speeds are the driving wheel's ρ·u1).
    pub fn new(
        axle_distance_m: f64,
        radius_m: f64,
        period_s: f64,
        sensing_m: f64,
        nominal_speed_mps: f64,
        max_steering_rad: f64,
    ) -> Self {
        Self {
            car: Car {
                l: axle_distance_m,
                rho: 1.0,
            },
            radius_m,
            period_s,
            sensing_m,
            nominal_speed_mps,
            max_steering_rad,
            goal: None,
            route: Route::default(),
            plan_id: 0,
            plan: None,
            turning: None,
            phi: 0.0,
            last_s: None,
            last_rate: 0.0,
        }
    }

    /// Sets (or clears) the goal; a new goal forgets the old route.
    pub fn set_goal(&mut self, goal: Option<(f64, f64)>) {
        if goal == self.goal {
            return;
        }
        self.goal = goal;
        self.route = Route::default();
        self.plan_id = 0;
        self.plan = None;
        self.turning = None;
    }

    /// The plan whose route is followed (0: none).
    pub fn plan_id(&self) -> u64 {
        self.plan_id
    }

    /// Sets the route to the goal (plan `plan_id`, map-frame points).
    pub fn set_path(&mut self, plan_id: u64, points: &[(f64, f64)]) {
        if plan_id != self.plan_id {
            self.plan_id = plan_id;
            self.route = Route::new(points);
            self.plan = None;
        }
    }

    /// The plan for the next period from `pose` towards `sub` among `obstacles` (map frame),
    /// arriving later (slower) by 20 % steps up to 5 times when no a6 is feasible.
    fn replan(
        &self,
        now_s: f64,
        pose: (f64, f64, f64),
        sub: (f64, f64),
        obstacles: &[Obstacle],
    ) -> Option<Plan> {
        let axis = (sub.1 - pose.1).atan2(sub.0 - pose.0);
        let (s, c) = axis.sin_cos();
        let to_frame = |x: f64, y: f64| {
            let (dx, dy) = (x - pose.0, y - pose.1);
            (c * dx + s * dy, -s * dx + c * dy)
        };
        let seen: Vec<Obstacle> = obstacles
            .iter()
            .map(|o| Obstacle {
                position: to_frame(o.position.0, o.position.1),
                velocity: (
                    c * o.velocity.0 + s * o.velocity.1,
                    -s * o.velocity.0 + c * o.velocity.1,
                ),
                radius_m: o.radius_m,
            })
            .collect();
        let d = (sub.0 - pose.0).hypot(sub.1 - pose.1);
        let z = self
            .car
            .to_chained([0.0, 0.0, wrap(pose.2 - axis), self.phi]);
        let zg = self.car.to_chained([d, 0.0, 0.0, 0.0]);
        let max_slope = Self::MAX_HEADING_RAD.tan();
        (0..=5).find_map(|k| {
            let arrival = now_s + (d / self.nominal_speed_mps.max(1e-3)) * 1.2f64.powi(k);
            let p = plan(
                &self.car,
                z,
                zg,
                now_s,
                arrival.max(now_s + self.period_s),
                (0.0, 0.0),
                self.radius_m,
                &seen,
                self.sensing_m,
                401,
            )?;
            (p.family.max_slope(p.a6) <= max_slope).then_some(p)
        })
    }

    /// The sub-goal: the farthest point of the route within [`Self::LOOKAHEAD_M`] (at least
    /// [`Self::MIN_LOOKAHEAD_M`]) that the car sees in a straight line clear of the laser
    /// `points` by `clear_m`, so it does not cut a corner round an obstacle.
    fn sub_goal(&mut self, here: (f64, f64), points: &[(f64, f64)], clear_m: f64) -> (f64, f64) {
        let (q, _) = self.route.advance(here);
        let clear = |to: (f64, f64)| {
            points
                .iter()
                .all(|&o| crate::route::distance_to_path(o, &[here, to]) >= clear_m)
        };
        let samples = self.route.samples(q, Self::LOOKAHEAD_M, 0.1);
        samples
            .iter()
            .rev()
            .find(|&&c| (c.0 - here.0).hypot(c.1 - here.1) <= Self::MIN_LOOKAHEAD_M || clear(c))
            .copied()
            .unwrap_or_else(|| self.route.ahead_of(q, Self::MIN_LOOKAHEAD_M))
    }

    /// One cycle at `now_s` with the robot at `pose`, moving `obstacles` and laser `points` (map
    /// frame).
    pub fn step(
        &mut self,
        now_s: f64,
        pose: (f64, f64, f64),
        obstacles: &[Obstacle],
        points: &[(f64, f64)],
        tolerance_m: f64,
    ) -> CarCommandOut {
        // Integrate the steering angle the last command produced.
        let dt = self.last_s.map_or(0.0, |t| now_s - t);
        self.phi =
            (self.phi + self.last_rate * dt).clamp(-self.max_steering_rad, self.max_steering_rad);
        self.last_s = Some(now_s);
        let stop = |blocked: bool, done: bool| CarCommandOut {
            speed_mps: 0.0,
            steering_rate_radps: 0.0,
            done,
            blocked,
        };
        let Some(goal) = self.goal else {
            self.last_rate = 0.0;
            return stop(false, false);
        };
        let here = (pose.0, pose.1);
        if (goal.0 - here.0).hypot(goal.1 - here.1) <= tolerance_m {
            self.last_rate = 0.0;
            return stop(false, true);
        }
        let due = match (self.plan.map(|(t0, _)| t0), self.turning) {
            (_, Some((_, t0))) | (Some(t0), _) => now_s - t0 >= self.period_s - 1e-9,
            (None, None) => true,
        };
        if due {
            let sub = if self.route.is_empty() {
                goal
            } else {
                self.sub_goal(here, points, self.radius_m + self.car.l / 2.0)
            };
            let off = wrap(pose.2 - (sub.1 - here.1).atan2(sub.0 - here.0));
            let near = (sub.0 - here.0).hypot(sub.1 - here.1) < 0.6;
            self.turning = None;
            if off.abs() > Self::MAX_HEADING_RAD && !near {
                // Pointing too far off: turn towards the axis first (right when it lies right).
                self.plan = None;
                self.turning = Some((-off.signum(), now_s));
            } else if !(near && self.plan.is_some()) {
                // (Close to the goal the last plan, which ends there, is kept.)
                self.plan = self.replan(now_s, pose, sub, obstacles).map(|p| (now_s, p));
            }
        }
        if let Some((side, _)) = self.turning {
            let target = side * self.max_steering_rad;
            self.last_rate = ((target - self.phi) / self.period_s).clamp(-2.0, 2.0);
            return CarCommandOut {
                speed_mps: 0.5 * self.nominal_speed_mps,
                steering_rate_radps: self.last_rate,
                done: false,
                blocked: false,
            };
        }
        let Some((t0, p)) = self.plan else {
            self.last_rate = 0.0;
            return stop(true, false);
        };
        let (_, (u1, u2)) = p.steer(&self.car, now_s - t0);
        self.last_rate = if u2.is_finite() { u2 } else { 0.0 };
        CarCommandOut {
            speed_mps: if u1.is_finite() { u1 } else { 0.0 },
            steering_rate_radps: self.last_rate,
            done: false,
            blocked: false,
        }
    }
}

#[cfg(test)]
mod tests;
