//! Worlds: an arena with circle and polygon obstacles, or an occupancy grid (Moving AI `.map`),
//! plus moving and appearing obstacles. Ray casting and distance queries. Pure, apart from
//! [`load`], which reads a world file.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use strata_interfaces::msg::Point2D;

use crate::FileError;

/// A circle obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    /// Centre x, metres.
    pub x_m: f64,
    /// Centre y, metres.
    pub y_m: f64,
    /// Radius, metres.
    pub radius_m: f64,
}

/// A polygon obstacle (vertices in order, closed implicitly).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Polygon {
    /// Vertices `[x, y]`, metres.
    pub points: Vec<[f64; 2]>,
}

/// When an appearing obstacle appears.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trigger {
    /// At this deployment time, seconds.
    pub at_s: Option<f64>,
    /// When the robot comes within `within_m` of this point.
    pub robot_near: Option<[f64; 2]>,
    /// Distance for `robot_near`, metres.
    #[serde(default = "one_m")]
    pub within_m: f64,
}

fn one_m() -> f64 {
    1.0
}

/// A circular obstacle that moves along waypoints, or with constant velocity.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mover {
    /// Radius, metres.
    pub radius_m: f64,
    /// Waypoints `[x, y]` visited in order (the first is the start).
    #[serde(default)]
    pub waypoints: Vec<[f64; 2]>,
    /// Speed along the waypoints, m/s.
    #[serde(default)]
    pub speed_mps: f64,
    /// Go back to the first waypoint after the last (else stop there).
    #[serde(default = "yes")]
    pub cycle: bool,
    /// Constant velocity `[vx, vy]` from `waypoints[0]`, m/s (instead of following waypoints).
    pub velocity_mps: Option<[f64; 2]>,
    /// A pause at every waypoint reached (a person stopping to look, or turning back at the
    /// end of a lane), seconds. The first waypoint's pause comes when it is reached again.
    #[serde(default)]
    pub dwell_s: f64,
    /// Where along its walk the mover is at time 0: as if it had set off `phase_s` earlier,
    /// seconds (so walkers on one lane pattern need not start together).
    #[serde(default)]
    pub phase_s: f64,
}

fn yes() -> bool {
    true
}

/// An obstacle hidden until its trigger fires (to block the robot's path).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Appearing {
    /// The obstacle.
    pub circle: Circle,
    /// When it appears.
    pub trigger: Trigger,
}

/// The TOML world file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// Arena size; walls surround it.
    pub arena: Option<Arena>,
    /// A Moving AI `.map` file (relative to the world file) instead of an arena.
    pub grid_map: Option<GridMapRef>,
    /// A ROS map_server map (`.yaml` beside its `.pgm`, relative to the world file).
    pub ros_map: Option<PathBuf>,
    /// Static circles.
    #[serde(default, rename = "circle")]
    pub circles: Vec<Circle>,
    /// Static polygons.
    #[serde(default, rename = "polygon")]
    pub polygons: Vec<Polygon>,
    /// Moving obstacles.
    #[serde(default, rename = "mover")]
    pub movers: Vec<Mover>,
    /// Appearing obstacles.
    #[serde(default, rename = "appearing")]
    pub appearing: Vec<Appearing>,
}

/// `[arena]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// Width (x), metres.
    pub width_m: f64,
    /// Height (y), metres.
    pub height_m: f64,
}

/// `[grid_map]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridMapRef {
    /// The `.map` file.
    pub file: PathBuf,
    /// Cell size, metres.
    pub resolution_m: f64,
}

/// An occupancy grid in the map frame (shared with the planner and behaviors).
pub use crate::grid::OccupancyGrid as Grid;

/// Parses a Moving AI `.map` file (see [`crate::grid`]) into a grid of `resolution_m`
/// cells. The file's first row is the top (max y).
pub fn parse_movingai(file: &Path, text: &str, resolution_m: f64) -> Result<Grid, FileError> {
    let g = crate::grid::parse_movingai(file, text)?;
    let mut blocked = vec![true; g.width * g.height];
    for (file_row, cells) in g.passable.chunks(g.width).enumerate() {
        let row = g.height - 1 - file_row;
        for (c, &free) in cells.iter().enumerate() {
            blocked[row * g.width + c] = !free;
        }
    }
    Ok(Grid {
        origin: Point2D::default(),
        width: g.width,
        height: g.height,
        resolution_m,
        blocked,
    })
}

