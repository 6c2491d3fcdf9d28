//! `strata-teleop`: scripted velocity commands on `cmd_vel`, for demos and tests before a
//! planner exists (a square, driven forever or a set number of laps).

#![warn(missing_docs)]

use std::f64::consts::FRAC_PI_2;
use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::CMD_VEL;
use strata_interfaces::msg::{Twist2D, VelocityCommand};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

/// `[process.config]` of a teleop process.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Edge of the square, metres.
    pub side_m: f64,
    /// Speed along an edge, m/s.
    pub speed_mps: f64,
    /// Yaw rate in the corners, rad/s (positive: counter-clockwise).
    pub yaw_rate_radps: f64,
    /// Command rate, Hz.
    pub rate_hz: f64,
    /// Laps to drive (0: forever); then it commands a stop.
    pub laps: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            side_m: 1.0,
            speed_mps: 0.3,
            yaw_rate_radps: 0.8,
            rate_hz: 20.0,
            laps: 0,
        }
    }
}

impl Config {
    fn validate(&self) -> Result<(), String> {
        strata_runtime::config::positive(&[
            ("side_m", self.side_m),
            ("speed_mps", self.speed_mps),
            ("rate_hz", self.rate_hz),
        ])?;
        if !(self.yaw_rate_radps.is_finite() && self.yaw_rate_radps != 0.0) {
            return Err("yaw_rate_radps must be a finite non-zero number".into());
        }
        Ok(())
    }
}

/// The square script as a pure function of time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareScript {
    config: Config,
}

impl SquareScript {
    /// The script for `config`.
    pub fn new(config: Config) -> Self {
        Self { config }
    }

    fn edge_s(&self) -> f64 {
        self.config.side_m / self.config.speed_mps
    }

    fn corner_s(&self) -> f64 {
        FRAC_PI_2 / self.config.yaw_rate_radps.abs()
    }

    /// Duration of one lap, seconds.
    pub fn lap_s(&self) -> f64 {
        4.0 * (self.edge_s() + self.corner_s())
    }

    /// The command at `t_s` seconds after the start.
    pub fn command_at(&self, t_s: f64) -> Twist2D {
        let lap = self.lap_s();
        if t_s < 0.0 || (self.config.laps > 0 && t_s >= lap * f64::from(self.config.laps)) {
            return Twist2D::default();
        }
        let in_side = t_s.rem_euclid(lap) % (self.edge_s() + self.corner_s());
        if in_side < self.edge_s() {
            Twist2D {
                v_mps: self.config.speed_mps,
                omega_radps: 0.0,
            }
        } else {
            Twist2D {
                v_mps: 0.0,
                omega_radps: self.config.yaw_rate_radps,
            }
        }
    }
}

/// Parses and validates a teleop process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(|c: &Config| c.validate())
}

/// Runs the teleop process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let script = SquareScript::new(config);
    let node = ctx.node()?;
    let cmd_vel = node.publisher(CMD_VEL)?;
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_secs_f64(1.0 / config.rate_hz));
    let start_ns = node.clock().now_ns();
    tracing::info!(
        side_m = config.side_m,
        laps = config.laps,
        "driving a square"
    );
    exec.run(|wake| {
        if let Wake::Tick { now_ns } = wake {
            let t_s = now_ns.saturating_sub(start_ns) as f64 * 1e-9;
            let twist = script.command_at(t_s);
            if let Err(e) = cmd_vel.publish(VelocityCommand {
                twist,
                ..Default::default()
            }) {
                tracing::warn!(error = %e, "cmd_vel not sent");
            }
        }
        Flow::Continue
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_alternates_edges_and_corners() {
        let s = SquareScript::new(Config {
            side_m: 1.0,
            speed_mps: 0.5,
            yaw_rate_radps: FRAC_PI_2,
            rate_hz: 10.0,
            laps: 1,
        });
        assert_eq!(s.lap_s(), 12.0);
        assert_eq!(s.command_at(0.5).v_mps, 0.5);
        assert_eq!(s.command_at(2.5).omega_radps, FRAC_PI_2);
        assert_eq!(s.command_at(3.5).v_mps, 0.5);
        assert_eq!(
            s.command_at(12.5),
            Twist2D::default(),
            "stops after its laps"
        );
    }

    #[test]
    fn integrating_the_script_closes_the_square() {
        let s = SquareScript::new(Config::default());
        let dt = 1e-4;
        let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
        let mut t = 0.0;
        while t < s.lap_s() {
            let c = s.command_at(t);
            x += c.v_mps * th.cos() * dt;
            y += c.v_mps * th.sin() * dt;
            th += c.omega_radps * dt;
            t += dt;
        }
        assert!(x.abs() < 1e-3 && y.abs() < 1e-3, "back at start: {x} {y}");
    }
}
