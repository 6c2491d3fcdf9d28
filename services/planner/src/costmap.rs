//! The planner's costmap: the static map plus obstacles the laser observes (cleared again when
//! later beams pass through them), inflated by the robot radius, with a cost gradient beyond
//! the inflation so paths keep clearance (docs/planning.md). Pure.

use crate::grid::{Cell, Grid};

/// Geometry of the costmap's cells in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Map-frame x of cell (0, 0)'s outer corner, metres.
    pub origin_x_m: f64,
    /// Map-frame y of cell (0, 0)'s outer corner, metres.
    pub origin_y_m: f64,
    /// Cell size, metres.
    pub resolution_m: f64,
}

impl Frame {
    /// The cell holding map point (x, y), if inside a `width` × `height` grid. Rows grow with y.
    pub fn cell(&self, x: f64, y: f64, width: usize, height: usize) -> Option<Cell> {
        let c = ((x - self.origin_x_m) / self.resolution_m).floor();
        let r = ((y - self.origin_y_m) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < width && (r as usize) < height)
            .then_some((c as usize, r as usize))
    }
}

/// Static and observed obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Costmap {
    frame: Frame,
    static_map: Grid,
    observed: Vec<bool>,
}

impl Costmap {
    /// A costmap over `static_map` (true = passable) placed by `frame`.
    pub fn new(static_map: Grid, frame: Frame) -> Self {
        let n = static_map.width() * static_map.height();
        Self {
            frame,
            static_map,
            observed: vec![false; n],
        }
    }

    /// The frame.
    pub fn frame(&self) -> Frame {
        self.frame
    }

    /// Observed-obstacle cells.
    pub fn n_observed(&self) -> usize {
        self.observed.iter().filter(|o| **o).count()
    }

    /// Observed-obstacle cells that are free on the static map (what the laser added).
    pub fn observed_only(&self) -> Vec<Cell> {
        let w = self.static_map.width();
        self.observed
            .iter()
            .enumerate()
            .filter(|&(i, &o)| o && self.static_map.cells()[i])
            .map(|(i, _)| (i % w, i / w))
            .collect()
    }

    /// Forgets every observed obstacle (the static map stays); returns how many cells were
    /// marked.
    pub fn forget_observed(&mut self) -> usize {
        let n = self.n_observed();
        self.observed.fill(false);
        n
    }

    /// Adds one laser beam from `origin` ending at `end` (`hit`: it ended on an obstacle):
    /// cells along the beam are cleared, the end cell is marked when it was a hit. Returns
    /// whether any cell changed.
    pub fn add_beam(&mut self, origin: (f64, f64), end: (f64, f64), hit: bool) -> bool {
        let mut changed = false;
        let (w, h) = (self.static_map.width(), self.static_map.height());
        let len = (end.0 - origin.0).hypot(end.1 - origin.1);
        let steps = (len / (self.frame.resolution_m * 0.5)).ceil() as usize;
        let end_cell = self.frame.cell(end.0, end.1, w, h);
        for k in 0..steps {
            let t = k as f64 / steps.max(1) as f64;
            let p = (
                origin.0 + (end.0 - origin.0) * t,
                origin.1 + (end.1 - origin.1) * t,
            );
            if let Some(c) = self.frame.cell(p.0, p.1, w, h) {
                if Some(c) != end_cell && self.observed[c.1 * w + c.0] {
                    self.observed[c.1 * w + c.0] = false;
                    changed = true;
                }
            }
        }
        if hit {
            if let Some(c) = end_cell {
                let cell = &mut self.observed[c.1 * w + c.0];
                changed |= !*cell;
                *cell = true;
            }
        }
        changed
    }

    /// The grid to plan on: static and observed obstacles, inflated by `radius_m`. Outside the
    /// map counts as an obstacle, as it does for the clearance costs and the Voronoi diagram (an
    /// arena's edge is its wall; beyond a site map is unknown): the cells whose centre lies
    /// within the radius of an outside cell's centre are blocked too, so no plan puts the
    /// footprint over the edge.
    pub fn planning_grid(&self, radius_m: f64) -> Grid {
        let passable = self
            .static_map
            .cells()
            .iter()
            .zip(&self.observed)
            .map(|(&free, &obs)| free && !obs)
            .collect();
        Grid::new(self.static_map.width(), self.static_map.height(), passable)
            .inflated_with_edge(radius_m / self.frame.resolution_m)
    }

