//! Path smoothing by line of sight: a grid path becomes the fewest straight segments that stay
//! in free cells, so the followed path is not a staircase. Pure.

use crate::grid::{Cell, Grid};

/// Whether the straight segment between the centres of `a` and `b` crosses only free cells
/// (every cell the segment touches, corners included, must be free).
pub fn line_of_sight(grid: &Grid, a: Cell, b: Cell) -> bool {
    let (x0, y0) = (a.0 as f64 + 0.5, a.1 as f64 + 0.5);
    let (x1, y1) = (b.0 as f64 + 0.5, b.1 as f64 + 0.5);
    let (dx, dy) = (x1 - x0, y1 - y0);
    let steps = ((dx.abs().max(dy.abs())) * 4.0).ceil().max(1.0) as usize;
    // Sample densely and check the cells around each sample point that the segment's width-0
    // line can touch: a conservative supercover.
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = (x0 + dx * t, y0 + dy * t);
        for (ox, oy) in [
            (0.0, 0.0),
            (1e-6, 1e-6),
            (-1e-6, -1e-6),
            (1e-6, -1e-6),
            (-1e-6, 1e-6),
        ] {
            let (cx, cy) = ((x + ox).floor(), (y + oy).floor());
            if cx < 0.0 || cy < 0.0 || !grid.passable((cx as usize, cy as usize)) {
                return false;
            }
        }
    }
    true
}

/// The smoothed path: the first cell, then repeatedly the furthest later cell still in sight.
pub fn smooth(grid: &Grid, cells: &[Cell]) -> Vec<Cell> {
    let Some(&first) = cells.first() else {
        return Vec::new();
    };
    let mut out = vec![first];
    let mut i = 0;
    while i + 1 < cells.len() {
        let mut j = cells.len() - 1;
        while j > i + 1 && !line_of_sight(grid, cells[i], cells[j]) {
            j -= 1;
        }
        out.push(cells[j]);
        i = j;
    }
    out
}

/// Euclidean length through the cell centres.
pub fn length(cells: &[Cell]) -> f64 {
    cells
        .windows(2)
        .map(|w| (w[0].0 as f64 - w[1].0 as f64).hypot(w[0].1 as f64 - w[1].1 as f64))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;
    use crate::m1;

    #[test]
    fn smoothing_m1_shortens_the_path_and_stays_free() {
        let g = m1();
        let path = AStar::new(&g).search(&g, (0, 7), (9, 0)).unwrap();
        let smoothed = smooth(&g, &path.cells);
        assert!(smoothed.len() < path.cells.len());
        assert!(
            length(&smoothed) <= path.length + 1e-9,
            "{} vs {}",
            length(&smoothed),
            path.length
        );
        assert_eq!(smoothed.first(), Some(&(0, 7)));
        assert_eq!(smoothed.last(), Some(&(9, 0)));
        for w in smoothed.windows(2) {
            assert!(line_of_sight(&g, w[0], w[1]));
        }
    }

    #[test]
    fn sight_is_blocked_by_a_wall_and_by_a_corner() {
        let g = Grid::from_rows(&["...", ".#.", "..."]);
        assert!(!line_of_sight(&g, (0, 1), (2, 1)));
        assert!(line_of_sight(&g, (0, 0), (2, 0)));
        // The diagonal through the blocked centre cell.
        assert!(!line_of_sight(&g, (0, 0), (2, 2)));
    }
}
