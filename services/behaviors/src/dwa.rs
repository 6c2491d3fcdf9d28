//! The dynamic window approach (Fox, Burgard & Thrun 1997; Siegwart & Nourbakhsh 2004; docs/local-avoidance.md). Pure.
//!
//! Candidate (v, ω) pairs are sampled in the dynamic window (what the robot can reach within
//! one control period), restricted to admissible ones (the robot can still brake before the
//! first obstacle on the arc), and scored by an [`Objective`].

use strata_core::robot::MotionLimits;
use strata_interfaces::msg::Pose2D;

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// The robot's limits and the sampling of the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DwaLimits {
    /// Speeds and accelerations: the window spans `[−max_reverse_speed, max_speed]` and
    /// `±max_yaw_rate`; it grows by the acceleration limits and shrinks by the braking limit,
    /// which also decides admissibility (stopping before the first obstacle on the arc).
    pub motion: MotionLimits,
    /// Control period: the window spans what is reachable within it, seconds.
    pub dt_s: f64,
    /// Speed sampling step, m/s.
    pub v_resolution_mps: f64,
    /// Yaw-rate sampling step, rad/s.
    pub omega_resolution_radps: f64,
    /// Trajectory horizon, seconds.
    pub horizon_s: f64,
    /// Robot radius, metres.
    pub radius_m: f64,
}

/// How candidates are scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// Fox et al.'s objective, maximised: `α·heading + β·dist + γ·vel`, each normalised to
    /// [0, 1]; heading is measured at the pose after `heading_after_s` on the arc and dist is
    /// the free arc length capped at `dist_cap_m`.
    Normalised {
        /// Weight of the heading term.
        alpha: f64,
        /// Weight of the clearance term.
        beta: f64,
        /// Weight of the velocity term.
        gamma: f64,
        /// Free arc length that counts as fully clear, metres.
        dist_cap_m: f64,
        /// When along the arc the heading is judged, seconds.
        heading_after_s: f64,
    },
    /// The cost form of the classic reference scenario (minimised): `goal·|heading error at
    /// the horizon| + speed·(v_max − v) + obstacle/min distance`, infinite on contact.
    Cost {
        /// Heading gain.
        goal: f64,
        /// Speed gain.
        speed: f64,
        /// Obstacle gain.
        obstacle: f64,
    },
}

/// A scored candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Speed, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s.
    pub omega_radps: f64,
    /// Free arc length before contact (capped), metres.
    pub dist_m: f64,
    /// Score (higher is better for both objectives: costs are negated).
    pub score: f64,
}

/// The pose after travelling `t_s` on the arc (v, ω) from `p`.
pub fn arc_pose(p: Pose2D, v: f64, w: f64, t_s: f64) -> Pose2D {
    if w.abs() < 1e-12 {
        Pose2D {
            x_m: p.x_m + v * t_s * p.theta_rad.cos(),
            y_m: p.y_m + v * t_s * p.theta_rad.sin(),
            theta_rad: p.theta_rad,
        }
    } else {
        let th = p.theta_rad + w * t_s;
        Pose2D {
            x_m: p.x_m + v / w * (th.sin() - p.theta_rad.sin()),
            y_m: p.y_m - v / w * (th.cos() - p.theta_rad.cos()),
            theta_rad: th,
        }
    }
}

/// A moving disc obstacle, predicted at constant velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingDisc {
    /// Centre now, map frame.
    pub position: (f64, f64),
    /// Velocity, m/s.
    pub velocity: (f64, f64),
    /// Radius, metres.
    pub radius_m: f64,
}

impl MovingDisc {
    /// Where its velocity takes its centre in `t_s` seconds.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        (
            self.position.0 + self.velocity.0 * t_s,
            self.position.1 + self.velocity.1 * t_s,
        )
    }
}

/// Arc length from `p` along (v, ω) until the centre comes within `radius` of an obstacle
/// point, or `cap` if it does not within the cap.
pub fn free_arc_length(
    p: Pose2D,
    v: f64,
    w: f64,
    obstacles: &[(f64, f64)],
    radius: f64,
    cap: f64,
) -> f64 {
    free_arc_length_among(p, v, w, obstacles, &[], radius, cap)
}

