//! The local obstacle-avoidance methods the navigator can run instead of the dynamic window,
//! each turning the laser points and a target into the heading to drive: VFH+ (docs/local-avoidance.md), the
//! potential field (docs/local-avoidance.md) and Bug2 on the sensor (docs/local-avoidance.md). The navigator turns the heading into a
//! velocity command and keeps it within braking distance of what the laser sees. Pure.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, TAU};

use strata_interfaces::msg::Pose2D;

use crate::geom::{dist, wrap};
use crate::potential::{self, FieldGains};
use crate::vfh::{self, CellValue, VfhParams};

/// Which local method follows the path (`avoidance = "dwa" | "vfh" | "potential" | "bug2"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Avoidance {
    /// The dynamic window approach (the objective of Fox et al., normalised as in Siegwart & Nourbakhsh).
    #[default]
    Dwa,
    /// VFH+ on a certainty grid built from the laser points.
    Vfh,
    /// The potential field towards the look-ahead point.
    Potential,
    /// Bug2: straight for the target, round obstacles with them on the right.
    Bug2,
}

impl Avoidance {
    /// Every method and its configuration name.
    pub const ALL: [(Avoidance, &'static str); 4] = [
        (Avoidance::Dwa, "dwa"),
        (Avoidance::Vfh, "vfh"),
        (Avoidance::Potential, "potential"),
        (Avoidance::Bug2, "bug2"),
    ];

    /// The method named `name` in a configuration.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(a, _)| *a)
    }

    /// Its configuration name.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(a, _)| *a == self)
            .map_or("?", |(_, n)| n)
    }
}

/// VFH+ steering with its hysteresis state (the previous binary histogram and choice).
#[derive(Debug, Clone, PartialEq)]
pub struct VfhSteering {
    params: VfhParams,
    cell_m: f64,
    half_window: i64,
    previous: Vec<bool>,
    previous_sector: Option<usize>,
}

impl VfhSteering {
    /// Certainty values above this count as fully certain.
    const MAX_CERTAINTY: f64 = 3.0;

    /// VFH+ for a robot of `radius_m` keeping `safety_m` (r_rs = their sum), on an active
    /// window of 21 × 21 cells of 0.1 m (case V1's window, docs/local-avoidance.md).
    pub fn new(radius_m: f64, safety_m: f64) -> Self {
        let (cells, cell_m) = (21usize, 0.1);
        let d_max = 2f64.sqrt() * (cells - 1) as f64 / 2.0 * cell_m;
        let b = 1.0;
        Self {
            params: VfhParams {
                a: 1.0 + b * d_max * d_max,
                b,
                r_rs_m: radius_m + safety_m,
                n_sectors: 72,
                // A cell hit three times or more blocks its sectors anywhere in the window
                // (1.0–1.4 m out), one hit twice out to about 1.2 m; a cell hit once never blocks
                // on its own (the braking check still sees every point). Between the
                // thresholds a sector keeps its previous state.
                tau_low: 3.0,
                tau_high: 6.0,
                s_max: 16,
                mu: (5.0, 2.0, 2.0),
            },
            cell_m,
            half_window: (cells / 2) as i64,
            previous: vec![false; 72],
            previous_sector: None,
        }
    }

    /// The certainty grid of the active window around `pose`: laser hits per cell, capped.
    pub fn cells(&self, pose: Pose2D, points: &[(f64, f64)]) -> Vec<CellValue> {
        let n = (2 * self.half_window + 1) as usize;
        let mut hits = vec![0u32; n * n];
        for &(x, y) in points {
            let i = ((x - pose.x_m) / self.cell_m).round() as i64 + self.half_window;
            let j = ((y - pose.y_m) / self.cell_m).round() as i64 + self.half_window;
            if (0..n as i64).contains(&i) && (0..n as i64).contains(&j) {
                hits[j as usize * n + i as usize] += 1;
            }
        }
        hits.iter()
            .enumerate()
            .filter(|(_, &h)| h > 0)
            .map(|(k, &h)| CellValue {
                dx_m: ((k % n) as i64 - self.half_window) as f64 * self.cell_m,
                dy_m: ((k / n) as i64 - self.half_window) as f64 * self.cell_m,
                certainty: f64::from(h).min(Self::MAX_CERTAINTY),
            })
            .collect()
    }

