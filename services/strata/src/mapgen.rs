//! `strata map generate`: seeded grid maps in the Moving AI format, of the families its
//! benchmarks hold that the repository has no published map of (mazes of a corridor width,
//! rooms, street blocks), with scenario files whose optimal lengths come from an independent
//! solver (the `pathfinding` crate's Dijkstra, under the benchmarks' rules: 8-connected, 1 and
//! √2, no corner cutting).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use ordered_float::OrderedFloat;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use strata_planner::grid::Grid;

/// A map family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// A perfect maze (one way between any two places) of corridors `--corridor` cells wide,
    /// walls one cell thick (Moving AI's `maze512-W`).
    Maze,
    /// Square rooms `--corridor` cells across, walls one cell thick, doors between neighbours
    /// (Moving AI's `NNroom`).
    Rooms,
    /// City blocks of buildings between streets (a stand-in for Moving AI's street maps, which
    /// come from OpenStreetMap and are not in this repository).
    Streets,
}

/// Options of `strata map generate`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The family.
    #[arg(long, value_enum)]
    pub kind: Kind,
    /// Width and height, cells.
    #[arg(long, default_value_t = 512)]
    pub size: usize,
    /// Corridor width (maze) or room side (rooms), cells; ignored for streets.
    #[arg(long, default_value_t = 8)]
    pub corridor: usize,
    /// Seed: the same seed gives the same map and scenarios.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scenarios to write.
    #[arg(long, default_value_t = 100)]
    pub scenarios: usize,
    /// The `.map` file to write; the scenarios go beside it, in `<file>.scen`.
    #[arg(long)]
    pub out: PathBuf,
}

/// A map under construction: `true` is free.
struct Canvas {
    size: usize,
    free: Vec<bool>,
}

impl Canvas {
    fn new(size: usize, free: bool) -> Self {
        Self {
            size,
            free: vec![free; size * size],
        }
    }

    /// Sets the rectangle `[x0, x1) × [y0, y1)` (clipped to the map).
    fn fill(&mut self, (x0, y0): (usize, usize), (x1, y1): (usize, usize), free: bool) {
        for y in y0.min(self.size)..y1.min(self.size) {
            for x in x0.min(self.size)..x1.min(self.size) {
                self.free[y * self.size + x] = free;
            }
        }
    }
}

