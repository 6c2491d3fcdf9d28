//! `strata plan` (Moving AI scenarios with the grid A*) and `strata bench planner` (the jump
//! point search and our A* against the `pathfinding` crate's, on the same grids and rules).

use std::path::PathBuf;

use anyhow::bail;
use ordered_float::OrderedFloat;
use strata_planner::astar::{octile, AStar};
use strata_planner::grid::Grid;
use strata_planner::landmarks::Landmarks;
use strata_planner::movingai::{self, Scenario};
use strata_planner::search::GridSearch;
use strata_runtime::clock::monotonic_ns;

use strata_core::stats::percentile;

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

/// The moves from `(x, y)` under the benchmarks' rules (8-connected, 1 and √2, no corner
/// cutting), for the `pathfinding` crate's searches.
pub(crate) fn moves(
    grid: &Grid,
    (x, y): (usize, usize),
) -> Vec<((usize, usize), OrderedFloat<f64>)> {
    let (w, h) = (grid.width(), grid.height());
    let mut out = Vec::with_capacity(8);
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
}

/// The `pathfinding` crate's A* under the same rules (8-connected, no corner cutting, octile).
fn reference_astar(grid: &Grid, start: (usize, usize), goal: (usize, usize)) -> Option<f64> {
    let successors = |&c: &(usize, usize)| moves(grid, c);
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

/// Options of `strata bench planner`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchOptions {
    /// One Moving AI `.map` file; without it, every `.map` in `--dir`.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Its `.scen` file (default: the map's name with `.scen` added).
    #[arg(long)]
    pub scen: Option<PathBuf>,
    /// Folders of maps to run when `--map` is not given (repeatable). Default: Strata's own
    /// generated maps in `data/maps`, and Moving AI's published maps in
    /// `$STRATA_REFERENCE_DATA/movingai` when that variable is set.
    #[arg(long)]
    pub dir: Vec<PathBuf>,
    /// Landmarks for the jump point search's differential heuristic (the `jps_landmarks`
    /// row, computed once per map and timed apart); 0 leaves the row out.
    #[arg(long, default_value_t = 4)]
    pub landmarks: usize,
    /// One JSON object per line: one per map and implementation.
    #[arg(long)]
    pub json: bool,
}

/// The Moving AI family a map belongs to, from its file name.
fn family(name: &str) -> &'static str {
    if name.starts_with("maze") {
        "maze"
    } else if name.contains("room") {
        "rooms"
    } else if name.starts_with("random") {
        "random"
    } else if name.starts_with("streets") {
        "streets"
    } else {
        "game"
    }
}

/// The maps to run: `(map, scen)` pairs.
fn bench_maps(options: &BenchOptions) -> anyhow::Result<Vec<(PathBuf, PathBuf)>> {
    let with_scen = |m: PathBuf| {
        let s = PathBuf::from(format!("{}.scen", m.display()));
        (m, s)
    };
    if let Some(map) = &options.map {
        let (m, s) = with_scen(map.clone());
        return Ok(vec![(m, options.scen.clone().unwrap_or(s))]);
    }
    if options.scen.is_some() {
        bail!("--scen needs --map");
    }
    let dirs = if options.dir.is_empty() {
        let mut dirs = vec![PathBuf::from("data/maps")];
        match crate::reference::dir("movingai") {
            Some(d) => dirs.push(d),
            None => eprintln!(
                "note: {} is not set: Moving AI's published maps (arena2, random512-10-0) are left \
                 out (README, \"Reference data\", says where to get them)",
                crate::reference::VAR
            ),
        }
        dirs
    } else {
        options.dir.clone()
    };
    let mut maps = Vec::new();
    for dir in &dirs {
        let entries = std::fs::read_dir(dir)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
        let mut here: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "map"))
            .collect();
        if here.is_empty() {
            bail!("{} holds no .map files", dir.display());
        }
        here.sort();
        maps.extend(here);
    }
    Ok(maps.into_iter().map(with_scen).collect())
}