    /// The map-frame heading VFH+ chooses towards `target_rad`, or `None` when every sector is
    /// blocked.
    pub fn heading(&mut self, pose: Pose2D, points: &[(f64, f64)], target_rad: f64) -> Option<f64> {
        let p = self.params;
        let n = p.n_sectors;
        let sector = |a: f64| ((a.rem_euclid(TAU) / TAU * n as f64).round() as usize) % n;
        let h = vfh::primary_histogram(&self.cells(pose, points), &p);
        let blocked = vfh::binary_histogram(&h, &self.previous, &p);
        let heading = sector(pose.theta_rad);
        let chosen = vfh::steer(
            &blocked,
            sector(target_rad),
            heading,
            self.previous_sector.unwrap_or(heading),
            &p,
        );
        self.previous = blocked;
        self.previous_sector = chosen;
        chosen.map(|k| wrap(k as f64 * TAU / n as f64))
    }

    /// Forgets the hysteresis (a new path or task).
    pub fn reset(&mut self) {
        self.previous.fill(false);
        self.previous_sector = None;
    }
}

/// The gains the navigator's potential field uses for a robot of `radius_m` keeping `safety_m`:
/// an attraction of twice the distance to the look-ahead point (about 1 at the usual
/// look-ahead), obstacles felt within 0.35 m of the footprint's safety ring.
pub fn field_gains(radius_m: f64, safety_m: f64) -> FieldGains {
    FieldGains {
        k_att: 2.0,
        k_rep: 0.25,
        rho0_m: radius_m + safety_m + 0.35,
    }
}

/// The heading the potential field's force points along at `pose` towards `carrot`, or `None`
/// at a local minimum (the force nearly vanishes: the field's known trap).
///
/// The textbook potential field's repulsion takes the closest obstacle point; between two walls that point jumps from
/// one to the other every cycle and the robot weaves (the field's other known trouble). Here
/// every 10° sector around the robot repels from its own closest point and the forces add, so
/// walls on both sides cancel.
pub fn potential_heading(
    pose: Pose2D,
    carrot: (f64, f64),
    points: &[(f64, f64)],
    gains: FieldGains,
) -> Option<f64> {
    let q = (pose.x_m, pose.y_m);
    let ((mut fx, mut fy), _) = potential::field(q, carrot, &[], gains);
    let mut closest: [Option<((f64, f64), f64)>; 36] = [None; 36];
    for &o in points {
        let d = dist(o, q);
        if d >= gains.rho0_m {
            continue;
        }
        let a = (o.1 - q.1).atan2(o.0 - q.0).rem_euclid(TAU);
        let k = ((a / TAU * 36.0) as usize).min(35);
        if closest[k].is_none_or(|(_, best)| d < best) {
            closest[k] = Some((o, d));
        }
    }
    for (o, _) in closest.into_iter().flatten() {
        // The repulsion alone: the field at its own goal has no attraction.
        let ((rx, ry), _) = potential::field(q, q, &[o], gains);
        fx += rx;
        fy += ry;
    }
    (fx.hypot(fy) > 0.05).then(|| fy.atan2(fx))
}

/// How far left of the M-line the closest obstacle point must lie for Bug2 to keep the
/// boundary on its left, metres: an obstacle square across the line keeps the classic turn.
const BUG2_SIDE_DEAD_BAND_M: f64 = 0.05;

/// Points within this of the boundary point followed last cycle belong to the same boundary,
/// metres: laser points along one outline are centimetres apart, and the followed point moves
/// by the distance driven in a cycle.
const BUG2_SAME_BOUNDARY_M: f64 = 0.25;

/// Bug2 leaves the boundary it follows for another only when that one is this much closer
/// (its distance below this fraction of the followed one's).
const BUG2_SWITCH_RATIO: f64 = 0.7;

/// The point of `points` closest to `here`.
fn closest_to(
    here: (f64, f64),
    points: impl IntoIterator<Item = (f64, f64)>,
) -> Option<(f64, f64)> {
    points
        .into_iter()
        .min_by(|a, b| dist(*a, here).total_cmp(&dist(*b, here)))
}

