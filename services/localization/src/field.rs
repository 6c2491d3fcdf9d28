//! The likelihood field's distance table: for every cell of the static map, the Euclidean
//! distance to the nearest occupied cell, computed once per map (*Probabilistic Robotics*,
//! Table 6.3, precomputes exactly this), measured to the occupied cell's edge (its centre less
//! half a cell), where a beam ends. The grid's edge counts as a wall: a world's arena ends at
//! its edge, and a beam that leaves a building's map has hit something there; a point outside
//! the grid is as far from a wall as it is from the edge (so a wrong pose that throws the
//! endpoints far off the map is not rewarded for it). The transform is exact — Felzenszwalb & Huttenlocher's
//! lower envelope of parabolas, one pass along the columns and one along the rows — and capped
//! at `max_distance_m` (Nav2's `laser_likelihood_max_dist`): beyond it a beam's endpoint is as
//! unlikely as anywhere far from a wall.

use strata_core::grid::OccupancyGrid;

/// Why a map cannot be localized on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// The grid has no cells.
    #[error("the map has no cells")]
    Empty,
    /// `blocked` does not hold `width × height` cells.
    #[error("the map's cells ({cells}) are not its width x height ({width} x {height})")]
    Shape {
        /// Cells held.
        cells: usize,
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// Every cell is blocked: no pose on it is possible.
    #[error("the map has no free cell ({width} x {height} cells, all occupied)")]
    NoFreeCell {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// The cap or the resolution is not a positive finite number.
    #[error("{what} must be a positive number, got {value}")]
    NotPositive {
        /// Which value.
        what: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Distances to the nearest occupied cell of a static map, and its free cells.
#[derive(Debug, Clone, PartialEq)]
pub struct LikelihoodField {
    origin: (f64, f64),
    width: usize,
    height: usize,
    resolution_m: f64,
    max_distance_m: f64,
    distance_m: Vec<f32>,
    free: Vec<u32>,
    is_free: Vec<bool>,
}

/// The squared distance transform of one line (Felzenszwalb & Huttenlocher 2012, §2.1): `f`
/// holds 0 at sites and a large value elsewhere; on return `d[q] = min_p (q − p)² + f(p)`.
fn envelope_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s =
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola is lower everywhere left of z[0] = −∞: replace.
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *out = (q as f64 - p as f64).powi(2) + f[p];
    }
}

impl LikelihoodField {
    /// The field of `grid`, distances capped at `max_distance_m`. Outside the grid counts as
    /// occupied: the map's edge is a wall.
    pub fn new(grid: &OccupancyGrid, max_distance_m: f64) -> Result<Self, FieldError> {
        Self::with_unknown(grid, None, max_distance_m)
    }

    /// The field of a map with unknown cells (a map_server map's neither-free-nor-occupied):
    /// `unknown[i]` marks them. They are no place for the robot, but no wall either: a beam
    /// that ends in one (through a door, past the mapped area) is as far from any wall as the
    /// field reaches.
    pub fn with_unknown(
        grid: &OccupancyGrid,
        unknown: Option<&[bool]>,
        max_distance_m: f64,
    ) -> Result<Self, FieldError> {
        let (w, h) = (grid.width, grid.height);
        if let Some(u) = unknown {
            if u.len() != w * h {
                return Err(FieldError::Shape {
                    cells: u.len(),
                    width: w,
                    height: h,
                });
            }
        }
        let is_unknown = |i: usize| unknown.is_some_and(|u| u[i]);
        if w == 0 || h == 0 {
            return Err(FieldError::Empty);
        }
        if grid.blocked.len() != w * h {
            return Err(FieldError::Shape {
                cells: grid.blocked.len(),
                width: w,
                height: h,
            });
        }
        for (what, value) in [
            ("the likelihood field's max distance", max_distance_m),
            ("the map's resolution", grid.resolution_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FieldError::NotPositive { what, value });
            }
        }
        let free: Vec<u32> = (0..w * h)
            .filter(|&i| !grid.blocked[i])
            .map(|i| i as u32)
            .collect();
        if free.is_empty() {
            return Err(FieldError::NoFreeCell {
                width: w,
                height: h,
            });
        }
        // Squared distances in cells on the grid with a border of occupied cells around it:
        // outside the map is a wall (a world's arena ends at its edge; a building's map has
        // nothing beyond it). "far" is beyond every real distance and the cap, and finite and
        // small enough that the envelope's arithmetic stays exact.
        let (pw, ph) = (w + 2, h + 2);
        let far = (pw * pw + ph * ph) as f64 + (max_distance_m / grid.resolution_m + 1.0).powi(2);
        let mut sq = vec![0.0; pw * ph];
        for r in 0..h {
            for c in 0..w {
                let i = r * w + c;
                if !grid.blocked[i] || is_unknown(i) {
                    sq[(r + 1) * pw + c + 1] = far;
                }
            }
        }
        let n = pw.max(ph);
        let (mut f, mut d, mut v, mut z) = (
            vec![0.0; n],
            vec![0.0; n],
            vec![0usize; n],
            vec![0.0; n + 1],
        );
        for c in 0..pw {
            for r in 0..ph {
                f[r] = sq[r * pw + c];
            }
            envelope_1d(&f[..ph], &mut d[..ph], &mut v, &mut z);
            for r in 0..ph {
                sq[r * pw + c] = d[r];
            }
        }
        for r in 0..ph {
            f[..pw].copy_from_slice(&sq[r * pw..(r + 1) * pw]);
            envelope_1d(&f[..pw], &mut d[..pw], &mut v, &mut z);
            sq[r * pw..(r + 1) * pw].copy_from_slice(&d[..pw]);
        }
        let sq: Vec<f64> = (0..h)
            .flat_map(|r| sq[(r + 1) * pw + 1..(r + 1) * pw + 1 + w].to_vec())
            .collect();
        // To the occupied cell's edge, where a beam ends, not its centre: half a cell less.
        let half = 0.5 * grid.resolution_m;
        let distance_m = sq
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                if is_unknown(i) {
                    max_distance_m as f32
                } else if s == 0.0 {
                    0.0
                } else {
                    (s.sqrt() * grid.resolution_m - half).min(max_distance_m) as f32
                }
            })
            .collect();
        Ok(Self {
            origin: (grid.origin.x_m, grid.origin.y_m),
            width: w,
            height: h,
            resolution_m: grid.resolution_m,
            max_distance_m,
            distance_m,
            free,
            is_free: grid.blocked.iter().map(|b| !b).collect(),
        })
    }

    /// The distance from map point (x, y) to the nearest occupied cell, metres: from the
    /// point's cell centre to the occupied cell's centre less half a cell (0 in occupied cells),
    /// capped; outside the grid, the distance to the grid's edge (the map's edge is a wall).
    pub fn distance(&self, x_m: f64, y_m: f64) -> f64 {
        let c = ((x_m - self.origin.0) / self.resolution_m).floor();
        let r = ((y_m - self.origin.1) / self.resolution_m).floor();
        if c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64 {
            return f64::from(self.distance_m[r as usize * self.width + c as usize]);
        }
        let (x0, y0, x1, y1) = self.bounds();
        let dx = (x0 - x_m).max(x_m - x1).max(0.0);
        let dy = (y0 - y_m).max(y_m - y1).max(0.0);
        let d = dx.hypot(dy);
        if d.is_finite() {
            d.min(self.max_distance_m)
        } else {
            self.max_distance_m
        }
    }

    /// The distance stored for cell (`c`, `r`) (column, row from the origin), metres; the cap
    /// outside the grid. The fast path of a search that steps whole cells.
    #[inline]
    pub fn cell_distance(&self, c: i64, r: i64) -> f32 {
        if c >= 0 && r >= 0 && (c as usize) < self.width && (r as usize) < self.height {
            self.distance_m[r as usize * self.width + c as usize]
        } else {
            self.max_distance_m as f32
        }
    }

    /// The cell (column, row) holding map point (x, y), possibly outside the grid.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        (
            ((x_m - self.origin.0) / self.resolution_m).floor() as i64,
            ((y_m - self.origin.1) / self.resolution_m).floor() as i64,
        )
    }

    /// The distance cap, metres.
    pub fn max_distance_m(&self) -> f64 {
        self.max_distance_m
    }

    /// Whether map point (x, y) lies in a free cell of the map.
    pub fn is_free(&self, x_m: f64, y_m: f64) -> bool {
        self.cell(x_m, y_m).is_some_and(|i| self.is_free[i])
    }

    fn cell(&self, x_m: f64, y_m: f64) -> Option<usize> {
        let c = ((x_m - self.origin.0) / self.resolution_m).floor();
        let r = ((y_m - self.origin.1) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64)
            .then(|| r as usize * self.width + c as usize)
    }

    /// How many free cells the map has.
    pub fn free_cells(&self) -> usize {
        self.free.len()
    }

    /// The centre of the `k`-th free cell (`k < free_cells()`).
    pub fn free_cell_centre(&self, k: usize) -> (f64, f64) {
        let i = self.free[k] as usize;
        let (c, r) = (i % self.width, i / self.width);
        (
            self.origin.0 + (c as f64 + 0.5) * self.resolution_m,
            self.origin.1 + (r as f64 + 0.5) * self.resolution_m,
        )
    }

    /// The free cell whose centre is nearest map point (x, y), as that centre (a refused
    /// initial pose names it).
    pub fn nearest_free(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let mut best = (f64::INFINITY, (0.0, 0.0));
        for k in 0..self.free.len() {
            let p = self.free_cell_centre(k);
            let d = (p.0 - x_m).powi(2) + (p.1 - y_m).powi(2);
            if d < best.0 {
                best = (d, p);
            }
        }
        best.1
    }

    /// The cell size, metres.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// Map extent: (min x, min y, max x, max y), metres.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        (
            self.origin.0,
            self.origin.1,
            self.origin.0 + self.width as f64 * self.resolution_m,
            self.origin.1 + self.height as f64 * self.resolution_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_cells_are_no_wall_and_no_place() {
        // A row of five 1 m cells: free, free, unknown, free, occupied.
        let grid = OccupancyGrid {
            origin: strata_interfaces::msg::Point2D { x_m: 0.0, y_m: 0.0 },
            width: 5,
            height: 1,
            resolution_m: 1.0,
            blocked: vec![false, false, true, false, true],
        };
        let unknown = [false, false, true, false, false];
        let f = LikelihoodField::with_unknown(&grid, Some(&unknown), 10.0).unwrap();
        // The unknown cell reads the cap, not 0; free cells measure to the occupied one (and
        // the map's edge, 0.5 m from the first cell's centre).
        assert_eq!(f.distance(2.5, 0.5), 10.0);
        assert_eq!(f.distance(3.5, 0.5), 0.5);
        assert!(!f.is_free(2.5, 0.5) && f.is_free(1.5, 0.5));
        assert_eq!(f.free_cells(), 3);
        let as_wall = LikelihoodField::new(&grid, 10.0).unwrap();
        assert_eq!(as_wall.distance(2.5, 0.5), 0.0);
    }
    use proptest::prelude::*;
    use strata_interfaces::msg::Point2D;

    fn grid(width: usize, height: usize, blocked: Vec<bool>) -> OccupancyGrid {
        OccupancyGrid {
            origin: Point2D { x_m: 0.0, y_m: 0.0 },
            width,
            height,
            resolution_m: 0.1,
            blocked,
        }
    }

    #[test]
    fn one_wall_cell_gives_euclidean_distances() {
        // 9 x 9 cells of 0.1 m, the centre cell (4, 4) occupied; the grid's edge is a wall too.
        let mut b = vec![false; 81];
        b[4 * 9 + 4] = true;
        let f = LikelihoodField::new(&grid(9, 9, b), 2.0).unwrap();
        assert_eq!(f.distance(0.45, 0.45), 0.0);
        // Cell (6, 4): two cells east of the centre (and three from the edge), 0.2 m between
        // centres, 0.15 m to the occupied cell's edge; cell (3, 3): √2 cells, 0.1414 − 0.05 m.
        assert!((f.distance(0.65, 0.45) - 0.15).abs() < 1e-6);
        assert!((f.distance(0.35, 0.35) - (0.02_f64.sqrt() - 0.05)).abs() < 1e-6);
        // Cell (0, 4), by the west edge: one cell from the wall beyond it, 0.05 m.
        assert!((f.distance(0.05, 0.45) - 0.05).abs() < 1e-6);
        // Outside the grid: as far as the edge, capped.
        assert!((f.distance(-0.03, 0.45) - 0.03).abs() < 1e-9);
        assert!((f.distance(-0.3, -0.4) - 0.5).abs() < 1e-9);
        assert_eq!(f.distance(-100.0, 0.0), f.max_distance_m());
        assert_eq!(f.free_cells(), 80);
        assert!(!f.is_free(0.45, 0.45) && f.is_free(0.05, 0.05));
    }

    #[test]
    fn bad_maps_are_refused_by_name() {
        assert_eq!(
            LikelihoodField::new(&grid(2, 2, vec![true; 4]), 2.0),
            Err(FieldError::NoFreeCell {
                width: 2,
                height: 2
            })
        );
        assert_eq!(
            LikelihoodField::new(&grid(0, 0, vec![]), 2.0),
            Err(FieldError::Empty)
        );
        assert!(matches!(
            LikelihoodField::new(&grid(2, 2, vec![false; 3]), 2.0),
            Err(FieldError::Shape { cells: 3, .. })
        ));
        assert!(LikelihoodField::new(&grid(2, 2, vec![false; 4]), f64::NAN).is_err());
        // No obstacle at all: distances to the edge, capped (0.05 m beside it, at most 1.5 m).
        let f = LikelihoodField::new(&grid(2, 2, vec![false; 4]), 1.5).unwrap();
        assert!((f.distance(0.05, 0.05) - 0.05).abs() < 1e-6);
        let big = LikelihoodField::new(&grid(60, 60, vec![false; 3600]), 1.5).unwrap();
        assert_eq!(big.distance(3.0, 3.0), 1.5);
    }

    proptest! {
        /// The transform is exact: it equals the brute-force nearest occupied cell.
        #[test]
        fn it_matches_brute_force(cells in proptest::collection::vec(any::<u8>(), 48)) {
            let blocked: Vec<bool> = cells.iter().map(|c| *c < 40).collect();
            prop_assume!(blocked.iter().any(|b| !b));
            let g = grid(8, 6, blocked.clone());
            let f = LikelihoodField::new(&g, 10.0).unwrap();
            for i in 0..48 {
                let (c, r) = (i as i64 % 8, i as i64 / 8);
                let mut best = f64::INFINITY;
                // The occupied cells and the ring of cells around the grid.
                for rj in -1..=6_i64 {
                    for cj in -1..=8_i64 {
                        let outside = cj < 0 || rj < 0 || cj >= 8 || rj >= 6;
                        if outside || blocked[(rj * 8 + cj) as usize] {
                            best = best.min(((c - cj) as f64).hypot((r - rj) as f64));
                        }
                    }
                }
                let want = if best == 0.0 { 0.0 } else { (best * 0.1 - 0.05).min(10.0) };
                let got = f.distance(c as f64 * 0.1 + 0.05, r as f64 * 0.1 + 0.05);
                prop_assert!((got - want).abs() < 1e-5, "cell ({}, {}): {} vs {}", c, r, got, want);
            }
        }
    }
}
