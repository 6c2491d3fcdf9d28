//! `ekf_lines`: RoboX's own localization method (Arras, Tomatis, Jensen & Siegwart 2001;
//! Siegwart & Nourbakhsh, *Autonomous Mobile Robots*, ch. 5.6.8). One Gaussian over
//! (x, y, θ):
//!
//! - **predict** with the odometry motion model (rotate, translate, rotate), linearised: the
//!   covariance grows by the same `alpha1`–`alpha4` variances Monte Carlo localization samples;
//! - **extract** the scan's lines by split-and-merge with total-least-squares fits
//!   ([`crate::lines`]);
//! - **match** each to the map segment whose predicted (α, r) is nearest in Mahalanobis
//!   distance inside the χ²₂(95 %) gate, and whose extent overlaps the observed line's;
//! - **update** with every matched line ([`crate::lines::update`]).
//!
//! The map's segments are a polygon world's straight edges (its walls and polygons; circles
//! left out), or, for a grid map, lines extracted once from virtual scans of it
//! ([`MapLines::from_grid`]).
//!
//! An EKF holds one hypothesis: it cannot localize globally or find a kidnapped robot by
//! itself. The [`crate::localizer::Localizer`] does that for both methods, by correlative scan
//! matching; the EKF takes the best place found as its mean ([`Filter::seed`]).
//!
//! Pure: the map, the odometry and the scan in; the estimate out.

use rand::rngs::StdRng;
use serde::Deserialize;
use strata_core::grid::OccupancyGrid;
use strata_interfaces::msg::Pose2D;

use crate::field::LikelihoodField;
use crate::filter::Filter;
use crate::frames::{compose, wrap};
use crate::lines::{self, Line, Pairing, SplitMerge, CHI2_2_95};
use crate::mcl::{require_non_negative, require_positive, Beams, Estimate, ScanView, UpdateReport};
use crate::motion::{rotation_size, OdometryDelta};
use crate::search::Candidate;

/// The `ekf_lines` table of a localization process's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfConfig {
    /// Rotation noise from rotation (as `mcl.alpha1`).
    pub alpha1: f64,
    /// Rotation noise from translation.
    pub alpha2: f64,
    /// Translation noise from translation.
    pub alpha3: f64,
    /// Translation noise from rotation.
    pub alpha4: f64,
    /// Translation that triggers an update, metres.
    pub update_min_d: f64,
    /// Rotation that triggers an update, radians.
    pub update_min_a: f64,
    /// Beams per scan the map-match checks use (the lines come from every beam).
    pub laser_max_beams: usize,
    /// A point farther than this from its segment's line splits it, metres.
    pub split_m: f64,
    /// Consecutive points farther apart than this start a new segment, metres.
    pub gap_m: f64,
    /// Lines of fewer points are dropped.
    pub min_points: usize,
    /// Lines shorter than this are dropped, metres (also the shortest map segment).
    pub min_length_m: f64,
    /// The laser's range noise, metres (the lines' covariances).
    pub sigma_range_m: f64,
    /// The map's own error, metres: added to every line's r variance (and its ratio to the
    /// line's length to the α variance), since a rasterised or drawn map is not exact.
    pub map_sigma_m: f64,
    /// An observed line matches a map segment only when this share of it lies along the
    /// segment.
    pub min_overlap: f64,
    /// Whether a lost filter searches by itself (as MCL's recovery).
    pub relocalize: bool,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            alpha1: 0.2,
            alpha2: 0.2,
            alpha3: 0.2,
            alpha4: 0.2,
            update_min_d: 0.05,
            update_min_a: 0.05,
            laser_max_beams: 60,
            split_m: 0.05,
            gap_m: 0.3,
            min_points: 8,
            min_length_m: 0.4,
            sigma_range_m: 0.01,
            map_sigma_m: 0.02,
            min_overlap: 0.5,
            relocalize: true,
        }
    }
}

