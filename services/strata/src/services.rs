//! The services this binary can run as subcommands (`strata service <name>`): a multi-call
//! binary, so `cargo run` builds everything `strata up` starts.

use strata_core::robot::RobotDescription;
use strata_runtime::config::FileError;
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::ProcessContext;

/// One runnable service.
pub struct ServiceEntry {
    /// Name used in manifests (`service = "sim"`).
    pub name: &'static str,
    /// One line about it.
    pub summary: &'static str,
    /// Validates a process's configuration for this service.
    pub check: fn(&ProcessSpec, &RobotDescription) -> Result<(), FileError>,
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
        summary: "episodic planner: plan requests on a laser-fed costmap (A*, NF1, Theta*, visibility graph), latched path",
        check: |spec, _| {
            let config = strata_planner::service::check_config(spec)?;
            static_map(spec, config.map.as_deref(), config.resolution_m, "resolution_m").map(|_| ())
        },
        run: |ctx| {
            let config = strata_planner::service::check_config(&ctx.process)?;
            let world = static_world(&ctx.process, config.map.as_deref())?;
            let map = raster(&ctx.process, world.as_ref(), config.resolution_m, "resolution_m")?
                .ok_or_else(|| {
                    anyhow::anyhow!("the planner's map is open space: nothing to plan on")
                })?;
            let shapes = world.as_ref().and_then(shape_map);
            strata_planner::service::run(ctx, config, map, shapes)
        },
    },
    ServiceEntry {
        name: "localization",
        summary: "localization: Monte Carlo localization or the line-based EKF on odom and scan against the static map, pose out",
        check: |spec, _| {
            let config = strata_localization::service::check_config(spec)?;
            static_map(spec, Some(&config.map), config.resolution_m, "resolution_m").map(|_| ())
        },
        run: |ctx| {
            let config = strata_localization::service::check_config(&ctx.process)?;
            // A map_server map is used on its own grid, its unknown cells apart.
            let path = ctx.process.resolve(&config.map);
            if path.extension().is_some_and(|e| e == "yaml" || e == "yml") {
                let (map, unknown) = strata_core::world::load_ros_map_layers(&path)?;
                return strata_localization::service::run(ctx, config, map, Some(unknown), None);
            }
            let world = static_world(&ctx.process, Some(&config.map))?;
            let map = raster(&ctx.process, world.as_ref(), config.resolution_m, "resolution_m")?
                .ok_or_else(|| {
                    anyhow::anyhow!("the localization's map is open space: nothing to localize on")
                })?;
            let edges = world.as_ref().and_then(polygon_edges);
            strata_localization::service::run(ctx, config, map, None, edges)
        },
    },
    ServiceEntry {
        name: "behaviors",
        summary:
            "behaviors: path following (DWA, VFH+, potential field, Bug2; the car: Qu, Wang & Plaisted), goal reaching, blockage, tracker",
        check: |spec, robot| {
            let config = strata_behaviors::service::check_config(spec, robot)?;
            let key = "map_resolution_m";
            static_map(spec, config.map.as_deref(), config.map_resolution_m, key).map(|_| ())
        },
        run: |ctx| {
            let config = strata_behaviors::service::check_config(&ctx.process, ctx.robot())?;
            let world = static_world(&ctx.process, config.map.as_deref())?;
            let key = "map_resolution_m";
            let map = raster(&ctx.process, world.as_ref(), config.map_resolution_m, key)?;
            strata_behaviors::service::run(ctx, config, map)
        },
    },
    ServiceEntry {
        name: "executive",
        summary: "executive: the mission's goals, their plans, behaviors and outcomes",
        check: |spec, _| strata_executive::service::check_config(spec).map(|_| ()),
        run: strata_executive::service::run,
    },
    ServiceEntry {
        name: "recorder",
        summary: "recorder: chosen topics into an MCAP file, with their Foxglove view (strata record)",
        check: |spec, _| strata_recorder::check_config(spec).map(|_| ()),
        run: strata_recorder::run,
    },
    ServiceEntry {
        name: "replayer",
        summary: "replayer: a recording's topics published on deployment time (strata replay)",
        check: |spec, _| strata_recorder::replay::check_config(spec).map(|_| ()),
        run: strata_recorder::replay::run,
    },
    ServiceEntry {
        name: "bridge",
        summary: "bridge: the robot's topics on Zenoh (strata/<robot_id>/<topic>), latched state for late joiners",
        check: |spec, _| strata_bridge::service::check_config(spec).map(|_| ()),
        run: strata_bridge::service::run,
    },
    ServiceEntry {
        name: "hopper_control",
        summary: "hopper controller at 1 kHz: phase from the sensors, flight leg servo, apex height (Harbick & Sukhatme)",
        check: |spec, _| strata_hopper::check_config(spec).map(|_| ()),
        run: strata_hopper::service::run,
    },
    ServiceEntry {
        name: "camera",
        summary: "synthetic camera: a moving test pattern on `image` (4 MiB RGBA at 30 Hz by default)",
        check: |spec, _| strata_sim::camera::check_config(spec).map(|_| ()),
        run: strata_sim::camera::run,
    },
    ServiceEntry {
        name: "teleop",
        summary: "scripted velocity commands (a square)",
        check: |spec, _| strata_teleop::check_config(spec).map(|_| ()),
        run: strata_teleop::run,
    },
];

