//! Seeded crowd worlds for `strata bench crowd`: halls and corridors of a few sizes, a route
//! across them, and walkers on lanes across and along the route, pacing (turning back at each
//! end), some pausing. Pure: a seed and an index in, a world file's text and the route out; the
//! same seed gives the same worlds.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// How fast the walkers are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Mix {
    /// 0.2–0.4 m/s.
    Easy,
    /// 0.4–0.6 m/s.
    Fast,
}

impl Mix {
    /// The walkers' speed range, m/s.
    pub fn speeds(self) -> (f64, f64) {
        match self {
            Mix::Easy => (0.2, 0.4),
            Mix::Fast => (0.4, 0.6),
        }
    }
}

/// The shape of a world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A hall, perhaps with pillars.
    Hall,
    /// A corridor the route runs along.
    Corridor,
}

/// How a walker moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Lane {
    /// Across the route, from wall to wall and back.
    Across,
    /// Along the route (towards the robot or away from it), end to end and back.
    Along,
    /// A short stretch paced to and fro near the route: it turns back at close range.
    TurnBack,
}

/// One walker.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Walker {
    /// Its lane.
    pub lane: Lane,
    /// Ends of the lane `[x, y]`.
    pub from: [f64; 2],
    /// The other end.
    pub to: [f64; 2],
    /// Walking speed, m/s.
    pub speed_mps: f64,
    /// Pause at each end, seconds.
    pub dwell_s: f64,
    /// Where along its walk it is at time 0, seconds.
    pub phase_s: f64,
    /// Body radius, metres.
    pub radius_m: f64,
}

/// A static pillar.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pillar {
    /// Centre `[x, y]`.
    pub centre: [f64; 2],
    /// Radius, metres.
    pub radius_m: f64,
}

/// One generated world and the robot's route through it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CrowdWorld {
    /// Index in the set.
    pub index: usize,
    /// Its shape.
    pub shape: Shape,
    /// Its walkers' speed mix.
    pub mix: Mix,
    /// Width (x) and height (y), metres.
    pub size_m: [f64; 2],
    /// Pillars.
    pub pillars: Vec<Pillar>,
    /// Walkers.
    pub walkers: Vec<Walker>,
    /// Where the robot starts, facing +x.
    pub start: [f64; 2],
    /// The goal.
    pub goal: [f64; 2],
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

/// A walker keeps this far (between rims) from the robot's start and goal, metres: it never
/// walks through where the robot stands still at either end.
const END_BERTH_M: f64 = 0.5;

