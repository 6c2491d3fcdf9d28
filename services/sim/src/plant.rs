//! A kinematic unicycle with velocity and acceleration limits. Pure: no clock, no IO.

use strata_core::robot::MotionLimits;
use strata_interfaces::msg::{Pose2D, Twist2D};

/// The plant's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Unicycle {
    pose: Pose2D,
    twist: Twist2D,
}

fn approach(current: f64, target: f64, max_step_up: f64, max_step_down: f64) -> f64 {
    let delta = target - current;
    // Speeding up (away from zero) uses the acceleration limit, slowing down the braking limit.
    let speeding_up = target.abs() > current.abs() && target.signum() * current.signum() >= 0.0;
    let step = if speeding_up {
        max_step_up
    } else {
        max_step_down
    };
    current + delta.clamp(-step, step)
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let wrapped =
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if wrapped <= -std::f64::consts::PI {
        wrapped + std::f64::consts::TAU
    } else {
        wrapped
    }
}

impl Unicycle {
    /// At rest at the given pose.
    pub fn at(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Self {
            pose: Pose2D {
                x_m,
                y_m,
                theta_rad: wrap_angle(theta_rad),
            },
            twist: Twist2D::default(),
        }
    }

    /// The pose.
    pub fn pose(&self) -> Pose2D {
        self.pose
    }

    /// Carried to `pose` (a kidnapping), keeping its velocity.
    pub fn carry_to(&mut self, pose: Pose2D) {
        self.pose = Pose2D {
            theta_rad: wrap_angle(pose.theta_rad),
            ..pose
        };
    }

    /// The body velocity.
    pub fn twist(&self) -> Twist2D {
        self.twist
    }

    /// Advances by `dt_s` towards the commanded velocity within the limits (exact arc).
    pub fn step(&mut self, command: Twist2D, dt_s: f64, limits: &MotionLimits) {
        let v_target = if command.v_mps.is_finite() {
            command
                .v_mps
                .clamp(-limits.max_reverse_speed_mps, limits.max_speed_mps)
        } else {
            0.0
        };
        let w_target = if command.omega_radps.is_finite() {
            command
                .omega_radps
                .clamp(-limits.max_yaw_rate_radps, limits.max_yaw_rate_radps)
        } else {
            0.0
        };
        let v = approach(
            self.twist.v_mps,
            v_target,
            limits.max_accel_mps2 * dt_s,
            limits.max_decel_mps2 * dt_s,
        );
        let yaw_step = limits.max_yaw_accel_radps2 * dt_s;
        let w = approach(self.twist.omega_radps, w_target, yaw_step, yaw_step);
        let th = self.pose.theta_rad;
        let dth = w * dt_s;
        let (dx, dy) = if dth.abs() < 1e-9 {
            (v * dt_s * th.cos(), v * dt_s * th.sin())
        } else {
            let r = v / w;
            (
                r * ((th + dth).sin() - th.sin()),
                -r * ((th + dth).cos() - th.cos()),
            )
        };
        self.pose = Pose2D {
            x_m: self.pose.x_m + dx,
            y_m: self.pose.y_m + dy,
            theta_rad: wrap_angle(th + dth),
        };
        self.twist = Twist2D {
            v_mps: v,
            omega_radps: w,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limits() -> MotionLimits {
        MotionLimits {
            max_speed_mps: 1.0,
            max_reverse_speed_mps: 0.2,
            max_yaw_rate_radps: 2.0,
            max_accel_mps2: 0.5,
            max_decel_mps2: 1.0,
            max_yaw_accel_radps2: 4.0,
        }
    }

    #[test]
    fn accelerates_within_the_limit_then_cruises() {
        let mut p = Unicycle::default();
        let cmd = Twist2D {
            v_mps: 0.8,
            omega_radps: 0.0,
        };
        for _ in 0..1000 {
            p.step(cmd, 1e-3, &limits());
        }
        assert!((p.twist().v_mps - 0.5).abs() < 1e-9, "0.5 m/s² for 1 s");
        for _ in 0..1000 {
            p.step(cmd, 1e-3, &limits());
        }
        assert!((p.twist().v_mps - 0.8).abs() < 1e-9);
        // distance: 0.25 (ramp to 0.5) + 0.39 (ramp 0.5->0.8 in 0.6 s) + 0.32 (0.4 s at 0.8)
        assert!((p.pose().x_m - 0.96).abs() < 2e-3, "{}", p.pose().x_m);
    }

    #[test]
    fn a_full_circle_returns_to_the_start() {
        let mut p = Unicycle::default();
        let mut lim = limits();
        lim.max_accel_mps2 = 1e9;
        lim.max_yaw_accel_radps2 = 1e9;
        let cmd = Twist2D {
            v_mps: 0.5,
            omega_radps: 1.0,
        };
        let n = (std::f64::consts::TAU / 1e-3).round() as usize;
        for _ in 0..n {
            p.step(cmd, std::f64::consts::TAU / n as f64, &lim);
        }
        assert!(
            p.pose().x_m.abs() < 1e-9 && p.pose().y_m.abs() < 1e-9,
            "{:?}",
            p.pose()
        );
    }

    proptest! {
        #[test]
        fn limits_hold_and_nothing_is_nan(v in -10.0f64..10.0, w in -10.0f64..10.0, steps in 1usize..500) {
            let mut p = Unicycle::default();
            let lim = limits();
            let mut last = p.twist();
            for _ in 0..steps {
                p.step(Twist2D { v_mps: v, omega_radps: w }, 1e-3, &lim);
                let t = p.twist();
                prop_assert!(t.v_mps <= lim.max_speed_mps + 1e-12 && t.v_mps >= -lim.max_reverse_speed_mps - 1e-12);
                prop_assert!(t.omega_radps.abs() <= lim.max_yaw_rate_radps + 1e-12);
                prop_assert!((t.v_mps - last.v_mps).abs() <= lim.max_decel_mps2 * 1e-3 + 1e-12);
                last = t;
                let pose = p.pose();
                prop_assert!(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.theta_rad.is_finite());
            }
        }
    }
}

/// A motor: first-order response `τ ω̇ = ω_max·u − ω` to an effort `u` in [-1, 1].
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// Wheel speed at full effort with no load, rad/s.
    pub no_load_speed_radps: f64,
    /// Mechanical time constant, seconds.
    pub time_constant_s: f64,
}

/// What the driver is told to do, per wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WheelInput {
    /// Track these speeds (rad/s) with the driver's own loop (a first-order lag).
    Speed(f64, f64),
    /// Apply these efforts in [-1, 1].
    Effort(f64, f64),
}

