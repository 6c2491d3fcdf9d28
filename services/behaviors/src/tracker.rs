//! Moving-obstacle tracker: laser points the static map does not explain are clustered, and
//! clusters are tracked with a constant-velocity (alpha-beta) filter. Pure: the scan, the robot
//! pose, `now` and a static-map distance function come in; tracks go out.

use strata_interfaces::msg::{LaserScan, Pose2D};

/// Tracker parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// A point farther than this from the static map is unexplained, metres.
    pub unexplained_m: f64,
    /// Consecutive points closer than this belong to one cluster, metres.
    pub cluster_gap_m: f64,
    /// A cluster within this of a track's prediction updates it, metres.
    pub gate_m: f64,
    /// Position gain of the alpha-beta filter.
    pub alpha: f64,
    /// Velocity gain of the alpha-beta filter.
    pub beta: f64,
    /// A track not seen for this long is dropped, seconds.
    pub max_age_s: f64,
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            unexplained_m: 0.15,
            cluster_gap_m: 0.2,
            gate_m: 0.6,
            alpha: 0.5,
            beta: 0.3,
            max_age_s: 1.0,
        }
    }
}

/// A cluster of unexplained points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cluster {
    /// Centroid, map frame.
    pub centre: (f64, f64),
    /// Radius of a circle around the points (at least half the gap).
    pub radius_m: f64,
}

/// A tracked obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Stable identifier.
    pub id: u32,
    /// Position, map frame.
    pub position: (f64, f64),
    /// Velocity, m/s.
    pub velocity: (f64, f64),
    /// Radius, metres.
    pub radius_m: f64,
    /// Last update, seconds.
    pub seen_s: f64,
    /// Updates so far.
    pub n_updates: u32,
}

/// Clusters of the scan's points that `static_distance` does not explain.
pub fn clusters(
    scan: &LaserScan,
    sensor: Pose2D,
    static_distance: impl Fn(f64, f64) -> f64,
    p: &TrackerParams,
) -> Vec<Cluster> {
    let Ok(ranges) = scan.ranges_m.as_slice() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let flush = |current: &mut Vec<(f64, f64)>, out: &mut Vec<Cluster>| {
        if current.len() >= 2 {
            let n = current.len() as f64;
            let c = (
                current.iter().map(|q| q.0).sum::<f64>() / n,
                current.iter().map(|q| q.1).sum::<f64>() / n,
            );
            let r = current
                .iter()
                .map(|q| (q.0 - c.0).hypot(q.1 - c.1))
                .fold(p.cluster_gap_m / 2.0, f64::max);
            out.push(Cluster {
                centre: c,
                radius_m: r,
            });
        }
        current.clear();
    };
    for (i, &r) in ranges.iter().enumerate() {
        let r = f64::from(r);
        if !(r.is_finite() && r < f64::from(scan.range_max_m) && r >= f64::from(scan.range_min_m)) {
            flush(&mut current, &mut out);
            continue;
        }
        let a = sensor.theta_rad
            + f64::from(scan.angle_min_rad)
            + f64::from(scan.angle_increment_rad) * i as f64;
        let q = (sensor.x_m + r * a.cos(), sensor.y_m + r * a.sin());
        if static_distance(q.0, q.1) <= p.unexplained_m {
            flush(&mut current, &mut out);
            continue;
        }
        if let Some(last) = current.last() {
            if (last.0 - q.0).hypot(last.1 - q.1) > p.cluster_gap_m {
                flush(&mut current, &mut out);
            }
        }
        current.push(q);
    }
    flush(&mut current, &mut out);
    out
}

/// The tracks' state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tracker {
    tracks: Vec<Track>,
    next_id: u32,
}

