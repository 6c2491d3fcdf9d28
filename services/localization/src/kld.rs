//! KLD-sampling's bound on the particle count (Fox 2003, "Adapting the sample size in particle
//! filters through KLD-sampling"): with `k` histogram bins holding particles, `M_χ` samples keep
//! the Kullback–Leibler divergence between the sampled and the true posterior below `ε` with
//! probability `1 − δ`, by the Wilson–Hilferty approximation of the χ² quantile.

use std::collections::HashSet;

use strata_interfaces::msg::Pose2D;

/// `M_χ = (k − 1)/(2ε) · {1 − 2/(9(k − 1)) + √(2/(9(k − 1))) · z}³`, `z` the standard normal's
/// upper `1 − δ` quantile (2.33 for δ = 0.01). One bin or none needs no more than one sample.
pub fn bound(k: usize, epsilon: f64, z: f64) -> f64 {
    if k <= 1 {
        return 1.0;
    }
    let km1 = (k - 1) as f64;
    let a = 2.0 / (9.0 * km1);
    km1 / (2.0 * epsilon) * (1.0 - a + a.sqrt() * z).powi(3)
}

/// The histogram KLD-sampling counts bins in: `xy_m × xy_m × theta_rad` cells of pose space.
#[derive(Debug, Clone)]
pub struct Bins {
    xy_m: f64,
    theta_rad: f64,
    seen: HashSet<(i64, i64, i64)>,
}

impl Bins {
    /// An empty histogram of bins `xy_m` wide and `theta_rad` deep.
    pub fn new(xy_m: f64, theta_rad: f64) -> Self {
        Self {
            xy_m,
            theta_rad,
            seen: HashSet::new(),
        }
    }

    /// The bin holding `pose`.
    pub fn key(&self, pose: Pose2D) -> (i64, i64, i64) {
        let turns = std::f64::consts::TAU / self.theta_rad;
        let t = (pose.theta_rad.rem_euclid(std::f64::consts::TAU) / self.theta_rad).floor();
        (
            (pose.x_m / self.xy_m).floor() as i64,
            (pose.y_m / self.xy_m).floor() as i64,
            (t as i64).rem_euclid(turns.ceil() as i64),
        )
    }

    /// Counts `pose`'s bin; true when it was empty.
    pub fn insert(&mut self, pose: Pose2D) -> bool {
        let k = self.key(pose);
        self.seen.insert(k)
    }

    /// Bins holding at least one pose.
    pub fn occupied(&self) -> usize {
        self.seen.len()
    }

    /// Empties the histogram.
    pub fn clear(&mut self) {
        self.seen.clear();
    }

    /// The theta bins around the circle.
    pub fn theta_bins(&self) -> i64 {
        (std::f64::consts::TAU / self.theta_rad).ceil() as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/localization.md, "KLD's bound": ε = 0.05, z = 2.33 (δ = 0.01).
    #[test]
    fn the_bound_for_2_10_and_100_bins() {
        // k = 2: 10 · (1 − 2/9 + √(2/9)·2.33)³ = 10 · 1.876152³ = 66.039.
        assert!((bound(2, 0.05, 2.33) - 66.0394).abs() < 1e-3);
        // k = 10: 90 · (1 − 2/81 + √(2/81)·2.33)³ = 90 · 1.341434³ = 217.245.
        assert!((bound(10, 0.05, 2.33) - 217.2448).abs() < 1e-3);
        // k = 100: 990 · (1 − 2/891 + √(2/891)·2.33)³ = 990 · 1.108146³ = 1347.181.
        assert!((bound(100, 0.05, 2.33) - 1347.1813).abs() < 1e-3);
        assert_eq!(bound(1, 0.05, 2.33), 1.0);
        // It grows with the bins, nearly linearly for many (8.2× from 100 to 1000).
        let ratio = bound(1000, 0.05, 2.33) / bound(100, 0.05, 2.33);
        assert!((8.0..10.0).contains(&ratio), "{ratio}");
    }

    #[test]
    fn bins_wrap_the_heading_and_count_once() {
        let mut b = Bins::new(0.5, 10f64.to_radians());
        assert_eq!(b.theta_bins(), 36);
        let p = |x, t: f64| Pose2D {
            x_m: x,
            y_m: 0.2,
            theta_rad: t,
        };
        assert!(b.insert(p(0.1, 0.01)));
        assert!(!b.insert(p(0.4, 0.02)));
        // −0.01 rad is the last heading bin, not the first.
        assert!(b.insert(p(0.1, -0.01)));
        assert_eq!(b.key(p(0.1, -0.01)).2, 35);
        assert!(b.insert(p(-0.1, 0.01)));
        assert_eq!(b.occupied(), 3);
    }
}
