//! Plausibility checks of received messages, for the receivers' own limits.
//!
//! Shared memory hands a receiver whatever bytes the publisher wrote. The checked accessors
//! (`EnumField::get`, `Flag::get`, `Bounded::as_slice`) refuse invalid enums, flags and
//! lengths; these checks add what the types cannot say: numbers must be finite and within
//! what any robot could measure or command. A receiver refuses a message that fails and counts
//! it (`Node::reject`), and carries on with the last good one.

use crate::msg::{
    HopperCommand, HopperSensors, HopperTarget, LaserScan, LocalizationStatus, Odometry, Pose2D,
    PoseEstimate, TrackedObstacles, Twist2D, VelocityCommand, WheelCommand, WheelState,
};

/// Farther than this from the map's origin is no pose (metres).
pub const MAX_COORDINATE_M: f64 = 1.0e5;
/// Faster than this is no robot (m/s, rad/s).
pub const MAX_SPEED: f64 = 100.0;
/// Wheel speeds beyond this are no motor (rad/s).
pub const MAX_WHEEL_RADPS: f64 = 1.0e4;

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Implausible(pub String);

/// A received message's plausibility check.
pub trait Check {
    /// `Ok` when every field is usable.
    fn check(&self) -> Result<(), Implausible>;
}

fn finite_within(what: &str, v: f64, limit: f64) -> Result<(), Implausible> {
    if v.is_finite() && v.abs() <= limit {
        Ok(())
    } else {
        Err(Implausible(format!(
            "{what} = {v} (at most {limit} in size)"
        )))
    }
}

fn pose(p: &Pose2D) -> Result<(), Implausible> {
    finite_within("x_m", p.x_m, MAX_COORDINATE_M)?;
    finite_within("y_m", p.y_m, MAX_COORDINATE_M)?;
    finite_within("theta_rad", p.theta_rad, 1.0e3)
}

fn twist(t: &Twist2D) -> Result<(), Implausible> {
    finite_within("v_mps", t.v_mps, MAX_SPEED)?;
    finite_within("omega_radps", t.omega_radps, MAX_SPEED)
}

/// Longer than this is no leg, higher than this no hop (metres).
pub const MAX_HOPPER_LENGTH_M: f64 = 10.0;
/// More than this is no accelerometer reading (m/s², about 100 g).
pub const MAX_ACCEL_MPS2: f64 = 1000.0;
/// More than this is no leg actuator's force (newtons).
pub const MAX_LEG_FORCE_N: f64 = 1.0e5;

impl Check for HopperSensors {
    fn check(&self) -> Result<(), Implausible> {
        finite_within("leg_length_m", self.leg_length_m, MAX_HOPPER_LENGTH_M)?;
        finite_within("accel_mps2", self.accel_mps2, MAX_ACCEL_MPS2)?;
        self.contact
            .get()
            .map_err(|e| Implausible(format!("contact: {e}")))?;
        Ok(())
    }
}

impl Check for HopperCommand {
    fn check(&self) -> Result<(), Implausible> {
        finite_within("leg_force_n", self.leg_force_n, MAX_LEG_FORCE_N)
    }
}

impl Check for HopperTarget {
    fn check(&self) -> Result<(), Implausible> {
        finite_within("apex_m", self.apex_m, MAX_HOPPER_LENGTH_M)
    }
}

impl Check for PoseEstimate {
    fn check(&self) -> Result<(), Implausible> {
        pose(&self.pose)?;
        let c = &self.covariance;
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(Implausible(format!("covariance[{i}] = {}", c[i])));
        }
        if let Some(i) = [0, 4, 8].into_iter().find(|&i| c[i] < 0.0) {
            return Err(Implausible(format!(
                "covariance[{i}] = {}: a variance is not negative",
                c[i]
            )));
        }
        for (a, b) in [(1, 3), (2, 6), (5, 7)] {
            if (c[a] - c[b]).abs() > 1e-9 * (1.0 + c[a].abs()) {
                return Err(Implausible(format!(
                    "covariance[{a}] = {} but covariance[{b}] = {}: not symmetric",
                    c[a], c[b]
                )));
            }
        }
        Ok(())
    }
}

impl Check for LocalizationStatus {
    fn check(&self) -> Result<(), Implausible> {
        self.state
            .get()
            .map_err(|e| Implausible(format!("state: {e}")))?;
        self.method
            .get()
            .map_err(|e| Implausible(format!("method: {e}")))?;
        pose(&self.map_to_odom)?;
        for (what, v) in [
            ("n_eff", self.n_eff),
            ("match_score", self.match_score),
            ("correction_age_s", self.correction_age_s),
        ] {
            finite_within(what, v, 1.0e9)?;
        }
        Ok(())
    }
}

