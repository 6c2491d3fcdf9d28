//! The filter on small synthetic maps, with scans ray-cast on the same grid.

use rand::SeedableRng;
use strata_core::grid::OccupancyGrid;
use strata_interfaces::msg::{Point2D, Pose2D};

use crate::field::LikelihoodField;
use crate::frames::wrap;
use crate::mcl::{Beams, Mcl, MclConfig, ScanView};
use crate::motion::{OdometryDelta, OdometryNoise};

pub(crate) const RES: f64 = 0.05;

/// A `w × h` metre room with walls one cell thick and the given blocked boxes
/// `(x0, y0, x1, y1)`.
pub(crate) fn room(w: f64, h: f64, boxes: &[(f64, f64, f64, f64)]) -> OccupancyGrid {
    let (cw, ch) = ((w / RES).round() as usize, (h / RES).round() as usize);
    let mut blocked = vec![false; cw * ch];
    for r in 0..ch {
        for c in 0..cw {
            let (x, y) = ((c as f64 + 0.5) * RES, (r as f64 + 0.5) * RES);
            let wall = c == 0 || r == 0 || c == cw - 1 || r == ch - 1;
            let boxed = boxes
                .iter()
                .any(|&(x0, y0, x1, y1)| x >= x0 && x <= x1 && y >= y0 && y <= y1);
            blocked[r * cw + c] = wall || boxed;
        }
    }
    OccupancyGrid {
        origin: Point2D { x_m: 0.0, y_m: 0.0 },
        width: cw,
        height: ch,
        resolution_m: RES,
        blocked,
    }
}

/// 180 beams over 360° from `pose`, cast on `grid` in 1 cm steps, up to 8 m.
pub(crate) fn cast(grid: &OccupancyGrid, pose: Pose2D) -> Vec<f32> {
    (0..180)
        .map(|i| {
            let a =
                pose.theta_rad - std::f64::consts::PI + i as f64 * (std::f64::consts::TAU / 180.0);
            let mut r = 0.0;
            while r < 8.0 {
                r += 0.01;
                if grid.blocked_at(pose.x_m + r * a.cos(), pose.y_m + r * a.sin()) {
                    return r as f32;
                }
            }
            8.0
        })
        .collect()
}

pub(crate) fn view(ranges: &[f32]) -> ScanView<'_> {
    ScanView {
        ranges_m: ranges,
        angle_min_rad: -std::f64::consts::PI,
        angle_increment_rad: std::f64::consts::TAU / 180.0,
        range_min_m: 0.05,
        range_max_m: 8.0,
        mount: Pose2D::default(),
    }
}

pub(crate) fn pose(x: f64, y: f64, t: f64) -> Pose2D {
    Pose2D {
        x_m: x,
        y_m: y,
        theta_rad: t,
    }
}

pub(crate) fn error(a: Pose2D, b: Pose2D) -> (f64, f64) {
    (
        (a.x_m - b.x_m).hypot(a.y_m - b.y_m),
        wrap(a.theta_rad - b.theta_rad).abs(),
    )
}

const QUIET: OdometryNoise = OdometryNoise {
    alpha1: 0.0,
    alpha2: 0.0,
    alpha3: 0.0,
    alpha4: 0.0,
};

