//! Occupancy grid mapping with known poses (Thrun, Burgard & Fox, *Probabilistic Robotics*,
//! ch. 9, Table 9.1): each beam lowers the log-odds of the cells it crosses and raises the cell
//! it ends in. For a log whose poses are right (a corrected log, or the simulator's ground
//! truth), the result is the map a localizer runs on.
//!
//! Pure: poses and scans in, a grid of log-odds out; [`LogOddsMap::to_pgm`] gives map_server's
//! image bytes and [`LogOddsMap::yaml`] its description.

use strata_interfaces::msg::Pose2D;

use crate::frames::compose;
use crate::mcl::ScanView;

/// How a map is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapperConfig {
    /// Cell size, metres.
    pub resolution_m: f64,
    /// Beams longer than this clear cells up to it and mark nothing (far returns smear),
    /// metres.
    pub max_range_m: f64,
    /// Log-odds added to a cell a beam ends in (0.85: p = 0.7).
    pub l_occ: f64,
    /// Log-odds added to a cell a beam crosses (−0.4: p = 0.4).
    pub l_free: f64,
    /// Log-odds are kept within ±this.
    pub l_clamp: f64,
    /// Room around everything seen, metres.
    pub margin_m: f64,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            max_range_m: 30.0,
            l_occ: 0.85,
            l_free: -0.4,
            l_clamp: 6.0,
            margin_m: 1.0,
        }
    }
}

/// The cells a map may hold: `core`'s bound (4096 × 4096).
pub const MAX_CELLS: usize = 1 << 24;

/// A cell is occupied above this probability (one hit alone, 0.70, is).
pub const OCCUPIED_P: f64 = 0.65;
/// A cell is free below this probability: more beams crossed it than ended in it. A cell in
/// between, or never seen, is unknown (which map_server's readers take as not free).
pub const FREE_P: f64 = 0.5;
/// The YAML's thresholds, for the image's three values (0, 254, 205).
const OCCUPIED_THRESH: f64 = 0.65;
const FREE_THRESH: f64 = 0.196;

/// A log-odds occupancy grid; row 0 is the bottom (y = `origin_y_m`).
#[derive(Debug, Clone, PartialEq)]
pub struct LogOddsMap {
    /// x of the lower-left corner, metres.
    pub origin_x_m: f64,
    /// y of the lower-left corner, metres.
    pub origin_y_m: f64,
    /// Cell size, metres.
    pub resolution_m: f64,
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Log-odds, row-major; 0 is unknown.
    pub log_odds: Vec<f32>,
    /// Beams that ended in a marked cell.
    pub hits: u64,
}

