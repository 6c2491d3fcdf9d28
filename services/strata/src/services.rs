//! The services this binary can run as subcommands (`strata service <name>`): a multi-call
//! binary, so `cargo run` builds everything `strata up` starts.

use strata_runtime::config::ConfigError;
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::{ProcessContext, RobotDescription};

/// One runnable service.
pub struct ServiceEntry {
    /// Name used in manifests (`service = "sim"`).
    pub name: &'static str,
    /// One line about it.
    pub summary: &'static str,
    /// Validates a process's configuration for this service.
    pub check: fn(&ProcessSpec, &RobotDescription) -> Result<(), ConfigError>,
    /// Runs the service until SIGTERM.
    pub run: fn(ProcessContext) -> anyhow::Result<()>,
}

/// Every service.
pub const SERVICES: &[ServiceEntry] = &[
    ServiceEntry {
        name: "sim",
        summary: "simulated robot: plant, encoders, laser, bumpers, pose estimate, ground truth",
        check: |spec, _| strata_sim::check_config(spec).map(|_| ()),
        run: strata_sim::run,
    },
    ServiceEntry {
        name: "motion",
        summary: "motion control: wheel PID, odometry, dead-man, emergency and protective stops",
        check: |spec, robot| strata_motion::check_config(spec, robot).map(|_| ()),
        run: strata_motion::run,
    },
    ServiceEntry {
        name: "planner",
        summary: "episodic planner: plan requests on a laser-fed costmap (A*, NF1), latched path",
        check: |spec, _| {
            strata_planner::service::check_config(spec)?;
            static_map(spec, "map", "resolution_m").map(|_| ())
        },
        run: |ctx| {
            let map = static_map(&ctx.process, "map", "resolution_m")?.ok_or_else(|| {
                anyhow::anyhow!("the planner's map is open space: nothing to plan on")
            })?;
            strata_planner::service::run(ctx, map)
        },
    },
    ServiceEntry {
        name: "behaviors",
        summary:
            "behaviors: path following with the dynamic window, goal reaching, blockage, tracker",
        check: |spec, robot| {
            strata_behaviors::service::check_config(spec, robot)?;
            static_map(spec, "map", "map_resolution_m").map(|_| ())
        },
        run: |ctx| {
            let map = static_map(&ctx.process, "map", "map_resolution_m")?;
            strata_behaviors::service::run(ctx, map)
        },
    },
    ServiceEntry {
        name: "executive",
        summary: "executive: the mission's goals, their plans, behaviors and outcomes",
        check: |spec, _| strata_executive::service::check_config(spec).map(|_| ()),
        run: strata_executive::service::run,
    },
    ServiceEntry {
        name: "teleop",
        summary: "scripted velocity commands (a square)",
        check: |spec, _| strata_teleop::check_config(spec).map(|_| ()),
        run: strata_teleop::run,
    },
];

/// The static map a process names in its config key `key` (any world file the simulator
/// reads, relative to the file the config came from), rasterised at the config's `res_key`
/// (default 0.05 m). `None` when the key is absent or the world is open space.
fn static_map(
    spec: &ProcessSpec,
    key: &str,
    res_key: &str,
) -> Result<Option<strata_runtime::maps::OccupancyGrid>, ConfigError> {
    let Some(value) = spec.config.get(key) else {
        return Ok(None);
    };
    let bad = |m: String| {
        let mut e =
            ConfigError::new(&spec.config_source, m).at_key(format!("{}.{key}", spec.config_key));
        e.line = spec.config_line;
        e
    };
    let Some(path) = value.as_str() else {
        return Err(bad(format!("{key} must be a path")));
    };
    let resolution = match spec.config.get(res_key) {
        Some(v) => v
            .as_float()
            .ok_or_else(|| bad(format!("{res_key} must be a number")))?,
        None => 0.05,
    };
    let base = spec
        .config_source
        .parent()
        .unwrap_or(std::path::Path::new("."));
    let world = strata_sim::world::load(&base.join(path)).map_err(|e| {
        let mut err = ConfigError::new(e.file.clone(), e.message.clone());
        err.line = e.line;
        err
    })?;
    Ok(world.rasterize(resolution))
}

/// The service named `name`.
pub fn find(name: &str) -> Option<&'static ServiceEntry> {
    SERVICES.iter().find(|s| s.name == name)
}

/// Checks that every process names a known service with a valid configuration.
pub fn check_manifest(manifest: &Manifest) -> Result<(), ConfigError> {
    for p in &manifest.processes {
        let Some(service) = find(&p.service) else {
            let known: Vec<_> = SERVICES.iter().map(|s| s.name).collect();
            return Err(ConfigError::new(
                &manifest.path,
                format!(
                    "process `{}` runs unknown service `{}`; known services: {}",
                    p.name,
                    p.service,
                    known.join(", ")
                ),
            )
            .at_key(format!("process[{}].service", p.index))
            .at_line(p.line.unwrap_or(1)));
        };
        (service.check)(p, &manifest.robot)?;
    }
    check_margins(manifest)
}

/// The planner must not plan closer to obstacles than behaviors will drive.
fn check_margins(manifest: &Manifest) -> Result<(), ConfigError> {
    let find = |service: &str| manifest.processes.iter().find(|p| p.service == service);
    let (Some(planner), Some(behaviors)) = (find("planner"), find("behaviors")) else {
        return Ok(());
    };
    let inflation = strata_planner::service::check_config(planner)?.inflation_margin_m;
    let margin =
        strata_behaviors::service::check_config(behaviors, &manifest.robot)?.safety_margin_m;
    if inflation + 1e-9 < margin {
        let mut e = ConfigError::new(
            &planner.config_source,
            format!(
                "inflation_margin_m {inflation} is smaller than behaviors' safety_margin_m {margin}: \
                 the planner would plan where behaviors refuse to drive"
            ),
        )
        .at_key(format!("{}.inflation_margin_m", planner.config_key));
        e.line = planner.config_line;
        return Err(e);
    }
    Ok(())
}