/// [`free_arc_length`] among static points and `movers` predicted along the arc's timing (the
/// robot reaches arc length s at s / |v|).
pub fn free_arc_length_among(
    p: Pose2D,
    v: f64,
    w: f64,
    obstacles: &[(f64, f64)],
    movers: &[MovingDisc],
    radius: f64,
    cap: f64,
) -> f64 {
    let speed = v.abs();
    if speed < 1e-9 {
        // Turning in place never moves the centre.
        let clear = obstacles
            .iter()
            .all(|&(x, y)| (x - p.x_m).hypot(y - p.y_m) > radius)
            && movers.iter().all(|m| {
                let (x, y) = m.at(0.0);
                (x - p.x_m).hypot(y - p.y_m) > radius + m.radius_m
            });
        return if clear { cap } else { 0.0 };
    }
    let hit = |s: f64| {
        let t = s / speed;
        let q = arc_pose(p, v, w, t);
        obstacles
            .iter()
            .any(|&(x, y)| (x - q.x_m).hypot(y - q.y_m) <= radius)
            || movers.iter().any(|m| {
                let (x, y) = m.at(t);
                (x - q.x_m).hypot(y - q.y_m) <= radius + m.radius_m
            })
    };
    if hit(0.0) {
        return 0.0;
    }
    let step = (radius / 4.0).clamp(1e-3, 0.05);
    let mut s = 0.0;
    while s < cap {
        let next = (s + step).min(cap);
        if hit(next) {
            // Bisect to 1e-6 m.
            let (mut lo, mut hi) = (s, next);
            while hi - lo > 1e-6 {
                let mid = (lo + hi) / 2.0;
                if hit(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return hi;
        }
        s = next;
    }
    cap
}

fn samples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step + 1e-9).floor() as usize;
    (0..=n).map(|k| lo + k as f64 * step).collect()
}

/// The dynamic window around the current (v, ω), clipped to the limits.
pub fn window(l: &DwaLimits, v: f64, w: f64) -> ((f64, f64), (f64, f64)) {
    (
        (
            (v - l.motion.max_decel_mps2 * l.dt_s).max(-l.motion.max_reverse_speed_mps),
            (v + l.motion.max_accel_mps2 * l.dt_s).min(l.motion.max_speed_mps),
        ),
        (
            (w - l.motion.max_yaw_accel_radps2 * l.dt_s).max(-l.motion.max_yaw_rate_radps),
            (w + l.motion.max_yaw_accel_radps2 * l.dt_s).min(l.motion.max_yaw_rate_radps),
        ),
    )
}

/// The sampled speeds and yaw rates of the window around (v, ω).
fn window_samples(l: &DwaLimits, v: f64, w: f64) -> (Vec<f64>, Vec<f64>) {
    let ((v_lo, v_hi), (w_lo, w_hi)) = window(l, v, w);
    (
        samples(v_lo, v_hi, l.v_resolution_mps),
        samples(w_lo, w_hi, l.omega_resolution_radps),
    )
}

/// Every admissible candidate in the window, scored.
pub fn evaluate(
    l: &DwaLimits,
    objective: &Objective,
    pose: Pose2D,
    v: f64,
    w: f64,
    goal: (f64, f64),
    obstacles: &[(f64, f64)],
) -> Vec<Candidate> {
    evaluate_among(l, objective, pose, v, w, goal, obstacles, &[])
}

/// [`evaluate`] with moving obstacles predicted at constant velocity (clearance of the
/// normalised objective only; the cost form is the reference scenario's, with static points:
/// see [`evaluate_cost`]).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_among(
    l: &DwaLimits,
    objective: &Objective,
    pose: Pose2D,
    v: f64,
    w: f64,
    goal: (f64, f64),
    obstacles: &[(f64, f64)],
    movers: &[MovingDisc],
) -> Vec<Candidate> {
    let (alpha, beta, gamma, dist_cap_m, heading_after_s) = match *objective {
        Objective::Normalised {
            alpha,
            beta,
            gamma,
            dist_cap_m,
            heading_after_s,
        } => (alpha, beta, gamma, dist_cap_m, heading_after_s),
        Objective::Cost {
            goal: kg,
            speed: ks,
            obstacle: ko,
        } => return evaluate_cost(l, [kg, ks, ko], pose, v, w, goal, obstacles),
    };
    let (speeds, rates) = window_samples(l, v, w);
    let mut out = Vec::new();
    for &cv in &speeds {
        for &cw in &rates {
            let dist =
                free_arc_length_among(pose, cv, cw, obstacles, movers, l.radius_m, dist_cap_m);
            if cv > (2.0 * dist * l.motion.max_decel_mps2).sqrt() + 1e-12 {
                continue; // cannot brake in time
            }
            let q = arc_pose(pose, cv, cw, heading_after_s);
            let bearing = (goal.1 - q.y_m).atan2(goal.0 - q.x_m);
            let heading =
                (std::f64::consts::PI - wrap(bearing - q.theta_rad).abs()) / std::f64::consts::PI;
            let vel = if l.motion.max_speed_mps > 0.0 {
                cv / l.motion.max_speed_mps
            } else {
                0.0
            };
            out.push(Candidate {
                v_mps: cv,
                omega_radps: cw,
                dist_m: dist,
                score: alpha * heading + beta * dist / dist_cap_m + gamma * vel,
            });
        }
    }
    out
}