impl Check for Odometry {
    fn check(&self) -> Result<(), Implausible> {
        pose(&self.pose)?;
        twist(&self.twist)?;
        if !(self.distance_m >= 0.0 && self.distance_m.is_finite()) {
            return Err(Implausible(format!("distance_m = {}", self.distance_m)));
        }
        Ok(())
    }
}

impl Check for VelocityCommand {
    fn check(&self) -> Result<(), Implausible> {
        twist(&self.twist)
    }
}

impl Check for WheelCommand {
    fn check(&self) -> Result<(), Implausible> {
        self.mode
            .get()
            .map_err(|e| Implausible(format!("mode: {e}")))?;
        finite_within("left", self.left, MAX_WHEEL_RADPS)?;
        finite_within("right", self.right, MAX_WHEEL_RADPS)
    }
}

impl Check for WheelState {
    fn check(&self) -> Result<(), Implausible> {
        if self.ticks_per_rev == 0 || self.ticks_per_rev > 1 << 24 {
            return Err(Implausible(format!(
                "ticks_per_rev = {}",
                self.ticks_per_rev
            )));
        }
        finite_within("left_radps", self.left_radps, MAX_WHEEL_RADPS)?;
        finite_within("right_radps", self.right_radps, MAX_WHEEL_RADPS)
    }
}

impl Check for LaserScan {
    /// The scan's frame must be usable; single beams may be NaN or out of range (no return),
    /// which the users of the ranges skip.
    fn check(&self) -> Result<(), Implausible> {
        let ranges = self
            .ranges_m
            .as_slice()
            .map_err(|e| Implausible(format!("ranges_m: {e}")))?;
        let angle = |what, v: f32| finite_within(what, f64::from(v), 1.0e3);
        angle("angle_min_rad", self.angle_min_rad)?;
        angle("angle_increment_rad", self.angle_increment_rad)?;
        // The beams must fit their angles: several beams need a step between them, and all of
        // them at most one turn (a count that disagrees with the angles is a broken driver).
        let step = f64::from(self.angle_increment_rad).abs();
        let span = step * ranges.len().saturating_sub(1) as f64;
        if ranges.len() > 1 && (step == 0.0 || span > std::f64::consts::TAU + 1e-6) {
            return Err(Implausible(format!(
                "{} beams {} rad apart do not fit one turn",
                ranges.len(),
                self.angle_increment_rad
            )));
        }
        if !(self.range_min_m >= 0.0
            && self.range_min_m.is_finite()
            && self.range_max_m > self.range_min_m
            && self.range_max_m < 1.0e4)
        {
            return Err(Implausible(format!(
                "range_min_m = {}, range_max_m = {}",
                self.range_min_m, self.range_max_m
            )));
        }
        Ok(())
    }
}

