//! Line features for RoboX's own localization method (`ekf_lines`, [`crate::ekf`]):
//! split-and-merge line extraction with total-least-squares fits (Siegwart & Nourbakhsh
//! ch. 4.7) and one extended Kalman filter update on matched lines with a χ² gate (ch. 5.6.8;
//! Arras et al.). `docs/localization.md` has the worked numbers the tests check.
//!
//! A line is in polar form, `r = x cos α + y sin α` with `r ≥ 0`. Pure: points in, lines out;
//! a state and lines in, a state out.

use strata_interfaces::msg::Pose2D;

use crate::frames::wrap;

/// χ²₂ at 95 %: a pairing is accepted when its Mahalanobis distance² is at most this.
pub const CHI2_2_95: f64 = 5.991;

/// A fitted line and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Direction of the normal from the origin, radians.
    pub alpha_rad: f64,
    /// Distance from the origin, metres (≥ 0).
    pub r_m: f64,
    /// Covariance of (α, r), row-major.
    pub covariance: [f64; 4],
    /// Points fitted.
    pub points: usize,
    /// Length between the extreme points' feet on the line, metres.
    pub length_m: f64,
    /// The extreme points' feet on the line (x, y), in the points' frame.
    pub ends: [(f64, f64); 2],
}

/// The total-least-squares line through `points` (at least two), with the covariance that
/// point noise of standard deviation `sigma_m` gives it.
pub fn fit(points: &[(f64, f64)], sigma_m: f64) -> Option<Line> {
    let n = points.len();
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / nf, b + y / nf));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for (x, y) in points {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let mut alpha = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    let mut r = mx * alpha.cos() + my * alpha.sin();
    if r < 0.0 {
        r = -r;
        alpha += std::f64::consts::PI;
    }
    let alpha = wrap(alpha);
    // Along the line: t = −x sin α + y cos α.
    let along = |(x, y): (f64, f64)| -x * alpha.sin() + y * alpha.cos();
    let tc = along((mx, my));
    let spread: f64 = points.iter().map(|p| (along(*p) - tc).powi(2)).sum();
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            let t = along(*p);
            (l.min(t), h.max(t))
        });
    let var_alpha = if spread > 0.0 {
        sigma_m * sigma_m / spread
    } else {
        f64::INFINITY
    };
    // r = x̄ cos α + ȳ sin α: ∂r/∂α = t_c, the centroid's place along the line.
    let var_r = sigma_m * sigma_m / nf + tc * tc * var_alpha;
    let cov_ar = tc * var_alpha;
    let (sa, ca) = alpha.sin_cos();
    let foot = |t: f64| (r * ca - t * sa, r * sa + t * ca);
    Some(Line {
        alpha_rad: alpha,
        r_m: r,
        covariance: [var_alpha, cov_ar, cov_ar, var_r],
        points: n,
        length_m: hi - lo,
        ends: [foot(lo), foot(hi)],
    })
}

/// Distance of point `p` from line (α, r).
fn distance(alpha: f64, r: f64, p: (f64, f64)) -> f64 {
    (p.0 * alpha.cos() + p.1 * alpha.sin() - r).abs()
}

/// How lines are extracted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitMerge {
    /// A point farther than this from its segment's line splits it, metres (≈ 3σ of the
    /// range noise and then some).
    pub split_m: f64,
    /// Consecutive points farther apart than this belong to different segments, metres.
    pub gap_m: f64,
    /// Lines with fewer points are dropped.
    pub min_points: usize,
    /// Lines shorter than this are dropped, metres.
    pub min_length_m: f64,
    /// Range noise, metres (the fits' covariances).
    pub sigma_m: f64,
}

impl Default for SplitMerge {
    fn default() -> Self {
        Self {
            split_m: 0.05,
            gap_m: 0.3,
            min_points: 8,
            min_length_m: 0.4,
            sigma_m: 0.01,
        }
    }
}

