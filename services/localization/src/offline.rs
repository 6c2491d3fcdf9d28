//! Localization on a recorded log (`strata localize run`): the same [`Localizer`] as the
//! process, fed the log's odometry and scans in stamp order, one estimate per scan.
//!
//! Pure: a log in, estimates out. [`perturb`] makes the odometry a real robot would have had
//! from a log's true poses (a seeded systematic scale error plus noise), for tests against
//! corrected logs, whose odometry fields are the corrected poses too.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use strata_interfaces::msg::Pose2D;

use crate::frames::{compose, correction, inverse, wrap};
use crate::localizer::{Localizer, OdomSample};
use crate::mcl::ScanView;

/// One scan of a log, with the odometry at its stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Stamp, nanoseconds.
    pub stamp_ns: u64,
    /// First beam's angle, radians.
    pub angle_min_rad: f64,
    /// Angle between beams, radians.
    pub angle_increment_rad: f64,
    /// Shortest valid range, metres.
    pub range_min_m: f64,
    /// The laser's maximum, metres.
    pub range_max_m: f64,
    /// Ranges, metres.
    pub ranges_m: Vec<f32>,
    /// The laser's pose on the robot.
    pub mount: Pose2D,
    /// The true pose, when the log has one (a corrected log, a recording's ground truth).
    pub truth: Option<Pose2D>,
}

impl Scan {
    /// The scan as the filter reads it.
    pub fn view(&self) -> ScanView<'_> {
        ScanView {
            ranges_m: &self.ranges_m,
            angle_min_rad: self.angle_min_rad,
            angle_increment_rad: self.angle_increment_rad,
            range_min_m: self.range_min_m,
            range_max_m: self.range_max_m,
            mount: self.mount,
        }
    }
}

/// A log as the localizer reads it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Log {
    /// Odometry samples (`odom → base_link`), stamp order.
    pub odometry: Vec<(u64, Pose2D)>,
    /// Scans, stamp order.
    pub scans: Vec<Scan>,
}

impl Log {
    /// Checks that there is something to localize on.
    pub fn validate(&self) -> Result<(), String> {
        if self.scans.is_empty() {
            return Err("the log has no laser scans".into());
        }
        if self.odometry.is_empty() {
            return Err("the log has no odometry".into());
        }
        Ok(())
    }
}

/// One estimate, at one scan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// The scan's stamp, seconds.
    pub stamp_s: f64,
    /// Map pose x, metres.
    pub x_m: f64,
    /// Map pose y, metres.
    pub y_m: f64,
    /// Map heading, radians.
    pub theta_rad: f64,
    /// The localizer's state.
    pub state: &'static str,
    /// Position error against the true pose, metres (with the truth only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_m: Option<f64>,
    /// Heading error against the true pose, radians (with the truth only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_error_rad: Option<f64>,
    /// The odometry alone's position error, started at the same pose (with the truth only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub odom_error_m: Option<f64>,
}

/// A log's odometry, fed to a localizer in stamp order, with the distance travelled.
#[derive(Debug)]
pub struct OdometryFeed<'a> {
    odometry: &'a [(u64, Pose2D)],
    next: usize,
    distance_m: f64,
}

impl<'a> OdometryFeed<'a> {
    /// The feed of `log`'s odometry, none given yet.
    pub fn new(log: &'a Log) -> Self {
        Self {
            odometry: &log.odometry,
            next: 0,
            distance_m: 0.0,
        }
    }

    /// Gives `localizer` every sample stamped at or before `stamp_ns` not given yet.
    pub fn until(&mut self, localizer: &mut Localizer, stamp_ns: u64) {
        while let Some(&(stamp, pose)) = self.odometry.get(self.next) {
            if stamp > stamp_ns {
                break;
            }
            if let Some(&(_, p)) = self.next.checked_sub(1).and_then(|i| self.odometry.get(i)) {
                self.distance_m += (pose.x_m - p.x_m).hypot(pose.y_m - p.y_m);
            }
            self.next += 1;
            localizer.odometry(OdomSample {
                stamp_ns: stamp,
                seq: self.next as u64,
                pose,
                distance_m: self.distance_m,
            });
        }
    }
}

/// Runs `localizer` over `log`: odometry up to each scan's stamp, then the scan. `start` is
/// where the odometry-only comparison starts (the initial pose, or the first true pose).
pub fn run(localizer: &mut Localizer, log: &Log, start: Option<Pose2D>) -> Vec<Estimate> {
    let mut out = Vec::with_capacity(log.scans.len());
    let mut feed = OdometryFeed::new(log);
    let start = start.or_else(|| log.scans.iter().find_map(|s| s.truth));
    let odom_start = start.and_then(|s| log.odometry.first().map(|(_, o)| correction(s, *o)));
    for scan in &log.scans {
        feed.until(localizer, scan.stamp_ns);
        localizer.scan(scan.stamp_ns, &scan.view());
        let Some(pose) = localizer.pose_at(scan.stamp_ns) else {
            continue;
        };
        let status = localizer.status(scan.stamp_ns);
        let odom_only = match (odom_start, localizer.odom_at(scan.stamp_ns)) {
            (Some(c), Some(o)) => Some(compose(c, o)),
            _ => None,
        };
        let error = |p: Pose2D, t: Pose2D| (p.x_m - t.x_m).hypot(p.y_m - t.y_m);
        out.push(Estimate {
            stamp_s: scan.stamp_ns as f64 * 1e-9,
            x_m: pose.x_m,
            y_m: pose.y_m,
            theta_rad: pose.theta_rad,
            state: status.state.name(),
            error_m: scan.truth.map(|t| error(pose, t)),
            heading_error_rad: scan.truth.map(|t| wrap(pose.theta_rad - t.theta_rad).abs()),
            odom_error_m: scan.truth.zip(odom_only).map(|(t, o)| error(o, t)),
        });
    }
    out
}

