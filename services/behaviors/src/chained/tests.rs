use super::*;

const CAR: Car = Car { l: 1.0, rho: 0.1 };

#[track_caller]
fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b}");
}

#[test]
fn case_c1_chained_form() {
    let q = [1.0, 2.0, 0.3, 0.2];
    let z = CAR.to_chained(q);
    for (a, b) in z.iter().zip([0.522332, 0.232491, 0.309336, 1.852240]) {
        close(*a, b, 1e-6);
    }
    let back = CAR.from_chained(z);
    for (a, b) in back.iter().zip(q) {
        close(*a, b, 1e-12);
    }
    let (u1, u2) = CAR.inputs(q, 0.5, 0.1);
    close(u1, 5.233758, 1e-6);
    close(u2, 0.064579, 1e-6);
    // Finite differences of the car model give ż = (v1, v2, z2 v1, z3 v1).
    let h = 1e-7;
    let dq = CAR.derivative(q, u1, u2);
    let q2: Vec<f64> = q.iter().zip(dq).map(|(a, d)| a + h * d).collect();
    let z2 = CAR.to_chained([q2[0], q2[1], q2[2], q2[3]]);
    let dz: Vec<f64> = z2.iter().zip(z).map(|(a, b)| (a - b) / h).collect();
    for (a, b) in dz.iter().zip([0.5, 0.1, 0.116246, 0.154668]) {
        close(*a, b, 1e-5);
    }
}

fn q1() -> (Chained, Chained, Obstacle) {
    let z = CAR.to_chained([0.5, 0.0, 0.0, 0.0]);
    let goal = CAR.to_chained([10.5, 5.0, 0.0, 0.0]);
    let o = Obstacle {
        position: (6.0, 6.0),
        velocity: (0.0, -0.4),
        radius_m: 0.5,
    };
    (z, goal, o)
}

#[test]
fn case_q1_single_shot() {
    let (z, goal, o) = q1();
    assert_eq!(z, [0.0, 0.0, 0.0, 0.0]);
    let f = Family::new(z, goal);
    for (a, b) in f.c.iter().zip([0.0, 0.0, 0.0, 0.05, -0.0075, 0.0003]) {
        close(*a, b, 1e-12);
    }
    let v1 = 0.5;
    let r = 0.5 + 0.5 + CAR.l / 2.0;
    let w = time_window(0.0, v1, &o, r, 20.0).expect("a window");
    close(w.0, 9.0, 1e-12);
    close(w.1, 15.0, 1e-12);
    let b = bounds(&f, 0.0, v1, &o, r, w, 4001);
    close(b.upper, -4.9760e-5, 5e-9);
    close(b.lower, 7.02349e-4, 5e-9);
    close(f.cost(0.0), 3.57143, 1e-5);
    close(f.cost(b.upper), 3.89299, 1e-5);
    close(f.cost(b.lower), 67.6355, 1e-3);
    // a6* = 0 is infeasible; the cheaper boundary is U.
    close(f.best_a6(), 0.0, 1e-12);
    let a6 = choose_a6(&f, &[b]).expect("feasible");
    assert_eq!(a6, b.upper);
    // The same through `plan`, with the obstacle within range.
    let p = plan(&CAR, z, goal, 0.0, 20.0, (0.5, 0.0), 0.5, &[o], 100.0, 4001).unwrap();
    assert_eq!(p.a6, a6);
    // Steering with a6 = U.
    let (_, (u1, u2)) = p.steer(&CAR, 0.0);
    close(u1, 5.0, 1e-4);
    close(u2, 0.29928, 1e-5);
    let (q, (u1, u2)) = p.steer(&CAR, 10.0);
    for (a, b) in q.iter().zip([5.3648, 3.6195, 0.7532, -0.0723]) {
        close(*a, b, 1e-4);
    }
    close(u1, 6.8537, 1e-4);
    close(u2, -0.03903, 1e-5);
    // Minimum centre distance with a6 = U is 1.3659 m, near t = 8.92.
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..=20000 {
        let t = 20.0 * k as f64 / 20000.0;
        let (q, _) = p.steer(&CAR, t);
        let d = (q[0] - 6.0).hypot(q[1] - (6.0 - 0.4 * t));
        if d < best.0 {
            best = (d, t);
        }
    }
    close(best.0, 1.3659, 1e-4);
    close(best.1, 8.92, 0.01);
}

