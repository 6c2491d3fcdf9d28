//! `strata plan` (Moving AI scenarios with the grid A*) and `strata bench planner` (our A*
//! against the `pathfinding` crate's on the same grid and rules).

use std::path::PathBuf;

use anyhow::bail;
use ordered_float::OrderedFloat;
use strata_planner::astar::{octile, AStar};
use strata_planner::grid::Grid;
use strata_planner::movingai::{self, Scenario};
use strata_runtime::clock::monotonic_ns;

use crate::bench_ipc::percentile;

/// Options of `strata plan` and `strata bench planner`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanOptions {
    /// A Moving AI `.map` file.
    #[arg(long)]
    pub map: PathBuf,
    /// Its `.scen` scenario file.
    #[arg(long)]
    pub scen: PathBuf,
    /// One JSON object per line.
    #[arg(long)]
    pub json: bool,
}

fn load(options: &PlanOptions) -> anyhow::Result<(Grid, Vec<Scenario>)> {
    let grid = movingai::load_map(&options.map)?;
    let scen = movingai::load_scenarios(&options.scen, &grid)?;
    if scen.is_empty() {
        bail!("{} holds no scenarios", options.scen.display());
    }
    Ok((grid, scen))
}

/// `strata plan`: every scenario; fails when a length differs from the optimum.
pub fn plan(options: &PlanOptions) -> anyhow::Result<bool> {
    let (grid, scen) = load(options)?;
    let mut astar = AStar::new(&grid);
    let mut n_wrong = 0;
    for s in &scen {
        let t0 = monotonic_ns();
        let path = astar.search(&grid, s.start, s.goal);
        let micros = (monotonic_ns() - t0) as f64 / 1000.0;
        let length = path.as_ref().map(|p| p.length);
        let ok = length.is_some_and(|l| movingai::matches(l, s.optimal));
        if !ok {
            n_wrong += 1;
        }
        if options.json {
            println!(
                "{}",
                serde_json::json!({"index": s.index, "expected": s.optimal, "length": length, "micros": micros})
            );
        } else {
            println!(
                "{:>5} ({:>3},{:>3}) -> ({:>3},{:>3})  expected {:>12.6}  length {:>12}  {:>9.1} us{}",
                s.index,
                s.start.0,
                s.start.1,
                s.goal.0,
                s.goal.1,
                s.optimal,
                length.map_or("no path".to_string(), |l| format!("{l:.6}")),
                micros,
                if ok { "" } else { "  MISMATCH" }
            );
        }
    }
    if !options.json {
        println!("{} scenarios, {} mismatches", scen.len(), n_wrong);
    }
    Ok(n_wrong == 0)
}

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// The `pathfinding` crate's A* under the same rules (8-connected, no corner cutting, octile).
fn reference_astar(grid: &Grid, start: (usize, usize), goal: (usize, usize)) -> Option<f64> {
    let (w, h) = (grid.width(), grid.height());
    let successors = |&(x, y): &(usize, usize)| {
        let mut out: Vec<((usize, usize), OrderedFloat<f64>)> = Vec::with_capacity(8);
        let free = |xx: usize, yy: usize| grid.passable((xx, yy));
        let left = x > 0 && free(x - 1, y);
        let right = x + 1 < w && free(x + 1, y);
        let up = y > 0 && free(x, y - 1);
        let down = y + 1 < h && free(x, y + 1);
        if left {
            out.push(((x - 1, y), OrderedFloat(1.0)));
        }
        if right {
            out.push(((x + 1, y), OrderedFloat(1.0)));
        }
        if up {
            out.push(((x, y - 1), OrderedFloat(1.0)));
        }
        if down {
            out.push(((x, y + 1), OrderedFloat(1.0)));
        }
        if left && up && free(x - 1, y - 1) {
            out.push(((x - 1, y - 1), OrderedFloat(SQRT2)));
        }
        if right && up && free(x + 1, y - 1) {
            out.push(((x + 1, y - 1), OrderedFloat(SQRT2)));
        }
        if left && down && free(x - 1, y + 1) {
            out.push(((x - 1, y + 1), OrderedFloat(SQRT2)));
        }
        if right && down && free(x + 1, y + 1) {
            out.push(((x + 1, y + 1), OrderedFloat(SQRT2)));
        }
        out
    };
    if !grid.passable(start) || !grid.passable(goal) {
        return None;
    }
    pathfinding::directed::astar::astar(
        &start,
        successors,
        |&c| OrderedFloat(octile(c, goal)),
        |&c| c == goal,
    )
    .map(|(_, cost)| cost.0)
}

/// `strata bench planner`.
pub fn bench(options: &PlanOptions) -> anyhow::Result<()> {
    let (grid, scen) = load(options)?;
    let mut astar = AStar::new(&grid);
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let mut n_disagree = 0;
    // Interleave the two implementations query by query so machine noise hits both alike.
    for s in &scen {
        let t0 = monotonic_ns();
        let a = astar.search(&grid, s.start, s.goal).map(|p| p.length);
        let t1 = monotonic_ns();
        let b = reference_astar(&grid, s.start, s.goal);
        let t2 = monotonic_ns();
        ours.push((t1 - t0) as f64 / 1000.0);
        theirs.push((t2 - t1) as f64 / 1000.0);
        let same = match (a, b) {
            (Some(x), Some(y)) => (x - y).abs() < 1e-9,
            (None, None) => true,
            _ => false,
        };
        if !same || !a.is_some_and(|l| movingai::matches(l, s.optimal)) {
            n_disagree += 1;
        }
    }
    ours.sort_by(|a, b| a.total_cmp(b));
    theirs.sort_by(|a, b| a.total_cmp(b));
    let rows = [("strata", &ours), ("pathfinding", &theirs)];
    for (name, times) in rows {
        let (p50, p99) = (percentile(times, 50.0), percentile(times, 99.0));
        if options.json {
            println!(
                "{}",
                serde_json::json!({"impl": name, "p50_us": p50, "p99_us": p99, "queries": times.len()})
            );
        } else {
            println!(
                "{name:<12} p50 {p50:>10.1} us   p99 {p99:>10.1} us   ({} queries)",
                times.len()
            );
        }
    }
    if !options.json {
        println!(
            "speed-up at p50: {:.2}x; lengths {}",
            percentile(&theirs, 50.0) / percentile(&ours, 50.0),
            if n_disagree == 0 {
                "identical and optimal".to_string()
            } else {
                format!("differ in {n_disagree} queries")
            }
        );
    }
    if n_disagree > 0 {
        bail!("{n_disagree} queries disagree with each other or with the published optimum");
    }
    Ok(())
}