/// The systematic errors [`perturb`] drew.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Perturbation {
    /// Translation scale error: each step's length is multiplied by 1 + this.
    pub translation_scale: f64,
    /// Rotation scale error: each step's turn is multiplied by 1 + this.
    pub rotation_scale: f64,
    /// Standard deviation of the noise on a step's length, per metre of it.
    pub translation_noise: f64,
    /// Standard deviation of the noise on a step's turn, per radian of it.
    pub rotation_noise: f64,
}

impl Perturbation {
    /// Scale errors of 1–3 % with seeded signs and sizes, noise of 1 % of each step.
    pub fn seeded(seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut scale = || {
            let size: f64 = rng.random_range(0.01..=0.03);
            if rng.random_bool(0.5) {
                size
            } else {
                -size
            }
        };
        Self {
            translation_scale: scale(),
            rotation_scale: scale(),
            translation_noise: 0.01,
            rotation_noise: 0.01,
        }
    }
}

/// The odometry a robot with `p`'s errors would have measured along `truth` (stamp order),
/// started at the first true pose.
pub fn perturb(truth: &[(u64, Pose2D)], p: &Perturbation, seed: u64) -> Vec<(u64, Pose2D)> {
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed_0d0e);
    let unit = Normal::new(0.0, 1.0).expect("a unit normal");
    let mut out = Vec::with_capacity(truth.len());
    let Some(&(t0, first)) = truth.first() else {
        return out;
    };
    out.push((t0, first));
    let mut pose = first;
    for w in truth.windows(2) {
        let step = compose(inverse(w[0].1), w[1].1);
        let length = step.x_m.hypot(step.y_m);
        let turn = step.theta_rad;
        let length_scale = 1.0 + p.translation_scale + p.translation_noise * unit.sample(&mut rng);
        let turn_scale = 1.0 + p.rotation_scale;
        let noisy = Pose2D {
            x_m: step.x_m * length_scale,
            y_m: step.y_m * length_scale,
            theta_rad: turn * turn_scale
                + p.rotation_noise * (turn.abs() + 0.1 * length) * unit.sample(&mut rng),
        };
        pose = compose(pose, noisy);
        out.push((w[1].0, pose));
    }
    out
}

/// Root mean square of `values`.
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize) -> Vec<(u64, Pose2D)> {
        (0..n)
            .map(|i| {
                (
                    i as u64 * 100_000_000,
                    Pose2D {
                        x_m: i as f64 * 0.1,
                        y_m: 0.0,
                        theta_rad: 0.0,
                    },
                )
            })
            .collect()
    }

    #[test]
    fn perturbed_odometry_carries_the_scale_error() {
        // 10 m straight with +2 % translation scale and no noise: 10.2 m.
        let p = Perturbation {
            translation_scale: 0.02,
            rotation_scale: 0.0,
            translation_noise: 0.0,
            rotation_noise: 0.0,
        };
        let odom = perturb(&straight(101), &p, 1);
        let last = odom.last().unwrap().1;
        assert!((last.x_m - 10.2).abs() < 1e-9, "{last:?}");
        assert_eq!(last.y_m, 0.0);
    }

    #[test]
    fn a_turn_in_place_carries_the_rotation_scale() {
        // A quarter turn in 10 steps at −3 %: 0.97 · π/2.
        let truth: Vec<_> = (0..11)
            .map(|i| {
                (
                    i as u64,
                    Pose2D {
                        theta_rad: i as f64 * std::f64::consts::FRAC_PI_2 / 10.0,
                        ..Pose2D::default()
                    },
                )
            })
            .collect();
        let p = Perturbation {
            translation_scale: 0.0,
            rotation_scale: -0.03,
            translation_noise: 0.0,
            rotation_noise: 0.0,
        };
        let last = perturb(&truth, &p, 1).last().unwrap().1;
        assert!((last.theta_rad - 0.97 * std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn seeded_scale_errors_lie_between_one_and_three_percent() {
        for seed in 0..50 {
            let p = Perturbation::seeded(seed);
            for s in [p.translation_scale, p.rotation_scale] {
                assert!((0.01..=0.03).contains(&s.abs()), "{s}");
            }
        }
        assert_eq!(Perturbation::seeded(7), Perturbation::seeded(7));
    }

    #[test]
    fn an_empty_log_is_refused() {
        assert_eq!(
            Log::default().validate().unwrap_err(),
            "the log has no laser scans"
        );
    }

    #[test]
    fn rms_of_three_four() {
        assert!((rms([3.0, 4.0].into_iter()) - 12.5_f64.sqrt()).abs() < 1e-12);
        assert_eq!(rms(std::iter::empty()), 0.0);
    }
}
