//! `strata-sim`: the simulated robot.
//!
//! This first version is a kinematic unicycle driven by `cmd_vel` with the robot description's
//! velocity and acceleration limits, a command watchdog, and ground truth plus the map-frame
//! pose estimate as outputs. The full simulator (worlds, wheel dynamics, laser, bumpers, moving
//! obstacles) replaces the plant and inputs; see the project's issues.

#![warn(missing_docs)]

pub mod plant;
pub mod world;

use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::{CMD_VEL, GROUND_TRUTH, POSE};
use strata_interfaces::msg::{GroundTruth, PoseEstimate, Twist2D};
use strata_runtime::config::ConfigError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Wake};

use crate::plant::{Limits, Unicycle};

/// `[process.config]` of a sim process.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Physics rate, Hz (deployment time).
    pub physics_hz: f64,
    /// How often the outputs are published, Hz.
    pub publish_hz: f64,
    /// A command older than this stops the robot (the motor driver's watchdog), ms.
    pub command_timeout_ms: u64,
    /// Initial pose: x, metres.
    pub start_x_m: f64,
    /// Initial pose: y, metres.
    pub start_y_m: f64,
    /// Initial pose: heading, radians.
    pub start_theta_rad: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            physics_hz: 1000.0,
            publish_hz: 50.0,
            command_timeout_ms: 250,
            start_x_m: 0.0,
            start_y_m: 0.0,
            start_theta_rad: 0.0,
        }
    }
}

/// Parses and validates a sim process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, ConfigError> {
    let config: Config = spec.parse_config()?;
    let bad = |m: &str| {
        let mut e = ConfigError::new(&spec.config_source, m).at_key(spec.config_key.clone());
        e.line = spec.config_line;
        e
    };
    if !(config.physics_hz.is_finite() && config.physics_hz >= 10.0) {
        return Err(bad("physics_hz must be at least 10"));
    }
    if !(config.publish_hz.is_finite() && config.publish_hz > 0.0) {
        return Err(bad("publish_hz must be greater than 0"));
    }
    if config.publish_hz > config.physics_hz {
        return Err(bad("publish_hz must not exceed physics_hz"));
    }
    if ![config.start_x_m, config.start_y_m, config.start_theta_rad]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(bad("the start pose must hold finite numbers"));
    }
    Ok(config)
}

/// Runs the sim process until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let robot = *ctx.robot();
    let limits = Limits::from(&robot);
    let node = ctx.node()?;
    let cmd_vel = node.subscriber(CMD_VEL)?;
    let ground_truth = node.publisher(GROUND_TRUTH)?;
    let pose = node.publisher(POSE)?;

    let mut plant = Unicycle::at(config.start_x_m, config.start_y_m, config.start_theta_rad);
    let step_ns = (1e9 / config.physics_hz) as u64;
    let publish_every_ns = (1e9 / config.publish_hz) as u64;
    let timeout_ns = config.command_timeout_ms * 1_000_000;

    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    // Wake every 2 ms of wall time and run as many physics steps as deployment time has
    // advanced, so a raised time scale keeps the physics exact.
    let tick = ctx
        .clock
        .to_deployment(Duration::from_millis(2))
        .max(Duration::from_nanos(step_ns));
    exec.tick_every(tick);
    let cmd_input = exec.add_input(&cmd_vel, None);

    let mut sim_ns = node.clock().now_ns();
    let mut command = Twist2D::default();
    let mut command_ns: Option<u64> = None;
    let mut next_publish_ns = sim_ns;
    let mut watchdog_tripped = false;
    tracing::info!(physics_hz = config.physics_hz, "simulation running");
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == cmd_input => match cmd_vel.take_latest() {
                Ok(Some(msg)) => {
                    command = msg.twist;
                    command_ns = Some(node.clock().now_ns());
                    watchdog_tripped = false;
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "cmd_vel receive failed"),
            },
            Wake::Tick { now_ns } => {
                while sim_ns + step_ns <= now_ns {
                    sim_ns += step_ns;
                    let fresh = command_ns.is_some_and(|t| sim_ns.saturating_sub(t) <= timeout_ns);
                    if !fresh && command_ns.is_some() && !watchdog_tripped {
                        watchdog_tripped = true;
                        tracing::warn!("command watchdog: stopping the wheels");
                    }
                    let target = if fresh { command } else { Twist2D::default() };
                    plant.step(target, step_ns as f64 * 1e-9, &limits);
                    if sim_ns >= next_publish_ns {
                        next_publish_ns += publish_every_ns;
                        let truth = GroundTruth {
                            header: strata_interfaces::msg::Header {
                                stamp_ns: sim_ns,
                                seq: 0,
                            },
                            pose: plant.pose(),
                            twist: plant.twist(),
                            // No obstacles in this plant yet: the largest finite distance.
                            min_clearance_m: f64::MAX,
                            ..Default::default()
                        };
                        let _ = ground_truth.publish(truth);
                        let _ = pose.publish(PoseEstimate {
                            header: truth.header,
                            pose: plant.pose(),
                            ..Default::default()
                        });
                    }
                }
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}
