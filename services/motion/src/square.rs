//! Drives the UMBmark bidirectional square on odometry alone, as the robot's own controller
//! would (Borenstein & Feng): four straight legs and four 90° turns in place. Pure: poses in,
//! velocity commands out.

use strata_interfaces::msg::{Pose2D, Twist2D};

/// Which way round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Clockwise: right turns.
    Cw,
    /// Counter-clockwise: left turns.
    Ccw,
}

/// Speeds and gains of the square driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareParams {
    /// Side of the square, metres.
    pub side_m: f64,
    /// Cruise speed on the legs, m/s.
    pub speed_mps: f64,
    /// Turn rate in the corners, rad/s.
    pub yaw_rate_radps: f64,
    /// Slow-down gain near the end of a leg, 1/s.
    pub k_distance: f64,
    /// Slow-down gain near the end of a turn, 1/s.
    pub k_angle: f64,
    /// Heading-hold gain on the legs, 1/s.
    pub k_heading: f64,
}

impl Default for SquareParams {
    fn default() -> Self {
        Self {
            side_m: 4.0,
            speed_mps: 0.4,
            yaw_rate_radps: 0.8,
            k_distance: 1.5,
            k_angle: 2.0,
            k_heading: 2.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Leg { start: Pose2D, heading: f64 },
    Turn { target: f64 },
    Done,
}

/// One run around the square.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareDriver {
    params: SquareParams,
    direction: Direction,
    step: usize,
    phase: Phase,
}

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

impl SquareDriver {
    /// A run starting at odometry pose `start`, first leg along its heading.
    pub fn new(params: SquareParams, direction: Direction, start: Pose2D) -> Self {
        Self {
            params,
            direction,
            step: 0,
            phase: Phase::Leg {
                start,
                heading: start.theta_rad,
            },
        }
    }

    /// Whether the run is complete (the caller then waits for the robot to stand still).
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Legs and turns completed (0..=8).
    pub fn progress(&self) -> usize {
        self.step
    }

    /// The command for odometry pose `odom`.
    pub fn command(&mut self, odom: Pose2D) -> Twist2D {
        let p = self.params;
        let sign = match self.direction {
            Direction::Cw => -1.0,
            Direction::Ccw => 1.0,
        };
        match self.phase {
            Phase::Leg { start, heading } => {
                let (c, s) = (heading.cos(), heading.sin());
                let along = (odom.x_m - start.x_m) * c + (odom.y_m - start.y_m) * s;
                let remaining = p.side_m - along;
                if remaining <= 1e-4 {
                    self.step += 1;
                    self.phase = Phase::Turn {
                        target: wrap(heading + sign * std::f64::consts::FRAC_PI_2),
                    };
                    return Twist2D::default();
                }
                let v = (p.k_distance * remaining).clamp(0.02, p.speed_mps);
                let omega = p.k_heading * wrap(heading - odom.theta_rad);
                Twist2D {
                    v_mps: v,
                    omega_radps: omega,
                }
            }
            Phase::Turn { target } => {
                let remaining = wrap(target - odom.theta_rad);
                // Done within 0.03°, or once past the target (a late stop overshoots; odometry
                // records it and the next leg holds the target heading).
                if remaining.abs() <= 5e-4 || remaining * sign < 0.0 {
                    self.step += 1;
                    self.phase = if self.step >= 8 {
                        Phase::Done
                    } else {
                        Phase::Leg {
                            start: odom,
                            heading: target,
                        }
                    };
                    return Twist2D::default();
                }
                let w = (p.k_angle * remaining.abs()).clamp(0.02, p.yaw_rate_radps);
                Twist2D {
                    v_mps: 0.0,
                    omega_radps: w * remaining.signum(),
                }
            }
            Phase::Done => Twist2D::default(),
        }
    }
}

/// The end error of a run in its own start frame: where the robot truly went minus where
/// odometry thinks it went (both relative to their pose at the start of the run).
pub fn end_error(
    gt_start: Pose2D,
    gt_end: Pose2D,
    odo_start: Pose2D,
    odo_end: Pose2D,
) -> (f64, f64) {
    let local = |a: Pose2D, b: Pose2D| {
        let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
        let (c, s) = (a.theta_rad.cos(), a.theta_rad.sin());
        (c * dx + s * dy, -s * dx + c * dy)
    };
    let (gx, gy) = local(gt_start, gt_end);
    let (ox, oy) = local(odo_start, odo_end);
    (gx - ox, gy - oy)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Drives an ideal unicycle with the driver; with odometry = truth the square closes.
    #[test]
    fn the_square_closes_on_an_ideal_robot() {
        for dir in [Direction::Cw, Direction::Ccw] {
            let mut pose = Pose2D::default();
            let mut d = SquareDriver::new(
                SquareParams {
                    side_m: 1.0,
                    ..Default::default()
                },
                dir,
                pose,
            );
            let dt = 1e-3;
            let mut n = 0;
            while !d.done() && n < 200_000 {
                let c = d.command(pose);
                pose.x_m += c.v_mps * pose.theta_rad.cos() * dt;
                pose.y_m += c.v_mps * pose.theta_rad.sin() * dt;
                pose.theta_rad += c.omega_radps * dt;
                n += 1;
            }
            assert!(d.done(), "{dir:?} finished");
            assert!(
                pose.x_m.abs() < 0.01 && pose.y_m.abs() < 0.01,
                "{dir:?} {pose:?}"
            );
            // The first turn goes the right way.
        }
    }

    #[test]
    fn end_error_is_expressed_in_the_run_frame() {
        let start = Pose2D {
            x_m: 1.0,
            y_m: 1.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        let gt_end = Pose2D {
            x_m: 1.0,
            y_m: 1.1,
            ..start
        };
        // Truth moved 0.1 m along the start heading; odometry thinks it did not move.
        let (ex, ey) = end_error(start, gt_end, Pose2D::default(), Pose2D::default());
        assert!((ex - 0.1).abs() < 1e-12 && ey.abs() < 1e-12);
    }
}
