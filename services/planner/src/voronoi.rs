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
//! - [`Voronoi`] turns it into per-cell costs for the cost-aware A*: free on the diagram, dear
//!   off it, so that a path goes to the diagram, along it, and leaves it for the goal; where the
//!   diagram breaks (at a passage as narrow as a cell or two), the path bridges the gap.
//! - [`simplify`] straightens the cell path only where a segment keeps the clearance of the
//!   cells it replaces, so the path's clearance survives.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Cell, Grid};

/// The 8-neighbourhood.
const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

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
            for (dx, dy) in NEIGHBOURS {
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
        for y in 0..h {
            for x in 0..w {
                let i = at((x, y));
                clearance[y * w + x] = (best[i] as f64).sqrt();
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
        Self {
            width: w,
            height: h,
            clearance,
            on,
        }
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

    /// `grid` (the diagram's) with every cell of clearance below `least` (cells) blocked too.
    pub fn narrower_than(&self, grid: &Grid, least: f64) -> Grid {
        let cells = grid
            .cells()
            .iter()
            .zip(&self.clearance)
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

/// How much narrower than the widest way's bottleneck a cell may be and still be open to the
/// route (cells): routes whose bottlenecks differ by less are told apart by length.
pub const WIDEST_SLACK: f64 = 0.5;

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

/// The way from `from` up to the diagram: steepest ascent of clearance over the 8-neighbourhood
/// (free cells of `grid`, no corner cutting) until a cell on the diagram, or one no neighbour
/// beats, or `max_steps`. The first cell is `from`.
pub fn ascent(d: &Diagram, grid: &Grid, from: Cell, max_steps: usize) -> Vec<Cell> {
    let mut out = vec![from];
    let mut here = from;
    for _ in 0..max_steps {
        if d.on(here) {
            break;
        }
        let mut best = (d.clearance(here), here);
        for step in grid.steps(here) {
            if d.clearance(step.to) > best.0 {
                best = (d.clearance(step.to), step.to);
            }
        }
        if best.1 == here {
            break;
        }
        here = best.1;
        out.push(here);
    }
    out
}

/// The widest way between `from` and `to`: the largest clearance `b` such that some path of
/// free cells (8-connected, no corner cutting) joins them with every cell at `b` or more, the
/// cells beside a diagonal step included (so a search on [`Diagram::narrower_than`]`(b)` finds it)
/// (a bottleneck, "maximin" search: Dijkstra's order by the best bottleneck so far, widest
/// first); `None` when they are not joined. Cells of clearance below it are closed to a route
/// that is to keep the most clearance there is ([`Diagram::narrower_than`]).
pub fn widest(d: &Diagram, grid: &Grid, from: Cell, to: Cell) -> Option<f64> {
    let (w, h) = (grid.width(), grid.height());
    if !grid.passable(from) || !grid.passable(to) {
        return None;
    }
    let index = |(x, y): Cell| y * w + x;
    let mut best = vec![f64::NEG_INFINITY; w * h];
    let mut heap = BinaryHeap::new();
    best[index(from)] = d.clearance(from);
    heap.push((d.clearance(from).to_bits(), from));
    while let Some((bits, here)) = heap.pop() {
        let b = f64::from_bits(bits);
        if b < best[index(here)] {
            continue;
        }
        if here == to {
            return Some(b);
        }
        for step in grid.steps(here) {
            let n = step.to;
            // A diagonal step needs both cells beside it (no corner cutting), so they are on
            // the way too.
            let beside = step
                .beside
                .map_or(f64::INFINITY, |(a, c)| d.clearance(a).min(d.clearance(c)));
            let through = b.min(d.clearance(n)).min(beside);
            if through > best[index(n)] {
                best[index(n)] = through;
                heap.push((through.to_bits(), n));
            }
        }
    }
    None
}

/// Whether the segment between the centres of `a` and `b` keeps, at each point, at least
/// `floor` cells of clearance, or near an end with less, the clearance rising from that end's
/// by [`ASCENT_SLOPE`] per cell away from it.
fn keeps(d: &Diagram, a: Cell, b: Cell, floor: f64) -> bool {
    let (x0, y0) = (a.0 as f64 + 0.5, a.1 as f64 + 0.5);
    let (dx, dy) = (b.0 as f64 - a.0 as f64, b.1 as f64 - a.1 as f64);
    let length = dx.hypot(dy);
    let (ca, cb) = (d.clearance(a), d.clearance(b));
    let steps = (dx.abs().max(dy.abs()) * 4.0).ceil().max(1.0) as usize;
    (0..=steps).all(|k| {
        let t = k as f64 / steps as f64;
        let (x, y) = (x0 + dx * t, y0 + dy * t);
        let need = floor
            .min(ca + ASCENT_SLOPE * t * length)
            .min(cb + ASCENT_SLOPE * (1.0 - t) * length)
            - 0.5;
        x >= 0.0 && y >= 0.0 && d.clearance((x as usize, y as usize)) >= need
    })
}

/// How fast a straightened segment must gain clearance leaving an end that has less than the
/// cells it replaces (cells of clearance per cell along it): a segment from a cell near a wall
/// must move away from the wall, not run along it at the end's clearance.
const ASCENT_SLOPE: f64 = 0.5;

/// The cell path straightened: from each kept cell, the furthest later cell reachable by a
/// segment that keeps the least clearance of the cells it replaces (less half a cell), except
/// near its ends where their own clearance is less ([`keeps`]); so no stretch of the path comes
/// nearer an obstacle than the diagram's path did there.
pub fn simplify(d: &Diagram, cells: &[Cell]) -> Vec<Cell> {
    let Some(&first) = cells.first() else {
        return Vec::new();
    };
    let mut out = vec![first];
    let mut i = 0;
    let mut least = Vec::with_capacity(cells.len());
    while i + 1 < cells.len() {
        // The least clearance of the cells between cells[i] and cells[j], for every j.
        least.clear();
        let mut m = f64::INFINITY;
        for &c in &cells[i + 1..] {
            least.push(m);
            m = m.min(d.clearance(c));
        }
        let mut j = cells.len() - 1;
        while j > i + 1 && !keeps(d, cells[i], cells[j], least[j - i - 1]) {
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
    }

    #[test]
    fn the_ascent_climbs_straight_to_the_diagram() {
        let g = Grid::new(30, 9, vec![true; 30 * 9]);
        let d = Diagram::new(&g);
        let up = ascent(&d, &g, (12, 0), 100);
        assert_eq!(up.first(), Some(&(12, 0)));
        assert!(d.on(*up.last().unwrap()), "{up:?}");
        assert_eq!(up.len(), 5, "four steps up to the centre row: {up:?}");
        assert_eq!(ascent(&d, &g, (12, 4), 100), vec![(12, 4)], "already on it");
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
        let b = widest(&d, &g, s, t).unwrap();
        assert!(b > d.clearance((3, 15)), "{b}");
        let open = d.narrower_than(&g, b - WIDEST_SLACK);
        assert!(!open.passable((3, 15)), "the narrow gap is closed");
        let mut a = AStar::new(&g);
        let shortest = a.search(&g, s, t).unwrap();
        let wide = a.search(&open, s, t).unwrap();
        assert!(shortest.cells.contains(&(3, 15)));
        assert!(wide.cells.iter().any(|&(x, y)| y == 15 && x >= 22));
        assert!(wide.length > shortest.length);
        assert!(wide
            .cells
            .iter()
            .all(|&c| d.clearance(c) >= b - WIDEST_SLACK));
        // Not joined: none.
        let mut closed = rows.iter().map(|r| r.to_string()).collect::<Vec<_>>();
        closed[15] = "##############################".to_string();
        let closed: Vec<&str> = closed.iter().map(String::as_str).collect();
        let g = Grid::from_rows(&closed);
        assert_eq!(widest(&Diagram::new(&g), &g, s, t), None);
    }

    proptest::proptest! {
        /// Whatever the grid, the widest way's bottleneck leaves the ends joined on the grid
        /// narrowed to it, and nothing wider does.
        #[test]
        fn a_search_on_the_grid_narrowed_to_the_bottleneck_finds_a_way(
            (w, h) in (3usize..25, 3usize..25),
            cells in proptest::collection::vec(proptest::bool::weighted(0.75), 625),
            s in (0usize..25, 0usize..25),
            t in (0usize..25, 0usize..25),
        ) {
            let g = Grid::new(w, h, cells[..w * h].to_vec());
            let (s, t) = ((s.0 % w, s.1 % h), (t.0 % w, t.1 % h));
            let d = Diagram::new(&g);
            let mut a = AStar::new(&g);
            match widest(&d, &g, s, t) {
                Some(b) => {
                    proptest::prop_assert!(a.search(&d.narrower_than(&g, b), s, t).is_some());
                    let wider = d.narrower_than(&g, b + 1e-6);
                    proptest::prop_assert!(a.search(&wider, s, t).is_none());
                }
                None => proptest::prop_assert!(a.search(&g, s, t).is_none()),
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
            straight.len() < roadmap.cells.len() / 4,
            "{}",
            straight.len()
        );
        assert_eq!(straight.first(), Some(&s));
        assert_eq!(straight.last(), Some(&t));
        let everywhere = |cells: &[Cell]| {
            cells
                .iter()
                .map(|&c| v.diagram.clearance(c))
                .fold(f64::INFINITY, f64::min)
        };
        let kept = everywhere(&straight_cells(&straight));
        assert!(kept >= everywhere(&roadmap.cells) - 0.5, "{kept}");
    }

    /// Every cell the segments of a corner list pass through (their centres, sampled).
    fn straight_cells(corners: &[Cell]) -> Vec<Cell> {
        let mut out = Vec::new();
        for w in corners.windows(2) {
            let (dx, dy) = (w[1].0 as f64 - w[0].0 as f64, w[1].1 as f64 - w[0].1 as f64);
            let n = (dx.abs().max(dy.abs()) * 4.0).ceil().max(1.0) as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let (x, y) = (w[0].0 as f64 + 0.5 + dx * t, w[0].1 as f64 + 0.5 + dy * t);
                out.push((x as usize, y as usize));
            }
        }
        out
    }

    #[test]
    fn a_blocked_grid_has_no_diagram() {
        let g = Grid::new(5, 5, vec![false; 25]);
        let d = Diagram::new(&g);
        assert!(d.is_empty());
        assert_eq!(simplify(&d, &[]), Vec::<Cell>::new());
    }
}