/// A ROS map_server map description (`<map>.yaml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RosMapYaml {
    /// The image file, relative to the YAML file.
    pub image: PathBuf,
    /// Cell size, metres.
    pub resolution: f64,
    /// Pose `[x, y, yaw]` of the lower-left pixel (yaw must be 0).
    pub origin: [f64; 3],
    /// 1: white is occupied.
    #[serde(default)]
    pub negate: u8,
    /// Occupancy probability above which a cell is occupied.
    pub occupied_thresh: f64,
    /// Occupancy probability below which a cell is free.
    pub free_thresh: f64,
    /// `trinary` (default), `scale` or `raw`; only the thresholds matter here.
    #[serde(default)]
    pub mode: Option<String>,
}

/// Reads a ROS map_server map (YAML + PGM). Cells that are neither free nor occupied (unknown)
/// count as blocked: the robot must not drive into unmapped space.
pub fn load_ros_map(yaml_path: &Path) -> Result<Grid, FileError> {
    load_ros_map_layers(yaml_path).map(|(grid, _)| grid)
}

/// Reads a ROS map_server map as [`load_ros_map`] does, with its unknown cells (neither free
/// nor occupied) marked apart: a localizer treats them as no wall.
pub fn load_ros_map_layers(yaml_path: &Path) -> Result<(Grid, Vec<bool>), FileError> {
    let text = std::fs::read_to_string(yaml_path)
        .map_err(|e| FileError::at(yaml_path, None, format!("cannot read: {e}")))?;
    let meta: RosMapYaml = serde_yaml::from_str(&text)
        .map_err(|e| FileError::at(yaml_path, e.location().map(|l| l.line()), e.to_string()))?;
    if !(meta.resolution.is_finite() && meta.resolution > 0.0) {
        return Err(FileError::at(
            yaml_path,
            None,
            "resolution must be positive",
        ));
    }
    if meta.origin[2] != 0.0 {
        return Err(FileError::at(
            yaml_path,
            None,
            "rotated map origins (yaw != 0) are not supported",
        ));
    }
    if !(0.0..=1.0).contains(&meta.free_thresh)
        || !(0.0..=1.0).contains(&meta.occupied_thresh)
        || meta.free_thresh > meta.occupied_thresh
    {
        return Err(FileError::at(
            yaml_path,
            None,
            "need 0 <= free_thresh <= occupied_thresh <= 1",
        ));
    }
    let image_path = yaml_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&meta.image);
    let img = image::open(&image_path)
        .map_err(|e| FileError::at(&image_path, None, format!("cannot read the map image: {e}")))?
        .to_luma8();
    let (width, height) = crate::grid::check_size(f64::from(img.width()), f64::from(img.height()))
        .map_err(|m| FileError::at(&image_path, None, m))?;
    let mut blocked = vec![true; width * height];
    let mut unknown = vec![false; width * height];
    for (x, y, px) in img.enumerate_pixels() {
        let value = f64::from(px.0[0]) / 255.0;
        let occupancy = if meta.negate == 1 { value } else { 1.0 - value };
        let free = occupancy < meta.free_thresh;
        // Image row 0 is the top of the map.
        let row = height - 1 - y as usize;
        blocked[row * width + x as usize] = !free;
        unknown[row * width + x as usize] = !free && occupancy <= meta.occupied_thresh;
    }
    let grid = Grid {
        origin: Point2D {
            x_m: meta.origin[0],
            y_m: meta.origin[1],
        },
        width,
        height,
        resolution_m: meta.resolution,
        blocked,
    };
    Ok((grid, unknown))
}

/// The static part of a world plus its dynamic obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Arena size (walls around it), when not a grid world.
    pub arena: Option<Arena>,
    /// Grid, for grid worlds.
    pub grid: Option<Grid>,
    /// Static circles.
    pub circles: Vec<Circle>,
    /// Static polygons, as vertex lists.
    pub polygons: Vec<Vec<Point2D>>,
    /// Moving obstacles.
    pub movers: Vec<Mover>,
    /// Appearing obstacles.
    pub appearing: Vec<Appearing>,
}

