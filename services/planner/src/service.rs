//! The planner process: answers `plan` requests on its costmap and publishes every new path
//! (latched) on `path` and the planning grid on `map`.
//!
//! [`EpisodicPlanner`] (in `crate::episodic`) is the pure part; [`run`] wires it to iceoryx2.

use std::time::Duration;

use strata_core::grid::OccupancyGrid;
use strata_interfaces::catalogue::{
    LOCALIZATION_STATUS, MAP, PATH, PLAN, POSE, SCAN, TRACKED_OBSTACLES,
};
use strata_interfaces::check::Check;
use strata_interfaces::msg::{
    LocalizationState, LocalizationStatus, Path, PlanFailure, PlanRequest, PlanResponse,
    PlannerKind, Pose2D, TrackedObstacles,
};
use strata_runtime::clock::Stopwatch;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Publisher, Wake};

pub use crate::episodic::{Config, EpisodicPlanner, ShapeMap};

/// Parses and validates a planner process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(|c: &Config| c.validate())
}

/// Runs the planner process with its checked `config` on the static `map` (and, for polygon
/// worlds, its `shapes`) until SIGTERM.
pub fn run(
    ctx: ProcessContext,
    config: Config,
    map: OccupancyGrid,
    shapes: Option<ShapeMap>,
) -> anyhow::Result<()> {
    let robot = *ctx.robot();
    let observe = config.observe_obstacles;
    if config.default_kind() == PlannerKind::VisibilityGraph && shapes.is_none() {
        anyhow::bail!(
            "planner `visibility_graph` needs a polygon world; {} is a grid",
            config
                .map
                .as_deref()
                .unwrap_or(std::path::Path::new("?"))
                .display()
        );
    }
    let default_planner = config.default_kind();
    let mut planner = EpisodicPlanner::new(config, robot.footprint_radius_m, &map);
    if let Some(shapes) = shapes {
        planner = planner.with_shapes(shapes);
    }
    let node = ctx.node()?;
    let server = node.server(PLAN)?;
    let path_pub = node.publisher(PATH)?;
    let map_pub = node.slice_publisher(MAP)?;
    let scans = node.subscriber(SCAN)?;
    let poses = node.subscriber(POSE)?;
    let tracked = node.subscriber(TRACKED_OBSTACLES)?;
    let localization = node.subscriber(LOCALIZATION_STATUS)?;
    let mut marks = Marks {
        marking: true,
        forgot: false,
    };
    let mut people: Vec<(f64, f64, f64)> = Vec::new();
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.add_input(&server, None);
    exec.add_input(&scans, None);
    // Every 100 ms: a subscriber that joined since (a restarted behaviors) gets the latched
    // path; the map goes out at most once a second, when it changed.
    exec.tick_every(Duration::from_millis(100));
    let mut pose: Option<Pose2D> = None;
    // Each scan is placed with the pose of its stamp, not the latest.
    let mut history = strata_core::pose_history::PoseHistory::new(64);
    let mut map_dirty = true;
    let mut next_map_ns = 0u64;
    let (w, h) = planner.size();
    tracing::info!(
        width = w,
        height = h,
        resolution_m = planner.frame().resolution_m,
        planner = %default_planner,
        "planner ready"
    );
    exec.run(|wake| {
        match wake {
            Wake::Data { .. } => {
                while let Ok(Some(p)) = poses.receive() {
                    match p.check() {
                        Ok(()) => history.push(p.header.stamp_ns, p.pose),
                        Err(e) => node.reject(POSE.name, &e),
                    }
                }
                if let Some((_, latest)) = history.latest() {
                    pose = Some(latest);
                }
                if let Some(t) = tracked.latest_checked(&node) {
                    people = people_of(&t);
                }
                if let Some(s) = localization.latest_checked(&node) {
                    map_dirty |= marks.follow(&s, &mut planner);
                }
                if let Some(scan) = scans.latest_checked(&node) {
                    if let (true, true, Some(p)) = (observe, marks.marking, pose) {
                        let then = history.at(scan.header.stamp_ns).unwrap_or(p);
                        planner.observe_around(&scan, robot.laser_mount.in_map(then), &people);
                        map_dirty = true;
                    }
                }
                let served = server.serve(|req| plan_one(&mut planner, req, &path_pub));
                if let Err(e) = served {
                    tracing::warn!(error = %e, "plan requests not served");
                }
            }
            Wake::Tick { now_ns } => {
                path_pub.update_connections();
                if map_dirty && now_ns >= next_map_ns {
                    map_dirty = false;
                    next_map_ns = now_ns + 1_000_000_000;
                    let (info, bytes) = planner.map_message();
                    if let Err(e) = map_pub.publish(info, &bytes) {
                        tracing::warn!(error = %e, "map not published");
                    }
                }
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

/// Whether scans mark the costmap: not while localization is degraded or lost (none publishes
/// its status beside an oracle pose), since a wrong pose would draw walls where there are none.
struct Marks {
    marking: bool,
    /// Whether the laser's marks were forgotten for the current loss.
    forgot: bool,
}

impl Marks {
    /// Follows the localizer's state; true when the costmap changed.
    fn follow(&mut self, s: &LocalizationStatus, planner: &mut EpisodicPlanner) -> bool {
        let trusted = s.state.get().is_ok_and(LocalizationState::marks_map);
        if trusted != self.marking {
            tracing::info!(
                state = ?s.state.get(),
                marking = trusted,
                "costmap marking follows localization"
            );
            self.marking = trusted;
        }
        // Lost: the last scans marked before it may have been placed on a wrong pose; forget
        // the laser's marks (fresh scans mark again once localized).
        let lost = s.state.get() == Ok(LocalizationState::Lost);
        if lost && !self.forgot {
            let cells = planner.forget_observed();
            tracing::info!(cells, "localization lost: laser marks forgotten");
            self.forgot = true;
            return true;
        }
        if !lost {
            self.forgot = false;
        }
        false
    }
}

/// The people among the tracked obstacles: position and radius.
fn people_of(t: &TrackedObstacles) -> Vec<(f64, f64, f64)> {
    t.obstacles
        .as_slice()
        .unwrap_or_default()
        .iter()
        .filter(|o| o.person.get() == Ok(true))
        .map(|o| (o.position.x_m, o.position.y_m, o.radius_m))
        .collect()
}

/// Answers one plan request, timed, and publishes the path when there is one.
fn plan_one(
    planner: &mut EpisodicPlanner,
    req: &PlanRequest,
    path_pub: &Publisher<Path>,
) -> PlanResponse {
    let watch = Stopwatch::start();
    let path = planner.plan(req);
    let compute_us = watch.elapsed().as_micros() as u64;
    match path.failure.get() {
        Ok(PlanFailure::None) => {
            tracing::info!(
                goal_id = path.goal_id,
                plan_id = path.plan_id,
                length_m = path.length_m,
                points = path.points.raw_len(),
                compute_us,
                reason = ?req.reason.get(),
                "planned"
            );
            if let Err(e) = path_pub.publish(path) {
                tracing::warn!(error = %e, "path not published");
            }
        }
        other => tracing::warn!(goal_id = path.goal_id, failure = ?other, "no plan"),
    }
    PlanResponse {
        compute_us,
        path,
        ..Default::default()
    }
}