/// The cost form's score of one predicted trajectory: `end` its last pose, `min_d` its closest
/// approach to an obstacle point; `None` on contact.
fn cost_candidate(
    l: &DwaLimits,
    [kg, ks, ko]: [f64; 3],
    (cv, cw): (f64, f64),
    end: Pose2D,
    min_d: f64,
    goal: (f64, f64),
) -> Option<Candidate> {
    if min_d <= l.radius_m {
        return None;
    }
    let bearing = (goal.1 - end.y_m).atan2(goal.0 - end.x_m);
    let cost =
        kg * wrap(bearing - end.theta_rad).abs() + ks * (l.motion.max_speed_mps - cv) + ko / min_d;
    Some(Candidate {
        v_mps: cv,
        omega_radps: cw,
        dist_m: min_d - l.radius_m,
        score: -cost,
    })
}

/// The cost form of the reference scenario, evaluated as it is written: each candidate's
/// horizon is integrated at the control period (heading first, then position) and every
/// predicted position is measured against every obstacle point. [`evaluate_cost`] gives the
/// same candidates faster; this is its yardstick (tests and `strata bench dwa`).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_cost_plain(
    l: &DwaLimits,
    gains: [f64; 3],
    pose: Pose2D,
    v: f64,
    w: f64,
    goal: (f64, f64),
    obstacles: &[(f64, f64)],
) -> Vec<Candidate> {
    let (speeds, rates) = window_samples(l, v, w);
    let n = (l.horizon_s / l.dt_s).round() as usize;
    let mut out = Vec::new();
    for &cv in &speeds {
        for &cw in &rates {
            let mut q = pose;
            let mut min_d = f64::INFINITY;
            for _ in 0..n {
                q.theta_rad += cw * l.dt_s;
                q.x_m += cv * q.theta_rad.cos() * l.dt_s;
                q.y_m += cv * q.theta_rad.sin() * l.dt_s;
                for &(ox, oy) in obstacles {
                    min_d = min_d.min((ox - q.x_m).hypot(oy - q.y_m));
                }
            }
            out.extend(cost_candidate(l, gains, (cv, cw), q, min_d, goal));
        }
    }
    out
}

