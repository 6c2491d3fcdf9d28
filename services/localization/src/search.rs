//! Relocalization candidates by correlative scan matching (Olson, *Real-time correlative scan
//! matching*, ICRA 2009): one scan scored at every pose of a lattice over a region of the free
//! space, the best few refined and returned best first.
//!
//! A particle filter spread uniformly over a few square metres and all headings rarely has a
//! particle within the likelihood's reach of the truth, and then settles on whatever place
//! fits a little (a look-alike aisle). The lattice visits every place, so a lost robot's
//! particles are seeded where the scan fits best, and a search's answer is checked against the
//! best the region offers before it is believed.

use strata_interfaces::msg::Pose2D;

use crate::field::LikelihoodField;
use crate::frames::wrap;
use crate::mcl::Beams;

/// Where a search looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Region {
    /// The free space within `radius_m` of `centre` (a robot carried off or slipping is most
    /// likely near its last good pose).
    Near {
        /// The disc's centre (its heading is unused).
        centre: Pose2D,
        /// The disc's radius, metres.
        radius_m: f64,
    },
    /// The map's whole free space.
    Everywhere,
}

/// How finely the lattice is laid and how much of it is kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    /// The position step, metres (raised so that at most `max_positions` positions are
    /// scored).
    pub step_xy_m: f64,
    /// Headings scored per position.
    pub headings: usize,
    /// Positions scored at most (a building-sized map gets a coarser lattice, not a stall).
    pub max_positions: usize,
    /// Beams of the coarse pass (all of them rescore its best poses).
    pub coarse_beams: usize,
    /// Best coarse poses rescored with every beam.
    pub rescored: usize,
    /// Candidates returned at most, each a distinct place (see `distinct_xy_m`).
    pub keep: usize,
    /// Two candidates nearer than this and `distinct_theta_rad` are one place.
    pub distinct_xy_m: f64,
    /// See `distinct_xy_m`, radians.
    pub distinct_theta_rad: f64,
    /// A beam's score is exp(−d²/2σ²) of its endpoint's distance to the nearest wall, with
    /// this σ, metres: about the lattice's own error, so that the truth's nearest lattice
    /// pose scores as a fit.
    pub sigma_m: f64,
}

impl Default for Lattice {
    fn default() -> Self {
        Self {
            step_xy_m: 0.1,
            headings: 72,
            max_positions: 6000,
            coarse_beams: 24,
            rescored: 300,
            keep: 12,
            distinct_xy_m: 0.4,
            distinct_theta_rad: 0.35,
            sigma_m: 0.15,
        }
    }
}

/// A pose and its scan's score there (the mean per-beam fit, 0 to 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The pose in the map.
    pub pose: Pose2D,
    /// The mean of exp(−d²/2σ²) over the beams.
    pub score: f64,
}

/// The mean per-beam fit of the scan `endpoints` (x, y in `base_link`) at `pose`.
pub fn score(field: &LikelihoodField, endpoints: &[(f64, f64)], pose: Pose2D, sigma_m: f64) -> f64 {
    if endpoints.is_empty() {
        return 0.0;
    }
    let (s, c) = pose.theta_rad.sin_cos();
    let k = -0.5 / (sigma_m * sigma_m);
    let sum: f64 = endpoints
        .iter()
        .map(|&(bx, by)| {
            let d = field.distance(pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by);
            (k * d * d).exp()
        })
        .sum();
    sum / endpoints.len() as f64
}

