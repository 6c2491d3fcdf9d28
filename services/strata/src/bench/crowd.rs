//! `strata bench crowd`: navigation among walkers, over seeded worlds ([`crate::crowd`]). Each
//! world's route is driven twice by a whole deployment (`strata up` on the base manifest with
//! the world, the start and the goal put in): once without its walkers, for the reference time
//! and path, and once with them. Reported per run and in total, with the metrics of
//! crowd-navigation benchmarks (docs/crowd.md): success, collisions with the robot moving and
//! with it standing, the closest approach to a walker, time and path efficiency, replans.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context as _};
use serde::Serialize;
use strata_supervisor::record::{GoalReport, MissionSummary, Outcome};

use crate::crowd::{self, CrowdWorld, Mix, Shape};
use crate::mission_run::{self, Up};
use strata_runtime::temp::TempDir;
use strata_supervisor::pose_error::PoseErrorSummary;

/// Where the robot's pose comes from in the bench's deployments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseArg {
    /// The manifest's localizer (as shipped).
    Localizer,
    /// The manifest's localizer with `method = "ekf_lines"` (RoboX's line-feature EKF), to
    /// measure it among walkers, whose legs are no map line.
    #[value(name = "ekf_lines")]
    EkfLines,
    /// The simulator's oracle (ground truth plus noise) and no localizer: the same seeds with a
    /// perfect pose, to compare navigation among people with and without localization.
    Oracle,
}

/// Options of `strata bench crowd`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// Worlds to run.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// Seed of the world set: the same seed gives the same worlds.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Index of the first world (to run a slice of a set).
    #[arg(long, default_value_t = 0)]
    pub first: usize,
    /// The walkers' speeds; without it, even indices are easy and odd ones fast.
    #[arg(long, value_enum)]
    pub mix: Option<Mix>,
    /// The deployment whose robot and tiers drive (its world, start, goals and bridge are
    /// replaced).
    #[arg(long, default_value = "deploy/robot.toml")]
    pub manifest: PathBuf,
    /// Deployment seconds per wall second.
    #[arg(long, default_value_t = 2.0)]
    pub time_scale: f64,
    /// Skip the runs without walkers (no time or path efficiency).
    #[arg(long)]
    pub no_baseline: bool,
    /// The pose navigation drives on.
    #[arg(long, value_enum, default_value = "localizer")]
    pub pose: PoseArg,
    /// Keep every run's world, manifest, summary, log and plot in this folder.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// Only write the worlds' files into `--keep` (or the current folder), run nothing.
    #[arg(long)]
    pub write_only: bool,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One world's run.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// The world.
    pub world: CrowdWorld,
    /// The goal succeeded, with no collision with the robot moving.
    pub success: bool,
    /// How the goal ended (`succeeded`, `aborted`, ...; `off_goal` when the executive called
    /// it succeeded but the robot truly ended farther than `END_ERROR_BOUND_M` from it;
    /// `no_result` when the deployment gave no summary).
    pub outcome: String,
    /// Why it was aborted.
    pub reason: String,
    /// Collisions with the robot moving (faster than 0.05 m/s at contact).
    pub collisions_moving: u32,
    /// Walkers running into the standing robot.
    pub collisions_standing: u32,
    /// Closest approach between the footprint and a walker, metres.
    pub min_walker_clearance_m: Option<f64>,
    /// Closest approach to anything, metres.
    pub min_clearance_m: Option<f64>,
    /// Deployment seconds to the goal.
    pub time_s: f64,
    /// Distance driven, metres.
    pub path_length_m: f64,
    /// The same route without walkers: seconds and metres.
    pub baseline_time_s: Option<f64>,
    /// Without walkers, metres driven.
    pub baseline_path_m: Option<f64>,
    /// Baseline time / time (1: no slower than alone).
    pub time_efficiency: Option<f64>,
    /// Baseline path / path.
    pub path_efficiency: Option<f64>,
    /// Replans.
    pub replans: u32,
    /// How far the robot truly ended from the goal, metres (none: not measured).
    pub end_error_m: Option<f64>,
    /// The pose navigation drove on against the ground truth at each estimate's stamp (none
    /// when the deployment gave no summary).
    pub pose_error: Option<PoseErrorSummary>,
}

