//! A* on a grid: 8-connected, step cost 1 / √2, octile heuristic, no corner cutting
//! (docs/planning.md). Pure.
//!
//! [`AStar`] keeps its buffers between queries and resets them by generation stamps, so a query
//! costs only what it explores.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Cell, Grid};

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// A path and its length.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    /// Cells from start to goal, both included.
    pub cells: Vec<Cell>,
    /// Sum of step costs.
    pub length: f64,
    /// Nodes expanded.
    pub expanded: usize,
}

/// Why a bounded search gave no path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SearchError {
    /// Every reachable cell was explored: there is no path (or an end is blocked).
    #[error("no path")]
    NoPath,
    /// The expansion budget ran out first. Searches are bounded by work, not by a clock, so the
    /// same request always gets the same answer.
    #[error("expansion budget exhausted")]
    BudgetExhausted,
}

/// The length of a chain of 8-connected steps: 1 straight, √2 diagonal, summed in path order.
pub fn cells_length(cells: &[Cell]) -> f64 {
    cells
        .windows(2)
        .map(|p| {
            if p[0].0 != p[1].0 && p[0].1 != p[1].1 {
                SQRT2
            } else {
                1.0
            }
        })
        .sum()
}

/// Octile distance.
pub fn octile(a: Cell, b: Cell) -> f64 {
    let dx = a.0.abs_diff(b.0) as f64;
    let dy = a.1.abs_diff(b.1) as f64;
    (dx + dy) + (SQRT2 - 2.0) * dx.min(dy)
}

/// A reusable A* search over one grid.
#[derive(Debug, Clone)]
pub struct AStar {
    width: usize,
    height: usize,
    g: Vec<f64>,
    parent: Vec<u32>,
    seen: Vec<u32>,
    closed: Vec<u32>,
    generation: u32,
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

/// Orders non-negative floats by their bits (monotonic for non-negative finite values).
fn key(f: f64) -> u64 {
    f.to_bits()
}

impl AStar {
    /// Buffers for grids of `grid`'s size.
    pub fn new(grid: &Grid) -> Self {
        let n = grid.width() * grid.height();
        Self {
            width: grid.width(),
            height: grid.height(),
            g: vec![f64::INFINITY; n],
            parent: vec![u32::MAX; n],
            seen: vec![0; n],
            closed: vec![0; n],
            generation: 0,
            heap: BinaryHeap::new(),
        }
    }

    /// The shortest path from `start` to `goal`, or `None` when there is none (or either end is
    /// blocked).
    pub fn search(&mut self, grid: &Grid, start: Cell, goal: Cell) -> Option<GridPath> {
        self.search_with_costs(grid, None, start, goal)
    }

    /// The cheapest path when entering cell `m` costs its step length times `1 + costs[m]`
    /// (`costs` ≥ 0, one per cell, e.g. [`crate::costmap::Costmap::clearance_costs`] scaled by a
    /// weight). The octile heuristic stays admissible, so the result is optimal for that cost;
    /// [`GridPath::length`] is still the geometric length of the cells.
    pub fn search_with_costs(
        &mut self,
        grid: &Grid,
        costs: Option<&[f64]>,
        start: Cell,
        goal: Cell,
    ) -> Option<GridPath> {
        self.search_bounded(grid, costs, start, goal, usize::MAX)
            .ok()
    }

