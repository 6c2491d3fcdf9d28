//! The NF1 wavefront (docs/planning.md): breadth-first from the goal over free cells with
//! 4-connectivity; the path descends the values. [`weighted_wavefront`] is the same navigation
//! function with each step weighted by the cell it enters (the costmap's clearance costs, as
//! A* weighs them): with no costs it gives NF1's values. Pure.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use crate::grid::{Cell, Grid};

/// NF1 values: `Some(steps to the goal)` for reachable free cells.
pub fn wavefront(grid: &Grid, goal: Cell) -> Vec<Option<u32>> {
    let (w, h) = (grid.width(), grid.height());
    let mut value = vec![None; w * h];
    if !grid.passable(goal) {
        return value;
    }
    let mut queue = VecDeque::new();
    value[goal.1 * w + goal.0] = Some(0);
    queue.push_back(goal);
    while let Some((x, y)) = queue.pop_front() {
        let v = value[y * w + x].unwrap_or(0);
        for (dx, dy) in [(0i64, -1i64), (1, 0), (0, 1), (-1, 0)] {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                continue;
            }
            let n = (nx as usize, ny as usize);
            if grid.passable(n) && value[n.1 * w + n.0].is_none() {
                value[n.1 * w + n.0] = Some(v + 1);
                queue.push_back(n);
            }
        }
    }
    value
}

/// The 4-connected neighbours of `c` on `grid`, north, east, south, west.
fn neighbours(grid: &Grid, (x, y): Cell) -> impl Iterator<Item = Cell> + '_ {
    [(0i64, -1i64), (1, 0), (0, 1), (-1, 0)]
        .into_iter()
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            (nx >= 0 && ny >= 0 && (nx as usize) < grid.width() && (ny as usize) < grid.height())
                .then_some((nx as usize, ny as usize))
        })
}

/// The navigation function with weighted steps: Dijkstra's algorithm from the goal over the
/// passable cells, 4-connected, a step into cell `m` costing `1 + costs[m]` (`costs` ≥ 0, one
/// per cell; `None`: all zero, and the values are [`wavefront`]'s). Unreachable cells get
/// infinity. A cost-free grid's values are whole numbers, exactly NF1's.
pub fn weighted_wavefront(grid: &Grid, costs: Option<&[f64]>, goal: Cell) -> Vec<f64> {
    let w = grid.width();
    let mut value = vec![f64::INFINITY; w * grid.height()];
    if !grid.passable(goal) {
        return value;
    }
    let mut open = BinaryHeap::new();
    value[goal.1 * w + goal.0] = 0.0;
    open.push(Reverse((0u64, goal.1 * w + goal.0)));
    while let Some(Reverse((bits, i))) = open.pop() {
        let v = f64::from_bits(bits);
        if v > value[i] {
            continue;
        }
        for n in neighbours(grid, (i % w, i / w)) {
            let m = n.1 * w + n.0;
            if !grid.passable(n) {
                continue;
            }
            let nv = v + 1.0 + costs.map_or(0.0, |c| c[m].max(0.0));
            if nv < value[m] {
                value[m] = nv;
                // Non-negative floats order as their bits.
                open.push(Reverse((nv.to_bits(), m)));
            }
        }
    }
    value
}

/// Steepest descent from `start` on [`weighted_wavefront`]'s `values`: each step to the
/// lowest neighbour (ties N, E, S, W), which is lower than the cell itself wherever the goal is
/// reachable, so the descent ends at the goal; `None` if the start is unreachable.
pub fn descend_weighted(grid: &Grid, values: &[f64], start: Cell) -> Option<Vec<Cell>> {
    let w = grid.width();
    let mut v = *values.get(start.1 * w + start.0)?;
    if !v.is_finite() {
        return None;
    }
    let mut path = vec![start];
    let mut at = start;
    while v > 0.0 {
        let (next, nv) = neighbours(grid, at)
            .map(|n| (n, values[n.1 * w + n.0]))
            .fold(None, |best: Option<(Cell, f64)>, (n, nv)| match best {
                Some((_, bv)) if bv <= nv => best,
                _ => Some((n, nv)),
            })?;
        if nv >= v {
            return None;
        }
        path.push(next);
        at = next;
        v = nv;
    }
    Some(path)
}

