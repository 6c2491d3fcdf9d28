//! `ekf_lines` on small synthetic maps and on the default world's store room, with scans
//! ray-cast on the same grids (the helpers are the MCL tests').

use rand::SeedableRng;

use crate::ekf::{EkfConfig, EkfLines, MapLines};
use crate::field::LikelihoodField;
use crate::filter::Filter;
use crate::localizer::{Localizer, State, StatusRules};
use crate::mcl::Beams;
use crate::mcl_tests::{cast, error, pose, room, step, store_room, straight, view};
use crate::motion::{OdometryDelta, OdometryNoise};

/// The default world's straight edges (walls, shelves, the crate; not the pillars).
fn store_room_lines() -> MapLines {
    let world = strata_core::world::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/worlds/default.toml"
    )))
    .unwrap();
    MapLines::from_edges(
        world
            .edges()
            .into_iter()
            .map(|(a, b)| ((a.x_m, a.y_m), (b.x_m, b.y_m))),
        0.4,
    )
}

fn ekf(lines: MapLines) -> EkfLines {
    EkfLines::new(EkfConfig::default(), lines).unwrap()
}

/// From a pose 0.32 m and 0.15 rad off, on odometry that reads 3 % long, the EKF converges onto
/// the walls of a room with two boxes within a few updates and tracks the drive to 5 cm.
#[test]
fn it_converges_from_a_rough_initial_pose_and_tracks_biased_odometry() {
    let grid = room(8.0, 5.0, &[(3.0, 3.5, 3.6, 5.0), (6.0, 0.0, 6.4, 1.2)]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    let mut f = ekf(MapLines::from_grid(&grid, None, 0.4));
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let truth = straight(pose(1.0, 2.0, 0.0), (7.0, 2.5), 60);
    f.init_pose(pose(1.25, 1.8, 0.15), 0.3, 0.2, &mut rng);
    let quiet = OdometryNoise {
        alpha1: 0.0,
        alpha2: 0.0,
        alpha3: 0.0,
        alpha4: 0.0,
    };
    let mut odom = truth[0];
    let mut errors = Vec::new();
    for w in truth.windows(2) {
        let d = OdometryDelta::between(w[0], w[1]);
        let long = OdometryDelta {
            trans: d.trans * 1.03,
            ..d
        };
        let next = quiet.sample(odom, &long, &mut rng);
        f.predict(&OdometryDelta::between(odom, next), &mut rng);
        odom = next;
        let ranges = cast(&grid, w[1]);
        let v = view(&ranges);
        f.update(&field, &Beams::select(&v, 60), &v, &mut rng);
        errors.push(error(f.estimate().unwrap().pose, w[1]));
    }
    let tail = &errors[10..];
    let rmse = (tail.iter().map(|e| e.0 * e.0).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rmse < 0.05, "position RMSE {rmse}: {errors:?}");
    assert!(tail.iter().all(|e| e.1 < 1f64.to_radians()), "{errors:?}");
    assert!(f.size() >= 2, "lines matched at the end: {}", f.size());
}

/// In a 20 m corridor without features along it, the walls fix y and θ but not x: the
/// covariance says so (x's variance grows with the drive, y's stays at the walls' precision).
#[test]
fn in_a_featureless_corridor_the_covariance_grows_only_along_it() {
    let grid = room(20.0, 2.0, &[]);
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    // The corridor's long walls only: its ends are beyond the laser's 8 m.
    let lines = MapLines::from_edges(
        [((0.0, 0.05), (20.0, 0.05)), ((0.0, 1.95), (20.0, 1.95))],
        0.4,
    );
    let mut f = ekf(lines);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let truth = straight(pose(9.0, 1.0, 0.0), (11.0, 1.0), 20);
    f.init_pose(truth[0], 0.02, 0.01, &mut rng);
    for w in truth.windows(2) {
        f.predict(&OdometryDelta::between(w[0], w[1]), &mut rng);
        let ranges = cast(&grid, w[1]);
        let v = view(&ranges);
        f.update(&field, &Beams::select(&v, 60), &v, &mut rng);
    }
    let c = f.estimate().unwrap().covariance;
    let (sx, sy) = (c[0].sqrt(), c[4].sqrt());
    assert!(sx > 0.1, "x is not observable along the corridor: σx {sx}");
    assert!(sy < 0.01, "y is, from the walls: σy {sy}");
    let (d, a) = error(f.estimate().unwrap().pose, truth[20]);
    assert!(d < 0.05 && a < 0.01, "{d} {a}");
}

fn ekf_localizer(seed: u64) -> Localizer {
    let grid = store_room();
    let field = LikelihoodField::new(&grid, 2.0).unwrap();
    Localizer::with_filter(
        Box::new(ekf(store_room_lines())),
        field,
        StatusRules::default(),
        seed,
    )
}

/// Global localization with the EKF: the localizer's lattice search seeds it at the scan's best
/// place, the EKF refines it on the shelves' and walls' lines, and the check against the
/// other aisles passes only at the truth; standing, from six places in the store room.
#[test]
fn without_an_initial_pose_the_ekf_is_seeded_by_the_search_and_localized() {
    let grid = store_room();
    for (i, truth) in [
        pose(1.0, 1.0, 0.3),
        pose(4.5, 3.7, 3.0),
        pose(8.5, 6.5, -1.5),
        pose(4.0, 1.2, 0.0),
        pose(4.0, 6.5, 2.0),
        pose(9.0, 2.0, 1.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut l = ekf_localizer(i as u64);
        l.start_global();
        let r = cast(&grid, truth);
        let mut k = 0;
        while l.status(k * 100_000_000).state != State::Localized {
            step(&mut l, k, &r);
            k += 1;
            assert!(k < 30, "{truth:?}: localized within 3 s: {:?}", l.status(k));
        }
        let (d, a) = error(l.estimate().unwrap().pose, truth);
        assert!(d < 0.05 && a < 0.02, "{truth:?}: {:?}", l.estimate());
    }
}

/// Kidnapped 1–3 m while standing, the EKF's robot is noticed at the next scan (the lines no
/// longer fit the map where the filter believes it is), and the search finds it again.
#[test]
fn a_kidnapped_ekf_is_noticed_and_found_again() {
    let grid = store_room();
    for (i, (here, there)) in [
        (pose(1.0, 1.0, 0.0), pose(3.0, 1.3, 1.2)),
        (pose(4.5, 3.7, 0.0), pose(4.5, 6.3, 3.0)),
        (pose(8.5, 6.5, -1.5), pose(8.8, 4.6, 0.5)),
        (pose(7.5, 3.7, 3.1), pose(5.5, 3.6, 0.0)),
    ]
    .into_iter()
    .enumerate()
    {
        let mut l = ekf_localizer(i as u64);
        l.set_pose(here, 0.05, 0.05).unwrap();
        let r = cast(&grid, here);
        let mut k = 0;
        while l.status(k * 100_000_000).state != State::Localized {
            step(&mut l, k, &r);
            k += 1;
            assert!(k < 30, "localized at the start");
        }
        let r = cast(&grid, there);
        let kidnapped = k;
        let mut noticed = None;
        loop {
            step(&mut l, k, &r);
            let s = l.status(k * 100_000_000);
            if noticed.is_none() && s.state != State::Localized {
                noticed = Some(k - kidnapped);
            }
            if s.state == State::Localized && noticed.is_some() {
                let (d, a) = error(l.estimate().unwrap().pose, there);
                assert!(
                    d < 0.1 && a < 0.05,
                    "{there:?}: localized at {:?}",
                    l.estimate()
                );
                break;
            }
            k += 1;
            assert!(k < kidnapped + 30, "{there:?}: found within 3 s: {s:?}");
        }
        assert_eq!(noticed, Some(0), "{there:?}: noticed at the first scan");
    }
}

#[test]
fn a_map_without_straight_segments_is_refused_by_name() {
    let e = EkfLines::new(EkfConfig::default(), MapLines::default()).unwrap_err();
    assert!(e.contains("no straight segment"), "{e}");
    let bad = EkfConfig {
        min_overlap: 1.5,
        ..EkfConfig::default()
    };
    assert!(EkfLines::new(bad, store_room_lines())
        .unwrap_err()
        .contains("min_overlap"));
}

#[test]
fn the_store_rooms_segments_are_its_walls_shelves_and_crate() {
    // 4 walls, 2 shelves of 4 edges, a crate of 3; no pillar.
    assert_eq!(store_room_lines().segments().len(), 15);
}
