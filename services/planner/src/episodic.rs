//! The episodic planner (docs/planning.md): a static map, laser observations and a request in,
//! a [`Path`] out. It plans only when asked — a new goal, a blockage, a failure — and every
//! answer is a pure function of its inputs: searches are bounded by an expansion budget, not by
//! a clock, and nothing here logs, reads a clock or does IO.

use std::path::PathBuf;

use serde::Deserialize;
use strata_core::grid::OccupancyGrid;
use strata_interfaces::msg::{
    GridInfo, LaserScan, Path, PlanFailure, PlanRequest, PlannerKind, Point2D, Pose2D,
};
use strata_interfaces::EnumField;

use crate::astar::SearchError;
use crate::costmap::{Costmap, Frame};
use crate::grid::{Cell, Grid};
use crate::search::{GridSearch, Method};
use crate::visgraph::{self, Roadmap};
use crate::voronoi::{self, Voronoi};
use crate::{nf1, smooth, thetastar};

/// The planner a process uses when a request names none (`planner = "..."`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DefaultPlanner {
    /// A* with clearance costs, then smoothing (the default).
    #[default]
    AStar,
    /// The NF1 wavefront.
    Nf1,
    /// Theta*, any-angle.
    ThetaStar,
    /// The visibility graph over grown polygons (polygon worlds only).
    VisibilityGraph,
    /// The generalised Voronoi diagram: as far from obstacles as the free space allows.
    Voronoi,
}

/// `[process.config]` of a planner process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The static map: any world file the simulator reads (relative to the manifest).
    pub map: Option<PathBuf>,
    /// Costmap cell size, metres.
    pub resolution_m: f64,
    /// The planner used when a request asks for the default: `a_star`, `nf1`, `theta_star`
    /// (any-angle), `visibility_graph` (polygon worlds only) or `voronoi` (the generalised
    /// Voronoi diagram: the most clearance).
    pub planner: DefaultPlanner,
    /// Added to the robot's footprint radius for the lethal inflation, metres. 0 (the default)
    /// keeps only the footprint lethal, as Nav2's inscribed radius: a passage the robot fits
    /// through (a 0.8 m door for a 0.5 m robot) is planned through, and the clearance beyond the
    /// footprint is a cost (`clearance_gradient_m`, `clearance_weight`) and the smoothing's
    /// extra clearance, not a wall.
    pub inflation_margin_m: f64,
    /// Width of the clearance-cost band beyond the inflation, metres.
    pub clearance_gradient_m: f64,
    /// Weight of the clearance cost: a step next to the inflation costs `1 + weight` times its
    /// length.
    pub clearance_weight: f64,
    /// Extra clearance beyond the lethal inflation the smoothed path keeps where the A* path had
    /// it, metres. With `inflation_margin_m` it must cover behaviors' `safety_margin_m` (`strata
    /// check` refuses otherwise), so that paths keep the margin wherever the map leaves room.
    pub smoothing_clearance_m: f64,
    /// How far the visibility graph pushes its vertices off the grown corners where there is
    /// room (at most half the way to the next obstacle), metres: its shortest paths run from
    /// corner to corner, so this is the clearance they keep beyond the growth there.
    pub visgraph_push_m: f64,
    /// Add obstacles the laser observes to the costmap (cleared again by later beams).
    pub observe_obstacles: bool,
    /// How far a start inside the inflation may be moved to the nearest free cell, metres.
    pub start_escape_m: f64,
    /// Search budget when a request gives none: the most cells A* or Theta* expands before the
    /// request fails as `budget_exhausted`. Work, not time, so the same request always gets the
    /// same answer (4 million is a whole 2000 × 2000 grid).
    pub max_expansions: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            map: None,
            resolution_m: 0.05,
            planner: DefaultPlanner::AStar,
            inflation_margin_m: 0.0,
            clearance_gradient_m: 0.5,
            clearance_weight: 3.0,
            smoothing_clearance_m: 0.15,
            visgraph_push_m: 0.15,
            observe_obstacles: true,
            start_escape_m: 0.5,
            max_expansions: 4_000_000,
        }
    }
}

impl Config {
    /// The planner a request gets when it names none.
    pub fn default_kind(&self) -> PlannerKind {
        match self.planner {
            DefaultPlanner::AStar => PlannerKind::AStar,
            DefaultPlanner::Nf1 => PlannerKind::Nf1,
            DefaultPlanner::ThetaStar => PlannerKind::ThetaStar,
            DefaultPlanner::VisibilityGraph => PlannerKind::VisibilityGraph,
            DefaultPlanner::Voronoi => PlannerKind::Voronoi,
        }
    }

    /// Checks every setting; `Err` says which and why.
    pub fn validate(&self) -> Result<(), String> {
        if self.map.is_none() {
            return Err("map is required: the world file the planner plans on".into());
        }
        if !(self.resolution_m.is_finite() && self.resolution_m >= 0.01 && self.resolution_m <= 1.0)
        {
            return Err("resolution_m must be between 0.01 and 1".into());
        }
        strata_core::config::non_negative(&[
            ("inflation_margin_m", self.inflation_margin_m),
            ("clearance_gradient_m", self.clearance_gradient_m),
            ("clearance_weight", self.clearance_weight),
            ("smoothing_clearance_m", self.smoothing_clearance_m),
            ("visgraph_push_m", self.visgraph_push_m),
            ("start_escape_m", self.start_escape_m),
        ])?;
        if self.max_expansions == 0 {
            return Err("max_expansions must be positive".into());
        }
        Ok(())
    }
}

/// The static obstacles as shapes, for the visibility graph (polygon worlds; grid worlds have
/// none).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ShapeMap {
    /// The rectangle paths stay in (lower-left, upper-right), metres: the arena's walls.
    pub bounds: ((f64, f64), (f64, f64)),
    /// Polygons, as vertex lists, metres.
    pub polygons: Vec<Vec<(f64, f64)>>,
    /// Circles: centre and radius, metres.
    pub circles: Vec<((f64, f64), f64)>,
}