/// Steepest descent from `start` on `values` (tie-break N, E, S, W); `None` if unreachable.
pub fn descend(grid: &Grid, values: &[Option<u32>], start: Cell) -> Option<Vec<Cell>> {
    let w = grid.width();
    let mut v = values.get(start.1 * w + start.0).copied().flatten()?;
    let mut path = vec![start];
    let mut at = start;
    while v > 0 {
        let next = [(0i64, -1i64), (1, 0), (0, 1), (-1, 0)]
            .iter()
            .find_map(|(dx, dy)| {
                let (nx, ny) = (at.0 as i64 + dx, at.1 as i64 + dy);
                if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= grid.height() {
                    return None;
                }
                let n = (nx as usize, ny as usize);
                (values[n.1 * w + n.0] == Some(v - 1)).then_some(n)
            })?;
        path.push(next);
        at = next;
        v -= 1;
    }
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::m1;

    #[test]
    fn the_weighted_wavefront_without_costs_is_nf1_and_with_costs_keeps_off_the_walls() {
        let g = m1();
        let plain = wavefront(&g, (9, 0));
        let weighted = weighted_wavefront(&g, None, (9, 0));
        for (p, q) in plain.iter().zip(&weighted) {
            assert_eq!(p.map(f64::from).unwrap_or(f64::INFINITY), *q);
        }
        let path = descend_weighted(&g, &weighted, (0, 7)).unwrap();
        assert_eq!(path, descend(&g, &plain, (0, 7)).unwrap());
        // A 16 × 5 corridor whose outer rows cost 3 and middle row 0: from one end of the top
        // row to the other end of it, the path steps into the middle row, runs along it and
        // steps back, 2 + 15 + 2 moves, rather than along the costly top row.
        let open = Grid::new(16, 5, vec![true; 80]);
        let costs: Vec<f64> = (0..80)
            .map(|i| if i / 16 == 2 { 0.0 } else { 3.0 })
            .collect();
        let values = weighted_wavefront(&open, Some(&costs), (15, 0));
        let path = descend_weighted(&open, &values, (0, 0)).unwrap();
        assert_eq!((path[0], *path.last().unwrap()), ((0, 0), (15, 0)));
        assert_eq!(path.len(), 20, "{path:?}");
        assert_eq!(path.iter().filter(|c| c.1 == 2).count(), 16, "{path:?}");
        // From the goal: into (15, 1) 4, (15, 2) 1, the middle row's other 15 cells 15, (0, 1)
        // 4 and the start 4: 28, against 15 × 4 = 60 along the top row.
        assert_eq!(values[0], 28.0);
        // Unreachable cells stay infinite and give no path.
        let walled = crate::grid::Grid::from_rows(&["..#..", "..#.."]);
        let v = weighted_wavefront(&walled, None, (0, 0));
        assert!(v[4].is_infinite());
        assert!(descend_weighted(&walled, &v, (4, 1)).is_none());
    }

    #[test]
    fn case_m1_wavefront() {
        let g = m1();
        let values = wavefront(&g, (9, 0));
        let row = |y: usize| -> Vec<Option<u32>> { values[y * 10..(y + 1) * 10].to_vec() };
        let expect = |r: [i32; 10]| -> Vec<Option<u32>> {
            r.iter().map(|&v| (v >= 0).then_some(v as u32)).collect()
        };
        assert_eq!(row(0), expect([9, 8, 7, 6, 5, 4, 3, 2, 1, 0]));
        assert_eq!(row(2), expect([11, 10, 9, -1, -1, -1, -1, 4, 3, 2]));
        assert_eq!(row(7), expect([16, 15, 14, 13, 12, 11, 10, 9, 8, 7]));
        let path = descend(&g, &values, (0, 7)).unwrap();
        assert_eq!(path.len(), 17, "16 moves");
        // Tie-break N first: straight up column 0, then along row 0.
        assert_eq!(path[7], (0, 0));
        assert_eq!(*path.last().unwrap(), (9, 0));
        let inflated = g.inflated(1.0);
        let v = wavefront(&inflated, (9, 0));
        assert_eq!(v[7 * 10], Some(16));
    }

    #[test]
    fn unreachable_cells_have_no_value() {
        let g = crate::grid::Grid::from_rows(&["..#..", "..#.."]);
        let v = wavefront(&g, (0, 0));
        assert_eq!(v[4], None);
        assert!(descend(&g, &v, (4, 1)).is_none());
    }
}
