//! Theta* (Nash, Daniel, Koenig & Felner 2007): any-angle A* on the grid. A node's parent may be
//! any earlier node it sees, so the path is a few straight segments between cell centres rather
//! than a staircase. Pure.
//!
//! Line of sight follows the same rules as [`crate::astar`]: every cell a segment passes through
//! must be passable, and a segment through a cell corner needs both cells beside the corner (no
//! corner cutting). A segment's cost is its length through each cell times `1 + costs[cell]`, so
//! clearance costs bend any-angle paths away from obstacles as they bend A*'s.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::astar::SearchError;
use crate::grid::{Cell, Grid, MOVES};

/// An any-angle path.
#[derive(Debug, Clone, PartialEq)]
pub struct AnyAnglePath {
    /// The path's corners: start, turning cells, goal.
    pub cells: Vec<Cell>,
    /// Geometric length through the cell centres, in cells.
    pub length: f64,
    /// Cost (length weighted by `1 + cost` of the cells crossed).
    pub cost: f64,
    /// Nodes expanded.
    pub expanded: usize,
}

/// The cost of the straight segment between the centres of `a` and `b`, or `None` when it is
/// not in sight (it crosses a blocked cell or cuts a blocked corner).
///
/// The cells are walked exactly (integer arithmetic for the crossings), each weighted by the
/// length of the segment inside it.
pub fn segment_cost(grid: &Grid, costs: Option<&[f64]>, a: Cell, b: Cell) -> Option<f64> {
    let cost_of = |c: Cell| costs.map_or(0.0, |k| k[c.1 * grid.width() + c.0]);
    let (dx, dy) = (b.0 as i64 - a.0 as i64, b.1 as i64 - a.1 as i64);
    if !grid.passable(a) {
        return None;
    }
    if dx == 0 && dy == 0 {
        return Some(0.0);
    }
    let (ax, ay) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    let length = (dx as f64).hypot(dy as f64);
    // Crossing k of the vertical cell borders happens at t = (2k + 1) / (2·ax); of the
    // horizontal ones at (2k + 1) / (2·ay). Numerators nx, ny; compare nx·ay with ny·ax.
    let (mut nx, mut ny) = (1i64, 1i64);
    let (mut x, mut y) = (a.0 as i64, a.1 as i64);
    let t_of = |n: i64, d: i64| {
        if d == 0 {
            f64::INFINITY
        } else {
            n as f64 / (2 * d) as f64
        }
    };
    let cell = |x: i64, y: i64| (x as usize, y as usize);
    let mut t = 0.0;
    let mut total = 0.0;
    loop {
        let (tx, ty) = (t_of(nx, ax), t_of(ny, ay));
        let t_next = tx.min(ty).min(1.0);
        total += (t_next - t) * length * (1.0 + cost_of(cell(x, y)));
        t = t_next;
        if (x, y) == (b.0 as i64, b.1 as i64) {
            return Some(total);
        }
        let x_first = ax != 0 && (ay == 0 || nx * ay < ny * ax);
        let y_first = ay != 0 && (ax == 0 || ny * ax < nx * ay);
        if !x_first && !y_first {
            // Through a corner: both cells beside it must be passable.
            if !grid.passable(cell(x + sx, y)) || !grid.passable(cell(x, y + sy)) {
                return None;
            }
            x += sx;
            y += sy;
            nx += 2;
            ny += 2;
        } else if x_first {
            x += sx;
            nx += 2;
        } else {
            y += sy;
            ny += 2;
        }
        if x < 0 || y < 0 || !grid.passable(cell(x, y)) {
            return None;
        }
    }
}

fn euclid(a: Cell, b: Cell) -> f64 {
    (a.0 as f64 - b.0 as f64).hypot(a.1 as f64 - b.1 as f64)
}

/// The cheapest any-angle path from `start` to `goal` that Theta* finds, or `None` when there is
/// none (or either end is blocked). `costs` (≥ 0, one per cell) weights each cell crossed.
///
/// The Euclidean heuristic is admissible for that cost. Theta* is not guaranteed optimal among
/// all any-angle paths; its paths are usually close to the true shortest ones.
pub fn search(grid: &Grid, costs: Option<&[f64]>, start: Cell, goal: Cell) -> Option<AnyAnglePath> {
    search_bounded(grid, costs, start, goal, usize::MAX).ok()
}

