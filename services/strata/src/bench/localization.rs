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
use strata_interfaces::msg::Pose2D;
use strata_runtime::clock::Stopwatch;
use strata_supervisor::record::MissionSummary;

use crate::mission_run::{self, Up};
use strata_runtime::temp::TempDir;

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
    /// Global localizations per deployment and method: the robot starts at this many seeded
    /// free places with no initial pose, and the time until its pose stays within 0.2 m of the
    /// truth is measured (0: none).
    #[arg(long, default_value_t = 0)]
    pub global_starts: u64,
    /// Chaos runs with kidnappings per deployment and method (`strata chaos --faults kidnap
    /// --rate 3 --no-baseline`, seeds 1, 2, …): the times to notice and to relocalize, pooled
    /// (0: none).
    #[arg(long, default_value_t = 0)]
    pub kidnap_seeds: u64,
    /// Also drive every seed with the simulator's UMBmark systematic errors (`deploy/umbmark.toml`'s
    /// wheel-diameter and wheelbase errors), uncalibrated and then calibrated by
    /// `strata calibrate umbmark --sim deploy/umbmark.toml` (MCL).
    #[arg(long)]
    pub umbmark: bool,
    /// Keep every mission's log and summary in this folder (`up-<world>-<seed>-<pose>.log`,
    /// `summary-….json`).
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One global localization.
#[derive(Debug, Clone, Serialize)]
pub struct Global {
    /// The deployment's name.
    pub world: String,
    /// The method.
    pub method: &'static str,
    /// The start's seed.
    pub start: u64,
    /// Where the robot started (x, y, θ).
    pub pose: (f64, f64, f64),
    /// Deployment seconds until the pose stayed within 0.2 m of the truth (none: it did not by
    /// the end of the run).
    pub converged_s: Option<f64>,
}

/// The kidnappings of the chaos runs of one deployment and method, pooled.
#[derive(Debug, Clone, Serialize)]
pub struct Kidnaps {
    /// The deployment's name.
    pub world: String,
    /// The method.
    pub method: &'static str,
    /// Chaos runs.
    pub runs: u64,
    /// Kidnappings injected.
    pub injected: usize,
    /// Each one's time to leave `localized`, ms of deployment time.
    pub detect_ms: Vec<f64>,
    /// Each resolved one's time to `localized` within 0.3 m of the truth, ms.
    pub relocalize_ms: Vec<f64>,
    /// Not resolved before the mission ended.
    pub unresolved: u64,
    /// Collisions with the robot moving, over the runs.
    pub collisions_moving: u64,
    /// Runs whose every invariant held.
    pub passed: u64,
}

/// The most particles held in each second, replaying the first recording through MCL with
/// KLD-sampling from a global start, its odometry jumped halfway (a kidnapping, as the filter
/// sees one).
#[derive(Debug, Clone, Serialize)]
pub struct ParticleSample {
    /// Seconds into the recording.
    pub t_s: f64,
    /// The most particles held in that second.
    pub particles: usize,
    /// The localizer's state at its end.
    pub state: &'static str,
    /// The estimate's error against the recording's truth, metres.
    pub error_m: Option<f64>,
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
    /// The global localizations.
    pub global: Vec<Global>,
    /// The kidnappings.
    pub kidnaps: Vec<Kidnaps>,
    /// The particle count over time.
    pub particles_over_time: Vec<ParticleSample>,
}