/// The cost form of the reference scenario (see [`Objective::Cost`]; `gains` are its goal,
/// speed and obstacle gains), with the candidates and order of [`evaluate_cost_plain`] and
/// the same scores to rounding, in a fraction of the time:
/// - a candidate's positions over the horizon are `pose + v · U_k`, where `U_k` depends on the
///   yaw rate alone: the headings, their sines and cosines, are computed once per yaw rate (by
///   rotation, one `sin_cos` per yaw rate) and shared by every speed;
/// - the closest approach skips every obstacle point and group of positions that a bound
///   proves farther than the closest pair found so far ([`closest_approach`]): the obstacles are
///   sorted by their distance from the pose once per cycle, the groups' radii at unit speed
///   computed once per yaw rate, and the closest pair of each candidate is where the next one's
///   search starts.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_cost(
    l: &DwaLimits,
    gains: [f64; 3],
    pose: Pose2D,
    v: f64,
    w: f64,
    goal: (f64, f64),
    obstacles: &[(f64, f64)],
) -> Vec<Candidate> {
    let (speeds, rates) = window_samples(l, v, w);
    let n = (l.horizon_s / l.dt_s).round() as usize;
    // Per yaw rate: the unit-speed displacements U_1..U_n and the final heading.
    let mut unit = vec![(0.0, 0.0); rates.len() * n];
    let mut heading = Vec::with_capacity(rates.len());
    for (i, &cw) in rates.iter().enumerate() {
        let step = cw * l.dt_s;
        let (ds, dc) = step.sin_cos();
        let (mut s, mut c) = (pose.theta_rad + step).sin_cos();
        let (mut ux, mut uy) = (0.0, 0.0);
        let mut th = pose.theta_rad;
        for u in &mut unit[i * n..(i + 1) * n] {
            th += step;
            ux += c * l.dt_s;
            uy += s * l.dt_s;
            *u = (ux, uy);
            (c, s) = (c * dc - s * ds, s * dc + c * ds);
        }
        heading.push(th);
    }
    // Per yaw rate and group of positions, the group's radius at unit speed: positions scale
    // with the speed, so a candidate's group radii are these times |v|.
    let groups = n.div_ceil(GROUP);
    let mut unit_radii = Vec::with_capacity(rates.len() * groups);
    for i in 0..rates.len() {
        unit_radii.extend(group_radii(&unit[i * n..(i + 1) * n]));
    }
    let mut points = vec![(0.0, 0.0); n];
    let mut out = Vec::with_capacity(speeds.len() * rates.len());
    let sorted = by_distance((pose.x_m, pose.y_m), obstacles);
    // The closest pair of the candidate before: neighbouring yaw rates' horizons nearly
    // coincide, so it is a tight first bound for the next one.
    let mut hint = None;
    for &cv in &speeds {
        // Every step moves |v|·Δt: no position is farther from the pose than the horizon's run.
        let reach = grown(cv.abs() * l.dt_s * n as f64);
        for (i, &cw) in rates.iter().enumerate() {
            for (q, u) in points.iter_mut().zip(&unit[i * n..(i + 1) * n]) {
                *q = (pose.x_m + cv * u.0, pose.y_m + cv * u.1);
            }
            let radii = &unit_radii[i * groups..(i + 1) * groups];
            let (min_d, pair) = closest_approach_sorted(
                &points,
                (radii, cv.abs()),
                &sorted,
                reach,
                l.radius_m,
                hint,
            );
            hint = pair;
            let end = match points.last() {
                Some(&(x_m, y_m)) => Pose2D {
                    x_m,
                    y_m,
                    theta_rad: heading[i],
                },
                None => pose,
            };
            out.extend(cost_candidate(l, gains, (cv, cw), end, min_d, goal));
        }
    }
    out
}

/// Points per group in [`closest_approach`].
const GROUP: usize = 10;

fn d2(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (a.0 - b.0, a.1 - b.1);
    dx * dx + dy * dy
}

/// The least distance between any of `points` and any of `obstacles` (infinite when either is
/// empty), as the pairwise minimum gives it (to rounding); or, as soon as one pair is within
/// `floor`, that pair's distance (the caller only needs to know there is contact).
///
/// The obstacles are taken nearest first from the first point, and the points in groups of
/// [`GROUP`] consecutive ones, each bounded by a disc round its middle point; see
/// [`closest_approach_sorted`].
pub fn closest_approach(points: &[(f64, f64)], obstacles: &[(f64, f64)], floor: f64) -> f64 {
    let Some(&origin) = points.first() else {
        return f64::INFINITY;
    };
    let reach = points
        .iter()
        .map(|&p| d2(p, origin))
        .fold(0.0, f64::max)
        .sqrt();
    let radii: Vec<f64> = group_radii(points).collect();
    let sorted = by_distance(origin, obstacles);
    closest_approach_sorted(points, (&radii, 1.0), &sorted, grown(reach), floor, None).0
}

/// The radius of each group of [`GROUP`] consecutive points round its middle point.
fn group_radii(points: &[(f64, f64)]) -> impl Iterator<Item = f64> + '_ {
    points.chunks(GROUP).map(|g| {
        let c = g[g.len() / 2];
        g.iter().map(|&p| d2(p, c)).fold(0.0, f64::max).sqrt()
    })
}

/// A distance bound grown by a hair, so that rounding never makes a lower bound too high.
fn grown(d: f64) -> f64 {
    d * (1.0 + 1e-9) + 1e-12
}

