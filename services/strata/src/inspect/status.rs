//! `strata status`: the deployment's health, from its supervisor (local) or its bridge
//! (`--remote`).

use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use strata_interfaces::catalogue;
use strata_interfaces::msg::DeploymentHealth;

use super::{read_health, Remote, RemoteArgs, Target};

/// `strata status`'s arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    target: Target,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// `strata status`: from the local deployment, or the robot's bridge with `--remote`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.remote.robot() {
        Some(robot) => status_remote(&robot, args.json)?,
        None => status(&args.target, args.json)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `strata status`.
pub fn status(target: &Target, json: bool) -> anyhow::Result<()> {
    let health = read_health(target, Duration::from_secs(3))?;
    print_health(&health, json)
}

/// `strata status --remote <robot_id>`: the robot's `health` from its bridge over Zenoh.
pub fn status_remote(remote: &Remote, json: bool) -> anyhow::Result<()> {
    use zenoh::Wait;
    let rows = catalogue::topics();
    let known: Vec<&str> = rows.iter().map(|r| r.type_name).collect();
    let session = remote.session()?;
    let key = strata_wire::key(&remote.robot_id, "health");
    let replies = session
        .get(&key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .timeout(Duration::from_secs(3))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let mut health = None;
    for reply in replies {
        if let Ok(sample) = reply.result() {
            let encoding = sample.encoding().to_string();
            let value = strata_wire::decode(&encoding, &sample.payload().to_bytes(), &known)?;
            health = Some(serde_json::from_value::<DeploymentHealth>(value)?);
            break;
        }
    }
    let _ = session.close().wait();
    let Some(health) = health else {
        bail!(
            "no health from robot `{}`; is its bridge reachable and does it carry `health`?",
            remote.robot_id
        );
    };
    print_health(&health, json)
}

fn print_health(health: &DeploymentHealth, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(health)?);
        return Ok(());
    }
    let now_ns = health.header.stamp_ns;
    println!(
        "deployment {} (supervisor pid {}, deployment time {:.1} s)",
        health.deployment.as_str().unwrap_or("?"),
        health.supervisor_pid,
        now_ns as f64 * 1e-9
    );
    println!(
        "{:<16} {:<11} {:>8} {:>8} {:>14} {:>9} {:>7} {:>11}",
        "PROCESS", "STATE", "PID", "RESTARTS", "HEARTBEAT AGO", "OVERRUNS", "STALE", "SEND ERRORS"
    );
    for p in health.processes.as_slice()? {
        let ago = if p.last_heartbeat_ns == 0 {
            "-".to_string()
        } else {
            format!(
                "{:.0} ms",
                now_ns.saturating_sub(p.last_heartbeat_ns) as f64 * 1e-6
            )
        };
        let state = p
            .state
            .get()
            .map(|s| s.to_string())
            .unwrap_or_else(|e| e.to_string());
        println!(
            "{:<16} {:<11} {:>8} {:>8} {:>14} {:>9} {:>7} {:>11}",
            p.process.as_str().unwrap_or("?"),
            state,
            p.pid,
            p.n_restarts,
            ago,
            p.n_overruns,
            p.n_stale_inputs,
            p.n_send_errors
        );
    }
    Ok(())
}
