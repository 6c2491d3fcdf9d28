//! Maps shared by the simulator, the planner and behaviors: the occupancy grid in the map frame,
//! its distance field, and the Moving AI `.map` reader.

use std::path::Path;

use strata_interfaces::msg::Point2D;

use crate::FileError;

/// The most cells a map may have: 16 Mi cells (4096 × 4096). The planner keeps several values
/// per cell (costmap layers, inflation, clearance costs, a distance field, search buffers — about
/// 60 bytes), so this bounds a planner at about 1 GiB. A world that would rasterise to more is
/// refused by `strata check`, not discovered by a capacity overflow at start.
pub const MAX_CELLS: usize = 1 << 24;

/// Checks a `width × height` grid against [`MAX_CELLS`]; `Err` says how big it would be.
pub fn check_size(width: f64, height: f64) -> Result<(usize, usize), String> {
    let fits = width.is_finite()
        && height.is_finite()
        && width >= 1.0
        && height >= 1.0
        && width * height <= MAX_CELLS as f64;
    if !fits {
        return Err(format!(
            "a {width} × {height} grid has {:.3e} cells; at most {MAX_CELLS} (4096 × 4096) are \
             allowed: make the map smaller or its cells larger",
            width * height
        ));
    }
    Ok((width as usize, height as usize))
}

/// A grid as the file lists it: row 0 is the file's first row (the top of the map).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileGrid {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Row-major passability, file order.
    pub passable: Vec<bool>,
}

/// Parses a Moving AI `.map` file's text: `type`, `height`, `width`, `map`, then the rows;
/// `.` `G` `S` are passable, anything else blocked; CRLF line endings are accepted.
pub fn parse_movingai(file: &Path, text: &str) -> Result<FileGrid, FileError> {
    let err = |line, message: String| FileError::at(file, line, message);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (mut width, mut height) = (None, None);
    loop {
        let (n, line) = lines
            .next()
            .ok_or_else(|| err(None, "missing `map` line".into()))?;
        let mut parts = line.split_whitespace();
        match (parts.next(), parts.next()) {
            (Some("type"), _) => {}
            (Some("height"), Some(v)) => {
                height = Some(
                    v.parse::<usize>()
                        .map_err(|_| err(Some(n), "bad height".into()))?,
                )
            }
            (Some("width"), Some(v)) => {
                width = Some(
                    v.parse::<usize>()
                        .map_err(|_| err(Some(n), "bad width".into()))?,
                )
            }
            (Some("map"), None) => break,
            _ => return Err(err(Some(n), format!("unexpected header line `{line}`"))),
        }
    }
    let width = width.ok_or_else(|| err(None, "missing width".into()))?;
    let height = height.ok_or_else(|| err(None, "missing height".into()))?;
    check_size(width as f64, height as f64).map_err(|m| err(None, m))?;
    let mut passable = Vec::with_capacity(width * height);
    let mut rows = 0;
    for (n, line) in lines {
        if rows == height {
            if line.trim().is_empty() {
                continue;
            }
            return Err(err(Some(n), format!("more than {height} rows")));
        }
        if line.len() != width {
            return Err(err(
                Some(n),
                format!("row has {} cells, expected {width}", line.len()),
            ));
        }
        passable.extend(line.bytes().map(|b| matches!(b, b'.' | b'G' | b'S')));
        rows += 1;
    }
    if rows != height {
        return Err(err(None, format!("{rows} rows, expected {height}")));
    }
    Ok(FileGrid {
        width,
        height,
        passable,
    })
}

/// An occupancy grid: `true` cells are blocked; cell (0, 0)'s outer corner at `origin`, rows
/// along +y.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// Map-frame position of cell (0, 0)'s outer corner.
    pub origin: Point2D,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size, metres.
    pub resolution_m: f64,
    /// Row-major, row 0 at the lowest y.
    pub blocked: Vec<bool>,
}

impl OccupancyGrid {
    /// The cell (column, row) holding map point (x, y), if inside.
    pub fn cell(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let c = ((x_m - self.origin.x_m) / self.resolution_m).floor();
        let r = ((y_m - self.origin.y_m) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64)
            .then_some((c as usize, r as usize))
    }

