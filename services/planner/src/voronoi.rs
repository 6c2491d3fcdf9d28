//! The generalised Voronoi diagram on the grid: the cells equidistant from two or more distinct
//! obstacles, the roadmap of maximal clearance (Choset & Burdick's GVD; Siegwart & Nourbakhsh,
//! chapter 6: a robot on it keeps as far from obstacles as the free space allows). Pure.
//!
//! - A brushfire from every blocked cell (and the outside of the grid) gives each free cell its
//!   nearest obstacle cell (its *site*) and the squared distance to it: a Dijkstra over the
//!   8-neighbourhood that carries sites, exact but for rare ties.
//! - A free cell is on the diagram where a 4-neighbour's site is a different obstacle: farther
//!   from its own site than both `2√2` cells and its own clearance, so that the neighbouring
//!   sites of one straight wall do not count. Of the two cells across a ridge, the one no nearer
//!   an obstacle is marked, so the diagram is about one cell thick.
//! - [`Voronoi`] turns it into per-cell costs: free on the diagram, dear off it, so that a path
//!   goes to the diagram, along it, and leaves it for the goal; where the diagram breaks (at a
//!   passage as narrow as a cell or two), the path bridges the gap.
//! - [`route`] leaves the start and reaches the goal by straight segments to cells within a
//!   footprint's width of them ([`Reach`]) and between them takes the cheapest way by those
//!   costs along the widest way there is ([`widest`]: cells narrower than its bottleneck are
//!   closed).
//! - [`simplify`] straightens the cell path only where a segment keeps the clearance of the
//!   cells it replaces, so the path's clearance survives.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::astar::SearchError;
use crate::grid::{Cell, Grid, MOVES};
use crate::smooth::line_of_sight;

/// The diagram over one grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagram {
    width: usize,
    height: usize,
    /// Distance from each cell's centre to its nearest obstacle cell's centre, cells (0 for
    /// blocked cells).
    clearance: Vec<f64>,
    /// Cells on the diagram.
    on: Vec<bool>,
    /// Each cell's nearest obstacle cell (its own for a blocked cell; -1 or the width/height
    /// for the outside).
    site: Vec<(i32, i32)>,
    /// Each cell centre's [`Diagram::clearance_at`].
    edge: Vec<f64>,
}