/// Builds the map of `scans`, each with the robot's pose when it was taken.
pub fn build(
    scans: &[(Pose2D, ScanView<'_>)],
    config: &MapperConfig,
) -> Result<LogOddsMap, String> {
    if !(config.resolution_m.is_finite() && config.resolution_m > 0.0) {
        return Err("the resolution must be a positive number of metres".into());
    }
    if !(config.max_range_m.is_finite() && config.max_range_m > 0.0) {
        return Err("the maximum range must be a positive number of metres".into());
    }
    if scans.is_empty() {
        return Err("no scans to build a map from".into());
    }
    let mut bounds = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    let mut grow = |x: f64, y: f64| {
        bounds.0 = bounds.0.min(x);
        bounds.1 = bounds.1.min(y);
        bounds.2 = bounds.2.max(x);
        bounds.3 = bounds.3.max(y);
    };
    for (pose, scan) in scans {
        grow(pose.x_m, pose.y_m);
        for_each_beam(*pose, scan, config.max_range_m, |from, to, _| {
            grow(from.0, from.1);
            grow(to.0, to.1);
        });
    }
    let r = config.resolution_m;
    let (x0, y0) = (bounds.0 - config.margin_m, bounds.1 - config.margin_m);
    let width = ((bounds.2 + config.margin_m - x0) / r).ceil();
    let height = ((bounds.3 + config.margin_m - y0) / r).ceil();
    if !(width.is_finite() && height.is_finite()) || width * height > MAX_CELLS as f64 {
        return Err(format!(
            "the map would be {width} × {height} cells at {r} m, more than {MAX_CELLS}: use a coarser resolution"
        ));
    }
    let (width, height) = (width as usize, height as usize);
    let mut map = LogOddsMap {
        origin_x_m: x0,
        origin_y_m: y0,
        resolution_m: r,
        width,
        height,
        log_odds: vec![0.0; width * height],
        hits: 0,
    };
    let cell = |p: (f64, f64)| -> (i64, i64) {
        (
            ((p.0 - x0) / r).floor() as i64,
            ((p.1 - y0) / r).floor() as i64,
        )
    };
    let (l_free, l_occ, clamp) = (
        config.l_free as f32,
        config.l_occ as f32,
        config.l_clamp as f32,
    );
    for (pose, scan) in scans {
        for_each_beam(*pose, scan, config.max_range_m, |from, to, hit| {
            let (a, b) = (cell(from), cell(to));
            let mut add = |c: (i64, i64), l: f32| {
                if c.0 >= 0 && c.1 >= 0 && (c.0 as usize) < width && (c.1 as usize) < height {
                    let v = &mut map.log_odds[c.1 as usize * width + c.0 as usize];
                    *v = (*v + l).clamp(-clamp, clamp);
                }
            };
            line(a, b, |c| {
                if c != b {
                    add(c, l_free);
                }
            });
            if hit {
                add(b, l_occ);
            } else {
                add(b, l_free);
            }
        });
    }
    map.hits = scans
        .iter()
        .map(|(pose, scan)| {
            let mut n = 0;
            for_each_beam(*pose, scan, config.max_range_m, |_, to, hit| {
                if hit && map.occupied_at(to.0, to.1) {
                    n += 1;
                }
            });
            n
        })
        .sum();
    Ok(map)
}

/// Each usable beam of `scan` from `pose`: the laser's position, the beam's end (cut at
/// `max_range_m`) and whether it ends on something.
fn for_each_beam(
    pose: Pose2D,
    scan: &ScanView<'_>,
    max_range_m: f64,
    mut f: impl FnMut((f64, f64), (f64, f64), bool),
) {
    let laser = compose(pose, scan.mount);
    for (i, r) in scan.ranges_m.iter().enumerate() {
        let r = f64::from(*r);
        if !r.is_finite() || r < scan.range_min_m || r >= scan.range_max_m {
            continue;
        }
        let (reach, hit) = if r > max_range_m {
            (max_range_m, false)
        } else {
            (r, true)
        };
        let a = laser.theta_rad + scan.angle_min_rad + i as f64 * scan.angle_increment_rad;
        let to = (laser.x_m + reach * a.cos(), laser.y_m + reach * a.sin());
        f((laser.x_m, laser.y_m), to, hit);
    }
}

/// The cells of the line from `a` to `b`, both included (Bresenham).
fn line(a: (i64, i64), b: (i64, i64), mut f: impl FnMut((i64, i64))) {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
    loop {
        f((x, y));
        if (x, y) == b {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

impl LogOddsMap {
    /// The occupancy probability of cell (`col`, `row`).
    pub fn probability(&self, col: usize, row: usize) -> f64 {
        let l = f64::from(self.log_odds[row * self.width + col]);
        1.0 - 1.0 / (1.0 + l.exp())
    }

    /// Whether the point lies in a cell map_server would read as occupied.
    pub fn occupied_at(&self, x_m: f64, y_m: f64) -> bool {
        let c = ((x_m - self.origin_x_m) / self.resolution_m).floor();
        let r = ((y_m - self.origin_y_m) / self.resolution_m).floor();
        c >= 0.0
            && r >= 0.0
            && (c as usize) < self.width
            && (r as usize) < self.height
            && self.probability(c as usize, r as usize) > OCCUPIED_P
    }

    /// Cells read as occupied: the walls' area. Of two maps of the same log, the sharper has
    /// fewer (a smeared wall is thick).
    pub fn occupied_cells(&self) -> usize {
        self.log_odds
            .iter()
            .filter(|l| 1.0 - 1.0 / (1.0 + f64::from(**l).exp()) > OCCUPIED_P)
            .count()
    }

    /// Cells read as free.
    pub fn free_cells(&self) -> usize {
        self.log_odds
            .iter()
            .filter(|l| 1.0 - 1.0 / (1.0 + f64::from(**l).exp()) < FREE_P)
            .count()
    }

    /// map_server's trinary image as a binary PGM: occupied 0, free 254, unknown 205; the top
    /// row first.
    pub fn to_pgm(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.reserve(self.width * self.height);
        for row in (0..self.height).rev() {
            for col in 0..self.width {
                let p = self.probability(col, row);
                out.push(if p > OCCUPIED_P {
                    0
                } else if p < FREE_P {
                    254
                } else {
                    205
                });
            }
        }
        out
    }

    /// map_server's description of the image `image`.
    pub fn yaml(&self, image: &str) -> String {
        format!(
            "image: {image}\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\nmode: trinary\n",
            self.resolution_m, self.origin_x_m, self.origin_y_m
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(ranges: &[f32]) -> ScanView<'_> {
        ScanView {
            ranges_m: ranges,
            angle_min_rad: 0.0,
            angle_increment_rad: std::f64::consts::FRAC_PI_2,
            range_min_m: 0.05,
            range_max_m: 10.0,
            mount: Pose2D::default(),
        }
    }

    #[test]
    fn a_beam_frees_the_cells_it_crosses_and_marks_where_it_ends() {
        // One beam along +x, 1 m, at 0.1 m cells: cells 0..9 free, cell 10 occupied.
        let ranges = [1.05_f32];
        let scans = vec![(Pose2D::default(), view(&ranges))];
        let config = MapperConfig {
            resolution_m: 0.1,
            margin_m: 0.5,
            ..MapperConfig::default()
        };
        let map = build(&scans, &config).unwrap();
        assert!(map.occupied_at(1.05, 0.0));
        assert!(!map.occupied_at(0.5, 0.0));
        let free_row = ((0.0 - map.origin_y_m) / 0.1).floor() as usize;
        let col = |x: f64| ((x - map.origin_x_m) / 0.1).floor() as usize;
        // One crossing: log-odds −0.4, p = 0.401: free.
        assert!((map.probability(col(0.55), free_row) - 0.401_312).abs() < 1e-5);
        assert_eq!(map.free_cells(), 10);
        assert!((map.probability(col(1.05), free_row) - 0.700_567).abs() < 1e-5);
        assert_eq!(map.occupied_cells(), 1);
        assert_eq!(map.hits, 1);
    }

    #[test]
    fn no_returns_mark_nothing_and_far_returns_only_clear() {
        // 10.0 is the maximum: a no-return. 20 m exceeds the mapping range of 5 m: cleared
        // up to 5 m, nothing marked.
        let ranges = [10.0_f32, 3.0];
        let mut far = view(&ranges);
        far.range_max_m = 30.0;
        let config = MapperConfig {
            resolution_m: 0.1,
            max_range_m: 2.0,
            ..MapperConfig::default()
        };
        let map = build(&[(Pose2D::default(), far)], &config).unwrap();
        assert_eq!(map.occupied_cells(), 0);
        let nr = view(&ranges[..1]);
        let map = build(&[(Pose2D::default(), nr)], &config);
        // Nothing usable: the map is only the margin around the robot.
        assert_eq!(map.unwrap().occupied_cells(), 0);
    }

    #[test]
    fn repeated_sightings_make_a_map_server_image() {
        let ranges = [1.0_f32; 1];
        let scans: Vec<_> = (0..10)
            .map(|_| (Pose2D::default(), view(&ranges)))
            .collect();
        let map = build(
            &scans,
            &MapperConfig {
                resolution_m: 0.25,
                margin_m: 0.25,
                ..MapperConfig::default()
            },
        )
        .unwrap();
        let pgm = map.to_pgm();
        let header = format!("P5\n{} {}\n255\n", map.width, map.height);
        assert!(pgm.starts_with(header.as_bytes()));
        assert_eq!(pgm.len(), header.len() + map.width * map.height);
        let body = &pgm[header.len()..];
        assert_eq!(body.iter().filter(|b| **b == 0).count(), 1);
        assert_eq!(body.iter().filter(|b| **b == 254).count(), map.free_cells());
        assert!(map.yaml("m.pgm").contains("origin: ["));
    }

    #[test]
    fn a_map_too_large_is_refused_with_the_size() {
        let ranges = [29.0_f32];
        let mut v = view(&ranges);
        v.range_max_m = 80.0;
        let far = Pose2D {
            x_m: 50_000.0,
            ..Pose2D::default()
        };
        let Err(e) = build(
            &[(Pose2D::default(), v), (far, v)],
            &MapperConfig::default(),
        ) else {
            panic!("a map of a million by a thousand cells was built");
        };
        assert!(e.contains("more than 16777216"), "{e}");
    }

    #[test]
    fn bresenham_visits_every_cell_once_from_end_to_end() {
        let mut cells = Vec::new();
        line((0, 0), (5, 2), |c| cells.push(c));
        assert_eq!(cells.first(), Some(&(0, 0)));
        assert_eq!(cells.last(), Some(&(5, 2)));
        assert_eq!(cells.len(), 6);
    }
}
