//! `strata up`: checks the manifest and the command line, then hands the deployment to the
//! supervisor ([`strata_supervisor::run`]); draws the mission at the end with `--plot`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use strata_runtime::context::{ENV_ROBOT_ID, ENV_STATE_DIR, ENV_ZENOH_LISTEN};
use strata_runtime::manifest::Manifest;
use strata_supervisor::hopper::{HopperRecord, HopperReport};
use strata_supervisor::navsup::{NavReport, NavSupervisor};
use strata_supervisor::{Outcome, RunOptions};

/// `strata up`'s arguments: the deployment's options and how to print the summary.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub options: UpOptions,
    /// Print the summary as one JSON object on stdout (logs go to stderr).
    #[arg(long, requires = "exit_when_done")]
    pub json: bool,
}

/// `strata up`: runs the deployment; with `--exit-when-done`, prints how it ended.
pub fn command(args: Args) -> anyhow::Result<ExitCode> {
    report(up(&args.options)?, args.json)
}

/// Options of `strata up` (and of the deployments `strata replay` derives).
#[derive(Debug, Clone, clap::Args)]
pub struct UpOptions {
    /// The deployment manifest.
    pub manifest: PathBuf,
    /// Use this iceoryx2 prefix instead of the manifest's (isolates parallel deployments).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Use this time scale instead of the manifest's.
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Exit when the mission ends (status 0 only if every goal was reached, the robot truly
    /// within 1 m of it, without a collision) or a process declares the job done (the
    /// hopper: status 0 only if every step of its profile settled within 5 hops); prints a
    /// summary.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Draw the world, the planned paths and the driven trajectory into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Use this robot id instead of the manifest's (Zenoh keys strata/<robot_id>/...).
    #[arg(long)]
    pub robot_id: Option<String>,
    /// The bridge listens on this Zenoh endpoint instead of its config's (repeatable;
    /// `tcp/127.0.0.1:0` picks a free port).
    #[arg(long)]
    pub zenoh_listen: Vec<String>,
}

/// Services whose processes declare the deployment's job done (`job_done`): the hopper's
/// controller at the end of its profile, the replayer at the end of its recording.
pub const DECLARES_DONE: &[&str] = &["hopper_control", "replayer"];

/// How a deployment ended, and what the supervisor's duties reported.
#[derive(Debug)]
pub struct Ended {
    /// Why it ended.
    pub outcome: Outcome,
    /// Navigation supervision's report, for a deployment with a mission.
    pub mission: Option<NavReport>,
    /// The hopper's record, for a deployment with a hopper controller.
    pub hopper: Option<HopperReport>,
}

/// Runs a deployment until it is stopped; returns how it ended.
pub fn up(options: &UpOptions) -> anyhow::Result<Ended> {
    let mut manifest = Manifest::load(&options.manifest)?;
    manifest.path = std::fs::canonicalize(&manifest.path)
        .with_context(|| format!("cannot resolve {}", manifest.path.display()))?;
    let mut overrides = apply_options(options, &mut manifest)?;
    crate::services::check_manifest(&manifest)?;
    // What must outlive the processes (the mission journal) lives here; the children learn it
    // from the environment, as it follows `--prefix`.
    let state_dir = manifest.state_dir_for(&manifest.prefix);
    overrides.push((ENV_STATE_DIR, state_dir.display().to_string()));
    let replan = manifest
        .processes
        .iter()
        .find(|p| p.service == "executive")
        .map(|_| {
            strata_supervisor::replan::ReplanConfig::from_table(
                &manifest.path,
                manifest.supervisor.replan.as_ref(),
            )
        })
        .transpose()?;
    let has = |services: &[&str]| {
        manifest
            .processes
            .iter()
            .any(|p| services.contains(&p.service.as_str()))
    };
    let hopper = has(&["hopper_control"]);
    if options.exit_when_done && replan.is_none() && !has(DECLARES_DONE) {
        bail!(
            "--exit-when-done needs a job that ends: {} has no process running the `executive` \
             service (a mission) or one that declares its job done ({})",
            manifest.path.display(),
            DECLARES_DONE.join(", ")
        );
    }
    let world = match &options.plot {
        Some(_) if hopper => None,
        Some(_) => plot_world(&manifest)?,
        None => None,
    };
    let name = manifest.name.clone();
    let record = state_dir.join(strata_runtime::state::MISSION_RECORD);
    // The supervisor's duties: RoboX's replanning for a mission, the record for a hopper.
    let duties = |node: &strata_runtime::Node| {
        let nav = replan
            .map(|config| NavSupervisor::new(node, config, Some(record)))
            .transpose()?;
        let record = hopper.then(|| HopperRecord::new(node)).transpose()?;
        Ok((nav, record))
    };
    let (outcome, report) = strata_supervisor::run(
        manifest,
        RunOptions {
            overrides,
            exit_when_done: options.exit_when_done,
            state_dir,
        },
        duties,
    )?;
    let (mission, hopper) = report.unwrap_or_default();
    if let (Outcome::DutyDone, Some(m)) = (&outcome, &mission) {
        tracing::info!(
            goals = m.summary.goals.len(),
            collisions = m.summary.collisions,
            success = m.summary.success(),
            "mission ended"
        );
    }
    if let (Some(out), Outcome::JobDone { .. }, Some(h)) = (&options.plot, &outcome, &hopper) {
        let title = format!("{name}: body height, apexes and targets");
        match crate::plot::hopper(out, &title, &h.trace.0, &h.summary.hops) {
            Ok(()) => tracing::info!(file = %out.display(), "plot written"),
            Err(e) => tracing::warn!(error = %e, "no plot"),
        }
    }
    if let (Some(out), Some(track)) = (&options.plot, mission.as_ref().map(|m| &m.track)) {
        let (grid, movers) = match &world {
            Some((grid, movers)) => (Some(grid), mover_tracks(movers, track.end_s)),
            None => (None, Vec::new()),
        };
        let title = format!("{name}: planned paths and the driven trajectory");
        let scene = crate::plot::Scene {
            world: grid,
            movers: &movers,
            title: &title,
        };
        match crate::plot::mission(out, &scene, track) {
            Ok(()) => tracing::info!(file = %out.display(), "plot written"),
            Err(e) => tracing::warn!(error = %e, "no plot"),
        }
    }
    Ok(Ended {
        outcome,
        mission,
        hopper,
    })
}

/// `--robot-id`, `--zenoh-listen`, `--prefix` and `--time-scale` applied to `manifest`, checked;
/// returns the environment the children get for those the manifest does not carry.
fn apply_options(
    options: &UpOptions,
    manifest: &mut Manifest,
) -> anyhow::Result<Vec<(&'static str, String)>> {
    let mut overrides = Vec::new();
    if let Some(id) = &options.robot_id {
        anyhow::ensure!(
            strata_wire::valid_chunk(id),
            "--robot-id `{id}`: letters, digits, `_` and `-` only"
        );
        manifest.robot_id = id.clone();
        overrides.push((ENV_ROBOT_ID, id.clone()));
    }
    if !options.zenoh_listen.is_empty() {
        anyhow::ensure!(
            options
                .zenoh_listen
                .iter()
                .all(|e| !e.is_empty() && !e.contains(',')),
            "--zenoh-listen takes one endpoint each, such as tcp/127.0.0.1:7447"
        );
        overrides.push((ENV_ZENOH_LISTEN, options.zenoh_listen.join(",")));
    }
    if let Some(prefix) = &options.prefix {
        strata_runtime::manifest::validate_prefix(prefix).map_err(anyhow::Error::msg)?;
        manifest.prefix = prefix.clone();
    }
    if let Some(scale) = options.time_scale {
        manifest.time_scale = scale;
    }
    Ok(overrides)
}

/// The simulator's static world to draw, and its movers.
type PlotWorld = (
    strata_core::grid::OccupancyGrid,
    Vec<strata_core::world::Mover>,
);

fn plot_world(manifest: &Manifest) -> anyhow::Result<Option<PlotWorld>> {
    let Some(sim) = manifest.processes.iter().find(|p| p.service == "sim") else {
        return Ok(None);
    };
    let (_, world) = strata_sim::check_config(sim)?;
    // A coarser raster for a world too large to draw at 2 cm.
    let resolution_m = if world.raster_size(0.02).is_ok() {
        0.02
    } else {
        0.5
    };
    let grid = world.rasterize(resolution_m).map_err(anyhow::Error::msg)?;
    Ok(grid.map(|g| (g, world.movers.clone())))
}

/// Each mover's position every 0.1 s from the start to `end_s`.
fn mover_tracks(movers: &[strata_core::world::Mover], end_s: f64) -> Vec<Vec<(f64, f64)>> {
    let n = (end_s.clamp(0.0, 3600.0) / 0.1) as usize;
    movers
        .iter()
        .map(|m| {
            (0..=n)
                .map(|k| {
                    let c = strata_core::world::mover_at(m, k as f64 * 0.1).centre;
                    (c.x_m, c.y_m)
                })
                .collect()
        })
        .collect()
}

/// Prints how a deployment ended and turns it into the exit status of `strata up` (and of
/// `strata replay`).
pub fn report(ended: Ended, json: bool) -> anyhow::Result<ExitCode> {
    use strata_supervisor::Outcome;
    Ok(match ended.outcome {
        Outcome::DutyDone => {
            let Some(mission) = ended.mission else {
                anyhow::bail!("the deployment's duty ended, but no mission was reported");
            };
            let summary = mission.summary;
            if json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                print_summary(&summary);
            }
            if summary.success() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Outcome::JobDone { process, success } => {
            let hopper = ended.hopper.map(|h| h.summary);
            let ok = success && hopper.as_ref().is_none_or(|h| h.success());
            if json {
                let report = serde_json::json!({
                    "job_done": process,
                    "success": ok,
                    "hopper": hopper,
                });
                println!("{report}");
            } else if let Some(h) = &hopper {
                print_hopper(h);
            } else {
                println!("{process} declared the job done");
            }
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Outcome::Stopped => ExitCode::SUCCESS,
        Outcome::AllExited { success: true } => ExitCode::SUCCESS,
        Outcome::AllExited { success: false } => ExitCode::from(1),
        Outcome::BudgetExhausted { .. } => ExitCode::from(2),
    })
}

fn print_summary(s: &strata_supervisor::navsup::MissionSummary) {
    println!(
        "{:>5}  {:<10} {:<12} {:>8} {:>9} {:>13} {:>7}",
        "goal", "outcome", "reason", "time_s", "driven_m", "clearance_m", "replans"
    );
    for g in &s.goals {
        println!(
            "{:>5}  {:<10} {:<12} {:>8.1} {:>9.2} {:>13.3} {:>7}",
            g.index,
            g.outcome.name(),
            g.reason.name(),
            g.time_s,
            g.path_length_m,
            g.min_clearance_m,
            g.replans
        );
    }
    println!(
        "collisions: {}; mission {}",
        s.collisions,
        if s.success() { "succeeded" } else { "failed" }
    );
}

fn print_hopper(h: &strata_supervisor::hopper::HopperSummary) {
    println!(
        "{:>4}  {:>8}  {:>8}  {:>9}  {:>6}  {:>4}  {:>8}",
        "hop", "apex m", "target m", "error mm", "missed", "held", "stall ms"
    );
    for (i, hop) in h.hops.iter().enumerate() {
        let (missed, held, stall) = (
            hop.missed_deadlines,
            hop.watchdog_holds,
            hop.longest_stall_ms,
        );
        match (hop.target_m, hop.error_mm) {
            (Some(t), Some(e)) => println!(
                "{i:>4}  {:>8.5}  {t:>8.3}  {e:>9.3}  {missed:>6}  {held:>4}  {stall:>8.1}",
                hop.apex_m
            ),
            _ => println!(
                "{i:>4}  {:>8.5}  {:>8}  {:>9}  {missed:>6}  {held:>4}  {stall:>8.1}",
                hop.apex_m, "-", "-"
            ),
        }
    }
    for s in &h.steps {
        let settled = s
            .settled_after_hops
            .map_or("never".to_string(), |n| format!("after {n} hops"));
        println!(
            "target {:.3} m: {} hops, within 1 mm {settled}",
            s.target_m, s.hops
        );
    }
    let l = &h.loop_latency;
    println!(
        "loop latency (sample to command applied): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {} commands; {} missed deadlines",
        l.p50_us, l.p99_us, l.max_us, l.n, h.n_missed_deadlines
    );
    let p = &h.sample_period;
    println!(
        "sensor sample period: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        p.p50_us, p.p99_us, p.max_us
    );
}
