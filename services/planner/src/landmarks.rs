//! Differential heuristics: a lower bound on grid distance from a few landmarks' exact
//! distances, computed once per map (Goldberg & Harrelson 2005, "Computing the shortest path:
//! A* search meets graph theory", the ALT bound; Sturtevant, Felner, Barrer, Schaeffer &
//! Burch 2009, "Memory-based heuristics for explicit state spaces", on grid maps). Pure.
//!
//! For a landmark `L` with exact distances `d_L`, the triangle inequality gives
//! `d(n, g) ≥ |d_L(g) − d_L(n)|` for every pair of cells, so the largest such difference over
//! the landmarks (and the octile distance) is an admissible and consistent heuristic. On open
//! maps the octile distance is already close; in a maze, where the path winds far from the
//! straight line, the landmarks' bound is what keeps a search from flooding the map.
//!
//! Blocking cells only lengthens distances, so the bound stays valid on any grid that blocks
//! at least what the landmarks' grid blocked ([`Landmarks::valid_for`]); a grid that frees a
//! cell needs new landmarks. Cells the landmarks cannot reach are in another component: when
//! one end of a query is reachable from a landmark and the other is not, there is no path.
//!
//! The rules are [`crate::astar`]'s: 8-connected, step cost 1 / √2, no corner cutting.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::astar::octile;
use crate::grid::{Cell, Grid};

/// Exact distances from `k` landmarks to every cell of one grid.
#[derive(Debug, Clone)]
pub struct Landmarks {
    width: usize,
    /// The landmarks, in the order they were picked.
    cells: Vec<Cell>,
    /// Per cell (row-major), the distance from each landmark (`k` values side by side, so a
    /// lookup touches one cache line); infinite where a landmark cannot reach.
    distances: Vec<f64>,
    /// The grid the distances were computed on.
    base: Vec<bool>,
}

impl Landmarks {
    /// `k` landmarks picked farthest first (Goldberg & Harrelson's "farthest" selection) in
    /// the grid's largest connected region: the first is the cell farthest from a cell of it,
    /// each next one the cell farthest from those picked so far. Costs `k + 1` Dijkstra runs
    /// over the map. Fewer are picked when the region has fewer cells; none on a grid with no
    /// free cell. Queries in smaller regions get the octile distance alone.
    pub fn new(grid: &Grid, k: usize) -> Self {
        let n = grid.cells().len();
        let mut cells = Vec::with_capacity(k);
        let mut columns: Vec<Vec<f64>> = Vec::with_capacity(k);
        if let Some(seed) = largest_region_cell(grid).filter(|_| k > 0) {
            let seed = (seed % grid.width(), seed / grid.width());
            // The nearest landmark's distance, per cell: the next one is where it is largest.
            let mut nearest = distances(grid, seed);
            while cells.len() < k {
                let Some(far) = farthest(&nearest) else { break };
                let cell = (far % grid.width(), far / grid.width());
                if cells.contains(&cell) {
                    break;
                }
                let d = distances(grid, cell);
                if cells.is_empty() {
                    nearest.clone_from(&d);
                } else {
                    for (m, &x) in nearest.iter_mut().zip(&d) {
                        *m = m.min(x);
                    }
                }
                cells.push(cell);
                columns.push(d);
            }
        }
        let k = cells.len();
        let mut interleaved = vec![0.0; n * k];
        for (i, column) in columns.iter().enumerate() {
            for (c, &d) in column.iter().enumerate() {
                interleaved[c * k + i] = d;
            }
        }
        Self {
            width: grid.width(),
            cells,
            distances: interleaved,
            base: grid.cells().to_vec(),
        }
    }

    /// The landmarks.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Memory held by the distance table, in bytes.
    pub fn table_bytes(&self) -> usize {
        std::mem::size_of_val(self.distances.as_slice())
    }

    /// Whether the bound holds on `grid`: the same size, and every cell free there was free on
    /// the landmarks' grid.
    pub fn valid_for(&self, grid: &Grid) -> bool {
        grid.width() == self.width && self.covers(grid.cells())
    }