    /// The map-frame centre of cell (column, row).
    pub fn centre(&self, (c, r): (usize, usize)) -> (f64, f64) {
        (
            self.origin.x_m + (c as f64 + 0.5) * self.resolution_m,
            self.origin.y_m + (r as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Whether the cell holding (x, y) is blocked (outside the grid counts as blocked).
    pub fn blocked_at(&self, x_m: f64, y_m: f64) -> bool {
        match self.cell(x_m, y_m) {
            Some((c, r)) => self.blocked[r * self.width + c],
            None => true,
        }
    }

    /// Distance from each cell's centre to the nearest blocked cell's centre (or the outside of
    /// the grid), metres, by a two-pass 8-neighbour chamfer (1, √2): within 8 % of Euclidean.
    /// Blocked cells hold 0.
    pub fn distance_field(&self) -> DistanceField {
        let (w, h) = (self.width, self.height);
        let mut d = vec![f32::INFINITY; w * h];
        for (i, &b) in self.blocked.iter().enumerate() {
            if b {
                d[i] = 0.0;
            }
        }
        let s2 = std::f32::consts::SQRT_2;
        // Outside the grid is blocked: cells on the border are one cell from it.
        let at = |d: &[f32], c: i64, r: i64| -> f32 {
            if c < 0 || r < 0 || c >= w as i64 || r >= h as i64 {
                0.0
            } else {
                d[r as usize * w + c as usize]
            }
        };
        for r in 0..h as i64 {
            for c in 0..w as i64 {
                let i = r as usize * w + c as usize;
                let v = d[i]
                    .min(at(&d, c - 1, r) + 1.0)
                    .min(at(&d, c, r - 1) + 1.0)
                    .min(at(&d, c - 1, r - 1) + s2)
                    .min(at(&d, c + 1, r - 1) + s2);
                d[i] = v;
            }
        }
        for r in (0..h as i64).rev() {
            for c in (0..w as i64).rev() {
                let i = r as usize * w + c as usize;
                let v = d[i]
                    .min(at(&d, c + 1, r) + 1.0)
                    .min(at(&d, c, r + 1) + 1.0)
                    .min(at(&d, c + 1, r + 1) + s2)
                    .min(at(&d, c - 1, r + 1) + s2);
                d[i] = v;
            }
        }
        let res = self.resolution_m as f32;
        DistanceField {
            grid: self.clone(),
            cells_m: d.into_iter().map(|v| v * res).collect(),
        }
    }
}

/// Distances to the nearest obstacle over an [`OccupancyGrid`].
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    grid: OccupancyGrid,
    cells_m: Vec<f32>,
}

impl DistanceField {
    /// The grid it was computed from.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// Approximate distance from (x, y) to the nearest obstacle surface, metres: the cell's
    /// centre distance less half a cell (0 inside obstacles and outside the grid).
    pub fn distance(&self, x_m: f64, y_m: f64) -> f64 {
        match self.grid.cell(x_m, y_m) {
            Some((c, r)) => {
                let d = f64::from(self.cells_m[r * self.grid.width + c]);
                (d - 0.5 * self.grid.resolution_m).max(0.0)
            }
            None => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_crlf_and_names_bad_rows() {
        let g = parse_movingai(
            Path::new("t.map"),
            "type octile\r\nheight 2\r\nwidth 3\r\nmap\r\n.@.\r\nGST\r\n",
        )
        .unwrap();
        assert_eq!((g.width, g.height), (3, 2));
        assert_eq!(g.passable, [true, false, true, true, true, false]);
        let e = parse_movingai(
            Path::new("t.map"),
            "type octile\nheight 2\nwidth 2\nmap\n..\n.\n",
        )
        .unwrap_err();
        assert_eq!(e.line, Some(6));
        assert!(e.to_string().starts_with("t.map:6: row has 1 cells"), "{e}");
        assert!(parse_movingai(Path::new("t.map"), "height 1\nwidth 1\n").is_err());
    }

    #[test]
    fn distance_field_measures_to_the_nearest_blocked_cell() {
        // 21 x 11 cells of 0.1 m, one blocked cell at (10, 5).
        let mut blocked = vec![false; 21 * 11];
        blocked[5 * 21 + 10] = true;
        let g = OccupancyGrid {
            origin: Point2D::default(),
            width: 21,
            height: 11,
            resolution_m: 0.1,
            blocked,
        };
        assert_eq!(g.cell(1.05, 0.55), Some((10, 5)));
        assert!(g.blocked_at(1.05, 0.55) && g.blocked_at(-0.1, 0.5));
        let f = g.distance_field();
        assert_eq!(f.distance(1.05, 0.55), 0.0);
        // Three cells right: 0.3 m between centres, less half a cell.
        assert!((f.distance(1.35, 0.55) - 0.25).abs() < 1e-6);
        // Diagonal (2, 2): √8 cells by the chamfer = 2·√2.
        assert!((f.distance(1.25, 0.75) - (0.2 * 2f64.sqrt() - 0.05)).abs() < 1e-6);
        // Near the border the outside is the nearest obstacle.
        assert!((f.distance(0.05, 0.55) - 0.05).abs() < 1e-6);
    }
}