/// The planner's state: the costmap and everything derived from it, rebuilt lazily when the
/// observations change.
pub struct EpisodicPlanner {
    config: Config,
    robot_radius_m: f64,
    costmap: Costmap,
    shapes: Option<ShapeMap>,
    roadmap: Option<Roadmap>,
    width: usize,
    height: usize,
    cache: Option<Derived>,
    search: GridSearch,
    next_plan_id: u64,
}

struct Derived {
    lethal: Grid,
    comfort: Grid,
    costs: Vec<f64>,
    /// The grid search the costs call for (jump point search where they are all zero).
    method: Method,
    /// The Voronoi roadmap of the obstacles as they are (no inflation, so that its clearances
    /// are to the obstacles' edges: the lethal inflation rounds corners about cell centres),
    /// built at the first request for it.
    voronoi: std::cell::OnceCell<Voronoi>,
}

impl EpisodicPlanner {
    /// A planner over `map` for a robot of `robot_radius_m`.
    pub fn new(config: Config, robot_radius_m: f64, map: &OccupancyGrid) -> Self {
        let grid = Grid::new(
            map.width,
            map.height,
            map.blocked.iter().map(|b| !b).collect(),
        );
        let frame = Frame {
            origin_x_m: map.origin.x_m,
            origin_y_m: map.origin.y_m,
            resolution_m: map.resolution_m,
        };
        let search = GridSearch::new(&grid);
        Self {
            config,
            robot_radius_m,
            costmap: Costmap::new(grid, frame),
            width: map.width,
            height: map.height,
            cache: None,
            search,
            next_plan_id: 1,
            shapes: None,
            roadmap: None,
        }
    }

    /// Also plans on `shapes` (the same static obstacles as the map, as polygons and circles),
    /// which the visibility graph needs.
    pub fn with_shapes(mut self, shapes: ShapeMap) -> Self {
        self.shapes = Some(shapes);
        self.roadmap = None;
        self
    }

    /// How far the visibility graph grows obstacles: the lethal inflation and the clearance
    /// smoothed grid paths keep (its shortest paths graze what it grows, so it keeps their
    /// clearance from the start), plus one cell, as the grid's inflation is measured between
    /// cell centres.
    fn growth_m(&self) -> f64 {
        self.robot_radius_m
            + self.config.inflation_margin_m
            + self.config.smoothing_clearance_m
            + self.frame().resolution_m
    }

    /// The roadmap over the grown static shapes, built on first use.
    fn roadmap(&mut self) -> Option<&Roadmap> {
        if self.roadmap.is_none() {
            let shapes = self.shapes.as_ref()?;
            let r = self.growth_m();
            let mut pieces: Vec<Vec<(f64, f64)>> = shapes
                .polygons
                .iter()
                .flat_map(|p| visgraph::grow(p, r, 8))
                .collect();
            pieces.extend(
                shapes
                    .circles
                    .iter()
                    .map(|&(c, radius)| visgraph::circumscribed(c, radius + r, 12)),
            );
            let ((x0, y0), (x1, y1)) = shapes.bounds;
            let map = Roadmap::new(
                pieces,
                ((x0 + r, y0 + r), (x1 - r, y1 - r)),
                self.config.visgraph_push_m,
            );
            self.roadmap = Some(map);
        }
        self.roadmap.as_ref()
    }

