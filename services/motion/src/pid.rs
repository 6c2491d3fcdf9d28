//! Discrete PID with output saturation and anti-windup (docs/kinematics.md). Pure.

/// Gains and output limit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain.
    pub ki: f64,
    /// Derivative gain.
    pub kd: f64,
    /// |output| limit.
    pub output_limit: f64,
}

/// A PID controller's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    gains: PidGains,
    integral: f64,
    previous_error: Option<f64>,
}

impl Pid {
    /// A controller at rest.
    pub fn new(gains: PidGains) -> Self {
        Self {
            gains,
            integral: 0.0,
            previous_error: None,
        }
    }

    /// Forgets the integral and the previous error.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.previous_error = None;
    }

    /// One step: error `e` over `dt_s`; returns the saturated output. When the output saturates
    /// in the direction of the error, the integral step is undone (anti-windup).
    pub fn step(&mut self, e: f64, dt_s: f64) -> f64 {
        if !(e.is_finite() && dt_s.is_finite() && dt_s > 0.0) {
            return 0.0;
        }
        let g = self.gains;
        let increment = e * dt_s;
        self.integral += increment;
        let derivative = self.previous_error.map_or(0.0, |p| (e - p) / dt_s);
        self.previous_error = Some(e);
        let u = g.kp * e + g.ki * self.integral + g.kd * derivative;
        let limit = g.output_limit.abs();
        if u.abs() > limit {
            if u.signum() == e.signum() {
                self.integral -= increment;
            }
            u.clamp(-limit, limit)
        } else {
            u
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn case_p1_three_steps() {
        let mut pid = Pid::new(PidGains {
            kp: 1.0,
            ki: 0.5,
            kd: 0.1,
            output_limit: 100.0,
        });
        let out: Vec<f64> = [1.0, 0.8, 0.5].iter().map(|&e| pid.step(e, 0.01)).collect();
        for (got, want) in out.iter().zip([1.005, -1.191, -2.4885]) {
            assert!((got - want).abs() < 1e-9, "{out:?}");
        }
    }

    #[test]
    fn case_p2_first_order_plant() {
        let mut pid = Pid::new(PidGains {
            kp: 0.5,
            ki: 5.0,
            kd: 0.0,
            output_limit: 12.0,
        });
        let (dt, mut w) = (1e-3, 0.0f64);
        let mut at = Vec::new();
        for k in 1..=500 {
            let u = pid.step(10.0 - w, dt);
            assert!((u - 5.0).abs() < 0.06, "u stays near 5: {u} at step {k}");
            w += dt * (-w + 2.0 * u) / 0.1;
            if k == 100 || k == 200 || k == 500 {
                at.push(w);
            }
        }
        for (got, want) in at.iter().zip([6.358, 8.660, 9.929]) {
            assert!((got - want).abs() < 0.05, "{at:?}");
        }
    }

    #[test]
    fn anti_windup_keeps_the_integral_bounded() {
        let mut pid = Pid::new(PidGains {
            kp: 1.0,
            ki: 10.0,
            kd: 0.0,
            output_limit: 1.0,
        });
        for _ in 0..10_000 {
            assert_eq!(pid.step(5.0, 0.01), 1.0);
        }
        // After the error reverses the output leaves saturation at once.
        assert!(pid.step(-0.5, 0.01) < 1.0);
    }

    proptest! {
        #[test]
        fn output_respects_the_limit(errors in proptest::collection::vec(-1e6f64..1e6, 1..100), limit in 0.1f64..100.0) {
            let mut pid = Pid::new(PidGains { kp: 3.0, ki: 2.0, kd: 0.5, output_limit: limit });
            for e in errors {
                let u = pid.step(e, 0.005);
                prop_assert!(u.is_finite() && u.abs() <= limit);
            }
        }
    }
}
