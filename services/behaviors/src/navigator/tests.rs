use super::*;

/// Drives a unicycle with the navigator's commands for up to `t_max` seconds, seeing the
/// `obstacles` (points); returns the final output, the closest approach and the time.
fn drive(
    nav: &mut Navigator,
    start: Pose2D,
    obstacles: &[(f64, f64)],
    t_max: f64,
) -> (Output, f64, f64) {
    let p = nav.params;
    let mut pose = start;
    let mut t = 0.0;
    let mut closest = f64::INFINITY;
    loop {
        let visible: Vec<(f64, f64)> = obstacles
            .iter()
            .copied()
            .filter(|&q| dist(q, (pose.x_m, pose.y_m)) < 8.0)
            .collect();
        let out = nav.step(&Inputs {
            now_s: t,
            pose,
            points: &visible,
            tracks: &[],
            people: &[],
        });
        let Twist2D { v_mps, omega_radps } = out.twist;
        assert!(
            v_mps.is_finite() && omega_radps.is_finite(),
            "NaN at t = {t}"
        );
        assert!(
            v_mps <= p.limits.max_speed_mps + 1e-9 && v_mps >= -0.1 - 1e-9,
            "v = {v_mps}"
        );
        assert!(
            omega_radps.abs() <= p.limits.max_yaw_rate_radps + 1e-9,
            "ω = {omega_radps}"
        );
        for &q in obstacles {
            closest = closest.min(dist(q, (pose.x_m, pose.y_m)) - p.radius_m);
        }
        if matches!(out.state, BehaviorState::Succeeded | BehaviorState::Blocked) || t >= t_max {
            return (out, closest, t);
        }
        pose.theta_rad += omega_radps * p.dt_s;
        pose.x_m += v_mps * pose.theta_rad.cos() * p.dt_s;
        pose.y_m += v_mps * pose.theta_rad.sin() * p.dt_s;
        t += p.dt_s;
    }
}

fn follow(goal: (f64, f64)) -> Task {
    Task {
        goal_id: 1,
        behavior: BehaviorKind::FollowPath,
        goal: Pose2D {
            x_m: goal.0,
            y_m: goal.1,
            theta_rad: 0.0,
        },
        tolerance_m: 0.1,
        with_heading: false,
    }
}

/// Points every 5 cm along a segment.
fn wall(a: (f64, f64), b: (f64, f64)) -> Vec<(f64, f64)> {
    let n = (dist(a, b) / 0.05).ceil() as usize;
    (0..=n)
        .map(|k| {
            let t = k as f64 / n as f64;
            (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
        })
        .collect()
}

/// Drives `params`' navigator along an L-shaped corridor 1.2 m wide to (4, 4): the final
/// output, the closest approach and the time.
fn l_corridor(params: NavParams) -> (Output, f64, f64) {
    let mut nav = Navigator::new(params);
    nav.set_task(Some(follow((4.0, 4.0))));
    nav.set_path(1, &[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)]);
    let mut walls = wall((-1.0, -0.6), (4.6, -0.6));
    walls.extend(wall((4.6, -0.6), (4.6, 5.0)));
    walls.extend(wall((-1.0, 0.6), (3.4, 0.6)));
    walls.extend(wall((3.4, 0.6), (3.4, 5.0)));
    drive(&mut nav, Pose2D::default(), &walls, 60.0)
}

/// Drives `params`' navigator along a corridor 2 m wide closed by a wall across it at x = 3:
/// the final output and the closest approach.
fn walled_corridor(params: NavParams) -> (Output, f64) {
    let mut nav = Navigator::new(params);
    nav.set_task(Some(follow((6.0, 0.0))));
    nav.set_path(1, &[(0.0, 0.0), (6.0, 0.0)]);
    let mut pts = wall((3.0, -1.0), (3.0, 1.0));
    pts.extend(wall((-1.0, -1.0), (7.0, -1.0)));
    pts.extend(wall((-1.0, 1.0), (7.0, 1.0)));
    let (out, closest, _) = drive(&mut nav, Pose2D::default(), &pts, 30.0);
    (out, closest)
}

#[test]
fn follows_an_l_shaped_corridor_to_the_goal() {
    let (out, closest, t) = l_corridor(NavParams::default());
    assert_eq!(out.state, BehaviorState::Succeeded, "after {t} s");
    assert!(closest > 0.05, "kept clear of the walls: {closest}");
    assert!(t < 25.0, "took {t} s for 8 m");
}

