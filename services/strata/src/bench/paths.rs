//! `strata bench paths`: the planner process's planning step on a world, per planner. Random
//! start/goal pairs in the world's free space (a fixed seed, so every run asks the same
//! questions) are planned with each planner the world allows, on the same `EpisodicPlanner` the
//! process runs (static map, inflation, clearance costs, smoothing); each query's compute time,
//! path length and clearance are recorded.

use std::path::PathBuf;
use strata_runtime::clock::Stopwatch;

use anyhow::Context as _;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use strata_interfaces::msg::{PlanFailure, PlanRequest, PlannerKind, Pose2D};
use strata_interfaces::EnumField;
use strata_planner::service::{Config, EpisodicPlanner};

use strata_core::stats::percentile;

/// Options of `strata bench paths`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// A world file (TOML world, Moving AI `.map`).
    #[arg(long)]
    pub world: PathBuf,
    /// Start/goal pairs.
    #[arg(long, default_value_t = 200)]
    pub queries: usize,
    /// Robot footprint radius, metres.
    #[arg(long, default_value_t = 0.25)]
    pub radius_m: f64,
    /// Costmap cell size, metres.
    #[arg(long, default_value_t = 0.05)]
    pub resolution_m: f64,
    /// Seed of the start/goal pairs.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One JSON object per planner.
    #[arg(long)]
    pub json: bool,
}

/// One planner's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
struct Figures {
    planner: &'static str,
    queries: usize,
    found: usize,
    p50_us: f64,
    p99_us: f64,
    /// Mean length over the pairs every planner found a path for.
    mean_length_m: f64,
    /// Over the same pairs, the mean of each path's clearance (the least distance from the
    /// footprint to the world's obstacles along it, leaving out 0.5 m at each end, where the
    /// start and goal set it whatever the planner), metres.
    mean_clearance_m: f64,
    /// The least of those clearances, metres.
    min_clearance_m: f64,
    /// The query whose path has that least clearance: its index, start and goal (x, y metres).
    least_at: Option<Query>,
    /// Why the others failed: start occupied, goal occupied, no path, other.
    failures: [usize; 4],
}

/// One start/goal pair, by its index among the run's queries.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
struct Query {
    index: usize,
    start: (f64, f64),
    goal: (f64, f64),
}

/// Runs `strata bench paths`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    anyhow::ensure!(options.queries > 0, "--queries must be positive");
    anyhow::ensure!(
        options.radius_m.is_finite() && options.radius_m > 0.0,
        "--radius-m must be positive"
    );
    let world = strata_core::world::load(&options.world)
        .with_context(|| format!("loading {}", options.world.display()))?;
    let map = world
        .rasterize(options.resolution_m)
        .map_err(anyhow::Error::msg)?
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{} is open space: nothing to plan on",
                options.world.display()
            )
        })?;
    let config = Config {
        resolution_m: options.resolution_m,
        ..Config::default()
    };
    let mut planner = EpisodicPlanner::new(config, options.radius_m, &map);
    let mut kinds = vec![
        (PlannerKind::AStar, "a_star"),
        (PlannerKind::Nf1, "nf1"),
        (PlannerKind::ThetaStar, "theta_star"),
        (PlannerKind::Voronoi, "voronoi"),
    ];
    if let Some(shapes) = crate::services::shape_map(&world) {
        planner = planner.with_shapes(shapes);
        kinds.push((PlannerKind::VisibilityGraph, "visibility_graph"));
    }
    let pairs = query_pairs(&mut planner, options)?;
    let mut all = Vec::new();
    let mut lengths: Vec<Vec<Option<f64>>> = Vec::new();
    let mut clearances: Vec<Vec<Option<f64>>> = Vec::new();
    for (kind, name) in kinds {
        let (figures, found, clear) =
            one_planner(&mut planner, kind, name, &pairs, &world, options);
        all.push(figures);
        lengths.push(found);
        clearances.push(clear);
    }
    // Lengths compare on the pairs every planner solved.
    let common: Vec<usize> = (0..pairs.len())
        .filter(|&i| lengths.iter().all(|l| l[i].is_some()))
        .collect();
    for ((f, l), c) in all.iter_mut().zip(&lengths).zip(&clearances) {
        let sum: f64 = common.iter().filter_map(|&i| l[i]).sum();
        f.mean_length_m = sum / common.len().max(1) as f64;
        let c: Vec<(usize, f64)> = common
            .iter()
            .filter_map(|&i| c[i].map(|c| (i, c)))
            .collect();
        f.mean_clearance_m = c.iter().map(|&(_, c)| c).sum::<f64>() / c.len().max(1) as f64;
        let least = c.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1));
        f.min_clearance_m = least.map_or(f64::INFINITY, |(_, c)| c);
        f.least_at = least.map(|(i, _)| {
            let (start, goal) = pairs[i];
            Query {
                index: i,
                start: (start.x_m, start.y_m),
                goal: (goal.x_m, goal.y_m),
            }
        });
    }
    if options.json {
        for f in &all {
            println!("{}", serde_json::to_string(f)?);
        }
    } else {
        print_table(options, planner.size(), &all, common.len());
    }
    Ok(())
}