    /// Whether every cell free in `cells` (row-major, this grid's size) was free on the
    /// landmarks' grid.
    pub(crate) fn covers(&self, cells: &[bool]) -> bool {
        cells.len() == self.base.len()
            && cells
                .iter()
                .zip(&self.base)
                .all(|(&now, &then)| then || !now)
    }

    /// A lower bound on the distance between cells `a` and `b` (row-major indices): the
    /// landmarks' bound, or infinite when exactly one of them is reachable from some landmark
    /// (they are in different components).
    #[inline]
    pub fn bound(&self, a: usize, b: usize) -> f64 {
        let k = self.cells.len();
        let (da, db) = (
            &self.distances[a * k..(a + 1) * k],
            &self.distances[b * k..(b + 1) * k],
        );
        let mut h: f64 = 0.0;
        for (&x, &y) in da.iter().zip(db) {
            if x.is_finite() && y.is_finite() {
                h = h.max((x - y).abs());
            } else if x.is_finite() != y.is_finite() {
                return f64::INFINITY;
            }
        }
        h
    }

    /// The heuristic from cell `a` to cell `b`: the larger of the octile distance and
    /// [`Landmarks::bound`].
    #[inline]
    pub fn heuristic(&self, a: Cell, b: Cell) -> f64 {
        let index = |(x, y): Cell| y * self.width + x;
        octile(a, b).max(self.bound(index(a), index(b)))
    }
}

/// A cell of the grid's largest connected region (the first in row-major order), if any.
/// Without corner cutting a diagonal step needs both cells beside it, so regions are those of
/// the 4-neighbourhood.
fn largest_region_cell(grid: &Grid) -> Option<usize> {
    let w = grid.width();
    let cells = grid.cells();
    let mut seen = vec![false; cells.len()];
    let mut stack = Vec::new();
    let mut best: Option<(usize, usize)> = None;
    for first in 0..cells.len() {
        if !cells[first] || seen[first] {
            continue;
        }
        seen[first] = true;
        stack.push((first % w, first / w));
        let mut size = 0;
        while let Some(c) = stack.pop() {
            size += 1;
            for n in grid.neighbours4(c) {
                if grid.passable(n) && !seen[n.1 * w + n.0] {
                    seen[n.1 * w + n.0] = true;
                    stack.push(n);
                }
            }
        }
        if best.is_none_or(|(_, s)| size > s) {
            best = Some((first, size));
        }
    }
    best.map(|(c, _)| c)
}

