//! Dead reckoning from wheel encoder increments (docs/kinematics.md). Pure.

use strata_interfaces::msg::Pose2D;

/// How each step's arc is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Integration {
    /// The exact circular arc (the default).
    #[default]
    ExactArc,
    /// Second-order: heading at the middle of the step (OptiOdom's convention).
    Midpoint,
}

/// Calibrated odometry parameters: each wheel's diameter and the wheelbase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryParams {
    /// Left wheel diameter, metres.
    pub left_diameter_m: f64,
    /// Right wheel diameter, metres.
    pub right_diameter_m: f64,
    /// Wheelbase, metres.
    pub wheelbase_m: f64,
    /// Encoder counts per wheel revolution (after any gear).
    pub ticks_per_rev: f64,
    /// Integration rule.
    pub integration: Integration,
}

/// The odometry state: a pose and the distance driven.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometer {
    /// Pose in the odom frame.
    pub pose: Pose2D,
    /// Distance travelled, metres.
    pub distance_m: f64,
}

/// Advances `pose` by the wheel arcs `s_left_m`, `s_right_m` over wheelbase `b`.
pub fn integrate(pose: Pose2D, s_left_m: f64, s_right_m: f64, b: f64, rule: Integration) -> Pose2D {
    let ds = (s_right_m + s_left_m) / 2.0;
    let dth = (s_right_m - s_left_m) / b;
    let th = pose.theta_rad;
    let (dx, dy) = match rule {
        Integration::ExactArc if dth.abs() > 1e-9 => {
            let k = ds / dth;
            (
                k * ((th + dth).sin() - th.sin()),
                -k * ((th + dth).cos() - th.cos()),
            )
        }
        // Below 1e-9 rad the arc and its chord agree to rounding.
        Integration::ExactArc | Integration::Midpoint => {
            (ds * (th + dth / 2.0).cos(), ds * (th + dth / 2.0).sin())
        }
    };
    Pose2D {
        x_m: pose.x_m + dx,
        y_m: pose.y_m + dy,
        theta_rad: th + dth,
    }
}

impl Odometer {
    /// Adds encoder increments (counts since the last call).
    pub fn update(&mut self, params: &OdometryParams, d_ticks_left: f64, d_ticks_right: f64) {
        let per_tick = std::f64::consts::PI / params.ticks_per_rev;
        let s_left = params.left_diameter_m * per_tick * d_ticks_left;
        let s_right = params.right_diameter_m * per_tick * d_ticks_right;
        self.pose = integrate(
            self.pose,
            s_left,
            s_right,
            params.wheelbase_m,
            params.integration,
        );
        self.distance_m += ((s_left + s_right) / 2.0).abs();
    }
}

/// The pose of a point `ahead_m` in front of the tracked axle, in the same odom frame (which
/// starts at that point): `T⁻¹ ∘ pose ∘ T` with `T` the offset. A car-like base's encoders ride
/// its rear axle; its `base_link` (the guide point) lies half the axle distance ahead.
pub fn ahead_of_axle(pose: Pose2D, ahead_m: f64) -> Pose2D {
    let (s, c) = pose.theta_rad.sin_cos();
    Pose2D {
        x_m: pose.x_m + ahead_m * (c - 1.0),
        y_m: pose.y_m + ahead_m * s,
        theta_rad: pose.theta_rad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A point 0.2 m ahead of an axle that turned a quarter on the spot has swung from the
    /// odom origin to (−0.2, 0.2); straight ahead it moves as the axle does.
    #[test]
    fn a_point_ahead_of_the_axle_swings_with_its_heading() {
        let turned = ahead_of_axle(
            Pose2D {
                x_m: 0.0,
                y_m: 0.0,
                theta_rad: std::f64::consts::FRAC_PI_2,
            },
            0.2,
        );
        assert!((turned.x_m + 0.2).abs() < 1e-12 && (turned.y_m - 0.2).abs() < 1e-12);
        let straight = ahead_of_axle(
            Pose2D {
                x_m: 1.5,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            0.2,
        );
        assert_eq!((straight.x_m, straight.y_m), (1.5, 0.0));
    }

    fn params(integration: Integration) -> OdometryParams {
        OdometryParams {
            left_diameter_m: 0.1,
            right_diameter_m: 0.1,
            wheelbase_m: 0.30,
            ticks_per_rev: 1000.0,
            integration,
        }
    }

    #[track_caller]
    fn check(rule: Integration, expected: (f64, f64, f64)) {
        let mut odo = Odometer::default();
        odo.update(&params(rule), 1000.0, 1200.0);
        let p = odo.pose;
        assert!((p.x_m - expected.0).abs() < 1e-6, "{p:?}");
        assert!((p.y_m - expected.1).abs() < 1e-6, "{p:?}");
        assert!((p.theta_rad - expected.2).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn case_o1_arc_and_midpoint() {
        check(Integration::ExactArc, (0.343054, 0.036056, 0.209440));
        check(Integration::Midpoint, (0.343682, 0.036122, 0.209440));
    }

    proptest! {
        #[test]
        fn a_straight_run_without_errors_is_exact(ticks in 1.0f64..1e6, steps in 1usize..200) {
            let mut odo = Odometer::default();
            let p = params(Integration::ExactArc);
            for _ in 0..steps {
                odo.update(&p, ticks, ticks);
            }
            let expected = 0.1 * std::f64::consts::PI / 1000.0 * ticks * steps as f64;
            prop_assert!((odo.pose.x_m - expected).abs() <= 1e-9 * expected.max(1.0));
            prop_assert_eq!(odo.pose.y_m, 0.0);
            prop_assert_eq!(odo.pose.theta_rad, 0.0);
        }

        #[test]
        fn odometry_never_produces_nan(l in -1e4f64..1e4, r in -1e4f64..1e4) {
            let mut odo = Odometer::default();
            odo.update(&params(Integration::ExactArc), l, r);
            prop_assert!(odo.pose.x_m.is_finite() && odo.pose.y_m.is_finite() && odo.pose.theta_rad.is_finite());
        }
    }
}