impl Check for TrackedObstacles {
    fn check(&self) -> Result<(), Implausible> {
        let list = self
            .obstacles
            .as_slice()
            .map_err(|e| Implausible(format!("obstacles: {e}")))?;
        for (i, o) in list.iter().enumerate() {
            let at = |what: &str| format!("obstacles[{i}].{what}");
            finite_within(&at("x_m"), o.position.x_m, MAX_COORDINATE_M)?;
            finite_within(&at("y_m"), o.position.y_m, MAX_COORDINATE_M)?;
            finite_within(&at("vx_mps"), o.vx_mps, MAX_SPEED)?;
            finite_within(&at("vy_mps"), o.vy_mps, MAX_SPEED)?;
            if !(o.radius_m.is_finite() && (0.0..=100.0).contains(&o.radius_m)) {
                return Err(Implausible(format!("{} = {}", at("radius_m"), o.radius_m)));
            }
            o.person
                .get()
                .map_err(|e| Implausible(format!("{}: {e}", at("person"))))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::WheelCommandMode;
    use crate::EnumField;

    #[test]
    fn tracked_obstacles_with_bad_numbers_or_flags_are_refused_by_name() {
        use crate::msg::TrackedObstacle;
        let good = TrackedObstacle {
            radius_m: 0.2,
            person: crate::Flag::new(true),
            ..Default::default()
        };
        let mut t = TrackedObstacles {
            obstacles: crate::Bounded::from_slice(&[good, good]).unwrap(),
            ..Default::default()
        };
        assert_eq!(t.check(), Ok(()));
        let mut bad = good;
        bad.vy_mps = f64::INFINITY;
        t.obstacles = crate::Bounded::from_slice(&[good, bad]).unwrap();
        assert!(t.check().unwrap_err().0.contains("obstacles[1].vy_mps"));
        bad = good;
        bad.radius_m = -1.0;
        t.obstacles = crate::Bounded::from_slice(&[bad]).unwrap();
        assert!(t.check().unwrap_err().0.contains("obstacles[0].radius_m"));
    }

    #[test]
    fn good_messages_pass_and_bad_numbers_are_named() {
        let mut p = PoseEstimate::default();
        assert_eq!(p.check(), Ok(()));
        p.pose.x_m = f64::NAN;
        assert!(p.check().unwrap_err().0.contains("x_m = NaN"));
        p.pose.x_m = 2.0e5;
        assert!(p.check().is_err());
        p.pose.x_m = 1.0;
        p.covariance = PoseEstimate::diagonal(0.1, 0.05);
        assert_eq!(p.check(), Ok(()));
        p.covariance[8] = -1.0;
        assert!(p.check().unwrap_err().0.contains("covariance[8] = -1"));
        p.covariance[8] = 0.0;
        p.covariance[1] = 0.01;
        assert!(p.check().unwrap_err().0.contains("not symmetric"));
        p.covariance[1] = f64::INFINITY;
        assert!(p.check().unwrap_err().0.contains("covariance[1] = inf"));

        let mut c = VelocityCommand::default();
        c.twist.v_mps = 0.5;
        assert_eq!(c.check(), Ok(()));
        c.twist.omega_radps = f64::INFINITY;
        assert!(c.check().unwrap_err().0.contains("omega_radps"));

        let mut w = WheelCommand {
            mode: EnumField::new(WheelCommandMode::Speed),
            ..Default::default()
        };
        assert_eq!(w.check(), Ok(()));
        w.mode = EnumField::from_raw(99);
        assert!(w.check().unwrap_err().0.starts_with("mode"));

        let s = WheelState::default();
        assert!(s.check().unwrap_err().0.contains("ticks_per_rev = 0"));
    }

    #[test]
    fn a_scan_needs_a_usable_frame_but_may_have_beams_without_returns() {
        let mut s = LaserScan {
            angle_increment_rad: 0.01,
            range_min_m: 0.05,
            range_max_m: 8.0,
            ..Default::default()
        };
        s.ranges_m.set(&[1.0, f32::NAN, 9.0]).unwrap();
        assert_eq!(s.check(), Ok(()));
        s.ranges_m.set_raw_len(5000);
        assert!(s.check().unwrap_err().0.starts_with("ranges_m"));
        s.ranges_m.set_raw_len(3);
        // 1,000 beams a tenth of a radian apart span 100 rad; 3 beams with no step, one point.
        let mut wide = s;
        wide.ranges_m.set(&[1.0; 1000]).unwrap();
        wide.angle_increment_rad = 0.1;
        assert!(wide.check().unwrap_err().0.contains("do not fit one turn"));
        wide.angle_increment_rad = std::f32::consts::TAU / 1000.0;
        assert_eq!(wide.check(), Ok(()));
        wide.ranges_m.set(&[1.0; 3]).unwrap();
        wide.angle_increment_rad = 0.0;
        assert!(wide.check().unwrap_err().0.contains("do not fit one turn"));
        s.range_max_m = f32::NAN;
        assert!(s.check().is_err());
    }

    #[test]
    fn random_bytes_never_panic_a_check() {
        use proptest::prelude::*;
        fn from_bytes<T: Copy>(bytes: &[u8]) -> T {
            assert!(bytes.len() >= std::mem::size_of::<T>());
            // SAFETY: the catalogue's messages are valid for any bit pattern, and the read is
            // unaligned-safe.
            unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
        }
        proptest!(|(bytes in proptest::collection::vec(any::<u8>(), 8192))| {
            let _ = from_bytes::<PoseEstimate>(&bytes).check();
            let _ = from_bytes::<Odometry>(&bytes).check();
            let _ = from_bytes::<VelocityCommand>(&bytes).check();
            let _ = from_bytes::<WheelCommand>(&bytes).check();
            let _ = from_bytes::<WheelState>(&bytes).check();
            let _ = from_bytes::<LaserScan>(&bytes).check();
        });
    }
}