/// Reads a world: a TOML world file, or a Moving AI `.map` directly (1 m cells).
pub fn load(path: &Path) -> Result<World, FileError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| FileError::at(path, None, format!("cannot read: {e}")))?;
    if path.extension().is_some_and(|e| e == "map") {
        let grid = parse_movingai(path, &text, 1.0)?;
        return Ok(World::from_grid(grid));
    }
    if path.extension().is_some_and(|e| e == "yaml" || e == "yml") {
        return Ok(World::from_grid(load_ros_map(path)?));
    }
    let file: WorldFile = crate::config::from_str(path, &text)?;
    let grid = match &file.grid_map {
        Some(g) => {
            let map_path = path.parent().unwrap_or(Path::new(".")).join(&g.file);
            let map_text = std::fs::read_to_string(&map_path)
                .map_err(|e| FileError::at(&map_path, None, format!("cannot read: {e}")))?;
            if !(g.resolution_m.is_finite() && g.resolution_m > 0.0) {
                return Err(FileError::at(
                    path,
                    None,
                    "grid_map.resolution_m must be positive",
                ));
            }
            Some(parse_movingai(&map_path, &map_text, g.resolution_m)?)
        }
        None => match &file.ros_map {
            Some(yaml) => Some(load_ros_map(
                &path.parent().unwrap_or(Path::new(".")).join(yaml),
            )?),
            None => None,
        },
    };
    if file.grid_map.is_some() && file.ros_map.is_some() {
        return Err(FileError::at(
            path,
            None,
            "set grid_map or ros_map, not both",
        ));
    }
    if grid.is_none() && file.arena.is_none() {
        return Err(FileError::at(
            path,
            None,
            "a world needs an [arena] or a [grid_map]",
        ));
    }
    let world = World {
        arena: file.arena,
        grid,
        circles: file.circles,
        polygons: file
            .polygons
            .iter()
            .map(|p| {
                p.points
                    .iter()
                    .map(|&[x, y]| Point2D { x_m: x, y_m: y })
                    .collect()
            })
            .collect(),
        movers: file.movers,
        appearing: file.appearing,
    };
    world.validate().map_err(|m| FileError::at(path, None, m))?;
    Ok(world)
}

/// Distance from `p` to segment `a`–`b`.
fn segment_distance(p: Point2D, a: Point2D, b: Point2D) -> f64 {
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p.x_m - a.x_m) * dx + (p.y_m - a.y_m) * dy) / len2).clamp(0.0, 1.0)
    };
    (p.x_m - (a.x_m + t * dx)).hypot(p.y_m - (a.y_m + t * dy))
}

fn inside_polygon(p: Point2D, poly: &[Point2D]) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a.y_m > p.y_m) != (b.y_m > p.y_m)
            && p.x_m < (b.x_m - a.x_m) * (p.y_m - a.y_m) / (b.y_m - a.y_m) + a.x_m
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Ray from `o` along unit `d` against segment `a`–`b`: distance, if hit.
fn ray_segment(o: Point2D, d: (f64, f64), a: Point2D, b: Point2D) -> Option<f64> {
    let e = (b.x_m - a.x_m, b.y_m - a.y_m);
    let denom = d.0 * e.1 - d.1 * e.0;
    if denom.abs() < 1e-12 {
        return None;
    }
    let w = (a.x_m - o.x_m, a.y_m - o.y_m);
    let t = (w.0 * e.1 - w.1 * e.0) / denom;
    let u = (w.0 * d.1 - w.1 * d.0) / denom;
    (t >= 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
}

/// Ray from `o` along unit `d` against a circle: distance to the first crossing, if hit.
fn ray_circle(o: Point2D, d: (f64, f64), c: Point2D, r: f64) -> Option<f64> {
    let (fx, fy) = (o.x_m - c.x_m, o.y_m - c.y_m);
    let b = fx * d.0 + fy * d.1;
    let cc = fx * fx + fy * fy - r * r;
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t1 = -b - s;
    let t2 = -b + s;
    if t1 >= 0.0 {
        Some(t1)
    } else if t2 >= 0.0 {
        Some(0.0) // inside the circle
    } else {
        None
    }
}

/// A dynamic circle at some moment (a mover's or an appeared obstacle's position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicCircle {
    /// Centre.
    pub centre: Point2D,
    /// Radius, metres.
    pub radius_m: f64,
    /// Velocity, m/s.
    pub velocity: (f64, f64),
}

impl World {
    /// No obstacles at all.
    pub fn open_space() -> Self {
        World {
            arena: None,
            grid: None,
            circles: Vec::new(),
            polygons: Vec::new(),
            movers: Vec::new(),
            appearing: Vec::new(),
        }
    }

    /// A grid world.
    pub fn from_grid(grid: Grid) -> Self {
        World {
            arena: None,
            grid: Some(grid),
            circles: Vec::new(),
            polygons: Vec::new(),
            movers: Vec::new(),
            appearing: Vec::new(),
        }
    }

