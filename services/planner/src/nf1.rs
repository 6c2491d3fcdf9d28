//! The NF1 wavefront (docs/planning.md) from the goal over free cells with 4-connectivity, each
//! step weighted by the cell it enters (the costmap's clearance costs, as A* weighs them); with
//! no costs its values are NF1's, steps to the goal. The path descends the values. Pure.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Cell, Grid};

/// The navigation function with weighted steps: Dijkstra's algorithm from the goal over the
/// passable cells, 4-connected, a step into cell `m` costing `1 + costs[m]` (`costs` ≥ 0, one
/// per cell; `None`: all zero, and the values are NF1's, whole numbers of steps). Unreachable
/// cells get infinity.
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
        for n in grid.neighbours4((i % w, i / w)) {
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
        let (next, nv) = grid
            .neighbours4(at)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::m1;

    #[test]
    fn with_costs_the_wavefront_keeps_the_path_off_the_costly_cells() {
        // Without costs, NF1's values: case_m1_wavefront. A 16 × 5 corridor whose outer rows cost 3 and middle row 0: from one end of the top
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
    }

    #[test]
    fn case_m1_wavefront() {
        let g = m1();
        let values = weighted_wavefront(&g, None, (9, 0));
        let row = |y: usize| -> Vec<f64> { values[y * 10..(y + 1) * 10].to_vec() };
        let expect = |r: [i32; 10]| -> Vec<f64> {
            r.iter()
                .map(|&v| if v >= 0 { f64::from(v) } else { f64::INFINITY })
                .collect()
        };
        assert_eq!(row(0), expect([9, 8, 7, 6, 5, 4, 3, 2, 1, 0]));
        assert_eq!(row(2), expect([11, 10, 9, -1, -1, -1, -1, 4, 3, 2]));
        assert_eq!(row(7), expect([16, 15, 14, 13, 12, 11, 10, 9, 8, 7]));
        let path = descend_weighted(&g, &values, (0, 7)).unwrap();
        assert_eq!(path.len(), 17, "16 moves");
        // Tie-break N first: straight up column 0, then along row 0.
        assert_eq!(path[7], (0, 0));
        assert_eq!(*path.last().unwrap(), (9, 0));
        let inflated = g.inflated(1.0);
        let v = weighted_wavefront(&inflated, None, (9, 0));
        assert_eq!(v[7 * 10], 16.0);
    }

    #[test]
    fn unreachable_cells_have_no_value() {
        let g = crate::grid::Grid::from_rows(&["..#..", "..#.."]);
        let v = weighted_wavefront(&g, None, (0, 0));
        assert!(v[4].is_infinite());
        assert!(descend_weighted(&g, &v, (4, 1)).is_none());
    }
}