/// The least distance from a footprint of `radius_m` to `world`'s static obstacles along the
/// polyline `points`, leaving out 0.5 m at each end: measured every centimetre of arc length
/// from 0.5 m on and at 0.5 m before the end, so that where the measure starts and ends does
/// not depend on where the path's corners fall. `None` for a path too short to have a middle.
fn clearance(
    world: &strata_core::world::World,
    points: &[strata_interfaces::msg::Point2D],
    radius_m: f64,
) -> Option<f64> {
    const END_M: f64 = 0.5;
    const STEP_M: f64 = 0.01;
    let lengths: Vec<f64> = points
        .windows(2)
        .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
        .collect();
    let total: f64 = lengths.iter().sum();
    let (from, to) = (END_M, total - END_M);
    if to.is_nan() || to < from {
        return None;
    }
    let n = ((to - from) / STEP_M).ceil() as usize;
    let mut least = f64::INFINITY;
    // The segment the next arc length falls in, and the arc length at its start.
    let (mut segment, mut start) = (0, 0.0);
    for k in 0..=n {
        let s = (from + k as f64 * STEP_M).min(to);
        while segment + 1 < lengths.len() && start + lengths[segment] < s {
            start += lengths[segment];
            segment += 1;
        }
        let (a, b) = (points[segment], points[segment + 1]);
        let t = if lengths[segment] > 0.0 {
            ((s - start) / lengths[segment]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p = strata_interfaces::msg::Point2D {
            x_m: a.x_m + (b.x_m - a.x_m) * t,
            y_m: a.y_m + (b.y_m - a.y_m) * t,
        };
        least = least.min(world.static_distance(p) - radius_m);
    }
    Some(least)
}

/// `--queries` pairs of free cells' centres (free after inflation), seeded, far enough apart
/// (1 m) to need a plan.
fn query_pairs(
    planner: &mut EpisodicPlanner,
    options: &Options,
) -> anyhow::Result<Vec<(Pose2D, Pose2D)>> {
    let free = planner.planning_grid();
    let frame = planner.frame();
    let (w, h) = planner.size();
    let mut rng = StdRng::seed_from_u64(options.seed);
    let mut pick = || loop {
        let (c, r) = (rng.random_range(0..w), rng.random_range(0..h));
        if free.passable((c, r)) {
            return Pose2D {
                x_m: frame.origin_x_m + (c as f64 + 0.5) * frame.resolution_m,
                y_m: frame.origin_y_m + (r as f64 + 0.5) * frame.resolution_m,
                theta_rad: 0.0,
            };
        }
    };
    anyhow::ensure!(
        free.cells().iter().any(|&p| p),
        "{} has no free cell for a {} m robot",
        options.world.display(),
        options.radius_m
    );
    let mut pairs = Vec::with_capacity(options.queries);
    while pairs.len() < options.queries {
        let (a, b) = (pick(), pick());
        if (a.x_m - b.x_m).hypot(a.y_m - b.y_m) >= 1.0 {
            pairs.push((a, b));
        }
    }
    Ok(pairs)
}

/// One planner over every pair: its figures (lengths and clearances filled in later, over the
/// pairs every planner solved), and each pair's length and clearance where it found a path.
fn one_planner(
    planner: &mut EpisodicPlanner,
    kind: PlannerKind,
    name: &'static str,
    pairs: &[(Pose2D, Pose2D)],
    world: &strata_core::world::World,
    options: &Options,
) -> (Figures, Vec<Option<f64>>, Vec<Option<f64>>) {
    let mut times = Vec::with_capacity(pairs.len());
    let mut found = Vec::with_capacity(pairs.len());
    let mut clear = Vec::with_capacity(pairs.len());
    let mut failures = [0; 4];
    for (i, &(start, goal)) in pairs.iter().enumerate() {
        let request = PlanRequest {
            goal_id: i as u64 + 1,
            start,
            goal,
            planner: EnumField::new(kind),
            ..Default::default()
        };
        let watch = Stopwatch::start();
        let path = planner.plan(&request);
        times.push(watch.elapsed().as_secs_f64() * 1e6);
        let failure = path.failure.get();
        found.push((failure == Ok(PlanFailure::None)).then_some(path.length_m));
        clear.push(
            (failure == Ok(PlanFailure::None))
                .then(|| {
                    path.points
                        .as_slice()
                        .ok()
                        .and_then(|p| clearance(world, p, options.radius_m))
                })
                .flatten(),
        );
        match failure {
            Ok(PlanFailure::None) => {}
            Ok(PlanFailure::StartOccupied) => failures[0] += 1,
            Ok(PlanFailure::GoalOccupied) => failures[1] += 1,
            Ok(PlanFailure::NoPath) => failures[2] += 1,
            _ => failures[3] += 1,
        }
    }
    times.sort_by(f64::total_cmp);
    let figures = Figures {
        planner: name,
        queries: pairs.len(),
        found: found.iter().flatten().count(),
        p50_us: percentile(&times, 50.0),
        p99_us: percentile(&times, 99.0),
        mean_length_m: f64::NAN,
        mean_clearance_m: f64::NAN,
        min_clearance_m: f64::NAN,
        least_at: None,
        failures,
    };
    (figures, found, clear)
}

/// The figures as a table.
fn print_table(options: &Options, (w, h): (usize, usize), all: &[Figures], common: usize) {
    println!(
        "{} ({} × {} cells of {} m), {} queries, robot radius {} m",
        options.world.display(),
        w,
        h,
        options.resolution_m,
        options.queries,
        options.radius_m
    );
    println!(
        "{:<17} {:>6} {:>10} {:>10} {:>10} {:>11} {:>10} {:>8}  failures (start, goal occupied, no path, other)",
        "planner", "found", "p50 µs", "p99 µs", "length m", "clearance m", "least m", "at query"
    );
    for f in all {
        println!(
            "{:<17} {:>6} {:>10.0} {:>10.0} {:>10.2} {:>11.3} {:>10.3} {:>8}  {:?}",
            f.planner,
            f.found,
            f.p50_us,
            f.p99_us,
            f.mean_length_m,
            f.mean_clearance_m,
            f.min_clearance_m,
            f.least_at
                .as_ref()
                .map_or_else(|| "-".to_string(), |q| q.index.to_string()),
            f.failures
        );
    }
    println!(
        "(lengths and clearances: over the {common} pairs every planner solved; clearance leaves out 0.5 m at each end; `--json` gives each least's start and goal)"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_core::world::{Circle, World};
    use strata_interfaces::msg::Point2D;

    fn point(x_m: f64, y_m: f64) -> Point2D {
        Point2D { x_m, y_m }
    }

    #[test]
    fn the_clearance_leaves_out_half_a_metre_at_each_end_wherever_the_corners_are() {
        // A pillar of 0.5 m radius at the origin; a path straight away from it, from its edge
        // out to 3 m. The footprint (0.25 m) is 0.5 − 0.25 = 0.25 m clear 0.5 m from the start.
        let mut world = World::open_space();
        world.circles.push(Circle {
            x_m: 0.0,
            y_m: 0.0,
            radius_m: 0.5,
        });
        let one = clearance(&world, &[point(0.5, 0.0), point(3.0, 0.0)], 0.25).unwrap();
        assert!((one - 0.25).abs() < 1e-9, "{one}");
        // The same line with its corner just short of 0.5 m, and one just past it: the same.
        for corner in [0.995, 1.004, 1.3] {
            let bent = [point(0.5, 0.0), point(corner, 0.0), point(3.0, 0.0)];
            let c = clearance(&world, &bent, 0.25).unwrap();
            assert!(
                (c - one).abs() < 1e-9,
                "corner at {corner}: {c} against {one}"
            );
        }
        // Towards the pillar at the end: the least is 0.5 m before it.
        let back = clearance(&world, &[point(3.0, 0.0), point(0.5, 0.0)], 0.25).unwrap();
        assert!((back - 0.25).abs() < 1e-9, "{back}");
        // Too short to have a middle.
        assert_eq!(
            clearance(&world, &[point(0.5, 0.0), point(1.4, 0.0)], 0.25),
            None
        );
    }
}