/// The share of `beams` that fit the map at `pose` and saw no wall on their way: the endpoint
/// lies within `fit_m` of a wall, and the ray from the laser to `tolerance_m` short of it
/// crosses only free cells. The likelihood field looks at endpoints alone, so in a room of
/// parallel aisles a scan fits almost as well one aisle over (its beams end on the next
/// shelf); there some beams would have passed through a shelf, which this counts against it.
/// A person in the way only shortens a beam, which costs nothing here but its fit.
pub fn consistent_share(
    field: &LikelihoodField,
    beams: &Beams,
    pose: Pose2D,
    fit_m: f64,
    tolerance_m: f64,
) -> f64 {
    if beams.endpoints.is_empty() {
        return 0.0;
    }
    let (s, c) = pose.theta_rad.sin_cos();
    let to_map = |(bx, by): (f64, f64)| (pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by);
    let (ox, oy) = to_map(beams.origin);
    let step = 0.5 * field.resolution_m();
    let good = beams
        .endpoints
        .iter()
        .filter(|&&e| {
            let (ex, ey) = to_map(e);
            if field.distance(ex, ey) > fit_m {
                return false;
            }
            let length = (ex - ox).hypot(ey - oy);
            let clear = length - tolerance_m;
            if clear <= 0.0 {
                return true;
            }
            let (ux, uy) = ((ex - ox) / length, (ey - oy) / length);
            let steps = (clear / step).floor() as usize;
            (1..=steps).all(|k| {
                let t = k as f64 * step;
                field.is_free(ox + ux * t, oy + uy * t)
            })
        })
        .count();
    good as f64 / beams.endpoints.len() as f64
}

/// The best distinct poses of `region` for the scan `endpoints`, best first (empty when the
/// scan has no beams or the region no free place).
pub fn candidates(
    field: &LikelihoodField,
    endpoints: &[(f64, f64)],
    region: Region,
    lattice: &Lattice,
) -> Vec<Candidate> {
    if endpoints.is_empty() || lattice.headings == 0 || lattice.keep == 0 {
        return Vec::new();
    }
    let positions = positions(field, region, lattice);
    let coarse: Vec<(f64, f64)> = spread(endpoints, lattice.coarse_beams.max(1));
    // The coarse pass steps whole cells: each heading's beam endpoints as cell offsets, each
    // lattice position as its cell, and a beam fits when its cell lies within σ of a wall (no
    // exponential: it runs millions of times). Its best are rescored with the smooth fit.
    let res = field.resolution_m();
    let headings: Vec<(f64, Vec<(i64, i64)>)> = (0..lattice.headings)
        .map(|h| {
            let theta = wrap(h as f64 * std::f64::consts::TAU / lattice.headings as f64);
            let (s, c) = theta.sin_cos();
            let offsets = coarse
                .iter()
                .map(|&(x, y)| {
                    (
                        ((c * x - s * y) / res).round() as i64,
                        ((s * x + c * y) / res).round() as i64,
                    )
                })
                .collect();
            (theta, offsets)
        })
        .collect();
    let near = lattice.sigma_m as f32;
    let mut scored: Vec<Candidate> = Vec::with_capacity(positions.len() * lattice.headings);
    for &(x, y) in &positions {
        let (pc, pr) = field.cell_of(x, y);
        for (theta, offsets) in &headings {
            let fit = offsets
                .iter()
                .filter(|&&(dc, dr)| field.cell_distance(pc + dc, pr + dr) <= near)
                .count();
            scored.push(Candidate {
                pose: Pose2D {
                    x_m: x,
                    y_m: y,
                    theta_rad: *theta,
                },
                score: fit as f64 / offsets.len() as f64,
            });
        }
    }
    let best_first = |v: &mut Vec<Candidate>| {
        v.sort_by(|a, b| b.score.total_cmp(&a.score));
    };
    let top = lattice.rescored.max(lattice.keep);
    if scored.len() > top {
        scored.select_nth_unstable_by(top, |a, b| b.score.total_cmp(&a.score));
        scored.truncate(top);
    }
    for c in &mut scored {
        c.score = score(field, endpoints, c.pose, lattice.sigma_m);
    }
    best_first(&mut scored);
    let mut kept: Vec<Candidate> = Vec::with_capacity(lattice.keep);
    for c in scored {
        if kept.len() == lattice.keep {
            break;
        }
        if kept.iter().all(|k| distinct(k.pose, c.pose, lattice)) {
            kept.push(c);
        }
    }
    let mut refined: Vec<Candidate> = kept
        .into_iter()
        .map(|c| refine(field, endpoints, c, lattice))
        .collect();
    best_first(&mut refined);
    refined
}