/// A random spanning tree of the `n` × `n` lattice, grown depth first from (0, 0): its edges
/// (from, to) in the order it grew.
fn spanning_tree(n: usize, rng: &mut StdRng) -> Vec<((usize, usize), (usize, usize))> {
    let mut edges = Vec::with_capacity((n * n).saturating_sub(1));
    if n == 0 {
        return edges;
    }
    let mut visited = vec![false; n * n];
    let mut stack = vec![(0usize, 0usize)];
    visited[0] = true;
    while let Some(&(i, j)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if i > 0 && !visited[j * n + i - 1] {
            next.push((i - 1, j));
        }
        if i + 1 < n && !visited[j * n + i + 1] {
            next.push((i + 1, j));
        }
        if j > 0 && !visited[(j - 1) * n + i] {
            next.push((i, j - 1));
        }
        if j + 1 < n && !visited[(j + 1) * n + i] {
            next.push((i, j + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (a, b) = next[rng.random_range(0..next.len())];
        visited[b * n + a] = true;
        edges.push(((i, j), (a, b)));
        stack.push((a, b));
    }
    edges
}

/// A perfect maze: a depth-first spanning tree over a lattice of `w`-wide cells at pitch w + 1.
fn maze(size: usize, w: usize, rng: &mut StdRng) -> Canvas {
    let mut c = Canvas::new(size, false);
    let pitch = w + 1;
    let n = (size.saturating_sub(1)) / pitch;
    let origin = |i: usize| 1 + i * pitch;
    c.fill((origin(0), origin(0)), (origin(0) + w, origin(0) + w), true);
    for ((i, j), (a, b)) in spanning_tree(n, rng) {
        // Open the cell and the wall between.
        let (x0, y0) = (origin(i.min(a)), origin(j.min(b)));
        let (x1, y1) = (origin(i.max(a)) + w, origin(j.max(b)) + w);
        c.fill((x0, y0), (x1, y1), true);
    }
    c
}

/// Rooms of side `r` on a lattice at pitch r + 1, walls one cell thick: every pair of
/// neighbours gets a door (one cell to a third of the side wide) with probability 0.6, and a
/// random spanning tree of doors keeps every room reachable.
fn rooms(size: usize, r: usize, rng: &mut StdRng) -> Canvas {
    let mut c = Canvas::new(size, false);
    let pitch = r + 1;
    let n = (size - 1) / pitch;
    let origin = |i: usize| 1 + i * pitch;
    for j in 0..n {
        for i in 0..n {
            c.fill((origin(i), origin(j)), (origin(i) + r, origin(j) + r), true);
        }
    }
    let tree: std::collections::BTreeSet<_> = spanning_tree(n, rng)
        .into_iter()
        .map(|(p, q)| (p.min(q), p.max(q)))
        .collect();
    for j in 0..n {
        for i in 0..n {
            for (a, b) in [(i + 1, j), (i, j + 1)] {
                if a >= n || b >= n {
                    continue;
                }
                if !(tree.contains(&((i, j), (a, b))) || rng.random_bool(0.6)) {
                    continue;
                }
                let door = rng.random_range(1..=(r / 3).max(1));
                let at = rng.random_range(0..=r - door);
                if a > i {
                    // The wall column right of room i.
                    let (x, y) = (origin(i) + r, origin(j) + at);
                    c.fill((x, y), (x + 1, y + door), true);
                } else {
                    let (x, y) = (origin(i) + at, origin(j) + r);
                    c.fill((x, y), (x + door, y + 1), true);
                }
            }
        }
    }
    c
}

/// Blocks between streets 2–6 cells wide, each block holding one to four buildings.
fn streets(size: usize, rng: &mut StdRng) -> Canvas {
    let mut c = Canvas::new(size, true);
    let cuts = |rng: &mut StdRng| {
        let mut v = Vec::new();
        let mut k = rng.random_range(2..8);
        while k < size {
            let street = rng.random_range(2..=6);
            let block = rng.random_range(12..48);
            v.push((k, (k + block).min(size)));
            k += block + street;
        }
        v
    };
    let (cols, rows) = (cuts(rng), cuts(rng));
    for &(x0, x1) in &cols {
        for &(y0, y1) in &rows {
            // Split the block in two either way, and leave a yard or an alley here and there.
            let mx = rng.random_range(x0..=x1);
            let my = rng.random_range(y0..=y1);
            for (bx, by) in [
                ((x0, mx), (y0, my)),
                ((mx, x1), (y0, my)),
                ((x0, mx), (my, y1)),
                ((mx, x1), (my, y1)),
            ] {
                if rng.random_bool(0.8) && bx.1 > bx.0 + 1 && by.1 > by.0 + 1 {
                    c.fill((bx.0, by.0), (bx.1 - 1, by.1 - 1), false);
                }
            }
        }
    }
    c
}

/// The optimal length from `start` to `goal`, by the `pathfinding` crate's Dijkstra under the
/// benchmarks' rules, or `None`.
pub fn dijkstra_length(grid: &Grid, start: (usize, usize), goal: (usize, usize)) -> Option<f64> {
    let successors = |&(x, y): &(usize, usize)| crate::plan::moves(grid, (x, y));
    pathfinding::directed::dijkstra::dijkstra(&start, successors, |&c| c == goal)
        .map(|(_, cost): (_, OrderedFloat<f64>)| cost.0)
}

/// The map's text in the Moving AI format.
fn map_text(c: &Canvas) -> String {
    let mut s = format!("type octile\nheight {0}\nwidth {0}\nmap\n", c.size);
    for row in c.free.chunks(c.size) {
        s.extend(row.iter().map(|&f| if f { '.' } else { '@' }));
        s.push('\n');
    }
    s
}

/// Generates the map of `options` and its scenarios: random pairs of free cells joined by a
/// path, bucketed by length as Moving AI does (bucket = ⌊length / 4⌋).
pub fn generate(options: &Options) -> anyhow::Result<(String, String)> {
    if options.size < 16 {
        bail!("--size must be at least 16 cells (got {})", options.size);
    }
    if options.corridor == 0 || options.corridor * 2 + 3 > options.size {
        bail!(
            "--corridor must be between 1 and {} for a map of {} cells",
            (options.size - 3) / 2,
            options.size
        );
    }
    let mut rng = StdRng::seed_from_u64(options.seed);
    let canvas = match options.kind {
        Kind::Maze => maze(options.size, options.corridor, &mut rng),
        Kind::Rooms => rooms(options.size, options.corridor, &mut rng),
        Kind::Streets => streets(options.size, &mut rng),
    };
    let text = map_text(&canvas);
    let grid = Grid::new(canvas.size, canvas.size, canvas.free.clone());
    let free: Vec<(usize, usize)> = (0..canvas.free.len())
        .filter(|&i| canvas.free[i])
        .map(|i| (i % canvas.size, i / canvas.size))
        .collect();
    if free.len() < 2 {
        bail!("the generated map has fewer than two free cells");
    }
    let name = options
        .out
        .file_name()
        .and_then(|n| n.to_str())
        .context("--out must name a file")?;
    let mut scen = String::from("version 1\n");
    let mut found = Vec::new();
    let mut tries = 0;
    while found.len() < options.scenarios {
        tries += 1;
        if tries > options.scenarios * 20 + 100 {
            bail!("found only {} connected pairs of cells", found.len());
        }
        let s = free[rng.random_range(0..free.len())];
        let g = free[rng.random_range(0..free.len())];
        if let Some(length) = dijkstra_length(&grid, s, g) {
            found.push((s, g, length));
        }
    }
    found.sort_by(|a, b| a.2.total_cmp(&b.2));
    for (s, g, length) in found {
        let _ = writeln!(
            scen,
            "{bucket}\t{name}\t{size}\t{size}\t{}\t{}\t{}\t{}\t{length:.8}",
            s.0,
            s.1,
            g.0,
            g.1,
            bucket = (length / 4.0).floor() as u64,
            size = canvas.size,
        );
    }
    Ok((text, scen))
}

/// `strata map generate`: writes the map and `<map>.scen`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let (map, scen) = generate(options)?;
    let scen_path = PathBuf::from(format!("{}.scen", options.out.display()));
    write(&options.out, &map)?;
    write(&scen_path, &scen)?;
    println!(
        "wrote {} and {} ({} scenarios)",
        options.out.display(),
        scen_path.display(),
        options.scenarios
    );
    Ok(())
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_planner::movingai;

    fn options(kind: Kind, corridor: usize) -> Options {
        Options {
            kind,
            size: 64,
            corridor,
            seed: 3,
            scenarios: 12,
            out: PathBuf::from("gen.map"),
        }
    }

    #[test]
    fn generated_maps_read_back_and_their_lengths_are_our_planners_lengths() {
        for (kind, corridor) in [
            (Kind::Maze, 1),
            (Kind::Maze, 4),
            (Kind::Rooms, 8),
            (Kind::Streets, 1),
        ] {
            let o = options(kind, corridor);
            let (map, scen) = generate(&o).unwrap();
            assert_eq!(generate(&o).unwrap(), (map.clone(), scen.clone()), "seeded");
            let grid = movingai::parse_map(Path::new("gen.map"), &map).unwrap();
            let list = movingai::parse_scenarios(Path::new("gen.map.scen"), &scen, &grid).unwrap();
            assert_eq!(list.len(), 12);
            let mut search = strata_planner::search::GridSearch::new(&grid);
            let mut astar = strata_planner::astar::AStar::new(&grid);
            for s in &list {
                let j = search.shortest(&grid, s.start, s.goal).unwrap();
                let a = astar.search(&grid, s.start, s.goal).unwrap();
                assert!(
                    movingai::matches(j.length, s.optimal),
                    "{kind:?}: {s:?} {}",
                    j.length
                );
                assert!(
                    movingai::matches(a.length, s.optimal),
                    "{kind:?}: {s:?} {}",
                    a.length
                );
            }
        }
    }

    #[test]
    fn a_perfect_maze_has_one_way_between_cells() {
        // A spanning tree of 1-wide corridors: free cells = 2 × lattice cells − 1 (each opened
        // wall joins two lattice cells).
        let c = maze(33, 1, &mut StdRng::seed_from_u64(1));
        let n = 32 / 2;
        assert_eq!(c.free.iter().filter(|f| **f).count(), 2 * n * n - 1);
    }

    #[test]
    fn bad_sizes_are_refused() {
        let mut o = options(Kind::Maze, 0);
        assert!(generate(&o).unwrap_err().to_string().contains("--corridor"));
        o.corridor = 40;
        assert!(generate(&o).is_err());
        o.size = 8;
        assert!(generate(&o).unwrap_err().to_string().contains("--size"));
    }
}