/// The totals.
#[derive(Debug, Clone, Serialize)]
pub struct Totals {
    /// Runs.
    pub runs: usize,
    /// Runs that succeeded.
    pub succeeded: usize,
    /// `succeeded / runs`.
    pub success_rate: f64,
    /// Collisions with the robot moving, summed.
    pub collisions_moving: u32,
    /// Runs with at least one collision with the robot moving, over runs.
    pub collision_rate: f64,
    /// Walkers running into the standing robot, summed.
    pub collisions_standing: u32,
    /// The smallest walker clearance of any run, metres.
    pub min_walker_clearance_m: Option<f64>,
    /// Median over the runs of their smallest walker clearance, metres.
    pub p50_walker_clearance_m: Option<f64>,
    /// Mean time efficiency over the successful runs.
    pub mean_time_efficiency: Option<f64>,
    /// Mean path efficiency over the successful runs.
    pub mean_path_efficiency: Option<f64>,
    /// Replans, summed.
    pub replans: u32,
    /// The median over the runs of their position RMSE, metres.
    pub p50_position_rmse_m: Option<f64>,
    /// The worst run's position RMSE, metres.
    pub max_position_rmse_m: Option<f64>,
    /// The largest position error of any run, metres.
    pub max_position_error_m: Option<f64>,
    /// The worst run's heading RMSE, degrees.
    pub max_heading_rmse_deg: Option<f64>,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The set's seed.
    pub seed: u64,
    /// Deployment seconds per wall second.
    pub time_scale: f64,
    /// The pose navigation drove on (`--pose`).
    pub pose: String,
    /// Per run.
    pub runs: Vec<RunReport>,
    /// Over all runs.
    pub total: Totals,
    /// Over the easy runs and the fast runs.
    pub easy: Totals,
    /// Over the fast runs.
    pub fast: Totals,
    /// Over the halls.
    pub halls: Totals,
    /// Over the corridors (where the localizer's aliasing shows).
    pub corridors: Totals,
}

/// What one deployment's mission gave.
struct Driven {
    summary: Option<MissionSummary>,
}

/// Runs `strata bench crowd`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if options.runs == 0 || options.runs > 10_000 {
        bail!("--runs must be between 1 and 10000");
    }
    if !(options.time_scale.is_finite() && options.time_scale > 0.0 && options.time_scale <= 10.0) {
        bail!("--time-scale must be in (0, 10]");
    }
    let base_text = std::fs::read_to_string(&options.manifest)
        .with_context(|| format!("cannot read {}", options.manifest.display()))?;
    let base_dir = mission_run::base_dir(&options.manifest)?;
    // Checked once, as `strata up` would.
    strata_runtime::Manifest::from_str(&options.manifest, &base_text)?;
    let temp;
    let dir = match (&options.keep, options.write_only) {
        (Some(d), _) => {
            std::fs::create_dir_all(d)?;
            d.clone()
        }
        (None, true) => PathBuf::from("."),
        (None, false) => {
            temp = TempDir::new("crowd")?;
            temp.path().to_path_buf()
        }
    };
    let end = options
        .first
        .checked_add(options.runs)
        .context("--first + --runs is too large")?;
    let worlds: Vec<CrowdWorld> = (options.first..end)
        .map(|k| {
            let mix = options
                .mix
                .unwrap_or(if k % 2 == 0 { Mix::Easy } else { Mix::Fast });
            crowd::generate(options.seed, k, mix)
        })
        .collect();
    if options.write_only {
        for w in &worlds {
            std::fs::write(
                dir.join(format!("crowd-{}-{}.toml", options.seed, w.index)),
                w.world_toml(true),
            )?;
        }
        println!("{} worlds written to {}", worlds.len(), dir.display());
        return Ok(());
    }
    let bar = crate::progress::bar(
        worlds.len() as u64,
        "crowd {pos}/{len} [{bar:30}] {msg}",
        options.json,
    );
    let mut runs = Vec::new();
    for w in &worlds {
        let baseline = if options.no_baseline {
            None
        } else {
            drive(options, &base_text, &base_dir, &dir, w, false)?.summary
        };
        let crowd = drive(options, &base_text, &base_dir, &dir, w, true)?;
        let report = report_of(w, crowd.summary.as_ref(), baseline.as_ref());
        bar.set_message(format!(
            "world {}: {} {}",
            w.index,
            report.outcome,
            if report.collisions_moving > 0 {
                "COLLISION"
            } else {
                ""
            }
        ));
        bar.inc(1);
        runs.push(report);
    }
    bar.finish_and_clear();
    let totals = |f: &dyn Fn(&RunReport) -> bool| {
        totals_of(&runs.iter().filter(|r| f(r)).cloned().collect::<Vec<_>>())
    };
    let report = Report {
        seed: options.seed,
        time_scale: options.time_scale,
        pose: clap::ValueEnum::to_possible_value(&options.pose)
            .map_or_else(String::new, |v| v.get_name().to_string()),
        total: totals(&|_| true),
        easy: totals(&|r| r.world.mix == Mix::Easy),
        fast: totals(&|r| r.world.mix == Mix::Fast),
        halls: totals(&|r| r.world.shape == Shape::Hall),
        corridors: totals(&|r| r.world.shape == Shape::Corridor),
        runs,
    };
    if options.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// The base manifest with world `w` (with or without its walkers) put in, and no bridge.
