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
    fn at(&self, t_s: f64) -> (f64, f64) {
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
/// normalised objective only; the cost form is the reference scenario's, with static points).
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
    let ((v_lo, v_hi), (w_lo, w_hi)) = window(l, v, w);
    let mut out = Vec::new();
    for &cv in &samples(v_lo, v_hi, l.v_resolution_mps) {
        for &cw in &samples(w_lo, w_hi, l.omega_resolution_radps) {
            let cand = match *objective {
                Objective::Normalised {
                    alpha,
                    beta,
                    gamma,
                    dist_cap_m,
                    heading_after_s,
                } => {
                    let dist = free_arc_length_among(
                        pose, cv, cw, obstacles, movers, l.radius_m, dist_cap_m,
                    );
                    if cv > (2.0 * dist * l.motion.max_decel_mps2).sqrt() + 1e-12 {
                        continue; // cannot brake in time
                    }
                    let q = arc_pose(pose, cv, cw, heading_after_s);
                    let bearing = (goal.1 - q.y_m).atan2(goal.0 - q.x_m);
                    let heading = (std::f64::consts::PI - wrap(bearing - q.theta_rad).abs())
                        / std::f64::consts::PI;
                    let vel = if l.motion.max_speed_mps > 0.0 {
                        cv / l.motion.max_speed_mps
                    } else {
                        0.0
                    };
                    Candidate {
                        v_mps: cv,
                        omega_radps: cw,
                        dist_m: dist,
                        score: alpha * heading + beta * dist / dist_cap_m + gamma * vel,
                    }
                }
                Objective::Cost {
                    goal: kg,
                    speed: ks,
                    obstacle: ko,
                } => {
                    // Predict the horizon at the control period and track the closest approach.
                    let n = (l.horizon_s / l.dt_s).round() as usize;
                    let mut q = pose;
                    let mut min_d = f64::INFINITY;
                    for _ in 0..n {
                        q = Pose2D {
                            theta_rad: q.theta_rad + cw * l.dt_s,
                            ..q
                        };
                        q.x_m += cv * q.theta_rad.cos() * l.dt_s;
                        q.y_m += cv * q.theta_rad.sin() * l.dt_s;
                        for &(ox, oy) in obstacles {
                            min_d = min_d.min((ox - q.x_m).hypot(oy - q.y_m));
                        }
                    }
                    if min_d <= l.radius_m {
                        continue;
                    }
                    let bearing = (goal.1 - q.y_m).atan2(goal.0 - q.x_m);
                    let cost = kg * wrap(bearing - q.theta_rad).abs()
                        + ks * (l.motion.max_speed_mps - cv)
                        + ko / min_d;
                    Candidate {
                        v_mps: cv,
                        omega_radps: cw,
                        dist_m: min_d - l.radius_m,
                        score: -cost,
                    }
                }
            };
            out.push(cand);
        }
    }
    out
}

/// The best candidate, or `None` when none is admissible (stop).
pub fn choose(candidates: &[Candidate]) -> Option<Candidate> {
    candidates
        .iter()
        .copied()
        .max_by(|a, b| a.score.total_cmp(&b.score))
}

#[cfg(test)]
mod tests;