/// The lines of a scan's points, in scan order (the points ordered by bearing).
pub fn extract(points: &[(f64, f64)], c: &SplitMerge) -> Vec<Line> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    for i in 1..=points.len() {
        let broken = i == points.len() || {
            let (a, b) = (points[i - 1], points[i]);
            (a.0 - b.0).hypot(a.1 - b.1) > c.gap_m
        };
        if broken {
            if i > start {
                runs.push((start, i));
            }
            start = i;
        }
    }
    let mut lines = Vec::new();
    for (a, b) in runs {
        let mut segments = Vec::new();
        split(points, a, b, c, &mut segments);
        // Merge neighbours of the run that one line fits.
        let mut merged: Vec<(usize, usize)> = Vec::new();
        for s in segments {
            if let Some(last) = merged.last_mut() {
                let all = &points[last.0..s.1];
                if let Some(l) = fit(all, c.sigma_m) {
                    if all
                        .iter()
                        .all(|p| distance(l.alpha_rad, l.r_m, *p) <= c.split_m)
                    {
                        last.1 = s.1;
                        continue;
                    }
                }
            }
            merged.push(s);
        }
        lines.extend(
            merged
                .into_iter()
                .filter_map(|(a, b)| fit(&points[a..b], c.sigma_m))
                .filter(|l| l.points >= c.min_points && l.length_m >= c.min_length_m),
        );
    }
    lines
}

/// Splits `points[a..b]` at the point farthest from the chord between its ends (iterative
/// end-point fit) while that point is farther than `split_m`; the point goes with the first
/// part.
fn split(points: &[(f64, f64)], a: usize, b: usize, c: &SplitMerge, out: &mut Vec<(usize, usize)>) {
    if b - a < 3 {
        out.push((a, b));
        return;
    }
    let (p, q) = (points[a], points[b - 1]);
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let chord = dx.hypot(dy);
    if chord <= 0.0 {
        out.push((a, b));
        return;
    }
    let (k, d) = (a + 1..b - 1)
        .map(|k| {
            let (x, y) = points[k];
            (k, ((x - p.0) * dy - (y - p.1) * dx).abs() / chord)
        })
        .fold((a, 0.0), |best, x| if x.1 > best.1 { x } else { best });
    if d <= c.split_m {
        out.push((a, b));
        return;
    }
    split(points, a, k + 1, c, out);
    split(points, k + 1, b, c, out);
}

/// A map line matched with an observed one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pairing {
    /// The map line, world frame (α, r).
    pub map: (f64, f64),
    /// The observed line, robot frame (α, r).
    pub observed: (f64, f64),
    /// The observation's covariance of (α, r), row-major.
    pub r_cov: [f64; 4],
}

/// The map line (ᵂα, ᵂr) as the robot at `x` would see it, and the Jacobian of that
/// prediction with respect to (x, y, θ).
pub fn predict(x: Pose2D, (wa, wr): (f64, f64)) -> ((f64, f64), [[f64; 3]; 2]) {
    let r = wr - (x.x_m * wa.cos() + x.y_m * wa.sin());
    let alpha = wrap(wa - x.theta_rad);
    let h = [[0.0, 0.0, -1.0], [-wa.cos(), -wa.sin(), 0.0]];
    if r >= 0.0 {
        ((alpha, r), h)
    } else {
        // The robot is on the line's other side: the same line with its normal turned round.
        (
            (wrap(alpha + std::f64::consts::PI), -r),
            [h[0], [-h[1][0], -h[1][1], -h[1][2]]],
        )
    }
}

/// The result of an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Updated {
    /// The state.
    pub pose: Pose2D,
    /// Its covariance, row-major 3 × 3.
    pub covariance: [[f64; 3]; 3],
    /// Pairings inside the gate, applied.
    pub accepted: usize,
}