#[test]
fn every_local_method_follows_the_corridor_and_stops_at_a_wall_across_it() {
    for (method, name) in Avoidance::ALL {
        let params = NavParams {
            avoidance: method,
            ..NavParams::default()
        };
        let (out, closest, t) = l_corridor(params);
        assert_eq!(out.state, BehaviorState::Succeeded, "{name} after {t} s");
        assert!(closest > 0.05, "{name} kept clear of the walls: {closest}");
        assert!(t < 40.0, "{name} took {t} s for 8 m");
        let (out, closest) = walled_corridor(params);
        assert_eq!(out.state, BehaviorState::Blocked, "{name}");
        assert!(
            (out.blocked_at.0 - 3.0).abs() < 0.1,
            "{name}: {:?}",
            out.blocked_at
        );
        assert!(closest > 0.0, "{name}: no contact: {closest}");
    }
}

#[test]
fn an_obstacle_on_the_path_stops_the_robot_and_is_reported_where_it_is() {
    let (out, closest) = walled_corridor(NavParams::default());
    assert_eq!(out.state, BehaviorState::Blocked);
    assert!((out.blocked_at.0 - 3.0).abs() < 0.1, "{:?}", out.blocked_at);
    assert!(out.blocked_at.1.abs() < 0.3, "{:?}", out.blocked_at);
    assert!(out.blocked_radius_m >= 0.3);
    assert!(closest > 0.0, "no contact: {closest}");
}

#[test]
fn a_crossing_mover_is_not_a_blockage() {
    let mut nav = Navigator::new(NavParams::default());
    nav.set_task(Some(follow((6.0, 0.0))));
    nav.set_path(1, &[(0.0, 0.0), (6.0, 0.0)]);
    let mover = MovingDisc {
        position: (1.0, 0.0),
        velocity: (0.0, 0.5),
        radius_m: 0.2,
    };
    let points = [(1.0, -0.2), (0.85, 0.0), (1.0, 0.2)];
    let out = nav.step(&Inputs {
        now_s: 0.0,
        pose: Pose2D::default(),
        points: &points,
        tracks: &[mover],
        people: &[],
    });
    let later = nav.step(&Inputs {
        now_s: 1.0,
        pose: Pose2D::default(),
        points: &points,
        tracks: &[mover],
        people: &[],
    });
    assert_eq!(out.state, BehaviorState::Running);
    assert_eq!(later.state, BehaviorState::Running);
}

#[test]
fn rotate_in_place_turns_a_full_circle_then_succeeds() {
    let mut nav = Navigator::new(NavParams::default());
    nav.set_task(Some(Task {
        behavior: BehaviorKind::RotateInPlace,
        ..follow((0.0, 0.0))
    }));
    let (out, _, t) = drive(&mut nav, Pose2D::default(), &[], 30.0);
    assert_eq!(out.state, BehaviorState::Succeeded);
    let w = NavParams::default().limits.max_yaw_rate_radps * 0.6;
    assert!(t > TAU / w && t < TAU / w + 2.0, "{t}");
}

/// Backs off from the origin (heading +x) seeing only `front` points; returns where it ended.
fn back_off_seeing(nav: &mut Navigator, front: &[(f64, f64)]) -> f64 {
    nav.set_task(Some(Task {
        behavior: BehaviorKind::BackOff,
        ..follow((0.0, 0.0))
    }));
    let mut pose = Pose2D::default();
    for k in 0..400 {
        let out = nav.step(&Inputs {
            now_s: f64::from(k) * 0.05,
            pose,
            points: front,
            tracks: &[],
            people: &[],
        });
        if out.state == BehaviorState::Succeeded {
            return pose.x_m;
        }
        assert!(out.twist.v_mps <= 0.0);
        pose.x_m += out.twist.v_mps * 0.05;
    }
    panic!("back-off did not end");
}

#[test]
fn backing_off_stops_short_of_what_the_turn_in_place_saw_behind() {
    // A wall 0.45 m behind the robot, which the front laser cannot see.
    let behind = wall((-0.45, -1.0), (-0.45, 1.0));
    let mut nav = Navigator::new(NavParams::default());
    nav.set_task(Some(Task {
        behavior: BehaviorKind::RotateInPlace,
        ..follow((0.0, 0.0))
    }));
    let (out, _, _) = drive(&mut nav, Pose2D::default(), &behind, 30.0);
    assert_eq!(out.state, BehaviorState::Succeeded);
    let x = back_off_seeing(&mut nav, &[]);
    // Stopped with the footprint (0.25 m) and a few centimetres clear of the wall.
    assert!(x > -0.45 + 0.25 + 0.02 && x < 0.0, "ended at {x}");
    // Without the look around it backs off the full 0.3 m.
    let x = back_off_seeing(&mut Navigator::new(NavParams::default()), &[]);
    assert!((x + 0.3).abs() < 0.02, "ended at {x}");
}