impl EkfConfig {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("split_m", self.split_m),
            ("gap_m", self.gap_m),
            ("min_length_m", self.min_length_m),
            ("sigma_range_m", self.sigma_range_m),
        ];
        require_positive(&positive)?;
        let non_negative = [
            ("alpha1", self.alpha1),
            ("alpha2", self.alpha2),
            ("alpha3", self.alpha3),
            ("alpha4", self.alpha4),
            ("update_min_d", self.update_min_d),
            ("update_min_a", self.update_min_a),
            ("map_sigma_m", self.map_sigma_m),
        ];
        require_non_negative(&non_negative)?;
        if !(self.min_overlap.is_finite() && (0.0..=1.0).contains(&self.min_overlap)) {
            return Err(format!(
                "min_overlap must be 0 to 1, got {}",
                self.min_overlap
            ));
        }
        if self.laser_max_beams < 2 {
            return Err("laser_max_beams must be at least 2".into());
        }
        if self.min_points < 2 {
            return Err("min_points must be at least 2".into());
        }
        Ok(())
    }

    fn split_merge(&self) -> SplitMerge {
        SplitMerge {
            split_m: self.split_m,
            gap_m: self.gap_m,
            min_points: self.min_points,
            min_length_m: self.min_length_m,
            sigma_m: self.sigma_range_m,
        }
    }
}

/// A straight piece of the map, world frame, with its line in polar form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapSegment {
    /// One end (x, y), metres.
    pub a: (f64, f64),
    /// The other end.
    pub b: (f64, f64),
    /// The line's normal direction, radians.
    pub alpha_rad: f64,
    /// The line's distance from the origin, metres (≥ 0).
    pub r_m: f64,
}

impl MapSegment {
    /// The segment from `a` to `b` (`None` when they coincide or are not finite).
    pub fn new(a: (f64, f64), b: (f64, f64)) -> Option<Self> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy);
        if !(len.is_finite() && len > 1e-9) {
            return None;
        }
        let (nx, ny) = (-dy / len, dx / len);
        let mut alpha = ny.atan2(nx);
        let mut r = nx * a.0 + ny * a.1;
        if r < 0.0 {
            r = -r;
            alpha += std::f64::consts::PI;
        }
        Some(Self {
            a,
            b,
            alpha_rad: wrap(alpha),
            r_m: r,
        })
    }

    /// Its length, metres.
    pub fn length_m(&self) -> f64 {
        (self.b.0 - self.a.0).hypot(self.b.1 - self.a.1)
    }

    /// Where `p` falls along it, metres from `a`.
    fn along(&self, p: (f64, f64)) -> f64 {
        let len = self.length_m();
        ((p.0 - self.a.0) * (self.b.0 - self.a.0) + (p.1 - self.a.1) * (self.b.1 - self.a.1)) / len
    }
}

/// The map's segments, once per map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapLines {
    segments: Vec<MapSegment>,
}

impl MapLines {
    /// The segments of `edges` (a polygon world's walls and polygon edges) at least
    /// `min_length_m` long.
    pub fn from_edges(
        edges: impl IntoIterator<Item = ((f64, f64), (f64, f64))>,
        min_length_m: f64,
    ) -> Self {
        Self {
            segments: edges
                .into_iter()
                .filter_map(|(a, b)| MapSegment::new(a, b))
                .filter(|s| s.length_m() >= min_length_m)
                .collect(),
        }
    }

