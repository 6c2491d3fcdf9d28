//! One interface over the grid searches: jump point search where every step costs its length
//! (a uniform grid), the cost-aware A* where cells carry costs (a costmap's clearance costs).
//! Both give optimal paths under the same rules (8-connected, no corner cutting), so a caller
//! asks for a path and the request's costs pick the method. Pure.

use crate::astar::{AStar, GridPath, SearchError};
use crate::grid::{Cell, Grid};
use crate::jps::Jps;
use crate::landmarks::Landmarks;

/// How a request is searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Jump point search ([`crate::jps`]): uniform cost.
    JumpPoint,
    /// A* ([`crate::astar`]): per-cell costs.
    AStar,
}

impl Method {
    /// The method for a request with these per-cell costs: `None`, or all zero, is uniform.
    pub fn for_costs(costs: Option<&[f64]>) -> Self {
        match costs {
            Some(c) if c.iter().any(|&k| k != 0.0) => Method::AStar,
            _ => Method::JumpPoint,
        }
    }
}

/// Reusable buffers for both searches over grids of one size.
#[derive(Debug, Clone)]
pub struct GridSearch {
    astar: AStar,
    jps: Jps,
}

impl GridSearch {
    /// Buffers for grids of `grid`'s size.
    pub fn new(grid: &Grid) -> Self {
        Self {
            astar: AStar::new(grid),
            jps: Jps::new(grid),
        }
    }

    /// Orders the jump point search by `landmarks`' differential heuristic, or not with
    /// `None` ([`Jps::set_landmarks`]); returns those used before.
    pub fn set_landmarks(&mut self, landmarks: Option<Landmarks>) -> Option<Landmarks> {
        self.jps.set_landmarks(landmarks)
    }

    /// The cheapest path from `start` to `goal` under `costs` (see
    /// [`AStar::search_with_costs`]), searched by `method` (from [`Method::for_costs`]), with
    /// at most `max_expansions` expansions (cells for A*, jump points for jump point search).
    /// A caller that knows its costs are uniform passes `None` and saves the check.
    pub fn search_bounded(
        &mut self,
        grid: &Grid,
        costs: Option<&[f64]>,
        method: Method,
        start: Cell,
        goal: Cell,
        max_expansions: usize,
    ) -> Result<GridPath, SearchError> {
        match method {
            Method::JumpPoint => self.jps.search_bounded(grid, start, goal, max_expansions),
            Method::AStar => self
                .astar
                .search_bounded(grid, costs, start, goal, max_expansions),
        }
    }

    /// The shortest path on a uniform grid (jump point search), or `None`.
    pub fn shortest(&mut self, grid: &Grid, start: Cell, goal: Cell) -> Option<GridPath> {
        self.jps.search(grid, start, goal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::f64::consts::SQRT_2;

    /// The conformance suite: every method through [`GridSearch`] on uniform costs gives the
    /// same answers under the same rules (what each method does beyond that, its own tests
    /// check beside it).
    const METHODS: [Method; 2] = [Method::JumpPoint, Method::AStar];

    fn search(s: &mut GridSearch, g: &Grid, m: Method, start: Cell, goal: Cell) -> Option<f64> {
        s.search_bounded(g, None, m, start, goal, usize::MAX)
            .ok()
            .map(|p| p.length)
    }

    #[test]
    fn every_method_finds_case_m1s_lengths() {
        // algorithms.md's case M1: 14.242641 on the grid, 14.828427 once inflated by one cell.
        let g = crate::m1();
        let inflated = g.inflated(1.0);
        for m in METHODS {
            let l = search(&mut GridSearch::new(&g), &g, m, (0, 7), (9, 0)).unwrap();
            assert!((l - 14.242641).abs() < 1e-6, "{m:?}: {l}");
            let l = search(
                &mut GridSearch::new(&inflated),
                &inflated,
                m,
                (0, 7),
                (9, 0),
            )
            .unwrap();
            assert!((l - 14.828427).abs() < 1e-6, "{m:?} inflated: {l}");
        }
    }

    #[test]
    fn every_method_refuses_walls_blocked_starts_and_cut_corners() {
        let wall = Grid::from_rows(&["..#..", "..#..", "..#.."]);
        let corner = Grid::from_rows(&[".#", "#."]);
        for m in METHODS {
            let mut s = GridSearch::new(&wall);
            assert_eq!(
                search(&mut s, &wall, m, (0, 0), (4, 0)),
                None,
                "{m:?}: a wall"
            );
            assert_eq!(
                search(&mut s, &wall, m, (2, 0), (4, 0)),
                None,
                "{m:?}: start blocked"
            );
            // The buffers serve again after a failed query.
            assert_eq!(
                search(&mut s, &wall, m, (0, 0), (1, 2)),
                Some(1.0 + SQRT_2),
                "{m:?}"
            );
            let mut s = GridSearch::new(&corner);
            assert_eq!(
                search(&mut s, &corner, m, (0, 0), (1, 1)),
                None,
                "{m:?}: a corner cut"
            );
        }
    }

    #[test]
    fn every_method_answers_a_start_at_the_goal_with_that_cell() {
        let g = Grid::from_rows(&["..."]);
        for m in METHODS {
            let p = GridSearch::new(&g)
                .search_bounded(&g, None, m, (1, 0), (1, 0), usize::MAX)
                .unwrap();
            assert_eq!((p.cells, p.length), (vec![(1, 0)], 0.0), "{m:?}");
        }
    }

    #[test]
    fn every_method_stops_at_its_budget() {
        let g = crate::m1();
        for m in METHODS {
            let mut s = GridSearch::new(&g);
            assert_eq!(
                s.search_bounded(&g, None, m, (0, 7), (9, 0), 1),
                Err(SearchError::BudgetExhausted),
                "{m:?}"
            );
            assert!(
                s.search_bounded(&g, None, m, (0, 7), (9, 0), 10_000)
                    .is_ok(),
                "{m:?}"
            );
        }
    }

    #[test]
    fn costs_pick_the_method() {
        assert_eq!(Method::for_costs(None), Method::JumpPoint);
        assert_eq!(Method::for_costs(Some(&[0.0, 0.0])), Method::JumpPoint);
        assert_eq!(Method::for_costs(Some(&[0.0, 0.5])), Method::AStar);
    }

    #[test]
    fn both_methods_answer_through_one_interface() {
        let g = crate::m1();
        let mut s = GridSearch::new(&g);
        let zero = vec![0.0; g.cells().len()];
        let costly: Vec<f64> = (0..g.cells().len())
            .map(|i| if i % 10 < 5 { 2.0 } else { 0.0 })
            .collect();
        let j = s
            .search_bounded(
                &g,
                Some(&zero),
                Method::for_costs(Some(&zero)),
                (0, 7),
                (9, 0),
                usize::MAX,
            )
            .unwrap();
        let a = s
            .search_bounded(&g, Some(&zero), Method::AStar, (0, 7), (9, 0), usize::MAX)
            .unwrap();
        assert!((j.length - a.length).abs() < 1e-9);
        assert!(
            j.expanded < a.expanded,
            "{} against {}",
            j.expanded,
            a.expanded
        );
        let c = s
            .search_bounded(
                &g,
                Some(&costly),
                Method::for_costs(Some(&costly)),
                (0, 7),
                (9, 0),
                usize::MAX,
            )
            .unwrap();
        assert!(c.length >= a.length - 1e-9);
        assert_eq!(s.shortest(&g, (0, 7), (9, 0)).unwrap().length, j.length);
    }
}