#[test]
fn one_particle_with_noise_free_odometry_stays_one_particle_on_the_odometry() {
    // docs/localization.md, case L1: the set is one point at (1, 1, 0); odometry (0, 0, 0) →
    // (0.5, 0.5, π/2) moves it to (1.5, 1.5, π/2) exactly; a fixed count of one keeps it one.
    let grid = room(4.0, 3.0, &[]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut mcl = Mcl::new(MclConfig {
        fixed_particles: Some(1),
        min_particles: 1,
        max_particles: 1,
        alpha1: 0.0,
        alpha2: 0.0,
        alpha3: 0.0,
        alpha4: 0.0,
        ..MclConfig::default()
    })
    .unwrap();
    mcl.init_particles(&[pose(1.0, 1.0, 0.0)]);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let d = OdometryDelta::between(
        pose(0.0, 0.0, 0.0),
        pose(0.5, 0.5, std::f64::consts::FRAC_PI_2),
    );
    mcl.predict(&d, &mut rng);
    let ranges = cast(&grid, pose(1.5, 1.5, std::f64::consts::FRAC_PI_2));
    let beams = Beams::select(&view(&ranges), 60);
    let report = mcl.update(&field, &beams, &mut rng);
    assert_eq!(report.particles, 1);
    mcl.resample(&field, &mut rng);
    let e = mcl.estimate().unwrap();
    assert_eq!(e.particles, 1);
    let (dp, dt) = error(e.pose, pose(1.5, 1.5, std::f64::consts::FRAC_PI_2));
    assert!(dp < 1e-12 && dt < 1e-12, "{e:?}");
    assert!(e.covariance.iter().all(|c| c.abs() < 1e-20));
}

#[test]
fn beams_are_spread_evenly_and_bad_readings_counted() {
    let mut r = vec![1.0_f32; 10];
    r[0] = f32::NAN;
    r[3] = f32::INFINITY;
    r[9] = 8.0;
    let beams = Beams::select(&view(&r), 4);
    // Beams 0, 3, 6, 9: one NaN, one infinite, one at the maximum (a no-return), one used.
    assert_eq!(
        (beams.non_finite, beams.no_return, beams.endpoints.len()),
        (2, 1, 1)
    );
    let all = Beams::select(&view(&r), 60);
    assert_eq!(all.endpoints.len(), 7);
}

#[test]
fn a_wrong_pose_is_less_likely_than_the_right_one() {
    let grid = room(6.0, 4.0, &[(2.0, 2.5, 2.6, 4.0)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut mcl = Mcl::new(MclConfig::default()).unwrap();
    let truth = pose(4.0, 1.5, 0.3);
    let ranges = cast(&grid, truth);
    let beams = Beams::select(&view(&ranges), 60);
    let right = mcl.log_likelihood(&field, &beams, truth);
    for wrong in [
        pose(4.2, 1.5, 0.3),
        pose(4.0, 1.5, 0.4),
        pose(1.0, 1.0, 0.3),
    ] {
        assert!(mcl.log_likelihood(&field, &beams, wrong) < right - 1.0);
    }
}

/// Drives the filter along `truth` (straight segments), its odometry from `odom_error` (a scale
/// on translation and rotation), updating on every step; returns the last estimate's errors.
fn track(
    mcl: &mut Mcl,
    grid: &OccupancyGrid,
    field: &LikelihoodField,
    truth: &[Pose2D],
    odom_scale: f64,
    rng: &mut rand::rngs::StdRng,
) -> Vec<(f64, f64)> {
    let mut errors = Vec::new();
    let mut odom = truth[0];
    for w in truth.windows(2) {
        let d = OdometryDelta::between(w[0], w[1]);
        let scaled = OdometryDelta {
            rot1: d.rot1 * odom_scale,
            trans: d.trans * odom_scale,
            rot2: d.rot2 * odom_scale,
        };
        let next = QUIET.sample(odom, &scaled, rng);
        mcl.predict(&OdometryDelta::between(odom, next), rng);
        odom = next;
        let ranges = cast(grid, w[1]);
        let beams = Beams::select(&view(&ranges), 60);
        mcl.update(field, &beams, rng);
        let e = mcl.estimate().unwrap();
        errors.push(error(e.pose, w[1]));
    }
    errors
}

pub(crate) fn straight(from: Pose2D, to: (f64, f64), steps: usize) -> Vec<Pose2D> {
    let heading = (to.1 - from.y_m).atan2(to.0 - from.x_m);
    (0..=steps)
        .map(|i| {
            let s = i as f64 / steps as f64;
            pose(
                from.x_m + s * (to.0 - from.x_m),
                from.y_m + s * (to.1 - from.y_m),
                heading,
            )
        })
        .collect()
}

#[test]
fn it_converges_from_a_rough_initial_pose_and_tracks_biased_odometry() {
    let grid = room(8.0, 5.0, &[(3.0, 3.5, 3.6, 5.0), (6.0, 0.0, 6.4, 1.2)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut mcl = Mcl::new(MclConfig {
        update_min_d: 0.0,
        update_min_a: 0.0,
        ..MclConfig::default()
    })
    .unwrap();
    let truth = straight(pose(1.0, 2.0, 0.0), (7.0, 2.5), 60);
    // Initial guess 0.3 m and 0.15 rad off, with a spread that covers it.
    mcl.init_pose(pose(1.25, 1.8, 0.15), 0.3, 0.2, &mut rng);
    // Odometry reads 3 % long.
    let errors = track(&mut mcl, &grid, &field, &truth, 1.03, &mut rng);
    let tail = &errors[20..];
    let rmse = (tail.iter().map(|e| e.0 * e.0).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rmse < 0.05, "position RMSE {rmse}: {errors:?}");
    assert!(tail.iter().all(|e| e.1 < 3f64.to_radians()), "{errors:?}");
    // Converged, KLD-sampling lets the count fall towards its minimum.
    let e = mcl.estimate().unwrap();
    assert!(e.particles < 1500, "{e:?}");
}

#[test]
fn a_symmetric_corridor_keeps_two_modes_until_a_feature_breaks_the_symmetry() {
    // docs/localization.md, case L5: a 12 × 2 m corridor, the same turned by 180° about (6, 1)
    // (an alcove at each end, on opposite walls), with a pillar only at the east end, beyond
    // the laser's reach of the start. A robot at (3, 1) facing east and one at (9, 1) facing
    // west see the same scans.
    let symmetric = [(0.0, 1.6, 1.0, 2.0), (11.0, 0.0, 12.0, 0.4)];
    let mut with_pillar = symmetric.to_vec();
    with_pillar.push((10.5, 0.0, 10.8, 0.4));
    let grid = room(12.0, 2.0, &with_pillar);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut mcl = Mcl::new(MclConfig {
        update_min_d: 0.0,
        update_min_a: 0.0,
        min_particles: 1000,
        max_particles: 4000,
        // The test's ranges are exact to the centimetre: a likelihood as sharp as the
        // simulator's laser (σ = 0.01 m) warrants.
        sigma_hit: 0.05,
        recovery_alpha_fast: 0.0,
        recovery_alpha_slow: 0.0,
        alpha1: 0.05,
        alpha2: 0.05,
        alpha3: 0.05,
        alpha4: 0.05,
        ..MclConfig::default()
    })
    .unwrap();
    // Half the particles at each mirror pose.
    let mut poses = Vec::new();
    for i in 0..2000 {
        let j = (i % 20) as f64 * 0.01 - 0.1;
        poses.push(if i % 2 == 0 {
            pose(3.0 + j, 1.0 - j, j)
        } else {
            pose(9.0 - j, 1.0 + j, std::f64::consts::PI + j)
        });
    }
    mcl.init_particles(&poses);
    let cast_short = |p: Pose2D| -> Vec<f32> {
        // A laser of 2.5 m range: the pillar is out of sight from either start.
        cast(&grid, p).into_iter().map(|r| r.min(2.5)).collect()
    };
    fn short_view(r: &[f32]) -> ScanView<'_> {
        ScanView {
            range_max_m: 2.5,
            ..view(r)
        }
    }
    let mut truth = pose(3.0, 1.0, 0.0);
    // The true mode faces east, the turned one west.
    let share = |mcl: &Mcl| -> (f64, f64) {
        let (mut east, mut west) = (0.0, 0.0);
        for p in mcl.particles() {
            if p.pose.theta_rad.cos() > 0.0 {
                east += p.weight;
            } else {
                west += p.weight;
            }
        }
        (east, west)
    };
    // 2 m east: still symmetric; both modes keep weight.
    for _ in 0..10 {
        let next = pose(truth.x_m + 0.2, 1.0, 0.0);
        mcl.predict(&OdometryDelta::between(truth, next), &mut rng);
        truth = next;
        let r = cast_short(truth);
        mcl.update(&field, &Beams::select(&short_view(&r), 60), &mut rng);
    }
    let (a, b) = share(&mcl);
    assert!(a > 0.2 && b > 0.2, "two modes while symmetric: {a} / {b}");
    assert!(mcl.estimate().unwrap().clusters >= 2);
    // Then on to x = 9.4, the pillar at x = 10.5 in view of the true mode from x = 8 on (the
    // turned mode, at x = 2.6 facing west, sees plain corridor where the pillar's image would be).
    for _ in 0..22 {
        let next = pose(truth.x_m + 0.2, 1.0, 0.0);
        mcl.predict(&OdometryDelta::between(truth, next), &mut rng);
        truth = next;
        let r = cast_short(truth);
        mcl.update(&field, &Beams::select(&short_view(&r), 60), &mut rng);
    }
    let (a, b) = share(&mcl);
    assert!(a > 0.95, "the feature decides it: {a} / {b}");
    // Along a corridor the scans fix y and the heading well and x only near its features.
    let (dp, dt) = error(mcl.estimate().unwrap().pose, truth);
    assert!(dp < 0.25 && dt < 0.05, "{dp} m, {dt} rad");
}

#[test]
fn global_localization_finds_the_robot_in_an_asymmetric_room() {
    let grid = room(6.0, 4.0, &[(2.0, 2.5, 2.6, 4.0), (4.5, 0.0, 6.0, 0.8)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let mut mcl = Mcl::new(MclConfig {
        update_min_d: 0.0,
        update_min_a: 0.0,
        max_particles: 5000,
        ..MclConfig::default()
    })
    .unwrap();
    mcl.init_global(&field, &mut rng);
    let truth = straight(pose(1.0, 1.0, 0.0), (4.0, 1.6), 30);
    let errors = track(&mut mcl, &grid, &field, &truth, 1.0, &mut rng);
    let last = errors.last().unwrap();
    assert!(last.0 < 0.2 && last.1 < 0.1, "{errors:?}");
}

#[test]
fn a_kidnapped_robot_brings_random_particles_in() {
    let grid = room(6.0, 4.0, &[(2.0, 2.5, 2.6, 4.0), (4.5, 0.0, 6.0, 0.8)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    let mut mcl = Mcl::new(MclConfig {
        update_min_d: 0.0,
        update_min_a: 0.0,
        ..MclConfig::default()
    })
    .unwrap();
    let here = pose(1.0, 1.0, 0.0);
    mcl.init_pose(here, 0.05, 0.05, &mut rng);
    let r = cast(&grid, here);
    for _ in 0..20 {
        mcl.update(&field, &Beams::select(&view(&r), 60), &mut rng);
    }
    // Carried to the other side of the room, turned: the scans no longer fit.
    let there = pose(4.0, 2.0, 2.0);
    let r = cast(&grid, there);
    let mut injected = 0;
    for _ in 0..40 {
        injected += mcl
            .update(&field, &Beams::select(&view(&r), 60), &mut rng)
            .injected;
    }
    assert!(injected > 0);
    let (dp, _) = error(mcl.estimate().unwrap().pose, there);
    assert!(dp < 0.3, "relocalized: {dp}");
}

#[test]
fn bad_parameters_are_named() {
    let bad = |c: MclConfig| Mcl::new(c).unwrap_err();
    assert!(bad(MclConfig {
        min_particles: 0,
        ..MclConfig::default()
    })
    .contains("min_particles"));
    assert!(bad(MclConfig {
        sigma_hit: f64::NAN,
        ..MclConfig::default()
    })
    .contains("sigma_hit"));
    assert!(bad(MclConfig {
        alpha3: -1.0,
        ..MclConfig::default()
    })
    .contains("alpha3"));
}

/// The odometry of a robot standing at its origin, sample `k` (every 100 ms).
pub(crate) fn standing(k: u64) -> crate::localizer::OdomSample {
    crate::localizer::OdomSample {
        stamp_ns: k * 100_000_000,
        seq: k,
        pose: Pose2D::default(),
        distance_m: 0.0,
    }
}

/// One standing step `k` of `l`: its odometry, then a scan of `ranges`.
pub(crate) fn step(l: &mut crate::localizer::Localizer, k: u64, ranges: &[f32]) {
    l.odometry(standing(k));
    l.scan(k * 100_000_000, &view(ranges));
}

/// A localizer (seed `seed`) given `here` on `grid` and fed standing scans from there until it
/// is localized; returns it and the next step.
fn localized_standing(
    grid: &OccupancyGrid,
    here: Pose2D,
    seed: u64,
) -> (crate::localizer::Localizer, u64) {
    localized_standing_with(grid, here, seed, MclConfig::default())
}

/// [`localized_standing`] with the filter's settings `config`.
fn localized_standing_with(
    grid: &OccupancyGrid,
    here: Pose2D,
    seed: u64,
    config: MclConfig,
) -> (crate::localizer::Localizer, u64) {
    use crate::localizer::{Localizer, State, StatusRules};
    let field = LikelihoodField::new(grid, 2.0).unwrap();
    let mut l = Localizer::new(config, field, StatusRules::default(), seed).unwrap();
    l.set_pose(here, 0.05, 0.05).unwrap();
    let r = cast(grid, here);
    let mut k = 0;
    while l.status(k * 100_000_000).state != State::Localized {
        step(&mut l, k, &r);
        k += 1;
        assert!(k < 50, "localized at the start");
    }
    (l, k)
}

/// A localized robot standing still is carried 2.5 m off and turned (a kidnapping): the next
/// scan no longer fits, so it is noticed at once; lost, the localizer spreads its particles
/// round the last good pose and finds the robot again while it stands.
#[test]
fn a_kidnapped_robot_is_noticed_at_once_and_found_again_standing() {
    use crate::localizer::State;
    let grid = room(6.0, 4.0, &[(2.0, 2.5, 2.6, 4.0), (4.5, 0.0, 6.0, 0.8)]);
    let (mut l, mut k) = localized_standing(&grid, pose(1.0, 1.0, 0.0), 4);
    let there = pose(3.5, 1.5, 1.2);
    let r = cast(&grid, there);
    let kidnapped = k;
    let mut noticed = None;
    let mut found = None;
    while found.is_none() && k < kidnapped + 100 {
        step(&mut l, k, &r);
        let s = l.status(k * 100_000_000);
        if noticed.is_none() && s.state != State::Localized {
            noticed = Some(k - kidnapped);
        }
        let e = l.estimate().map(|e| error(e.pose, there));
        if s.state == State::Localized && e.is_some_and(|(d, a)| d < 0.2 && a < 0.1) {
            found = Some(k - kidnapped);
        }
        k += 1;
    }
    assert_eq!(noticed, Some(0), "noticed at the first scan after");
    assert!(
        found.is_some_and(|k| k <= 100),
        "found again within 10 s: {:?}",
        l.estimate()
    );
}

/// Lost (here: scans with no usable beam), the localizer spreads its particles over the free
/// space within 4 m of the last good pose, and after 5 s still lost over the whole map.
#[test]
fn a_lost_localizer_searches_round_the_last_good_pose_then_everywhere() {
    use crate::localizer::{Localizer, State};
    let grid = room(8.0, 6.0, &[(2.0, 2.5, 2.6, 6.0)]);
    let here = pose(1.0, 1.0, 0.0);
    let (mut l, mut k) = localized_standing(&grid, here, 9);
    let blind = vec![f32::NAN; 180];
    let farthest = |l: &Localizer| {
        l.particles()
            .iter()
            .map(|p| (p.pose.x_m - here.x_m).hypot(p.pose.y_m - here.y_m))
            .fold(0.0, f64::max)
    };
    let lost_at = k;
    while l.status(k * 100_000_000).state != State::Lost {
        step(&mut l, k, &blind);
        k += 1;
        assert!(k < lost_at + 10, "lost after three blind scans");
    }
    let s = l.status(k * 100_000_000);
    assert_eq!(s.relocalizations, 1);
    let near = farthest(&l);
    assert!(
        near > 3.0 && near <= 4.0 + 1e-9,
        "round the last good pose: {near}"
    );
    // 5 s on, still blind: over the whole room (its far corner is 8.6 m away).
    for _ in 0..50 {
        step(&mut l, k, &blind);
        k += 1;
    }
    assert_eq!(l.status(k * 100_000_000).relocalizations, 2);
    assert!(farthest(&l) > 5.0, "everywhere: {}", farthest(&l));
}

/// The default world (a store room with two shelves: three parallel aisles) and two people
/// near the robot (arcs of short returns): kidnapped 1–3 m from anywhere to anywhere,
/// standing, the robot is found again within 3 s of scans at 10 Hz every time, and the
/// localizer never calls itself localized anywhere else (the aisle one over, turned round,
/// fits most beams: the search's answer is checked against the best places of the region).
#[test]
fn kidnappings_in_the_store_room_are_found_again_and_never_confused_with_the_next_aisle() {
    use crate::localizer::State;
    use rand::Rng;
    let grid = store_room();
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    // The robot manifest's settings (deploy/robot.toml).
    let config = MclConfig {
        sigma_hit: 0.05,
        alpha1: 0.05,
        alpha2: 0.05,
        alpha3: 0.05,
        alpha4: 0.05,
        update_min_d: 0.1,
        update_min_a: 0.1,
        ..MclConfig::default()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let (w, h) = (grid.width as f64 * RES, grid.height as f64 * RES);
    let o = grid.origin;
    let free = |rng: &mut rand::rngs::StdRng| loop {
        let p = pose(
            o.x_m + rng.random_range(0.0..w),
            o.y_m + rng.random_range(0.0..h),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        );
        if field.distance(p.x_m, p.y_m) >= 0.6 {
            return p;
        }
    };
    for trial in 0..24 {
        let here = free(&mut rng);
        let there = loop {
            let p = free(&mut rng);
            if (1.0..3.0).contains(&(p.x_m - here.x_m).hypot(p.y_m - here.y_m)) {
                break p;
            }
        };
        let (mut l, mut k) = localized_standing_with(&grid, here, trial, config);
        let mut r = cast(&grid, there);
        for _ in 0..2 {
            let at = rng.random_range(0..r.len());
            let range = rng.random_range(0.6..2.5f32);
            for i in 0..8 {
                let j = (at + i) % r.len();
                r[j] = r[j].min(range);
            }
        }
        let kidnapped = k;
        let mut found = None;
        while found.is_none() && k < kidnapped + 30 {
            step(&mut l, k, &r);
            if l.status(k * 100_000_000).state == State::Localized {
                let (d, a) = error(l.estimate().unwrap().pose, there);
                assert!(
                    d < 0.3 && a < 0.2,
                    "trial {trial}: localized {:?} off the truth {there:?} (from {here:?})",
                    l.estimate().unwrap().pose
                );
                found = Some(k - kidnapped);
            }
            k += 1;
        }
        assert!(
            found.is_some(),
            "trial {trial}: not found within 3 s ({here:?} to {there:?}): {:?}",
            l.status(k * 100_000_000)
        );
    }
}

/// Correlative scan matching over the whole room finds the pose a scan was taken at, first,
/// and refines it to the centimetre; a lattice capped to a few positions still answers.
#[test]
fn the_lattice_search_finds_the_scans_pose_first() {
    use crate::search::{candidates, Lattice, Region};
    let grid = room(6.0, 4.0, &[(2.0, 2.5, 2.6, 4.0), (4.5, 0.0, 6.0, 0.8)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let truth = pose(3.43, 1.27, 2.2);
    let beams = Beams::select(&view(&cast(&grid, truth)), 60);
    let found = candidates(
        &field,
        &beams.endpoints,
        Region::Everywhere,
        &Lattice::default(),
    );
    assert!(!found.is_empty() && found.len() <= Lattice::default().keep);
    let (d, a) = error(found[0].pose, truth);
    assert!(d < 0.03 && a < 0.02, "{:?}", found[0]);
    assert!(found.windows(2).all(|w| w[0].score >= w[1].score));
    let near = Region::Near {
        centre: pose(2.5, 1.5, 0.0),
        radius_m: 1.5,
    };
    let found = candidates(&field, &beams.endpoints, near, &Lattice::default());
    assert!(error(found[0].pose, truth).0 < 0.03);
    // Ten positions over the room: a coarse lattice, but an answer, and no stall.
    let coarse = Lattice {
        max_positions: 10,
        ..Lattice::default()
    };
    assert!(!candidates(&field, &beams.endpoints, Region::Everywhere, &coarse).is_empty());
    assert!(candidates(&field, &[], Region::Everywhere, &Lattice::default()).is_empty());
}

/// The store room's top aisle and its middle one (between the shelves): a scan taken in the
/// top aisle facing up fits the middle one, also facing up, by most of its endpoints (its
/// beams end on a shelf there too), but there some of them pass through a shelf; the
/// consistent share tells the two apart.
#[test]
fn beams_that_would_pass_through_a_shelf_count_against_a_pose() {
    use crate::search::consistent_share;
    let grid = store_room();
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let top = pose(4.08, 7.0, 1.59);
    let middle = pose(4.08, 3.62, 1.59);
    let beams = Beams::select(&view(&cast(&grid, top)), 180);
    let fit = |p: Pose2D| {
        let (s, c) = p.theta_rad.sin_cos();
        let n = beams
            .endpoints
            .iter()
            .filter(|&&(x, y)| field.distance(p.x_m + c * x - s * y, p.y_m + s * x + c * y) <= 0.1)
            .count();
        n as f64 / beams.endpoints.len() as f64
    };
    let at_truth = consistent_share(&field, &beams, top, 0.1, 0.2);
    let at_look_alike = consistent_share(&field, &beams, middle, 0.1, 0.2);
    assert!(
        fit(middle) > 0.85,
        "the look-alike fits by its endpoints: {}",
        fit(middle)
    );
    assert!(at_truth > 0.95, "{at_truth}");
    assert!(at_look_alike < 0.7, "{at_look_alike} against {at_truth}");
}

/// The default world's store room (deploy/worlds/default.toml), rasterised as the localizer
/// does.
pub(crate) fn store_room() -> OccupancyGrid {
    let world = strata_core::world::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/worlds/default.toml"
    )))
    .unwrap();
    world.rasterize(RES).unwrap().expect("a bounded world")
}

/// A bare 14 × 3.2 m corridor looks the same turned half round about its centre. A robot that
/// went blind long enough for the search to spread over the whole corridor (a walker standing
/// on the laser, in the crowd bench's corridors) is found again where it stood, not at the
/// mirror image of that place: of places the scan cannot tell apart, the one nearest the last
/// good pose wins.
#[test]
fn a_search_in_a_symmetric_corridor_finds_the_robot_where_it_was_not_at_its_mirror_image() {
    use crate::localizer::{State, TIE_NEARER_M};
    let grid = room(14.0, 3.2, &[]);
    let here = pose(3.0, 1.3, 0.2);
    let mirror = pose(11.0, 1.9, 0.2 + std::f64::consts::PI);
    let r = cast(&grid, here);
    assert_eq!(r, cast(&grid, mirror), "the corridor is symmetric");
    let blind = vec![f32::NAN; 180];
    for seed in 1..=6 {
        let (mut l, mut k) = localized_standing(&grid, here, seed);
        // Whatever the search weighs, the published pose stays the last good one carried on
        // by the odometry (here: standing) until a place is confirmed; the filter's own
        // estimate wanders over the corridor meanwhile.
        let mut wandered = 0.0_f64;
        let mut published_held = |l: &crate::localizer::Localizer, k: u64| {
            let published = l.pose_at(k * 100_000_000).unwrap();
            let (d, a) = error(published, here);
            assert!(
                d + a <= TIE_NEARER_M + 1e-9,
                "seed {seed}, step {k}: published {published:?}"
            );
            let (d, _) = error(l.estimate().unwrap().pose, here);
            wandered = wandered.max(d);
        };
        // Blind for 8 s: lost, round the last good pose for 5 s, then everywhere.
        let blind_from = k;
        while k < blind_from + 80 {
            step(&mut l, k, &blind);
            published_held(&l, k);
            k += 1;
        }
        assert_eq!(l.status(k * 100_000_000).relocalizations, 2, "seed {seed}");
        let seeing_from = k;
        while l.status(k * 100_000_000).state != State::Localized {
            step(&mut l, k, &r);
            published_held(&l, k);
            k += 1;
            assert!(k < seeing_from + 100, "seed {seed}: found within 10 s");
        }
        assert!(
            wandered > 2.0,
            "seed {seed}: the search's estimate went {wandered} m off"
        );
        let (d, a) = error(l.estimate().unwrap().pose, here);
        assert!(
            d < 0.2 && a < 0.1,
            "seed {seed}: found at {:?}",
            l.estimate().unwrap().pose
        );
    }
}

/// A person walking into the standing robot covers its laser: every beam ends at the minimum
/// range. Such scans carry no evidence, so the localizer holds on the odometry — degraded,
/// then lost after 5 s so that the robot holds — without spreading its particles, and once the laser sees
/// again it confirms the pose it kept. At the corridor's centre the mirror image is the same
/// place turned half round; a search could not tell them apart.
#[test]
fn a_covered_laser_holds_the_pose_on_the_odometry_and_searches_nowhere() {
    use crate::localizer::{ScanOutcome, State};
    let grid = room(14.0, 3.2, &[]);
    let here = pose(7.0, 1.6, 0.2);
    let r = cast(&grid, here);
    let covered = vec![0.05_f32; 180];
    assert!(Beams::select(&view(&covered), 60).covered());
    assert!(!Beams::select(&view(&r), 60).covered());
    // Bad readings are not a cover: a broken laser still goes lost and searches.
    assert!(!Beams::select(&view(&[f32::NAN; 180]), 60).covered());
    for seed in 1..=4 {
        let (mut l, mut k) = localized_standing(&grid, here, seed);
        let from = k;
        while k < from + 80 {
            l.odometry(standing(k));
            assert_eq!(
                l.scan(k * 100_000_000, &view(&covered)),
                ScanOutcome::Covered
            );
            k += 1;
            if k == from + 30 {
                // 3 s covered: degraded, the pose still trusted.
                assert_eq!(l.status(k * 100_000_000).state, State::Degraded);
            }
        }
        let s = l.status(k * 100_000_000);
        assert_eq!(
            (s.state, s.relocalizations),
            (State::Lost, 0),
            "seed {seed}"
        );
        assert_eq!((s.covered, s.covered_scans), (true, 80));
        let seeing_from = k;
        while l.status(k * 100_000_000).state != State::Localized {
            step(&mut l, k, &r);
            k += 1;
            assert!(k < seeing_from + 20, "seed {seed}: confirmed within 2 s");
        }
        let s = l.status(k * 100_000_000);
        assert_eq!((s.relocalizations, s.covered), (0, false), "seed {seed}");
        let (d, a) = error(l.estimate().unwrap().pose, here);
        assert!(d < 0.05 && a < 0.05, "seed {seed}: {:?}", l.estimate());
    }
}
