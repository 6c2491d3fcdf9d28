//! The NF1 wavefront (docs/planning.md): breadth-first from the goal over free cells with
//! 4-connectivity; the path descends the values. Pure.

use std::collections::VecDeque;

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

/// [`descend`] on `values` from `start` until a cell that `preferred` (the wavefront of a grid
/// with less free space, such as one that keeps a clearance) reaches, then on `preferred` to
/// the goal: the path leaves the band `preferred` leaves out as the wavefront leads and keeps
/// out of it from there. Where `preferred` reaches no cell on the way, plain [`descend`].
pub fn descend_preferring(
    grid: &Grid,
    values: &[Option<u32>],
    preferred: &[Option<u32>],
    start: Cell,
) -> Option<Vec<Cell>> {
    let w = grid.width();
    let whole = descend(grid, values, start)?;
    let Some(k) = whole
        .iter()
        .position(|&(x, y)| preferred.get(y * w + x).copied().flatten().is_some())
    else {
        return Some(whole);
    };
    let mut path = whole[..k].to_vec();
    path.extend(descend(grid, preferred, whole[k])?);
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::m1;

    #[test]
    fn a_preferred_wavefront_keeps_the_path_out_of_its_band_once_it_is_left() {
        // An open 12 × 7 grid; the preferred one leaves out the two cells along every edge.
        let (w, h) = (12, 7);
        let open = Grid::new(w, h, vec![true; w * h]);
        let inner = Grid::new(
            w,
            h,
            (0..w * h)
                .map(|i| (2..w - 2).contains(&(i % w)) && (2..h - 2).contains(&(i / w)))
                .collect(),
        );
        let goal = (9, 3);
        let (values, preferred) = (wavefront(&open, goal), wavefront(&inner, goal));
        // From the corner: along the bottom edge on the open grid alone.
        let plain = descend(&open, &values, (0, 0)).unwrap();
        assert!(
            plain.iter().filter(|c| !inner.passable(**c)).count() > 5,
            "{plain:?}"
        );
        let path = descend_preferring(&open, &values, &preferred, (0, 0)).unwrap();
        assert_eq!(path.first(), Some(&(0, 0)));
        assert_eq!(path.last(), Some(&goal));
        let first_in = path.iter().position(|c| inner.passable(*c)).unwrap();
        assert!(
            path[first_in..].iter().all(|c| inner.passable(*c)),
            "{path:?}"
        );
        assert!(path
            .windows(2)
            .all(|p| p[0].0.abs_diff(p[1].0) + p[0].1.abs_diff(p[1].1) == 1));
        // Where the preferred grid reaches nothing (the goal in the band), plain descent.
        let none = wavefront(&inner, (0, 3));
        assert_eq!(
            descend_preferring(&open, &values, &none, (0, 0)),
            Some(plain)
        );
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