/// Runs `strata bench localization`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    check_options(options)?;
    let manifests = if options.manifest.is_empty() {
        ["robot", "office", "arena"]
            .iter()
            .map(|n| PathBuf::from(format!("deploy/{n}.toml")))
            .collect()
    } else {
        options.manifest.clone()
    };
    let temp = TempDir::new("bench-localization")?;
    let mut methods: Vec<&'static str> = Vec::new();
    for m in &options.method {
        if !methods.contains(&m.name()) {
            methods.push(m.name());
        }
    }
    let variants = variants(options, &methods, temp.path())?;
    let missions = manifests.len() as u64
        * (options.seeds * variants.len() as u64
            + options.global_starts * methods.len() as u64
            + options.kidnap_seeds * methods.len() as u64);
    let bar = crate::progress::bar(
        missions,
        "missions {pos}/{len} [{bar:30}] {msg}",
        options.json,
    );
    let mut runs = Vec::new();
    let mut global = Vec::new();
    let mut kidnaps = Vec::new();
    let mut recording = None;
    for (m, manifest) in manifests.iter().enumerate() {
        let base = std::fs::read_to_string(manifest)
            .with_context(|| format!("cannot read {}", manifest.display()))?;
        strata_runtime::Manifest::from_str(manifest, &base)?;
        let world = manifest
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for seed in 1..=options.seeds {
            for (label, variant) in &variants {
                let record = (m == 0 && seed == 1 && *label == methods[0])
                    .then(|| temp.path().join("first.mcap"));
                let job = Job {
                    manifest,
                    base: &base,
                    dir: temp.path(),
                    seed,
                    label,
                    time_scale: options.time_scale,
                    record: record.as_deref(),
                    keep: options.keep.as_deref(),
                };
                let summary = mission(&job, variant)?;
                if record.is_some() {
                    recording = record;
                }
                let run = Run::of(&world, label, seed, summary.as_ref());
                bar.set_message(format!(
                    "{world} {label} seed {seed}: {}",
                    if run.success { "ok" } else { "FAILED" }
                ));
                bar.inc(1);
                runs.push(run);
            }
        }
        let set = Set {
            manifest,
            base: &base,
            dir: temp.path(),
            world: &world,
            options,
            bar: &bar,
        };
        if options.global_starts > 0 {
            global.extend(set.global_starts(&methods)?);
        }
        if options.kidnap_seeds > 0 {
            for &method in &methods {
                kidnaps.push(set.kidnaps(method)?);
            }
        }
    }
    bar.finish_and_clear();
    let (cpu, particles_over_time) = match recording {
        Some(file) => on_recording(&file, &manifests[0], &methods, &options.particles)?,
        None => (Vec::new(), Vec::new()),
    };
    let report = Report {
        runs,
        cpu,
        global,
        kidnaps,
        particles_over_time,
    };
    if options.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// What each seed's missions drive on: a method's localizer, the simulator's oracle, and the