    fn validate(&self) -> Result<(), String> {
        if let Some(a) = self.arena {
            if !(a.width_m > 0.0
                && a.height_m > 0.0
                && a.width_m.is_finite()
                && a.height_m.is_finite())
            {
                return Err("arena size must be positive".into());
            }
        }
        for (i, c) in self.circles.iter().enumerate() {
            if !(c.radius_m > 0.0
                && c.x_m.is_finite()
                && c.y_m.is_finite()
                && c.radius_m.is_finite())
            {
                return Err(format!(
                    "circle {i}: centre must be finite and radius positive"
                ));
            }
        }
        for (i, p) in self.polygons.iter().enumerate() {
            if p.len() < 3 || !p.iter().all(|v| v.x_m.is_finite() && v.y_m.is_finite()) {
                return Err(format!("polygon {i}: needs at least 3 finite vertices"));
            }
        }
        for (i, m) in self.movers.iter().enumerate() {
            if m.waypoints.is_empty() || !(m.radius_m.is_finite() && m.radius_m > 0.0) {
                return Err(format!(
                    "mover {i}: needs a radius and at least one waypoint"
                ));
            }
            if m.velocity_mps.is_none()
                && m.waypoints.len() > 1
                && !(m.speed_mps.is_finite() && m.speed_mps > 0.0)
            {
                return Err(format!("mover {i}: speed_mps must be positive"));
            }
            if !(m.dwell_s.is_finite() && m.dwell_s >= 0.0) {
                return Err(format!("mover {i}: dwell_s must be zero or more"));
            }
            if !(m.phase_s.is_finite() && m.phase_s >= 0.0) {
                return Err(format!("mover {i}: phase_s must be zero or more"));
            }
        }
        for (i, a) in self.appearing.iter().enumerate() {
            if a.trigger.at_s.is_none() && a.trigger.robot_near.is_none() {
                return Err(format!("appearing {i}: trigger needs at_s or robot_near"));
            }
        }
        Ok(())
    }

    /// The walls of the arena as segments.
    /// The static world's straight edges: the arena's walls and every polygon's edges (not
    /// circles, not a grid's cells). Line-feature localization matches its lines to these.
    pub fn edges(&self) -> Vec<(Point2D, Point2D)> {
        let mut out = self.walls();
        for poly in &self.polygons {
            for i in 0..poly.len() {
                out.push((poly[i], poly[(i + 1) % poly.len()]));
            }
        }
        out
    }

    fn walls(&self) -> Vec<(Point2D, Point2D)> {
        let Some(a) = self.arena else {
            return Vec::new();
        };
        let p = |x, y| Point2D { x_m: x, y_m: y };
        let (w, h) = (a.width_m, a.height_m);
        vec![
            (p(0.0, 0.0), p(w, 0.0)),
            (p(w, 0.0), p(w, h)),
            (p(w, h), p(0.0, h)),
            (p(0.0, h), p(0.0, 0.0)),
        ]
    }

    /// Positions of the movers at time `t_s`.
    pub fn movers_at(&self, t_s: f64) -> Vec<DynamicCircle> {
        self.movers.iter().map(|m| mover_at(m, t_s)).collect()
    }

    /// Distance from `p` to the nearest static obstacle surface (negative inside one).
    pub fn static_distance(&self, p: Point2D) -> f64 {
        let mut best = self.shape_distance(p);
        if let Some(g) = &self.grid {
            best = best.min(grid_distance(g, p, 3.0));
        }
        best
    }

    /// The map-frame rectangle the world covers: the arena, else the grid, else the shapes'
    /// bounding box with a 1 m margin; `None` for open space.
    pub fn bounds(&self) -> Option<(Point2D, Point2D)> {
        let p = |x, y| Point2D { x_m: x, y_m: y };
        if let Some(a) = self.arena {
            return Some((p(0.0, 0.0), p(a.width_m, a.height_m)));
        }
        if let Some(g) = &self.grid {
            return Some((
                g.origin,
                p(
                    g.origin.x_m + g.width as f64 * g.resolution_m,
                    g.origin.y_m + g.height as f64 * g.resolution_m,
                ),
            ));
        }
        let mut pts: Vec<Point2D> = self.polygons.iter().flatten().copied().collect();
        for c in &self.circles {
            pts.push(p(c.x_m - c.radius_m, c.y_m - c.radius_m));
            pts.push(p(c.x_m + c.radius_m, c.y_m + c.radius_m));
        }
        let (mut lo, mut hi) = (
            p(f64::INFINITY, f64::INFINITY),
            p(-f64::INFINITY, -f64::INFINITY),
        );
        for q in pts {
            lo = p(lo.x_m.min(q.x_m), lo.y_m.min(q.y_m));
            hi = p(hi.x_m.max(q.x_m), hi.y_m.max(q.y_m));
        }
        lo.x_m
            .is_finite()
            .then(|| (p(lo.x_m - 1.0, lo.y_m - 1.0), p(hi.x_m + 1.0, hi.y_m + 1.0)))
    }

