//! Pure pursuit and the polar goal-reaching controller. Pure.

use strata_interfaces::msg::{Pose2D, Twist2D};

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

/// Curvature to steer from `pose` through the look-ahead point `(x, y)`: κ = 2 y_l / L_d².
pub fn pure_pursuit_curvature(pose: Pose2D, x: f64, y: f64) -> f64 {
    let (dx, dy) = (x - pose.x_m, y - pose.y_m);
    let (c, s) = (pose.theta_rad.cos(), pose.theta_rad.sin());
    let y_l = -s * dx + c * dy;
    let l2 = dx * dx + dy * dy;
    if l2 < 1e-12 {
        0.0
    } else {
        2.0 * y_l / l2
    }
}

/// Gains of the polar controller: v = k_ρ ρ, ω = k_α α + k_β β.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolarGains {
    /// k_ρ > 0.
    pub k_rho: f64,
    /// k_α > k_ρ.
    pub k_alpha: f64,
    /// k_β < 0.
    pub k_beta: f64,
}

impl PolarGains {
    /// The book's gains (3, 8, −1.5).
    pub const BOOK: PolarGains = PolarGains {
        k_rho: 3.0,
        k_alpha: 8.0,
        k_beta: -1.5,
    };

    /// Whether the gains give local exponential stability.
    pub fn stable(&self) -> bool {
        self.k_rho > 0.0 && self.k_beta < 0.0 && self.k_alpha - self.k_rho > 0.0
    }
}

/// (v, ω) driving `pose` to `goal` (position and heading); unsaturated.
pub fn polar_control(pose: Pose2D, goal: Pose2D, k: PolarGains) -> (f64, f64) {
    let (dx, dy) = (goal.x_m - pose.x_m, goal.y_m - pose.y_m);
    let rho = dx.hypot(dy);
    let alpha = wrap(dy.atan2(dx) - pose.theta_rad);
    let beta = wrap(-pose.theta_rad - alpha + goal.theta_rad);
    (k.k_rho * rho, k.k_alpha * alpha + k.k_beta * beta)
}

/// The poses a command `twist` reaches from `from` after each of `n` equal steps over
/// `horizon_s` (exact circular arcs): the local trajectory the command stands for.
pub fn arc(from: Pose2D, twist: Twist2D, horizon_s: f64, n: usize) -> Vec<Pose2D> {
    let (v, w) = (twist.v_mps, twist.omega_radps);
    if !(v.is_finite() && w.is_finite() && horizon_s.is_finite() && horizon_s > 0.0) || n == 0 {
        return Vec::new();
    }
    (1..=n)
        .map(|k| {
            let t = horizon_s * k as f64 / n as f64;
            let th = from.theta_rad + w * t;
            let (dx, dy) = if w.abs() < 1e-9 {
                (v * t * from.theta_rad.cos(), v * t * from.theta_rad.sin())
            } else {
                let r = v / w;
                (
                    r * (th.sin() - from.theta_rad.sin()),
                    -r * (th.cos() - from.theta_rad.cos()),
                )
            };
            Pose2D {
                x_m: from.x_m + dx,
                y_m: from.y_m + dy,
                theta_rad: th,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_f1_pure_pursuit() {
        let k = pure_pursuit_curvature(Pose2D::default(), 2.0, 1.0);
        assert!((k - 0.4).abs() < 1e-12);
        let pose = Pose2D {
            x_m: 1.0,
            y_m: 1.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        let k = pure_pursuit_curvature(pose, 0.0, 3.0);
        assert!((k - 0.4).abs() < 1e-12);
        assert!((0.4 * k - 0.16).abs() < 1e-12, "ω at v = 0.4");
    }

    #[test]
    fn case_f2_polar_controller() {
        let start = Pose2D {
            x_m: -1.0,
            y_m: -1.0,
            theta_rad: 0.0,
        };
        let (v, w) = polar_control(start, Pose2D::default(), PolarGains::BOOK);
        assert!(
            (v - 4.242641).abs() < 1e-6 && (w - 7.461283).abs() < 1e-6,
            "{v} {w}"
        );
        assert!(PolarGains::BOOK.stable());
        let mut p = start;
        let dt = 1e-4;
        let mut rho_at = Vec::new();
        for k in 1..=30_000 {
            let (v, w) = polar_control(p, Pose2D::default(), PolarGains::BOOK);
            p.x_m += v * p.theta_rad.cos() * dt;
            p.y_m += v * p.theta_rad.sin() * dt;
            p.theta_rad += w * dt;
            if k % 10_000 == 0 {
                rho_at.push(p.x_m.hypot(p.y_m));
            }
        }
        for (got, want) in rho_at.iter().zip([0.0779, 0.00399, 2.0e-4]) {
            assert!((got - want).abs() <= 0.05 * want, "{rho_at:?}");
        }
    }

    #[test]
    fn arcs_of_a_command_are_exact() {
        let origin = Pose2D::default();
        let straight = arc(
            origin,
            Twist2D {
                v_mps: 1.0,
                omega_radps: 0.0,
            },
            2.0,
            4,
        );
        let xs: Vec<f64> = straight.iter().map(|p| p.x_m).collect();
        assert_eq!(xs, [0.5, 1.0, 1.5, 2.0]);
        // A quarter circle of radius v/ω = 2/π in 1 s, ending at (r, r) heading π/2.
        let w = std::f64::consts::FRAC_PI_2;
        let quarter = arc(
            origin,
            Twist2D {
                v_mps: 1.0,
                omega_radps: w,
            },
            1.0,
            8,
        );
        let end = quarter[7];
        let r = 1.0 / w;
        assert!(
            (end.x_m - r).abs() < 1e-12 && (end.y_m - r).abs() < 1e-12,
            "{end:?}"
        );
        assert!((end.theta_rad - w).abs() < 1e-12);
        let nan = Twist2D {
            v_mps: f64::NAN,
            omega_radps: 0.0,
        };
        assert!(arc(origin, nan, 1.0, 4).is_empty());
    }
}
