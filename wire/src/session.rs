//! Talking to a Strata robot over Zenoh, for the bridge on the robot and for every tool and
//! viewer off it: the session's configuration (`zenoh = { ... }` of a bridge or a viewer),
//! sending a remote command and waiting for its reply, and closing a session within a bound.
//! This is the crate's wiring: it does IO, and waits through `strata_runtime::clock`.

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;
use zenoh::Wait;

use crate::command::Reply;
use crate::Attachment;

/// How the bridge's Zenoh session joins the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// A peer: viewers connect to its `listen` endpoints (the default).
    #[default]
    Peer,
    /// A client of a Zenoh router (`connect` names it).
    Client,
}

/// `zenoh = { ... }` of a bridge process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Peer or client.
    pub mode: Mode,
    /// Endpoints to listen on. The default is loopback only: listening off the robot is a
    /// decision the manifest makes (`tcp/0.0.0.0:7447`).
    pub listen: Vec<String>,
    /// Endpoints (routers, viewers) to connect to.
    pub connect: Vec<String>,
    /// Multicast and gossip scouting (off: explicit endpoints only).
    pub scouting: bool,
    /// Link lease, ms: how long a silent peer is kept before it counts as gone.
    pub lease_ms: u64,
    /// A Zenoh configuration file (JSON5) for anything else — authentication, access control,
    /// TLS; the settings above are applied on top of it. Relative to the manifest.
    pub config_file: Option<PathBuf>,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: Mode::Peer,
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            scouting: false,
            lease_ms: 3000,
            config_file: None,
        }
    }
}

/// The Zenoh configuration: the file's, if any, with the manifest's settings on top.
pub fn zenoh_config(
    z: &ZenohConfig,
    file: Option<&std::path::Path>,
) -> Result<zenoh::Config, String> {
    let mut config = match file {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| format!("zenoh.config_file {}: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let mode = match z.mode {
        Mode::Peer => "\"peer\"",
        Mode::Client => "\"client\"",
    };
    let scouting = if z.scouting { "true" } else { "false" };
    for (key, value) in [
        ("mode", mode.to_string()),
        ("listen/endpoints", json(&z.listen)),
        ("connect/endpoints", json(&z.connect)),
        ("scouting/multicast/enabled", scouting.to_string()),
        ("scouting/gossip/enabled", scouting.to_string()),
        ("transport/link/tx/lease", z.lease_ms.to_string()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| format!("zenoh.{}: {e}", key.split('/').next().unwrap_or(key)))?;
    }
    Ok(config)
}

/// Sends a remote command (a query on `strata/<robot_id>/cmd/<kind>`) and waits for its reply,
/// sending it again with the same payload — the same sequence number — until one comes (the
/// bridge answers a retry with its first reply, so nothing is carried out twice), for at most
/// `give_up` or until `stop` says so. `None`: no reply.
pub fn send_command(
    session: &zenoh::Session,
    robot_id: &str,
    kind: &str,
    payload: &[u8],
    give_up: Duration,
    stop: &dyn Fn() -> bool,
) -> Option<Reply> {
    let key = crate::command_key(robot_id, kind);
    let watch = strata_runtime::clock::Stopwatch::start();
    loop {
        let reply = session
            .get(&key)
            .payload(payload.to_vec())
            .attachment(Attachment::of(session))
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .timeout(Duration::from_secs(3))
            .wait()
            .ok()
            .and_then(|replies| {
                replies.into_iter().find_map(|r| {
                    let sample = r.result().ok()?;
                    serde_json::from_slice::<Reply>(&sample.payload().to_bytes()).ok()
                })
            });
        if reply.is_some() || watch.elapsed() > give_up || stop() {
            return reply;
        }
        strata_runtime::clock::pause(Duration::from_millis(200));
    }
}

/// Closes a Zenoh session on a helper thread, waiting at most half of `timeout_ms`: a stalled
/// peer makes Zenoh's own close take its full timeout (10 s), longer than a deployment may take
/// to stop. Past that the session is left to the process's exit.
pub fn close_bounded(session: zenoh::Session, timeout_ms: u64) {
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let spawned = strata_runtime::thread::spawn("zenoh-close", move || {
        let _ = session.close().wait();
        let _ = done_tx.send(());
    });
    if spawned.is_ok()
        && done_rx
            .recv_timeout(Duration::from_millis(timeout_ms.max(100) / 2))
            .is_err()
    {
        tracing::warn!("zenoh session close timed out: leaving it to the exit");
    }
}
