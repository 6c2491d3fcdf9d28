//! `strata up`: checks the manifest and the command line, then hands the deployment to the
//! supervisor ([`strata_supervisor::run`]); draws the mission at the end with `--plot`.

use std::path::PathBuf;

use anyhow::{bail, Context};
use strata_runtime::context::{ENV_ROBOT_ID, ENV_STATE_DIR, ENV_ZENOH_LISTEN};
use strata_runtime::manifest::Manifest;
use strata_supervisor::{Outcome, RunOptions};

/// Options of `strata up`.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// The manifest.
    pub manifest: PathBuf,
    /// Overrides the manifest's iceoryx2 prefix.
    pub prefix: Option<String>,
    /// Overrides the manifest's time scale.
    pub time_scale: Option<f64>,
    /// End the deployment when the mission ends (an executive) or a process declares the job
    /// done (a hopper controller).
    pub exit_when_done: bool,
    /// Draw the world, the planned paths and the driven trajectory here at the end.
    pub plot: Option<PathBuf>,
    /// Overrides the manifest's robot id.
    pub robot_id: Option<String>,
    /// Overrides the endpoints the deployment's bridge listens on.
    pub zenoh_listen: Vec<String>,
}

/// Services whose processes declare the deployment's job done (`job_done`): the hopper's
/// controller at the end of its profile, the replayer at the end of its recording.
pub const DECLARES_DONE: &[&str] = &["hopper_control", "replayer"];

/// Runs a deployment until it is stopped; returns how it ended.
pub fn up(options: &UpOptions) -> anyhow::Result<Outcome> {
    let mut manifest = Manifest::load(&options.manifest)?;
    manifest.path = std::fs::canonicalize(&manifest.path)
        .with_context(|| format!("cannot resolve {}", manifest.path.display()))?;
    let mut overrides = Vec::new();
    if let Some(id) = &options.robot_id {
        anyhow::ensure!(
            strata_bridge::wire::valid_chunk(id),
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
    crate::services::check_manifest(&manifest)?;
    // What must outlive the processes (the mission journal) lives here; the children learn it
    // from the environment, as it follows `--prefix`.
    let state_dir = manifest.state_dir_for(&manifest.prefix);
    overrides.push((ENV_STATE_DIR, state_dir.display().to_string()));
    let replan = manifest
        .processes
        .iter()
        .find(|p| p.service == "executive")
        .map(|_| strata_supervisor::replan::ReplanConfig::from_manifest(&manifest))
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
    let (outcome, track) = strata_supervisor::run(
        manifest,
        RunOptions {
            overrides,
            replan,
            exit_when_done: options.exit_when_done,
            hopper,
            state_dir,
        },
    )?;
    if let (
        Some(out),
        Outcome::JobDone {
            hopper: Some(summary),
            trace,
            ..
        },
    ) = (&options.plot, &outcome)
    {
        let title = format!("{name}: body height, apexes and targets");
        match crate::plot::hopper(out, &title, &trace.0, &summary.hops) {
            Ok(()) => tracing::info!(file = %out.display(), "plot written"),
            Err(e) => tracing::warn!(error = %e, "no plot"),
        }
    }
    if let (Some(out), Some(track)) = (&options.plot, &track) {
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
    Ok(outcome)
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
