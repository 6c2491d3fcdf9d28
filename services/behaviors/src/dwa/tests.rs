use super::*;
use strata_core::robot::MotionLimits;

fn d1_limits() -> DwaLimits {
    DwaLimits {
        motion: MotionLimits {
            max_speed_mps: 1.0,
            max_reverse_speed_mps: 0.0,
            max_yaw_rate_radps: 1.0,
            max_accel_mps2: 0.5,
            max_decel_mps2: 0.5,
            max_yaw_accel_radps2: 4.0,
        },
        dt_s: 0.25,
        v_resolution_mps: 0.125,
        omega_resolution_radps: 0.5,
        horizon_s: 3.0,
        radius_m: 0.3,
    }
}

const D1: Objective = Objective::Normalised {
    alpha: 1.0,
    beta: 1.0,
    gamma: 0.5,
    dist_cap_m: 3.0,
    heading_after_s: 1.0,
};

#[track_caller]
fn check(c: &[Candidate], v: f64, w: f64, dist: f64, score: f64) {
    let found = c
        .iter()
        .find(|k| (k.v_mps - v).abs() < 1e-9 && (k.omega_radps - w).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no candidate ({v}, {w})"));
    assert!(
        (found.dist_m - dist).abs() < 1e-3,
        "({v}, {w}) dist {}",
        found.dist_m
    );
    assert!(
        (found.score - score).abs() < 1e-4,
        "({v}, {w}) score {}",
        found.score
    );
}

#[test]
fn case_d1_window_and_choice() {
    let l = d1_limits();
    assert_eq!(window(&l, 0.5, 0.0), ((0.375, 0.625), (-1.0, 1.0)));
    let obstacles = [(1.0, 0.0), (1.0, -0.4)];
    let c = evaluate(&l, &D1, Pose2D::default(), 0.5, 0.0, (5.0, 0.0), &obstacles);
    assert_eq!(c.len(), 15, "all admissible");
    check(&c, 0.625, 0.0, 0.700, 1.5458);
    check(&c, 0.625, -0.5, 0.796, 1.4076);
    check(&c, 0.5, -0.5, 0.799, 1.3484);
    check(&c, 0.375, 0.5, 3.0, 2.0220);
    check(&c, 0.5, 0.5, 3.0, 2.0822);
    check(&c, 0.625, 1.0, 3.0, 1.9738);
    check(&c, 0.625, -1.0, 3.0, 1.9738);
    let best = choose(&c).unwrap();
    assert_eq!((best.v_mps, best.omega_radps), (0.625, 0.5));
}

#[test]
fn inadmissible_speeds_are_rejected() {
    // dist 0.3 m with a 0.5 m/s² brake allows at most 0.5477 m/s.
    let l = d1_limits();
    let obstacles = [(0.6, 0.0)];
    let c = evaluate(&l, &D1, Pose2D::default(), 0.5, 0.0, (5.0, 0.0), &obstacles);
    assert!(
        c.iter()
            .all(|k| !(k.omega_radps == 0.0 && k.v_mps > 0.5477)),
        "{c:?}"
    );
    assert!(c
        .iter()
        .any(|k| k.omega_radps == 0.0 && (k.v_mps - 0.5).abs() < 1e-9));
}

#[test]
fn case_d2_epfl_objective() {
    // a·speed + b·dist + c·goal_heading with v=0.5/1, L=2/4, α=0.6, ω=0.3, T=1.
    let value = 0.5 / 1.0 + 2.0 / 4.0 + (1.0 - (0.6f64 - 0.3 * 1.0).abs() / std::f64::consts::PI);
    assert!((value - 1.904507).abs() < 1e-6);
}

#[test]
fn a_crossing_mover_is_avoided_where_it_will_be_not_where_it_is() {
    let p = Pose2D::default();
    // A disc 2 m ahead and 2 m to the left, walking right at 1 m/s: it crosses the robot's
    // straight line at x = 2 after 2 s — when the robot at 1 m/s is there too.
    let m = MovingDisc {
        position: (2.0, 2.0),
        velocity: (0.0, -1.0),
        radius_m: 0.2,
    };
    let straight = free_arc_length_among(p, 1.0, 0.0, &[], &[m], 0.3, 5.0);
    assert!((1.5..1.9).contains(&straight), "{straight}");
    // Standing still it never reaches us; a static reading of it would not block the line.
    let frozen = free_arc_length(p, 1.0, 0.0, &[m.position], 0.5, 5.0);
    assert_eq!(frozen, 5.0);
    // Slowly, the robot passes behind it.
    let slow = free_arc_length_among(p, 0.5, 0.0, &[], &[m], 0.3, 0.9);
    assert_eq!(slow, 0.9);
}

/// The fast cost evaluation chooses what the evaluation as written chooses, cycle by cycle over
/// the whole reference run, and scores every candidate alike on the way.
#[test]
fn the_fast_cost_evaluation_drives_the_reference_run_as_written() {
    let plain = reference::run(evaluate_cost_plain, || 0);
    let fast = reference::run(evaluate_cost, || 0);
    assert!(plain.reached, "the reference run reaches its goal");
    assert_eq!(fast.cycles.len(), plain.cycles.len());
    let l = reference::limits();
    let mut pose = reference::start();
    let mut command = (0.0, 0.0);
    for (k, (a, b)) in plain.cycles.iter().zip(&fast.cycles).enumerate() {
        assert_eq!(a.command, b.command, "cycle {k}");
        assert_eq!(a.pose, b.pose, "cycle {k}");
        if k % 25 == 0 {
            let args = (pose, command.0, command.1, reference::GOAL);
            let ca = evaluate_cost_plain(
                &l,
                reference::GAINS,
                args.0,
                args.1,
                args.2,
                args.3,
                &reference::OBSTACLES,
            );
            let cb = evaluate_cost(
                &l,
                reference::GAINS,
                args.0,
                args.1,
                args.2,
                args.3,
                &reference::OBSTACLES,
            );
            assert_eq!(ca.len(), cb.len(), "cycle {k}");
            for (x, y) in ca.iter().zip(&cb) {
                assert_eq!(
                    (x.v_mps, x.omega_radps),
                    (y.v_mps, y.omega_radps),
                    "cycle {k}"
                );
                assert!((x.score - y.score).abs() < 1e-9, "cycle {k}: {x:?} {y:?}");
                assert!((x.dist_m - y.dist_m).abs() < 1e-9, "cycle {k}: {x:?} {y:?}");
            }
        }
        pose = a.pose;
        command = a.command;
    }
}

mod closest {
    use super::*;
    use proptest::prelude::*;

    fn brute(points: &[(f64, f64)], obstacles: &[(f64, f64)]) -> f64 {
        points
            .iter()
            .flat_map(|&(x, y)| {
                obstacles
                    .iter()
                    .map(move |&(ox, oy)| (ox - x).hypot(oy - y))
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn empty_sets_are_infinitely_far() {
        assert_eq!(closest_approach(&[], &[(1.0, 1.0)], 0.0), f64::INFINITY);
        assert_eq!(closest_approach(&[(1.0, 1.0)], &[], 0.0), f64::INFINITY);
    }

    proptest! {
        /// The bounds never skip the closest pair: the pairwise minimum, to rounding; with a
        /// floor above it, some pair within the floor.
        #[test]
        fn it_is_the_pairwise_minimum(
            points in proptest::collection::vec((-5.0..5.0f64, -5.0..5.0f64), 1..40),
            obstacles in proptest::collection::vec((-8.0..8.0f64, -8.0..8.0f64), 1..20),
        ) {
            let exact = brute(&points, &obstacles);
            let got = closest_approach(&points, &obstacles, 0.0);
            prop_assert!((got - exact).abs() <= 1e-12 * exact.max(1.0), "{got} against {exact}");
            let floor = exact + 0.5;
            let early = closest_approach(&points, &obstacles, floor);
            prop_assert!(early <= floor && early >= exact - 1e-12);
        }

        /// A first bound from any pair (or an index out of range, ignored) changes nothing,
        /// and the pair returned is the closest one.
        #[test]
        fn a_hint_only_saves_work(
            points in proptest::collection::vec((-5.0..5.0f64, -5.0..5.0f64), 1..40),
            obstacles in proptest::collection::vec((-8.0..8.0f64, -8.0..8.0f64), 1..20),
            hint in (0usize..45, 0usize..25),
        ) {
            let exact = brute(&points, &obstacles);
            let origin = points[0];
            let sorted = by_distance(origin, &obstacles);
            let reach = points.iter().map(|&p| d2(p, origin)).fold(0.0, f64::max).sqrt();
            let radii: Vec<f64> = group_radii(&points).collect();
            let (got, pair) = closest_approach_sorted(
                &points,
                (&radii, 1.0),
                &sorted,
                grown(reach),
                0.0,
                Some(hint),
            );
            prop_assert!((got - exact).abs() <= 1e-12 * exact.max(1.0), "{got} against {exact}");
            let (p, o) = pair.unwrap();
            prop_assert_eq!(d2(points[p], sorted[o].0).sqrt(), got);
        }
    }
}