    /// The static world (walls, circles, polygons, the grid; not movers or obstacles that
    /// appear later) as an occupancy grid of `resolution_m` cells over [`World::bounds`]: a cell
    /// is blocked when its centre lies within half a cell of an obstacle or inside one.
    /// `None` for open space.
    pub fn rasterize(&self, resolution_m: f64) -> Result<Option<Grid>, String> {
        let Some((width, height)) = self.raster_size(resolution_m)? else {
            return Ok(None);
        };
        let (lo, _) = self.bounds().expect("a raster size means bounds");
        let mut out = Grid {
            origin: lo,
            width,
            height,
            resolution_m,
            blocked: vec![false; width * height],
        };
        for r in 0..height {
            for c in 0..width {
                let (x, y) = out.centre((c, r));
                let on_grid = self.grid.as_ref().is_some_and(|g| g.blocked_at(x, y));
                out.blocked[r * width + c] =
                    on_grid || self.shape_distance(Point2D { x_m: x, y_m: y }) < 0.5 * resolution_m;
            }
        }
        Ok(Some(out))
    }

    /// The size in cells of [`World::rasterize`]'s grid at `resolution_m` (`None` for open
    /// space), or why it would be too large (more than [`crate::grid::MAX_CELLS`]).
    pub fn raster_size(&self, resolution_m: f64) -> Result<Option<(usize, usize)>, String> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(format!("resolution {resolution_m} m must be positive"));
        }
        let Some((lo, hi)) = self.bounds() else {
            return Ok(None);
        };
        let width = ((hi.x_m - lo.x_m) / resolution_m).ceil().max(1.0);
        let height = ((hi.y_m - lo.y_m) / resolution_m).ceil().max(1.0);
        crate::grid::check_size(width, height)
            .map(Some)
            .map_err(|m| format!("at {resolution_m} m cells, {m}"))
    }

    /// Distance to the walls, circles and polygons (not the grid), negative inside.
    fn shape_distance(&self, p: Point2D) -> f64 {
        let mut best = f64::INFINITY;
        for (a, b) in self.walls() {
            best = best.min(segment_distance(p, a, b));
        }
        if let Some(a) = self.arena {
            if p.x_m < 0.0 || p.y_m < 0.0 || p.x_m > a.width_m || p.y_m > a.height_m {
                best = -best;
            }
        }
        for c in &self.circles {
            best = best.min((p.x_m - c.x_m).hypot(p.y_m - c.y_m) - c.radius_m);
        }
        for poly in &self.polygons {
            let mut d = f64::INFINITY;
            for i in 0..poly.len() {
                d = d.min(segment_distance(p, poly[i], poly[(i + 1) % poly.len()]));
            }
            best = best.min(if inside_polygon(p, poly) { -d } else { d });
        }
        best
    }

    /// Range along a ray from `o` at heading `angle`, up to `max_m`, against static obstacles and
    /// `dynamic` circles.
    pub fn cast(&self, o: Point2D, angle: f64, max_m: f64, dynamic: &[DynamicCircle]) -> f64 {
        let d = (angle.cos(), angle.sin());
        let mut best = max_m;
        for (a, b) in self.walls() {
            if let Some(t) = ray_segment(o, d, a, b) {
                best = best.min(t);
            }
        }
        for c in &self.circles {
            if let Some(t) = ray_circle(
                o,
                d,
                Point2D {
                    x_m: c.x_m,
                    y_m: c.y_m,
                },
                c.radius_m,
            ) {
                best = best.min(t);
            }
        }
        for poly in &self.polygons {
            for i in 0..poly.len() {
                if let Some(t) = ray_segment(o, d, poly[i], poly[(i + 1) % poly.len()]) {
                    best = best.min(t);
                }
            }
        }
        for c in dynamic {
            if let Some(t) = ray_circle(o, d, c.centre, c.radius_m) {
                best = best.min(t);
            }
        }
        if let Some(g) = &self.grid {
            best = best.min(grid_cast(g, o, d, best));
        }
        best
    }
}