#[test]
fn case_q2_replanning_every_ts() {
    // Re-plan every Ts = 0.5 s with the obstacle seen within 4 m (centre to centre), the robot
    // following each plan exactly for Ts.
    let (mut z, goal, o) = q1();
    let ts = 0.5;
    let mut t = 0.0;
    let mut min_d = f64::INFINITY;
    let mut first_use = None;
    while t < 20.0 - 1e-9 {
        let q = CAR.from_chained(z);
        let here = (q[0], q[1]);
        let seen = Obstacle {
            position: (
                o.position.0 + o.velocity.0 * t,
                o.position.1 + o.velocity.1 * t,
            ),
            ..o
        };
        let in_range = (seen.position.0 - here.0).hypot(seen.position.1 - here.1) <= 4.0;
        if in_range && first_use.is_none() {
            first_use = Some(t);
        }
        let p = plan(&CAR, z, goal, t, 20.0, here, 0.5, &[seen], 4.0, 4001).expect("a plan");
        if (t - 6.0).abs() < 1e-9 {
            // The obstacle's first plan: a6* = 2.16809e-4 is infeasible; a6 = U.
            close(p.family.best_a6(), 2.16809e-4, 1e-8);
            close(p.a6, -2.11145e-3, 1e-7);
        }
        for k in 0..=50 {
            let tau = ts * k as f64 / 50.0;
            let (q, _) = p.steer(&CAR, tau);
            let c = (
                seen.position.0 + seen.velocity.0 * tau,
                seen.position.1 + seen.velocity.1 * tau,
            );
            min_d = min_d.min((q[0] - c.0).hypot(q[1] - c.1));
        }
        let (q, _) = p.steer(&CAR, ts);
        z = CAR.to_chained(q);
        t += ts;
    }
    close(first_use.unwrap(), 6.0, 1e-9);
    close(min_d, 1.4503, 2e-3);
    let end = CAR.from_chained(z);
    close(end[0], 10.5, 1e-6);
    close(end[1], 5.0, 1e-6);
}

#[test]
fn the_car_navigator_reaches_its_goal_past_a_crossing_obstacle() {
    let mut nav = CarNavigator::new(0.4, 0.25, 0.5, 4.0, 0.3, 0.6);
    let mut q = [1.0, 1.0, 0.0, 0.0];
    let goal = (9.0, 4.0);
    nav.set_goal(Some(goal));
    let dt = 0.05;
    let mut closest = f64::INFINITY;
    let mut t = 0.0;
    let mut done = false;
    while t < 80.0 {
        // Someone walking down across the way at 0.2 m/s.
        let o = Obstacle {
            position: (5.5, 7.0 - 0.2 * t),
            velocity: (0.0, -0.2),
            radius_m: 0.25,
        };
        let out = nav.step(t, (q[0], q[1], q[2]), &[o], &[], 0.15);
        assert!(out.speed_mps.is_finite() && out.steering_rate_radps.is_finite());
        if out.done {
            done = true;
            break;
        }
        assert!(!out.blocked, "blocked at t = {t}");
        car_step(&mut q, out.speed_mps, out.steering_rate_radps, dt);
        closest = closest.min((q[0] - o.position.0).hypot(q[1] - o.position.1) - 0.5);
        t += dt;
    }
    assert!(done, "did not arrive: {q:?} at t = {t}");
    assert!((q[0] - goal.0).hypot(q[1] - goal.1) < 0.3, "{q:?}");
    assert!(closest > 0.0, "hit the obstacle: {closest}");
}

/// One Euler step of the car with its limits (top speed 0.8 m/s, reverse 0.2 m/s, steering
/// 0.6 rad at 1 rad/s) under `speed` and `steering_rate`; returns the heading change.
fn car_step(q: &mut CarState, speed: f64, steering_rate: f64, dt: f64) -> f64 {
    let car = Car { l: 0.4, rho: 1.0 };
    let d = car.derivative(*q, speed.clamp(-0.2, 0.8), steering_rate.clamp(-1.0, 1.0));
    for k in 0..4 {
        q[k] += d[k] * dt;
    }
    q[3] = q[3].clamp(-0.6, 0.6);
    d[2] * dt
}

/// Drives the car model from `q` with the navigator's commands for up to `t_max` s; returns
/// whether it arrived, the final state and the total heading turned.
fn drive_car(nav: &mut CarNavigator, mut q: CarState, t_max: f64) -> (bool, CarState, f64) {
    let (dt, mut t, mut turned) = (0.05, 0.0, 0.0);
    while t < t_max {
        let out = nav.step(t, (q[0], q[1], q[2]), &[], &[], 0.2);
        assert!(out.speed_mps.is_finite() && out.steering_rate_radps.is_finite());
        if out.done {
            return (true, q, turned);
        }
        turned += car_step(&mut q, out.speed_mps, out.steering_rate_radps, dt).abs();
        t += dt;
    }
    (false, q, turned)
}

#[test]
fn the_car_follows_a_route_round_a_corner_without_looping() {
    let mut nav = CarNavigator::new(0.4, 0.25, 0.5, 4.0, 0.3, 0.6);
    nav.set_goal(Some((6.0, 6.0)));
    nav.set_path(1, &[(1.0, 1.0), (6.0, 1.0), (6.0, 6.0)]);
    let (arrived, q, turned) = drive_car(&mut nav, [1.0, 1.0, 0.0, 0.0], 120.0);
    assert!(arrived, "{q:?}");
    // One left turn of about 90°, not a loop.
    assert!(turned < 2.5, "turned {turned} rad");
}

#[test]
fn a_goal_behind_the_car_is_reached_by_turning_round_first() {
    let mut nav = CarNavigator::new(0.4, 0.25, 0.5, 4.0, 0.3, 0.6);
    nav.set_goal(Some((5.0, 1.0)));
    // Facing away from the goal: the chained form cannot start there.
    let (arrived, q, turned) = drive_car(&mut nav, [1.0, 1.0, std::f64::consts::PI, 0.0], 120.0);
    assert!(arrived, "{q:?}");
    assert!(turned < 2.0 * std::f64::consts::PI, "turned {turned} rad");
}