/// One EKF measurement update of state `x` with covariance `p` by every pairing inside the
/// χ²₂(95 %) gate, one after the other (each linearised at the state the previous one left).
pub fn update(x: Pose2D, p: [[f64; 3]; 3], pairings: &[Pairing]) -> Updated {
    let (mut x, mut p) = (x, p);
    let mut accepted = 0;
    for pair in pairings {
        let ((ha, hr), h) = predict(x, pair.map);
        let v = [wrap(pair.observed.0 - ha), pair.observed.1 - hr];
        // S = H P Hᵀ + R.
        let ph = mul_3x3_3x2(&p, &transpose_2x3(&h));
        let mut s = mul_2x3_3x2(&h, &ph);
        s[0][0] += pair.r_cov[0];
        s[0][1] += pair.r_cov[1];
        s[1][0] += pair.r_cov[2];
        s[1][1] += pair.r_cov[3];
        let Some(si) = inverse_2x2(&s) else {
            continue;
        };
        let d2 =
            v[0] * (si[0][0] * v[0] + si[0][1] * v[1]) + v[1] * (si[1][0] * v[0] + si[1][1] * v[1]);
        if d2.is_nan() || d2 > CHI2_2_95 {
            continue;
        }
        accepted += 1;
        // K = P Hᵀ S⁻¹ (3 × 2).
        let mut k = [[0.0; 2]; 3];
        for (i, row) in k.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = ph[i][0] * si[0][j] + ph[i][1] * si[1][j];
            }
        }
        let dx: Vec<f64> = (0..3).map(|i| k[i][0] * v[0] + k[i][1] * v[1]).collect();
        x = Pose2D {
            x_m: x.x_m + dx[0],
            y_m: x.y_m + dx[1],
            theta_rad: wrap(x.theta_rad + dx[2]),
        };
        // P = (I − K H) P.
        let mut ikh = [[0.0; 3]; 3];
        for (i, row) in ikh.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = f64::from(u8::from(i == j)) - (k[i][0] * h[0][j] + k[i][1] * h[1][j]);
            }
        }
        p = mul_3x3(&ikh, &p);
    }
    Updated {
        pose: x,
        covariance: p,
        accepted,
    }
}

fn transpose_2x3(h: &[[f64; 3]; 2]) -> [[f64; 2]; 3] {
    let mut t = [[0.0; 2]; 3];
    for (i, row) in h.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            t[j][i] = *v;
        }
    }
    t
}

