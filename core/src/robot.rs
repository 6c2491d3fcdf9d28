//! The physical robot: its footprint, wheels, motion limits and where its laser sits. Every
//! process reads the same description from the manifest's `[robot]` table.

use serde::{Deserialize, Serialize};
use strata_interfaces::msg::Pose2D;

/// Velocity and acceleration limits: the one set the simulator's plant, motion control's limiter
/// and behaviors' local planners obey.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionLimits {
    /// Forward speed limit, m/s.
    pub max_speed_mps: f64,
    /// Reverse speed limit (a positive number), m/s.
    pub max_reverse_speed_mps: f64,
    /// Yaw rate limit, rad/s.
    pub max_yaw_rate_radps: f64,
    /// Linear acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Braking limit, m/s².
    pub max_decel_mps2: f64,
    /// Yaw acceleration limit, rad/s².
    pub max_yaw_accel_radps2: f64,
}

impl MotionLimits {
    /// Checks every limit: finite, positive (the reverse speed may be 0). `Err` names the key.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("max_speed_mps", self.max_speed_mps),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_decel_mps2", self.max_decel_mps2),
            ("max_yaw_accel_radps2", self.max_yaw_accel_radps2),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((
                    key,
                    format!("must be a finite number greater than 0, got {v}"),
                ));
            }
        }
        if !(self.max_reverse_speed_mps.is_finite() && self.max_reverse_speed_mps >= 0.0) {
            return Err((
                "max_reverse_speed_mps",
                "must be a finite number, 0 or more".into(),
            ));
        }
        Ok(())
    }

    /// The distance needed to stop from `speed_mps` at the braking limit, metres.
    pub fn braking_distance_m(&self, speed_mps: f64) -> f64 {
        speed_mps * speed_mps / (2.0 * self.max_decel_mps2)
    }
}

/// The physical robot. In TOML the limits sit beside the geometry, in one flat `[robot]` table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "RobotTable", into = "RobotTable")]
pub struct RobotDescription {
    /// Radius of the circular footprint, metres.
    pub footprint_radius_m: f64,
    /// Nominal wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Nominal distance between the wheels' contact points, metres.
    pub wheelbase_m: f64,
    /// Velocity and acceleration limits.
    pub limits: MotionLimits,
    /// Where the laser sits on the robot.
    pub laser_mount: MountPose,
}

impl RobotDescription {
    /// A small indoor differential-drive robot (0.25 m footprint, 5 cm wheels 0.35 m apart,
    /// 1 m/s, laser at the centre): a starting point for examples and tests.
    pub fn example() -> Self {
        Self {
            footprint_radius_m: 0.25,
            wheel_radius_m: 0.05,
            wheelbase_m: 0.35,
            limits: MotionLimits {
                max_speed_mps: 1.0,
                max_reverse_speed_mps: 0.2,
                max_yaw_rate_radps: 2.0,
                max_accel_mps2: 1.0,
                max_decel_mps2: 2.0,
                max_yaw_accel_radps2: 4.0,
            },
            laser_mount: MountPose::default(),
        }
    }

    /// Checks every number. `Err` names the key (relative to `[robot]`) and the problem.
    pub fn check(&self) -> Result<(), (String, String)> {
        let positive = [
            ("footprint_radius_m", self.footprint_radius_m),
            ("wheel_radius_m", self.wheel_radius_m),
            ("wheelbase_m", self.wheelbase_m),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((
                    key.into(),
                    format!("must be a finite number greater than 0, got {v}"),
                ));
            }
        }
        self.limits.check().map_err(|(k, m)| (k.to_string(), m))?;
        let m = self.laser_mount;
        if ![m.x_m, m.y_m, m.theta_rad].iter().all(|v| v.is_finite()) {
            return Err(("laser_mount".into(), "must hold finite numbers".into()));
        }
        Ok(())
    }
}

/// The `[robot]` table as written.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotTable {
    footprint_radius_m: f64,
    wheel_radius_m: f64,
    wheelbase_m: f64,
    max_speed_mps: f64,
    max_reverse_speed_mps: f64,
    max_yaw_rate_radps: f64,
    max_accel_mps2: f64,
    max_decel_mps2: f64,
    max_yaw_accel_radps2: f64,
    laser_mount: MountPose,
}