/// A world's static obstacles as shapes for the planner's visibility graph: `None` for grid
/// worlds, whose obstacles are cells.
/// A polygon world's straight edges (walls and polygons) for `ekf_lines`; `None` for a grid
/// world, whose lines come from its cells.
pub(crate) fn polygon_edges(
    world: &strata_core::world::World,
) -> Option<Vec<strata_localization::service::Edge>> {
    if world.grid.is_some() {
        return None;
    }
    Some(
        world
            .edges()
            .into_iter()
            .map(|(a, b)| ((a.x_m, a.y_m), (b.x_m, b.y_m)))
            .collect(),
    )
}

pub(crate) fn shape_map(
    world: &strata_core::world::World,
) -> Option<strata_planner::service::ShapeMap> {
    if world.grid.is_some() {
        return None;
    }
    let (lo, hi) = world.bounds()?;
    Some(strata_planner::service::ShapeMap {
        bounds: ((lo.x_m, lo.y_m), (hi.x_m, hi.y_m)),
        polygons: world
            .polygons
            .iter()
            .map(|p| p.iter().map(|q| (q.x_m, q.y_m)).collect())
            .collect(),
        circles: world
            .circles
            .iter()
            .map(|c| ((c.x_m, c.y_m), c.radius_m))
            .collect(),
    })
}

/// The world a planner or behaviors process names as its static map (`None`: none named).
/// Checking loads it; only running rasterises it.
fn static_world(
    spec: &ProcessSpec,
    map: Option<&std::path::Path>,
) -> Result<Option<strata_core::world::World>, FileError> {
    map.map(|path| strata_core::world::load(&spec.resolve(path)))
        .transpose()
}

/// Loads the static map a planner or behaviors process names and checks that it rasterises at
/// `resolution_m` (the config key `key`) within the map size bound.
fn static_map(
    spec: &ProcessSpec,
    map: Option<&std::path::Path>,
    resolution_m: f64,
    key: &str,
) -> Result<Option<strata_core::world::World>, FileError> {
    let world = static_world(spec, map)?;
    if let Some(w) = &world {
        w.raster_size(resolution_m)
            .map_err(|m| size_error(spec, map, key, &m))?;
    }
    Ok(world)
}

/// `world` as the process's occupancy grid.
fn raster(
    spec: &ProcessSpec,
    world: Option<&strata_core::world::World>,
    resolution_m: f64,
    key: &str,
) -> Result<Option<strata_core::grid::OccupancyGrid>, FileError> {
    match world {
        None => Ok(None),
        Some(w) => w
            .rasterize(resolution_m)
            .map_err(|m| size_error(spec, None, key, &m)),
    }
}

fn size_error(
    spec: &ProcessSpec,
    map: Option<&std::path::Path>,
    key: &str,
    message: &str,
) -> FileError {
    let world = map
        .map(|m| format!(" of {}", spec.resolve(m).display()))
        .unwrap_or_default();
    spec.config_error(format!("the map{world} is too large: {message}"))
        .at_key(format!("{}.{key}", spec.config_key))
}