    /// Extra traversal cost per cell in [0, 1]: 1 next to the inflated obstacles, falling
    /// linearly to 0 at `gradient_m` beyond them (0 for blocked cells, which are not traversed).
    pub fn clearance_costs(&self, radius_m: f64, gradient_m: f64) -> Vec<f64> {
        let grid = self.planning_grid(radius_m);
        let (w, h) = (grid.width(), grid.height());
        let reach = (gradient_m / self.frame.resolution_m).ceil() as i64;
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                if !grid.passable((x, y)) {
                    continue;
                }
                let mut nearest = f64::INFINITY;
                for dy in -reach..=reach {
                    for dx in -reach..=reach {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        let outside = nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h;
                        if outside || !grid.passable((nx as usize, ny as usize)) {
                            nearest = nearest.min(((dx * dx + dy * dy) as f64).sqrt());
                        }
                    }
                }
                let d_m = nearest * self.frame.resolution_m;
                out[y * w + x] =
                    (1.0 - (d_m - self.frame.resolution_m) / gradient_m).clamp(0.0, 1.0);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;

    fn open(w: usize, h: usize) -> Costmap {
        Costmap::new(
            Grid::new(w, h, vec![true; w * h]),
            Frame {
                origin_x_m: 0.0,
                origin_y_m: 0.0,
                resolution_m: 0.1,
            },
        )
    }

    #[test]
    fn the_planning_grid_keeps_the_footprint_off_the_edge_of_the_map() {
        // 0.3 m on 0.1 m cells: the three cells along each edge are blocked, the fourth (its
        // centre 0.35 m in) is free; no inflation leaves the edge alone.
        let map = open(50, 20);
        let g = map.planning_grid(0.3);
        for (cell, passable) in [
            ((2, 10), false),
            ((3, 10), true),
            ((47, 10), false),
            ((46, 10), true),
            ((25, 2), false),
            ((25, 3), true),
            ((25, 17), false),
            ((25, 16), true),
        ] {
            assert_eq!(g.passable(cell), passable, "{cell:?}");
        }
        assert_eq!(g.n_blocked(), 50 * 20 - 44 * 14);
        assert_eq!(map.planning_grid(0.0).n_blocked(), 0);
    }

    #[test]
    fn an_observed_obstacle_blocks_until_a_beam_passes_through_it() {
        let mut map = open(50, 20);
        // A wall of observed points across the corridor at x = 2.5 m.
        for k in 0..20 {
            let y = 0.05 + 0.1 * f64::from(k);
            map.add_beam((0.5, y), (2.55, y), true);
        }
        assert_eq!(map.n_observed(), 20);
        let g = map.planning_grid(0.0);
        assert!(
            AStar::new(&g).search(&g, (0, 10), (49, 10)).is_none(),
            "blocked"
        );
        // Later beams see through it: cleared again.
        for k in 0..20 {
            let y = 0.05 + 0.1 * f64::from(k);
            map.add_beam((0.5, y), (4.5, y), false);
        }
        assert_eq!(map.n_observed(), 0);
        let g = map.planning_grid(0.0);
        assert!(AStar::new(&g).search(&g, (0, 10), (49, 10)).is_some());
    }

    #[test]
    fn inflation_and_gradient_follow_the_radius() {
        let mut map = open(41, 41);
        map.add_beam((0.05, 1.05), (1.05, 1.05), true);
        // Radius 0.2 m = 2 cells: the disc footprint of 13 cells, and the two cells along each
        // edge (41² − 37²).
        assert_eq!(map.planning_grid(0.2).n_blocked(), 13 + 41 * 41 - 37 * 37);
        let costs = map.clearance_costs(0.2, 0.5);
        let at = |x: usize, y: usize| costs[y * 41 + x];
        assert_eq!(at(10, 10), 0.0, "blocked cells carry no traversal cost");
        assert!(
            at(13, 10) > at(15, 10) && at(15, 10) > 0.0,
            "falls with distance"
        );
        assert_eq!(at(18, 10), 0.0, "beyond the gradient");
        assert_eq!(at(0, 30), 0.0, "the edge band is blocked");
        assert_eq!(at(2, 30), 1.0, "the map's edge counts as an obstacle");
    }
}
