//! VFH+ (Ulrich & Borenstein 1998; Siegwart & Nourbakhsh 2004; docs/local-avoidance.md) for a point-turn
//! differential-drive robot (the trajectory mask of step 4 is a no-op for it). Pure.

/// VFH+ parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VfhParams {
    /// Magnitude constant a (with a − b·d_max² = 1).
    pub a: f64,
    /// Magnitude constant b.
    pub b: f64,
    /// Robot radius plus safety distance, metres.
    pub r_rs_m: f64,
    /// Sectors in the histogram.
    pub n_sectors: usize,
    /// Binary histogram thresholds (hysteresis).
    pub tau_low: f64,
    /// Binary histogram thresholds (hysteresis).
    pub tau_high: f64,
    /// Sectors that make a valley wide.
    pub s_max: usize,
    /// Cost weights: target, current heading, previous choice (μ1 > μ2 + μ3).
    pub mu: (f64, f64, f64),
}

/// An occupied cell of the active window: its centre relative to the robot and its certainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellValue {
    /// x offset, metres.
    pub dx_m: f64,
    /// y offset, metres.
    pub dy_m: f64,
    /// Certainty value.
    pub certainty: f64,
}

fn sector_angle(k: usize, n: usize) -> f64 {
    k as f64 * std::f64::consts::TAU / n as f64
}

fn circular_distance(a: usize, b: usize, n: usize) -> usize {
    let d = a.abs_diff(b) % n;
    d.min(n - d)
}

/// The primary polar histogram H_k.
pub fn primary_histogram(cells: &[CellValue], p: &VfhParams) -> Vec<f64> {
    let n = p.n_sectors;
    let mut h = vec![0.0; n];
    for c in cells {
        let d = c.dx_m.hypot(c.dy_m);
        if d < 1e-9 {
            continue;
        }
        let m = c.certainty * c.certainty * (p.a - p.b * d * d);
        if m <= 0.0 {
            continue;
        }
        let beta = c.dy_m.atan2(c.dx_m);
        let gamma = if p.r_rs_m >= d {
            std::f64::consts::FRAC_PI_2
        } else {
            (p.r_rs_m / d).asin()
        };
        for (k, hk) in h.iter_mut().enumerate() {
            let diff = (sector_angle(k, n) - beta)
                .sin()
                .atan2((sector_angle(k, n) - beta).cos());
            if diff.abs() <= gamma + 1e-12 {
                *hk += m;
            }
        }
    }
    h
}

/// The binary histogram with hysteresis against `previous` (true = blocked).
pub fn binary_histogram(h: &[f64], previous: &[bool], p: &VfhParams) -> Vec<bool> {
    h.iter()
        .enumerate()
        .map(|(k, &v)| {
            if v > p.tau_high {
                true
            } else if v < p.tau_low {
                false
            } else {
                previous.get(k).copied().unwrap_or(false)
            }
        })
        .collect()
}

/// Valleys: runs of free sectors `(k_r, k_l)`, counter-clockwise from right border to left.
pub fn valleys(blocked: &[bool]) -> Vec<(usize, usize)> {
    let n = blocked.len();
    if blocked.iter().all(|b| !b) {
        return vec![(0, n - 1)];
    }
    let Some(start) = (0..n).find(|&k| blocked[k]) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut k = 0;
    while k < n {
        let i = (start + k) % n;
        if !blocked[i] {
            let from = i;
            let mut len = 0;
            while len < n && !blocked[(from + len) % n] {
                len += 1;
            }
            out.push((from, (from + len - 1) % n));
            k += len;
        } else {
            k += 1;
        }
    }
    out
}

