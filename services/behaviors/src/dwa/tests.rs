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