/// The actual (not nominal) geometry of a differential-drive robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDriveGeometry {
    /// Actual left wheel radius, metres.
    pub left_radius_m: f64,
    /// Actual right wheel radius, metres.
    pub right_radius_m: f64,
    /// Actual wheelbase, metres.
    pub wheelbase_m: f64,
}

/// A differential-drive robot with motor dynamics. Wheels roll without slipping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrivePlant {
    /// Geometry.
    pub geometry: DiffDriveGeometry,
    /// Both motors.
    pub motor: Motor,
    pose: Pose2D,
    wheel_radps: (f64, f64),
    wheel_angle_rad: (f64, f64),
}

impl DiffDrivePlant {
    /// At rest at `pose`.
    pub fn new(geometry: DiffDriveGeometry, motor: Motor, pose: Pose2D) -> Self {
        Self {
            geometry,
            motor,
            pose,
            wheel_radps: (0.0, 0.0),
            wheel_angle_rad: (0.0, 0.0),
        }
    }

    /// Pose.
    pub fn pose(&self) -> Pose2D {
        self.pose
    }

    /// Carried to `pose` (a kidnapping): the wheels keep their speed and angle, so the
    /// encoders see nothing.
    pub fn carry_to(&mut self, pose: Pose2D) {
        self.pose = Pose2D {
            theta_rad: wrap_angle(pose.theta_rad),
            ..pose
        };
    }

    /// Wheel speeds (left, right), rad/s.
    pub fn wheel_speeds(&self) -> (f64, f64) {
        self.wheel_radps
    }

    /// Cumulative wheel angles (left, right), radians.
    pub fn wheel_angles(&self) -> (f64, f64) {
        self.wheel_angle_rad
    }