/// The steering sector: the cheapest candidate direction, or `None` when every sector is
/// blocked.
pub fn steer(
    blocked: &[bool],
    target: usize,
    heading: usize,
    previous: usize,
    p: &VfhParams,
) -> Option<usize> {
    let n = blocked.len();
    if blocked.iter().all(|b| !b) {
        // No borders at all: the target itself.
        return Some(target);
    }
    let mut candidates = Vec::new();
    for (k_r, k_l) in valleys(blocked) {
        let width = (k_l + n - k_r) % n + 1;
        if width > p.s_max {
            let c_r = (k_r + p.s_max / 2) % n;
            let c_l = (k_l + n - p.s_max / 2) % n;
            candidates.push(c_r);
            candidates.push(c_l);
            // The target, when it lies between the two.
            let offset = |k: usize| (k + n - c_r) % n;
            if !blocked[target] && offset(target) <= offset(c_l) {
                candidates.push(target);
            }
        } else {
            candidates.push((k_r + (width - 1) / 2) % n);
        }
    }
    let cost = |c: usize| {
        p.mu.0 * circular_distance(c, target, n) as f64
            + p.mu.1 * circular_distance(c, heading, n) as f64
            + p.mu.2 * circular_distance(c, previous, n) as f64
    };
    candidates
        .into_iter()
        .min_by(|&a, &b| cost(a).total_cmp(&cost(b)).then(a.cmp(&b)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v1() -> (Vec<CellValue>, VfhParams) {
        let cells = (-3..=3)
            .map(|j| CellValue {
                dx_m: 1.0,
                dy_m: f64::from(j) * 0.1,
                certainty: 5.0,
            })
            .collect();
        let params = VfhParams {
            a: 3.0,
            b: 1.0,
            r_rs_m: 0.32,
            n_sectors: 72,
            tau_low: 20.0,
            tau_high: 40.0,
            s_max: 16,
            mu: (5.0, 2.0, 2.0),
        };
        (cells, params)
    }

    #[test]
    fn case_v1_histogram_and_steering() {
        let (cells, p) = v1();
        // a − b·d_max² = 1 with d_max = √2·(21 − 1)/2·0.1.
        let d_max = 2f64.sqrt() * 10.0 * 0.1;
        assert!((p.a - p.b * d_max * d_max - 1.0).abs() < 1e-9);
        let h = primary_histogram(&cells, &p);
        let expect = [
            (0, 343.0),
            (1, 295.25),
            (71, 295.25),
            (2, 246.25),
            (70, 246.25),
            (3, 196.5),
            (69, 196.5),
            (4, 146.5),
            (68, 146.5),
            (5, 96.75),
            (67, 96.75),
            (6, 47.75),
            (66, 47.75),
            (7, 0.0),
            (65, 0.0),
            (36, 0.0),
        ];
        for (k, v) in expect {
            assert!((h[k] - v).abs() < 1e-9, "H_{k} = {}", h[k]);
        }
        let blocked = binary_histogram(&h, &[false; 72], &p);
        let blocked_set: Vec<usize> = (0..72).filter(|&k| blocked[k]).collect();
        assert_eq!(blocked_set, [0, 1, 2, 3, 4, 5, 6, 66, 67, 68, 69, 70, 71]);
        assert_eq!(valleys(&blocked), [(7, 65)]);
        assert_eq!(steer(&blocked, 2, 0, 0, &p), Some(15), "75°");
    }

    #[test]
    fn hysteresis_keeps_the_previous_state_between_thresholds() {
        let (_, p) = v1();
        let h = [30.0, 30.0, 50.0, 10.0];
        assert_eq!(
            binary_histogram(&h, &[true, false, false, true], &p),
            [true, false, true, false]
        );
    }

    #[test]
    fn a_free_target_in_a_wide_valley_is_taken_and_all_blocked_gives_none() {
        let (_, p) = v1();
        let free = vec![false; 72];
        assert_eq!(steer(&free, 10, 0, 0, &p), Some(10));
        // Also next to where the valley list starts and ends (sector 0).
        assert_eq!(steer(&free, 3, 0, 0, &p), Some(3));
        assert_eq!(steer(&free, 70, 0, 0, &p), Some(70));
        assert_eq!(steer(&[true; 72], 10, 0, 0, &p), None);
    }
}