    /// Obstacles not on the static shapes, as grown boxes: the laser's observations and the
    /// request's blocked cells, clustered (cells within two cells of each other join).
    fn extra_pieces(&self, blocked: &[Cell]) -> Vec<Vec<(f64, f64)>> {
        let (w, h) = (self.width, self.height);
        let mut mark = vec![false; w * h];
        for c in self
            .costmap
            .observed_only()
            .into_iter()
            .chain(blocked.iter().copied())
        {
            mark[c.1 * w + c.0] = true;
        }
        let f = self.frame();
        let r = self.growth_m();
        let mut pieces = Vec::new();
        let mut seen = vec![false; w * h];
        for start in 0..w * h {
            if !mark[start] || seen[start] {
                continue;
            }
            seen[start] = true;
            let mut stack = vec![start];
            let (mut lo, mut hi) = ((usize::MAX, usize::MAX), (0, 0));
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
                for ny in y.saturating_sub(2)..(y + 3).min(h) {
                    for nx in x.saturating_sub(2)..(x + 3).min(w) {
                        let j = ny * w + nx;
                        if mark[j] && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
            let x0 = f.origin_x_m + lo.0 as f64 * f.resolution_m;
            let y0 = f.origin_y_m + lo.1 as f64 * f.resolution_m;
            let x1 = f.origin_x_m + (hi.0 + 1) as f64 * f.resolution_m;
            let y1 = f.origin_y_m + (hi.1 + 1) as f64 * f.resolution_m;
            pieces.extend(visgraph::grow(
                &[(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                r,
                8,
            ));
        }
        pieces
    }

    /// The costmap's frame.
    pub fn frame(&self) -> Frame {
        self.costmap.frame()
    }

    /// Grid size (columns, rows).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Adds a laser scan taken from `sensor` (the laser's map-frame pose) to the costmap.
    pub fn observe(&mut self, scan: &LaserScan, sensor: Pose2D) {
        self.observe_around(scan, sensor, &[]);
    }

    /// [`Self::observe`], leaving out of the map what the laser sees of `people` (discs
    /// `(x, y, radius)` in the map frame, from the tracker): a person is not an obstacle to plan
    /// round (they move on; behaviors avoid them), and one standing in a corridor would close it
    /// for the planner. Their beams still clear the cells they cross.
    pub fn observe_around(&mut self, scan: &LaserScan, sensor: Pose2D, people: &[(f64, f64, f64)]) {
        let Ok(ranges) = scan.ranges_m.as_slice() else {
            return;
        };
        let before = self.costmap.n_observed();
        let mut changed = false;
        for (i, &r) in ranges.iter().enumerate() {
            if !r.is_finite() || r < scan.range_min_m {
                continue;
            }
            let hit = r < scan.range_max_m;
            let r = f64::from(r.min(scan.range_max_m));
            let a = sensor.theta_rad
                + f64::from(scan.angle_min_rad)
                + f64::from(scan.angle_increment_rad) * i as f64;
            let end = (sensor.x_m + r * a.cos(), sensor.y_m + r * a.sin());
            let on_person = people.iter().any(|&(x, y, radius)| {
                (end.0 - x).hypot(end.1 - y) <= radius + Self::PERSON_BERTH_M
            });
            changed |= self
                .costmap
                .add_beam((sensor.x_m, sensor.y_m), end, hit && !on_person);
        }
        if changed || self.costmap.n_observed() != before {
            self.cache = None;
        }
    }

    /// Forgets what the laser marked (Nav2's clear-costmap recovery): the marks of scans placed
    /// with a pose now known to be wrong (a kidnapped robot's first scan after it was carried
    /// off lands on the old pose) would close ways and goals that are open. Later scans mark
    /// again what is really there. Returns how many cells were marked.
    pub fn forget_observed(&mut self) -> usize {
        let n = self.costmap.forget_observed();
        if n > 0 {
            self.cache = None;
        }
        n
    }

    /// How far round a tracked person laser hits are taken for theirs, metres (the tracked
    /// centre is their near side's, the radius short).
    const PERSON_BERTH_M: f64 = 0.3;

    fn derived(&mut self) -> &Derived {
        if self.cache.is_none() {
            let radius = self.robot_radius_m + self.config.inflation_margin_m;
            let lethal = self.costmap.planning_grid(radius);
            let comfort = self
                .costmap
                .planning_grid(radius + self.config.smoothing_clearance_m);
            let frame = self.costmap.frame();
            let occupancy = OccupancyGrid {
                origin: Point2D {
                    x_m: frame.origin_x_m,
                    y_m: frame.origin_y_m,
                },
                width: self.width,
                height: self.height,
                resolution_m: frame.resolution_m,
                blocked: lethal.cells().iter().map(|p| !p).collect(),
            };
            let field = occupancy.distance_field();
            let (g, wgt) = (
                self.config.clearance_gradient_m.max(1e-9),
                self.config.clearance_weight,
            );
            let mut costs = vec![0.0; self.width * self.height];
            for r in 0..self.height {
                for c in 0..self.width {
                    let (x, y) = occupancy.centre((c, r));
                    let d = field.distance(x, y);
                    costs[r * self.width + c] = wgt * (1.0 - d / g).max(0.0);
                }
            }
            let method = Method::for_costs(Some(&costs));
            self.cache = Some(Derived {
                lethal,
                comfort,
                costs,
                method,
                voronoi: std::cell::OnceCell::new(),
            });
        }
        self.cache.as_ref().expect("just built")
    }

    /// The lethal planning grid (true = passable) as it stands.
    pub fn planning_grid(&mut self) -> Grid {
        self.derived().lethal.clone()
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<Cell> {
        self.costmap.frame().cell(x, y, self.width, self.height)
    }

    fn centre(&self, (c, r): Cell) -> Point2D {
        let f = self.costmap.frame();
        Point2D {
            x_m: f.origin_x_m + (c as f64 + 0.5) * f.resolution_m,
            y_m: f.origin_y_m + (r as f64 + 0.5) * f.resolution_m,
        }
    }

    /// The nearest passable cell to `from` within `max_m` (breadth-first over cells).
    fn escape(grid: &Grid, from: Cell, max_cells: usize) -> Option<Cell> {
        if grid.passable(from) {
            return Some(from);
        }
        let mut best: Option<(usize, Cell)> = None;
        let r = max_cells as i64;
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = (dx * dx + dy * dy) as usize;
                if d2 > max_cells * max_cells {
                    continue;
                }
                let (x, y) = (from.0 as i64 + dx, from.1 as i64 + dy);
                if x < 0 || y < 0 || x as usize >= grid.width() || y as usize >= grid.height() {
                    continue;
                }
                let c = (x as usize, y as usize);
                if grid.passable(c) && best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, c));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// Answers one plan request. A successful path gets the next plan id; a failed one carries
    /// plan id 0 and the failure.
    pub fn plan(&mut self, req: &PlanRequest) -> Path {
        // The derived grids are used in place, not copied per request.
        self.derived();
        let derived = self.cache.take().expect("just built");
        let path = self.plan_on(req, &derived);
        self.cache = Some(derived);
        path
    }

    fn plan_on(&mut self, req: &PlanRequest, derived: &Derived) -> Path {
        let fail = |failure: PlanFailure| Path {
            goal_id: req.goal_id,
            failure: EnumField::new(failure),
            ..Default::default()
        };
        let finite = [req.start.x_m, req.start.y_m, req.goal.x_m, req.goal.y_m]
            .iter()
            .all(|v| v.is_finite());
        let kind = match req.planner.get() {
            Ok(PlannerKind::Default) => self.config.default_kind(),
            // The visibility graph needs polygons; a grid world has none.
            Ok(PlannerKind::VisibilityGraph) if self.shapes.is_none() => {
                return fail(PlanFailure::InvalidRequest);
            }
            Ok(k) => k,
            Err(_) => return fail(PlanFailure::InvalidRequest),
        };
        let (Some(start), Some(goal), true) = (
            self.cell_of(req.start.x_m, req.start.y_m),
            self.cell_of(req.goal.x_m, req.goal.y_m),
            finite,
        ) else {
            return fail(PlanFailure::InvalidRequest);
        };
        let Ok(blocked) = req.blocked_cells.as_slice() else {
            return fail(PlanFailure::InvalidRequest);
        };
        let budget = if req.max_expansions == 0 {
            self.config.max_expansions
        } else {
            req.max_expansions
        } as usize;
        let escape_cells =
            (self.config.start_escape_m / self.frame().resolution_m).round() as usize;
        let (w, h) = (self.width, self.height);
        // The request's blocked cells that lie on the grid.
        let blocked: Vec<Cell> = blocked
            .iter()
            .filter(|c| c.col >= 0 && c.row >= 0 && (c.col as usize) < w && (c.row as usize) < h)
            .map(|c| (c.col as usize, c.row as usize))
            .collect();
        let with_blocked;
        let lethal = if blocked.is_empty() {
            &derived.lethal
        } else {
            let mut cells = derived.lethal.cells().to_vec();
            for &(c, r) in &blocked {
                cells[r * w + c] = false;
            }
            with_blocked = Grid::new(w, h, cells);
            &with_blocked
        };
        if !lethal.passable(goal) {
            return fail(PlanFailure::GoalOccupied);
        }
        let Some(entry) = Self::escape(lethal, start, escape_cells) else {
            return fail(PlanFailure::StartOccupied);
        };
        let start_point = Point2D {
            x_m: req.start.x_m,
            y_m: req.start.y_m,
        };
        let goal_point = Point2D {
            x_m: req.goal.x_m,
            y_m: req.goal.y_m,
        };
        let mut points: Vec<Point2D> = if kind == PlannerKind::VisibilityGraph {
            match self.roadmap_points(&blocked, start_point, goal_point) {
                Ok(points) => points,
                Err(failure) => return fail(failure),
            }
        } else {
            let ends = ((entry, goal), (start_point, goal_point));
            match self.grid_points(kind, lethal, derived, ends, budget) {
                Ok(points) => points,
                Err(failure) => return fail(failure),
            }
        };
        // The exact start and goal lie inside their cells, not at the centres the smoothing
        // checked: where the segment to or from them would graze the inflation, go through the
        // cell centre.
        let n = points.len();
        if n >= 2 && !self.segment_clear(lethal, points[n - 2], points[n - 1]) {
            points.insert(n - 1, self.centre(goal));
        }
        if points.len() >= 2 && !self.segment_clear(lethal, points[0], points[1]) {
            points.insert(1, self.centre(entry));
        }
        let mut path = Path {
            goal_id: req.goal_id,
            ..Default::default()
        };
        if path.points.set(&points).is_err() {
            return fail(PlanFailure::TooLong);
        }
        path.length_m = points
            .windows(2)
            .map(|p| (p[1].x_m - p[0].x_m).hypot(p[1].y_m - p[0].y_m))
            .sum();
        path.plan_id = self.next_plan_id;
        path.planner = EnumField::new(kind);
        self.next_plan_id += 1;
        path
    }

    /// A grid search's route from `entry` to `goal` (within `budget` expansions), smoothed
    /// where it keeps the extra clearance, as points from the exact start to the exact goal.
    fn grid_points(
        &mut self,
        kind: PlannerKind,
        lethal: &Grid,
        derived: &Derived,
        ((entry, goal), (start_point, goal_point)): ((Cell, Cell), (Point2D, Point2D)),
        budget: usize,
    ) -> Result<Vec<Point2D>, PlanFailure> {
        let cells = match self.search_cells(kind, lethal, derived, (entry, goal), budget) {
            Ok(cells) => cells,
            Err(SearchError::NoPath) => return Err(PlanFailure::NoPath),
            Err(SearchError::BudgetExhausted) => return Err(PlanFailure::BudgetExhausted),
        };
        // Smooth where the path keeps the extra clearance; where it runs through a passage
        // narrower than that, line of sight fails and the A* cells stay. Theta*'s corners
        // are already in sight of each other, and the Voronoi path is straightened by its own
        // rule (keeping its clearance).
        let corners = if matches!(kind, PlannerKind::ThetaStar | PlannerKind::Voronoi) {
            cells
        } else {
            smooth::smooth(&derived.comfort, &cells)
        };
        let mut points: Vec<Point2D> = Vec::with_capacity(corners.len() + 1);
        points.push(start_point);
        for &c in corners.iter().skip(1) {
            points.push(self.centre(c));
        }
        if points.len() > 1 {
            points.pop();
        }
        points.push(goal_point);
        Ok(points)
    }

    /// The visibility graph's route from the start to the goal, around the shapes grown by
    /// the robot's radius and the request's blocked cells.
    fn roadmap_points(
        &mut self,
        blocked: &[Cell],
        start_point: Point2D,
        goal_point: Point2D,
    ) -> Result<Vec<Point2D>, PlanFailure> {
        let extra = self.extra_pieces(blocked);
        let escape_m = self.config.start_escape_m;
        let step_m = self.frame().resolution_m / 2.0;
        let Some(roadmap) = self.roadmap() else {
            return Err(PlanFailure::InvalidRequest);
        };
        let p = |q: Point2D| (q.x_m, q.y_m);
        if !roadmap.free(p(goal_point), &extra) {
            return Err(PlanFailure::GoalOccupied);
        }
        // A start inside the grown shapes leaves them for the nearest free point.
        let Some(from) = roadmap.nearest_free(p(start_point), &extra, escape_m, step_m) else {
            return Err(PlanFailure::StartOccupied);
        };
        let Some((route, _)) = roadmap.shortest_path(from, p(goal_point), &extra) else {
            return Err(PlanFailure::NoPath);
        };
        let mut points = vec![start_point];
        points.extend(
            route
                .iter()
                .skip(usize::from(from == p(start_point)))
                .map(|&(x, y)| Point2D { x_m: x, y_m: y }),
        );
        Ok(points)
    }

    /// The grid search of planner `kind` on `lethal` from `entry` to `goal`, within `budget`
    /// expansions: the cells of the path.
    fn search_cells(
        &mut self,
        kind: PlannerKind,
        lethal: &Grid,
        derived: &Derived,
        (entry, goal): (Cell, Cell),
        budget: usize,
    ) -> Result<Vec<Cell>, SearchError> {
        let (costs, method) = (derived.costs.as_slice(), derived.method);
        match kind {
            // The wavefront settles each cell once: bounded by the (bounded) map. Its steps
            // are weighted by the clearance costs A* uses (NF1's values where they are
            // zero), so its paths keep off the walls where there is room.
            PlannerKind::Nf1 => {
                let values = nf1::weighted_wavefront(lethal, Some(costs), goal);
                nf1::descend_weighted(lethal, &values, entry).ok_or(SearchError::NoPath)
            }
            PlannerKind::ThetaStar => {
                thetastar::search_bounded(lethal, Some(costs), entry, goal, budget).map(|p| p.cells)
            }
            // The widest way there is, along the diagram, straightened only where it
            // keeps its clearance; the ends' own surroundings (a footprint's width round
            // each) are theirs whichever way is taken, so they are left and reached by a
            // straight segment (`voronoi::route`).
            PlannerKind::Voronoi => {
                // The diagram of the obstacles as they are, not of this request's grid:
                // cells a request blocks as well are closed to the search.
                let v = derived
                    .voronoi
                    .get_or_init(|| Voronoi::new(&self.costmap.planning_grid(0.0), costs));
                let radius = 2.0 * self.robot_radius_m / self.costmap.frame().resolution_m;
                let from = voronoi::Reach::new(&v.diagram, lethal, entry, radius);
                let to = voronoi::Reach::new(&v.diagram, lethal, goal, radius);
                voronoi::route(&v.diagram, lethal, &v.costs, &from, &to, budget)
            }
            _ => self
                .search
                .search_bounded(lethal, Some(costs), method, entry, goal, budget)
                .map(|p| p.cells),
        }
    }

    /// Whether the segment a–b crosses only passable cells of `grid` (every cell it passes
    /// through, exactly: [`cells_on_segment`]).
    fn segment_clear(&self, grid: &Grid, a: Point2D, b: Point2D) -> bool {
        let f = self.frame();
        let to_cells = |p: Point2D| {
            (
                (p.x_m - f.origin_x_m) / f.resolution_m,
                (p.y_m - f.origin_y_m) / f.resolution_m,
            )
        };
        cells_on_segment(to_cells(a), to_cells(b)).all(|(x, y)| {
            x >= 0
                && y >= 0
                && (x as usize) < self.width
                && (y as usize) < self.height
                && grid.passable((x as usize, y as usize))
        })
    }

    /// The planning grid as a `map` message: header and one byte per cell
    /// ([`GridInfo::FREE`] / [`GridInfo::OCCUPIED`]), row 0 at the lowest y.
    pub fn map_message(&mut self) -> (GridInfo, Vec<u8>) {
        let frame = self.frame();
        let info = GridInfo {
            width_cells: self.width as u32,
            height_cells: self.height as u32,
            resolution_m: frame.resolution_m,
            origin: Pose2D {
                x_m: frame.origin_x_m,
                y_m: frame.origin_y_m,
                theta_rad: 0.0,
            },
            ..Default::default()
        };
        let bytes = self
            .derived()
            .lethal
            .cells()
            .iter()
            .map(|&p| {
                if p {
                    GridInfo::FREE
                } else {
                    GridInfo::OCCUPIED
                }
            })
            .collect();
        (info, bytes)
    }
}

/// Every cell the segment from `a` to `b` (in cell units: cell (i, j) spans [i, i + 1) ×
/// [j, j + 1)) passes through, exactly (Amanatides & Woo's traversal); where it passes through a
/// corner, both cells beside the corner too, so a segment never slips between two blocked
/// cells that touch at a corner.
fn cells_on_segment(a: (f64, f64), b: (f64, f64)) -> impl Iterator<Item = (i64, i64)> {
    let mut out = Vec::new();
    let (mut x, mut y) = (a.0.floor() as i64, a.1.floor() as i64);
    let (end_x, end_y) = (b.0.floor() as i64, b.1.floor() as i64);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (step_x, step_y) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
    let t_delta = |d: f64| {
        if d == 0.0 {
            f64::INFINITY
        } else {
            1.0 / d.abs()
        }
    };
    let first = |p: f64, cell: i64, d: f64| {
        if d > 0.0 {
            (cell as f64 + 1.0 - p) / d
        } else if d < 0.0 {
            (p - cell as f64) / -d
        } else {
            f64::INFINITY
        }
    };
    let (delta_x, delta_y) = (t_delta(dx), t_delta(dy));
    let (mut t_x, mut t_y) = (first(a.0, x, dx), first(a.1, y, dy));
    out.push((x, y));
    // At most one step per cell boundary crossed.
    let steps = (end_x - x).abs() + (end_y - y).abs();
    for _ in 0..steps {
        if (t_x - t_y).abs() < 1e-12 {
            // Through a corner: the two cells beside it, then the diagonal one.
            out.push((x + step_x, y));
            out.push((x, y + step_y));
            x += step_x;
            y += step_y;
            t_x += delta_x;
            t_y += delta_y;
        } else if t_x < t_y {
            x += step_x;
            t_x += delta_x;
        } else {
            y += step_y;
            t_y += delta_y;
        }
        out.push((x, y));
        if (x, y) == (end_x, end_y) {
            break;
        }
    }
    out.into_iter()
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::msg::Cell as MsgCell;

    /// A 6 m × 3 m room (0.05 m cells) with a wall at x = 3 m and a door at y ∈ [1.0, 2.0].
    fn room() -> OccupancyGrid {
        door_room(1.0)
    }

    /// Two rooms 6 m × 3 m in all, split at x = 3 by a 0.2 m wall with a door of `door_m`
    /// centred at y = 1.5.
    fn door_room(door_m: f64) -> OccupancyGrid {
        let (w, h, res) = (120usize, 60usize, 0.05);
        let (lo, hi) = (1.5 - door_m / 2.0, 1.5 + door_m / 2.0);
        let mut blocked = vec![false; w * h];
        for r in 0..h {
            for c in 0..w {
                let (x, y) = ((c as f64 + 0.5) * res, (r as f64 + 0.5) * res);
                let wall = (2.9..3.1).contains(&x) && !(lo..hi).contains(&y);
                let edge = r == 0 || c == 0 || r == h - 1 || c == w - 1;
                blocked[r * w + c] = wall || edge;
            }
        }
        OccupancyGrid {
            origin: Point2D::default(),
            width: w,
            height: h,
            resolution_m: res,
            blocked,
        }
    }

    fn request(sx: f64, sy: f64, gx: f64, gy: f64) -> PlanRequest {
        PlanRequest {
            goal_id: 7,
            start: Pose2D {
                x_m: sx,
                y_m: sy,
                theta_rad: 0.0,
            },
            goal: Pose2D {
                x_m: gx,
                y_m: gy,
                theta_rad: 0.0,
            },
            ..Default::default()
        }
    }

    #[test]
    fn plans_through_the_door_and_keeps_clear_of_the_inflation() {
        let map = room();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map);
        let path = p.plan(&request(1.0, 1.5, 5.0, 1.5));
        assert_eq!(path.failure.get(), Ok(PlanFailure::None));
        assert_eq!(path.plan_id, 1);
        let pts = path.points.as_slice().unwrap();
        assert_eq!((pts[0].x_m, pts[0].y_m), (1.0, 1.5));
        assert_eq!(pts.last().map(|q| (q.x_m, q.y_m)), Some((5.0, 1.5)));
        // Smoothed where the path has room; through the narrow door the cells stay.
        assert!(pts.len() < 30, "smoothed: {} points", pts.len());
        // Every segment stays out of the lethal inflation.
        let field = map.distance_field();
        assert_clear(&field, pts, 0.25);
        assert!((path.length_m - 4.0).abs() < 0.2, "{}", path.length_m);
        // NF1 finds a path too.
        let mut req = request(1.0, 1.5, 5.0, 1.5);
        req.planner = EnumField::new(PlannerKind::Nf1);
        assert_eq!(p.plan(&req).failure.get(), Ok(PlanFailure::None));
        // And Theta*, in a few straight segments clear of the inflation.
        req.planner = EnumField::new(PlannerKind::ThetaStar);
        let path = p.plan(&req);
        assert_eq!(path.failure.get(), Ok(PlanFailure::None));
        let pts = path.points.as_slice().unwrap();
        assert!(pts.len() <= 6, "{pts:?}");
        assert_clear(&field, pts, 0.25);
        assert!((path.length_m - 4.0).abs() < 0.2, "{}", path.length_m);
    }

    #[test]
    fn a_standard_door_is_planned_through_and_one_narrower_than_the_robot_is_not() {
        // A 0.8 m interior door leaves a 0.5 m robot 0.15 m each side: only the footprint is
        // lethal, so the door is open, and the path goes through its middle.
        let map = door_room(0.8);
        let field = map.distance_field();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map);
        let path = p.plan(&request(1.0, 0.6, 5.0, 2.4));
        assert_eq!(path.failure.get(), Ok(PlanFailure::None));
        let pts = path.points.as_slice().unwrap();
        assert_clear(&field, pts, 0.25);
        let in_door: Vec<f64> = along(pts)
            .into_iter()
            .filter(|(x, _)| (2.9..3.1).contains(x))
            .map(|(_, y)| y)
            .collect();
        assert!(!in_door.is_empty());
        assert!(
            in_door.iter().all(|y| (y - 1.5).abs() <= 0.15 + 1e-9),
            "through the door's free middle: {in_door:?}"
        );
        // 0.45 m: narrower than the footprint.
        let mut narrow = EpisodicPlanner::new(Config::default(), 0.25, &door_room(0.45));
        assert_eq!(
            narrow.plan(&request(1.0, 0.6, 5.0, 2.4)).failure.get(),
            Ok(PlanFailure::NoPath)
        );
        // With the margin made lethal, as before, the 0.8 m door was closed.
        let lethal_margin = Config {
            inflation_margin_m: 0.15,
            ..Config::default()
        };
        let mut old = EpisodicPlanner::new(lethal_margin, 0.25, &map);
        assert_eq!(
            old.plan(&request(1.0, 0.6, 5.0, 2.4)).failure.get(),
            Ok(PlanFailure::NoPath)
        );
    }

    /// Points every fiftieth of each segment of a path.
    fn along(pts: &[Point2D]) -> Vec<(f64, f64)> {
        pts.windows(2)
            .flat_map(|s| {
                (0..=50).map(move |k| {
                    let t = f64::from(k) / 50.0;
                    (
                        s[0].x_m + (s[1].x_m - s[0].x_m) * t,
                        s[0].y_m + (s[1].y_m - s[0].y_m) * t,
                    )
                })
            })
            .collect()
    }

    fn assert_clear(field: &strata_core::grid::DistanceField, pts: &[Point2D], min_m: f64) {
        for (x, y) in along(pts) {
            assert!(field.distance(x, y) >= min_m, "({x:.2}, {y:.2}) too close");
        }
    }

    /// The room's wall as shapes.
    fn room_shapes() -> ShapeMap {
        let rect =
            |x0: f64, y0: f64, x1: f64, y1: f64| vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
        ShapeMap {
            bounds: ((0.05, 0.05), (5.95, 2.95)),
            polygons: vec![rect(2.9, 0.0, 3.1, 1.0), rect(2.9, 2.0, 3.1, 3.0)],
            circles: vec![((1.5, 2.4), 0.1)],
        }
    }

    #[test]
    fn the_visibility_graph_plans_through_the_door_on_grown_shapes() {
        let map = room();
        let field = map.distance_field();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map).with_shapes(room_shapes());
        let mut req = request(1.0, 1.2, 5.0, 1.8);
        req.planner = EnumField::new(PlannerKind::VisibilityGraph);
        let path = p.plan(&req);
        assert_eq!(path.failure.get(), Ok(PlanFailure::None));
        let pts = path.points.as_slice().unwrap();
        // Start, the two grown door posts' corners it turns at, goal.
        assert!(pts.len() <= 5, "{pts:?}");
        assert_eq!((pts[0].x_m, pts[0].y_m), (1.0, 1.2));
        assert_eq!(pts.last().map(|q| (q.x_m, q.y_m)), Some((5.0, 1.8)));
        // Grown by the radius, the smoothing's clearance and a cell: 0.45 m from the walls
        // everywhere.
        assert_clear(&field, pts, 0.25 + 0.15);
        assert!(
            path.length_m < 4.3 && path.length_m >= (16.0f64 + 0.36).sqrt(),
            "{}",
            path.length_m
        );
        // The default planner answers the same request no shorter than the roadmap.
        let grid_path = p.plan(&request(1.0, 1.2, 5.0, 1.8));
        assert!(grid_path.length_m + 1e-6 >= path.length_m - 0.1);
        // The door's cells blocked: no path; a goal in a grown shape: occupied.
        let cells: Vec<MsgCell> = (18..42)
            .flat_map(|row| (56..64).map(move |col| MsgCell { col, row }))
            .collect();
        req.blocked_cells.set(&cells).unwrap();
        assert_eq!(p.plan(&req).failure.get(), Ok(PlanFailure::NoPath));
        let mut req = request(1.0, 1.2, 3.3, 0.5);
        req.planner = EnumField::new(PlannerKind::VisibilityGraph);
        assert_eq!(p.plan(&req).failure.get(), Ok(PlanFailure::GoalOccupied));
        // Without shapes (a grid world) the request is refused.
        let mut grid_only = EpisodicPlanner::new(Config::default(), 0.25, &map);
        let mut req = request(1.0, 1.2, 5.0, 1.8);
        req.planner = EnumField::new(PlannerKind::VisibilityGraph);
        assert_eq!(
            grid_only.plan(&req).failure.get(),
            Ok(PlanFailure::InvalidRequest)
        );
    }

    #[test]
    fn the_expansion_budget_decides_and_the_same_request_gets_the_same_answer() {
        let map = room();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map);
        let mut req = request(1.0, 1.5, 5.0, 1.5);
        let full = p.plan(&req);
        assert_eq!(full.failure.get(), Ok(PlanFailure::None));
        for kind in [PlannerKind::AStar, PlannerKind::ThetaStar] {
            req.planner = EnumField::new(kind);
            req.max_expansions = 10;
            let a = p.plan(&req);
            assert_eq!(
                a.failure.get(),
                Ok(PlanFailure::BudgetExhausted),
                "{kind:?}"
            );
            req.max_expansions = 0; // the config's default: ample
            let (b, c) = (p.plan(&req), p.plan(&req));
            assert_eq!(b.failure.get(), Ok(PlanFailure::None), "{kind:?}");
            assert_eq!(
                (b.points.as_slice().unwrap(), b.length_m),
                (c.points.as_slice().unwrap(), c.length_m),
                "{kind:?} is a function of the request"
            );
        }
        let config = Config {
            max_expansions: 10,
            ..Config::default()
        };
        let mut tight = EpisodicPlanner::new(config, 0.25, &map);
        let req = request(1.0, 1.5, 5.0, 1.5);
        assert_eq!(
            tight.plan(&req).failure.get(),
            Ok(PlanFailure::BudgetExhausted)
        );
    }