/// Where a mover is at `t_s`.
pub fn mover_at(m: &Mover, t_s: f64) -> DynamicCircle {
    let t_s = t_s.max(0.0) + m.phase_s;
    let start = Point2D {
        x_m: m.waypoints[0][0],
        y_m: m.waypoints[0][1],
    };
    if let Some([vx, vy]) = m.velocity_mps {
        return DynamicCircle {
            centre: Point2D {
                x_m: start.x_m + vx * t_s,
                y_m: start.y_m + vy * t_s,
            },
            radius_m: m.radius_m,
            velocity: (vx, vy),
        };
    }
    let pts: Vec<Point2D> = m
        .waypoints
        .iter()
        .map(|&[x, y]| Point2D { x_m: x, y_m: y })
        .collect();
    if pts.len() < 2 {
        return DynamicCircle {
            centre: start,
            radius_m: m.radius_m,
            velocity: (0.0, 0.0),
        };
    }
    let mut legs: Vec<(Point2D, Point2D)> = pts.windows(2).map(|w| (w[0], w[1])).collect();
    if m.cycle {
        legs.push((pts[pts.len() - 1], pts[0]));
    }
    let still = |centre| DynamicCircle {
        centre,
        radius_m: m.radius_m,
        velocity: (0.0, 0.0),
    };
    // Each leg is walked, then its end waited at for the dwell.
    let durations: Vec<(f64, f64)> = legs
        .iter()
        .map(|(a, b)| ((b.x_m - a.x_m).hypot(b.y_m - a.y_m), m.dwell_s))
        .collect();
    let total: f64 = durations
        .iter()
        .map(|(len, dwell)| len / m.speed_mps + dwell)
        .sum();
    let mut t = t_s.max(0.0);
    if m.cycle && total > 0.0 {
        t = t.rem_euclid(total);
    } else if t >= total {
        return still(pts[pts.len() - 1]);
    }
    for ((a, b), (len, dwell)) in legs.iter().zip(&durations) {
        let walk = len / m.speed_mps;
        if t < walk && *len > 0.0 {
            let f = t / walk;
            let (ux, uy) = ((b.x_m - a.x_m) / len, (b.y_m - a.y_m) / len);
            return DynamicCircle {
                centre: Point2D {
                    x_m: a.x_m + f * (b.x_m - a.x_m),
                    y_m: a.y_m + f * (b.y_m - a.y_m),
                },
                radius_m: m.radius_m,
                velocity: (ux * m.speed_mps, uy * m.speed_mps),
            };
        }
        t -= walk;
        if t < *dwell {
            return still(*b);
        }
        t -= dwell;
    }
    still(start)
}

/// Distance to the nearest blocked cell's boundary, searched within `window_m`.
fn grid_distance(g: &Grid, p: Point2D, window_m: f64) -> f64 {
    if g.blocked_at(p.x_m, p.y_m) {
        return -1e-9;
    }
    let p = Point2D {
        x_m: p.x_m - g.origin.x_m,
        y_m: p.y_m - g.origin.y_m,
    };
    let res = g.resolution_m;
    let n = (window_m / res).ceil() as i64;
    let (pc, pr) = ((p.x_m / res).floor() as i64, (p.y_m / res).floor() as i64);
    let mut best = window_m;
    for r in (pr - n)..=(pr + n) {
        for c in (pc - n)..=(pc + n) {
            let out = c < 0 || r < 0 || c >= g.width as i64 || r >= g.height as i64;
            if out || g.blocked[r as usize * g.width + c as usize] {
                let (x0, y0) = (c as f64 * res, r as f64 * res);
                let dx = (x0 - p.x_m).max(0.0).max(p.x_m - (x0 + res));
                let dy = (y0 - p.y_m).max(0.0).max(p.y_m - (y0 + res));
                best = best.min(dx.hypot(dy));
            }
        }
    }
    best
}