/// World `index` of the set `seed` with walkers of `mix`.
pub fn generate(seed: u64, index: usize, mix: Mix) -> CrowdWorld {
    // One stream per world, so a world does not change when the set grows.
    let mut rng = StdRng::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let shape = if rng.random_bool(0.6) {
        Shape::Hall
    } else {
        Shape::Corridor
    };
    let (w, h) = match shape {
        Shape::Hall => (
            [8.0, 10.0, 12.0][rng.random_range(0..3)],
            [5.0, 6.0, 8.0][rng.random_range(0..3)],
        ),
        Shape::Corridor => (
            [10.0, 12.0, 14.0][rng.random_range(0..3)],
            [2.4, 2.8, 3.2][rng.random_range(0..3)],
        ),
    };
    let (start, goal) = match shape {
        Shape::Hall => (
            [1.0, h / 2.0 + rng.random_range(-0.25..=0.25) * h],
            [w - 1.0, h / 2.0 + rng.random_range(-0.25..=0.25) * h],
        ),
        Shape::Corridor => ([1.0, h / 2.0], [w - 1.0, h / 2.0]),
    };
    let mut pillars = Vec::new();
    if shape == Shape::Hall {
        for _ in 0..rng.random_range(0..=2) {
            let p = Pillar {
                centre: [
                    rng.random_range(3.0..w - 3.0),
                    rng.random_range(1.2..h - 1.2),
                ],
                radius_m: rng.random_range(0.2..=0.35),
            };
            if dist(p.centre, start) > 1.5 && dist(p.centre, goal) > 1.5 {
                pillars.push(p);
            }
        }
    }
    // A corridor holds fewer people, and at most one walking its length (two pacing it end to
    // end at different offsets would leave the robot no way past for good).
    let n = match shape {
        Shape::Hall => rng.random_range(1..=6),
        Shape::Corridor => rng.random_range(1..=3),
    };
    let mut along = 0;
    let (v_lo, v_hi) = mix.speeds();
    let mut walkers = Vec::new();
    let mut tries = 0;
    while walkers.len() < n && tries < 200 {
        tries += 1;
        let radius_m = rng.random_range(0.2..=0.25);
        let wall = radius_m + 0.2;
        let lane = match rng.random_range(0..20) {
            0..=9 => Lane::Across,
            10..=15 => Lane::Along,
            _ => Lane::TurnBack,
        };
        let (from, to) = lane_ends(&mut rng, lane, [w, h], wall, (start, goal));
        if dist(from, to) < 1.0 || (lane == Lane::Along && shape == Shape::Corridor && along > 0) {
            continue;
        }
        let clear_of_ends = [start, goal]
            .iter()
            .all(|&e| segment_distance(e, from, to) >= 0.25 + radius_m + END_BERTH_M);
        let clear_of_pillars = pillars
            .iter()
            .all(|p| segment_distance(p.centre, from, to) >= p.radius_m + radius_m + 0.1);
        if !(clear_of_ends && clear_of_pillars) {
            continue;
        }
        if lane == Lane::Along {
            along += 1;
        }
        let speed_mps = rng.random_range(v_lo..=v_hi);
        let dwell_s = if rng.random_bool(0.4) {
            rng.random_range(0.5..3.0)
        } else {
            0.0
        };
        let cycle_s = 2.0 * (dist(from, to) / speed_mps + dwell_s);
        walkers.push(Walker {
            lane,
            from,
            to,
            speed_mps,
            dwell_s,
            phase_s: rng.random_range(0.0..cycle_s),
            radius_m,
        });
    }
    CrowdWorld {
        index,
        shape,
        mix,
        size_m: [w, h],
        pillars,
        walkers,
        start,
        goal,
    }
}

/// A walker's two ends on `lane` in a `w × h` world, keeping `wall` from the long walls (a
/// turn-back lane paced near the straight route from `start` to `goal`).
fn lane_ends(
    rng: &mut StdRng,
    lane: Lane,
    [w, h]: [f64; 2],
    wall: f64,
    (start, goal): ([f64; 2], [f64; 2]),
) -> ([f64; 2], [f64; 2]) {
    match lane {
        Lane::Across => {
            let x = rng.random_range(2.2..w - 2.2);
            let skew = rng.random_range(-1.0..=1.0);
            ([x - skew / 2.0, wall], [x + skew / 2.0, h - wall])
        }
        Lane::Along => {
            let y = rng.random_range(wall..h - wall);
            ([2.0, y], [w - 2.0, y])
        }
        Lane::TurnBack => {
            // A couple of metres paced across or along, near the straight route.
            let f = rng.random_range(0.3..0.7);
            let c = [
                start[0] + f * (goal[0] - start[0]),
                start[1] + f * (goal[1] - start[1]),
            ];
            let a: f64 = rng.random_range(0.0..std::f64::consts::PI);
            let half = rng.random_range(1.0..2.0);
            let clamp = |p: [f64; 2]| [p[0].clamp(2.0, w - 2.0), p[1].clamp(wall, h - wall)];
            (
                clamp([c[0] - half * a.cos(), c[1] - half * a.sin()]),
                clamp([c[0] + half * a.cos(), c[1] + half * a.sin()]),
            )
        }
    }
}