fn mul_3x3_3x2(a: &[[f64; 3]; 3], b: &[[f64; 2]; 3]) -> [[f64; 2]; 3] {
    let mut out = [[0.0; 2]; 3];
    for i in 0..3 {
        for j in 0..2 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn mul_2x3_3x2(a: &[[f64; 3]; 2], b: &[[f64; 2]; 3]) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn mul_3x3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn inverse_2x2(m: &[[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    (det.abs() > 1e-300 && det.is_finite()).then(|| {
        [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_through_one_zero_and_one_one_is_alpha_zero_r_one() {
        let l = fit(&[(1.0, 0.0), (1.0, 1.0)], 0.01).unwrap();
        assert!(
            l.alpha_rad.abs() < 1e-12 && (l.r_m - 1.0).abs() < 1e-12,
            "{l:?}"
        );
        assert!((l.length_m - 1.0).abs() < 1e-12);
        // The same points the other way round: the same line.
        let back = fit(&[(1.0, 1.0), (1.0, 0.0)], 0.01).unwrap();
        assert!((back.alpha_rad - l.alpha_rad).abs() < 1e-12);
        assert!(fit(&[(1.0, 0.0)], 0.01).is_none());
    }

    #[test]
    fn an_l_shaped_corner_gives_its_two_walls() {
        // docs/localization.md, case E1: the wall x = 2 from y = −1 up to the corner (2, 1),
        // then the wall y = 1 from the corner back to x = 0, 5 cm apart, as a scan sweeps them.
        let mut points: Vec<(f64, f64)> = (0..=40).map(|k| (2.0, -1.0 + 0.05 * k as f64)).collect();
        points.extend((1..=40).map(|k| (2.0 - 0.05 * k as f64, 1.0)));
        let lines = extract(&points, &SplitMerge::default());
        assert_eq!(lines.len(), 2, "{lines:?}");
        // x = 2: α = 0, r = 2; y = 1: α = π/2, r = 1.
        assert!(
            lines[0].alpha_rad.abs() < 1e-9 && (lines[0].r_m - 2.0).abs() < 1e-9,
            "{:?}",
            lines[0]
        );
        assert!(
            (lines[1].alpha_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9
                && (lines[1].r_m - 1.0).abs() < 1e-9,
            "{:?}",
            lines[1]
        );
    }

    #[test]
    fn a_gap_and_short_pieces_make_no_line() {
        let c = SplitMerge::default();
        // Five points: fewer than min_points.
        let few: Vec<(f64, f64)> = (0..5).map(|k| (1.0, 0.05 * k as f64)).collect();
        assert!(extract(&few, &c).is_empty());
        // Two collinear runs a metre apart stay two lines.
        let mut two: Vec<(f64, f64)> = (0..20).map(|k| (1.0, 0.05 * k as f64)).collect();
        two.extend((0..20).map(|k| (1.0, 2.0 + 0.05 * k as f64)));
        assert_eq!(extract(&two, &c).len(), 2);
    }

    #[test]
    fn one_ekf_line_update_from_a_stated_prior_to_a_stated_posterior() {
        // docs/localization.md, case E2. Prior (1, 0, 0), P = diag(0.1, 0.1, 0.01); the wall
        // x = 3 (ᵂα = 0, ᵂr = 3) predicted at (0, 2), seen at (0, 1.9) with R = diag(0.001,
        // 0.01). S = diag(0.011, 0.11), v = (0, −0.1), d² = 0.0909 (inside the gate);
        // K = [[0, −0.1/0.11], [0, 0], [−0.01/0.011, 0]]: x = 1 + 0.1 · 0.1/0.11 = 1.090909,
        // P = diag(0.1 · 0.01/0.11, 0.1, 0.01 · 0.001/0.011).
        let prior = Pose2D {
            x_m: 1.0,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let p = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.01]];
        let pair = Pairing {
            map: (0.0, 3.0),
            observed: (0.0, 1.9),
            r_cov: [0.001, 0.0, 0.0, 0.01],
        };
        let u = update(prior, p, &[pair]);
        assert_eq!(u.accepted, 1);
        assert!((u.pose.x_m - 1.090_909_090_9).abs() < 1e-9, "{:?}", u.pose);
        assert!(u.pose.y_m.abs() < 1e-12 && u.pose.theta_rad.abs() < 1e-12);
        assert!((u.covariance[0][0] - 0.1 * 0.01 / 0.11).abs() < 1e-12);
        assert!((u.covariance[1][1] - 0.1).abs() < 1e-12);
        assert!((u.covariance[2][2] - 0.01 * 0.001 / 0.011).abs() < 1e-12);
        // Seen at 1.0 instead: v = −1, d² = 1/0.11 = 9.09 > 5.99: outside the gate, no change.
        let far = Pairing {
            observed: (0.0, 1.0),
            ..pair
        };
        let u = update(prior, p, &[far]);
        assert_eq!(u.accepted, 0);
        assert_eq!(u.pose, prior);
    }

    #[test]
    fn a_line_behind_the_robot_is_predicted_with_its_normal_turned() {
        // The wall x = 3 from (4, 0): 1 m behind, normal pointing back (α = π, r = 1).
        let ((a, r), h) = predict(
            Pose2D {
                x_m: 4.0,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            (0.0, 3.0),
        );
        assert!((a.abs() - std::f64::consts::PI).abs() < 1e-12 && (r - 1.0).abs() < 1e-12);
        assert_eq!(h[1], [1.0, 0.0, 0.0]);
    }
}