    /// Lines extracted once from a grid map, as the laser would see them: virtual 360° scans
    /// ([`VIRTUAL_BEAMS`] beams, [`VIRTUAL_RANGE_M`]) cast on `grid` from its free places on a
    /// [`VIEWPOINT_SPACING_M`] lattice, each scan's lines found by split-and-merge (split at 1.5
    /// cells, so a diagonal wall's stair of cells stays one line), put in the map frame, and the
    /// pieces of one wall merged ([`merge`]). Outside the grid counts as blocked, as in the
    /// likelihood field; a ray that enters an unknown cell has no return. Walls at any angle
    /// give lines, unlike the grid's own faces.
    pub fn from_grid(grid: &OccupancyGrid, unknown: Option<&[bool]>, min_length_m: f64) -> Self {
        let res = grid.resolution_m;
        let kind = |c: i64, r: i64| -> Cell {
            if c < 0 || r < 0 || c >= grid.width as i64 || r >= grid.height as i64 {
                return Cell::Blocked;
            }
            let i = r as usize * grid.width + c as usize;
            if unknown.is_some_and(|u| u.get(i).copied().unwrap_or(false)) {
                Cell::Unknown
            } else if grid.blocked[i] {
                Cell::Blocked
            } else {
                Cell::Free
            }
        };
        let (w_m, h_m) = (grid.width as f64 * res, grid.height as f64 * res);
        // A coarser lattice on a huge map, so that the extraction stays bounded.
        let spacing = VIEWPOINT_SPACING_M
            .max((w_m * h_m / MAX_VIEWPOINTS as f64).sqrt())
            .max(res);
        let split = SplitMerge {
            split_m: 1.5 * res,
            gap_m: 0.3_f64.max(3.0 * res),
            min_points: 8,
            min_length_m: min_length_m.min(0.4),
            sigma_m: res,
        };
        let mut pieces = Vec::new();
        let (nx, ny) = ((w_m / spacing) as usize, (h_m / spacing) as usize);
        for j in 0..=ny {
            for i in 0..=nx {
                let (x, y) = (
                    grid.origin.x_m + (i as f64 + 0.5) * spacing,
                    grid.origin.y_m + (j as f64 + 0.5) * spacing,
                );
                let cell = |x: f64, y: f64| {
                    kind(
                        ((x - grid.origin.x_m) / res).floor() as i64,
                        ((y - grid.origin.y_m) / res).floor() as i64,
                    )
                };
                // A free place with room round it (not wedged in a wall's stair).
                let roomy = [(0.0, 0.0), (res, 0.0), (-res, 0.0), (0.0, res), (0.0, -res)]
                    .iter()
                    .all(|(dx, dy)| cell(x + dx, y + dy) == Cell::Free);
                if !roomy {
                    continue;
                }
                let points: Vec<(f64, f64)> = (0..VIRTUAL_BEAMS)
                    .filter_map(|k| {
                        let a = k as f64 * std::f64::consts::TAU / VIRTUAL_BEAMS as f64;
                        cast(grid, &kind, (x, y), a, VIRTUAL_RANGE_M)
                            .map(|(hx, hy)| (hx - x, hy - y))
                    })
                    .collect();
                for l in lines::extract(&points, &split) {
                    // Fitted again on the points that lie on it (within half a cell), so that
                    // a neighbouring wall's points near a corner do not tilt it.
                    let (sa, ca) = l.alpha_rad.sin_cos();
                    let along = |p: &(f64, f64)| -p.0 * sa + p.1 * ca;
                    let (t0, t1) = (along(&l.ends[0]), along(&l.ends[1]));
                    let (lo, hi) = (t0.min(t1) - res, t0.max(t1) + res);
                    let on: Vec<(f64, f64)> = points
                        .iter()
                        .filter(|p| {
                            (p.0 * ca + p.1 * sa - l.r_m).abs() <= 0.5 * res
                                && (lo..=hi).contains(&along(p))
                        })
                        .copied()
                        .collect();
                    let Some(l) = lines::fit(&on, res).filter(|l| l.points >= split.min_points)
                    else {
                        continue;
                    };
                    let [p, q] = l.ends;
                    pieces.extend(MapSegment::new((p.0 + x, p.1 + y), (q.0 + x, q.1 + y)));
                }
            }
        }
        Self {
            segments: merge(&pieces, 0.75 * res)
                .into_iter()
                .filter(|s| s.length_m() >= min_length_m)
                .collect(),
        }
    }

    /// The segments.
    pub fn segments(&self) -> &[MapSegment] {
        &self.segments
    }
}

/// Beams of a virtual scan ([`MapLines::from_grid`]).
pub const VIRTUAL_BEAMS: usize = 720;
/// Its range, metres.
pub const VIRTUAL_RANGE_M: f64 = 8.0;
/// The viewpoints' lattice, metres.
pub const VIEWPOINT_SPACING_M: f64 = 1.0;
/// Viewpoints at most (a huge map's lattice is coarser).
pub const MAX_VIEWPOINTS: usize = 5_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cell {
    Free,
    Blocked,
    Unknown,
}