/// Bug2 while following an obstacle's boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Following {
    /// Where the obstacle was hit.
    hit: (f64, f64),
    /// The M-line: from the hit point to the target.
    target: (f64, f64),
    /// Distance from the hit point to the target.
    hit_distance_m: f64,
    /// Distance driven since the hit, metres.
    travelled_m: f64,
    last: (f64, f64),
    /// Which side the boundary is kept on: +1 on the right (turning left at the hit, the
    /// classic direction), −1 on the left.
    side: f64,
    /// The boundary point followed last cycle: the walk stays on that boundary (see
    /// [`BUG2_SAME_BOUNDARY_M`]) rather than jumping to whichever obstacle is closest.
    boundary: (f64, f64),
}

/// What Bug2 decided this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bug2Step {
    /// Map-frame heading to drive.
    pub heading_rad: f64,
    /// Whether it is following an obstacle's boundary (the navigator slows down).
    pub following: bool,
    /// The hit point was met again (or the boundary is too long): the target is not reachable
    /// this way.
    pub trapped: bool,
}

/// Bug2 on the laser (Lumelsky & Stepanov; docs/local-avoidance.md): head for the target along the
/// M-line; at an obstacle in the way, follow its boundary at a fixed standoff, keeping it on the
/// right (turning left, clockwise round it) unless it lies clearly on the M-line's left, then on
/// the left (the short way round, the way a planned route bends); leave at the first M-line
/// point closer to the target than the hit point from which the way to the target is clear.
#[derive(Debug, Clone, PartialEq)]
pub struct Bug2Sensor {
    /// Standoff kept from the boundary (centre to obstacle), metres.
    pub standoff_m: f64,
    /// The way is blocked where an obstacle point comes within this of it (centre to
    /// obstacle: the footprint and its margin), metres.
    pub clear_m: f64,
    /// Longest boundary walk before giving up, metres.
    pub max_boundary_m: f64,
    following: Option<Following>,
}

impl Bug2Sensor {
    /// Bug2 keeping `standoff_m` from boundaries, hitting an obstacle that comes within
    /// `clear_m` of the way ahead.
    pub fn new(standoff_m: f64, clear_m: f64) -> Self {
        Self {
            standoff_m,
            clear_m,
            max_boundary_m: 20.0,
            following: None,
        }
    }

    /// Whether it is following a boundary.
    pub fn following(&self) -> bool {
        self.following.is_some()
    }

    /// Back to heading for the target (a new path or task).
    pub fn reset(&mut self) {
        self.following = None;
    }

    /// Whether the straight way from `here` towards `target` is clear of `points` for `ahead_m`
    /// with `clear_m` on either side.
    fn way_clear(
        here: (f64, f64),
        target: (f64, f64),
        points: &[(f64, f64)],
        clear_m: f64,
        ahead_m: f64,
    ) -> bool {
        let d = dist(here, target).max(1e-9);
        let u = ((target.0 - here.0) / d, (target.1 - here.1) / d);
        let reach = ahead_m.min(d);
        points.iter().all(|&q| {
            let (rx, ry) = (q.0 - here.0, q.1 - here.1);
            let along = rx * u.0 + ry * u.1;
            let across = (rx * u.1 - ry * u.0).abs();
            along < 0.0 || along > reach || across >= clear_m
        })
    }

    /// One cycle at `pose`, heading for `target`, among `points`. At a hit point the M-line is
    /// drawn from there to `far_target` (a point beyond the obstacle, e.g. further along the
    /// path), which the boundary walk then works towards.
    pub fn step(
        &mut self,
        pose: Pose2D,
        target: (f64, f64),
        far_target: (f64, f64),
        points: &[(f64, f64)],
    ) -> Bug2Step {
        let here = (pose.x_m, pose.y_m);
        let to_target = (target.1 - here.1).atan2(target.0 - here.0);
        let probe = self.standoff_m + 0.2;
        let straight = Bug2Step {
            heading_rad: to_target,
            following: false,
            trapped: false,
        };
        let Some(mut f) = self.following else {
            // Heading for the target: an obstacle in the way within the probe is a hit point.
            if Self::way_clear(here, target, points, self.clear_m, probe) {
                return straight;
            }
            let closest = closest_to(here, points.iter().copied());
            let mut f = Following {
                hit: here,
                target: far_target,
                hit_distance_m: dist(here, far_target),
                travelled_m: 0.0,
                last: here,
                side: Self::side_at_hit(here, far_target, closest),
                boundary: closest.unwrap_or(here),
            };
            let out = self.follow(pose, &mut f, points);
            self.following = Some(f);
            return out;
        };
        f.travelled_m += dist(f.last, here);
        f.last = here;
        // Leave at an M-line point closer to the target than the hit, with the way clear.
        let m = dist(f.hit, f.target).max(1e-9);
        let off_line = ((here.0 - f.hit.0) * (f.target.1 - f.hit.1)
            - (here.1 - f.hit.1) * (f.target.0 - f.hit.0))
            .abs()
            / m;
        let closer = dist(here, f.target) < f.hit_distance_m - 0.2;
        if off_line < 0.15 && closer && Self::way_clear(here, f.target, points, self.clear_m, probe)
        {
            self.following = None;
            return straight;
        }
        let mut out = self.follow(pose, &mut f, points);
        self.following = Some(f);
        out.trapped = (f.travelled_m > 2.0 && dist(here, f.hit) < 0.25)
            || f.travelled_m > self.max_boundary_m;
        out
    }