/// `obstacles` with their distances from `origin`, nearest first.
fn by_distance(origin: (f64, f64), obstacles: &[(f64, f64)]) -> Vec<((f64, f64), f64)> {
    let mut v: Vec<((f64, f64), f64)> = obstacles
        .iter()
        .map(|&o| (o, d2(o, origin).sqrt()))
        .collect();
    v.sort_by(|a, b| a.1.total_cmp(&b.1));
    v
}

/// [`closest_approach`] with the obstacles given nearest first from an origin that every one
/// of `points` lies within `reach` of, with their distances from it, and each group's radius
/// round its middle point (`radii`: radii and a scale to multiply them by, their product no
/// smaller than the true ones but for rounding, which is allowed for). Two bounds skip work that
/// cannot beat the closest pair found so far: an obstacle farther from the origin than that
/// plus `reach` ends the list, and a group is measured against an obstacle only when its disc's
/// distance is no farther. The closest pair found so far starts at `hint` (a point's and an
/// obstacle's index, e.g. the closest pair of a similar set of points) or else at the closest
/// pair of any group's middle point. Also returns the closest pair found, for the next hint.
fn closest_approach_sorted(
    points: &[(f64, f64)],
    (radii, scale): (&[f64], f64),
    obstacles: &[((f64, f64), f64)],
    reach: f64,
    floor: f64,
    hint: Option<(usize, usize)>,
) -> (f64, Option<(usize, usize)>) {
    let centre = |g: &[(f64, f64)]| g[g.len() / 2];
    let mut best2 = f64::INFINITY;
    let mut best = f64::INFINITY;
    let mut pair = None;
    match hint.filter(|&(p, o)| p < points.len() && o < obstacles.len()) {
        Some((p, o)) => {
            best2 = d2(points[p], obstacles[o].0);
            best = best2.sqrt();
            pair = Some((p, o));
        }
        None => {
            for (k, g) in points.chunks(GROUP).enumerate() {
                let c = centre(g);
                for (j, &(o, r)) in obstacles.iter().enumerate() {
                    if r - reach > best {
                        break;
                    }
                    let d = d2(c, o);
                    if d < best2 {
                        best2 = d;
                        best = d.sqrt();
                        pair = Some((k * GROUP + g.len() / 2, j));
                    }
                }
            }
        }
    }
    for ((k, g), &radius) in points.chunks(GROUP).enumerate().zip(radii) {
        if best <= floor {
            break;
        }
        let radius = grown(scale * radius);
        let c = centre(g);
        for (j, &(o, r)) in obstacles.iter().enumerate() {
            if r - reach > best {
                break;
            }
            let within = best + radius;
            if d2(c, o) > within * within {
                continue;
            }
            for (m, &p) in g.iter().enumerate() {
                let d = d2(p, o);
                if d < best2 {
                    best2 = d;
                    best = d.sqrt();
                    pair = Some((k * GROUP + m, j));
                }
            }
        }
    }
    (best, pair)
}

/// The best candidate, or `None` when none is admissible (stop).
pub fn choose(candidates: &[Candidate]) -> Option<Candidate> {
    candidates
        .iter()
        .copied()
        .max_by(|a, b| a.score.total_cmp(&b.score))
}

/// The classic reference scenario of the dynamic window approach, as PythonRobotics'
/// `dynamic_window_approach.py` sets it up: a disc robot of radius 1 m from (0, 0) heading
/// π/8 to (10, 10) among 15 point obstacles, with the cost form of the objective. It is the
/// yardstick of `strata bench dwa` and of the tests that hold [`evaluate_cost`] to
/// [`evaluate_cost_plain`].
pub mod reference {
    use super::{Candidate, DwaLimits};
    use strata_core::robot::MotionLimits;
    use strata_interfaces::msg::Pose2D;

    /// The obstacle points.
    pub const OBSTACLES: [(f64, f64); 15] = [
        (-1.0, -1.0),
        (0.0, 2.0),
        (4.0, 2.0),
        (5.0, 4.0),
        (5.0, 5.0),
        (5.0, 6.0),
        (5.0, 9.0),
        (8.0, 9.0),
        (7.0, 9.0),
        (8.0, 10.0),
        (9.0, 11.0),
        (12.0, 13.0),
        (12.0, 12.0),
        (15.0, 15.0),
        (13.0, 13.0),
    ];