    /// [`AStar::search_with_costs`] that expands at most `max_expansions` cells.
    pub fn search_bounded(
        &mut self,
        grid: &Grid,
        costs: Option<&[f64]>,
        start: Cell,
        goal: Cell,
        max_expansions: usize,
    ) -> Result<GridPath, SearchError> {
        if let Some(c) = costs {
            assert_eq!(c.len(), grid.cells().len(), "one cost per cell");
        }
        assert_eq!(
            (grid.width(), grid.height()),
            (self.width, self.height),
            "grid size changed"
        );
        if !grid.passable(start) || !grid.passable(goal) {
            return Err(SearchError::NoPath);
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.seen.fill(0);
            self.closed.fill(0);
            self.generation = 1;
        }
        let gen = self.generation;
        let w = self.width;
        let cells = grid.cells();
        let idx = |(x, y): Cell| (y * w + x) as u32;
        let s = idx(start);
        let t = idx(goal);
        self.heap.clear();
        self.g[s as usize] = 0.0;
        self.seen[s as usize] = gen;
        self.parent[s as usize] = u32::MAX;
        self.heap.push(Reverse((key(octile(start, goal)), s)));
        let mut expanded = 0;
        while let Some(Reverse((_, n))) = self.heap.pop() {
            let ni = n as usize;
            if self.closed[ni] == gen {
                continue;
            }
            if expanded == max_expansions {
                return Err(SearchError::BudgetExhausted);
            }
            self.closed[ni] = gen;
            expanded += 1;
            if n == t {
                return Ok(self.path(n, expanded, start));
            }
            let (x, y) = (ni % w, ni / w);
            let gn = self.g[ni];
            let free = |xx: usize, yy: usize| cells[yy * w + xx];
            let left = x > 0 && free(x - 1, y);
            let right = x + 1 < w && free(x + 1, y);
            let up = y > 0 && free(x, y - 1);
            let down = y + 1 < self.height && free(x, y + 1);
            let relax = |m: usize, cost: f64, this: &mut Self| {
                if this.closed[m] == gen {
                    return;
                }
                let ng = gn + cost * (1.0 + costs.map_or(0.0, |c| c[m]));
                if this.seen[m] != gen || ng < this.g[m] {
                    this.seen[m] = gen;
                    this.g[m] = ng;
                    this.parent[m] = n;
                    let h = octile((m % w, m / w), goal);
                    this.heap.push(Reverse((key(ng + h), m as u32)));
                }
            };
            if left {
                relax(ni - 1, 1.0, self);
            }
            if right {
                relax(ni + 1, 1.0, self);
            }
            if up {
                relax(ni - w, 1.0, self);
            }
            if down {
                relax(ni + w, 1.0, self);
            }
            // Diagonals only when both orthogonal neighbours are free (no corner cutting).
            if left && up && free(x - 1, y - 1) {
                relax(ni - w - 1, SQRT2, self);
            }
            if right && up && free(x + 1, y - 1) {
                relax(ni - w + 1, SQRT2, self);
            }
            if left && down && free(x - 1, y + 1) {
                relax(ni + w - 1, SQRT2, self);
            }
            if right && down && free(x + 1, y + 1) {
                relax(ni + w + 1, SQRT2, self);
            }
        }
        Err(SearchError::NoPath)
    }

    fn path(&self, goal: u32, expanded: usize, start: Cell) -> GridPath {
        let w = self.width;
        let mut cells = Vec::new();
        let mut n = goal;
        while n != u32::MAX {
            cells.push((n as usize % w, n as usize / w));
            n = self.parent[n as usize];
        }
        cells.reverse();
        debug_assert_eq!(cells.first(), Some(&start));
        // The length from the cell sequence (the same sum of 1 and √2 as g, in path order).
        let length = cells_length(&cells);
        GridPath {
            cells,
            length,
            expanded,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn clearance_costs_push_the_path_away_from_walls() {
        // A 9-row room with a wall on row 0: the cheap path keeps off it.
        let mut rows = vec!["#################"];
        rows.extend(std::iter::repeat_n(".................", 8));
        let g = Grid::from_rows(&rows);
        let costs: Vec<f64> = (0..g.height())
            .flat_map(|y| std::iter::repeat_n(if y <= 3 { 2.0 } else { 0.0 }, g.width()))
            .collect();
        let mut a = AStar::new(&g);
        let plain = a.search(&g, (0, 1), (16, 1)).unwrap();
        let kept = a
            .search_with_costs(&g, Some(&costs), (0, 1), (16, 1))
            .unwrap();
        assert!((plain.length - 16.0).abs() < 1e-9);
        assert!(kept.length > plain.length, "detours: {}", kept.length);
        let off_wall = kept.cells.iter().filter(|c| c.1 >= 4).count();
        assert!(
            off_wall > 8,
            "most of the path leaves the costly rows: {off_wall}"
        );
    }

    fn random_grid() -> impl Strategy<Value = Grid> {
        (3usize..20, 3usize..20).prop_flat_map(|(w, h)| {
            proptest::collection::vec(proptest::bool::weighted(0.75), w * h)
                .prop_map(move |cells| Grid::new(w, h, cells))
        })
    }

    proptest! {
        #[test]
        fn paths_are_valid_and_no_shorter_than_octile(g in random_grid()) {
            let mut a = AStar::new(&g);
            let (s, t) = ((0, 0), (g.width() - 1, g.height() - 1));
            if let Some(p) = a.search(&g, s, t) {
                prop_assert!(p.length + 1e-9 >= octile(s, t));
                for w in p.cells.windows(2) {
                    prop_assert!(g.passable(w[0]) && g.passable(w[1]));
                    let (dx, dy) = (w[0].0.abs_diff(w[1].0), w[0].1.abs_diff(w[1].1));
                    prop_assert!(dx <= 1 && dy <= 1 && dx + dy > 0);
                    if dx == 1 && dy == 1 {
                        prop_assert!(g.passable((w[1].0, w[0].1)) && g.passable((w[0].0, w[1].1)));
                    }
                }
            }
        }
    }
}
