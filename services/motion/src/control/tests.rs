use proptest::prelude::*;

use super::*;

fn robot() -> RobotDescription {
    RobotDescription::example()
}

const MS: u64 = 1_000_000;
const FORWARD: Twist2D = Twist2D {
    v_mps: 0.8,
    omega_radps: 0.0,
};

fn controller(control: Control) -> MotionController {
    let config = Config {
        control,
        ..Config::default()
    };
    MotionController::new(&config, &robot())
}

/// Runs 200 Hz cycles from `from_ns` for `n` ticks, re-sending `cmd` each cycle when given.
fn run(c: &mut MotionController, from_ns: u64, n: u64, cmd: Option<Twist2D>) -> Vec<Actuation> {
    (0..n)
        .map(|k| {
            let now = from_ns + k * 5 * MS;
            if let Some(t) = cmd {
                c.velocity_command(t, now).unwrap();
            }
            c.tick(now).0
        })
        .collect()
}

fn wheels(a: &Actuation) -> (f64, f64) {
    match a {
        Actuation::Wheels(w) => (w.left, w.right),
        Actuation::Car(_) => panic!("a differential drive"),
    }
}

use crate::safety::tests::scan_with_wall_at as wall_at;

fn stamped(mut scan: LaserScan, stamp_ns: u64) -> LaserScan {
    scan.header.stamp_ns = stamp_ns;
    scan
}

#[test]
fn a_silent_laser_stops_the_robot_until_scans_come_again() {
    let mut c = controller(Control::Speed);
    // Nothing within 8 m: full speed while scans come at 10 Hz.
    let clear = || wall_at(7.9);
    let mut now = 0;
    let mut drive = |c: &mut MotionController, until_ns: u64, scans: bool| {
        let mut events = Vec::new();
        while now < until_ns {
            c.velocity_command(FORWARD, now).unwrap();
            if scans && now % (100 * MS) == 0 {
                c.scan(&stamped(clear(), now));
            }
            if let (_, Some(e)) = c.tick(now) {
                events.push(e);
            }
            now += 5 * MS;
        }
        events
    };
    assert_eq!(drive(&mut c, 2000 * MS, true), vec![]);
    assert!((c.current().v_mps - 0.8).abs() < 1e-9, "{:?}", c.current());
    // The last scan was stamped 1.9 s: silent beyond 2.4 s, braking at 2 m/s² from there,
    // standing by 2.8 s.
    let events = drive(&mut c, 2400 * MS, false);
    assert!(events.is_empty(), "{events:?}");
    assert!(c.current().v_mps > 0.7, "{:?}", c.current());
    let events = drive(&mut c, 3000 * MS, false);
    assert_eq!(events, vec![ControlEvent::ProtectiveEngaged { n: 1 }]);
    assert_eq!(c.current().v_mps, 0.0);
    // Scans again: it drives on.
    drive(&mut c, 3500 * MS, true);
    assert!(c.current().v_mps > 0.5, "{:?}", c.current());
}

#[test]
fn commands_ramp_up_within_the_limits_and_the_dead_man_stops_the_robot() {
    let mut c = controller(Control::Speed);
    run(&mut c, 0, 200, Some(FORWARD));
    assert!((c.current().v_mps - 0.8).abs() < 1e-9, "{:?}", c.current());
    // No new command: after 300 ms the robot brakes at 2 m/s² to zero, and says so once.
    let (mut events, mut t) = (Vec::new(), 200 * 5 * MS);
    for _ in 0..200 {
        if let (_, Some(e)) = c.tick(t) {
            events.push(e);
        }
        t += 5 * MS;
    }
    assert_eq!(events, vec![ControlEvent::CommandStale]);
    assert_eq!(c.current(), Twist2D::default());
}

#[test]
fn the_estop_latches_through_commands_until_released() {
    let mut c = controller(Control::Pid);
    run(&mut c, 0, 100, Some(FORWARD));
    assert_eq!(c.estop::<()>(Ok(true)), Some(ControlEvent::EstopEngaged));
    assert_eq!(c.estop::<()>(Ok(true)), None, "already latched");
    for a in run(&mut c, 100 * 5 * MS, 50, Some(FORWARD)) {
        assert_eq!(wheels(&a), (0.0, 0.0), "braked at once");
    }
    // An unreadable request fails safe: it engages.
    assert_eq!(
        c.estop(Ok::<_, ()>(false)),
        Some(ControlEvent::EstopReleased)
    );
    assert_eq!(
        c.estop::<&str>(Err("bad byte")),
        Some(ControlEvent::EstopEngaged)
    );
    c.estop::<()>(Ok(false));
    run(&mut c, 150 * 5 * MS, 100, Some(FORWARD));
    assert!(c.current().v_mps > 0.5, "drives again: {:?}", c.current());
    // A bumper latches it too; only the topic releases it.
    assert_eq!(c.bumper(true, 0), Some(ControlEvent::BumperEngaged));
    assert_eq!(c.bumper(false, 0), None);
    assert!(c.estop_latched());
}

