//! `strata bench motion`: the motion-control loop's period, measured across processes.
//!
//! Starts a deployment (by default `deploy/robot.toml`: sim, motion, teleop), subscribes to
//! `wheel_cmd` — which motion control publishes once per control tick — and records the arrival
//! times in this process. The period distribution therefore includes the IPC hop and wake-up.
//! Overruns are the motion process's own count (late or long ticks), from the supervisor.

use std::time::Duration;

use anyhow::bail;
use iceoryx2::prelude::*;
use strata_interfaces::catalogue::{HEALTH, WHEEL_CMD};
use strata_runtime::clock::{monotonic_ns, wait_until, Stopwatch};
use strata_runtime::node::{Input, Ipc};
use strata_runtime::{signals, Clock, Node};

use crate::child::{load_with_motion, start};
use strata_core::stats::percentile;

/// Options of `strata bench motion` (the deployment needs a motion process).
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    #[command(flatten)]
    pub deployment: crate::bench::args::MeasuredDeployment,
    /// Time scale (default: the manifest's).
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `strata bench motion`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if !(options.deployment.seconds.is_finite() && options.deployment.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    signals::install()?;
    let (manifest, motion, config, _) = load_with_motion(&options.deployment.manifest)?;
    let scale = options.time_scale.unwrap_or(manifest.time_scale);
    let prefix = format!("benchm{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("strata-bench-motion-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut doc: toml::Table =
        toml::from_str(&std::fs::read_to_string(&options.deployment.manifest)?)?;
    if let Some(d) = doc.get_mut("deployment").and_then(|d| d.as_table_mut()) {
        d.insert("time_scale".into(), scale.into());
    }
    // In the bench's own folder, never beside the shipped manifests: its files made absolute.
    crate::mission_run::absolute_paths(
        &mut doc,
        &crate::mission_run::base_dir(&options.deployment.manifest)?,
    );
    let text = toml::to_string(&doc)?;
    let copy = dir.join("manifest.toml");
    std::fs::write(&copy, text)?;
    let result = measure(&copy, &dir, &prefix, options.deployment.seconds, scale, config.rate_hz, &motion.name, None)
        .map(|m| {
        let (periods, overruns) = (m.periods_ms, m.overruns);
        let expected_ms = 1000.0 / config.rate_hz;
        let (p50, p99, max) = (
            percentile(&periods, 50.0),
            percentile(&periods, 99.0),
            *periods.last().unwrap_or(&0.0),
        );
        let late = periods.iter().filter(|&&p| p > 1.5 * expected_ms).count();
        if options.json {
            println!(
                "{}",
                serde_json::json!({
                    "process": motion.name,
                    "rate_hz": config.rate_hz,
                    "time_scale": scale,
                    "period_p50_ms": p50,
                    "period_p99_ms": p99,
                    "period_max_ms": max,
                    "late_periods": late,
                    "samples": periods.len(),
                    "overruns": overruns,
                })
            );
        } else {
            println!(
                "motion control loop ({} Hz, expected period {expected_ms:.2} ms; time scale {scale}), seen from another process via wheel_cmd:",
                config.rate_hz
            );
            println!(
                "  period p50 {p50:.3} ms, p99 {p99:.3} ms, max {max:.3} ms (deployment time)"
            );
            println!("  {} periods, {late} longer than 1.5x expected; motion reports {overruns} overruns", periods.len());
        }
    });
    let _ = std::fs::remove_file(&copy);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// What one measuring window gave.
pub struct Measured {
    /// Periods between `wheel_cmd` arrivals, deployment-time ms, sorted.
    pub periods_ms: Vec<f64>,
    /// Late or long ticks motion control counted.
    pub overruns: u64,
    /// CPU time of the process named in `cpu_of` per wall second of the window.
    pub cpu_share: Option<f64>,
}

/// User plus system CPU seconds of process `pid` so far (`/proc/<pid>/stat`).
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are the 14th and 15th.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (hz > 0.0).then(|| ticks / hz)
}

#[allow(
    clippy::too_many_arguments,
    reason = "the window's settings, each named"
)]
/// Starts the deployment of `manifest` (prefix `prefix`, files in `dir`), measures the motion
/// loop's period for `seconds` of wall time as another process sees it, and stops it.
pub fn measure(
    manifest: &std::path::Path,
    dir: &std::path::Path,
    prefix: &str,
    seconds: f64,
    scale: f64,
    rate_hz: f64,
    motion: &str,
    cpu_of: Option<&str>,
) -> anyhow::Result<Measured> {
    let running = start(manifest, dir, prefix);
    let running = running?;
    let node = Node::create(
        &format!("bench-motion-{}", std::process::id()),
        &running.iox,
        Clock::start(1.0)?,
    )?;
    let sub = node.subscriber(WHEEL_CMD)?;
    let health = node.subscriber(HEALTH)?;
    let up = crate::child::wait_all_running(&node, None, Duration::from_secs(30))?;
    if up.is_none() {
        bail!(
            "the deployment did not come up; its log:\n{}",
            running.log_text()
        );
    }
    let cpu_pid = match cpu_of {
        Some(name) => {
            let h = node.subscriber(HEALTH)?;
            wait_until(Duration::from_secs(2), || {
                let report = h.take_latest().ok().flatten()?;
                let ps = report.processes.as_slice().ok()?;
                ps.iter()
                    .find(|p| p.process.as_str() == Ok(name))
                    .map(|p| p.pid)
            })
        }
        None => None,
    };
    let cpu_before = cpu_pid.and_then(cpu_seconds);
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _guard = waitset
        .attach_notification(sub.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _ = sub.take_latest()?;
    let mut arrivals = Vec::with_capacity((seconds * rate_hz * 2.0 / scale.min(1.0)) as usize);
    let watch = Stopwatch::start();
    let window = Duration::from_secs_f64(seconds);
    while watch.elapsed() < window && !signals::termination_requested() {
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_millis(100),
            )
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        sub.drain_notifications();
        let now = monotonic_ns();
        sub.for_each(|_| arrivals.push(now))?;
    }
    let cpu_s = cpu_pid
        .and_then(cpu_seconds)
        .zip(cpu_before)
        .map(|(after, before)| after - before);
    let wall_s = watch.elapsed().as_secs_f64();
    let report = wait_until(Duration::from_secs(2), || {
        health.take_latest().ok().flatten()
    });
    let overruns = report
        .and_then(|h| {
            h.processes.as_slice().ok().and_then(|ps| {
                ps.iter()
                    .find(|p| p.process.as_str() == Ok(motion))
                    .map(|p| p.n_overruns)
            })
        })
        .unwrap_or(0);
    drop(_guard);
    drop(waitset);
    drop(sub);
    drop(health);
    drop(node);
    running.stop()?;
    if arrivals.len() < 10 {
        bail!("only {} wheel commands arrived", arrivals.len());
    }
    Ok(Measured {
        periods_ms: sorted_periods_ms(&arrivals, scale),
        overruns,
        cpu_share: cpu_s.map(|c| c / wall_s),
    })
}

/// The gaps between successive arrival times (monotonic ns), in deployment ms at time scale
/// `scale`, sorted ascending for `percentile`.
pub fn sorted_periods_ms(arrivals: &[u64], scale: f64) -> Vec<f64> {
    let mut periods: Vec<f64> = arrivals
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 * 1e-6 * scale)
        .collect();
    periods.sort_by(|a, b| a.total_cmp(b));
    periods
}
