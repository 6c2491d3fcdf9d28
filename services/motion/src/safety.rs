//! Velocity limiting and the laser protective stop. Pure.

use strata_core::robot::{MotionLimits, RobotDescription};
use strata_interfaces::msg::{LaserScan, Twist2D};

/// Applies velocity and acceleration limits to successive commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limiter {
    limits: MotionLimits,
    current: Twist2D,
}

fn ramp(current: f64, target: f64, up: f64, down: f64) -> f64 {
    let speeding_up = target.abs() > current.abs() && target * current >= 0.0;
    let step = if speeding_up { up } else { down };
    current + (target - current).clamp(-step, step)
}

impl Limiter {
    /// At rest.
    pub fn new(limits: &MotionLimits) -> Self {
        Self {
            limits: *limits,
            current: Twist2D::default(),
        }
    }

    /// The last limited command.
    pub fn current(&self) -> Twist2D {
        self.current
    }

    /// Moves towards `target` within the limits over `dt_s`.
    pub fn step(&mut self, target: Twist2D, dt_s: f64) -> Twist2D {
        let r = &self.limits;
        let v = if target.v_mps.is_finite() {
            target.v_mps
        } else {
            0.0
        };
        let w = if target.omega_radps.is_finite() {
            target.omega_radps
        } else {
            0.0
        };
        let v = v.clamp(-r.max_reverse_speed_mps, r.max_speed_mps);
        let w = w.clamp(-r.max_yaw_rate_radps, r.max_yaw_rate_radps);
        self.current = Twist2D {
            v_mps: ramp(
                self.current.v_mps,
                v,
                r.max_accel_mps2 * dt_s,
                r.max_decel_mps2 * dt_s,
            ),
            omega_radps: ramp(
                self.current.omega_radps,
                w,
                r.max_yaw_accel_radps2 * dt_s,
                r.max_yaw_accel_radps2 * dt_s,
            ),
        };
        self.current
    }

    /// Zero at once (emergency stop: the wheels are braked as hard as they can be).
    pub fn stop_now(&mut self) -> Twist2D {
        self.current = Twist2D::default();
        self.current
    }
}

/// The forward speed allowed by the laser: the robot must be able to brake (at the braking
/// limit) before an obstacle in its path, keeping `margin_m`. Reverse commands pass unchanged
/// (the laser looks forward).
pub fn protective_limit(
    scan: &LaserScan,
    robot: &RobotDescription,
    _current_v_mps: f64,
    target_v_mps: f64,
    margin_m: f64,
) -> f64 {
    if target_v_mps <= 0.0 {
        return target_v_mps;
    }
    let Ok(ranges) = scan.ranges_m.as_slice() else {
        return 0.0; // a corrupt scan: fail safe
    };
    let mount = robot.laser_mount;
    let half_width = robot.footprint_radius_m + margin_m / 2.0;
    let mut gap = f64::INFINITY;
    for (i, &r) in ranges.iter().enumerate() {
        let r = f64::from(r);
        if !(r.is_finite() && r >= f64::from(scan.range_min_m) && r < f64::from(scan.range_max_m)) {
            continue;
        }
        let a = f64::from(scan.angle_min_rad)
            + f64::from(scan.angle_increment_rad) * i as f64
            + mount.theta_rad;
        let x = mount.x_m + r * a.cos();
        let y = mount.y_m + r * a.sin();
        if x > 0.0 && y.abs() < half_width {
            // Distance the footprint can still travel before touching this point.
            let reach = x
                - (robot.footprint_radius_m.powi(2) - y.powi(2))
                    .max(0.0)
                    .sqrt();
            gap = gap.min(reach);
        }
    }
    let usable = gap - margin_m;
    if usable <= 0.0 {
        return 0.0;
    }
    target_v_mps.min((2.0 * robot.limits.max_decel_mps2 * usable).sqrt())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn robot() -> RobotDescription {
        RobotDescription::example()
    }

    /// A scan of 101 beams over ±0.5 rad from a wall `d` metres ahead.
    pub(crate) fn scan_with_wall_at(d: f32) -> LaserScan {
        let mut s = LaserScan {
            angle_min_rad: -0.5,
            angle_increment_rad: 0.01,
            range_min_m: 0.05,
            range_max_m: 8.0,
            ..Default::default()
        };
        for i in 0..101 {
            let a = -0.5 + 0.01 * i as f32;
            let _ = s.ranges_m.push(d / a.cos());
        }
        s
    }

    #[test]
    fn speed_is_limited_by_the_braking_distance() {
        let r = robot();
        assert_eq!(
            protective_limit(&scan_with_wall_at(0.3), &r, 0.5, 0.5, 0.1),
            0.0
        );
        // 1.35 m to the wall: footprint reach 1.1 m, usable 1.0 m -> sqrt(2*2*1) = 2 > 0.8.
        assert_eq!(
            protective_limit(&scan_with_wall_at(1.35), &r, 0.5, 0.8, 0.1),
            0.8
        );
        // 0.6 m: reach 0.35, usable 0.25 -> sqrt(1) = 1.0 m/s allowed; 0.45 m: usable 0.1.
        let v = protective_limit(&scan_with_wall_at(0.45), &r, 0.5, 0.8, 0.1);
        assert!((v - (0.4f64).sqrt()).abs() < 1e-3, "{v}");
        assert_eq!(
            protective_limit(&scan_with_wall_at(0.3), &r, 0.5, -0.1, 0.1),
            -0.1,
            "reverse passes"
        );
    }

    #[test]
    fn limiter_respects_acceleration() {
        let r = robot();
        let mut l = Limiter::new(&r.limits);
        let out = l.step(
            Twist2D {
                v_mps: 5.0,
                omega_radps: 9.0,
            },
            0.1,
        );
        assert!((out.v_mps - 0.1).abs() < 1e-12 && (out.omega_radps - 0.4).abs() < 1e-12);
        for _ in 0..100 {
            l.step(
                Twist2D {
                    v_mps: 5.0,
                    omega_radps: 9.0,
                },
                0.1,
            );
        }
        assert_eq!(
            l.current(),
            Twist2D {
                v_mps: 1.0,
                omega_radps: 2.0
            }
        );
        let out = l.step(Twist2D::default(), 0.1);
        assert!((out.v_mps - 0.8).abs() < 1e-12, "braking limit 2 m/s²");
    }
}
