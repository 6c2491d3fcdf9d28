//! `strata bench hopper`: the hopper's 1 kHz loop across processes, against the same plant and
//! controller called in one process.
//!
//! Three runs of the manifest's profile: in-process (the plant samples, the controller answers
//! and the plant applies the command at once, every millisecond of simulated time: no latency,
//! no missed deadline), then the deployment with the normal scheduler, then with real-time
//! scheduling (`SCHED_FIFO` 80, both loops pinned to one CPU, memory locked, where the machine
//! allows it). Prints, for each: the loop latency (sensor stamp to command applied in the
//! plant, p50 / p99 / max), the missed 1 ms deadlines, and the apex error on the steady hops.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use strata_hopper::controller::HopperController;
use strata_hopper::estimator::Sample;
use strata_interfaces::msg::{HopperCommand, HopperSensors, HopperState};
use strata_runtime::manifest::Manifest;
use strata_sim::hopper::{HopperEvent, HopperPlant, HopperSink};
use strata_supervisor::hopper::{step_errors_mm, Hop, HopperLog, HopperSummary};

/// Options of `strata bench hopper`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The hopper deployment.
    #[arg(long, default_value = "deploy/hopper.toml")]
    pub manifest: PathBuf,
    /// Leave out the run with real-time scheduling.
    #[arg(long)]
    pub no_realtime: bool,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The apex error on the steady hops (each step's from its third hop on), millimetres.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ApexError {
    /// Hops counted.
    pub n: usize,
    /// Root mean square.
    pub rms_mm: f64,
    /// Largest.
    pub max_mm: f64,
}

/// One run's figures.
#[derive(Debug, Clone, Serialize)]
pub struct RunFigures {
    /// in_process | processes | processes_realtime.
    pub run: &'static str,
    /// Loop latency, µs (none in-process).
    pub latency_p50_us: Option<f64>,
    /// 99th percentile.
    pub latency_p99_us: Option<f64>,
    /// Largest.
    pub latency_max_us: Option<f64>,
    /// Sensor sample period, 99th percentile, µs.
    pub sample_period_p99_us: Option<f64>,
    /// Longest.
    pub sample_period_max_us: Option<f64>,
    /// Commands applied.
    pub n_commands: u64,
    /// Samples sent before the previous one was answered.
    pub n_missed_deadlines: u64,
    /// Steady-hop apex error.
    pub apex_error: ApexError,
    /// Hops from each step's first until it stayed within 1 mm.
    pub settled_after_hops: Vec<Option<u32>>,
}

/// The steady-hop error of a hop list.
fn apex_error(hops: &[Hop]) -> ApexError {
    let errors: Vec<f64> = strata_supervisor::hopper::steps(hops)
        .iter()
        .flat_map(|s| step_errors_mm(hops, s).into_iter().skip(2))
        .collect();
    let n = errors.len();
    ApexError {
        n,
        rms_mm: (errors.iter().map(|e| e * e).sum::<f64>() / n.max(1) as f64).sqrt(),
        max_mm: errors.iter().fold(0.0, |a, e| a.max(e.abs())),
    }
}

/// The plant's output in the in-process run: the newest sample and apexes.
#[derive(Default)]
struct Capture {
    sensors: Option<HopperSensors>,
    state: Option<HopperState>,
}

impl HopperSink for Capture {
    fn sensors(&mut self, msg: HopperSensors) {
        self.sensors = Some(msg);
    }
    fn state(&mut self, msg: HopperState) {
        self.state = Some(msg);
    }
    fn event(&mut self, _: HopperEvent) {}
}

/// The manifest's plant and controller in one loop, a millisecond per cycle, commands applied
/// the instant they are computed; recorded as the supervisor records a deployment.
pub fn in_process(manifest: &Manifest) -> anyhow::Result<HopperSummary> {
    let find = |service: &str| {
        manifest
            .processes
            .iter()
            .find(|p| p.service == service)
            .with_context(|| format!("{} has no `{service}` process", manifest.path.display()))
    };
    let (sim, _) = strata_sim::check_config(find("sim")?)?;
    anyhow::ensure!(
        sim.plant == strata_sim::PlantKind::Hopper,
        "the sim process's plant is not the hopper"
    );
    let control = strata_hopper::check_config(find("hopper_control")?)?;
    let mut plant = HopperPlant::new(&sim.hopper, sim.seed, 0);
    let mut controller = HopperController::new(control.params, control.variant, control.profile);
    let period = plant.sample_period_ns();
    let mut out = Capture::default();
    let mut log = HopperLog::default();
    let mut t = 0u64;
    // Ten simulated minutes at most.
    while !controller.profile_done() && t < 600_000_000_000 {
        t += period;
        plant.advance_to(t, &mut out);
        plant.sample(&mut out);
        let (Some(s), Some(truth)) = (out.sensors.take(), out.state.take()) else {
            bail!("the plant published no sample");
        };
        log.on_state(&truth);
        let o = controller.step(Sample {
            t_s: s.header.stamp_ns as f64 * 1e-9,
            leg_m: s.leg_length_m,
            accel_mps2: s.accel_mps2,
            contact: s.contact.get().unwrap_or(false),
        });
        if o.plan.is_some() {
            log.set_flight_target(controller.flight_target_m());
        }
        if let Some(force) = o.force_n {
            let cmd = HopperCommand {
                leg_force_n: force,
                sensor_seq: s.header.seq,
                sensor_stamp_ns: s.header.stamp_ns,
                ..Default::default()
            };
            plant.command(&cmd, t, &mut out)?;
        }
    }
    Ok(log.summary())
}

