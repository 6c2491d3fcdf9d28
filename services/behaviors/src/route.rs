//! A path being followed: where along it the robot is and the points ahead of it. Pure.

use crate::geom::dist;
pub use strata_core::polyline::{distance_to_path, project};

/// A polyline and the progress along it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Route {
    points: Vec<(f64, f64)>,
    index: usize,
}

impl Route {
    /// A route along `points` (map frame), at its start.
    pub fn new(points: &[(f64, f64)]) -> Self {
        Self {
            points: points.to_vec(),
            index: 0,
        }
    }

    /// Whether it has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Its points.
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }

    /// Advances the progress along the route to `p` and returns the closest point and the
    /// length left from it. Only a window ahead of the current segment is searched, so a path
    /// that loops near itself is not short-cut.
    pub fn advance(&mut self, p: (f64, f64)) -> ((f64, f64), f64) {
        let n = self.points.len();
        if n < 2 {
            let end = self.points.first().copied().unwrap_or(p);
            return (end, dist(p, end));
        }
        let mut best = (f64::INFINITY, self.index, p);
        let mut along = 0.0;
        for i in self.index..n - 1 {
            let (q, _) = project(p, self.points[i], self.points[i + 1]);
            let d = dist(p, q);
            if d < best.0 {
                best = (d, i, q);
            }
            along += dist(self.points[i], self.points[i + 1]);
            if along > 3.0 && i > best.1 + 1 {
                break;
            }
        }
        self.index = best.1;
        let q = best.2;
        let mut remaining = dist(q, self.points[best.1 + 1]);
        for i in best.1 + 1..n - 1 {
            remaining += dist(self.points[i], self.points[i + 1]);
        }
        (q, remaining)
    }

    /// The point `ahead_m` along the route from `q`, the closest point [`Route::advance`]
    /// returned (the last point when the route ends sooner).
    pub fn ahead_of(&self, q: (f64, f64), ahead_m: f64) -> (f64, f64) {
        let mut left = ahead_m;
        let mut from = q;
        for i in self.index + 1..self.points.len() {
            let to = self.points[i];
            let d = dist(from, to);
            if d >= left {
                let t = left / d.max(1e-12);
                return (from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t);
            }
            left -= d;
            from = to;
        }
        self.points.last().copied().unwrap_or(q)
    }

    /// Samples of the route from `q` for `ahead_m`, every `step_m`.
    pub fn samples(&self, q: (f64, f64), ahead_m: f64, step_m: f64) -> Vec<(f64, f64)> {
        let mut out = vec![q];
        let mut s = step_m;
        while s <= ahead_m {
            let c = self.ahead_of(q, s);
            if out.last().is_some_and(|l| dist(*l, c) < 1e-9) {
                break;
            }
            out.push(c);
            s += step_m;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_advances_and_the_point_ahead_follows_the_corners() {
        let mut r = Route::new(&[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)]);
        let (q, left) = r.advance((1.0, 0.3));
        assert_eq!(q, (1.0, 0.0));
        assert!((left - 7.0).abs() < 1e-12);
        assert_eq!(r.ahead_of(q, 4.0), (4.0, 1.0));
        assert_eq!(r.ahead_of(q, 100.0), (4.0, 4.0));
        let s = r.samples(q, 1.0, 0.5);
        assert_eq!(s, [(1.0, 0.0), (1.5, 0.0), (2.0, 0.0)]);
        // On the second leg, the first is behind for good.
        let (q, left) = r.advance((4.2, 2.0));
        assert_eq!(q, (4.0, 2.0));
        assert!((left - 2.0).abs() < 1e-12);
        let (q, _) = r.advance((2.0, 0.1));
        assert!(q.0 == 4.0, "{q:?}");
    }
}