fn manifest_for(
    base_text: &str,
    base_dir: &Path,
    world_file: &Path,
    w: &CrowdWorld,
    prefix: &str,
    time_scale: f64,
    pose: PoseArg,
) -> anyhow::Result<String> {
    let mut doc: toml::Table = base_text.parse().context("base manifest")?;
    mission_run::set_deployment(&mut doc, prefix, time_scale)?;
    if let Some(d) = doc
        .get_mut("deployment")
        .and_then(toml::Value::as_table_mut)
    {
        d.insert("name".into(), "crowd".into());
    }
    mission_run::absolute_paths(&mut doc, base_dir);
    let processes = doc
        .get_mut("process")
        .and_then(toml::Value::as_array_mut)
        .context("the base manifest has no [[process]]")?;
    processes.retain(|p| p.get("service").and_then(toml::Value::as_str) != Some("bridge"));
    if pose == PoseArg::Oracle {
        processes
            .retain(|p| p.get("service").and_then(toml::Value::as_str) != Some("localization"));
    }
    let world = toml::Value::from(world_file.display().to_string());
    let heading = (w.goal[1] - w.start[1]).atan2(w.goal[0] - w.start[0]);
    for p in processes.iter_mut() {
        let p = p.as_table_mut().context("a [[process]] is not a table")?;
        let service = p
            .get("service")
            .and_then(toml::Value::as_str)
            .unwrap_or_default()
            .to_string();
        let Some(config) = p.get_mut("config").and_then(toml::Value::as_table_mut) else {
            continue;
        };
        match service.as_str() {
            "sim" => {
                if pose == PoseArg::Oracle {
                    config.insert("pose_source".into(), "oracle".into());
                }
                config.insert("world".into(), world.clone());
                config.insert("start_x_m".into(), w.start[0].into());
                config.insert("start_y_m".into(), w.start[1].into());
                config.insert("start_theta_rad".into(), heading.into());
            }
            "planner" | "behaviors" => {
                config.insert("map".into(), world.clone());
            }
            "localization" => {
                config.insert("map".into(), world.clone());
                if pose == PoseArg::EkfLines {
                    config.insert("method".into(), "ekf_lines".into());
                }
                let mut start = toml::Table::new();
                start.insert("x_m".into(), w.start[0].into());
                start.insert("y_m".into(), w.start[1].into());
                start.insert("theta_rad".into(), heading.into());
                config.insert("initial_pose".into(), toml::Value::Table(start));
            }
            "executive" => {
                let mut goal = toml::Table::new();
                goal.insert("x_m".into(), w.goal[0].into());
                goal.insert("y_m".into(), w.goal[1].into());
                config.insert(
                    "goals".into(),
                    toml::Value::Array(vec![toml::Value::Table(goal)]),
                );
            }
            _ => {}
        }
    }
    Ok(toml::to_string(&doc)?)
}