    /// Body velocity.
    pub fn twist(&self) -> Twist2D {
        let g = self.geometry;
        let (wl, wr) = self.wheel_radps;
        Twist2D {
            v_mps: (g.right_radius_m * wr + g.left_radius_m * wl) / 2.0,
            omega_radps: (g.right_radius_m * wr - g.left_radius_m * wl) / g.wheelbase_m,
        }
    }

    /// Advances by `dt_s`.
    pub fn step(&mut self, input: WheelInput, dt_s: f64) {
        let m = self.motor;
        let clean = |x: f64| if x.is_finite() { x } else { 0.0 };
        let tau = m.time_constant_s.max(dt_s);
        let advance = |w: f64, target: f64| w + (target - w) * (dt_s / tau);
        let (wl, wr) = self.wheel_radps;
        let max = m.no_load_speed_radps;
        self.wheel_radps = match input {
            WheelInput::Speed(l, r) => (
                advance(wl, clean(l).clamp(-max, max)),
                advance(wr, clean(r).clamp(-max, max)),
            ),
            WheelInput::Effort(l, r) => (
                advance(wl, max * clean(l).clamp(-1.0, 1.0)),
                advance(wr, max * clean(r).clamp(-1.0, 1.0)),
            ),
        };
        let (wl, wr) = self.wheel_radps;
        self.wheel_angle_rad.0 += wl * dt_s;
        self.wheel_angle_rad.1 += wr * dt_s;
        let g = self.geometry;
        let s_l = g.left_radius_m * wl * dt_s;
        let s_r = g.right_radius_m * wr * dt_s;
        let ds = (s_l + s_r) / 2.0;
        let dth = (s_r - s_l) / g.wheelbase_m;
        let th = self.pose.theta_rad;
        let (dx, dy) = if dth.abs() < 1e-12 {
            (ds * th.cos(), ds * th.sin())
        } else {
            let k = ds / dth;
            (
                k * ((th + dth).sin() - th.sin()),
                -k * ((th + dth).cos() - th.cos()),
            )
        };
        self.pose = Pose2D {
            x_m: self.pose.x_m + dx,
            y_m: self.pose.y_m + dy,
            theta_rad: wrap_angle(th + dth),
        };
    }
}

#[cfg(test)]
mod diff_drive_tests {
    use super::*;

    fn plant(right_scale: f64) -> DiffDrivePlant {
        DiffDrivePlant::new(
            DiffDriveGeometry {
                left_radius_m: 0.05,
                right_radius_m: 0.05 * right_scale,
                wheelbase_m: 0.35,
            },
            Motor {
                no_load_speed_radps: 30.0,
                time_constant_s: 0.05,
            },
            Pose2D::default(),
        )
    }

    #[test]
    fn equal_wheels_drive_straight_and_reach_the_motor_speed() {
        let mut p = plant(1.0);
        for _ in 0..2000 {
            p.step(WheelInput::Effort(0.5, 0.5), 1e-3);
        }
        assert!((p.wheel_speeds().0 - 15.0).abs() < 1e-6);
        assert!(p.pose().y_m.abs() < 1e-12 && p.pose().theta_rad.abs() < 1e-12);
        assert!((p.twist().v_mps - 0.75).abs() < 1e-6);
    }

    #[test]
    fn a_larger_right_wheel_curves_left() {
        let mut p = plant(1.01);
        for _ in 0..2000 {
            p.step(WheelInput::Speed(10.0, 10.0), 1e-3);
        }
        assert!(p.pose().theta_rad > 0.0 && p.pose().y_m > 0.0);
    }
}

/// Parameters of the car-like robot (Qu, Wang & Plaisted 2004; docs/kinematics.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CarParams {
    /// Distance between the axles, metres.
    pub axle_distance_m: f64,
    /// Steering angle limit, radians.
    pub max_steering_rad: f64,
    /// Steering rate limit, rad/s.
    pub max_steering_rate_radps: f64,
}

impl Default for CarParams {
    fn default() -> Self {
        Self {
            axle_distance_m: 0.4,
            max_steering_rad: 0.6,
            max_steering_rate_radps: 1.0,
        }
    }
}

