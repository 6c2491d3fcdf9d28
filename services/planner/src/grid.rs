//! Occupancy grids for planning (docs/planning.md). Pure.

/// A cell by column (x) and row (y).
pub type Cell = (usize, usize);

/// The 8-neighbourhood's offsets: straight moves first (east, west, south, north), then the
/// diagonals.
pub const MOVES: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// One move of [`Grid::steps`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The cell moved to.
    pub to: Cell,
    /// 1 straight, √2 diagonal.
    pub length: f64,
    /// For a diagonal move, the two cells beside it (both passable).
    pub beside: Option<(Cell, Cell)>,
}

/// A grid of passable and blocked cells, row-major, row 0 first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grid {
    width: usize,
    height: usize,
    passable: Vec<bool>,
}

impl Grid {
    /// A grid from row-major passability; `passable.len()` must be `width * height`.
    pub fn new(width: usize, height: usize, passable: Vec<bool>) -> Self {
        assert_eq!(passable.len(), width * height, "grid size mismatch");
        Self {
            width,
            height,
            passable,
        }
    }

    /// A grid from text rows: `.` free, anything else blocked.
    pub fn from_rows(rows: &[&str]) -> Self {
        let height = rows.len();
        let width = rows.first().map_or(0, |r| r.len());
        let passable = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| b == b'.'))
            .collect();
        Self::new(width, height, passable)
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether `(x, y)` is inside and passable.
    pub fn passable(&self, (x, y): Cell) -> bool {
        x < self.width && y < self.height && self.passable[y * self.width + x]
    }

    /// Row-major passability.
    pub fn cells(&self) -> &[bool] {
        &self.passable
    }

    /// The in-bounds 4-neighbours of `(x, y)` (passable or not): north, east, south, west.
    pub fn neighbours4(&self, (x, y): Cell) -> impl Iterator<Item = Cell> + '_ {
        [(0i64, -1i64), (1, 0), (0, 1), (-1, 0)]
            .into_iter()
            .filter_map(move |(dx, dy)| self.offset((x, y), dx, dy))
    }

    /// The moves from `(x, y)` under the planners' rules: to a passable 8-neighbour, a
    /// diagonal one only when both cells beside it are passable (no corner cutting), in the
    /// order of [`MOVES`].
    pub fn steps(&self, (x, y): Cell) -> impl Iterator<Item = Step> + '_ {
        MOVES.into_iter().filter_map(move |(dx, dy)| {
            let to = self.offset((x, y), dx, dy).filter(|&c| self.passable(c))?;
            if dx == 0 || dy == 0 {
                return Some(Step {
                    to,
                    length: 1.0,
                    beside: None,
                });
            }
            let beside = ((to.0, y), (x, to.1));
            (self.passable(beside.0) && self.passable(beside.1)).then_some(Step {
                to,
                length: std::f64::consts::SQRT_2,
                beside: Some(beside),
            })
        })
    }

    /// `(x + dx, y + dy)` when it is inside.
    fn offset(&self, (x, y): Cell, dx: i64, dy: i64) -> Option<Cell> {
        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
        (nx >= 0 && ny >= 0 && (nx as usize) < self.width && (ny as usize) < self.height)
            .then_some((nx as usize, ny as usize))
    }

    /// Blocked cells count.
    pub fn n_blocked(&self) -> usize {
        self.passable.iter().filter(|p| !**p).count()
    }

    /// The configuration space of a disc robot of `radius_cells`: every cell whose centre lies
    /// within the radius of a blocked cell's centre is blocked (`di² + dj² ≤ R²`, with a small
    /// tolerance so that 0.3 / 0.1 counts as 3).
    pub fn inflated(&self, radius_cells: f64) -> Grid {
        self.inflate(radius_cells, false)
    }

    /// [`Grid::inflated`], with the outside of the grid counted as blocked cells too: the
    /// `R` rows and columns along each edge are blocked as well (an outside cell's centre lies
    /// one cell beyond the edge cell's).
    pub fn inflated_with_edge(&self, radius_cells: f64) -> Grid {
        self.inflate(radius_cells, true)
    }

    fn inflate(&self, radius_cells: f64, edge: bool) -> Grid {
        let r = radius_cells.max(0.0);
        let reach = (r + 1e-9).floor() as i64;
        let r2 = r * r + 1e-9;
        let mut out = self.passable.clone();
        for y in 0..self.height {
            for x in 0..self.width {
                if self.passable[y * self.width + x] {
                    continue;
                }
                for dy in -reach..=reach {
                    for dx in -reach..=reach {
                        if (dx * dx + dy * dy) as f64 > r2 {
                            continue;
                        }
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx >= 0
                            && ny >= 0
                            && (nx as usize) < self.width
                            && (ny as usize) < self.height
                        {
                            out[ny as usize * self.width + nx as usize] = false;
                        }
                    }
                }
            }
        }
        if edge {
            let e = reach as usize;
            for y in 0..self.height {
                for x in 0..self.width {
                    if x < e || y < e || x + e >= self.width || y + e >= self.height {
                        out[y * self.width + x] = false;
                    }
                }
            }
        }
        Grid::new(self.width, self.height, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::m1;

    #[test]
    fn case_m1_inflate_by_one_cell() {
        let g = m1();
        assert_eq!(g.n_blocked(), 9);
        assert_eq!(g.inflated(1.0).n_blocked(), 30);
    }

    #[test]
    fn disc_footprints_have_the_documented_sizes() {
        for (r, cells) in [
            (1.0, 5),
            (1.5, 9),
            (2.0, 13),
            (2.3, 21),
            (3.0, 29),
            (0.3 / 0.1, 29),
        ] {
            let mut g = Grid::new(21, 21, vec![true; 21 * 21]);
            g.passable[10 * 21 + 10] = false;
            assert_eq!(g.inflated(r).n_blocked(), cells, "R = {r}");
        }
    }
}
