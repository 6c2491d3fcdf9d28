//! `strata bench localization`: whole missions with the localizer in the loop, on paired seeds,
//! against the same seeds on the simulator's oracle pose; and the filter's CPU per update at a
//! fixed particle count, on a recording of the first mission.
//!
//! Every error is the mission summary's `pose_error`: the pose navigation drove on against the
//! ground truth interpolated to each estimate's stamp (never the filter's own state).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context as _};
use serde::Serialize;
use strata_runtime::clock::{wait_until, Stopwatch};
use strata_supervisor::record::MissionSummary;

use crate::temp::TempDir;

/// Options of `strata bench localization`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The deployments (repeatable; default: the robot, office and arena examples).
    #[arg(long)]
    pub manifest: Vec<PathBuf>,
    /// Seeds per deployment: the simulator's and the filter's seed are 1, 2, … this.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Deployment seconds per wall second.
    #[arg(long, default_value_t = 2.0)]
    pub time_scale: f64,
    /// The localization methods (repeatable: `--method mcl --method ekf_lines`).
    #[arg(long, value_enum, default_values_t = [crate::localize::MethodArg::Mcl])]
    pub method: Vec<crate::localize::MethodArg>,
    /// Skip the oracle runs.
    #[arg(long)]
    pub no_oracle: bool,
    /// Particle counts for the CPU figures (fixed, KLD-sampling off), on a recording of the
    /// first deployment's first run; none: no CPU figures.
    #[arg(long, value_delimiter = ',', default_value = "500,2000")]
    pub particles: Vec<usize>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One mission.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// The deployment's name (its manifest's file stem).
    pub world: String,
    /// The pose navigation drove on: the localizer's method (`mcl`, `ekf_lines`) or `oracle`.
    pub pose: &'static str,
    /// The seed.
    pub seed: u64,
    /// Every goal succeeded with no collision while moving.
    pub success: bool,
    /// Collisions with the robot moving.
    pub collisions: u32,
    /// Position error RMSE, metres.
    pub position_rmse_m: Option<f64>,
    /// Its 99th percentile, metres.
    pub position_p99_m: Option<f64>,
    /// Its largest, metres.
    pub position_max_m: Option<f64>,
    /// Heading error RMSE, degrees.
    pub heading_rmse_deg: Option<f64>,
    /// Its largest, degrees.
    pub heading_max_deg: Option<f64>,
}

/// CPU per filter update (at a fixed particle count, for MCL).
#[derive(Debug, Clone, Serialize)]
pub struct Cpu {
    /// The method.
    pub method: &'static str,
    /// Particles (0 for the EKF).
    pub particles: usize,
    /// Updates timed.
    pub updates: usize,
    /// Median, microseconds.
    pub p50_us: f64,
    /// 99th percentile, microseconds.
    pub p99_us: f64,
}

/// The bench's report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Every mission.
    pub runs: Vec<Run>,
    /// The CPU figures.
    pub cpu: Vec<Cpu>,
}

