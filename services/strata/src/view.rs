//! `strata view`: the operator's side, watching every robot on the Zenoh network through the
//! viewer crate ([`strata_viewer::service::run`]): a web page and a Foxglove WebSocket server.

use std::path::PathBuf;
use std::process::ExitCode;

/// `strata view`'s arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Zenoh endpoints to connect to: robots' bridges or a router, such as
    /// `tcp/192.168.1.20:7447` (repeatable; none: multicast scouting on the LAN).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on, for robots that connect to the viewer (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A Zenoh configuration file (JSON5) for authentication, access control or TLS.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Where the page is served (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub http: std::net::SocketAddr,
    /// Where the Foxglove WebSocket server listens (port 0: any free port). It has no
    /// authentication of its own: keep it on loopback, or behind a tunnel.
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub foxglove: std::net::SocketAddr,
    /// Print the addresses as one JSON object on stdout once both servers listen, then one
    /// JSON object per change of a robot's presence (`{"robot_id", "presence"}`).
    #[arg(long)]
    pub json: bool,
}

/// Serves the page and the Foxglove server until Ctrl-C / SIGTERM.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        connect,
        listen,
        zenoh_config,
        http,
        foxglove,
        json,
    } = args;
    strata_runtime::signals::install()?;
    let options = strata_viewer::service::Options {
        connect,
        listen,
        config_file: zenoh_config,
        http,
        foxglove,
    };
    strata_viewer::service::run(
        &options,
        &strata_runtime::signals::termination_requested,
        |ready| {
            if json {
                println!("{}", serde_json::to_string(ready).unwrap_or_default());
            } else {
                println!(
                    "strata view: open {} (Foxglove: connect to {})",
                    ready.http, ready.foxglove
                );
            }
        },
        |robot| {
            // One line per change of a robot's presence (online, stale, offline). A
            // closed stdout is no reason to stop viewing: write errors are ignored.
            use std::io::Write;
            let presence = serde_json::to_value(robot.presence).unwrap_or_default();
            let line = if json {
                serde_json::json!({ "robot_id": robot.robot_id, "presence": presence }).to_string()
            } else {
                format!(
                    "robot {}: {}",
                    robot.robot_id,
                    presence.as_str().unwrap_or("?")
                )
            };
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}").and_then(|()| out.flush());
        },
    )?;
    Ok(ExitCode::SUCCESS)
}