/// UMBmark variants (MCL on odometry with systematic errors, then calibrated).
fn variants(
    options: &Options,
    methods: &[&'static str],
    dir: &Path,
) -> anyhow::Result<Vec<(&'static str, Variant)>> {
    let mut variants: Vec<(&'static str, Variant)> = methods
        .iter()
        .map(|&m| (m, Variant::localizer(m)))
        .collect();
    if !options.no_oracle {
        variants.push(("oracle", Variant::oracle()));
    }
    if options.umbmark {
        let (errors, calibration) = umbmark_calibration(dir)?;
        variants.push(("mcl+umbmark", Variant::umbmark(errors.clone(), None)));
        variants.push((
            "mcl+umbmark-cal",
            Variant::umbmark(errors, Some(calibration)),
        ));
    }
    Ok(variants)
}

/// Each filter's CPU per update (MCL at each of `particles`) and MCL's particle count over
/// time, on the recording `file` of `manifest`'s first mission.
fn on_recording(
    file: &Path,
    manifest: &Path,
    methods: &[&'static str],
    particles: &[usize],
) -> anyhow::Result<(Vec<Cpu>, Vec<ParticleSample>)> {
    let (config, map) = localization_config(manifest)?;
    let replay = Replay::load(file, &map, &config)?;
    let mut cpu = Vec::new();
    for &method in methods {
        let counts: &[usize] = if method == "mcl" { particles } else { &[0] };
        cpu.extend(cpu_per_update(&replay, &config, method, counts)?);
    }
    Ok((cpu, particle_series(&replay, &config)?))
}

/// `--seeds`, `--time-scale`, `--particles`, `--global-starts` and `--kidnap-seeds` within
/// their bounds.
fn check_options(options: &Options) -> anyhow::Result<()> {
    if options.seeds == 0 || options.seeds > 1000 {
        bail!("--seeds must be between 1 and 1000");
    }
    if !(options.time_scale.is_finite() && options.time_scale > 0.0 && options.time_scale <= 10.0) {
        bail!("--time-scale must be in (0, 10]");
    }
    if let Some(n) = options.particles.iter().find(|n| **n == 0 || **n > 100_000) {
        bail!("--particles {n}: each count must be between 1 and 100000");
    }
    if options.global_starts > 1000 || options.kidnap_seeds > 1000 {
        bail!("--global-starts and --kidnap-seeds must be at most 1000");
    }
    Ok(())
}

impl Run {
    /// One paired mission's figures from its summary (`None`: it gave none).
    fn of(world: &str, pose: &'static str, seed: u64, summary: Option<&MissionSummary>) -> Self {
        let e = summary.and_then(|s| s.pose_error);
        Self {
            world: world.to_string(),
            pose,
            seed,
            success: summary.is_some_and(MissionSummary::success),
            collisions: summary.map_or(0, |s| s.collisions),
            position_rmse_m: e.as_ref().map(|e| e.position_rmse_m),
            position_p99_m: e.as_ref().map(|e| e.position_p99_m),
            position_max_m: e.as_ref().map(|e| e.position_max_m),
            heading_rmse_deg: e.as_ref().map(|e| e.heading_rmse_deg),
            heading_max_deg: e.as_ref().map(|e| e.heading_max_deg),
        }
    }
}

/// One world's sets beyond the paired missions: global localization and kidnappings.
struct Set<'a> {
    manifest: &'a Path,
    base: &'a str,
    dir: &'a Path,
    world: &'a str,
    options: &'a Options,
    bar: &'a indicatif::ProgressBar,
}

impl Set<'_> {
    /// Global localization from `--global-starts` seeded free poses, per method: the time to
    /// converge.
    fn global_starts(&self, methods: &[&'static str]) -> anyhow::Result<Vec<Global>> {
        let (options, bar, world) = (self.options, self.bar, self.world);
        let mut global = Vec::new();
        let starts = free_starts(self.manifest, options.global_starts)?;
        for &method in methods {
            for (i, start) in starts.iter().enumerate() {
                let seed = i as u64 + 1;
                let label = format!("{method}-global");
                let job = Job {
                    manifest: self.manifest,
                    base: self.base,
                    dir: self.dir,
                    seed,
                    label: &label,
                    time_scale: options.time_scale,
                    record: None,
                    keep: options.keep.as_deref(),
                };
                let summary = mission(&job, &Variant::global(method, *start))?;
                let converged_s = summary.and_then(|s| s.pose_error?.converged_s);
                bar.set_message(format!("{world} {label} start {seed}: {converged_s:?} s"));
                bar.inc(1);
                global.push(Global {
                    world: world.to_string(),
                    method,
                    start: seed,
                    pose: (start.x_m, start.y_m, start.theta_rad),
                    converged_s,
                });
            }
        }
        Ok(global)
    }

    /// `--kidnap-seeds` chaos runs with kidnappings for `method`: detection and
    /// relocalization times, collisions, and how many held every invariant.
    fn kidnaps(&self, method: &'static str) -> anyhow::Result<Kidnaps> {
        let mut k = Kidnaps {
            world: self.world.to_string(),
            method,
            runs: 0,
            injected: 0,
            detect_ms: Vec::new(),
            relocalize_ms: Vec::new(),
            unresolved: 0,
            collisions_moving: 0,
            passed: 0,
        };
        for seed in 1..=self.options.kidnap_seeds {
            let report = kidnap_run(
                self.manifest,
                self.base,
                self.dir,
                method,
                seed,
                self.options,
            )?;
            self.bar
                .set_message(format!("{} {method} kidnaps seed {seed}", self.world));
            self.bar.inc(1);
            let Some(r) = report.filter(|r| r.is_object()) else {
                continue;
            };
            let list = |key: &str| -> Vec<f64> {
                r[key]
                    .as_array()
                    .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
                    .unwrap_or_default()
            };
            k.runs += 1;
            k.injected += r["faults"].as_array().map_or(0, |f| {
                f.iter()
                    .filter(|i| i["skipped"].is_null() && i["kind"] == "kidnap")
                    .count()
            });
            k.detect_ms.extend(list("kidnap_detect_ms"));
            k.relocalize_ms.extend(list("kidnap_relocalize_ms"));
            k.unresolved += r["kidnaps_unresolved"].as_u64().unwrap_or(0);
            k.collisions_moving += r["collisions_moving"].as_u64().unwrap_or(0);
            k.passed += u64::from(r["passed"].as_bool().unwrap_or(false));
        }
        Ok(k)
    }
}

/// What one mission changes in its deployment beyond the seed.
#[derive(Debug, Clone, Default)]
struct Variant {
    /// The localizer's method; `None`: no localizer, the simulator's oracle pose.
    method: Option<&'static str>,
    /// Where the robot starts, with no initial pose given and one goal at the start: a global
    /// localization.
    global_start: Option<Pose2D>,
    /// The simulator's systematic odometry errors (its `errors` table).
    sim_errors: Option<toml::Value>,
    /// Motion control's calibration file.
    calibration: Option<PathBuf>,
}

impl Variant {
    fn localizer(method: &'static str) -> Self {
        Self {
            method: Some(method),
            ..Self::default()
        }
    }

    fn oracle() -> Self {
        Self::default()
    }

    fn global(method: &'static str, start: Pose2D) -> Self {
        Self {
            method: Some(method),
            global_start: Some(start),
            ..Self::default()
        }
    }

    fn umbmark(errors: toml::Value, calibration: Option<PathBuf>) -> Self {
        Self {
            method: Some("mcl"),
            sim_errors: Some(errors),
            calibration,
            ..Self::default()
        }
    }
}

/// One mission to run.
struct Job<'a> {
    manifest: &'a Path,
    base: &'a str,
    dir: &'a Path,
    seed: u64,
    label: &'a str,
    time_scale: f64,
    record: Option<&'a Path>,
    keep: Option<&'a Path>,
}

/// The job's manifest changed by `variant`, with a prefix of its own, no bridge, and (with
/// `record`) a recorder of odom, scan and ground truth; written beside the base so that its
/// relative paths hold, run, and removed.
fn mission(job: &Job<'_>, variant: &Variant) -> anyhow::Result<Option<MissionSummary>> {
    // A prefix of each mission's own, so that a deployment still shutting down cannot talk to
    // the next (suspected in the one failed EKF run in the office, 0.18 m RMSE: it ran right
    // after the MCL run of the same seed on the same prefix; six runs on prefixes of their own
    // did not fail).
    static MISSIONS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let seed = job.seed;
    let n = MISSIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let prefix = format!("sbloc{}_{n}_", std::process::id() % 100_000);
    let text = derived(
        job.base,
        job.manifest,
        seed,
        variant,
        &prefix,
        job.time_scale,
        job.record,
    )?;
    let stem = job
        .manifest
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tag = format!("{stem}-{seed}-{}", job.label);
    let path = mission_run::write_manifest(job.dir, &tag, &text)?;
    let dir = job.dir;
    // A global localization's run ends at its one goal; a robot that never localizes would
    // wait for it for ever: 60 s of deployment time.
    let limit_s = if variant.global_start.is_some() {
        60.0
    } else {
        600.0
    };
    let up = Up {
        manifest: &path,
        prefix: &prefix,
        dir,
        tag: &tag,
        limit: Duration::from_secs_f64(limit_s / job.time_scale + 30.0),
        plot: false,
    };
    let summary = up.run()?;
    if let Some(keep) = job.keep {
        std::fs::create_dir_all(keep)
            .with_context(|| format!("cannot create {}", keep.display()))?;
        for name in [format!("summary-{tag}.json"), format!("up-{tag}.log")] {
            std::fs::copy(dir.join(&name), keep.join(&name))
                .with_context(|| format!("cannot keep {name} in {}", keep.display()))?;
        }
    }
    Ok(summary)
}

/// The manifest text `base` (of `manifest`) with seed `seed` for the simulator and the filter,
/// changed by `variant` (no method: no localizer, the simulator's oracle pose), iceoryx2
/// prefix `prefix`, no bridge, and (with `record`) a recorder of odom, scan and ground truth
/// into that file.
fn derived(
    base: &str,
    manifest: &Path,
    seed: u64,
    variant: &Variant,
    prefix: &str,
    time_scale: f64,
    record: Option<&Path>,
) -> anyhow::Result<String> {
    let mut doc: toml::Table = base.parse().context("base manifest")?;
    mission_run::set_deployment(&mut doc, prefix, time_scale)?;
    mission_run::absolute_paths(&mut doc, &mission_run::base_dir(manifest)?);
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
    let oracle = variant.method.is_none();
    if oracle {
        processes.retain(|p| service(p) != "localization");
    }
    for p in processes.iter_mut() {
        let kind = service(p);
        if kind == "motion" {
            if let Some(file) = &variant.calibration {
                inline_config(p, manifest)?
                    .insert("calibration_file".into(), file.display().to_string().into());
            }
        }
        let Some(config) = p.get_mut("config").and_then(toml::Value::as_table_mut) else {
            continue;
        };
        match kind.as_str() {
            "sim" => {
                config.insert("seed".into(), (seed as i64).into());
                if oracle {
                    config.insert("pose_source".into(), "oracle".into());
                }
                if let Some(start) = variant.global_start {
                    config.insert("start_x_m".into(), start.x_m.into());
                    config.insert("start_y_m".into(), start.y_m.into());
                    config.insert("start_theta_rad".into(), start.theta_rad.into());
                }
                if let Some(errors) = &variant.sim_errors {
                    config.insert("errors".into(), errors.clone());
                }
            }
            "localization" => {
                config.insert("seed".into(), (seed as i64).into());
                if let Some(method) = variant.method {
                    config.insert("method".into(), method.into());
                }
                if variant.global_start.is_some() {
                    config.remove("initial_pose");
                }
            }
            "executive" => {
                if let Some(start) = variant.global_start {
                    let mut goal = toml::Table::new();
                    goal.insert("x_m".into(), start.x_m.into());
                    goal.insert("y_m".into(), start.y_m.into());
                    config.insert(
                        "goals".into(),
                        toml::Value::Array(vec![toml::Value::Table(goal)]),
                    );
                }
            }
            _ => {}
        }
    }
    let for_groups = doc
        .get_mut("supervisor")
        .and_then(|s| s.get_mut("group"))
        .and_then(toml::Value::as_array_mut);
    if let (Some(groups), true) = (for_groups, oracle) {
        for g in groups {
            if let Some(list) = g.get_mut("processes").and_then(toml::Value::as_array_mut) {
                list.retain(|n| n.as_str() != Some("localization"));
            }
        }
    }
    Ok(toml::to_string(&doc)?)
}

/// A process's `config` table, inlined from its `config_file` (relative to `manifest`) if it
/// has one.
fn inline_config<'a>(
    p: &'a mut toml::Value,
    manifest: &Path,
) -> anyhow::Result<&'a mut toml::Table> {
    let table = p.as_table_mut().context("a [[process]] is not a table")?;
    if let Some(file) = table.remove("config_file") {
        let file = file.as_str().context("config_file is not a string")?;
        let path = manifest.parent().unwrap_or(Path::new(".")).join(file);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let config: toml::Table = text
            .parse()
            .with_context(|| format!("{} is not TOML", path.display()))?;
        table.insert("config".into(), toml::Value::Table(config));
    }
    table
        .entry("config")
        .or_insert_with(|| toml::Value::Table(Default::default()))
        .as_table_mut()
        .context("config is not a table")
}