/// Runs `strata bench localization`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if options.seeds == 0 || options.seeds > 1000 {
        bail!("--seeds must be between 1 and 1000");
    }
    if !(options.time_scale.is_finite() && options.time_scale > 0.0 && options.time_scale <= 10.0) {
        bail!("--time-scale must be in (0, 10]");
    }
    if let Some(n) = options.particles.iter().find(|n| **n == 0 || **n > 100_000) {
        bail!("--particles {n}: each count must be between 1 and 100000");
    }
    let manifests = if options.manifest.is_empty() {
        ["robot", "office", "arena"]
            .iter()
            .map(|n| PathBuf::from(format!("deploy/{n}.toml")))
            .collect()
    } else {
        options.manifest.clone()
    };
    let temp = TempDir::new("bench-localization")?;
    let mut runs = Vec::new();
    let mut recording = None;
    let mut poses: Vec<&'static str> = Vec::new();
    for m in &options.method {
        let name = m.name();
        if !poses.contains(&name) {
            poses.push(name);
        }
    }
    if !options.no_oracle {
        poses.push("oracle");
    }
    let total = manifests.len() as u64 * options.seeds * poses.len() as u64;
    let bar = crate::progress::bar(total, "missions {pos}/{len} [{bar:30}] {msg}", options.json);
    for (m, manifest) in manifests.iter().enumerate() {
        let base = std::fs::read_to_string(manifest)
            .with_context(|| format!("cannot read {}", manifest.display()))?;
        strata_runtime::Manifest::from_str(manifest, &base)?;
        let world = manifest
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for seed in 1..=options.seeds {
            for &pose in &poses {
                let record = (m == 0 && seed == 1 && pose != "oracle" && recording.is_none())
                    .then(|| temp.path().join("first.mcap"));
                let summary = mission(
                    manifest,
                    &base,
                    temp.path(),
                    seed,
                    pose,
                    options.time_scale,
                    record.as_deref(),
                )?;
                if record.is_some() {
                    recording = record;
                }
                let e = summary.as_ref().and_then(|s| s.pose_error);
                let run = Run {
                    world: world.clone(),
                    pose,
                    seed,
                    success: summary.as_ref().is_some_and(MissionSummary::success),
                    collisions: summary.as_ref().map_or(0, |s| s.collisions),
                    position_rmse_m: e.as_ref().map(|e| e.position_rmse_m),
                    position_p99_m: e.as_ref().map(|e| e.position_p99_m),
                    position_max_m: e.as_ref().map(|e| e.position_max_m),
                    heading_rmse_deg: e.as_ref().map(|e| e.heading_rmse_deg),
                    heading_max_deg: e.as_ref().map(|e| e.heading_max_deg),
                };
                bar.set_message(format!(
                    "{world} {pose} seed {seed}: {}",
                    if run.success { "ok" } else { "FAILED" }
                ));
                bar.inc(1);
                runs.push(run);
            }
        }
    }
    bar.finish_and_clear();
    let mut cpu = Vec::new();
    if let Some(file) = recording {
        let (config, map) = localization_config(&manifests[0])?;
        for &pose in poses.iter().filter(|p| **p != "oracle") {
            let counts: &[usize] = if pose == "mcl" {
                &options.particles
            } else {
                &[0]
            };
            cpu.extend(cpu_per_update(&file, &map, &config, pose, counts)?);
        }
    }
    let report = Report { runs, cpu };
    if options.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// The manifest `base` with seed `seed`, pose source `pose`, a prefix of its own, no bridge,
/// and (with `record`) a recorder of odom, scan and ground truth; written beside the base so
/// that its relative paths hold, run, and removed.
fn mission(
    manifest: &Path,
    base: &str,
    dir: &Path,
    seed: u64,
    pose: &str,
    time_scale: f64,
    record: Option<&Path>,
) -> anyhow::Result<Option<MissionSummary>> {
    let prefix = format!(
        "sbloc{}_{seed}{}_",
        std::process::id() % 100_000,
        &pose[..1]
    );
    let text = derived(base, seed, pose, &prefix, time_scale, record)?;
    let stem = manifest
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let derived = manifest.with_file_name(format!(
        ".bench-localization-{}-{stem}-{seed}-{pose}.toml",
        std::process::id()
    ));
    std::fs::write(&derived, text)
        .with_context(|| format!("cannot write {}", derived.display()))?;
    let tag = format!("{stem}-{seed}-{pose}");
    let result = (|| {
        let out = std::fs::File::create(dir.join(format!("summary-{tag}.json")))?;
        let log = std::fs::File::create(dir.join(format!("up-{tag}.log")))?;
        let mut child = Command::new(std::env::current_exe()?)
            .arg("up")
            .arg(&derived)
            .args(["--exit-when-done", "--json"])
            .args(["--zenoh-listen", "tcp/127.0.0.1:0"])
            .env("XDG_STATE_HOME", dir.join(format!("state-{tag}")))
            .env_remove("NOTIFY_SOCKET")
            .env_remove(strata_runtime::fault::ENV_CHAOS)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(log)
            .spawn()
            .context("cannot start strata up")?;
        // The goals' own timeouts end a stuck mission; this only guards against a hang.
        let limit = Duration::from_secs_f64(600.0 / time_scale + 60.0);
        if wait_until(limit, || child.try_wait().ok().flatten()).is_none() {
            crate::signal_pid(child.id(), libc::SIGINT);
            if wait_until(Duration::from_secs(20), || child.try_wait().ok().flatten()).is_none() {
                let _ = child.kill();
                let _ = child.wait();
                if let Ok(iox) = strata_runtime::iox::IoxConfig::for_prefix(&prefix) {
                    crate::child::clean_up(&iox);
                }
            }
        }
        let text =
            std::fs::read_to_string(dir.join(format!("summary-{tag}.json"))).unwrap_or_default();
        anyhow::Ok(serde_json::from_str::<MissionSummary>(text.trim()).ok())
    })();
    let _ = std::fs::remove_file(&derived);
    result
}

