//! Inspecting and commanding a running deployment, on the robot (through its iceoryx2 prefix)
//! or remotely (through its bridge on Zenoh): which deployment a tool means ([`Target`],
//! [`Remote`]), and the deployment's health.
//!
//! - [`status`]: `strata status` (local and `--remote`);
//! - [`topic`]: `strata topic list | echo | hz` (local and `--remote`);
//! - [`command`]: `strata goal | cancel | estop | hop | localize set-pose` and the remote
//!   commands.

use std::time::Duration;

use anyhow::{bail, Context};
use strata_interfaces::catalogue::HEALTH;
use strata_interfaces::msg::DeploymentHealth;
use strata_runtime::clock::wait_until;
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::{Clock, Node};

pub mod command;
pub mod status;
pub mod topic;

/// Which deployment a tool looks at.
#[derive(Debug, Clone, clap::Args)]
pub struct Target {
    /// The deployment's manifest (its iceoryx2 prefix is read from it).
    #[arg(long, conflicts_with = "prefix")]
    pub manifest: Option<std::path::PathBuf>,
    /// The deployment's iceoryx2 prefix.
    #[arg(long)]
    pub prefix: Option<String>,
}

impl Target {
    /// The deployment's iceoryx2 config.
    pub fn iox(&self) -> anyhow::Result<IoxConfig> {
        let prefix = match (&self.manifest, &self.prefix) {
            (Some(path), _) => strata_runtime::Manifest::load(path)?.prefix,
            (None, Some(prefix)) => prefix.clone(),
            (None, None) => bail!("name the deployment with --manifest <file> or --prefix <p>"),
        };
        Ok(IoxConfig::for_prefix(&prefix)?)
    }

    fn node(&self, role: &str) -> anyhow::Result<Node> {
        let iox = self.iox()?;
        // Tools do not know the deployment's epoch; stamps they write are their own time.
        let node = Node::create(
            &format!("{role}-{}", std::process::id()),
            &iox,
            Clock::start(1.0)?,
        )?;
        Ok(node)
    }
}

/// Removes what a tool's own node left under a prefix nobody else uses (a tool started when no
/// deployment ran, or one that outlived it).
pub fn cleanup_if_unused(target: &Target) {
    if let Ok(iox) = target.iox() {
        if iox::alive_nodes(&iox).is_empty() {
            iox::cleanup_dead_nodes(&iox);
            let _ = iox::remove_all(&iox);
        }
    }
}

/// The latest deployment health, waiting up to `timeout` for the supervisor's latched sample.
pub fn read_health(target: &Target, timeout: Duration) -> anyhow::Result<DeploymentHealth> {
    let iox = target.iox()?;
    if !iox.root_dir().exists() {
        bail!(
            "no deployment under iceoryx2 prefix `{}`; is the deployment running?",
            iox.prefix()
        );
    }
    let node = target.node("status")?;
    let sub = node.subscriber(HEALTH)?;
    let health = wait_until(timeout, || sub.take_latest().ok().flatten());
    health.with_context(|| {
        format!(
            "no health report from a supervisor under prefix `{}` within {:?}; is the deployment running?",
            node.config().prefix(),
            timeout
        )
    })
}

/// Where a remote tool finds a robot: its `robot_id` and the endpoints to connect to (none:
/// multicast scouting on the LAN).
#[derive(Debug, Clone)]
pub struct Remote {
    /// The robot's id (its bridge publishes `strata/<robot_id>/...`).
    pub robot_id: String,
    /// Zenoh endpoints to connect to, such as `tcp/192.168.1.20:7447`.
    pub connect: Vec<String>,
}

impl Remote {
    /// A Zenoh session of a remote tool: the viewer's, listening nowhere (scouting the LAN when
    /// no endpoint is given).
    fn session(&self) -> anyhow::Result<zenoh::Session> {
        anyhow::ensure!(
            strata_wire::valid_chunk(&self.robot_id),
            "`{}` is not a robot id",
            self.robot_id
        );
        strata_viewer::service::open_session(&self.connect, &[], None)
    }
}

/// `--remote` and `--connect`: the robot a command reaches over Zenoh instead of through the
/// local deployment's shared memory.
#[derive(Debug, Clone, clap::Args)]
pub struct RemoteArgs {
    /// Over Zenoh, through this robot's bridge instead (its `robot_id`).
    #[arg(long, value_name = "ROBOT_ID", conflicts_with_all = ["manifest", "prefix"])]
    pub remote: Option<String>,
    /// With `--remote`: Zenoh endpoints to connect to, such as `tcp/192.168.1.20:7447`
    /// (repeatable; none: multicast scouting on the LAN).
    #[arg(long, value_name = "ENDPOINT", requires = "remote")]
    pub connect: Vec<String>,
}

impl RemoteArgs {
    /// The robot, when `--remote` names one.
    pub fn robot(self) -> Option<Remote> {
        self.remote.map(|robot_id| Remote {
            robot_id,
            connect: self.connect,
        })
    }
}

/// A positive number of seconds from the command line; the error names the flag.
pub fn seconds(s: f64, what: &str) -> anyhow::Result<Duration> {
    if !(s.is_finite() && s > 0.0) {
        anyhow::bail!("{what} must be a positive number of seconds, got {s}");
    }
    Ok(Duration::from_secs_f64(s))
}