    #[test]
    fn failures_name_their_reason() {
        let map = room();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map);
        let f = |p: &mut EpisodicPlanner, r: PlanRequest| p.plan(&r).failure.get().unwrap();
        assert_eq!(
            f(&mut p, request(1.0, 1.5, 3.0, 0.5)),
            PlanFailure::GoalOccupied
        );
        assert_eq!(
            f(&mut p, request(1.0, 1.5, 9.0, 1.5)),
            PlanFailure::InvalidRequest
        );
        assert_eq!(
            f(&mut p, request(f64::NAN, 1.5, 5.0, 1.5)),
            PlanFailure::InvalidRequest
        );
        // A start just inside the inflation escapes to the nearest free cell.
        assert_eq!(f(&mut p, request(0.15, 1.5, 5.0, 1.5)), PlanFailure::None);
        // Blocking the door's cells leaves no path.
        let mut req = request(1.0, 1.5, 5.0, 1.5);
        let cells: Vec<MsgCell> = (18..42)
            .flat_map(|row| (56..64).map(move |col| MsgCell { col, row }))
            .collect();
        req.blocked_cells.set(&cells).unwrap();
        assert_eq!(f(&mut p, req), PlanFailure::NoPath);
    }

    #[test]
    fn an_observed_obstacle_in_the_door_is_planned_around_until_it_clears() {
        let map = room();
        let mut p = EpisodicPlanner::new(Config::default(), 0.25, &map);
        // A scan from (2.0, 1.5) facing +x: the door is closed by something at x = 3.0.
        let mut scan = LaserScan {
            angle_min_rad: -0.5,
            angle_increment_rad: 1.0 / 59.0,
            range_min_m: 0.05,
            range_max_m: 8.0,
            ..Default::default()
        };
        let sensor = Pose2D {
            x_m: 2.0,
            y_m: 1.5,
            theta_rad: 0.0,
        };
        let ranges: Vec<f32> = (0..60)
            .map(|i| {
                let a = -0.5 + 1.0 / 59.0 * f64::from(i);
                (1.0 / a.cos()) as f32
            })
            .collect();
        scan.ranges_m.set(&ranges).unwrap();
        p.observe(&scan, sensor);
        let mut p = p.with_shapes(room_shapes());
        let kinds = [
            PlannerKind::AStar,
            PlannerKind::ThetaStar,
            PlannerKind::VisibilityGraph,
        ];
        let plan = |p: &mut EpisodicPlanner, kind| {
            let mut req = request(1.0, 1.5, 5.0, 1.5);
            req.planner = EnumField::new(kind);
            p.plan(&req).failure.get()
        };
        for kind in kinds {
            assert_eq!(plan(&mut p, kind), Ok(PlanFailure::NoPath), "{kind:?}");
        }
        // The obstacle is gone: beams pass through the door.
        let far: Vec<f32> = vec![7.9; 60];
        scan.ranges_m.set(&far).unwrap();
        p.observe(&scan, sensor);
        for kind in kinds {
            assert_eq!(plan(&mut p, kind), Ok(PlanFailure::None), "{kind:?}");
        }
        // The same hits on a tracked person standing in the door are left out of the map.
        scan.ranges_m.set(&ranges).unwrap();
        p.observe_around(&scan, sensor, &[(3.0, 1.5, 0.25)]);
        assert_eq!(plan(&mut p, PlannerKind::AStar), Ok(PlanFailure::None));
        // A person elsewhere does not hide them.
        p.observe_around(&scan, sensor, &[(4.5, 0.5, 0.25)]);
        assert_eq!(plan(&mut p, PlannerKind::AStar), Ok(PlanFailure::NoPath));
        // Localization lost: the marks are forgotten, the door is open on the static map.
        assert!(p.forget_observed() > 0);
        assert_eq!(plan(&mut p, PlannerKind::AStar), Ok(PlanFailure::None));
        assert_eq!(p.forget_observed(), 0);
    }

    #[test]
    fn a_segment_passes_through_every_cell_it_touches_even_a_clipped_corner() {
        let cells = |a, b| cells_on_segment(a, b).collect::<Vec<_>>();
        // Rises through y = 1 at x = 2.42: cell (2, 0), then (2, 1).
        assert_eq!(
            cells((0.5, 0.5), (2.5, 1.02)),
            [(0, 0), (1, 0), (2, 0), (2, 1)]
        );
        // Clips the corner of cell (1, 1) for 4 % of a cell (x from 1.96): a sample every
        // quarter cell, as before, could step over it.
        assert_eq!(
            cells((0.0, 0.0), (2.0, 1.02)),
            [(0, 0), (1, 0), (1, 1), (2, 1)]
        );
        // Exactly through the corner between (0, 0) and (1, 1): both cells beside it too.
        assert_eq!(
            cells((0.5, 0.5), (1.5, 1.5)),
            [(0, 0), (1, 0), (0, 1), (1, 1)]
        );
        // Backwards and within one cell.
        assert_eq!(cells((2.5, 0.5), (0.5, 0.5)), [(2, 0), (1, 0), (0, 0)]);
        assert_eq!(cells((0.2, 0.2), (0.8, 0.9)), [(0, 0)]);
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(48))]

            /// On random maps, a planned path's segments never cross the lethal inflation
            /// (apart from the start escaping it), and its ends are the request's.
            #[test]
            fn paths_never_cross_the_inflated_obstacles(
                blocks in proptest::collection::vec((0usize..60, 0usize..40, 1usize..6), 0..25),
                sx in 0.5..2.5f64, sy in 0.5..1.5f64, gx in 0.5..2.5f64, gy in 0.5..1.5f64,
                kind in prop_oneof![
                    Just(PlannerKind::AStar),
                    Just(PlannerKind::Nf1),
                    Just(PlannerKind::ThetaStar),
                ],
            ) {
                let (w, h) = (60usize, 40usize);
                let mut blocked = vec![false; w * h];
                for (c, r, size) in blocks {
                    for dr in 0..size {
                        for dc in 0..size {
                            if c + dc < w && r + dr < h {
                                blocked[(r + dr) * w + c + dc] = true;
                            }
                        }
                    }
                }
                let map = OccupancyGrid {
                    origin: Point2D::default(),
                    width: w,
                    height: h,
                    resolution_m: 0.05,
                    blocked,
                };
                let config = Config { start_escape_m: 0.0, ..Config::default() };
                let mut p = EpisodicPlanner::new(config, 0.1, &map);
                let mut req = request(sx, sy, gx, gy);
                req.planner = EnumField::new(kind);
                let path = p.plan(&req);
                if path.failure.get() == Ok(PlanFailure::None) {
                    let lethal = p.planning_grid();
                    let pts = path.points.as_slice().unwrap();
                    prop_assert_eq!((pts[0].x_m, pts[0].y_m), (sx, sy));
                    let last = pts[pts.len() - 1];
                    prop_assert_eq!((last.x_m, last.y_m), (gx, gy));
                    for s in pts.windows(2) {
                        for k in 0..=40 {
                            let t = f64::from(k) / 40.0;
                            let (x, y) = (s[0].x_m + (s[1].x_m - s[0].x_m) * t, s[0].y_m + (s[1].y_m - s[0].y_m) * t);
                            let c = p.frame().cell(x, y, w, h).unwrap();
                            prop_assert!(lethal.passable(c), "({x:.3}, {y:.3}) in the inflation");
                        }
                    }
                    prop_assert!(path.length_m.is_finite() && path.length_m > 0.0);
                }
            }
        }
    }
}