#[test]
fn a_hold_bumper_stops_while_pressed_and_for_the_hold_time_then_drives_again() {
    let mut config = Config {
        control: Control::Speed,
        bumper: BumperStop {
            mode: BumperMode::Hold,
            hold_ms: 500,
        },
        ..Config::default()
    };
    config.protective_stop.enabled = false;
    let mut c = MotionController::new(&config, &RobotDescription::example());
    let mut now = 0;
    let drive = |c: &mut MotionController, ms: u64, now: &mut u64| {
        let mut events = Vec::new();
        for _ in 0..ms / 5 {
            *now += 5 * MS;
            c.velocity_command(FORWARD, *now).unwrap();
            if let (_, Some(e)) = c.tick(*now) {
                events.push(e);
            }
        }
        events
    };
    drive(&mut c, 1000, &mut now);
    assert!(c.current().v_mps > 0.5);
    assert_eq!(c.bumper(true, now), Some(ControlEvent::BumperHeld));
    c.tick(now);
    assert_eq!(c.current().v_mps, 0.0, "stopped at once");
    assert!(!c.estop_latched(), "not the emergency stop");
    drive(&mut c, 300, &mut now);
    assert_eq!(c.current().v_mps, 0.0, "still pressed");
    assert_eq!(c.bumper(true, now), None, "pressed again: one event");
    assert_eq!(c.bumper(false, now), None);
    let events = drive(&mut c, 450, &mut now);
    assert_eq!(c.current().v_mps, 0.0, "within the hold time");
    assert!(events.is_empty(), "{events:?}");
    let events = drive(&mut c, 100, &mut now);
    assert_eq!(events, vec![ControlEvent::BumperCleared]);
    assert!(c.current().v_mps > 0.0, "driving again");
}

#[test]
fn the_protective_stop_caps_speed_to_the_braking_distance() {
    let mut c = controller(Control::Speed);
    c.scan(&wall_at(0.45));
    let (_, first) = c.tick(0);
    assert_eq!(first, None, "no command yet: nothing limited");
    c.velocity_command(FORWARD, 0).unwrap();
    let mut engaged = Vec::new();
    for k in 1..200 {
        c.velocity_command(FORWARD, k * 5 * MS).unwrap();
        // A 10 Hz laser.
        if k % 20 == 0 {
            c.scan(&stamped(wall_at(0.45), k * 5 * MS));
        }
        if let (_, Some(e)) = c.tick(k * 5 * MS) {
            engaged.push(e);
        }
    }
    // 0.45 m to the wall: reach 0.2 m, usable 0.1 m → √(2·2·0.1) ≈ 0.632 m/s.
    assert!(
        (c.current().v_mps - 0.4f64.sqrt()).abs() < 1e-3,
        "{:?}",
        c.current()
    );
    assert_eq!(engaged, vec![ControlEvent::ProtectiveEngaged { n: 1 }]);
}

#[test]
fn non_finite_commands_are_refused_and_change_nothing() {
    let mut c = controller(Control::Pid);
    run(&mut c, 0, 50, Some(FORWARD));
    let before = c.current();
    let bad = Twist2D {
        v_mps: f64::NAN,
        omega_radps: 0.0,
    };
    assert_eq!(c.velocity_command(bad, 250 * MS), Err(NotFinite));
    assert_eq!(c.car_command(f64::INFINITY, 0.0, 250 * MS), Err(NotFinite));
    assert_eq!(c.current(), before);
}

#[test]
fn a_car_gets_speed_and_a_clamped_steering_rate() {
    let config = Config {
        drive: Drive::Car,
        max_steering_rate_radps: 0.5,
        ..Config::default()
    };
    let mut c = MotionController::new(&config, &robot());
    c.car_command(0.5, 3.0, 0).unwrap();
    match c.tick(0).0 {
        Actuation::Car(car) => {
            assert_eq!(car.steering_rate_radps, 0.5);
            assert!(car.speed_mps > 0.0 && car.speed_mps <= 0.5);
        }
        Actuation::Wheels(_) => panic!("a car"),
    }
}

proptest! {
    /// Whatever arrives, in any order: efforts stay within ±1 and finite, speeds within the
    /// limits, and a latched e-stop always means a zero command: speed setpoints of zero, or
    /// efforts that only brake the wheels' measured motion (never drive them).
    #[test]
    fn any_inputs_keep_the_output_within_limits_and_the_estop_absolute(
        steps in proptest::collection::vec(
            (0u8..6, -5.0f64..5.0, -5.0f64..5.0, 0.0f32..3.0),
            1..150,
        ),
        pid in proptest::bool::ANY,
    ) {
        let mut c = controller(if pid { Control::Pid } else { Control::Speed });
        let limits = robot().limits;
        let mut measured = (0.0, 0.0);
        for (k, (kind, a, b, d)) in steps.into_iter().enumerate() {
            let now = k as u64 * 5 * MS;
            match kind {
                0 => { let _ = c.velocity_command(Twist2D { v_mps: a, omega_radps: b }, now); }
                1 => { c.estop::<()>(Ok(a > 0.0)); }
                2 => { c.bumper(a > 4.0, 0); }
                3 => c.scan(&wall_at(d)),
                4 => {
                    measured = (a * 10.0, b * 10.0);
                    c.measured(measured.0, measured.1);
                }
                _ => {}
            }
            let (out, _) = c.tick(now);
            let t = c.current();
            prop_assert!(t.v_mps <= limits.max_speed_mps + 1e-9);
            prop_assert!(t.v_mps >= -limits.max_reverse_speed_mps - 1e-9);
            prop_assert!(t.omega_radps.abs() <= limits.max_yaw_rate_radps + 1e-9);
            let (l, r) = wheels(&out);
            prop_assert!(l.is_finite() && r.is_finite());
            if pid {
                prop_assert!(l.abs() <= 1.0 && r.abs() <= 1.0);
            }
            if c.estop_latched() {
                prop_assert_eq!(t, Twist2D::default());
                if pid {
                    prop_assert!(l * measured.0 <= 0.0 && r * measured.1 <= 0.0, "brakes only");
                } else {
                    prop_assert_eq!((l, r), (0.0, 0.0));
                }
            }
        }
    }
}
