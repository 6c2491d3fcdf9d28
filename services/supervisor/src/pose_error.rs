//! How far the pose navigation used was from the truth: each `pose` estimate against the
//! simulator's ground truth interpolated to the estimate's stamp, for the mission summary. Pure.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use strata_core::pose_history::wrap_angle as wrap;
use strata_core::stats::percentile;
use strata_interfaces::msg::Pose2D;

/// The pose estimate's error over a mission, in the summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseErrorSummary {
    /// Estimates compared with the ground truth.
    pub samples: u64,
    /// Root mean square of the position error, metres.
    pub position_rmse_m: f64,
    /// Its 99th percentile, metres.
    pub position_p99_m: f64,
    /// Its largest, metres.
    pub position_max_m: f64,
    /// Root mean square of the heading error, degrees.
    pub heading_rmse_deg: f64,
    /// Its largest, degrees.
    pub heading_max_deg: f64,
    /// Deployment time of the estimate from which every later one was within
    /// [`CONVERGED_M`] of the truth, seconds (null when the last one was not): a global
    /// localization's time to converge.
    #[serde(default)]
    pub converged_s: Option<f64>,
}

/// An estimate this close to the truth counts as converged, metres.
pub const CONVERGED_M: f64 = 0.2;

/// Ground truth kept for interpolation, samples.
const TRUTH_KEPT: usize = 256;
/// Estimates waiting for the ground truth to pass their stamp.
const PENDING_KEPT: usize = 256;
/// Position errors kept for the percentile (beyond, every other one is dropped).
const ERRORS_KEPT: usize = 1 << 20;

/// Estimates against the truth.
#[derive(Debug, Clone, Default)]
pub struct PoseErrors {
    truth: VecDeque<(u64, Pose2D)>,
    pending: VecDeque<(u64, Pose2D)>,
    samples: u64,
    sum_sq_m: f64,
    sum_sq_rad: f64,
    max_m: f64,
    max_rad: f64,
    errors_m: Vec<f64>,
    /// The stamp since which every estimate was within [`CONVERGED_M`].
    within_since_ns: Option<u64>,
}

impl PoseErrors {
    /// A ground-truth sample. A stamp before the last one (a restarted simulator) starts the
    /// history again.
    pub fn truth(&mut self, stamp_ns: u64, pose: Pose2D) {
        if self.truth.back().is_some_and(|&(t, _)| stamp_ns < t) {
            self.truth.clear();
        }
        if self.truth.len() == TRUTH_KEPT {
            self.truth.pop_front();
        }
        self.truth.push_back((stamp_ns, pose));
        while let Some(&(s, p)) = self.pending.front() {
            if s > stamp_ns {
                break;
            }
            self.pending.pop_front();
            self.compare(s, p);
        }
    }

    /// An estimate, compared once the ground truth has passed its stamp.
    pub fn estimate(&mut self, stamp_ns: u64, pose: Pose2D) {
        if self.truth.back().is_some_and(|&(t, _)| stamp_ns <= t) {
            self.compare(stamp_ns, pose);
        } else {
            if self.pending.len() == PENDING_KEPT {
                self.pending.pop_front();
            }
            self.pending.push_back((stamp_ns, pose));
        }
    }

    fn truth_at(&self, stamp_ns: u64) -> Option<Pose2D> {
        let h = &self.truth;
        let i = h.partition_point(|&(t, _)| t <= stamp_ns);
        if i == 0 || i > h.len() {
            // Older than the history (or none): not comparable.
            return None;
        }
        let (ta, a) = h[i - 1];
        if i == h.len() {
            return (ta == stamp_ns).then_some(a);
        }
        let (tb, b) = h[i];
        let s = (stamp_ns - ta) as f64 / (tb - ta).max(1) as f64;
        Some(Pose2D {
            x_m: a.x_m + s * (b.x_m - a.x_m),
            y_m: a.y_m + s * (b.y_m - a.y_m),
            theta_rad: a.theta_rad + s * wrap(b.theta_rad - a.theta_rad),
        })
    }

    fn compare(&mut self, stamp_ns: u64, pose: Pose2D) {
        let Some(t) = self.truth_at(stamp_ns) else {
            return;
        };
        let e = (pose.x_m - t.x_m).hypot(pose.y_m - t.y_m);
        let h = wrap(pose.theta_rad - t.theta_rad).abs();
        if !(e.is_finite() && h.is_finite()) {
            return;
        }
        if e < CONVERGED_M {
            self.within_since_ns.get_or_insert(stamp_ns);
        } else {
            self.within_since_ns = None;
        }
        self.samples += 1;
        self.sum_sq_m += e * e;
        self.sum_sq_rad += h * h;
        self.max_m = self.max_m.max(e);
        self.max_rad = self.max_rad.max(h);
        if self.errors_m.len() == ERRORS_KEPT {
            let kept: Vec<f64> = self.errors_m.iter().step_by(2).copied().collect();
            self.errors_m = kept;
        }
        self.errors_m.push(e);
    }

