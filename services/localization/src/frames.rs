//! 2-D rigid transforms between the frames REP 105 names: `map → odom` (the localizer's
//! correction), `odom → base_link` (motion control's odometry) and their composition
//! `map → base_link` (the pose navigation uses).

use strata_interfaces::msg::Pose2D;

/// `a` wrapped to (−π, π].
pub use strata_core::pose_history::wrap_angle as wrap;

/// `a ⊕ b`: the pose `b`, given in `a`'s frame, expressed in the frame `a` is given in.
pub fn compose(a: Pose2D, b: Pose2D) -> Pose2D {
    let (s, c) = a.theta_rad.sin_cos();
    Pose2D {
        x_m: a.x_m + c * b.x_m - s * b.y_m,
        y_m: a.y_m + s * b.x_m + c * b.y_m,
        theta_rad: wrap(a.theta_rad + b.theta_rad),
    }
}

/// `⊖a`: the inverse transform.
pub fn inverse(a: Pose2D) -> Pose2D {
    let (s, c) = a.theta_rad.sin_cos();
    Pose2D {
        x_m: -c * a.x_m - s * a.y_m,
        y_m: s * a.x_m - c * a.y_m,
        theta_rad: wrap(-a.theta_rad),
    }
}

/// The `map → odom` correction that puts odometry pose `odom` at map pose `map`:
/// `map = correction ⊕ odom`.
pub fn correction(map: Pose2D, odom: Pose2D) -> Pose2D {
    compose(map, inverse(odom))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Pose2D, b: Pose2D) -> bool {
        (a.x_m - b.x_m).abs() < 1e-12
            && (a.y_m - b.y_m).abs() < 1e-12
            && wrap(a.theta_rad - b.theta_rad).abs() < 1e-12
    }

    #[test]
    fn a_correction_composed_with_its_odometry_is_the_map_pose() {
        let odom = Pose2D {
            x_m: 2.0,
            y_m: -1.0,
            theta_rad: 0.7,
        };
        let map = Pose2D {
            x_m: 5.0,
            y_m: 3.0,
            theta_rad: -2.9,
        };
        let c = correction(map, odom);
        assert!(close(compose(c, odom), map));
        assert!(close(compose(odom, inverse(odom)), Pose2D::default()));
        // A quarter turn: (1, 0) in a frame turned by π/2 at (1, 1) is (1, 2).
        let q = Pose2D {
            x_m: 1.0,
            y_m: 1.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        let p = compose(
            q,
            Pose2D {
                x_m: 1.0,
                y_m: 0.0,
                theta_rad: 0.0,
            },
        );
        assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 2.0).abs() < 1e-12);
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
