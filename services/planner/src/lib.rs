//! `strata-planner`: the episodic planner tier. The algorithms, their sources and worked cases
//! are in `docs/planning.md`.
//!
//! - [`costmap`]: static map + observed obstacles (marked and cleared by laser beams), inflation,
//!   clearance costs;
//! - [`episodic`]: the episodic planner, `EpisodicPlanner`: costmap, planners, smoothing, failures;
//! - [`grid`]: occupancy grids and inflation by the robot radius;
//! - [`astar`]: A* on the grid, 8-connected, octile heuristic, no corner cutting, with
//!   per-cell costs;
//! - [`jps`]: jump point search under the same rules, for uniform grids;
//! - [`landmarks`]: differential heuristics, exact distances from a few landmarks per map;
//! - [`search`]: one interface over both, the request's costs picking the method;
//! - [`nf1`]: the NF1 wavefront;
//! - [`smooth`]: line-of-sight path smoothing, so the followed path is not a staircase;
//! - [`thetastar`]: Theta*, any-angle A* on the grid (with the same clearance costs);
//! - [`visgraph`]: the visibility graph over polygons;
//! - [`voronoi`]: the generalised Voronoi diagram on the grid, the roadmap of maximal clearance;
//! - [`movingai`]: Moving AI `.map` and `.scen` files.
//!
//! - [`service`]: the planner process — plan requests in, paths out, on a costmap fed by the laser.
//!
//! Everything but [`service::run`] is pure: grids and queries in, paths out.

#![warn(missing_docs)]

pub mod astar;
pub mod costmap;
pub mod episodic;
pub mod grid;
pub mod jps;
pub mod landmarks;
pub mod movingai;
pub mod nf1;
pub mod search;
#[cfg(feature = "service")]
pub mod service;
pub mod smooth;
pub mod thetastar;
pub mod visgraph;
pub mod voronoi;

/// Map M1 of docs/planning.md (8 rows × 10 columns, row 0 on top; S = (0, 7), G = (9, 0)).
#[cfg(test)]
pub(crate) fn m1() -> grid::Grid {
    grid::Grid::from_rows(&[
        "..........",
        "..........",
        "...####...",
        "......#...",
        "......#...",
        "..#...#...",
        "..#.......",
        "..........",
    ])
}