/// `strata bench planner`: per map, the jump point search (what the planner uses on a uniform
/// grid), the same with landmarks, our A* and the `pathfinding` crate's A*, query by query
/// interleaved.
pub fn bench(options: &BenchOptions) -> anyhow::Result<()> {
    if options.landmarks > 64 {
        bail!(
            "--landmarks {} is too many: at most 64 (each costs 8 bytes per cell)",
            options.landmarks
        );
    }
    let mut n_disagree = 0;
    for (map, scen_path) in bench_maps(options)? {
        let (grid, scen) = load(&PlanOptions {
            map: map.clone(),
            scen: scen_path,
            json: false,
        })?;
        let name = map
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let mut search = GridSearch::new(&grid);
        // The guided search has its own buffers, its landmarks handed over once.
        let mut guided = None;
        let (mut prepare_ms, mut table_mib) = (0.0, 0.0);
        if options.landmarks > 0 {
            let t_prepare = monotonic_ns();
            let landmarks = Landmarks::new(&grid, options.landmarks);
            prepare_ms = (monotonic_ns() - t_prepare) as f64 / 1e6;
            table_mib = landmarks.table_bytes() as f64 / (1u64 << 20) as f64;
            let mut g = GridSearch::new(&grid);
            g.set_landmarks(Some(landmarks));
            guided = Some(g);
        }
        let mut astar = AStar::new(&grid);
        let (mut jps, mut jps_l, mut ours, mut theirs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // Interleave the implementations query by query so machine noise hits them alike.
        for s in &scen {
            let t0 = monotonic_ns();
            let j = search.shortest(&grid, s.start, s.goal).map(|p| p.length);
            jps.push((monotonic_ns() - t0) as f64 / 1000.0);
            if let Some(guided) = guided.as_mut() {
                let t = monotonic_ns();
                let l = guided.shortest(&grid, s.start, s.goal).map(|p| p.length);
                jps_l.push((monotonic_ns() - t) as f64 / 1000.0);
                if !l.is_some_and(|l| movingai::matches(l, s.optimal)) {
                    n_disagree += 1;
                }
            }
            let t1 = monotonic_ns();
            let a = astar.search(&grid, s.start, s.goal).map(|p| p.length);
            let t2 = monotonic_ns();
            let b = reference_astar(&grid, s.start, s.goal);
            let t3 = monotonic_ns();
            ours.push((t2 - t1) as f64 / 1000.0);
            theirs.push((t3 - t2) as f64 / 1000.0);
            let optimal = |l: Option<f64>| l.is_some_and(|l| movingai::matches(l, s.optimal));
            let agree = match (a, b) {
                (Some(x), Some(y)) => (x - y).abs() < 1e-9,
                _ => false,
            };
            if !(agree && optimal(j) && optimal(a)) {
                n_disagree += 1;
            }
        }
        for v in [&mut jps, &mut jps_l, &mut ours, &mut theirs] {
            v.sort_by(|a, b| a.total_cmp(b));
        }
        let reference_p50 = percentile(&theirs, 50.0);
        let rows = [
            ("jps", &jps),
            ("jps_landmarks", &jps_l),
            ("a_star", &ours),
            ("pathfinding", &theirs),
        ];
        for (implementation, times) in rows {
            if times.is_empty() {
                continue;
            }
            let prepared = (implementation == "jps_landmarks").then_some((prepare_ms, table_mib));
            print_row(
                options,
                &name,
                implementation,
                times,
                reference_p50,
                prepared,
            );
        }
    }
    if !options.json {
        println!(
            "speed-ups are the pathfinding crate's p50 over each; lengths {}",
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

/// One implementation's row of `bench planner` on map `name` (`prepared`: the landmarks'
/// preparation time, ms, and table size, MiB), a JSON line or a table line.
fn print_row(
    options: &BenchOptions,
    name: &str,
    implementation: &str,
    times: &[f64],
    reference_p50: f64,
    prepared: Option<(f64, f64)>,
) {
    let (p50, p99) = (percentile(times, 50.0), percentile(times, 99.0));
    if options.json {
        let mut row = serde_json::json!({
            "map": name, "family": family(name), "impl": implementation,
            "p50_us": p50, "p99_us": p99, "queries": times.len(),
            "speedup_p50": reference_p50 / p50,
        });
        if let Some((prepare_ms, table_mib)) = prepared {
            row["landmarks"] = options.landmarks.into();
            row["prepare_ms"] = prepare_ms.into();
            row["table_mib"] = table_mib.into();
        }
        println!("{row}");
    } else {
        let prepare = if let Some((prepare_ms, table_mib)) = prepared {
            format!(
                "   {} landmarks: {prepare_ms:.0} ms once, {table_mib:.1} MiB",
                options.landmarks
            )
        } else {
            String::new()
        };
        println!(
            "{name:<24} {:<8} {implementation:<14} p50 {p50:>10.1} us   p99 {p99:>10.1} us   {:>6.2}x   ({} queries){prepare}",
            family(name),
            reference_p50 / p50,
            times.len()
        );
    }
}