/// The car-like robot: q = [x y θ φ] with the guide point at the robot's centre, half the
/// axle distance ahead of the rear axle. The rear wheels drive and carry the encoders: they
/// roll without slipping, so each turns by its own arc (the axle's speed ∓ the yaw rate times
/// half the track) over its actual radius, and odometry from them is a differential drive's on
/// the rear axle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarPlant {
    /// Parameters.
    pub params: CarParams,
    /// The rear wheels' actual radii and track (the robot description's wheels and wheelbase,
    /// with the simulator's systematic errors).
    pub rear: DiffDriveGeometry,
    pose: Pose2D,
    steering_rad: f64,
    speed_mps: f64,
    wheel_angle_rad: (f64, f64),
    wheel_radps: (f64, f64),
}

impl CarPlant {
    /// At rest at `pose`, wheels straight, with rear wheels `rear`.
    pub fn new(params: CarParams, rear: DiffDriveGeometry, pose: Pose2D) -> Self {
        Self {
            params,
            rear,
            pose,
            steering_rad: 0.0,
            speed_mps: 0.0,
            wheel_angle_rad: (0.0, 0.0),
            wheel_radps: (0.0, 0.0),
        }
    }

    /// Rear wheel speeds (left, right), rad/s.
    pub fn wheel_speeds(&self) -> (f64, f64) {
        self.wheel_radps
    }

    /// Cumulative rear wheel angles (left, right), radians.
    pub fn wheel_angles(&self) -> (f64, f64) {
        self.wheel_angle_rad
    }

    /// Pose of the centre.
    pub fn pose(&self) -> Pose2D {
        self.pose
    }

    /// Carried to `pose` (a kidnapping), keeping its speed and steering.
    pub fn carry_to(&mut self, pose: Pose2D) {
        self.pose = Pose2D {
            theta_rad: wrap_angle(pose.theta_rad),
            ..pose
        };
    }

    /// Steering angle φ, radians.
    pub fn steering(&self) -> f64 {
        self.steering_rad
    }

    /// Body velocity (speed of the driving wheel, yaw rate).
    pub fn twist(&self) -> Twist2D {
        Twist2D {
            v_mps: self.speed_mps,
            omega_radps: self.speed_mps / self.params.axle_distance_m * self.steering_rad.tan(),
        }
    }

    /// Advances by `dt_s` with driving speed `speed_mps` (ρ·u1) and steering rate u2, within
    /// `limits` and the steering limits.
    pub fn step(
        &mut self,
        speed_mps: f64,
        steering_rate_radps: f64,
        dt_s: f64,
        limits: &MotionLimits,
    ) {
        let p = self.params;
        let target = if speed_mps.is_finite() {
            speed_mps.clamp(-limits.max_reverse_speed_mps, limits.max_speed_mps)
        } else {
            0.0
        };
        self.speed_mps = approach(
            self.speed_mps,
            target,
            limits.max_accel_mps2 * dt_s,
            limits.max_decel_mps2 * dt_s,
        );
        let u2 = if steering_rate_radps.is_finite() {
            steering_rate_radps.clamp(-p.max_steering_rate_radps, p.max_steering_rate_radps)
        } else {
            0.0
        };
        self.steering_rad =
            (self.steering_rad + u2 * dt_s).clamp(-p.max_steering_rad, p.max_steering_rad);
        let (v, th, tphi) = (self.speed_mps, self.pose.theta_rad, self.steering_rad.tan());
        // Midpoint integration of ẋ = v cosθ − (v/2) sinθ tanφ, ẏ = v sinθ + (v/2) cosθ tanφ,
        // θ̇ = (v/l) tanφ.
        let dth = v / p.axle_distance_m * tphi * dt_s;
        let half_track = self.rear.wheelbase_m / 2.0;
        let (left_m, right_m) = (v * dt_s - dth * half_track, v * dt_s + dth * half_track);
        self.wheel_radps = (
            left_m / self.rear.left_radius_m / dt_s,
            right_m / self.rear.right_radius_m / dt_s,
        );
        self.wheel_angle_rad.0 += left_m / self.rear.left_radius_m;
        self.wheel_angle_rad.1 += right_m / self.rear.right_radius_m;
        let thm = th + dth / 2.0;
        self.pose = Pose2D {
            x_m: self.pose.x_m + (v * thm.cos() - v / 2.0 * thm.sin() * tphi) * dt_s,
            y_m: self.pose.y_m + (v * thm.sin() + v / 2.0 * thm.cos() * tphi) * dt_s,
            theta_rad: wrap_angle(th + dth),
        };
    }
}