/// `strata check MANIFEST`: loads the manifest, checks it and everything it references, and
/// says what it starts.
pub fn check_command(path: &std::path::Path) -> anyhow::Result<std::process::ExitCode> {
    let m = Manifest::load(path)?;
    check_manifest(&m)?;
    println!(
        "{}: ok — deployment `{}`, {} processes in start order: {}",
        path.display(),
        m.name,
        m.processes.len(),
        m.processes
            .iter()
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(std::process::ExitCode::SUCCESS)
}

/// `strata services`: the table, one line each.
pub fn list() {
    for s in SERVICES {
        println!("{:<10} {}", s.name, s.summary);
    }
}

/// `strata service NAME`: runs one service in this process, its context from the environment
/// `strata up` gave it, until its loop ends.
pub fn run_service(name: &str) -> anyhow::Result<std::process::ExitCode> {
    let entry = find(name).ok_or_else(|| anyhow::anyhow!("unknown service `{name}`"))?;
    strata_runtime::signals::install()?;
    let ctx = ProcessContext::from_env()?;
    let span = tracing::info_span!("service", name = %ctx.process.name);
    let _guard = span.enter();
    (entry.run)(ctx)?;
    tracing::info!("stopped");
    Ok(std::process::ExitCode::SUCCESS)
}

/// The service named `name`.
pub fn find(name: &str) -> Option<&'static ServiceEntry> {
    SERVICES.iter().find(|s| s.name == name)
}