/// `n` seeded start poses in the free space of `manifest`'s localization map, at least 0.5 m
/// from anything static.
fn free_starts(manifest: &Path, n: u64) -> anyhow::Result<Vec<Pose2D>> {
    use rand::SeedableRng;
    let (config, map) = localization_config(manifest)?;
    let world = strata_core::world::load(&map)?;
    let grid = world
        .rasterize(config.resolution_m)
        .map_err(anyhow::Error::msg)?
        .context("the localizer's map is open space")?;
    let field = strata_localization::field::LikelihoodField::new(&grid, 2.0)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261222);
    let mut out = Vec::new();
    for _ in 0..n {
        let pose = (0..100_000)
            .map(|_| strata_localization::mcl::random_free_pose(&field, &mut rng))
            .find(|p| field.distance(p.x_m, p.y_m) >= 0.5)
            .with_context(|| format!("{}: no place 0.5 m from everything", map.display()))?;
        out.push(pose);
    }
    Ok(out)
}

/// One chaos run with kidnappings on `manifest` (its localizer set to `method`): the report
/// as JSON (`None` when chaos printed none).
fn kidnap_run(
    manifest: &Path,
    base: &str,
    dir: &Path,
    method: &'static str,
    seed: u64,
    options: &Options,
) -> anyhow::Result<Option<serde_json::Value>> {
    let mut doc: toml::Table = base.parse().context("base manifest")?;
    if let Some(processes) = doc.get_mut("process").and_then(toml::Value::as_array_mut) {
        for p in processes.iter_mut() {
            if p.get("service").and_then(toml::Value::as_str) == Some("localization") {
                if let Some(c) = p.get_mut("config").and_then(toml::Value::as_table_mut) {
                    c.insert("method".into(), method.into());
                }
            }
        }
    }
    let stem = manifest
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tag = format!("{stem}-kidnap-{method}-{seed}");
    mission_run::absolute_paths(&mut doc, &mission_run::base_dir(manifest)?);
    let derived = mission_run::write_manifest(dir, &tag, &toml::to_string(&doc)?)?;
    let result = (|| {
        let out = Command::new(std::env::current_exe()?)
            .arg("chaos")
            .arg(&derived)
            .args(["--seed", &seed.to_string()])
            .args([
                "--faults",
                "kidnap",
                "--rate",
                "3",
                "--no-baseline",
                "--json",
            ])
            .args(["--time-scale", &options.time_scale.to_string()])
            .env("XDG_STATE_HOME", dir.join(format!("state-{tag}")))
            .env_remove("NOTIFY_SOCKET")
            .stdin(Stdio::null())
            .stderr(std::fs::File::create(dir.join(format!("chaos-{tag}.log")))?)
            .output()
            .context("cannot start strata chaos")?;
        // The report is one (pretty-printed) JSON document.
        let text = String::from_utf8_lossy(&out.stdout);
        anyhow::Ok(serde_json::from_str::<serde_json::Value>(text.trim()).ok())
    })();
    result
}