#[test]
fn a_pose_goal_ends_aligned() {
    let mut nav = Navigator::new(NavParams::default());
    nav.set_task(Some(Task {
        goal: Pose2D {
            x_m: 2.0,
            y_m: 0.0,
            theta_rad: FRAC_PI_2,
        },
        with_heading: true,
        ..follow((2.0, 0.0))
    }));
    nav.set_path(1, &[(0.0, 0.0), (2.0, 0.0)]);
    let mut pose = Pose2D::default();
    let mut last = None;
    for k in 0..600 {
        let out = nav.step(&Inputs {
            now_s: k as f64 * 0.05,
            pose,
            points: &[],
            tracks: &[],
            people: &[],
        });
        if out.state == BehaviorState::Succeeded {
            last = Some(pose);
            break;
        }
        pose.theta_rad += out.twist.omega_radps * 0.05;
        pose.x_m += out.twist.v_mps * pose.theta_rad.cos() * 0.05;
        pose.y_m += out.twist.v_mps * pose.theta_rad.sin() * 0.05;
    }
    let end = last.expect("succeeded");
    assert!(dist((end.x_m, end.y_m), (2.0, 0.0)) <= 0.1);
    assert!(wrap(end.theta_rad - FRAC_PI_2).abs() < 0.1);
}

/// Follows the path (0, 0) → (6, 0) from `start` for `steps` cycles with one mover walking
/// straight down from (`x0`, `y0`) at `speed`; returns the closest approach (centre distance
/// less both radii).
fn closest_to_a_walker(start: Pose2D, x0: f64, y0: f64, speed: f64, steps: u32) -> f64 {
    let mut nav = Navigator::new(NavParams::default());
    nav.set_task(Some(follow((6.0, 0.0))));
    nav.set_path(1, &[(0.0, 0.0), (6.0, 0.0)]);
    let mut pose = start;
    let mut closest = f64::INFINITY;
    for k in 0..steps {
        let t = f64::from(k) * 0.05;
        let mover = MovingDisc {
            position: (x0, y0 - speed * t),
            velocity: (0.0, -speed),
            radius_m: 0.25,
        };
        let out = nav.step(&Inputs {
            now_s: t,
            pose,
            points: &[],
            tracks: &[mover],
            people: &[],
        });
        pose.theta_rad += out.twist.omega_radps * 0.05;
        pose.x_m += out.twist.v_mps * pose.theta_rad.cos() * 0.05;
        pose.y_m += out.twist.v_mps * pose.theta_rad.sin() * 0.05;
        closest = closest.min(dist(mover.position, (pose.x_m, pose.y_m)) - 0.5);
    }
    closest
}

#[test]
fn a_mover_heading_for_the_robot_makes_it_give_way() {
    // Someone 0.9 m to the left walking straight at the robot at 0.3 m/s.
    let closest = closest_to_a_walker(Pose2D::default(), 0.0, 0.9, 0.3, 60);
    assert!(closest > 0.0, "no contact: {closest}");
}