/// The manifest with real-time settings for the plant and the controller.
fn realtime_manifest(manifest: &Path, dir: &Path) -> anyhow::Result<PathBuf> {
    let text = std::fs::read_to_string(manifest)
        .with_context(|| format!("cannot read {}", manifest.display()))?;
    let mut doc: toml::Table = toml::from_str(&text)?;
    let processes = doc
        .get_mut("process")
        .and_then(|p| p.as_array_mut())
        .context("no [[process]]")?;
    let realtime: toml::Table =
        toml::from_str("fifo_priority = 80\ncpu = 1\nlock_memory = true\n")?;
    for p in processes.iter_mut() {
        let service = p.get("service").and_then(|s| s.as_str()).unwrap_or("");
        if service == "sim" || service == "hopper_control" {
            if let Some(config) = p.get_mut("config").and_then(|c| c.as_table_mut()) {
                config.insert("realtime".into(), toml::Value::Table(realtime.clone()));
            }
        }
    }
    let out = dir.join("hopper-realtime.toml");
    std::fs::write(&out, toml::to_string(&doc)?)?;
    Ok(out)
}

/// One deployment run: `strata up <manifest> --exit-when-done --json`.
fn deployment(manifest: &Path, tag: &str) -> anyhow::Result<HopperSummary> {
    let prefix = format!("bh{}{tag}_", std::process::id());
    let out = Command::new(std::env::current_exe()?)
        .arg("up")
        .arg(manifest)
        .args(["--prefix", &prefix, "--exit-when-done", "--json"])
        .args(["--zenoh-listen", "tcp/127.0.0.1:0"])
        .env("STRATA_LOG", "warn")
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output()
        .context("cannot run strata up")?;
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("strata up printed no report (exit {})", out.status))?;
    let hopper = report
        .get("hopper")
        .context("the report has no hopper record")?;
    Ok(HopperSummary::deserialize(hopper)?)
}

fn figures(run: &'static str, s: &HopperSummary, latency: bool) -> RunFigures {
    let l = &s.loop_latency;
    RunFigures {
        run,
        latency_p50_us: latency.then_some(l.p50_us),
        latency_p99_us: latency.then_some(l.p99_us),
        latency_max_us: latency.then_some(l.max_us),
        sample_period_p99_us: latency.then_some(s.sample_period.p99_us),
        sample_period_max_us: latency.then_some(s.sample_period.max_us),
        n_commands: s.n_commands,
        n_missed_deadlines: s.n_missed_deadlines,
        apex_error: apex_error(&s.hops),
        settled_after_hops: s.steps.iter().map(|s| s.settled_after_hops).collect(),
    }
}

/// Runs `strata bench hopper`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let manifest = Manifest::load(&options.manifest)?;
    crate::services::check_manifest(&manifest)?;
    // In one process the command is applied at its sample's stamp: no latency to report.
    let mut runs = vec![figures("in_process", &in_process(&manifest)?, false)];
    runs.push(figures(
        "processes",
        &deployment(&options.manifest, "n")?,
        true,
    ));
    if !options.no_realtime {
        let dir = std::env::temp_dir().join(format!("strata-bench-hopper-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let rt = realtime_manifest(&options.manifest, &dir)?;
        let result = deployment(&rt, "r");
        let _ = std::fs::remove_dir_all(&dir);
        runs.push(figures("processes_realtime", &result?, true));
    }
    if options.json {
        println!("{}", serde_json::to_string(&runs)?);
        return Ok(());
    }
    println!(
        "{:<20} {:>9} {:>9} {:>9} {:>11} {:>11} {:>9} {:>7} {:>12} {:>12}  settled after",
        "run",
        "p50 µs",
        "p99 µs",
        "max µs",
        "period p99",
        "period max",
        "commands",
        "missed",
        "apex rms mm",
        "apex max mm"
    );
    let us = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    for r in &runs {
        println!(
            "{:<20} {:>9} {:>9} {:>9} {:>11} {:>11} {:>9} {:>7} {:>12.3} {:>12.3}  {:?}",
            r.run,
            us(r.latency_p50_us),
            us(r.latency_p99_us),
            us(r.latency_max_us),
            us(r.sample_period_p99_us),
            us(r.sample_period_max_us),
            r.n_commands,
            r.n_missed_deadlines,
            r.apex_error.rms_mm,
            r.apex_error.max_mm,
            r.settled_after_hops
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_process_the_noisy_hopper_settles_every_step_of_the_profile_within_a_millimetre() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/hopper.toml");
        let manifest = Manifest::load(Path::new(root)).unwrap();
        let summary = in_process(&manifest).unwrap();
        let steps = &summary.steps;
        assert_eq!(steps.len(), 3, "{steps:?}");
        for s in steps {
            assert!(s.settled_after_hops.is_some_and(|n| n <= 5), "{s:?}");
        }
        assert!(apex_error(&summary.hops).max_mm < 1.0);
        let n_commands = summary.n_commands;
        assert!(n_commands > 10_000);
    }
}