impl Diagram {
    /// The diagram of `grid` (passable = free; outside the grid counts as an obstacle).
    pub fn new(grid: &Grid) -> Self {
        let (w, h) = (grid.width(), grid.height());
        // Padded by one cell of obstacle all round: the outside's sites.
        let (pw, ph) = (w + 2, h + 2);
        let mut best = vec![u64::MAX; pw * ph];
        let mut site = vec![(0i64, 0i64); pw * ph];
        let mut heap = BinaryHeap::new();
        for py in 0..ph {
            for px in 0..pw {
                let inside = px >= 1 && py >= 1 && px <= w && py <= h;
                if !inside || !grid.passable((px - 1, py - 1)) {
                    let i = py * pw + px;
                    best[i] = 0;
                    site[i] = (px as i64, py as i64);
                    heap.push(Reverse((0u64, i as u32)));
                }
            }
        }
        while let Some(Reverse((d, i))) = heap.pop() {
            let i = i as usize;
            if d > best[i] {
                continue;
            }
            let (x, y) = ((i % pw) as i64, (i / pw) as i64);
            let s = site[i];
            for (dx, dy) in MOVES {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 1 || ny < 1 || nx > w as i64 || ny > h as i64 {
                    continue;
                }
                let n = ny as usize * pw + nx as usize;
                let nd = ((nx - s.0).pow(2) + (ny - s.1).pow(2)) as u64;
                if nd < best[n] {
                    best[n] = nd;
                    site[n] = s;
                    heap.push(Reverse((nd, n as u32)));
                }
            }
        }
        let at = |c: Cell| (c.1 + 1) * pw + c.0 + 1;
        let mut on = vec![false; w * h];
        let mut clearance = vec![0.0; w * h];
        let mut sites = vec![(0, 0); w * h];
        for y in 0..h {
            for x in 0..w {
                let i = at((x, y));
                clearance[y * w + x] = (best[i] as f64).sqrt();
                sites[y * w + x] = (site[i].0 as i32 - 1, site[i].1 as i32 - 1);
                if best[i] == 0 {
                    continue;
                }
                let s = site[i];
                let far = (best[i] as f64).max(8.0);
                let ridge = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|&(dx, dy)| {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            return false;
                        }
                        let n = at((nx as usize, ny as usize));
                        let t = site[n];
                        best[n] != 0
                            && best[i] >= best[n]
                            && (((s.0 - t.0).pow(2) + (s.1 - t.1).pow(2)) as f64) > far
                    });
                on[y * w + x] = ridge;
            }
        }
        let mut d = Self {
            width: w,
            height: h,
            clearance,
            on,
            site: sites,
            edge: Vec::new(),
        };
        d.edge = (0..w * h)
            .map(|i| d.clearance_at((i % w) as f64 + 0.5, (i / w) as f64 + 0.5))
            .collect();
        d
    }

    /// Whether `c` is on the diagram.
    pub fn on(&self, (x, y): Cell) -> bool {
        x < self.width && y < self.height && self.on[y * self.width + x]
    }

    /// Distance from `c`'s centre to the nearest obstacle cell's centre, cells.
    pub fn clearance(&self, (x, y): Cell) -> f64 {
        if x < self.width && y < self.height {
            self.clearance[y * self.width + x]
        } else {
            0.0
        }
    }

    /// Distance from the point `(x, y)` (cells; a cell's centre is at its index plus a half) to
    /// the nearest obstacle: the least distance to the squares of the sites of the cell it is
    /// in and of that cell's neighbours (0 in a blocked cell or outside the grid). Measured to
    /// the obstacle cells' edges, not their centres, so that a point diagonal to an obstacle's
    /// corner is not counted farther from it than one square to its side; between cell centres
    /// it keeps the ridge a diagram runs along, where interpolating cells' clearances would
    /// flatten it.
    pub fn clearance_at(&self, x: f64, y: f64) -> f64 {
        if !(x >= 0.0 && y >= 0.0) {
            return 0.0;
        }
        let (cx, cy) = (x as usize, y as usize);
        if cx >= self.width || cy >= self.height || self.clearance[cy * self.width + cx] == 0.0 {
            return 0.0;
        }
        let mut least = f64::INFINITY;
        for ny in cy.saturating_sub(1)..(cy + 2).min(self.height) {
            for nx in cx.saturating_sub(1)..(cx + 2).min(self.width) {
                let (sx, sy) = self.site[ny * self.width + nx];
                let dx = ((x - (f64::from(sx) + 0.5)).abs() - 0.5).max(0.0);
                let dy = ((y - (f64::from(sy) + 0.5)).abs() - 0.5).max(0.0);
                least = least.min(dx.hypot(dy));
            }
        }
        least
    }

    /// [`Diagram::clearance_at`] the centre of `c`: the distance to the nearest obstacle
    /// cell's edge (0 outside the grid).
    pub fn clearance_of(&self, (x, y): Cell) -> f64 {
        if x < self.width && y < self.height {
            self.edge[y * self.width + x]
        } else {
            0.0
        }
    }

    /// `grid` with every cell of clearance ([`Diagram::clearance_of`]) below `least` (cells)
    /// blocked too.
    pub fn narrower_than(&self, grid: &Grid, least: f64) -> Grid {
        let cells = grid
            .cells()
            .iter()
            .zip(&self.edge)
            .map(|(&free, &c)| free && c >= least)
            .collect();
        Grid::new(grid.width(), grid.height(), cells)
    }

    /// Cells on the diagram.
    pub fn len(&self) -> usize {
        self.on.iter().filter(|o| **o).count()
    }

    /// Whether no cell is on it.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A route's end and the cells a robot standing there reaches in a straight line within a
/// radius (a footprint's width): near an obstacle, the robot is near it whichever way it
/// leaves, so there the route is not measured cell by cell; it leaves by a straight segment to
/// the reached cell from which the widest way goes on (see [`route`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Reach {
    /// The end.
    pub end: Cell,
    /// The free cells within the radius that a straight segment from the end's centre reaches
    /// without crossing a blocked cell of the grid or coming nearer an obstacle than both its
    /// ends are ([`Diagram::clearance_at`]); the end itself first.
    pub cells: Vec<Cell>,
}

impl Reach {
    /// The cells of `grid` within `radius` cells of `end` reached from it ([`Reach::cells`]);
    /// none when `end` is blocked.
    pub fn new(d: &Diagram, grid: &Grid, end: Cell, radius: f64) -> Self {
        let mut cells = Vec::new();
        if grid.passable(end) {
            cells.push(end);
            let r = radius.max(0.0);
            let span = r.floor() as i64;
            for dy in -span..=span {
                for dx in -span..=span {
                    let (x, y) = (end.0 as i64 + dx, end.1 as i64 + dy);
                    if (dx == 0 && dy == 0)
                        || x < 0
                        || y < 0
                        || ((dx * dx + dy * dy) as f64) > r * r
                    {
                        continue;
                    }
                    let c = (x as usize, y as usize);
                    if grid.passable(c)
                        && line_of_sight(grid, end, c)
                        && keeps(d, end, c, d.clearance_of(end).min(d.clearance_of(c)))
                    {
                        cells.push(c);
                    }
                }
            }
        }
        Self { end, cells }
    }