/// The first blocked cell's boundary along the ray from `o` at heading `a` within `max_m`
/// (cell by cell, Amanatides & Woo), or `None`: nothing, or an unknown cell first.
fn cast(
    grid: &OccupancyGrid,
    kind: &impl Fn(i64, i64) -> Cell,
    o: (f64, f64),
    a: f64,
    max_m: f64,
) -> Option<(f64, f64)> {
    let res = grid.resolution_m;
    let (dx, dy) = (a.cos(), a.sin());
    let (gx, gy) = ((o.0 - grid.origin.x_m) / res, (o.1 - grid.origin.y_m) / res);
    let (mut c, mut r) = (gx.floor() as i64, gy.floor() as i64);
    let (sc, sr) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
    let next = |g: f64, d: f64| {
        if d > 0.0 {
            (g.floor() + 1.0 - g) / d
        } else if d < 0.0 {
            (g - g.floor()) / -d
        } else {
            f64::INFINITY
        }
    };
    // Distances (in cells) to the next column and row boundary, and between boundaries.
    let (mut tc, mut tr) = (next(gx, dx), next(gy, dy));
    let (dc, dr) = (
        if dx != 0.0 {
            1.0 / dx.abs()
        } else {
            f64::INFINITY
        },
        if dy != 0.0 {
            1.0 / dy.abs()
        } else {
            f64::INFINITY
        },
    );
    let max_cells = max_m / res;
    loop {
        let t = if tc < tr {
            c += sc;
            let t = tc;
            tc += dc;
            t
        } else {
            r += sr;
            let t = tr;
            tr += dr;
            t
        };
        if t > max_cells {
            return None;
        }
        match kind(c, r) {
            Cell::Free => {}
            Cell::Unknown => return None,
            Cell::Blocked => return Some((o.0 + t * res * dx, o.1 + t * res * dy)),
        }
    }
}

/// The pieces of one wall merged: a segment whose normal is within 2° of a wall's and whose
/// ends lie within `tolerance_m` of its line, overlapping it or within 0.3 m along it, extends
/// it. The longest piece of each wall sets its line (the best seen, least tilted by a corner);
/// the others only extend it.
pub fn merge(pieces: &[MapSegment], tolerance_m: f64) -> Vec<MapSegment> {
    // A merged wall: its line and its extent along it (t, from the foot of the normal).
    struct Wall {
        alpha: f64,
        r: f64,
        lo: f64,
        hi: f64,
    }
    let along = |alpha: f64, p: (f64, f64)| -p.0 * alpha.sin() + p.1 * alpha.cos();
    let off = |w: &Wall, p: (f64, f64)| (p.0 * w.alpha.cos() + p.1 * w.alpha.sin() - w.r).abs();
    let mut walls: Vec<Wall> = Vec::new();
    let mut sorted: Vec<&MapSegment> = pieces.iter().collect();
    sorted.sort_by(|a, b| b.length_m().total_cmp(&a.length_m()));
    for s in sorted {
        let found = walls.iter_mut().find(|w| {
            let (t0, t1) = (along(w.alpha, s.a), along(w.alpha, s.b));
            wrap(w.alpha - s.alpha_rad).abs() < 2f64.to_radians()
                && off(w, s.a) <= tolerance_m
                && off(w, s.b) <= tolerance_m
                && t0.min(t1) <= w.hi + 0.3
                && t0.max(t1) >= w.lo - 0.3
        });
        match found {
            Some(w) => {
                let (t0, t1) = (along(w.alpha, s.a), along(w.alpha, s.b));
                w.lo = w.lo.min(t0.min(t1));
                w.hi = w.hi.max(t0.max(t1));
            }
            None => {
                let (t0, t1) = (along(s.alpha_rad, s.a), along(s.alpha_rad, s.b));
                walls.push(Wall {
                    alpha: s.alpha_rad,
                    r: s.r_m,
                    lo: t0.min(t1),
                    hi: t0.max(t1),
                });
            }
        }
    }
    walls
        .iter()
        .filter_map(|w| {
            let (sa, ca) = w.alpha.sin_cos();
            let at = |t: f64| (w.r * ca - t * sa, w.r * sa + t * ca);
            MapSegment::new(at(w.lo), at(w.hi))
        })
        .collect()
}

/// The line-based EKF.
#[derive(Debug, Clone)]
pub struct EkfLines {
    config: EkfConfig,
    map: MapLines,
    /// The mean and its covariance; `None` before a pose or a seed.
    state: Option<(Pose2D, [[f64; 3]; 3])>,
    /// Lines extracted and matched at the last update.
    extracted: usize,
    matched: usize,
}

