//! Recent poses by stamp, to place a sensor reading with the pose the robot had when it was
//! taken rather than the latest one: at 1 rad/s, 100 ms of scan age is 5.7° of heading, and a
//! wall point 4 m away lands 0.4 m off.

use std::collections::VecDeque;

use strata_interfaces::msg::Pose2D;

/// The last poses received, oldest first.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    samples: VecDeque<(u64, Pose2D)>,
    capacity: usize,
}

/// `a` wrapped to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if t <= -std::f64::consts::PI {
        t + std::f64::consts::TAU
    } else {
        t
    }
}

impl PoseHistory {
    /// A history of at most `capacity` poses (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            samples: VecDeque::with_capacity(capacity.max(1)),
            capacity: capacity.max(1),
        }
    }

    /// A pose stamped `stamp_ns`. One older than the newest kept (a restarted publisher, a
    /// replay started again) starts the history anew.
    pub fn push(&mut self, stamp_ns: u64, pose: Pose2D) {
        if self.samples.back().is_some_and(|&(t, _)| stamp_ns < t) {
            self.samples.clear();
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((stamp_ns, pose));
    }

    /// The newest pose and its stamp.
    pub fn latest(&self) -> Option<(u64, Pose2D)> {
        self.samples.back().copied()
    }

    /// The pose at `stamp_ns`: interpolated between the poses around it (the heading the short
    /// way round), the oldest before the history, the newest after it.
    pub fn at(&self, stamp_ns: u64) -> Option<Pose2D> {
        let h = &self.samples;
        let &(t_last, last) = h.back()?;
        if stamp_ns >= t_last {
            return Some(last);
        }
        let i = h.partition_point(|&(t, _)| t <= stamp_ns);
        if i == 0 {
            return Some(h[0].1);
        }
        let ((ta, a), (tb, b)) = (h[i - 1], h[i]);
        Some(lerp(a, b, (stamp_ns - ta) as f64 / (tb - ta).max(1) as f64))
    }
}

/// The pose a share `s` of the way from `a` to `b` (the heading the short way round).
pub fn lerp(a: Pose2D, b: Pose2D, s: f64) -> Pose2D {
    Pose2D {
        x_m: a.x_m + s * (b.x_m - a.x_m),
        y_m: a.y_m + s * (b.y_m - a.y_m),
        theta_rad: wrap_angle(a.theta_rad + s * wrap_angle(b.theta_rad - a.theta_rad)),
    }
}

/// The pose at `stamp_ns` in `samples` (stamp order), as [`PoseHistory::at`] gives it.
pub fn at(samples: &[(u64, Pose2D)], stamp_ns: u64) -> Option<Pose2D> {
    let &(t_last, last) = samples.last()?;
    if stamp_ns >= t_last {
        return Some(last);
    }
    let i = samples.partition_point(|&(t, _)| t <= stamp_ns);
    if i == 0 {
        return Some(samples[0].1);
    }
    let ((ta, a), (tb, b)) = (samples[i - 1], samples[i]);
    Some(lerp(a, b, (stamp_ns - ta) as f64 / (tb - ta).max(1) as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, t: f64) -> Pose2D {
        Pose2D {
            x_m: x,
            y_m: 0.0,
            theta_rad: t,
        }
    }

    #[test]
    fn a_reading_gets_the_pose_of_its_stamp() {
        let mut h = PoseHistory::new(3);
        assert!(h.at(0).is_none());
        h.push(100, p(1.0, 3.0));
        h.push(200, p(2.0, -3.0));
        // Half-way: x 1.5, the heading through ±π (3.0 and −3.0 are 0.283 rad apart).
        let m = h.at(150).unwrap();
        assert!((m.x_m - 1.5).abs() < 1e-12);
        assert!(
            (wrap_angle(m.theta_rad - std::f64::consts::PI)).abs() < 1e-9,
            "{m:?}"
        );
        assert_eq!(h.at(50).unwrap().x_m, 1.0);
        assert_eq!(h.at(999).unwrap().x_m, 2.0);
        // Capacity 3: the oldest goes.
        h.push(300, p(3.0, 0.0));
        h.push(400, p(4.0, 0.0));
        assert_eq!(h.at(100).unwrap().x_m, 2.0);
        // An older stamp starts again.
        h.push(10, p(9.0, 0.0));
        assert_eq!(h.latest(), Some((10, p(9.0, 0.0))));
        assert_eq!(h.at(400).unwrap().x_m, 9.0);
    }
}
