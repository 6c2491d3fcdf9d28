//! The deployment's iceoryx2 configuration, service names, and housekeeping of its resources.
//!
//! A deployment is isolated by its prefix (shared-memory names in `/dev/shm`) and its root path
//! (node, service and event-socket files), both derived from the prefix, so that two deployments
//! on one machine never see each other and every tool finds a deployment from its prefix alone.

use std::path::PathBuf;
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use crate::manifest::validate_prefix;

/// Where deployments keep their iceoryx2 files, one folder per prefix.
pub const ROOT_BASE: &str = "/tmp/strata/iceoryx2";

/// A deployment's iceoryx2 config.
#[derive(Debug, Clone)]
pub struct IoxConfig {
    prefix: String,
    config: Config,
}

/// A prefix or root path was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid iceoryx2 prefix: {0}")]
pub struct InvalidPrefix(pub String);

impl IoxConfig {
    /// The config for the deployment with iceoryx2 prefix `prefix`.
    pub fn for_prefix(prefix: &str) -> Result<Self, InvalidPrefix> {
        validate_prefix(prefix).map_err(InvalidPrefix)?;
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(prefix.as_bytes()).map_err(|e| InvalidPrefix(format!("{e:?}")))?;
        let root = format!("{ROOT_BASE}/{prefix}/");
        let root_path = Path::new(root.as_bytes()).map_err(|e| InvalidPrefix(format!("{e:?}")))?;
        config.global.set_root_path(&root_path);
        Ok(Self {
            prefix: prefix.to_string(),
            config,
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The folder holding this deployment's iceoryx2 files.
    pub fn root_dir(&self) -> PathBuf {
        PathBuf::from(format!("{ROOT_BASE}/{}", self.prefix))
    }

    /// The iceoryx2 config.
    pub fn iceoryx2(&self) -> &Config {
        &self.config
    }
}

/// The iceoryx2 service name of topic `topic`.
pub fn service_name(
    topic: &str,
) -> Result<ServiceName, iceoryx2::service::service_name::ServiceNameError> {
    ServiceName::new(&format!("strata/{topic}"))
}

/// The topic name of an iceoryx2 service name, if it is one of ours.
pub fn topic_of(service: &str) -> Option<&str> {
    service.strip_prefix("strata/")
}

/// Runs `open` up to a few times: another process may be creating or cleaning the same service
/// at this moment (iceoryx2 reports that as a transient error).
pub fn retry_open<T, E>(mut open: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let mut attempt = 0;
    loop {
        match open() {
            Ok(v) => return Ok(v),
            Err(e) if attempt >= 4 => return Err(e),
            Err(_) => {
                attempt += 1;
                crate::clock::pause(Duration::from_millis(10 << attempt));
            }
        }
    }
}

/// What a housekeeping pass found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cleanup {
    /// Nodes still alive.
    pub alive: usize,
    /// Dead nodes whose resources were removed.
    pub removed: usize,
    /// Dead nodes that could not be removed.
    pub failed: usize,
}

/// Removes the resources of every dead node under `config`'s prefix.
pub fn cleanup_dead_nodes(config: &IoxConfig) -> Cleanup {
    let mut result = Cleanup::default();
    let mut dead = Vec::new();
    let listed = Node::<ipc::Service>::list(config.iceoryx2(), |state| {
        match state {
            NodeState::Alive(_) => result.alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    });
    if listed.is_err() {
        return result;
    }
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(_) => result.removed += 1,
            Err(_) => result.failed += 1,
        }
    }
    result
}

/// Names of the nodes alive under `config`'s prefix.
pub fn alive_nodes(config: &IoxConfig) -> Vec<String> {
    let mut names = Vec::new();
    let _ = Node::<ipc::Service>::list(config.iceoryx2(), |state| {
        if let NodeState::Alive(view) = state {
            if let Some(details) = view.details().as_ref() {
                names.push(details.name().to_string());
            }
        }
        CallbackProgression::Continue
    });
    names
}

/// Shared-memory files of this prefix in `/dev/shm`.
pub fn shm_files(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            if entry.file_name().to_string_lossy().starts_with(prefix) {
                out.push(entry.path());
            }
        }
    }
    out.sort();
    out
}

/// Removes everything the deployment left in the file system. Call only when no process of the
/// deployment is alive: first the root-path folder, then the shared memory, and the per-prefix
/// management segment last (iceoryx2 keeps it for the life of the prefix).
pub fn remove_all(config: &IoxConfig) -> std::io::Result<()> {
    let root = config.root_dir();
    if root.exists() {
        std::fs::remove_dir_all(&root)?;
    }
    let files = shm_files(config.prefix());
    let (mgmt, rest): (Vec<_>, Vec<_>) = files
        .into_iter()
        .partition(|p| p.to_string_lossy().ends_with("global_mgmt"));
    for f in rest.into_iter().chain(mgmt) {
        match std::fs::remove_file(&f) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}