    /// Only `end` itself: a route measured all the way to it.
    pub fn bare(end: Cell) -> Self {
        Self {
            end,
            cells: vec![end],
        }
    }
}

/// How much more a step off the diagram costs than one on it (the A* cost `1 + OFF`).
pub const OFF_DIAGRAM_COST: f64 = 4.0;

/// The diagram of a planning grid and the per-cell costs that keep a cost-aware A* on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Voronoi {
    /// The diagram.
    pub diagram: Diagram,
    /// The base costs, plus [`OFF_DIAGRAM_COST`] off the diagram.
    pub costs: Vec<f64>,
}

impl Voronoi {
    /// The roadmap of `grid`, its costs added to `base` (one per cell, e.g. the clearance costs
    /// of the costmap, so that the way to and from the diagram keeps off walls too; empty for
    /// none).
    pub fn new(grid: &Grid, base: &[f64]) -> Self {
        let diagram = Diagram::new(grid);
        let costs = diagram
            .on
            .iter()
            .enumerate()
            .map(|(i, &on)| {
                base.get(i).copied().unwrap_or(0.0) + if on { 0.0 } else { OFF_DIAGRAM_COST }
            })
            .collect();
        Self { diagram, costs }
    }
}

/// The widest way between two ends: the largest clearance `b` such that a cell `from` reaches
/// is joined to one `to` reaches by a path of free cells (8-connected, no corner cutting) with
/// every cell at `b` or more ([`Diagram::clearance_of`]), those two and the cells beside a
/// diagonal step included — so a search on [`Diagram::narrower_than`]`(b)` joins them. A
/// bottleneck ("maximin") flood from `to`'s cells in Dijkstra's order, widest first, until a
/// cell of `from` is settled. `None` when no two are joined.
pub fn widest(d: &Diagram, grid: &Grid, from: &Reach, to: &Reach) -> Option<f64> {
    let (w, h) = (grid.width(), grid.height());
    let index = |(x, y): Cell| y * w + x;
    let mut wanted = vec![false; w * h];
    for &c in from.cells.iter().filter(|&&c| grid.passable(c)) {
        wanted[index(c)] = true;
    }
    let mut best = vec![f64::NEG_INFINITY; w * h];
    let mut heap = BinaryHeap::new();
    for &c in to.cells.iter().filter(|&&c| grid.passable(c)) {
        let b = d.clearance_of(c);
        if b > best[index(c)] {
            best[index(c)] = b;
            heap.push((b.to_bits(), c));
        }
    }
    while let Some((bits, here)) = heap.pop() {
        let b = f64::from_bits(bits);
        if b < best[index(here)] {
            continue;
        }
        // Settled in decreasing order: the first of `from`'s is the widest.
        if wanted[index(here)] {
            return Some(b);
        }
        for step in grid.steps(here) {
            let n = step.to;
            // A diagonal step needs both cells beside it (no corner cutting), so they are on
            // the way too.
            let beside = step.beside.map_or(f64::INFINITY, |(a, c)| {
                d.clearance_of(a).min(d.clearance_of(c))
            });
            let through = b.min(d.clearance_of(n)).min(beside);
            if through > best[index(n)] {
                best[index(n)] = through;
                heap.push((through.to_bits(), n));
            }
        }
    }
    None
}