impl EkfLines {
    /// A filter on `map`'s segments with no belief yet.
    pub fn new(config: EkfConfig, map: MapLines) -> Result<Self, String> {
        config.validate()?;
        if map.segments.is_empty() {
            return Err("the map has no straight segment for ekf_lines to match".into());
        }
        Ok(Self {
            config,
            map,
            state: None,
            extracted: 0,
            matched: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EkfConfig {
        &self.config
    }

    /// The map's segments.
    pub fn map(&self) -> &MapLines {
        &self.map
    }

    /// Lines extracted at the last update.
    pub fn extracted(&self) -> usize {
        self.extracted
    }

    /// The pairings of `observed` (robot-frame lines) with the map at the belief (`x`, `p`):
    /// each line with the segment nearest in Mahalanobis distance inside the gate whose extent
    /// overlaps it.
    pub fn match_lines(&self, x: Pose2D, p: &[[f64; 3]; 3], observed: &[Line]) -> Vec<Pairing> {
        let map_var = self.config.map_sigma_m * self.config.map_sigma_m;
        observed
            .iter()
            .filter_map(|l| {
                let len = l.length_m.max(1e-3);
                let r_cov = [
                    l.covariance[0] + map_var / (len * len),
                    l.covariance[1],
                    l.covariance[2],
                    l.covariance[3] + map_var,
                ];
                let ends = l.ends.map(|(ex, ey)| {
                    let w = compose(
                        x,
                        Pose2D {
                            x_m: ex,
                            y_m: ey,
                            theta_rad: 0.0,
                        },
                    );
                    (w.x_m, w.y_m)
                });
                self.map
                    .segments
                    .iter()
                    .filter_map(|s| {
                        let d2 = mahalanobis(x, p, s, (l.alpha_rad, l.r_m), &r_cov)?;
                        if d2 > CHI2_2_95 {
                            return None;
                        }
                        let (t0, t1) = (s.along(ends[0]), s.along(ends[1]));
                        let (lo, hi) = (t0.min(t1), t0.max(t1));
                        let overlap = hi.min(s.length_m()) - lo.max(0.0);
                        (overlap >= self.config.min_overlap * (hi - lo)).then_some((d2, s))
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, s)| Pairing {
                        map: (s.alpha_rad, s.r_m),
                        observed: (l.alpha_rad, l.r_m),
                        r_cov,
                    })
            })
            .collect()
    }
}

/// The squared Mahalanobis distance between the observed line `z` (covariance `r_cov`) and
/// segment `s` as the robot at (`x`, `p`) would see it.
fn mahalanobis(
    x: Pose2D,
    p: &[[f64; 3]; 3],
    s: &MapSegment,
    z: (f64, f64),
    r_cov: &[f64; 4],
) -> Option<f64> {
    let ((ha, hr), h) = lines::predict(x, (s.alpha_rad, s.r_m));
    let v = [wrap(z.0 - ha), z.1 - hr];
    let mut m = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            m[i][j] = (0..3)
                .map(|a| (0..3).map(|b| h[i][a] * p[a][b] * h[j][b]).sum::<f64>())
                .sum::<f64>()
                + r_cov[i * 2 + j];
        }
    }
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let d2 =
        (v[0] * (m[1][1] * v[0] - m[0][1] * v[1]) + v[1] * (m[0][0] * v[1] - m[1][0] * v[0])) / det;
    d2.is_finite().then_some(d2)
}

fn diagonal(sigma_xy_m: f64, sigma_theta_rad: f64) -> [[f64; 3]; 3] {
    let (v, t) = (sigma_xy_m * sigma_xy_m, sigma_theta_rad * sigma_theta_rad);
    [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, t]]
}

impl Filter for EkfLines {
    fn init_pose(
        &mut self,
        pose: Pose2D,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        _rng: &mut StdRng,
    ) {
        self.state = Some((pose, diagonal(sigma_xy_m, sigma_theta_rad)));
    }

    fn init_global(&mut self, _field: &LikelihoodField, _rng: &mut StdRng) {
        self.state = None;
    }