    /// The side to keep the boundary on from a hit at `here` on the way to `target`: where the
    /// `closest` obstacle point lies clearly left of the M-line, on the left (round it the way the
    /// M-line already bends: a route drawn round an obstacle cuts its corner on the obstacle's
    /// side); otherwise on the right, the classic Bug2 turn.
    fn side_at_hit(here: (f64, f64), target: (f64, f64), closest: Option<(f64, f64)>) -> f64 {
        let Some(closest) = closest else {
            return 1.0;
        };
        let d = dist(here, target).max(1e-9);
        // Signed distance of the closest point from the M-line, positive on its left.
        let lateral = ((target.0 - here.0) * (closest.1 - here.1)
            - (target.1 - here.1) * (closest.0 - here.0))
            / d;
        if lateral > BUG2_SIDE_DEAD_BAND_M {
            -1.0
        } else {
            1.0
        }
    }

    /// Boundary following: tangent to the closest point of the boundary being followed, with it
    /// on the chosen side, steered to keep the standoff. Between two obstacles (a gap), the
    /// closest point alternates between them; with a fixed side that would turn the robot round
    /// at each switch, so the walk keeps to the boundary it follows unless another comes much
    /// closer (an obstacle ahead).
    fn follow(&self, pose: Pose2D, f: &mut Following, points: &[(f64, f64)]) -> Bug2Step {
        let here = (pose.x_m, pose.y_m);
        let followed = closest_to(
            here,
            points
                .iter()
                .copied()
                .filter(|&p| dist(p, f.boundary) <= BUG2_SAME_BOUNDARY_M),
        );
        let any = closest_to(here, points.iter().copied());
        let chosen = match (followed, any) {
            (Some(b), Some(a)) if dist(a, here) >= BUG2_SWITCH_RATIO * dist(b, here) => Some(b),
            (_, a) => a,
        };
        let Some(closest) = chosen else {
            return Bug2Step {
                heading_rad: (f.target.1 - here.1).atan2(f.target.0 - here.0),
                following: true,
                trapped: false,
            };
        };
        f.boundary = closest;
        let d = dist(closest, here);
        let normal = (closest.1 - here.1).atan2(closest.0 - here.0);
        // Too far: turn towards the boundary; too close: away from it.
        let correction = (1.5 * (d - self.standoff_m)).clamp(-FRAC_PI_3, FRAC_PI_3);
        Bug2Step {
            heading_rad: wrap(normal + f.side * (FRAC_PI_2 - correction)),
            following: true,
            trapped: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, th: f64) -> Pose2D {
        Pose2D {
            x_m: x,
            y_m: y,
            theta_rad: th,
        }
    }

    /// Points every 2 cm along the square [x0, x1] × [y0, y1]'s sides.
    fn square(x0: f64, x1: f64, y0: f64, y1: f64) -> Vec<(f64, f64)> {
        let mut pts = Vec::new();
        let n = ((x1 - x0) / 0.02) as usize;
        for k in 0..=n {
            let x = x0 + (x1 - x0) * k as f64 / n as f64;
            pts.push((x, y0));
            pts.push((x, y1));
        }
        let n = ((y1 - y0) / 0.02) as usize;
        for k in 0..=n {
            let y = y0 + (y1 - y0) * k as f64 / n as f64;
            pts.push((x0, y));
            pts.push((x1, y));
        }
        pts
    }

    #[test]
    fn names_parse_and_unknown_ones_do_not() {
        for (a, n) in Avoidance::ALL {
            assert_eq!(Avoidance::parse(n), Some(a));
        }
        assert_eq!(Avoidance::parse("vfh+"), None);
    }

    #[test]
    fn vfh_goes_straight_when_clear_and_round_a_wall_ahead() {
        let mut v = VfhSteering::new(0.25, 0.12);
        let h = v.heading(pose(0.0, 0.0, 0.0), &[], 0.3).unwrap();
        assert!((h - 0.3).abs() < 0.05, "{h}");
        // A wall 1 m ahead from y = −1 to 1: the heading turns past its ends.
        let wall: Vec<(f64, f64)> = (0..=100)
            .map(|k| (1.0, -1.0 + 0.02 * f64::from(k)))
            .collect();
        let mut v = VfhSteering::new(0.25, 0.12);
        let h = v.heading(pose(0.0, 0.0, 0.0), &wall, 0.0).unwrap();
        assert!(h.abs() > 0.8, "{h}");
        // Its cells are the hits binned at 0.1 m, capped at 3.
        let cells = v.cells(pose(0.0, 0.0, 0.0), &wall);
        assert_eq!(cells.len(), 21);
        assert!(cells
            .iter()
            .all(|c| c.certainty <= 3.0 && (c.dx_m - 1.0).abs() < 1e-9));
    }

    #[test]
    fn vfh_threads_a_door_and_is_blocked_when_walled_in() {
        // Door posts 0.5 m either side, 1 m ahead.
        let mut posts = Vec::new();
        for k in 0..=50 {
            posts.push((1.0, 0.5 + 0.02 * f64::from(k)));
            posts.push((1.0, -0.5 - 0.02 * f64::from(k)));
        }
        let mut v = VfhSteering::new(0.25, 0.12);
        let h = v.heading(pose(0.0, 0.0, 0.0), &posts, 0.0).unwrap();
        assert!(h.abs() < 0.1, "{h}");
        let mut v = VfhSteering::new(0.25, 0.12);
        assert_eq!(
            v.heading(pose(0.0, 0.0, 0.0), &square(-0.6, 0.6, -0.6, 0.6), 0.0),
            None
        );
    }

    #[test]
    fn the_potential_field_pushes_off_a_close_obstacle_and_stops_in_its_minimum() {
        let g = field_gains(0.25, 0.12);
        let free = potential_heading(pose(0.0, 0.0, 0.0), (1.0, 0.0), &[], g).unwrap();
        assert!(free.abs() < 1e-9);
        // An obstacle just left of the way bends the heading right.
        let h = potential_heading(pose(0.0, 0.0, 0.0), (1.0, 0.0), &[(0.4, 0.3)], g).unwrap();
        assert!(h < -0.1, "{h}");
        // Straight behind an obstacle, attraction and repulsion cancel somewhere on the line.
        let minimum = (0..400).map(|k| -0.5 + f64::from(k) * 0.0025).find(|&x| {
            potential_heading(pose(x, 0.0, 0.0), (2.0, 0.0), &[(0.6, 0.0)], g).is_none()
        });
        assert!(minimum.is_some());
    }

    /// Drives a point along Bug2's headings at 5 cm a step.
    fn drive_bug(
        bug: &mut Bug2Sensor,
        from: (f64, f64),
        target: (f64, f64),
        pts: &[(f64, f64)],
    ) -> (Vec<(f64, f64)>, bool) {
        let mut here = from;
        let mut trace = vec![here];
        for _ in 0..2000 {
            if dist(here, target) < 0.1 {
                return (trace, true);
            }
            let s = bug.step(pose(here.0, here.1, 0.0), target, target, pts);
            if s.trapped {
                return (trace, false);
            }
            here = (
                here.0 + 0.05 * s.heading_rad.cos(),
                here.1 + 0.05 * s.heading_rad.sin(),
            );
            trace.push(here);
        }
        (trace, false)
    }

    #[test]
    fn bug2_goes_round_a_box_on_the_left_and_back_to_the_m_line() {
        // Case B1 (docs/local-avoidance.md) at a smaller scale: S = (0, 0), G = (5, 0), box [2, 3] × [−0.5, 0.5].
        let pts = square(2.0, 3.0, -0.5, 0.5);
        let mut bug = Bug2Sensor::new(0.4, 0.3);
        let (trace, arrived) = drive_bug(&mut bug, (0.0, 0.0), (5.0, 0.0), &pts);
        assert!(arrived, "{trace:?}");
        // Turning left at the hit point: the obstacle stays on the right, so round the top.
        assert!(trace.iter().any(|p| p.1 > 0.8), "round the top");
        assert!(trace.iter().all(|p| p.1 > -0.3), "never below");
        // The standoff is kept (a little less at the corners).
        let closest = trace
            .iter()
            .map(|&p| {
                pts.iter()
                    .map(|&q| dist(p, q))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest > 0.3, "{closest}");
        // Path length near Bug2's: 2 − 0.4 + (1 + 0.8) + 1 + 1 + 2 − 0.4 ≈ 7; at most 8.
        let length: f64 = trace.windows(2).map(|w| dist(w[0], w[1])).sum();
        assert!((5.5..8.5).contains(&length), "{length}");
        assert!(!bug.following());
    }

    #[test]
    fn bug2_keeps_an_obstacle_left_of_the_m_line_on_its_left_the_short_way_round() {
        // The box reaches 0.1 m across the M-line from its left: the way is blocked (the
        // clearance is 0.3 m), and the short way round is below it, not over its 1.5 m top.
        let pts = square(2.0, 3.0, 0.1, 1.5);
        let mut bug = Bug2Sensor::new(0.4, 0.3);
        let (trace, arrived) = drive_bug(&mut bug, (0.0, 0.0), (5.0, 0.0), &pts);
        assert!(arrived, "{trace:?}");
        assert!(trace.iter().any(|p| p.1 < -0.2), "below the box");
        assert!(trace.iter().all(|p| p.1 < 0.3), "never over the top");
        let length: f64 = trace.windows(2).map(|w| dist(w[0], w[1])).sum();
        assert!(length < 6.0, "{length}");
        assert!(!bug.following());
    }

    #[test]
    fn bug2_in_a_gap_keeps_to_the_boundary_it_follows_when_the_other_side_is_a_little_closer() {
        // Following the lower wall (on the right) east through a gap whose upper wall is 3 cm
        // closer: the closest point alone would make the upper wall the boundary and, kept on
        // the right, turn the robot round to the west.
        let lower: Vec<(f64, f64)> = (0..=40)
            .map(|k| (1.5 + 0.05 * f64::from(k), -0.5))
            .collect();
        let upper: Vec<(f64, f64)> = (0..=40)
            .map(|k| (1.5 + 0.05 * f64::from(k), 0.47))
            .collect();
        let pts: Vec<(f64, f64)> = lower.iter().chain(&upper).copied().collect();
        let mut bug = Bug2Sensor::new(0.4, 0.3);
        bug.following = Some(Following {
            // An M-line 1 m off, so the walk does not end here.
            hit: (1.0, 1.0),
            target: (5.0, 1.0),
            hit_distance_m: 4.0,
            travelled_m: 1.5,
            last: (2.5, 0.0),
            side: 1.0,
            boundary: (2.5, -0.5),
        });
        let step = bug.step(pose(2.5, 0.0, 0.0), (5.0, 1.0), (5.0, 1.0), &pts);
        assert!(step.following);
        assert!(step.heading_rad.abs() < FRAC_PI_3, "{}", step.heading_rad);
        // An obstacle much closer than the followed wall (one ahead) does take over.
        let mut pts = pts;
        pts.push((2.7, 0.0));
        let step = bug.step(pose(2.5, 0.0, 0.0), (5.0, 1.0), (5.0, 1.0), &pts);
        assert!(step.heading_rad > FRAC_PI_3, "{}", step.heading_rad);
    }

    #[test]
    fn bug2_meets_its_hit_point_again_round_an_enclosed_target() {
        // The target is inside a closed box: the boundary walk comes back to the hit point.
        let pts = square(2.0, 3.0, -0.5, 0.5);
        let mut bug = Bug2Sensor::new(0.4, 0.3);
        let (_, arrived) = drive_bug(&mut bug, (0.0, 0.0), (2.5, 0.0), &pts);
        assert!(!arrived);
    }
}