/// The route of the most clearance from `from`'s end to `to`'s (cells, the ends included):
/// a straight segment from the start to a cell it reaches, the cheapest way (by `costs`, one
/// per cell, the A* cost `length × (1 + cost)` of entering a cell) on the grid narrowed to the
/// widest way's bottleneck ([`widest`]) to a cell the goal reaches, straightened where it keeps
/// its clearance ([`simplify`]), and a straight segment to the goal. Of the reached cells on
/// the narrowed grid, the pair (one the start reaches, one the goal reaches) falling least
/// short of [`EXIT_MARGIN`] above the bottleneck together is taken, then the cheapest way (the
/// segments costed like the cells along them): where an end is tight, the route leaves it for
/// the clearest place in reach (a corner along its bisector), not along the wall; in the open
/// the cheapest way on decides. At most `max_expansions` cells are settled in the search.
pub fn route(
    d: &Diagram,
    grid: &Grid,
    costs: &[f64],
    from: &Reach,
    to: &Reach,
    max_expansions: usize,
) -> Result<Vec<Cell>, SearchError> {
    let b = widest(d, grid, from, to).ok_or(SearchError::NoPath)?;
    let open = d.narrower_than(grid, b);
    let (w, h) = (grid.width(), grid.height());
    let index = |(x, y): Cell| y * w + x;
    let cost = |c: Cell| costs.get(index(c)).copied().unwrap_or(0.0);
    // How much less clear than `b + EXIT_MARGIN` a cell the route leaves from or arrives at
    // is: the less (the two ends' together), the better, before the cost.
    let short = |c: Cell| (b + EXIT_MARGIN - d.clearance_of(c)).max(0.0);
    // (the shortfall of the reached cell it ends at, the cost) of the cheapest way from each
    // cell to the goal, backwards from the cells the goal reaches (each starting at its
    // segment's cost); `next` is the way on.
    let mut g = vec![(f64::INFINITY, f64::INFINITY); w * h];
    let mut next = vec![usize::MAX; w * h];
    let mut wanted = vec![false; w * h];
    let mut left = 0;
    for &c in &from.cells {
        if open.passable(c) && !wanted[index(c)] {
            wanted[index(c)] = true;
            left += 1;
        }
    }
    let mut heap = BinaryHeap::new();
    for &c in &to.cells {
        let label = (short(c), hop_cost(costs, w, c, to.end));
        if open.passable(c) && label < g[index(c)] {
            g[index(c)] = label;
            heap.push(Reverse((label.0.to_bits(), label.1.to_bits(), index(c))));
        }
    }
    let mut settled = 0;
    while let Some(Reverse((a, k, i))) = heap.pop() {
        let (a, k) = (f64::from_bits(a), f64::from_bits(k));
        if (a, k) > g[i] {
            continue;
        }
        settled += 1;
        if settled > max_expansions {
            return Err(SearchError::BudgetExhausted);
        }
        if wanted[i] {
            wanted[i] = false;
            left -= 1;
            if left == 0 {
                break;
            }
        }
        let here = (i % w, i / w);
        for step in open.steps(here) {
            // Backwards: the step from `step.to` enters `here`.
            let n = index(step.to);
            let through = (a, k + step.length * (1.0 + cost(here)));
            if through < g[n] {
                g[n] = through;
                next[n] = i;
                heap.push(Reverse((through.0.to_bits(), through.1.to_bits(), n)));
            }
        }
    }
    // Each candidate's (shortfall, cost) once; the first of the least.
    let (_, exit) = from
        .cells
        .iter()
        .filter(|&&c| g[index(c)].1.is_finite())
        .map(|&c| {
            let (a, k) = g[index(c)];
            ((a + short(c), hop_cost(costs, w, from.end, c) + k), c)
        })
        .min_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal))
        .ok_or(SearchError::NoPath)?;
    let mut way = vec![exit];
    let mut i = index(exit);
    while next[i] != usize::MAX {
        i = next[i];
        way.push((i % w, i / w));
    }
    let mut cells = vec![from.end];
    cells.extend(simplify(d, &way));
    cells.push(to.end);
    cells.dedup();
    Ok(cells)
}

/// How much clearer than the widest way's bottleneck the cells a route leaves from and arrives
/// at should be where a start or goal allows (cells; [`route`]): about the rounding between a
/// grid's clearances and the world's, so that where the ends are tight, the segments to them
/// leave as clear as the ends allow rather than at the bottleneck, and elsewhere it changes
/// nothing.
const EXIT_MARGIN: f64 = 1.0;

/// What a straight segment between the centres of `a` and `b` costs by the A* rule: its length
/// times one plus the mean cost of the cells it passes (sampled every quarter cell).
fn hop_cost(costs: &[f64], width: usize, a: Cell, b: Cell) -> f64 {
    let (dx, dy) = (b.0 as f64 - a.0 as f64, b.1 as f64 - a.1 as f64);
    let length = dx.hypot(dy);
    if length == 0.0 {
        return 0.0;
    }
    let n = (length * 4.0).ceil() as usize;
    let sum: f64 = (0..n)
        .map(|k| {
            let t = (k as f64 + 0.5) / n as f64;
            let (x, y) = (a.0 as f64 + 0.5 + dx * t, a.1 as f64 + 0.5 + dy * t);
            costs
                .get(y as usize * width + x as usize)
                .copied()
                .unwrap_or(0.0)
        })
        .sum();
    length * (1.0 + sum / n as f64)
}

