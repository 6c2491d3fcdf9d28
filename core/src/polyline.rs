//! Polylines in the plane: the closest point on a segment and the distance to a path. The
//! behaviors follow paths with them and the supervisor's navigation rules judge how far the
//! robot strayed from one.

/// The point of segment `a`–`b` closest to `p`, and its parameter in [0, 1] (0 for a segment of
/// no length).
pub fn project(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> ((f64, f64), f64) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 < 1e-12 {
        0.0
    } else {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    };
    ((a.0 + t * dx, a.1 + t * dy), t)
}

/// Distance from `p` to the polyline `path` (infinite for an empty path).
pub fn distance_to_path(p: (f64, f64), path: &[(f64, f64)]) -> f64 {
    let dist = |q: (f64, f64)| (p.0 - q.0).hypot(p.1 - q.1);
    match path {
        [] => f64::INFINITY,
        [only] => dist(*only),
        _ => path
            .windows(2)
            .map(|s| dist(project(p, s[0], s[1]).0))
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_to_a_path_is_the_distance_to_its_nearest_segment() {
        let path = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)];
        assert!((distance_to_path((2.0, 0.5), &path) - 0.5).abs() < 1e-12);
        assert!((distance_to_path((5.0, 2.0), &path) - 1.0).abs() < 1e-12);
        assert!((distance_to_path((-3.0, 4.0), &path) - 5.0).abs() < 1e-12);
        assert!((distance_to_path((1.0, 1.0), &[(1.0, 4.0)]) - 3.0).abs() < 1e-12);
        assert_eq!(distance_to_path((0.0, 0.0), &[]), f64::INFINITY);
    }

    #[test]
    fn a_projection_is_clamped_to_the_segment() {
        assert_eq!(
            project((5.0, 1.0), (0.0, 0.0), (4.0, 0.0)),
            ((4.0, 0.0), 1.0)
        );
        assert_eq!(
            project((2.0, 1.0), (0.0, 0.0), (4.0, 0.0)),
            ((2.0, 0.0), 0.5)
        );
        assert_eq!(
            project((2.0, 1.0), (1.0, 1.0), (1.0, 1.0)),
            ((1.0, 1.0), 0.0)
        );
    }
}
