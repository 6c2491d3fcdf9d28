//! What a process learns from the supervisor that started it.
//!
//! The supervisor passes the manifest's path, the process's name, the deployment clock's epoch
//! and time scale, and the iceoryx2 prefix through environment variables. A process reads the
//! manifest itself: its configuration and the shared robot description come from there.

use std::path::PathBuf;
use std::time::Duration;

use crate::clock::{Clock, InvalidTimeScale};
use crate::config::FileError;
use crate::iox::{InvalidPrefix, IoxConfig};
use crate::manifest::{Manifest, ProcessSpec, RobotDescription};
use crate::node::{Node, PortError};

/// Path of the deployment manifest.
pub const ENV_MANIFEST: &str = "STRATA_MANIFEST";
/// Name of the process in the manifest.
pub const ENV_PROCESS: &str = "STRATA_PROCESS";
/// `CLOCK_MONOTONIC` nanoseconds at deployment time zero.
pub const ENV_EPOCH_NS: &str = "STRATA_EPOCH_NS";
/// Deployment time scale.
pub const ENV_TIME_SCALE: &str = "STRATA_TIME_SCALE";
/// iceoryx2 prefix of the deployment.
pub const ENV_PREFIX: &str = "STRATA_PREFIX";
/// The robot id, when `strata up --robot-id` overrides the manifest's (optional).
pub const ENV_ROBOT_ID: &str = "STRATA_ROBOT_ID";
/// Zenoh endpoints to listen on, comma-separated, when `strata up --zenoh-listen` overrides
/// the bridge's (optional).
pub const ENV_ZENOH_LISTEN: &str = "STRATA_ZENOH_LISTEN";
/// The deployment's state folder, as the supervisor chose it.
pub const ENV_STATE_DIR: &str = "STRATA_STATE_DIR";

/// The process could not learn its context.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContextError {
    /// A required environment variable is missing or malformed.
    #[error("environment variable {name}: {problem} (processes are started by `strata up`)")]
    Env {
        /// The variable.
        name: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// The manifest is invalid.
    #[error(transparent)]
    Manifest(#[from] FileError),
    /// The manifest has no such process.
    #[error("manifest {manifest} has no process named `{process}`")]
    UnknownProcess {
        /// The manifest.
        manifest: PathBuf,
        /// The name looked for.
        process: String,
    },
    /// Bad time scale.
    #[error(transparent)]
    TimeScale(#[from] InvalidTimeScale),
    /// Bad prefix.
    #[error(transparent)]
    Prefix(#[from] InvalidPrefix),
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] PortError),
}

/// A process's view of its deployment.
#[derive(Debug, Clone)]
pub struct ProcessContext {
    /// The whole manifest.
    pub manifest: Manifest,
    /// This process's entry.
    pub process: ProcessSpec,
    /// The deployment clock.
    pub clock: Clock,
    /// The deployment's iceoryx2 config.
    pub iox: IoxConfig,
    /// Zenoh endpoints the deployment's bridge listens on instead of its config's
    /// (`strata up --zenoh-listen`).
    pub zenoh_listen: Option<Vec<String>>,
    /// The deployment's state folder (the mission journal lives there).
    pub state_dir: PathBuf,
}

fn env(name: &'static str) -> Result<String, ContextError> {
    std::env::var(name).map_err(|e| ContextError::Env {
        name,
        problem: e.to_string(),
    })
}

impl ProcessContext {
    /// Reads the context the supervisor passed in the environment.
    pub fn from_env() -> Result<Self, ContextError> {
        let manifest_path = PathBuf::from(env(ENV_MANIFEST)?);
        let process = env(ENV_PROCESS)?;
        let epoch: u64 = env(ENV_EPOCH_NS)?.parse().map_err(|e| ContextError::Env {
            name: ENV_EPOCH_NS,
            problem: format!("{e}"),
        })?;
        let scale: f64 = env(ENV_TIME_SCALE)?
            .parse()
            .map_err(|e| ContextError::Env {
                name: ENV_TIME_SCALE,
                problem: format!("{e}"),
            })?;
        let prefix = env(ENV_PREFIX)?;
        let mut manifest = Manifest::load(&manifest_path)?;
        if let Ok(id) = std::env::var(ENV_ROBOT_ID) {
            manifest.robot_id = id;
        }
        let mut ctx = Self::new(
            manifest,
            &process,
            Clock::with_epoch(epoch, scale)?,
            &prefix,
        )?;
        ctx.zenoh_listen = std::env::var(ENV_ZENOH_LISTEN)
            .ok()
            .map(|v| v.split(',').map(str::to_string).collect());
        if let Some(dir) = std::env::var_os(ENV_STATE_DIR).filter(|d| !d.is_empty()) {
            ctx.state_dir = PathBuf::from(dir);
        }
        Ok(ctx)
    }

    /// The context of process `process` of `manifest`.
    pub fn new(
        manifest: Manifest,
        process: &str,
        clock: Clock,
        prefix: &str,
    ) -> Result<Self, ContextError> {
        let spec =
            manifest
                .process(process)
                .cloned()
                .ok_or_else(|| ContextError::UnknownProcess {
                    manifest: manifest.path.clone(),
                    process: process.to_string(),
                })?;
        Ok(Self {
            iox: IoxConfig::for_prefix(prefix)?,
            state_dir: manifest.state_dir_for(prefix),
            manifest,
            process: spec,
            clock,
            zenoh_listen: None,
        })
    }

    /// The robot description.
    pub fn robot(&self) -> &RobotDescription {
        &self.manifest.robot
    }

    /// Parses this process's configuration.
    pub fn config<T: serde::de::DeserializeOwned>(&self) -> Result<T, FileError> {
        self.process.parse_config()
    }

    /// Creates this process's iceoryx2 node, named after the process.
    pub fn node(&self) -> Result<Node, ContextError> {
        Ok(Node::create(&self.process.name, &self.iox, self.clock)?)
    }

    /// How often the work loop beats (wall time, as the supervisor's deadline): five beats per
    /// heartbeat timeout, at most every 100 ms.
    pub fn heartbeat_period(&self) -> Duration {
        let timeout = Duration::from_millis(self.manifest.supervisor.heartbeat_timeout_ms);
        (timeout / 5).min(Duration::from_millis(100))
    }
}