/// Drives world `w`'s route once, with or without its walkers.
fn drive(
    options: &Options,
    base_text: &str,
    base_dir: &Path,
    dir: &Path,
    w: &CrowdWorld,
    walkers: bool,
) -> anyhow::Result<Driven> {
    let tag = format!("{}-{}", w.index, if walkers { "crowd" } else { "alone" });
    let world_file = dir.join(format!("world-{tag}.toml"));
    std::fs::write(&world_file, w.world_toml(walkers))?;
    let world_file = std::fs::canonicalize(&world_file)?;
    // At most 24 characters, unique to this bench and run.
    let prefix = format!(
        "scrowd{}_{}{}_",
        std::process::id() % 100_000,
        w.index % 10_000,
        if walkers { "c" } else { "a" }
    );
    let manifest = dir.join(format!("manifest-{tag}.toml"));
    std::fs::write(
        &manifest,
        manifest_for(
            base_text,
            base_dir,
            &world_file,
            w,
            &prefix,
            options.time_scale,
            options.pose,
        )?,
    )?;
    // The goal's own timeout ends a stuck run; this only guards against a hung deployment.
    let route = (w.goal[0] - w.start[0]).hypot(w.goal[1] - w.start[1]);
    let limit =
        Duration::from_secs_f64(((route / 0.1 + 60.0) / options.time_scale).max(60.0) + 30.0);
    let summary = Up {
        manifest: &manifest,
        prefix: &prefix,
        dir,
        tag: &tag,
        limit,
        plot: options.keep.is_some(),
    }
    .run()?;
    Ok(Driven { summary })
}