/// The manifest text `base` with seed `seed` for the simulator and the filter, pose source
/// `pose` (a method: the localizer with it; `oracle`: no localizer, the simulator's pose),
/// iceoryx2 prefix `prefix`, no bridge,
/// and (with `record`) a recorder of odom, scan and ground truth into that file.
fn derived(
    base: &str,
    seed: u64,
    pose: &str,
    prefix: &str,
    time_scale: f64,
    record: Option<&Path>,
) -> anyhow::Result<String> {
    let mut doc: toml::Table = base.parse().context("base manifest")?;
    let deployment = doc
        .entry("deployment")
        .or_insert_with(|| toml::Value::Table(Default::default()))
        .as_table_mut()
        .context("[deployment] is not a table")?;
    deployment.insert("iceoryx2_prefix".into(), prefix.into());
    deployment.insert("time_scale".into(), time_scale.into());
    deployment.remove("state_dir");
    if let Some(file) = record {
        let mut table = toml::Table::new();
        table.insert("output".into(), file.display().to_string().into());
        table.insert(
            "topics".into(),
            toml::Value::Array(vec!["odom".into(), "scan".into(), "ground_truth".into()]),
        );
        doc.insert("record".into(), toml::Value::Table(table));
    }
    let processes = doc
        .get_mut("process")
        .and_then(toml::Value::as_array_mut)
        .context("the manifest has no [[process]]")?;
    let service = |p: &toml::Value| {
        p.get("service")
            .and_then(toml::Value::as_str)
            .unwrap_or_default()
            .to_string()
    };
    processes.retain(|p| service(p) != "bridge");
    if pose == "oracle" {
        processes.retain(|p| service(p) != "localization");
    }
    for p in processes.iter_mut() {
        let kind = service(p);
        let Some(config) = p.get_mut("config").and_then(toml::Value::as_table_mut) else {
            continue;
        };
        match kind.as_str() {
            "sim" => {
                config.insert("seed".into(), (seed as i64).into());
                if pose == "oracle" {
                    config.insert("pose_source".into(), "oracle".into());
                }
            }
            "localization" => {
                config.insert("seed".into(), (seed as i64).into());
                config.insert("method".into(), pose.into());
            }
            _ => {}
        }
    }
    let for_groups = doc
        .get_mut("supervisor")
        .and_then(|s| s.get_mut("group"))
        .and_then(toml::Value::as_array_mut);
    if let (Some(groups), true) = (for_groups, pose == "oracle") {
        for g in groups {
            if let Some(list) = g.get_mut("processes").and_then(toml::Value::as_array_mut) {
                list.retain(|n| n.as_str() != Some("localization"));
            }
        }
    }
    Ok(toml::to_string(&doc)?)
}

/// The localization process's configuration in `manifest`, and its map's path.
fn localization_config(
    manifest: &Path,
) -> anyhow::Result<(strata_localization::service::Config, PathBuf)> {
    let m = strata_runtime::Manifest::load(manifest)?;
    let spec = m
        .processes
        .iter()
        .find(|p| p.service == "localization")
        .with_context(|| format!("{} has no localization process", manifest.display()))?;
    let config = strata_localization::service::check_config(spec)?;
    let map = spec.resolve(&config.map);
    Ok((config, map))
}

/// The filter's CPU per scan update on the recording `file` with `method`, at each fixed
/// particle count (MCL; the EKF's count is 0).
fn cpu_per_update(
    file: &Path,
    map_path: &Path,
    config: &strata_localization::service::Config,
    method: &'static str,
    counts: &[usize],
) -> anyhow::Result<Vec<Cpu>> {
    let log = crate::localize::read_recording(file, false)?;
    let world = strata_core::world::load(map_path)?;
    let grid = world
        .rasterize(config.resolution_m)
        .map_err(anyhow::Error::msg)?
        .context("the localizer's map is open space")?;
    let edges = crate::services::polygon_edges(&world);
    let mut out = Vec::new();
    for &n in counts {
        let mut c = config.clone();
        if method == "ekf_lines" {
            c.method = strata_localization::service::Method::EkfLines;
        } else {
            c.method = strata_localization::service::Method::Mcl;
            c.mcl.fixed_particles = Some(n);
            c.mcl.min_particles = c.mcl.min_particles.min(n);
            c.mcl.max_particles = c.mcl.max_particles.max(n);
        }
        let mut localizer =
            strata_localization::service::localizer(&c, &grid, None, edges.as_deref())
                .map_err(anyhow::Error::msg)?;
        let mut times = Vec::new();
        let mut feed = strata_localization::offline::OdometryFeed::new(&log);
        for scan in &log.scans {
            feed.until(&mut localizer, scan.stamp_ns);
            let watch = Stopwatch::start();
            let outcome = localizer.scan(scan.stamp_ns, &scan.view());
            let us = watch.elapsed().as_secs_f64() * 1e6;
            if matches!(
                outcome,
                strata_localization::localizer::ScanOutcome::Updated { .. }
            ) {
                times.push(us);
            }
        }
        times.sort_by(f64::total_cmp);
        let at = |q: f64| {
            if times.is_empty() {
                f64::NAN
            } else {
                times[((times.len() - 1) as f64 * q).round() as usize]
            }
        };
        out.push(Cpu {
            method,
            particles: n,
            updates: times.len(),
            p50_us: at(0.5),
            p99_us: at(0.99),
        });
    }
    Ok(out)
}