    fn init_near(
        &mut self,
        _pose: Pose2D,
        _radius_m: f64,
        _count: usize,
        _field: &LikelihoodField,
        _rng: &mut StdRng,
    ) {
        self.state = None;
    }

    fn seed(
        &mut self,
        found: &[Candidate],
        _share: f64,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        _rng: &mut StdRng,
    ) {
        if let Some(best) = found.first() {
            self.state = Some((best.pose, diagonal(sigma_xy_m, sigma_theta_rad)));
        }
    }

    fn ready(&self) -> bool {
        self.state.is_some()
    }

    fn moved_enough(&self, delta: &OdometryDelta) -> bool {
        delta.trans >= self.config.update_min_d || delta.turn().abs() >= self.config.update_min_a
    }

    fn max_beams(&self) -> usize {
        self.config.laser_max_beams
    }

    fn recovers(&self) -> bool {
        self.config.relocalize
    }

    /// x' = x ⊕ (rot1, trans, rot2); P' = G P Gᵀ + V M Vᵀ, with M the odometry motion
    /// model's variances (*Probabilistic Robotics* Table 5.6, the EKF's linearisation).
    fn predict(&mut self, d: &OdometryDelta, _rng: &mut StdRng) {
        let Some((x, p)) = self.state.as_mut() else {
            return;
        };
        let c = &self.config;
        let heading = x.theta_rad + d.rot1;
        let (s, co) = heading.sin_cos();
        let g = [
            [1.0, 0.0, -d.trans * s],
            [0.0, 1.0, d.trans * co],
            [0.0, 0.0, 1.0],
        ];
        let v = [
            [-d.trans * s, co, 0.0],
            [d.trans * co, s, 0.0],
            [1.0, 0.0, 1.0],
        ];
        let (r1, r2, t) = (rotation_size(d.rot1), rotation_size(d.rot2), d.trans);
        let m = [
            c.alpha1 * r1 * r1 + c.alpha2 * t * t,
            c.alpha3 * t * t + c.alpha4 * (r1 * r1 + r2 * r2),
            c.alpha1 * r2 * r2 + c.alpha2 * t * t,
        ];
        let mut next = [[0.0; 3]; 3];
        for (i, row) in next.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                let gpg: f64 = (0..3)
                    .map(|a| (0..3).map(|b| g[i][a] * p[a][b] * g[j][b]).sum::<f64>())
                    .sum();
                let vmv: f64 = (0..3).map(|a| v[i][a] * m[a] * v[j][a]).sum();
                *cell = gpg + vmv;
            }
        }
        *p = next;
        *x = Pose2D {
            x_m: x.x_m + d.trans * co,
            y_m: x.y_m + d.trans * s,
            theta_rad: wrap(heading + d.rot2),
        };
    }

    fn roughen(&mut self, sigma_xy_m: f64, sigma_theta_rad: f64, _rng: &mut StdRng) {
        if let Some((_, p)) = self.state.as_mut() {
            p[0][0] += sigma_xy_m * sigma_xy_m;
            p[1][1] += sigma_xy_m * sigma_xy_m;
            p[2][2] += sigma_theta_rad * sigma_theta_rad;
        }
    }

    fn set_searching(&mut self, _searching: bool) {}

    fn update(
        &mut self,
        _field: &LikelihoodField,
        beams: &Beams,
        scan: &ScanView<'_>,
        _rng: &mut StdRng,
    ) -> UpdateReport {
        let mut report = UpdateReport {
            beams: beams.endpoints.len(),
            non_finite: beams.non_finite,
            n_eff: 1.0,
            particles: 0,
            ..UpdateReport::default()
        };
        let Some((x, p)) = self.state else {
            return report;
        };
        let all = Beams::select(scan, scan.ranges_m.len().max(2));
        let observed = lines::extract(&all.endpoints, &self.config.split_merge());
        let pairings = self.match_lines(x, &p, &observed);
        let u = lines::update(x, p, &pairings);
        let mut cov = u.covariance;
        // Kept symmetric against rounding.
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let m = 0.5 * (cov[a][b] + cov[b][a]);
            cov[a][b] = m;
            cov[b][a] = m;
        }
        self.state = Some((u.pose, cov));
        self.extracted = observed.len();
        self.matched = u.accepted;
        report.particles = u.accepted;
        report
    }

    fn estimate(&self) -> Option<Estimate> {
        let (x, p) = self.state?;
        Some(Estimate {
            pose: x,
            covariance: [
                p[0][0], p[0][1], p[0][2], p[1][0], p[1][1], p[1][2], p[2][0], p[2][1], p[2][2],
            ],
            cluster_weight: 1.0,
            clusters: 1,
            particles: 0,
            n_eff: 1.0,
        })
    }

    fn size(&self) -> usize {
        self.matched
    }

    fn n_eff(&self) -> f64 {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use strata_interfaces::msg::Point2D;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    const RES: f64 = 0.05;

    /// A `w × h` grid of 5 cm cells from the origin, cell (column, row) blocked as `blocked` says.
    fn grid(w: usize, h: usize, blocked: impl Fn(usize, usize) -> bool) -> OccupancyGrid {
        OccupancyGrid {
            origin: Point2D { x_m: 0.0, y_m: 0.0 },
            width: w,
            height: h,
            resolution_m: RES,
            blocked: (0..w * h).map(|i| blocked(i % w, i / w)).collect(),
        }
    }

    #[test]
    fn a_segment_has_its_lines_normal_and_distance() {
        let s = MapSegment::new((0.0, 1.0), (2.0, 1.0)).unwrap();
        assert!(close(s.alpha_rad, std::f64::consts::FRAC_PI_2) && close(s.r_m, 1.0));
        let s = MapSegment::new((1.0, 2.0), (1.0, 0.0)).unwrap();
        assert!(close(s.alpha_rad, 0.0) && close(s.r_m, 1.0), "{s:?}");
        let s = MapSegment::new((0.0, -1.0), (2.0, -1.0)).unwrap();
        assert!(close(s.alpha_rad, -std::f64::consts::FRAC_PI_2) && close(s.r_m, 1.0));
        // x + y = 2: α = 45°, r = √2.
        let s = MapSegment::new((2.0, 0.0), (0.0, 2.0)).unwrap();
        assert!(close(s.alpha_rad, std::f64::consts::FRAC_PI_4));
        assert!(close(s.r_m, std::f64::consts::SQRT_2));
        assert!(MapSegment::new((1.0, 1.0), (1.0, 1.0)).is_none());
    }

    /// A 6 m × 4 m room whose walls are one cell thick: four lines on the faces, each a cell
    /// inside the border (the border cells are the walls), 5.9 m and 3.9 m long.
    #[test]
    fn a_grid_rooms_faces_are_its_four_inner_walls() {
        let (w, h) = (120, 80);
        let grid = grid(w, h, |c, r| c == 0 || r == 0 || c == w - 1 || r == h - 1);
        let lines = MapLines::from_grid(&grid, None, 0.4);
        let mut got: Vec<(f64, f64, f64)> = lines
            .segments()
            .iter()
            .map(|s| (s.alpha_rad.to_degrees().round(), s.r_m, s.length_m()))
            .collect();
        got.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        // (α, r) as seen from the origin: the faces x = 0.05 and 5.95, y = 0.05 and 3.95, to
        // a few millimetres (a corner's points tilt the pieces next to it a little), and each
        // whole but for the last few centimetres into the corners.
        let want = [
            (0.0, 0.05, 3.9),
            (0.0, 5.95, 3.9),
            (90.0, 0.05, 5.9),
            (90.0, 3.95, 5.9),
        ];
        assert_eq!(got.len(), 4, "{got:?}");
        for (g, w) in got.iter().zip(want) {
            assert!(
                g.0 == w.0 && (g.1 - w.1).abs() < 0.005 && (g.2 - w.2).abs() < 0.05,
                "{got:?}"
            );
        }
        // The same room with its left half unknown: the left wall's face is none.
        let unknown: Vec<bool> = (0..w * h).map(|i| i % w < 2).collect();
        let half = MapLines::from_grid(&grid, Some(&unknown), 0.4);
        assert_eq!(half.segments().len(), 3);
    }

    /// A 4 m square room turned 20° on a grid of 5 cm cells: its walls are stairs of cells, and
    /// still give four lines along them, within half a degree and a centimetre.
    #[test]
    fn a_turned_rooms_stairs_of_cells_give_its_four_walls() {
        let (c, turn) = (3.5, 20f64.to_radians());
        let grid = grid(140, 140, |i, j| {
            let (dx, dy) = (i as f64 * RES + 0.025 - c, j as f64 * RES + 0.025 - c);
            let (u, v) = (
                dx * turn.cos() + dy * turn.sin(),
                -dx * turn.sin() + dy * turn.cos(),
            );
            u.abs() > 2.0 || v.abs() > 2.0
        });
        let lines = MapLines::from_grid(&grid, None, 1.0);
        assert_eq!(lines.segments().len(), 4, "{:?}", lines.segments());
        for s in lines.segments() {
            // Each wall is 2 m from the centre, its normal a multiple of 90° from 20°.
            let off = (s.alpha_rad - turn).rem_euclid(std::f64::consts::FRAC_PI_2);
            let off = off.min(std::f64::consts::FRAC_PI_2 - off);
            assert!(off < 0.5f64.to_radians(), "{s:?}");
            let (sa, ca) = s.alpha_rad.sin_cos();
            let from_centre = (c * ca + c * sa - s.r_m).abs();
            assert!(
                (from_centre - 2.0).abs() < 0.01 + RES,
                "{s:?}: {from_centre}"
            );
            assert!(s.length_m() > 3.0, "{s:?}");
        }
    }

    /// From P = 0 at θ = 0, a 1 m drive straight on with every α = 0.2: M = diag(0.2, 0.2,
    /// 0.2) (α₂t², α₃t², α₂t²), V = [[0, 1, 0], [1, 0, 0], [1, 0, 1]], so
    /// P = V M Vᵀ = [[0.2, 0, 0], [0, 0.2, 0.2], [0, 0.2, 0.4]]: the translation's noise along x,
    /// the first rotation's across (1 m lever) and in θ, the second's in θ too.
    #[test]
    fn one_prediction_from_a_certain_pose_has_the_motion_models_covariance() {
        let lines = MapLines::from_edges([((0.0, 0.0), (1.0, 0.0))], 0.4);
        let mut f = EkfLines::new(EkfConfig::default(), lines).unwrap();
        let mut rng = StdRng::seed_from_u64(1);
        f.init_pose(Pose2D::default(), 0.0, 0.0, &mut rng);
        f.predict(
            &OdometryDelta {
                rot1: 0.0,
                trans: 1.0,
                rot2: 0.0,
            },
            &mut rng,
        );
        let e = f.estimate().unwrap();
        assert!(close(e.pose.x_m, 1.0) && close(e.pose.y_m, 0.0) && close(e.pose.theta_rad, 0.0));
        let want = [0.2, 0.0, 0.0, 0.0, 0.2, 0.2, 0.0, 0.2, 0.4];
        for (g, w) in e.covariance.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{:?}", e.covariance);
        }
    }

    /// Noise-free odometry moves the mean exactly as the odometry, and leaves a certain
    /// covariance certain.
    #[test]
    fn noise_free_odometry_moves_the_mean_as_the_odometry() {
        let quiet = EkfConfig {
            alpha1: 0.0,
            alpha2: 0.0,
            alpha3: 0.0,
            alpha4: 0.0,
            ..EkfConfig::default()
        };
        let lines = MapLines::from_edges([((0.0, 0.0), (1.0, 0.0))], 0.4);
        let mut f = EkfLines::new(quiet, lines).unwrap();
        let mut rng = StdRng::seed_from_u64(1);
        let (a, b) = (
            Pose2D {
                x_m: 1.0,
                y_m: 1.0,
                theta_rad: 0.0,
            },
            Pose2D {
                x_m: 2.0,
                y_m: 2.0,
                theta_rad: 1.0,
            },
        );
        f.init_pose(a, 0.0, 0.0, &mut rng);
        f.predict(&OdometryDelta::between(a, b), &mut rng);
        let e = f.estimate().unwrap();
        assert!((e.pose.x_m - 2.0).abs() < 1e-12 && (e.pose.y_m - 2.0).abs() < 1e-12);
        assert!((e.pose.theta_rad - 1.0).abs() < 1e-12);
        assert!(e.covariance.iter().all(|v| v.abs() < 1e-15));
    }
}