/// [`search`] that expands at most `max_expansions` cells.
pub fn search_bounded(
    grid: &Grid,
    costs: Option<&[f64]>,
    start: Cell,
    goal: Cell,
    max_expansions: usize,
) -> Result<AnyAnglePath, SearchError> {
    if let Some(c) = costs {
        assert_eq!(c.len(), grid.cells().len(), "one cost per cell");
    }
    if !grid.passable(start) || !grid.passable(goal) {
        return Err(SearchError::NoPath);
    }
    let (w, h) = (grid.width(), grid.height());
    let n = w * h;
    let idx = |(x, y): Cell| y * w + x;
    let at = |i: usize| (i % w, i / w);
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut heap = BinaryHeap::new();
    let s = idx(start);
    g[s] = 0.0;
    parent[s] = s;
    heap.push(Reverse((euclid(start, goal).to_bits(), s)));
    let mut expanded = 0;
    while let Some(Reverse((_, u))) = heap.pop() {
        if closed[u] {
            continue;
        }
        if expanded == max_expansions {
            return Err(SearchError::BudgetExhausted);
        }
        closed[u] = true;
        expanded += 1;
        let cu = at(u);
        if cu == goal {
            let mut cells = vec![goal];
            let mut i = u;
            while parent[i] != i {
                i = parent[i];
                cells.push(at(i));
            }
            cells.reverse();
            let length = cells.windows(2).map(|p| euclid(p[0], p[1])).sum();
            return Ok(AnyAnglePath {
                cells,
                length,
                cost: g[u],
                expanded,
            });
        }
        let pu = parent[u];
        for (ox, oy) in MOVES {
            let (x, y) = (cu.0 as i64 + ox, cu.1 as i64 + oy);
            if x < 0 || y < 0 || x as usize >= w || y as usize >= h {
                continue;
            }
            let m = (x as usize, y as usize);
            let mi = idx(m);
            if closed[mi] || !grid.passable(m) {
                continue;
            }
            // The neighbour step itself (its corner rule included).
            let Some(step) = segment_cost(grid, costs, cu, m) else {
                continue;
            };
            // Path 2: straight from u's parent, when it sees m.
            let (cand, par) = match segment_cost(grid, costs, at(pu), m) {
                // (Ties within rounding go to the straight line.)
                Some(c) if g[pu] + c <= g[u] + step + 1e-9 => (g[pu] + c, pu),
                _ => (g[u] + step, u),
            };
            if cand < g[mi] {
                g[mi] = cand;
                parent[mi] = par;
                heap.push(Reverse(((cand + euclid(m, goal)).to_bits(), mi)));
            }
        }
    }
    Err(SearchError::NoPath)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;
    use crate::m1;
    use proptest::prelude::*;

    #[test]
    fn open_grid_is_one_straight_segment() {
        let g = Grid::new(12, 6, vec![true; 72]);
        let p = search(&g, None, (0, 0), (9, 3)).unwrap();
        assert_eq!(p.cells, [(0, 0), (9, 3)]);
        assert!((p.length - 90f64.sqrt()).abs() < 1e-12);
        assert!((p.cost - p.length).abs() < 1e-9);
    }

    #[test]
    fn case_m1_theta_star() {
        let g = m1();
        let a = AStar::new(&g).search(&g, (0, 7), (9, 0)).unwrap();
        let t = search(&g, None, (0, 7), (9, 0)).unwrap();
        assert!(
            t.length < a.length - 0.5,
            "theta* {} vs A* {}",
            t.length,
            a.length
        );
        assert!(t.length >= euclid((0, 7), (9, 0)) - 1e-9);
        // Up the left side to above the wall's end, then across: √40 + √50.
        assert_eq!(t.cells, [(0, 7), (2, 1), (9, 0)]);
        assert!((t.length - (40f64.sqrt() + 50f64.sqrt())).abs() < 1e-9);
        for s in t.cells.windows(2) {
            assert!(segment_cost(&g, None, s[0], s[1]).is_some(), "{s:?}");
        }
        assert_eq!(t.cells.first(), Some(&(0, 7)));
        assert_eq!(t.cells.last(), Some(&(9, 0)));
    }

    #[test]
    fn line_of_sight_refuses_blocked_cells_and_cut_corners() {
        // ".#"
        // "#."  — the diagonal between the two free cells cuts two blocked corners.
        let g = Grid::from_rows(&[".#", "#."]);
        assert_eq!(segment_cost(&g, None, (0, 0), (1, 1)), None);
        assert_eq!(search(&g, None, (0, 0), (1, 1)), None);
        let g = Grid::from_rows(&["...", ".#.", "..."]);
        assert_eq!(segment_cost(&g, None, (0, 1), (2, 1)), None);
        assert!(segment_cost(&g, None, (0, 0), (2, 0)).is_some());
        // The diagonal through the blocked centre.
        assert_eq!(segment_cost(&g, None, (0, 0), (2, 2)), None);
    }

    #[test]
    fn segment_cost_weights_the_length_in_each_cell() {
        let g = Grid::new(3, 1, vec![true; 3]);
        let costs = [0.0, 2.0, 0.0];
        // Half of cell 0, all of cell 1, half of cell 2.
        let c = segment_cost(&g, Some(&costs), (0, 0), (2, 0)).unwrap();
        assert!((c - (0.5 + 3.0 + 0.5)).abs() < 1e-12, "{c}");
    }

    #[test]
    fn costs_bend_the_path_away() {
        // A costly band across the middle of an open grid, with a cheap gap at one end.
        let (w, h) = (20, 11);
        let g = Grid::new(w, h, vec![true; w * h]);
        let mut costs = vec![0.0; w * h];
        for x in 0..w - 3 {
            costs[5 * w + x] = 50.0;
        }
        let p = search(&g, Some(&costs), (2, 0), (2, 10)).unwrap();
        assert!(p.cells.iter().any(|c| c.0 >= w - 3), "{:?}", p.cells);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn paths_see_every_corner_and_beat_a_star(
            cells in proptest::collection::vec(proptest::bool::weighted(0.75), 24 * 16)
        ) {
            let mut cells = cells;
            cells[0] = true;
            cells[24 * 16 - 1] = true;
            let g = Grid::new(24, 16, cells);
            let a = AStar::new(&g).search(&g, (0, 0), (23, 15));
            let t = search(&g, None, (0, 0), (23, 15));
            prop_assert_eq!(a.is_some(), t.is_some());
            if let (Some(a), Some(t)) = (a, t) {
                prop_assert!(t.length <= a.length + 1e-9, "{} > {}", t.length, a.length);
                for s in t.cells.windows(2) {
                    prop_assert!(segment_cost(&g, None, s[0], s[1]).is_some());
                }
            }
        }
    }
}
