//! The odometry motion model, sampled (*Probabilistic Robotics*, Table 5.6): the relative motion
//! between two odometry poses as a rotation, a translation and a rotation, each perturbed by
//! zero-mean noise whose variance grows with the motion (`alpha1`–`alpha4`, the variance form Nav2's
//! AMCL uses).

use rand::Rng;
use rand_distr::{Distribution, Normal};
use strata_interfaces::msg::Pose2D;

use crate::frames::wrap;

/// Below this translation (metres) the first rotation is taken as 0, so a turn on the spot is
/// not read as a rotation towards a point a hair away.
pub const MIN_TRANSLATION_M: f64 = 0.01;

/// The noise parameters (Nav2's names and meanings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryNoise {
    /// Rotation noise from rotation.
    pub alpha1: f64,
    /// Rotation noise from translation.
    pub alpha2: f64,
    /// Translation noise from translation.
    pub alpha3: f64,
    /// Translation noise from rotation.
    pub alpha4: f64,
}

/// The motion between two odometry poses: rotate, translate, rotate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryDelta {
    /// First rotation, radians.
    pub rot1: f64,
    /// Translation, metres.
    pub trans: f64,
    /// Second rotation, radians.
    pub rot2: f64,
}

impl OdometryDelta {
    /// The motion from odometry pose `from` to `to`.
    pub fn between(from: Pose2D, to: Pose2D) -> Self {
        let (dx, dy) = (to.x_m - from.x_m, to.y_m - from.y_m);
        let trans = dx.hypot(dy);
        let rot1 = if trans < MIN_TRANSLATION_M {
            0.0
        } else {
            wrap(dy.atan2(dx) - from.theta_rad)
        };
        let rot2 = wrap(to.theta_rad - from.theta_rad - rot1);
        Self { rot1, trans, rot2 }
    }

    /// The total heading change, radians.
    pub fn turn(&self) -> f64 {
        wrap(self.rot1 + self.rot2)
    }
}

/// A rotation's size for the noise: a robot backing up turns by π to face its motion, which
/// is no rotation at all (Nav2 does the same).
pub fn rotation_size(rot: f64) -> f64 {
    rot.abs().min(wrap(rot - std::f64::consts::PI).abs())
}

fn sample(rng: &mut impl Rng, variance: f64) -> f64 {
    if variance > 0.0 && variance.is_finite() {
        Normal::new(0.0, variance.sqrt()).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}

impl OdometryNoise {
    /// `pose` moved by `delta` with sampled noise.
    pub fn sample(&self, pose: Pose2D, delta: &OdometryDelta, rng: &mut impl Rng) -> Pose2D {
        let (r1, r2) = (rotation_size(delta.rot1), rotation_size(delta.rot2));
        let t = delta.trans;
        let rot1 = delta.rot1 - sample(rng, self.alpha1 * r1 * r1 + self.alpha2 * t * t);
        let trans = t - sample(
            rng,
            self.alpha3 * t * t + self.alpha4 * r1 * r1 + self.alpha4 * r2 * r2,
        );
        let rot2 = delta.rot2 - sample(rng, self.alpha1 * r2 * r2 + self.alpha2 * t * t);
        let heading = pose.theta_rad + rot1;
        Pose2D {
            x_m: pose.x_m + trans * heading.cos(),
            y_m: pose.y_m + trans * heading.sin(),
            theta_rad: wrap(heading + rot2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const QUIET: OdometryNoise = OdometryNoise {
        alpha1: 0.0,
        alpha2: 0.0,
        alpha3: 0.0,
        alpha4: 0.0,
    };

    #[test]
    fn without_noise_a_particle_moves_exactly_as_the_odometry() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let (a, b) = (
            Pose2D {
                x_m: 1.0,
                y_m: 1.0,
                theta_rad: 0.0,
            },
            Pose2D {
                x_m: 2.0,
                y_m: 2.0,
                theta_rad: 1.0,
            },
        );
        let d = OdometryDelta::between(a, b);
        // δrot1 = atan2(1, 1) − 0 = π/4, δtrans = √2, δrot2 = 1 − π/4.
        assert!((d.rot1 - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!((d.trans - 2f64.sqrt()).abs() < 1e-12);
        assert!((d.rot2 - (1.0 - std::f64::consts::FRAC_PI_4)).abs() < 1e-12);
        // The same motion from another pose: (0, 0, π/2) goes to (−1, 1, π/2 + 1).
        let p = QUIET.sample(
            Pose2D {
                x_m: 0.0,
                y_m: 0.0,
                theta_rad: std::f64::consts::FRAC_PI_2,
            },
            &d,
            &mut rng,
        );
        assert!((p.x_m + 1.0).abs() < 1e-12 && (p.y_m - 1.0).abs() < 1e-12);
        assert!((p.theta_rad - (std::f64::consts::FRAC_PI_2 + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn a_turn_on_the_spot_is_no_translation_and_backing_up_no_rotation_noise() {
        let a = Pose2D::default();
        let spin = OdometryDelta::between(
            a,
            Pose2D {
                x_m: 0.001,
                y_m: 0.0,
                theta_rad: 0.5,
            },
        );
        assert_eq!(spin.rot1, 0.0);
        assert!((spin.rot2 - 0.5).abs() < 1e-12);
        let back = OdometryDelta::between(
            a,
            Pose2D {
                x_m: -0.5,
                y_m: 0.0,
                theta_rad: 0.0,
            },
        );
        assert!((back.rot1.abs() - std::f64::consts::PI).abs() < 1e-12);
        assert!(rotation_size(back.rot1) < 1e-12 && rotation_size(back.rot2) < 1e-12);
    }

    #[test]
    fn the_spread_grows_with_the_motion_as_the_variances_say() {
        // alpha3 = 0.04 alone: the translation's standard deviation is 0.2 × 1 m.
        let noise = OdometryNoise {
            alpha3: 0.04,
            ..QUIET
        };
        let d = OdometryDelta::between(
            Pose2D::default(),
            Pose2D {
                x_m: 1.0,
                y_m: 0.0,
                theta_rad: 0.0,
            },
        );
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let xs: Vec<f64> = (0..20000)
            .map(|_| noise.sample(Pose2D::default(), &d, &mut rng).x_m)
            .collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((mean - 1.0).abs() < 0.01, "{mean}");
        assert!((sd - 0.2).abs() < 0.01, "{sd}");
    }
}