fn report_of(
    w: &CrowdWorld,
    crowd: Option<&MissionSummary>,
    baseline: Option<&MissionSummary>,
) -> RunReport {
    let goal = crowd.and_then(|s| s.goals.first());
    let alone = baseline
        .and_then(|s| s.goals.first())
        .filter(|g| g.outcome == Outcome::Succeeded);
    let collisions_moving = crowd.map_or(0, |s| s.collisions);
    // On the robot's true end, not the executive's word alone.
    let succeeded = goal.is_some_and(GoalReport::reached);
    let success = succeeded && collisions_moving == 0;
    let finite = |x: f64| x.is_finite().then_some(x);
    let (time_s, path_length_m) = goal.map_or((0.0, 0.0), |g| (g.time_s, g.path_length_m));
    let ratio = |a: Option<f64>, b: f64| a.filter(|_| success && b > 0.0).map(|a| a / b);
    RunReport {
        world: w.clone(),
        success,
        outcome: goal.map_or("no_result".into(), |g| {
            if g.outcome == Outcome::Succeeded && !g.reached() {
                "off_goal".to_string()
            } else {
                g.outcome.name().to_string()
            }
        }),
        reason: goal.map_or("none".into(), |g| g.reason.name().to_string()),
        collisions_moving,
        collisions_standing: crowd.map_or(0, |s| s.collisions_while_stopped),
        min_walker_clearance_m: crowd.and_then(|s| s.min_walker_clearance_m),
        min_clearance_m: goal.and_then(|g| finite(g.min_clearance_m)),
        time_s,
        path_length_m,
        baseline_time_s: alone.map(|g| g.time_s),
        baseline_path_m: alone.map(|g| g.path_length_m),
        time_efficiency: ratio(alone.map(|g| g.time_s), time_s),
        path_efficiency: ratio(alone.map(|g| g.path_length_m), path_length_m),
        replans: goal.map_or(0, |g| g.replans),
        end_error_m: goal.and_then(|g| finite(g.end_error_m)),
        pose_error: crowd.and_then(|s| s.pose_error),
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn totals_of(runs: &[RunReport]) -> Totals {
    let n = runs.len();
    let succeeded = runs.iter().filter(|r| r.success).count();
    let rate = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    let mut clearances: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.min_walker_clearance_m)
        .collect();
    clearances.sort_by(f64::total_cmp);
    let time: Vec<f64> = runs.iter().filter_map(|r| r.time_efficiency).collect();
    let path: Vec<f64> = runs.iter().filter_map(|r| r.path_efficiency).collect();
    let errors: Vec<&PoseErrorSummary> = runs
        .iter()
        .filter_map(|r| r.pose_error.as_ref())
        .filter(|e| e.samples > 0)
        .collect();
    let mut rmse: Vec<f64> = errors.iter().map(|e| e.position_rmse_m).collect();
    rmse.sort_by(f64::total_cmp);
    Totals {
        runs: n,
        succeeded,
        success_rate: rate(succeeded),
        collisions_moving: runs.iter().map(|r| r.collisions_moving).sum(),
        collision_rate: rate(runs.iter().filter(|r| r.collisions_moving > 0).count()),
        collisions_standing: runs.iter().map(|r| r.collisions_standing).sum(),
        min_walker_clearance_m: clearances.first().copied(),
        p50_walker_clearance_m: (!clearances.is_empty())
            .then(|| strata_core::stats::percentile(&clearances, 50.0)),
        mean_time_efficiency: mean(&time),
        mean_path_efficiency: mean(&path),
        replans: runs.iter().map(|r| r.replans).sum(),
        p50_position_rmse_m: (!rmse.is_empty())
            .then(|| strata_core::stats::percentile(&rmse, 50.0)),
        max_position_rmse_m: rmse.last().copied(),
        max_position_error_m: errors.iter().map(|e| e.position_max_m).reduce(f64::max),
        max_heading_rmse_deg: errors.iter().map(|e| e.heading_rmse_deg).reduce(f64::max),
    }
}

fn print_report(r: &Report) {
    println!(
        "{:>5} {:<8} {:<4} {:>3} {:<10} {:<10} {:>4} {:>4} {:>9} {:>7} {:>6} {:>6} {:>4}",
        "world",
        "shape",
        "mix",
        "wlk",
        "outcome",
        "reason",
        "hitM",
        "hitS",
        "clear_m",
        "time_s",
        "t_eff",
        "p_eff",
        "repl"
    );
    let opt = |x: Option<f64>, prec: usize| x.map_or("-".to_string(), |v| format!("{v:.prec$}"));
    for run in &r.runs {
        println!(
            "{:>5} {:<8} {:<4} {:>3} {:<10} {:<10} {:>4} {:>4} {:>9} {:>7.1} {:>6} {:>6} {:>4}",
            run.world.index,
            format!("{:?}", run.world.shape).to_lowercase(),
            format!("{:?}", run.world.mix).to_lowercase(),
            run.world.walkers.len(),
            run.outcome,
            run.reason,
            run.collisions_moving,
            run.collisions_standing,
            opt(run.min_walker_clearance_m, 3),
            run.time_s,
            opt(run.time_efficiency, 2),
            opt(run.path_efficiency, 2),
            run.replans
        );
    }
    println!("pose: {}", r.pose);
    for (name, t) in [("halls", &r.halls), ("corridors", &r.corridors)] {
        println!(
            "{name:>9}: {} runs, success {:.1} %, pose RMSE p50 {} m, worst {} m, max error {} m, \
             heading RMSE worst {}°",
            t.runs,
            100.0 * t.success_rate,
            opt(t.p50_position_rmse_m, 3),
            opt(t.max_position_rmse_m, 3),
            opt(t.max_position_error_m, 3),
            opt(t.max_heading_rmse_deg, 2),
        );
    }
    for (name, t) in [("easy", &r.easy), ("fast", &r.fast), ("all", &r.total)] {
        println!(
            "{name:>4}: {} runs, success {:.1} %, collisions moving {} (in {:.1} % of runs), \
             standing {}, walker clearance min {} p50 {} m, time efficiency {}, path efficiency {}, replans {}",
            t.runs,
            100.0 * t.success_rate,
            t.collisions_moving,
            100.0 * t.collision_rate,
            t.collisions_standing,
            opt(t.min_walker_clearance_m, 3),
            opt(t.p50_walker_clearance_m, 3),
            opt(t.mean_time_efficiency, 2),
            opt(t.mean_path_efficiency, 2),
            t.replans
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_base_manifest_gets_the_world_route_and_prefix_and_loses_its_bridge() {
        let deploy = std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy"))
            .expect("deploy folder");
        let base = std::fs::read_to_string(deploy.join("robot.toml")).expect("robot.toml");
        let w = crowd::generate(1, 3, Mix::Fast);
        let world = Path::new("/tmp/some-world.toml");
        let text = manifest_for(
            &base,
            &deploy,
            world,
            &w,
            "scrowd_t_",
            3.0,
            PoseArg::Localizer,
        )
        .expect("edited");
        let m = strata_runtime::Manifest::from_str(&deploy.join("crowd.toml"), &text)
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!((m.prefix.as_str(), m.time_scale), ("scrowd_t_", 3.0));
        assert!(m.processes.iter().all(|p| p.service != "bridge"));
        let config = |service: &str| {
            &m.processes
                .iter()
                .find(|p| p.service == service)
                .unwrap_or_else(|| panic!("{service}"))
                .config
        };
        let sim = config("sim");
        assert_eq!(sim["world"].as_str(), Some("/tmp/some-world.toml"));
        assert_eq!(sim["start_x_m"].as_float(), Some(w.start[0]));
        assert_eq!(
            config("planner")["map"].as_str(),
            Some("/tmp/some-world.toml")
        );
        assert_eq!(
            config("behaviors")["map"].as_str(),
            Some("/tmp/some-world.toml")
        );
        // On the oracle: no localizer, and the simulator publishes the pose.
        let oracle = {
            let text = manifest_for(&base, &deploy, world, &w, "scrowd_o_", 3.0, PoseArg::Oracle)
                .expect("edited");
            strata_runtime::Manifest::from_str(&deploy.join("crowd.toml"), &text)
                .expect("a valid manifest")
        };
        assert!(oracle.processes.iter().all(|p| p.service != "localization"));
        let sim = oracle
            .processes
            .iter()
            .find(|p| p.service == "sim")
            .unwrap();
        assert_eq!(sim.config["pose_source"].as_str(), Some("oracle"));
        let localizer = config("localization");
        assert_eq!(localizer["map"].as_str(), Some("/tmp/some-world.toml"));
        assert_eq!(localizer.get("method"), None, "the manifest's own method");
        // With the line EKF: the same deployment, the localizer's method replaced.
        let ekf = {
            let text = manifest_for(
                &base,
                &deploy,
                world,
                &w,
                "scrowd_e_",
                3.0,
                PoseArg::EkfLines,
            )
            .expect("edited");
            strata_runtime::Manifest::from_str(&deploy.join("crowd.toml"), &text)
                .expect("a valid manifest")
        };
        let ekf = ekf
            .processes
            .iter()
            .find(|p| p.service == "localization")
            .expect("a localizer");
        assert_eq!(ekf.config["method"].as_str(), Some("ekf_lines"));
        assert_eq!(
            localizer["initial_pose"]["x_m"].as_float(),
            Some(w.start[0])
        );
        let goals = config("executive")["goals"].as_array().expect("goals");
        assert_eq!(goals.len(), 1);
        assert_eq!(goals[0]["x_m"].as_float(), Some(w.goal[0]));
        // motion's config file, relative in the base manifest, is found from anywhere.
        let motion = m.processes.iter().find(|p| p.service == "motion").unwrap();
        assert!(
            motion.config_source.is_absolute(),
            "{:?}",
            motion.config_source
        );
        assert!(motion.config_source.exists());
    }
}