/// The simulator's UMBmark errors (`deploy/umbmark.toml`'s sim `errors` table) and a
/// calibration file for them written by `strata calibrate umbmark --sim deploy/umbmark.toml`.
fn umbmark_calibration(dir: &Path) -> anyhow::Result<(toml::Value, PathBuf)> {
    let manifest = Path::new("deploy/umbmark.toml");
    let text = std::fs::read_to_string(manifest)
        .with_context(|| format!("cannot read {}", manifest.display()))?;
    let doc: toml::Table = text.parse().context("deploy/umbmark.toml")?;
    let errors = doc
        .get("process")
        .and_then(toml::Value::as_array)
        .and_then(|ps| {
            ps.iter()
                .find(|p| p.get("service").and_then(toml::Value::as_str) == Some("sim"))
        })
        .and_then(|p| p.get("config")?.get("errors").cloned())
        .context("deploy/umbmark.toml's sim has no errors table")?;
    let output = dir.join("calibration.toml");
    let status = Command::new(std::env::current_exe()?)
        .args(["calibrate", "umbmark", "--sim"])
        .arg(manifest)
        .arg("--output")
        .arg(&output)
        .env("XDG_STATE_HOME", dir.join("state-umbmark"))
        .env_remove("NOTIFY_SOCKET")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("calibrate.log"))?)
        .status()
        .context("cannot start strata calibrate")?;
    if !status.success() || !output.exists() {
        bail!(
            "strata calibrate umbmark --sim deploy/umbmark.toml failed (its log: {})",
            dir.join("calibrate.log").display()
        );
    }
    Ok((errors, output))
}