/// Whether `a` and `b` are different places by `lattice`'s measure.
pub fn distinct(a: Pose2D, b: Pose2D, lattice: &Lattice) -> bool {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m) > lattice.distinct_xy_m
        || wrap(a.theta_rad - b.theta_rad).abs() > lattice.distinct_theta_rad
}

/// The free lattice positions of `region`, the step raised to keep within `max_positions`.
fn positions(field: &LikelihoodField, region: Region, lattice: &Lattice) -> Vec<(f64, f64)> {
    let (x0, y0, x1, y1) = match region {
        Region::Near { centre, radius_m } => (
            centre.x_m - radius_m,
            centre.y_m - radius_m,
            centre.x_m + radius_m,
            centre.y_m + radius_m,
        ),
        Region::Everywhere => field.bounds(),
    };
    let inside = |x: f64, y: f64| match region {
        Region::Near { centre, radius_m } => (x - centre.x_m).hypot(y - centre.y_m) <= radius_m,
        Region::Everywhere => true,
    };
    // The free area of the region, estimated from the map's free share, sets the step.
    let (bx0, by0, bx1, by1) = field.bounds();
    let map_area = ((bx1 - bx0) * (by1 - by0)).max(f64::MIN_POSITIVE);
    let free_share = field.free_cells() as f64 * field.resolution_m().powi(2) / map_area;
    let area = match region {
        Region::Near { radius_m, .. } => std::f64::consts::PI * radius_m * radius_m,
        Region::Everywhere => map_area,
    } * free_share.clamp(0.0, 1.0);
    let min_step = (area / lattice.max_positions.max(1) as f64).sqrt();
    let step = lattice
        .step_xy_m
        .max(min_step)
        .max(field.resolution_m())
        .max(1e-3);
    let (nx, ny) = (
        ((x1 - x0) / step).floor().max(0.0) as usize,
        ((y1 - y0) / step).floor().max(0.0) as usize,
    );
    let mut out = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let (x, y) = (x0 + i as f64 * step, y0 + j as f64 * step);
            if inside(x, y) && field.is_free(x, y) {
                out.push((x, y));
            }
        }
    }
    out
}

/// Up to `n` of `endpoints`, evenly spread.
fn spread(endpoints: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    if endpoints.len() <= n {
        return endpoints.to_vec();
    }
    (0..n).map(|k| endpoints[k * endpoints.len() / n]).collect()
}

/// `c` climbed to the best nearby pose: coordinate steps in x, y and θ, halved from the
/// lattice's own down to 1 cm and 0.3°.
fn refine(
    field: &LikelihoodField,
    endpoints: &[(f64, f64)],
    c: Candidate,
    lattice: &Lattice,
) -> Candidate {
    let mut best = c;
    let mut dxy = 0.5 * lattice.step_xy_m;
    let mut dth = 0.5 * std::f64::consts::TAU / lattice.headings.max(1) as f64;
    while dxy >= 0.01 || dth >= 0.005 {
        let mut improved = false;
        for (ex, ey, et) in [
            (dxy, 0.0, 0.0),
            (-dxy, 0.0, 0.0),
            (0.0, dxy, 0.0),
            (0.0, -dxy, 0.0),
            (0.0, 0.0, dth),
            (0.0, 0.0, -dth),
        ] {
            let pose = Pose2D {
                x_m: best.pose.x_m + ex,
                y_m: best.pose.y_m + ey,
                theta_rad: wrap(best.pose.theta_rad + et),
            };
            if !field.is_free(pose.x_m, pose.y_m) {
                continue;
            }
            let s = score(field, endpoints, pose, lattice.sigma_m);
            if s > best.score {
                best = Candidate { pose, score: s };
                improved = true;
            }
        }
        if !improved {
            dxy *= 0.5;
            dth *= 0.5;
        }
    }
    best
}