#[cfg(test)]
mod car_tests {
    use super::*;

    const REAR: DiffDriveGeometry = DiffDriveGeometry {
        left_radius_m: 0.05,
        right_radius_m: 0.05,
        wheelbase_m: 0.35,
    };

    /// On a circle of radius R about the rear axle's centre the wheels roll R ∓ b/2: over one
    /// lap at 0.2 rad of steering on a 1 m axle distance (R = 1 / tan 0.2 = 4.933 m) the left
    /// wheel turns 2π (R − 0.175) / 0.05 rad and the right 2π (R + 0.175) / 0.05.
    /// Limits that let the car reach any speed at once.
    const INSTANT: MotionLimits = MotionLimits {
        max_speed_mps: 1.0,
        max_reverse_speed_mps: 0.5,
        max_yaw_rate_radps: 5.0,
        max_accel_mps2: 1e6,
        max_decel_mps2: 1e6,
        max_yaw_accel_radps2: 1e6,
    };

    /// A car with a 1 m axle distance, steered to 0.2 rad in one step.
    fn steered_car() -> CarPlant {
        let params = CarParams {
            axle_distance_m: 1.0,
            max_steering_rad: 0.6,
            max_steering_rate_radps: 1000.0,
        };
        let mut car = CarPlant::new(params, REAR, Pose2D::default());
        car.step(0.0, 0.2 / 1e-3, 1e-3, &INSTANT);
        assert!((car.steering() - 0.2).abs() < 1e-12);
        car
    }

    #[test]
    fn the_rear_wheels_turn_by_their_own_arcs() {
        let lim = INSTANT;
        let mut car = steered_car();
        let r = 1.0 / 0.2f64.tan();
        let period = std::f64::consts::TAU * r / 0.5;
        let n = (period / 1e-3).round() as usize;
        for _ in 0..n {
            car.step(0.5, 0.0, period / n as f64, &lim);
        }
        let (l, rr) = car.wheel_angles();
        let tau = std::f64::consts::TAU;
        assert!((l - tau * (r - 0.175) / 0.05).abs() < 1e-6, "{l}");
        assert!((rr - tau * (r + 0.175) / 0.05).abs() < 1e-6, "{rr}");
        let (wl, wr) = car.wheel_speeds();
        assert!((wl - 0.5 * (1.0 - 0.175 / r) / 0.05).abs() < 1e-9, "{wl}");
        assert!((wr - 0.5 * (1.0 + 0.175 / r) / 0.05).abs() < 1e-9, "{wr}");
    }

    #[test]
    fn a_constant_steering_angle_drives_a_circle_of_the_kinematic_radius() {
        let lim = INSTANT;
        // Steered to 0.2 rad in one step, then held.
        let mut car = steered_car();
        let yaw_rate = 0.5 / 1.0 * 0.2f64.tan();
        let period = std::f64::consts::TAU / yaw_rate;
        let n = (period / 1e-3).round() as usize;
        for _ in 0..n {
            car.step(0.5, 0.0, period / n as f64, &lim);
        }
        let p = car.pose();
        assert!(
            p.x_m.abs() < 1e-3 && p.y_m.abs() < 1e-3,
            "closed the circle: {p:?}"
        );
        assert!((car.twist().omega_radps - yaw_rate).abs() < 1e-12);
    }

    #[test]
    fn steering_is_limited() {
        let lim = MotionLimits {
            max_speed_mps: 1.0,
            max_reverse_speed_mps: 0.5,
            max_yaw_rate_radps: 5.0,
            max_accel_mps2: 1.0,
            max_decel_mps2: 1.0,
            max_yaw_accel_radps2: 1.0,
        };
        let mut car = CarPlant::new(CarParams::default(), REAR, Pose2D::default());
        for _ in 0..10_000 {
            car.step(0.3, 10.0, 1e-3, &lim);
        }
        assert!((car.steering() - 0.6).abs() < 1e-12);
    }
}