impl Tracker {
    /// The live tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Updates with the clusters seen at `now_s`.
    pub fn update(&mut self, now_s: f64, seen: &[Cluster], p: &TrackerParams) {
        let mut used = vec![false; seen.len()];
        for track in &mut self.tracks {
            let predicted = (
                track.position.0 + track.velocity.0 * (now_s - track.seen_s),
                track.position.1 + track.velocity.1 * (now_s - track.seen_s),
            );
            let best = seen
                .iter()
                .enumerate()
                .filter(|(k, _)| !used[*k])
                .map(|(k, c)| {
                    (
                        k,
                        (c.centre.0 - predicted.0).hypot(c.centre.1 - predicted.1),
                    )
                })
                .filter(|&(_, d)| d <= p.gate_m)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((k, _)) = best {
                used[k] = true;
                let c = seen[k];
                let since = now_s - track.seen_s;
                let residual = (c.centre.0 - predicted.0, c.centre.1 - predicted.1);
                track.position = (
                    predicted.0 + p.alpha * residual.0,
                    predicted.1 + p.alpha * residual.1,
                );
                if since > 0.0 {
                    track.velocity = (
                        track.velocity.0 + p.beta * residual.0 / since,
                        track.velocity.1 + p.beta * residual.1 / since,
                    );
                }
                track.radius_m = 0.8 * track.radius_m + 0.2 * c.radius_m;
                track.seen_s = now_s;
                track.n_updates += 1;
            }
        }
        self.tracks.retain(|t| now_s - t.seen_s <= p.max_age_s);
        for (k, c) in seen.iter().enumerate() {
            if !used[k] {
                self.tracks.push(Track {
                    id: self.next_id,
                    position: c.centre,
                    velocity: (0.0, 0.0),
                    radius_m: c.radius_m,
                    seen_s: now_s,
                    n_updates: 1,
                });
                self.next_id = self.next_id.wrapping_add(1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scan from `sensor` of a circle at `c` with radius `r`, in an otherwise empty world
    /// bounded by a wall at x = 10 (which the static map explains).
    fn scan_of(sensor: Pose2D, c: (f64, f64), r: f64) -> LaserScan {
        let mut s = LaserScan {
            angle_min_rad: -1.5,
            angle_increment_rad: 3.0 / 299.0,
            range_min_m: 0.05,
            range_max_m: 20.0,
            ..Default::default()
        };
        for i in 0..300 {
            let a = sensor.theta_rad - 1.5 + 3.0 / 299.0 * i as f64;
            let d = (a.cos(), a.sin());
            let f = (sensor.x_m - c.0, sensor.y_m - c.1);
            let b = f.0 * d.0 + f.1 * d.1;
            let disc = b * b - (f.0 * f.0 + f.1 * f.1 - r * r);
            let wall = if d.0 > 1e-9 {
                (10.0 - sensor.x_m) / d.0
            } else {
                20.0
            };
            let range = if disc >= 0.0 && -b - disc.sqrt() > 0.0 {
                (-b - disc.sqrt()).min(wall)
            } else {
                wall
            };
            let _ = s.ranges_m.push(range.min(20.0) as f32);
        }
        s
    }

    #[test]
    fn a_moving_circle_is_tracked_with_its_velocity_and_the_wall_is_ignored() {
        let p = TrackerParams::default();
        let wall = |x: f64, _y: f64| (10.0 - x).abs();
        let mut tracker = Tracker::default();
        let sensor = Pose2D::default();
        let v = (0.0, 0.5);
        for k in 0..40 {
            let t = f64::from(k) * 0.1;
            let c = (4.0, -1.0 + v.1 * t);
            let found = clusters(&scan_of(sensor, c, 0.3), sensor, wall, &p);
            assert_eq!(found.len(), 1, "only the circle is unexplained at t = {t}");
            tracker.update(t, &found, &p);
        }
        let tracks = tracker.tracks();
        assert_eq!(tracks.len(), 1);
        let t = tracks[0];
        assert!(
            (t.velocity.0 - v.0).abs() < 0.05 && (t.velocity.1 - v.1).abs() < 0.05,
            "{t:?}"
        );
        assert_eq!(t.id, 0, "one stable track");
    }

    #[test]
    fn tracks_expire_when_no_longer_seen() {
        let p = TrackerParams::default();
        let mut tracker = Tracker::default();
        tracker.update(
            0.0,
            &[Cluster {
                centre: (1.0, 1.0),
                radius_m: 0.2,
            }],
            &p,
        );
        tracker.update(0.5, &[], &p);
        assert_eq!(tracker.tracks().len(), 1);
        tracker.update(1.6, &[], &p);
        assert!(tracker.tracks().is_empty());
    }
}