/// Whether the segment between the centres of `a` and `b` keeps, at each point, at least
/// `floor` cells of clearance ([`Diagram::clearance_at`], the point's own, not its cell's), or
/// near an end with less, the clearance rising from that end's by [`ASCENT_SLOPE`] per cell
/// away from it.
fn keeps(d: &Diagram, a: Cell, b: Cell, floor: f64) -> bool {
    let (x0, y0) = (a.0 as f64 + 0.5, a.1 as f64 + 0.5);
    let (dx, dy) = (b.0 as f64 - a.0 as f64, b.1 as f64 - a.1 as f64);
    let length = dx.hypot(dy);
    let (ca, cb) = (d.clearance_of(a), d.clearance_of(b));
    let steps = (dx.abs().max(dy.abs()) * 4.0).ceil().max(1.0) as usize;
    (0..=steps).all(|k| {
        let t = k as f64 / steps as f64;
        let need = floor
            .min(ca + ASCENT_SLOPE * t * length)
            .min(cb + ASCENT_SLOPE * (1.0 - t) * length);
        d.clearance_at(x0 + dx * t, y0 + dy * t) >= need - KEEP_TOLERANCE
    })
}

/// How fast a straightened segment must gain clearance leaving an end that has less than the
/// cells it replaces (cells of clearance per cell along it): a segment from a cell near a wall
/// must move away from the wall, not run along it at the end's clearance. Just under `1/√2`,
/// the rate along a corner's bisector, the most a corner allows: a path out of a corner leaves
/// along the bisector.
const ASCENT_SLOPE: f64 = 0.7;

/// How much less clearance than asked a point of a straightened segment may have (cells):
/// rounding only.
const KEEP_TOLERANCE: f64 = 0.01;