    /// The goal; it is reached within 1 m.
    pub const GOAL: (f64, f64) = (10.0, 10.0);

    /// The cost form's goal, speed and obstacle gains.
    pub const GAINS: [f64; 3] = [0.15, 1.0, 1.0];

    /// At most this many control cycles (200 s).
    pub const MAX_CYCLES: usize = 2000;

    /// The robot and the window's sampling.
    pub fn limits() -> DwaLimits {
        DwaLimits {
            motion: MotionLimits {
                max_speed_mps: 1.0,
                max_reverse_speed_mps: 0.5,
                max_yaw_rate_radps: 40f64.to_radians(),
                max_accel_mps2: 0.2,
                max_decel_mps2: 0.2,
                max_yaw_accel_radps2: 40f64.to_radians(),
            },
            dt_s: 0.1,
            v_resolution_mps: 0.01,
            omega_resolution_radps: 0.1f64.to_radians(),
            horizon_s: 3.0,
            radius_m: 1.0,
        }
    }

    /// Where the robot starts.
    pub fn start() -> Pose2D {
        Pose2D {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: std::f64::consts::FRAC_PI_8,
        }
    }

    /// An evaluation of the window: limits, gains, pose, current (v, ω), goal, obstacles.
    pub type Evaluate =
        fn(&DwaLimits, [f64; 3], Pose2D, f64, f64, (f64, f64), &[(f64, f64)]) -> Vec<Candidate>;

    /// One control cycle.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Cycle {
        /// The command chosen, m/s and rad/s.
        pub command: (f64, f64),
        /// The pose it drove to.
        pub pose: Pose2D,
        /// Wall time the evaluation and choice took, nanoseconds.
        pub compute_ns: u64,
    }

    /// A whole run.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Run {
        /// Every cycle.
        pub cycles: Vec<Cycle>,
        /// The goal was reached.
        pub reached: bool,
        /// Deployment time to the goal (or to the last cycle), seconds.
        pub time_s: f64,
        /// Distance driven, metres.
        pub path_length_m: f64,
        /// Closest approach of the robot's rim to an obstacle point, metres.
        pub closest_m: f64,
    }

    /// Drives the scenario with `evaluate`, each cycle advancing the robot by the control
    /// period on the chosen command (the reference's rule against standing still facing an
    /// obstacle included: it then turns). `clock_ns` times each evaluation (a monotonic clock in
    /// nanoseconds; the algorithm reads no clock itself).
    pub fn run(evaluate: Evaluate, clock_ns: fn() -> u64) -> Run {
        let l = limits();
        let mut pose = start();
        let (mut v, mut w) = (0.0f64, 0.0f64);
        let mut out = Run {
            cycles: Vec::new(),
            reached: false,
            time_s: 0.0,
            path_length_m: 0.0,
            closest_m: f64::INFINITY,
        };
        for _ in 0..MAX_CYCLES {
            let t0 = clock_ns();
            let candidates = evaluate(&l, GAINS, pose, v, w, GOAL, &OBSTACLES);
            let best = super::choose(&candidates);
            let compute_ns = clock_ns().saturating_sub(t0);
            (v, w) = match best {
                Some(c) if c.v_mps.abs() < 1e-3 && v.abs() < 1e-3 => {
                    (c.v_mps, -l.motion.max_yaw_accel_radps2 * l.dt_s)
                }
                Some(c) => (c.v_mps, c.omega_radps),
                None => (0.0, 0.0),
            };
            pose.theta_rad += w * l.dt_s;
            let (dx, dy) = (
                v * pose.theta_rad.cos() * l.dt_s,
                v * pose.theta_rad.sin() * l.dt_s,
            );
            pose.x_m += dx;
            pose.y_m += dy;
            out.path_length_m += dx.hypot(dy);
            out.time_s += l.dt_s;
            for &(ox, oy) in &OBSTACLES {
                out.closest_m = out
                    .closest_m
                    .min((ox - pose.x_m).hypot(oy - pose.y_m) - l.radius_m);
            }
            out.cycles.push(Cycle {
                command: (v, w),
                pose,
                compute_ns,
            });
            if (GOAL.0 - pose.x_m).hypot(GOAL.1 - pose.y_m) <= 1.0 {
                out.reached = true;
                break;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests;