impl CrowdWorld {
    /// The world file's text; without walkers when `walkers` is false (the baseline).
    pub fn world_toml(&self, walkers: bool) -> String {
        use std::fmt::Write as _;
        let mut s = format!(
            "# A generated crowd world: {:?} {}, set index {}, {:?} walkers (strata bench crowd).\n\
             [arena]\nwidth_m = {}\nheight_m = {}\n",
            self.shape, self.index, self.index, self.mix, self.size_m[0], self.size_m[1]
        );
        for p in &self.pillars {
            let _ = write!(
                s,
                "\n[[circle]]\nx_m = {:.3}\ny_m = {:.3}\nradius_m = {:.3}\n",
                p.centre[0], p.centre[1], p.radius_m
            );
        }
        if walkers {
            for m in &self.walkers {
                let _ = write!(
                    s,
                    "\n# {:?}\n[[mover]]\nradius_m = {:.3}\nwaypoints = [[{:.3}, {:.3}], [{:.3}, {:.3}]]\n\
                     speed_mps = {:.3}\ndwell_s = {:.3}\nphase_s = {:.3}\n",
                    m.lane,
                    m.radius_m,
                    m.from[0],
                    m.from[1],
                    m.to[0],
                    m.to[1],
                    m.speed_mps,
                    m.dwell_s,
                    m.phase_s
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_worlds_and_another_seed_others() {
        let a: Vec<_> = (0..20).map(|k| generate(7, k, Mix::Fast)).collect();
        let b: Vec<_> = (0..20).map(|k| generate(7, k, Mix::Fast)).collect();
        assert_eq!(a, b);
        let c: Vec<_> = (0..20).map(|k| generate(8, k, Mix::Fast)).collect();
        assert_ne!(a, c);
    }

    #[test]
    fn generated_worlds_load_and_keep_walkers_off_the_route_ends() {
        let dir = std::env::temp_dir().join(format!("strata-crowd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut lanes = std::collections::BTreeSet::new();
        let mut shapes = std::collections::BTreeSet::new();
        for k in 0..200 {
            let mix = if k % 2 == 0 { Mix::Easy } else { Mix::Fast };
            let c = generate(1, k, mix);
            assert!((1..=6).contains(&c.walkers.len()), "{c:?}");
            if c.shape == Shape::Corridor {
                assert!(c.walkers.len() <= 3);
                assert!(c.walkers.iter().filter(|w| w.lane == Lane::Along).count() <= 1);
            }
            shapes.insert(format!("{:?}", c.shape));
            let path = dir.join(format!("w{k}.toml"));
            std::fs::write(&path, c.world_toml(true)).unwrap();
            let world = strata_core::world::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(world.movers.len(), c.walkers.len());
            let (lo, hi) = mix.speeds();
            for (t, m) in (0..600).flat_map(|i| {
                world
                    .movers_at(i as f64 * 0.5)
                    .into_iter()
                    .map(move |m| (i, m))
            }) {
                let p = [m.centre.x_m, m.centre.y_m];
                for end in [c.start, c.goal] {
                    assert!(
                        dist(p, end) >= 0.25 + m.radius_m + END_BERTH_M - 1e-9,
                        "world {k} t {t}: {c:?}"
                    );
                }
                let v = m.velocity.0.hypot(m.velocity.1);
                assert!(v == 0.0 || (lo - 1e-9..=hi + 1e-9).contains(&v));
                assert!(p[0] > m.radius_m && p[0] < c.size_m[0] - m.radius_m);
                assert!(p[1] > m.radius_m && p[1] < c.size_m[1] - m.radius_m);
            }
            for w in &c.walkers {
                lanes.insert(format!("{:?}", w.lane));
            }
            let empty = dir.join(format!("e{k}.toml"));
            std::fs::write(&empty, c.world_toml(false)).unwrap();
            assert!(strata_core::world::load(&empty).unwrap().movers.is_empty());
        }
        assert_eq!(lanes.len(), 3, "every kind of lane: {lanes:?}");
        assert_eq!(shapes.len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