/// The cell path straightened: from each kept cell, the furthest later cell reachable by a
/// segment that keeps the least clearance of the cells it replaces, except near its ends, where
/// it must climb from the end's clearance by [`ASCENT_SLOPE`] ([`keeps`]); so no stretch of the
/// path comes nearer an obstacle than the diagram's path did there. The cells that only climb
/// from an end (each clearer than the one before it) do not set the least: a path that starts
/// by a wall and climbs away from it must go on climbing, not run along the wall at the
/// clearance of its first step.
pub fn simplify(d: &Diagram, cells: &[Cell]) -> Vec<Cell> {
    let Some(&first) = cells.first() else {
        return Vec::new();
    };
    let n = cells.len();
    let clear: Vec<f64> = cells.iter().map(|&c| d.clearance_of(c)).collect();
    // climb_to[k]: the first index of the run of cells, each clearer than the one before it,
    // that ends at k (k itself when the cell before is no less clear).
    let mut climb_to = vec![0; n];
    for k in 1..n {
        climb_to[k] = if clear[k - 1] < clear[k] {
            climb_to[k - 1]
        } else {
            k
        };
    }
    let mut out = vec![first];
    let mut i = 0;
    let mut least = Vec::with_capacity(n);
    while i + 1 < n {
        // The cells clearer than each before them from cells[i] on climb from it.
        let mut from = i + 1;
        while from < n && clear[from] > clear[from - 1] {
            from += 1;
        }
        // least[k - from]: the least clearance of cells[from..=k].
        least.clear();
        let mut m = f64::INFINITY;
        for &c in &clear[from..] {
            m = m.min(c);
            least.push(m);
        }
        let floor = |j: usize| {
            // Between the climb from cells[i] and the climb to cells[j].
            let to = climb_to[j];
            if to > from {
                least[to - 1 - from]
            } else {
                f64::INFINITY
            }
        };
        let mut j = n - 1;
        while j > i + 1 && !keeps(d, cells[i], cells[j], floor(j)) {
            j -= 1;
        }
        out.push(cells[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;

    #[test]
    fn a_corridor_s_diagram_is_its_centre_line() {
        // 9 rows between the outside above and below: the centre row, 4 from both.
        let g = Grid::new(30, 9, vec![true; 30 * 9]);
        let d = Diagram::new(&g);
        for x in 6..24 {
            assert!(d.on((x, 4)), "centre at x {x}");
            for y in [0, 1, 2, 6, 7, 8] {
                assert!(!d.on((x, y)), "off centre at ({x}, {y})");
            }
        }
        assert_eq!(d.clearance((10, 4)), 5.0);
        assert_eq!(d.clearance((10, 0)), 1.0);
        // Measured to the obstacles' edges, at any point: the centre row's centre is 4.5 from
        // the outside (beyond row 0's lower edge and row 8's upper one), a point on the edge
        // between rows 4 and 5 is 4 from the upper side, a blocked point none.
        assert_eq!(d.clearance_of((10, 4)), 4.5);
        assert_eq!(d.clearance_at(10.3, 4.5), 4.5);
        assert_eq!(d.clearance_at(10.3, 5.0), 4.0);
        assert_eq!(d.clearance_at(10.0, 0.25), 0.25);
        assert_eq!(d.clearance_at(-0.1, 4.5), 0.0);
        assert_eq!(d.clearance_at(10.0, 9.5), 0.0);
    }

    /// Rows of text as a grid and its diagram.
    fn world(rows: &[String]) -> (Grid, Diagram) {
        let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&rows);
        let d = Diagram::new(&g);
        (g, d)
    }

    /// Whether some cell of `a` is joined to some cell of `b` on `grid` (the planners' moves).
    fn joined(grid: &Grid, a: &[Cell], b: &[Cell]) -> bool {
        let mut seen = vec![false; grid.width() * grid.height()];
        let mut stack: Vec<Cell> = a.iter().copied().filter(|&c| grid.passable(c)).collect();
        while let Some(c) = stack.pop() {
            let i = c.1 * grid.width() + c.0;
            if std::mem::replace(&mut seen[i], true) {
                continue;
            }
            if b.contains(&c) {
                return true;
            }
            stack.extend(grid.steps(c).map(|s| s.to));
        }
        false
    }

    #[test]
    fn an_end_reaches_the_cells_in_sight_within_its_radius_but_none_behind_a_wall() {
        // A wall two cells to the right of the end, rows 2..9; the end by the bottom edge.
        let mut rows = vec!["...............".to_string(); 12];
        for r in rows.iter_mut().take(9).skip(2) {
            r.replace_range(7..8, "#");
        }
        let (g, d) = world(&rows);
        let end = (5, 0);
        let reach = Reach::new(&d, &g, end, 4.0);
        assert_eq!(reach.cells.first(), Some(&end));
        for &(x, y) in &reach.cells {
            let (dx, dy) = (x as f64 - 5.0, y as f64);
            assert!(dx * dx + dy * dy <= 16.0, "({x}, {y}) beyond the radius");
            assert!(x < 7 || y < 2, "({x}, {y}) is behind the wall");
        }
        assert!(reach.cells.contains(&(5, 4)) && reach.cells.contains(&(8, 1)));
        assert!(
            !reach.cells.contains(&(9, 3)),
            "behind the wall's end, out of sight"
        );
        // Along the edge the segment stays as near it as the end is: reached; a blocked end
        // reaches nothing.
        assert!(reach.cells.contains(&(1, 0)));
        let mut blocked = rows.clone();
        blocked[0].replace_range(5..6, "#");
        let (g, d) = world(&blocked);
        assert!(Reach::new(&d, &g, end, 4.0).cells.is_empty());
        assert_eq!(Reach::bare((3, 3)).cells, vec![(3, 3)]);
    }

    #[test]
    fn a_route_leaves_a_corner_along_its_bisector_to_the_edge_of_the_reach() {
        // An open room; the start in its lower left corner, the goal in the open.
        let rows = vec!["..............................".to_string(); 30];
        let (g, d) = world(&rows);
        let (s, t) = ((0, 0), (20, 25));
        let (from, to) = (Reach::new(&d, &g, s, 6.0), Reach::new(&d, &g, t, 6.0));
        let cells = route(&d, &g, &[], &from, &to, usize::MAX).unwrap();
        assert_eq!(cells.first(), Some(&s));
        assert_eq!(cells.last(), Some(&t));
        // The clearest cell 6 from the corner is on the diagonal: (4, 4), 4.5 clear.
        assert_eq!(cells[1], (4, 4), "{cells:?}");
        // Every corner but the ends is at least as clear as the way's bottleneck.
        let b = widest(&d, &g, &from, &to).unwrap();
        assert!(cells[1..cells.len() - 1]
            .iter()
            .all(|&c| d.clearance_of(c) >= b));
    }

    #[test]
    fn a_route_from_beside_a_wall_climbs_away_from_it_first() {
        // A 40 × 21 hall; the start by the bottom wall, the goal by the bottom wall too, far to
        // the right. The shortest way runs along the wall; the route leaves it straight away
        // for the hall's middle and comes back to it at the end.
        let rows = vec!["........................................".to_string(); 21];
        let (g, d) = world(&rows);
        let (s, t) = ((2, 0), (37, 0));
        let radius = 5.0;
        let cells = route(
            &d,
            &g,
            &[],
            &Reach::new(&d, &g, s, radius),
            &Reach::new(&d, &g, t, radius),
            usize::MAX,
        )
        .unwrap();
        let (first, last) = (cells[1], cells[cells.len() - 2]);
        assert!(
            d.clearance_of(first) >= d.clearance_of(s) + 4.0,
            "{first:?} in {cells:?}"
        );
        assert!(d.clearance_of(last) >= d.clearance_of(t) + 4.0, "{cells:?}");
        // Nothing in between comes back to the wall.
        assert!(cells[1..cells.len() - 1]
            .iter()
            .all(|&c| d.clearance_of(c) >= 4.5));
    }

    #[test]
    fn a_route_keeps_to_the_expansion_budget() {
        let rows = vec!["..............................".to_string(); 30];
        let (g, d) = world(&rows);
        let (from, to) = (Reach::bare((1, 1)), Reach::bare((28, 28)));
        assert_eq!(
            route(&d, &g, &[], &from, &to, 10),
            Err(SearchError::BudgetExhausted)
        );
        assert!(route(&d, &g, &[], &from, &to, 900).is_ok());
    }

    #[test]
    fn a_pillar_splits_the_diagram_round_both_sides() {
        // A room with a pillar in the middle: the diagram passes above and below it.
        let mut rows = vec!["..............................".to_string(); 21];
        for r in rows.iter_mut().take(12).skip(9) {
            r.replace_range(13..17, "####");
        }
        let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&rows);
        let d = Diagram::new(&g);
        let above = (0..9).any(|y| d.on((15, y)));
        let below = (12..21).any(|y| d.on((15, y)));
        assert!(above && below, "{} cells on the diagram", d.len());
    }

    #[test]
    fn the_widest_way_goes_round_a_narrow_gap() {
        // A wall across a room with a 1-cell gap near the ends' side, and an 8-cell one far
        // off (columns 22..30, the map's edge beyond): the shortest way takes the narrow gap,
        // the widest the far one.
        let mut rows = vec!["..............................".to_string(); 30];
        rows[15] = "###.##################........".to_string();
        let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&rows);
        let d = Diagram::new(&g);
        let (s, t) = ((3, 5), (3, 25));
        let b = widest(&d, &g, &Reach::bare(s), &Reach::bare(t)).unwrap();
        assert!(b > d.clearance_of((3, 15)), "{b}");
        let open = d.narrower_than(&g, b);
        assert!(!open.passable((3, 15)), "the narrow gap is closed");
        let mut a = AStar::new(&g);
        let shortest = a.search(&g, s, t).unwrap();
        let wide = a.search(&open, s, t).unwrap();
        assert!(shortest.cells.contains(&(3, 15)));
        assert!(wide.cells.iter().any(|&(x, y)| y == 15 && x >= 22));
        assert!(wide.length > shortest.length);
        assert!(wide.cells.iter().all(|&c| d.clearance_of(c) >= b));
        // Not joined: none.
        let mut closed = rows.iter().map(|r| r.to_string()).collect::<Vec<_>>();
        closed[15] = "##############################".to_string();
        let closed: Vec<&str> = closed.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&closed);
        let d = Diagram::new(&g);
        assert_eq!(widest(&d, &g, &Reach::bare(s), &Reach::bare(t)), None);
        assert_eq!(
            route(&d, &g, &[], &Reach::bare(s), &Reach::bare(t), usize::MAX),
            Err(SearchError::NoPath)
        );
    }

    proptest::proptest! {
        /// Whatever the grid and the radius round the ends, the widest way's bottleneck leaves
        /// a cell the start reaches joined to one the goal reaches on the grid narrowed to it,
        /// and nothing wider does; the route is there exactly when they are joined, runs from
        /// the start to the goal through cells at the bottleneck or more, and leaves and
        /// arrives by straight segments to cells the ends reach (or from an end on the way).
        #[test]
        fn the_route_keeps_the_widest_way_s_bottleneck(
            (w, h) in (3usize..25, 3usize..25),
            cells in proptest::collection::vec(proptest::bool::weighted(0.75), 625),
            s in (0usize..25, 0usize..25),
            t in (0usize..25, 0usize..25),
            radius in 0.0f64..4.0,
        ) {
            let g = Grid::new(w, h, cells[..w * h].to_vec());
            let (s, t) = ((s.0 % w, s.1 % h), (t.0 % w, t.1 % h));
            let d = Diagram::new(&g);
            let (from, to) = (Reach::new(&d, &g, s, radius), Reach::new(&d, &g, t, radius));
            let found = route(&d, &g, &[], &from, &to, usize::MAX);
            match widest(&d, &g, &from, &to) {
                Some(b) => {
                    let open = d.narrower_than(&g, b);
                    proptest::prop_assert!(joined(&open, &from.cells, &to.cells));
                    let wider = d.narrower_than(&g, b + 1e-6);
                    proptest::prop_assert!(!joined(&wider, &from.cells, &to.cells));
                    let cells = found.unwrap();
                    proptest::prop_assert_eq!(cells.first(), Some(&s));
                    proptest::prop_assert_eq!(cells.last(), Some(&t));
                    // (Unless the end itself is on the way: then the way starts or ends there.)
                    if cells.len() > 2 {
                        proptest::prop_assert!(
                            from.cells.contains(&cells[1]) || d.clearance_of(s) >= b
                        );
                        proptest::prop_assert!(
                            to.cells.contains(&cells[cells.len() - 2]) || d.clearance_of(t) >= b
                        );
                    }
                    for &c in cells.iter().skip(1).take(cells.len().saturating_sub(2)) {
                        proptest::prop_assert!(d.clearance_of(c) >= b);
                    }
                }
                None => {
                    proptest::prop_assert!(!joined(&g, &from.cells, &to.cells));
                    proptest::prop_assert_eq!(found, Err(SearchError::NoPath));
                }
            }
        }
    }

    #[test]
    fn the_roadmap_path_keeps_more_clearance_than_the_shortest() {
        // A wide hall with a wall part-way across: the shortest path hugs the wall's end; the
        // roadmap's keeps to the middle of the gap and the hall.
        let mut rows = vec!["........................................".to_string(); 24];
        for r in rows.iter_mut().take(16) {
            r.replace_range(19..21, "##");
        }
        let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&rows);
        let v = Voronoi::new(&g, &[]);
        let mut a = AStar::new(&g);
        let (s, t) = ((2, 2), (37, 2));
        let shortest = a.search(&g, s, t).unwrap();
        let roadmap = a.search_with_costs(&g, Some(&v.costs), s, t).unwrap();
        let least = |cells: &[Cell]| {
            cells[3..cells.len() - 3]
                .iter()
                .map(|&c| v.diagram.clearance(c))
                .fold(f64::INFINITY, f64::min)
        };
        assert!(least(&roadmap.cells) > least(&shortest.cells) + 1.0);
        // Straightened, it keeps that clearance and gets far fewer points.
        let straight = simplify(&v.diagram, &roadmap.cells);
        assert!(
            straight.len() < roadmap.cells.len() / 3,
            "{}",
            straight.len()
        );
        assert_eq!(straight.first(), Some(&s));
        assert_eq!(straight.last(), Some(&t));
        // No point of it, three cells or more from the ends, is nearer an obstacle than the
        // roadmap's cells are there (measured at the points themselves).
        let roadmap_least = roadmap.cells[3..roadmap.cells.len() - 3]
            .iter()
            .map(|&c| v.diagram.clearance_of(c))
            .fold(f64::INFINITY, f64::min);
        let mut kept = f64::INFINITY;
        for w in straight.windows(2) {
            let (a, b) = (w[0], w[1]);
            for k in 0..=100 {
                let f = k as f64 / 100.0;
                let x = a.0 as f64 + 0.5 + (b.0 as f64 - a.0 as f64) * f;
                let y = a.1 as f64 + 0.5 + (b.1 as f64 - a.1 as f64) * f;
                let from_ends = [s, t]
                    .iter()
                    .map(|e| (x - e.0 as f64 - 0.5).hypot(y - e.1 as f64 - 0.5))
                    .fold(f64::INFINITY, f64::min);
                if from_ends >= 3.0 {
                    kept = kept.min(v.diagram.clearance_at(x, y));
                }
            }
        }
        assert!(
            kept >= roadmap_least - KEEP_TOLERANCE,
            "{kept} against {roadmap_least}"
        );
        // Out of the corner it starts in along the bisector.
        assert!(straight[1].0 == straight[1].1, "{straight:?}");
    }

    #[test]
    fn a_blocked_grid_has_no_diagram() {
        let g = Grid::new(5, 5, vec![false; 25]);
        let d = Diagram::new(&g);
        assert!(d.is_empty());
        assert_eq!(simplify(&d, &[]), Vec::<Cell>::new());
    }
}