/// The index of the largest finite value, if any.
fn farthest(values: &[f64]) -> Option<usize> {
    values
        .iter()
        .enumerate()
        .filter(|(_, d)| d.is_finite() && **d > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

/// Exact distances from `from` to every cell (infinite where unreachable or blocked):
/// Dijkstra under [`crate::astar`]'s rules.
pub fn distances(grid: &Grid, from: Cell) -> Vec<f64> {
    let w = grid.width();
    let mut dist = vec![f64::INFINITY; grid.cells().len()];
    if !grid.passable(from) {
        return dist;
    }
    let mut heap = BinaryHeap::new();
    dist[from.1 * w + from.0] = 0.0;
    heap.push(Reverse((0.0f64.to_bits(), from)));
    while let Some(Reverse((bits, here))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > dist[here.1 * w + here.0] {
            continue;
        }
        for step in grid.steps(here) {
            let (m, nd) = (step.to.1 * w + step.to.0, d + step.length);
            if nd < dist[m] {
                dist[m] = nd;
                heap.push(Reverse((nd.to_bits(), step.to)));
            }
        }
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;
    use proptest::prelude::*;

    #[test]
    fn distances_on_m1_match_a_star() {
        let g = crate::m1();
        let d = distances(&g, (0, 7));
        // docs/planning.md's M1 case: S = (0, 7) to G = (9, 0) is 14.242641.
        assert!((d[9] - 14.242641).abs() < 1e-6, "{}", d[9]);
        assert_eq!(d[7 * 10], 0.0);
        assert!(d[2 * 10 + 3].is_infinite(), "a wall cell");
    }

    #[test]
    fn in_a_corridor_the_bound_is_exact_and_the_octile_distance_is_not() {
        // A serpentine: from the top-left to the bottom-left the way runs the whole width
        // twice (8 + 2 + 8 + 2), while the octile distance is 4.
        let g = Grid::from_rows(&[
            ".........",
            "########.",
            ".........",
            ".########",
            ".........",
        ]);
        let l = Landmarks::new(&g, 2);
        assert_eq!(l.cells().len(), 2);
        let (a, b) = ((0, 0), (0, 4));
        let exact = AStar::new(&g).search(&g, a, b).unwrap().length;
        assert_eq!(exact, 20.0);
        assert_eq!(octile(a, b), 4.0);
        assert_eq!(
            l.heuristic(a, b),
            20.0,
            "an end of the corridor is a landmark"
        );
    }

    #[test]
    fn different_components_are_told_apart_and_blocking_keeps_the_bound_valid() {
        // The right region is the larger: the landmark is there, though the left comes first.
        let g = Grid::from_rows(&["..#....", "..#...."]);
        let l = Landmarks::new(&g, 1);
        assert!(l.cells()[0].0 > 2, "{:?}", l.cells());
        let (near, far) = ((5, 0), (1, 0));
        assert!(l.heuristic(near, far).is_infinite());
        assert_eq!(l.heuristic(far, far), 0.0);
        let mut blocked = g.cells().to_vec();
        blocked[1] = false;
        assert_eq!(
            l.heuristic((0, 0), (1, 0)),
            1.0,
            "no landmark there: octile"
        );
        assert!(l.valid_for(&Grid::new(7, 2, blocked)));
        assert!(
            !l.valid_for(&Grid::new(7, 2, vec![true; 14])),
            "the wall is gone"
        );
        assert!(Landmarks::new(&Grid::new(2, 1, vec![false; 2]), 4)
            .cells()
            .is_empty());
    }

    fn random_grid() -> impl Strategy<Value = (Grid, Cell, Cell, usize)> {
        (2usize..20, 2usize..20, 0.5f64..0.95, 1usize..6).prop_flat_map(|(w, h, p, k)| {
            (
                proptest::collection::vec(proptest::bool::weighted(p), w * h),
                (0..w, 0..h),
                (0..w, 0..h),
            )
                .prop_map(move |(cells, s, t)| (Grid::new(w, h, cells), s, t, k))
        })
    }

    proptest! {
        /// Never above the true distance (infinite only with no path), and consistent: across
        /// a step it changes by at most the step's length.
        #[test]
        fn admissible_and_consistent((g, s, t, k) in random_grid()) {
            let l = Landmarks::new(&g, k);
            if g.passable(s) && g.passable(t) {
                let h = l.heuristic(s, t);
                if let Some(p) = AStar::new(&g).search(&g, s, t) {
                    prop_assert!(h <= p.length + 1e-9, "{} above {}", h, p.length);
                }
                let to_t = distances(&g, t);
                for (c, &d) in to_t.iter().enumerate() {
                    let cell = (c % g.width(), c / g.width());
                    if d.is_finite() {
                        prop_assert!(l.heuristic(cell, t) <= d + 1e-9);
                        for (dx, dy) in [(1isize, 0isize), (0, 1), (1, 1), (1, -1)] {
                            let (x, y) = (cell.0 as isize + dx, cell.1 as isize + dy);
                            if x < 0 || y < 0 || !g.passable((x as usize, y as usize)) {
                                continue;
                            }
                            let m = (x as usize, y as usize);
                            let step = octile(cell, m);
                            if step > 1.0 && !(g.passable((m.0, cell.1)) && g.passable((cell.0, m.1))) {
                                continue;
                            }
                            let (hc, hm) = (l.heuristic(cell, t), l.heuristic(m, t));
                            prop_assert!((hc - hm).abs() <= step + 1e-9, "{} to {}", hc, hm);
                        }
                    }
                }
            }
        }
    }
}