/// Standing on the path across someone's way, facing any direction (towards them too), the
/// robot gets out before they arrive (judging single-cycle commands held for the horizon, it
/// could not from a standstill facing them).
#[test]
fn from_a_standstill_it_gets_out_of_a_fast_walker_lane() {
    let mut failures = Vec::new();
    for th in [0.0, -0.8, -1.57, 0.8, 1.57, 2.4, -2.4] {
        for x0 in [-0.3, 0.0, 0.3] {
            for speed in [0.3, 0.45] {
                let start = Pose2D {
                    theta_rad: th,
                    ..Pose2D::default()
                };
                let closest = closest_to_a_walker(start, x0, 1.3, speed, 100);
                if closest <= 0.0 {
                    failures.push((th, x0, speed, closest));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures: {failures:?}",
        failures.len()
    );
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Whatever it sees, the navigator commands finite speeds within the limits, with every
        /// local method.
        #[test]
        fn commands_stay_within_limits(
            x in -3.0..3.0f64,
            y in -3.0..3.0f64,
            th in -3.2..3.2f64,
            pts in proptest::collection::vec((-4.0..4.0f64, -4.0..4.0f64), 0..40),
            mover in proptest::option::of((-3.0..3.0f64, -3.0..3.0f64, -0.5..0.5f64, -0.5..0.5f64)),
            kind in 0usize..3,
            method in 0usize..4,
        ) {
            let p = NavParams { avoidance: Avoidance::ALL[method].0, ..NavParams::default() };
            let mut nav = Navigator::new(p);
            let behavior = [BehaviorKind::FollowPath, BehaviorKind::RotateInPlace, BehaviorKind::BackOff][kind];
            nav.set_task(Some(Task { behavior, ..follow((3.0, 3.0)) }));
            nav.set_path(1, &[(x, y), (0.0, 0.0), (3.0, 3.0)]);
            let tracks: Vec<MovingDisc> = mover
                .map(|(mx, my, vx, vy)| MovingDisc { position: (mx, my), velocity: (vx, vy), radius_m: 0.25 })
                .into_iter()
                .collect();
            let mut pose = Pose2D { x_m: x, y_m: y, theta_rad: th };
            for k in 0..40 {
                let out = nav.step(&Inputs { now_s: k as f64 * p.dt_s, pose, points: &pts, tracks: &tracks , people: &[]});
                let t = out.twist;
                prop_assert!(t.v_mps.is_finite() && t.omega_radps.is_finite());
                prop_assert!(t.v_mps <= p.limits.max_speed_mps + 1e-9 && t.v_mps >= -0.1 - 1e-9);
                prop_assert!(t.omega_radps.abs() <= p.limits.max_yaw_rate_radps + 1e-9);
                prop_assert!(out.remaining_m.is_finite() && out.remaining_m >= 0.0);
                pose.theta_rad += t.omega_radps * p.dt_s;
                pose.x_m += t.v_mps * pose.theta_rad.cos() * p.dt_s;
                pose.y_m += t.v_mps * pose.theta_rad.sin() * p.dt_s;
            }
        }
    }
}

/// A walker on a lane across the robot's path at `speed`, turning round `turn_at` seconds
/// into its walk (possibly right in front of the robot), `phase` seconds on at t = 0.
fn walker_at(t: f64, speed: f64, phase: f64, turn_at: f64) -> ((f64, f64), (f64, f64)) {
    let s = t + phase;
    let (y, vy) = if s < turn_at {
        (-2.0 + speed * s, speed)
    } else {
        (-2.0 + speed * turn_at - speed * (s - turn_at), -speed)
    };
    ((2.5, y), (0.0, vy))
}

#[test]
fn a_walker_that_turns_round_in_the_robots_way_only_ever_meets_it_standing() {
    // Passive safety over many timings: the walker crosses the path 2.5 m ahead at 0.6 m/s and
    // turns round at various points; it is blind, so it may walk into the robot, but only
    // while the robot stands. The robot knows where the walker is (as the tracker would) and
    // its velocity only as it was before the turn: the turn itself is not foreseen.
    let p = NavParams::default();
    let mut reached = 0;
    for case in 0..48 {
        let phase = f64::from(case % 8) * 0.5;
        let turn_at = 2.5 + f64::from(case / 8) * 0.4;
        let mut nav = Navigator::new(p);
        nav.set_task(Some(follow((6.0, 0.0))));
        nav.set_path(1, &[(0.0, 0.0), (6.0, 0.0)]);
        let mut pose = Pose2D::default();
        let mut v_now: f64 = 0.0;
        for k in 0..400 {
            let t = f64::from(k) * p.dt_s;
            let (c, v) = walker_at(t, 0.6, phase, turn_at);
            // The tracked velocity lags the turn by 0.3 s.
            let (_, v_seen) = walker_at((t - 0.3).max(0.0), 0.6, phase, turn_at);
            let disc = MovingDisc {
                position: c,
                velocity: v_seen,
                radius_m: 0.15,
            };
            // The laser sees the near side of the walker's body (radius 0.25).
            let points: Vec<(f64, f64)> = (0..12)
                .map(|i| {
                    let a = std::f64::consts::TAU * f64::from(i) / 12.0;
                    (c.0 + 0.25 * a.cos(), c.1 + 0.25 * a.sin())
                })
                .collect();
            let out = nav.step(&Inputs {
                now_s: t,
                pose,
                points: &points,
                tracks: &[disc],
                people: &[disc],
            });
            let gap = dist(c, (pose.x_m, pose.y_m)) - 0.25 - p.radius_m;
            assert!(
                gap > 0.0 || v_now.abs() <= STANDING_MPS + 1e-9,
                "case {case}: contact at t = {t:.2} with the robot at {v_now:.3} m/s (walker {v:?})"
            );
            if out.state == BehaviorState::Succeeded {
                reached += 1;
                break;
            }
            // The base follows the command within its braking limit.
            let dv = p.limits.max_decel_mps2 * p.dt_s;
            v_now += (out.twist.v_mps - v_now).clamp(-dv, dv);
            pose.theta_rad += out.twist.omega_radps * p.dt_s;
            pose.x_m += v_now * pose.theta_rad.cos() * p.dt_s;
            pose.y_m += v_now * pose.theta_rad.sin() * p.dt_s;
        }
    }
    assert!(reached >= 40, "the robot got past in {reached} of 48");
}

#[test]
fn passive_safety_slows_the_robot_near_people_and_not_far_from_them() {
    let p = NavParams::default();
    let mut nav = Navigator::new(p);
    let fast = Twist2D {
        v_mps: 0.6,
        omega_radps: 0.0,
    };
    nav.last = fast;
    let person = |x: f64| MovingDisc {
        position: (x, 0.0),
        velocity: (0.0, 0.0),
        radius_m: 0.2,
    };
    let here = Pose2D::default();
    assert_eq!(
        nav.passive_limit(here, fast, &[person(3.0)]),
        fast,
        "far away"
    );
    let near = nav.passive_limit(here, fast, &[person(1.0)]);
    assert!(near.v_mps < 0.6, "slower near a person: {near:?}");
    // Right beside the robot it brakes as hard as it can.
    let beside = nav.passive_limit(here, fast, &[person(0.55)]);
    assert!(
        (beside.v_mps - (0.6 - p.limits.max_decel_mps2 * p.dt_s)).abs() < 1e-9,
        "{beside:?}"
    );
    // Behind the robot, driving away from it, is safe.
    let behind = MovingDisc {
        position: (-0.9, 0.0),
        ..person(0.0)
    };
    assert_eq!(nav.passive_limit(here, fast, &[behind]), fast);
}

#[test]
fn behind_a_walker_walking_on_along_a_walked_lane_the_robot_may_drive_on() {
    let p = NavParams::default();
    let slow = Twist2D {
        v_mps: 0.3,
        omega_radps: 0.0,
    };
    // A walker 0.75 m to the robot's left, walking away from its path at 0.5 m/s.
    let walker = MovingDisc {
        position: (0.0, 0.75),
        velocity: (0.0, 0.5),
        radius_m: 0.2,
    };
    let here = Pose2D::default();
    // Never seen walking here: anywhere a person could walk to is kept clear of.
    let mut nav = Navigator::new(p);
    nav.last = slow;
    assert!(nav.passive_limit(here, slow, &[walker]).v_mps < 0.3);
    // Someone walked this lane this way before, on to y = 3: the walker cannot turn round in
    // the time the robot needs to stop, so it may drive on.
    let walk = |nav: &mut Navigator, to_y: f64| {
        let n = ((to_y + 1.0) / 0.1).round() as i32;
        for k in 0..=n {
            let on_lane = MovingDisc {
                position: (0.0, -1.0 + 0.1 * f64::from(k)),
                ..walker
            };
            nav.lanes.observe(0.2 * f64::from(k), &[on_lane]);
        }
    };
    walk(&mut nav, 3.0);
    assert_eq!(nav.passive_limit(here, slow, &[walker]), slow);
    // That walk ended at y = 1.2, within the walker's reach of where it is: it may turn there.
    let mut nav = Navigator::new(p);
    nav.last = slow;
    walk(&mut nav, 1.2);
    assert!(nav.passive_limit(here, slow, &[walker]).v_mps < 0.3);
    // Coming towards the robot along the lane: the all-round limit again.
    let mut nav = Navigator::new(p);
    nav.last = slow;
    walk(&mut nav, 3.0);
    let coming = MovingDisc {
        velocity: (0.0, -0.5),
        ..walker
    };
    assert!(nav.passive_limit(here, slow, &[coming]).v_mps < 0.3);
}