impl From<RobotTable> for RobotDescription {
    fn from(t: RobotTable) -> Self {
        Self {
            footprint_radius_m: t.footprint_radius_m,
            wheel_radius_m: t.wheel_radius_m,
            wheelbase_m: t.wheelbase_m,
            limits: MotionLimits {
                max_speed_mps: t.max_speed_mps,
                max_reverse_speed_mps: t.max_reverse_speed_mps,
                max_yaw_rate_radps: t.max_yaw_rate_radps,
                max_accel_mps2: t.max_accel_mps2,
                max_decel_mps2: t.max_decel_mps2,
                max_yaw_accel_radps2: t.max_yaw_accel_radps2,
            },
            laser_mount: t.laser_mount,
        }
    }
}

impl From<RobotDescription> for RobotTable {
    fn from(r: RobotDescription) -> Self {
        let l = r.limits;
        Self {
            footprint_radius_m: r.footprint_radius_m,
            wheel_radius_m: r.wheel_radius_m,
            wheelbase_m: r.wheelbase_m,
            max_speed_mps: l.max_speed_mps,
            max_reverse_speed_mps: l.max_reverse_speed_mps,
            max_yaw_rate_radps: l.max_yaw_rate_radps,
            max_accel_mps2: l.max_accel_mps2,
            max_decel_mps2: l.max_decel_mps2,
            max_yaw_accel_radps2: l.max_yaw_accel_radps2,
            laser_mount: r.laser_mount,
        }
    }
}

/// A sensor's pose in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountPose {
    /// Forward offset, metres.
    pub x_m: f64,
    /// Leftward offset, metres.
    pub y_m: f64,
    /// Yaw, radians.
    pub theta_rad: f64,
}

impl MountPose {
    /// The sensor's map-frame pose when the robot stands at `robot`.
    pub fn in_map(&self, robot: Pose2D) -> Pose2D {
        let (s, c) = robot.theta_rad.sin_cos();
        Pose2D {
            x_m: robot.x_m + c * self.x_m - s * self.y_m,
            y_m: robot.y_m + s * self.x_m + c * self.y_m,
            theta_rad: robot.theta_rad + self.theta_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: &str = "footprint_radius_m = 0.25\nwheel_radius_m = 0.05\nwheelbase_m = 0.3\n\
        max_speed_mps = 0.6\nmax_reverse_speed_mps = 0.2\nmax_yaw_rate_radps = 1.5\n\
        max_accel_mps2 = 0.5\nmax_decel_mps2 = 1.0\nmax_yaw_accel_radps2 = 3.0\n\
        laser_mount = { x_m = 0.1, y_m = 0.0, theta_rad = 0.0 }\n";

    #[test]
    fn the_flat_table_reads_into_geometry_and_limits_and_back() {
        let r: RobotDescription = toml::from_str(TABLE).unwrap();
        assert_eq!(r.limits.max_decel_mps2, 1.0);
        assert_eq!(r.laser_mount.x_m, 0.1);
        assert_eq!(r.check(), Ok(()));
        let again: RobotDescription = toml::from_str(&toml::to_string(&r).unwrap()).unwrap();
        assert_eq!(again, r);
    }

    #[test]
    fn unknown_keys_and_bad_numbers_are_named() {
        let err = toml::from_str::<RobotDescription>(&format!("{TABLE}max_jerk = 1\n"));
        assert!(err.unwrap_err().to_string().contains("max_jerk"));
        let mut r: RobotDescription = toml::from_str(TABLE).unwrap();
        r.limits.max_decel_mps2 = f64::NAN;
        assert_eq!(r.check().unwrap_err().0, "max_decel_mps2");
        r.limits.max_decel_mps2 = 1.0;
        r.limits.max_reverse_speed_mps = -1.0;
        assert_eq!(r.check().unwrap_err().0, "max_reverse_speed_mps");
    }

    #[test]
    fn a_mount_ahead_of_a_turned_robot_is_beside_it_in_the_map() {
        let m = MountPose {
            x_m: 0.2,
            y_m: 0.0,
            theta_rad: 0.1,
        };
        let p = m.in_map(Pose2D {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        });
        assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 2.2).abs() < 1e-12);
        assert!((p.theta_rad - (std::f64::consts::FRAC_PI_2 + 0.1)).abs() < 1e-12);
    }
}
