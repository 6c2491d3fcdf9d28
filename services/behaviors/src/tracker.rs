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
    /// A residual larger than this is a manoeuvre (a walker turning round or stopping), metres:
    /// the velocity then follows with [`TrackerParams::manoeuvre_beta`].
    pub manoeuvre_m: f64,
    /// Velocity gain during a manoeuvre.
    pub manoeuvre_beta: f64,
    /// A track faster than this after three updates has moved (it is a person), m/s.
    pub moved_mps: f64,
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
            manoeuvre_m: 0.08,
            manoeuvre_beta: 0.7,
            moved_mps: 0.15,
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
    /// Scans in a row that did not see it.
    pub missed: u32,
    /// Whether it has been seen moving (a person, also while pausing).
    pub moved: bool,
}

impl Track {
    /// The track as a disc moving at its velocity, for prediction.
    pub fn disc(&self) -> crate::dwa::MovingDisc {
        crate::dwa::MovingDisc {
            position: self.position,
            velocity: self.velocity,
            radius_m: self.radius_m,
        }
    }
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
    // Each beam's unexplained hit, if it has one.
    let unexplained: Vec<Option<(f64, f64)>> = ranges
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let r = f64::from(r);
            if !(r.is_finite()
                && r < f64::from(scan.range_max_m)
                && r >= f64::from(scan.range_min_m))
            {
                return None;
            }
            let a = sensor.theta_rad
                + f64::from(scan.angle_min_rad)
                + f64::from(scan.angle_increment_rad) * i as f64;
            let q = (sensor.x_m + r * a.cos(), sensor.y_m + r * a.sin());
            (static_distance(q.0, q.1) > p.unexplained_m).then_some(q)
        })
        .collect();
    // A full circle has no first beam: start after a beam without an unexplained hit, so a
    // person right behind the robot is one cluster, not two halves at the seam.
    let n = unexplained.len();
    let full_circle =
        f64::from(scan.angle_increment_rad).abs() * n as f64 >= std::f64::consts::TAU - 1e-3;
    let first = if full_circle {
        unexplained.iter().position(Option::is_none).unwrap_or(0)
    } else {
        0
    };
    for k in 0..n {
        let Some(q) = unexplained[(first + k) % n] else {
            flush(&mut current, &mut out);
            continue;
        };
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
    /// Scans in a row that must miss a track, beside its age, before it is dropped.
    pub const MIN_MISSED: u32 = 3;

    /// The live tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Updates with the clusters seen at `now_s`. Clusters go to tracks by global nearest
    /// neighbour: every (track, cluster) pair within the gate of the track's prediction, closest
    /// first, so two walkers passing close keep their own tracks whatever the tracks' order.
    pub fn update(&mut self, now_s: f64, seen: &[Cluster], p: &TrackerParams) {
        let predicted: Vec<(f64, f64)> = self
            .tracks
            .iter()
            .map(|t| {
                (
                    t.position.0 + t.velocity.0 * (now_s - t.seen_s),
                    t.position.1 + t.velocity.1 * (now_s - t.seen_s),
                )
            })
            .collect();
        let mut pairs: Vec<(f64, usize, usize)> = predicted
            .iter()
            .enumerate()
            .flat_map(|(i, q)| {
                seen.iter().enumerate().filter_map(move |(k, c)| {
                    let d = (c.centre.0 - q.0).hypot(c.centre.1 - q.1);
                    (d <= p.gate_m).then_some((d, i, k))
                })
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut used = vec![false; seen.len()];
        let mut updated = vec![false; self.tracks.len()];
        for (_, i, k) in pairs {
            if used[k] || updated[i] {
                continue;
            }
            used[k] = true;
            updated[i] = true;
            let track = &mut self.tracks[i];
            let c = seen[k];
            let since = now_s - track.seen_s;
            let q = predicted[i];
            let residual = (c.centre.0 - q.0, c.centre.1 - q.1);
            track.position = (q.0 + p.alpha * residual.0, q.1 + p.alpha * residual.1);
            if since > 0.0 {
                let beta = if residual.0.hypot(residual.1) > p.manoeuvre_m {
                    p.manoeuvre_beta
                } else {
                    p.beta
                };
                track.velocity = (
                    track.velocity.0 + beta * residual.0 / since,
                    track.velocity.1 + beta * residual.1 / since,
                );
            }
            track.radius_m = 0.8 * track.radius_m + 0.2 * c.radius_m;
            track.seen_s = now_s;
            track.n_updates += 1;
            track.missed = 0;
            if track.n_updates >= 3 && track.velocity.0.hypot(track.velocity.1) >= p.moved_mps {
                track.moved = true;
            }
        }
        for (track, _) in self.tracks.iter_mut().zip(&updated).filter(|(_, &u)| !u) {
            track.missed += 1;
        }
        // Dropped when unseen for `max_age_s` over at least `MIN_MISSED` scans: a laser that
        // went silent for longer (no scans, so nothing seen or missed) keeps its people, to be
        // found again near where their velocity took them.
        self.tracks
            .retain(|t| now_s - t.seen_s <= p.max_age_s || t.missed < Self::MIN_MISSED);
        for (k, c) in seen.iter().enumerate() {
            if !used[k] {
                self.tracks.push(Track {
                    id: self.next_id,
                    position: c.centre,
                    velocity: (0.0, 0.0),
                    radius_m: c.radius_m,
                    seen_s: now_s,
                    n_updates: 1,
                    missed: 0,
                    moved: false,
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
    fn a_walker_turning_round_at_close_range_keeps_its_track_and_its_velocity_follows() {
        let p = TrackerParams::default();
        let wall = |x: f64, _y: f64| (10.0 - x).abs();
        let mut tracker = Tracker::default();
        let sensor = Pose2D::default();
        // 1.2 m ahead, walking across at 0.6 m/s, turning round at t = 2 s.
        let y_at = |t: f64| {
            if t <= 2.0 {
                -0.6 + 0.6 * t
            } else {
                0.6 - 0.6 * (t - 2.0)
            }
        };
        let mut vy_after = Vec::new();
        for k in 0..40 {
            let t = f64::from(k) * 0.1;
            let found = clusters(&scan_of(sensor, (1.2, y_at(t)), 0.25), sensor, wall, &p);
            tracker.update(t, &found, &p);
            assert_eq!(tracker.tracks().len(), 1, "t = {t}: {:?}", tracker.tracks());
            assert_eq!(tracker.tracks()[0].id, 0, "one track throughout");
            if t > 2.0 {
                vy_after.push((t, tracker.tracks()[0].velocity.1));
            }
        }
        // Within 0.4 s of the turn the velocity points the new way at over half the speed
        // (with the plain gain alone it takes about twice as long).
        let (t, vy) = vy_after
            .iter()
            .copied()
            .find(|&(_, vy)| vy < -0.3)
            .expect("follows");
        assert!(t <= 2.45, "velocity {vy} only at {t}");
        assert!(tracker.tracks()[0].moved);
    }

    #[test]
    fn two_walkers_passing_close_keep_their_own_tracks() {
        let p = TrackerParams::default();
        let mut tracker = Tracker::default();
        // Head-on along x, 0.45 m apart sideways; the second track is listed first after the
        // first update swaps their order, so a per-track greedy choice would take the wrong one.
        let at = |t: f64| [(-2.0 + 0.6 * t, 0.0), (2.0 - 0.6 * t, 0.45)];
        let mut ids = None;
        for k in 0..70 {
            let t = f64::from(k) * 0.1;
            let seen: Vec<Cluster> = at(t)
                .iter()
                .map(|&centre| Cluster {
                    centre,
                    radius_m: 0.15,
                })
                .collect();
            tracker.update(t, &seen, &p);
            let by_side = |y: f64| {
                tracker
                    .tracks()
                    .iter()
                    .find(|tr| (tr.position.1 - y).abs() < 0.2)
                    .map(|tr| (tr.id, tr.velocity.0))
            };
            let (a, b) = (by_side(0.0).expect("first"), by_side(0.45).expect("second"));
            assert_eq!(tracker.tracks().len(), 2, "t = {t}");
            if k >= 5 {
                assert!(a.1 > 0.3 && b.1 < -0.3, "t = {t}: velocities {a:?} {b:?}");
            }
            let now = (a.0, b.0);
            assert_eq!(*ids.get_or_insert(now), now, "t = {t}: tracks swapped");
        }
    }

    #[test]
    fn a_person_behind_a_full_circle_laser_is_one_cluster() {
        let p = TrackerParams::default();
        let n = 360;
        let mut s = LaserScan {
            angle_min_rad: -std::f32::consts::PI,
            angle_increment_rad: std::f32::consts::TAU / n as f32,
            range_min_m: 0.05,
            range_max_m: 8.0,
            ..Default::default()
        };
        // Something 1 m behind, seen by the beams round ±180°.
        for i in 0..n {
            let a = -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / n as f64;
            let behind = std::f64::consts::PI - a.abs() < 0.2;
            let _ = s.ranges_m.push(if behind { 1.0 } else { 9.0 });
        }
        let found = clusters(&s, Pose2D::default(), |_, _| f64::INFINITY, &p);
        assert_eq!(found.len(), 1, "{found:?}");
        assert!((found[0].centre.0 + 1.0).abs() < 0.05, "{found:?}");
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
        // Scans at 10 Hz that do not see it: kept for max_age_s (1 s), then dropped.
        for k in 1..=10 {
            tracker.update(0.1 * f64::from(k), &[], &p);
            assert_eq!(tracker.tracks().len(), 1, "at {k}");
        }
        tracker.update(1.1, &[], &p);
        assert!(tracker.tracks().is_empty());
    }

    #[test]
    fn a_silent_laser_keeps_its_people_and_finds_them_again_where_they_walked() {
        let p = TrackerParams::default();
        let mut tracker = Tracker::default();
        // A walker at 0.3 m/s along x, seen at 10 Hz for a second.
        let at = |t: f64| Cluster {
            centre: (1.0 + 0.3 * t, 2.0),
            radius_m: 0.2,
        };
        for k in 0..=10 {
            let t = 0.1 * f64::from(k);
            tracker.update(t, &[at(t)], &p);
        }
        let id = tracker.tracks()[0].id;
        assert!(tracker.tracks()[0].moved);
        // No scan for 2 s (a dropped driver), then scans again: one scan that misses them
        // keeps the track, and the next that sees them 0.6 m on updates the same track.
        tracker.update(3.0, &[], &p);
        assert_eq!(tracker.tracks().len(), 1);
        tracker.update(3.1, &[at(3.1)], &p);
        assert_eq!(tracker.tracks().len(), 1, "{:?}", tracker.tracks());
        let t = &tracker.tracks()[0];
        assert_eq!(t.id, id);
        assert!(t.moved && t.missed == 0);
        assert!((t.position.0 - at(3.1).centre.0).abs() < 0.05, "{t:?}");
    }
}