    /// The summary so far (`None` before the first comparison).
    pub fn summary(&self) -> Option<PoseErrorSummary> {
        if self.samples == 0 {
            return None;
        }
        let n = self.samples as f64;
        let mut sorted = self.errors_m.clone();
        sorted.sort_by(f64::total_cmp);
        Some(PoseErrorSummary {
            samples: self.samples,
            position_rmse_m: (self.sum_sq_m / n).sqrt(),
            position_p99_m: percentile(&sorted, 99.0),
            position_max_m: self.max_m,
            heading_rmse_deg: (self.sum_sq_rad / n).sqrt().to_degrees(),
            heading_max_deg: self.max_rad.to_degrees(),
            converged_s: self.within_since_ns.map(|t| t as f64 * 1e-9),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, t: f64) -> Pose2D {
        Pose2D {
            x_m: x,
            y_m: y,
            theta_rad: t,
        }
    }

    #[test]
    fn estimates_are_judged_against_the_truth_at_their_stamp() {
        let mut e = PoseErrors::default();
        // Truth at 0 s: (0, 0, 0); at 1 s: (1, 0, 0.2).
        e.truth(0, p(0.0, 0.0, 0.0));
        // An estimate at 0.5 s before the truth passed it waits...
        e.estimate(500_000_000, p(0.5, 0.3, 0.1 + 0.05));
        assert!(e.summary().is_none());
        e.truth(1_000_000_000, p(1.0, 0.0, 0.2));
        // ...and is judged against (0.5, 0, 0.1): 0.3 m and 0.05 rad off.
        let s = e.summary().unwrap();
        assert_eq!(s.samples, 1);
        assert!((s.position_rmse_m - 0.3).abs() < 1e-12);
        assert!((s.heading_max_deg - 0.05f64.to_degrees()).abs() < 1e-9);
        // One more, 0.4 m off at 1 s: RMSE √((0.09 + 0.16)/2).
        e.estimate(1_000_000_000, p(1.0, 0.4, 0.2));
        let s = e.summary().unwrap();
        assert!((s.position_rmse_m - (0.125f64).sqrt()).abs() < 1e-12);
        assert!((s.position_max_m - 0.4).abs() < 1e-12);
        // Older than the history: not judged.
        e.truth(2_000_000_000, p(2.0, 0.0, 0.2));
        let mut old = PoseErrors::default();
        old.truth(5, p(0.0, 0.0, 0.0));
        old.estimate(1, p(9.0, 9.0, 0.0));
        old.truth(10, p(0.0, 0.0, 0.0));
        assert!(old.summary().is_none());
    }

    #[test]
    fn the_heading_error_wraps() {
        let mut e = PoseErrors::default();
        e.truth(0, p(0.0, 0.0, 3.1));
        e.truth(10, p(0.0, 0.0, 3.1));
        e.estimate(5, p(0.0, 0.0, -3.1));
        let s = e.summary().unwrap();
        assert!((s.heading_max_deg - (std::f64::consts::TAU - 6.2).to_degrees()).abs() < 1e-9);
    }

    /// Converged from the first estimate after the last one 0.2 m or more off: a global
    /// localization's wrong guesses, then the truth; a later slip starts it again.
    #[test]
    fn convergence_is_the_first_estimate_that_stays_within_0_2_m() {
        let mut e = PoseErrors::default();
        for k in 0..=10 {
            e.truth(k * 1_000_000_000, p(0.0, 0.0, 0.0));
        }
        e.estimate(1_000_000_000, p(3.0, 0.0, 0.0));
        assert_eq!(e.summary().unwrap().converged_s, None);
        e.estimate(2_000_000_000, p(0.1, 0.0, 0.0));
        e.estimate(3_000_000_000, p(0.5, 0.0, 0.0));
        e.estimate(4_000_000_000, p(0.15, 0.0, 0.0));
        e.estimate(5_000_000_000, p(0.05, 0.0, 0.0));
        assert_eq!(e.summary().unwrap().converged_s, Some(4.0));
        e.estimate(6_000_000_000, p(0.2, 0.0, 0.0));
        assert_eq!(e.summary().unwrap().converged_s, None);
    }
}