/// Ray marching through grid cells (Amanatides–Woo), up to `max_m`.
fn grid_cast(g: &Grid, o: Point2D, d: (f64, f64), max_m: f64) -> f64 {
    let o = Point2D {
        x_m: o.x_m - g.origin.x_m,
        y_m: o.y_m - g.origin.y_m,
    };
    let res = g.resolution_m;
    let (mut c, mut r) = ((o.x_m / res).floor() as i64, (o.y_m / res).floor() as i64);
    let blocked = |c: i64, r: i64| {
        c < 0
            || r < 0
            || c >= g.width as i64
            || r >= g.height as i64
            || g.blocked[r as usize * g.width + c as usize]
    };
    if blocked(c, r) {
        return 0.0;
    }
    let step_c = if d.0 > 0.0 { 1 } else { -1 };
    let step_r = if d.1 > 0.0 { 1 } else { -1 };
    let next_boundary = |cell: i64, step: i64| (cell + i64::from(step > 0)) as f64 * res;
    let mut t_max_c = if d.0.abs() < 1e-12 {
        f64::INFINITY
    } else {
        (next_boundary(c, step_c) - o.x_m) / d.0
    };
    let mut t_max_r = if d.1.abs() < 1e-12 {
        f64::INFINITY
    } else {
        (next_boundary(r, step_r) - o.y_m) / d.1
    };
    let t_delta_c = if d.0.abs() < 1e-12 {
        f64::INFINITY
    } else {
        res / d.0.abs()
    };
    let t_delta_r = if d.1.abs() < 1e-12 {
        f64::INFINITY
    } else {
        res / d.1.abs()
    };
    loop {
        let t = if t_max_c < t_max_r {
            c += step_c;
            let t = t_max_c;
            t_max_c += t_delta_c;
            t
        } else {
            r += step_r;
            let t = t_max_r;
            t_max_r += t_delta_r;
            t
        };
        if t >= max_m {
            return max_m;
        }
        if blocked(c, r) {
            return t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arena() -> World {
        World {
            arena: Some(Arena {
                width_m: 10.0,
                height_m: 5.0,
            }),
            grid: None,
            circles: vec![Circle {
                x_m: 5.0,
                y_m: 2.5,
                radius_m: 0.5,
            }],
            polygons: vec![vec![
                Point2D { x_m: 1.0, y_m: 1.0 },
                Point2D { x_m: 2.0, y_m: 1.0 },
                Point2D { x_m: 2.0, y_m: 2.0 },
                Point2D { x_m: 1.0, y_m: 2.0 },
            ]],
            movers: vec![],
            appearing: vec![],
        }
    }

    #[test]
    fn rays_hit_circles_polygons_and_walls() {
        let w = arena();
        let o = Point2D { x_m: 3.0, y_m: 2.5 };
        assert!(
            (w.cast(o, 0.0, 20.0, &[]) - 1.5).abs() < 1e-9,
            "circle at 4.5"
        );
        assert!(
            (w.cast(o, std::f64::consts::FRAC_PI_2, 20.0, &[]) - 2.5).abs() < 1e-9,
            "top wall"
        );
        let o2 = Point2D { x_m: 3.0, y_m: 1.5 };
        assert!(
            (w.cast(o2, std::f64::consts::PI, 20.0, &[]) - 1.0).abs() < 1e-9,
            "polygon edge x=2"
        );
        assert_eq!(w.cast(o, 0.0, 1.0, &[]), 1.0, "max range");
    }

    #[test]
    fn distances_are_signed() {
        let w = arena();
        assert!((w.static_distance(Point2D { x_m: 5.0, y_m: 3.5 }) - 0.5).abs() < 1e-9);
        assert!(
            w.static_distance(Point2D { x_m: 1.5, y_m: 1.5 }) < 0.0,
            "inside the polygon"
        );
        assert!(
            (w.static_distance(Point2D { x_m: 8.0, y_m: 0.3 }) - 0.3).abs() < 1e-9,
            "wall"
        );
    }

    #[test]
    fn movers_follow_waypoints_and_cycle() {
        let m = Mover {
            radius_m: 0.2,
            waypoints: vec![[0.0, 0.0], [2.0, 0.0]],
            speed_mps: 1.0,
            cycle: true,
            velocity_mps: None,
            dwell_s: 0.0,
            phase_s: 0.0,
        };
        assert!((mover_at(&m, 1.0).centre.x_m - 1.0).abs() < 1e-12);
        assert!(
            (mover_at(&m, 3.0).centre.x_m - 1.0).abs() < 1e-12,
            "on the way back"
        );
        assert!((mover_at(&m, 3.0).velocity.0 + 1.0).abs() < 1e-12);
        let c = Mover {
            velocity_mps: Some([0.5, 0.0]),
            ..m
        };
        assert!((mover_at(&c, 2.0).centre.x_m - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_dwelling_mover_pauses_at_each_waypoint_then_turns_back() {
        let m = Mover {
            radius_m: 0.2,
            waypoints: vec![[0.0, 0.0], [2.0, 0.0]],
            speed_mps: 1.0,
            cycle: true,
            velocity_mps: None,
            dwell_s: 1.5,
            phase_s: 0.0,
        };
        // Out in 2 s, 1.5 s at the far end, back in 2 s, 1.5 s at the start: a 7 s cycle.
        let at = |t: f64| mover_at(&m, t);
        assert!((at(1.0).centre.x_m - 1.0).abs() < 1e-12);
        assert!((at(2.5).centre.x_m - 2.0).abs() < 1e-12);
        assert_eq!(at(2.5).velocity, (0.0, 0.0), "standing at the far end");
        assert!((at(4.5).centre.x_m - 1.0).abs() < 1e-12, "on the way back");
        assert!((at(4.5).velocity.0 + 1.0).abs() < 1e-12);
        assert_eq!(at(6.0).centre.x_m, 0.0);
        assert_eq!(at(6.0).velocity, (0.0, 0.0), "standing at the start");
        assert!((at(8.0).centre.x_m - 1.0).abs() < 1e-12, "the next cycle");
        // Without cycling it ends at the last waypoint.
        let once = Mover {
            cycle: false,
            ..m.clone()
        };
        assert_eq!(mover_at(&once, 100.0).centre.x_m, 2.0);
        // Set off 4.5 s earlier: at time 0 it is where the other is at 4.5 s.
        let late = Mover {
            phase_s: 4.5,
            ..m.clone()
        };
        assert_eq!(mover_at(&late, 0.0), at(4.5));
        let mut w = World::open_space();
        w.movers.push(Mover { dwell_s: -1.0, ..m });
        assert!(w.validate().unwrap_err().contains("dwell_s"));
    }

    #[test]
    fn moving_ai_maps_parse_with_crlf_and_cast() {
        let text = "type octile\r\nheight 3\r\nwidth 4\r\nmap\r\n....\r\n.@..\r\n....\r\n";
        let g = parse_movingai(Path::new("t.map"), text, 1.0).unwrap();
        assert!(g.blocked_at(1.5, 1.5) && !g.blocked_at(0.5, 0.5));
        let w = World::from_grid(g);
        let d = w.cast(Point2D { x_m: 0.5, y_m: 1.5 }, 0.0, 10.0, &[]);
        assert!((d - 0.5).abs() < 1e-9, "{d}");
        let bad = parse_movingai(
            Path::new("t.map"),
            "type octile\nheight 2\nwidth 2\nmap\n..\n.\n",
            1.0,
        );
        assert_eq!(bad.unwrap_err().line, Some(6));
    }

    #[test]
    fn ros_maps_load_with_origin_and_thresholds() {
        let dir = std::env::temp_dir().join(format!("strata-rosmap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // 3 x 2 map: top row free free occupied, bottom row unknown free free.
        let mut pgm = b"P5\n3 2\n255\n".to_vec();
        pgm.extend_from_slice(&[254, 254, 0, 205, 254, 254]);
        std::fs::write(dir.join("m.pgm"), pgm).unwrap();
        std::fs::write(
            dir.join("m.yaml"),
            "image: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        )
        .unwrap();
        let g = load_ros_map(&dir.join("m.yaml")).unwrap();
        assert_eq!((g.width, g.height), (3, 2));
        assert_eq!(g.blocked, [true, false, false, false, false, true], "{g:?}");
        assert!(g.blocked_at(-0.75, 2.25), "unknown counts as blocked");
        assert!(!g.blocked_at(-0.25, 2.25));
        assert!(g.blocked_at(0.25, 2.75), "occupied");
        assert!(!g.blocked_at(-0.75, 2.75));
        std::fs::write(dir.join("bad.yaml"), "image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\noccupied_thresh: 0.6\nfree_thresh: 0.2\n").unwrap();
        assert!(load_ros_map(&dir.join("bad.yaml"))
            .unwrap_err()
            .message
            .contains("resolution"));
        std::fs::write(dir.join("bad2.yaml"), "image: m.pgm\nresolution: [\n").unwrap();
        assert!(load_ros_map(&dir.join("bad2.yaml")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_world_too_large_to_rasterise_is_refused_before_allocating() {
        let mut w = World::open_space();
        assert_eq!(w.raster_size(0.05), Ok(None), "open space has no grid");
        w.arena = Some(Arena {
            width_m: 1e9,
            height_m: 1e9,
        });
        let err = w.raster_size(0.05).unwrap_err();
        assert!(err.contains("at most 16777216"), "{err}");
        assert!(w.rasterize(0.05).is_err());
        assert!(w.raster_size(f64::NAN).is_err() && w.raster_size(0.0).is_err());
        w.arena = Some(Arena {
            width_m: 10.0,
            height_m: 5.0,
        });
        // 10 m × 5 m at 5 cm.
        assert_eq!(w.raster_size(0.05), Ok(Some((200, 100))));
        assert_eq!(w.rasterize(0.05).unwrap().unwrap().blocked.len(), 200 * 100);
    }

    #[test]
    fn the_generated_maps_in_the_moving_ai_format_load() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/maps");
        for name in ["maze512-8-0.map", "streets512-0.map"] {
            let w = load(&Path::new(dir).join(name)).unwrap();
            let g = w.grid.unwrap();
            assert!(g.width > 0 && g.blocked.iter().any(|b| !b));
        }
    }
}
