//! `strata bench updown`: start a deployment until every process is ready, stop it, N times,
//! on one iceoryx2 prefix. Prints the time to ready, the time to stop and the whole cycle
//! (p50 / p99 / max), and what was left behind: processes still alive after their supervisor
//! ended, shared-memory files and root folders. Leaks are counted before anything cleans them.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::bail;
use serde::Serialize;
use strata_runtime::clock::Stopwatch;
use strata_runtime::{signals, Clock, Node};

use crate::child::{start, wait_all_running};
use strata_core::stats::percentile;

/// Options of `strata bench updown`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The deployment to start and stop.
    #[arg(long, default_value = "deploy/robot.toml")]
    pub manifest: PathBuf,
    /// Start-stop cycles.
    #[arg(long, default_value_t = 20)]
    pub cycles: usize,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Times over the cycles, milliseconds (wall time).
#[derive(Debug, Clone, Serialize)]
pub struct Times {
    /// Median.
    pub p50_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Longest.
    pub max_ms: f64,
}

fn times(mut v: Vec<f64>) -> Times {
    v.sort_by(f64::total_cmp);
    Times {
        p50_ms: percentile(&v, 50.0),
        p99_ms: percentile(&v, 99.0),
        max_ms: v.last().copied().unwrap_or(0.0),
    }
}

/// The run's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The manifest.
    pub manifest: String,
    /// Cycles run.
    pub cycles: usize,
    /// Processes per deployment.
    pub processes: usize,
    /// From `strata up` to every process running.
    pub ready: Times,
    /// From SIGINT to `strata up` exiting.
    pub stop: Times,
    /// Both.
    pub cycle: Times,
    /// Cycles whose `strata up` did not exit with status 0 within 20 s of SIGINT.
    pub unclean_stops: usize,
    /// Processes of the deployment still alive after it stopped, summed over the cycles.
    pub leaked_processes: usize,
    /// Shared-memory files left in `/dev/shm`, summed over the cycles.
    pub leaked_shm_files: usize,
    /// iceoryx2 root folders left, summed over the cycles.
    pub leaked_root_dirs: usize,
}

/// Runs `strata bench updown`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if options.cycles == 0 || options.cycles > 100_000 {
        bail!("--cycles must be between 1 and 100000");
    }
    signals::install()?;
    let manifest = strata_runtime::Manifest::load(&options.manifest)?;
    crate::services::check_manifest(&manifest)?;
    let pid = std::process::id();
    let prefix = format!("benchud{pid}_");
    let dir = std::env::temp_dir().join(format!("strata-bench-updown-{pid}"));
    std::fs::create_dir_all(&dir)?;
    let bar = crate::progress::bar(
        options.cycles as u64,
        "updown {pos}/{len} cycles [{bar:30}] {elapsed}",
        options.json,
    );
    let (mut ready, mut stop, mut cycle) = (Vec::new(), Vec::new(), Vec::new());
    let mut report = Report {
        manifest: options.manifest.display().to_string(),
        cycles: 0,
        processes: manifest.processes.len(),
        ready: times(Vec::new()),
        stop: times(Vec::new()),
        cycle: times(Vec::new()),
        unclean_stops: 0,
        leaked_processes: 0,
        leaked_shm_files: 0,
        leaked_root_dirs: 0,
    };
    let result = (|| -> anyhow::Result<()> {
        for _ in 0..options.cycles {
            if signals::termination_requested() {
                bail!("interrupted");
            }
            let watch = Stopwatch::start();
            let running = start(&options.manifest, &dir, &prefix)?;
            let node = Node::create(
                &format!("bench-updown-{pid}"),
                &running.iox,
                Clock::start(1.0)?,
            )?;
            let pids = wait_all_running(
                &node,
                Some(manifest.processes.len()),
                Duration::from_secs(60),
            )?;
            let Some(pids) = pids else {
                bail!(
                    "the deployment did not come up; its log:\n{}",
                    running.log_text()
                );
            };
            let up = watch.elapsed();
            // Our node goes first, or the supervisor leaves the shared memory to it.
            drop(node);
            let left = running.stop_and_inspect()?;
            let total = watch.elapsed();
            ready.push(up.as_secs_f64() * 1e3);
            stop.push((total - up).as_secs_f64() * 1e3);
            cycle.push(total.as_secs_f64() * 1e3);
            report.cycles += 1;
            report.unclean_stops += usize::from(!left.exited_cleanly);
            report.leaked_processes += pids.iter().filter(|&&p| alive(p)).count();
            report.leaked_shm_files += left.shm_files;
            report.leaked_root_dirs += usize::from(left.root_dir);
            bar.inc(1);
        }
        Ok(())
    })();
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    report.ready = times(ready);
    report.stop = times(stop);
    report.cycle = times(cycle);
    if options.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let line = |name: &str, t: &Times| {
            println!(
                "  {name:<6} p50 {:>8.1} ms   p99 {:>8.1} ms   max {:>8.1} ms",
                t.p50_ms, t.p99_ms, t.max_ms
            );
        };
        println!(
            "{} start-stop cycles of {} ({} processes), wall time:",
            report.cycles, report.manifest, report.processes
        );
        line("ready", &report.ready);
        line("stop", &report.stop);
        line("cycle", &report.cycle);
        println!(
            "  left behind: {} processes, {} shared-memory files, {} root folders; {} unclean stops",
            report.leaked_processes,
            report.leaked_shm_files,
            report.leaked_root_dirs,
            report.unclean_stops
        );
    }
    Ok(())
}

/// Whether `pid` is a live process (not a zombie waiting to be reaped).
fn alive(pid: u32) -> bool {
    if pid == 0 {
        return false;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}
