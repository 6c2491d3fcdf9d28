//! Differential-drive kinematics (docs/kinematics.md). Pure.

/// Wheel radius and wheelbase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Distance between the wheels' contact points, metres.
    pub wheelbase_m: f64,
}

/// Wheel spin rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelSpeeds {
    /// Left wheel, rad/s.
    pub left_radps: f64,
    /// Right wheel, rad/s.
    pub right_radps: f64,
}

impl DiffDrive {
    /// Body velocity (v, ω) from wheel speeds.
    pub fn forward(&self, w: WheelSpeeds) -> (f64, f64) {
        let r = self.wheel_radius_m;
        (
            r * (w.right_radps + w.left_radps) / 2.0,
            r * (w.right_radps - w.left_radps) / self.wheelbase_m,
        )
    }

    /// Wheel speeds from body velocity (v, ω).
    pub fn inverse(&self, v_mps: f64, omega_radps: f64) -> WheelSpeeds {
        let half = omega_radps * self.wheelbase_m / 2.0;
        WheelSpeeds {
            left_radps: (v_mps - half) / self.wheel_radius_m,
            right_radps: (v_mps + half) / self.wheel_radius_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROBOT: DiffDrive = DiffDrive {
        wheel_radius_m: 0.1,
        wheelbase_m: 0.5,
    };

    #[test]
    fn case_k1_forward_and_inverse() {
        let (v, w) = ROBOT.forward(WheelSpeeds {
            left_radps: 4.5,
            right_radps: 5.5,
        });
        assert!((v - 0.5).abs() < 1e-12 && (w - 0.2).abs() < 1e-12);
        let back = ROBOT.inverse(0.5, 0.2);
        assert!((back.right_radps - 5.5).abs() < 1e-12);
        assert!((back.left_radps - 4.5).abs() < 1e-12);
    }
}