/// The first mission's recording (with its ground truth) and the localizer's map, loaded once
/// for the offline figures.
struct Replay {
    log: strata_localization::offline::Log,
    grid: strata_core::grid::OccupancyGrid,
    edges: Option<Vec<strata_localization::service::Edge>>,
}

impl Replay {
    fn load(
        file: &Path,
        map_path: &Path,
        config: &strata_localization::service::Config,
    ) -> anyhow::Result<Self> {
        let log = crate::localize::read_recording(file, true)?;
        let world = strata_core::world::load(map_path)?;
        let grid = world
            .rasterize(config.resolution_m)
            .map_err(anyhow::Error::msg)?
            .context("the localizer's map is open space")?;
        let edges = crate::services::polygon_edges(&world);
        Ok(Self { log, grid, edges })
    }
}

/// The most particles held in each second: the recording replayed through MCL with
/// KLD-sampling from a global start (no initial pose), its odometry jumped by 2 m and 1 rad
/// halfway through — a kidnapping as the filter sees one: its belief carried off the truth.
fn particle_series(
    replay: &Replay,
    config: &strata_localization::service::Config,
) -> anyhow::Result<Vec<ParticleSample>> {
    use strata_localization::frames::compose;
    let mut log = replay.log.clone();
    let grid = &replay.grid;
    let mut c = config.clone();
    c.method = strata_localization::service::Method::Mcl;
    c.mcl.fixed_particles = None;
    c.initial_pose = None;
    let (Some(first), Some(last)) = (log.scans.first(), log.scans.last()) else {
        bail!("the recording has no scans");
    };
    let (t0, t1) = (first.stamp_ns, last.stamp_ns);
    let jump_at = t0 + (t1 - t0) / 2;
    let jump = Pose2D {
        x_m: 2.0,
        y_m: 0.0,
        theta_rad: 1.0,
    };
    for (t, p) in &mut log.odometry {
        if *t >= jump_at {
            *p = compose(jump, *p);
        }
    }
    let mut localizer = strata_localization::service::localizer(&c, grid, None, None)
        .map_err(anyhow::Error::msg)?;
    let mut feed = strata_localization::offline::OdometryFeed::new(&log);
    let mut out = Vec::new();
    // The most particles held within each second, and the state and error at its end.
    let mut most = 0;
    let mut next_s = 1.0;
    for scan in &log.scans {
        feed.until(&mut localizer, scan.stamp_ns);
        localizer.scan(scan.stamp_ns, &scan.view());
        let t_s = (scan.stamp_ns - t0) as f64 * 1e-9;
        let status = localizer.status(scan.stamp_ns);
        most = most.max(status.particles);
        if t_s + 1e-9 < next_s && scan.stamp_ns != t1 {
            continue;
        }
        next_s += 1.0;
        let error_m = localizer
            .pose_at(scan.stamp_ns)
            .zip(scan.truth)
            .map(|(p, t)| (p.x_m - t.x_m).hypot(p.y_m - t.y_m));
        out.push(ParticleSample {
            t_s,
            particles: std::mem::take(&mut most),
            state: status.state.name(),
            error_m,
        });
    }
    Ok(out)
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

/// The filter's CPU per scan update on the recording with `method`, at each fixed
/// particle count (MCL; the EKF's count is 0).
fn cpu_per_update(
    replay: &Replay,
    config: &strata_localization::service::Config,
    method: &'static str,
    counts: &[usize],
) -> anyhow::Result<Vec<Cpu>> {
    let (log, grid, edges) = (&replay.log, &replay.grid, &replay.edges);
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
            strata_localization::service::localizer(&c, grid, None, edges.as_deref())
                .map_err(anyhow::Error::msg)?;
        let mut times = Vec::new();
        let mut feed = strata_localization::offline::OdometryFeed::new(log);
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

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The `q` quantile of sorted `v` (nearest rank), `None` when empty.
fn quantile(v: &[f64], q: f64) -> Option<f64> {
    (!v.is_empty()).then(|| v[((v.len() - 1) as f64 * q).round() as usize])
}

fn ms(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.0}"))
}

fn print_global(global: &[Global]) {
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for g in global {
        if !keys.contains(&(g.world.as_str(), g.method)) {
            keys.push((g.world.as_str(), g.method));
        }
    }
    for (world, method) in keys {
        let of: Vec<&Global> = global
            .iter()
            .filter(|g| g.world == world && g.method == method)
            .collect();
        let times = sorted(&of.iter().filter_map(|g| g.converged_s).collect::<Vec<_>>());
        let within = times.iter().filter(|t| **t <= 10.0).count();
        let s = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.1}"));
        println!(
            "{world} {method} global localization: {} of {} starts converged (within 0.2 m), {within} within 10 s; p50 {} s, p99 {} s",
            times.len(),
            of.len(),
            s(quantile(&times, 0.5)),
            s(quantile(&times, 0.99)),
        );
    }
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
    print_global(&r.global);
    for k in &r.kidnaps {
        let (d, f) = (sorted(&k.detect_ms), sorted(&k.relocalize_ms));
        println!(
            "{} {}: {} kidnappings over {} chaos runs ({} passed); noticed p50 {} p99 {} ms ({}), relocalized p50 {} p99 {} ms ({}), {} unresolved, {} collisions moving",
            k.world,
            k.method,
            k.injected,
            k.runs,
            k.passed,
            ms(quantile(&d, 0.5)),
            ms(quantile(&d, 0.99)),
            d.len(),
            ms(quantile(&f, 0.5)),
            ms(quantile(&f, 0.99)),
            f.len(),
            k.unresolved,
            k.collisions_moving
        );
    }
    if !r.particles_over_time.is_empty() {
        let counts: Vec<String> = r
            .particles_over_time
            .iter()
            .map(|p| p.particles.to_string())
            .collect();
        println!(
            "mcl particles, the most in each second (global start, odometry jumped 2 m / 1 rad halfway): {}",
            counts.join(" ")
        );
    }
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
        let variant = Variant::localizer("ekf_lines");
        let doc: toml::Table = derived(
            BASE,
            Path::new("m.toml"),
            3,
            &variant,
            "p_",
            2.0,
            Some(file),
        )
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
        let doc: toml::Table = derived(
            BASE,
            Path::new("m.toml"),
            1,
            &Variant::oracle(),
            "p_",
            2.0,
            None,
        )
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

    #[test]
    fn a_global_run_starts_the_robot_elsewhere_without_an_initial_pose_and_one_goal_there() {
        let base = format!(
            "{BASE}\n[[process]]\nname = \"executive\"\nservice = \"executive\"\n[process.config]\ngoals = [{{ x_m = 1.0, y_m = 1.0 }}, {{ x_m = 2.0, y_m = 2.0 }}]\n"
        )
        .replace("map = \"w.toml\"", "map = \"w.toml\"\ninitial_pose = { x_m = 1.0, y_m = 1.0 }");
        let start = Pose2D {
            x_m: 4.0,
            y_m: 3.0,
            theta_rad: 1.0,
        };
        let variant = Variant::global("mcl", start);
        let doc: toml::Table = derived(&base, Path::new("m.toml"), 2, &variant, "p_", 2.0, None)
            .unwrap()
            .parse()
            .unwrap();
        let ps = processes(&doc);
        assert_eq!(ps[0]["config"]["start_x_m"].as_float(), Some(4.0));
        assert_eq!(ps[0]["config"]["start_theta_rad"].as_float(), Some(1.0));
        assert!(ps[1]["config"].get("initial_pose").is_none(), "{:?}", ps[1]);
        let goals = ps[2]["config"]["goals"].as_array().unwrap();
        assert_eq!(goals.len(), 1);
        assert_eq!(goals[0]["x_m"].as_float(), Some(4.0));
    }
}