/// Checks that every process names a known service with a valid configuration.
pub fn check_manifest(manifest: &Manifest) -> Result<(), FileError> {
    for p in &manifest.processes {
        let Some(service) = find(&p.service) else {
            let known: Vec<_> = SERVICES.iter().map(|s| s.name).collect();
            return Err(FileError::new(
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
    // The supervisor's own settings beyond what the manifest's schema checks.
    strata_supervisor::replan::ReplanConfig::from_table(
        &manifest.path,
        manifest.supervisor.replan.as_ref(),
    )?;
    check_pose_publishers(manifest)?;
    check_margins(manifest)?;
    check_car_axles(manifest)?;
    check_goals(manifest)
}

/// A car-like base's odometry is of the guide point half the axle distance ahead of the rear
/// axle its encoders ride: motion control must use the simulated car's axle distance.
fn check_car_axles(manifest: &Manifest) -> Result<(), FileError> {
    let find = |service: &str| manifest.processes.iter().find(|p| p.service == service);
    let (Some(sim), Some(motion)) = (find("sim"), find("motion")) else {
        return Ok(());
    };
    let (sim_config, _) = strata_sim::check_config(sim)?;
    let (motion_config, _) = strata_motion::check_config(motion, &manifest.robot)?;
    if sim_config.plant != strata_sim::PlantKind::Car
        || motion_config.drive != strata_motion::service::Drive::Car
    {
        return Ok(());
    }
    let (simulated, used) = (
        sim_config.car.axle_distance_m,
        motion_config.axle_distance_m,
    );
    if (simulated - used).abs() > 1e-9 {
        let mut e = FileError::new(
            &motion.config_source,
            format!(
                "axle_distance_m {used} differs from the simulated car's {simulated} \
                 (sim's car.axle_distance_m): the odometry would place base_link wrongly"
            ),
        )
        .at_key(format!("{}.axle_distance_m", motion.config_key));
        e.line = motion.config_line;
        return Err(e);
    }
    Ok(())
}

/// The mission's goals lie on the planner's map, on free cells: the rule the bridge applies to
/// remote goals, here at check time (at run time such a goal would only abort `invalid_goal`).
fn check_goals(manifest: &Manifest) -> Result<(), FileError> {
    let find = |service: &str| manifest.processes.iter().find(|p| p.service == service);
    let (Some(executive), Some(planner)) = (find("executive"), find("planner")) else {
        return Ok(());
    };
    let goals = strata_executive::service::check_config(executive)?.goals;
    if goals.is_empty() {
        return Ok(());
    }
    let config = strata_planner::service::check_config(planner)?;
    let world = static_world(planner, config.map.as_deref())?;
    let Some(grid) = raster(planner, world.as_ref(), config.resolution_m, "resolution_m")? else {
        return Ok(());
    };
    let map = config
        .map
        .as_deref()
        .map(|m| planner.resolve(m).display().to_string())
        .unwrap_or_default();
    for (k, g) in goals.iter().enumerate() {
        let problem = match grid.cell(g.x_m, g.y_m) {
            None => Some("outside the map"),
            Some((c, r)) if grid.blocked[r * grid.width + c] => Some("inside an obstacle"),
            Some(_) => None,
        };
        if let Some(problem) = problem {
            return Err(executive
                .config_error(format!(
                    "goal {} at ({}, {}) is {problem} of the planner's map {map}",
                    k + 1,
                    g.x_m,
                    g.y_m
                ))
                .at_key(format!("{}.goals[{k}]", executive.config_key)));
        }
    }
    Ok(())
}

/// `pose` has one publisher: a simulator's oracle or a localization process, never both.
fn check_pose_publishers(manifest: &Manifest) -> Result<(), FileError> {
    let Some(localizer) = manifest
        .processes
        .iter()
        .find(|p| p.service == "localization")
    else {
        return Ok(());
    };
    for p in manifest.processes.iter().filter(|p| p.service == "sim") {
        let (config, _) = strata_sim::check_config(p)?;
        if config.pose_source == strata_sim::PoseSource::Oracle
            && config.plant != strata_sim::PlantKind::Hopper
        {
            return Err(p
                .config_error(format!(
                    "sim publishes the oracle pose but process `{}` localizes: set \
                     pose_source = \"none\" (pose has one publisher)",
                    localizer.name
                ))
                .at_key(format!("{}.pose_source", p.config_key)));
        }
    }
    Ok(())
}

/// The planner's paths keep behaviors' safety margin wherever the map leaves room: its lethal
/// inflation (beyond the footprint) plus the clearance its smoothing keeps must cover the
/// margin. Narrower passages the footprint fits through are still planned through, and
/// behaviors take them slowly.
fn check_margins(manifest: &Manifest) -> Result<(), FileError> {
    let find = |service: &str| manifest.processes.iter().find(|p| p.service == service);
    let (Some(planner), Some(behaviors)) = (find("planner"), find("behaviors")) else {
        return Ok(());
    };
    let config = strata_planner::service::check_config(planner)?;
    let kept = config.inflation_margin_m + config.smoothing_clearance_m;
    let margin =
        strata_behaviors::service::check_config(behaviors, &manifest.robot)?.safety_margin_m;
    if kept + 1e-9 < margin {
        let mut e = FileError::new(
            &planner.config_source,
            format!(
                "inflation_margin_m {} + smoothing_clearance_m {} = {kept} is smaller than \
                 behaviors' safety_margin_m {margin}: paths would run closer to obstacles than \
                 behaviors keep where there is room",
                config.inflation_margin_m, config.smoothing_clearance_m
            ),
        )
        .at_key(format!("{}.smoothing_clearance_m", planner.config_key));
        e.line = planner.config_line;
        return Err(e);
    }
    Ok(())
}

/// The topics a service publishes that a recording can stand in for (`strata replay
/// --replace`); `None` for a name that is no service.
pub fn published_by(service: &str) -> Option<&'static [&'static str]> {
    Some(match service {
        "sim" => &[
            "wheel_state",
            "scan",
            "pose",
            "ground_truth",
            "bumper",
            "hopper_sensors",
            "hopper_state",
        ],
        "motion" => &["wheel_cmd", "odom", "car_drive", "estop_state"],
        "planner" => &["path", "map"],
        "localization" => &["pose"],
        "behaviors" => &[
            "cmd_vel",
            "car_cmd",
            "behavior_status",
            "tracked_obstacles",
            "local_trajectory",
        ],
        "executive" => &[
            "behavior_cmd",
            "mission_status",
            "goal_history",
            "goal_verdict",
        ],
        "hopper_control" => &["hopper_cmd", "hopper_status", "job_done"],
        "teleop" => &["cmd_vel"],
        "camera" => &["image"],
        "bridge" | "recorder" | "replayer" => &[],
        _ => return None,
    })
}