fn print_report(r: &Report) {
    println!(
        "{:<10} {:<9} {:>7} {:>10} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "world",
        "pose",
        "success",
        "collisions",
        "rmse m",
        "p99 m",
        "max m",
        "hdg rms°",
        "hdg max°"
    );
    let mut keys: Vec<(String, &str)> = Vec::new();
    for x in &r.runs {
        if !keys.iter().any(|(w, p)| *w == x.world && *p == x.pose) {
            keys.push((x.world.clone(), x.pose));
        }
    }
    for (world, pose) in keys {
        let runs: Vec<&Run> = r
            .runs
            .iter()
            .filter(|x| x.world == world && x.pose == pose)
            .collect();
        let worst = |f: fn(&Run) -> Option<f64>| {
            runs.iter()
                .filter_map(|x| f(x))
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
                .map_or("–".to_string(), |v| format!("{v:.3}"))
        };
        println!(
            "{:<10} {:<9} {:>7} {:>10} {:>9} {:>9} {:>9} {:>10} {:>10}",
            world,
            pose,
            format!(
                "{}/{}",
                runs.iter().filter(|x| x.success).count(),
                runs.len()
            ),
            runs.iter().map(|x| x.collisions).sum::<u32>(),
            worst(|x| x.position_rmse_m),
            worst(|x| x.position_p99_m),
            worst(|x| x.position_max_m),
            worst(|x| x.heading_rmse_deg),
            worst(|x| x.heading_max_deg),
        );
    }
    println!("(errors: the worst run's; against the ground truth at each estimate's stamp)");
    for c in &r.cpu {
        let what = if c.method == "mcl" {
            format!("mcl update, {} particles (fixed)", c.particles)
        } else {
            format!("{} update", c.method)
        };
        println!(
            "{what}: p50 {:.0} µs, p99 {:.0} µs over {} updates",
            c.p50_us, c.p99_us, c.updates
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[deployment]
name = "t"
iceoryx2_prefix = "t_"
state_dir = "/somewhere"

[[supervisor.group]]
name = "base"
strategy = "rest_for_one"
processes = ["sim", "localization"]

[[process]]
name = "sim"
service = "sim"
[process.config]
seed = 9
pose_source = "none"

[[process]]
name = "localization"
service = "localization"
[process.config]
map = "w.toml"

[[process]]
name = "bridge"
service = "bridge"
"#;

    fn processes(doc: &toml::Table) -> Vec<toml::Value> {
        doc["process"].as_array().unwrap().clone()
    }

    #[test]
    fn a_localizer_run_keeps_the_localizer_and_seeds_both_filters() {
        let file = Path::new("/tmp/first.mcap");
        let doc: toml::Table = derived(BASE, 3, "ekf_lines", "p_", 2.0, Some(file))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(doc["deployment"]["iceoryx2_prefix"].as_str(), Some("p_"));
        assert!(doc["deployment"].get("state_dir").is_none());
        let ps = processes(&doc);
        assert_eq!(ps.len(), 2, "no bridge: {ps:?}");
        assert_eq!(ps[0]["config"]["seed"].as_integer(), Some(3));
        assert_eq!(ps[1]["config"]["seed"].as_integer(), Some(3));
        assert_eq!(ps[1]["config"]["method"].as_str(), Some("ekf_lines"));
        assert_eq!(doc["record"]["output"].as_str(), Some("/tmp/first.mcap"));
    }

    #[test]
    fn an_oracle_run_drops_the_localizer_everywhere_and_asks_the_simulator_for_its_pose() {
        let doc: toml::Table = derived(BASE, 1, "oracle", "p_", 2.0, None)
            .unwrap()
            .parse()
            .unwrap();
        let ps = processes(&doc);
        assert_eq!(ps.len(), 1);
        assert_eq!(ps[0]["config"]["pose_source"].as_str(), Some("oracle"));
        let group = &doc["supervisor"]["group"][0]["processes"];
        assert_eq!(group.as_array().unwrap().len(), 1, "{group}");
        assert!(doc.get("record").is_none());
    }
}
