//! Whole-simulator properties, on the shipped [`Simulation`]: determinism, command checks, the
//! watchdog, bounded catch-up, and the laser seeing moving obstacles.

use strata_core::robot::{MountPose, RobotDescription};
use strata_core::world::{Arena, Mover, World};
use strata_interfaces::msg::{
    Bumper, GroundTruth, LaserScan, Point2D, Pose2D, PoseEstimate, Twist2D, WheelState,
};

use crate::plant::WheelInput;
use crate::sensors::ContactMonitor;
use crate::simulation::{Command, CommandError, SimEvent, Simulation, Sink, MAX_CATCH_UP_NS};
use crate::{Config, Errors};

fn world() -> World {
    let mut w = World::open_space();
    w.arena = Some(Arena {
        width_m: 10.0,
        height_m: 10.0,
    });
    w.movers.push(Mover {
        radius_m: 0.3,
        waypoints: vec![[5.0, 2.0], [5.0, 8.0]],
        speed_mps: 0.5,
        cycle: true,
        velocity_mps: None,
        dwell_s: 0.0,
        phase_s: 0.0,
    });
    w
}

/// Records everything a simulation produces.
#[derive(Default)]
struct Recorder {
    truth: Vec<Pose2D>,
    ticks: Vec<(i64, i64)>,
    estimates: Vec<Pose2D>,
    ranges: Vec<f32>,
    events: Vec<SimEvent>,
}

impl Sink for Recorder {
    fn wheel_state(&mut self, msg: WheelState) {
        self.ticks.push((msg.left_ticks, msg.right_ticks));
    }
    fn scan(&mut self, fill: &mut dyn FnMut(&mut LaserScan)) {
        let mut scan = LaserScan::default();
        fill(&mut scan);
        self.ranges
            .extend_from_slice(scan.ranges_m.as_slice().unwrap());
    }
    fn pose(&mut self, msg: PoseEstimate) {
        self.estimates.push(msg.pose);
    }
    fn ground_truth(&mut self, msg: GroundTruth) {
        self.truth.push(msg.pose);
    }
    fn bumper(&mut self, _: Bumper) {}
    fn event(&mut self, event: SimEvent) {
        self.events.push(event);
    }
}

fn robot() -> RobotDescription {
    RobotDescription {
        laser_mount: MountPose {
            x_m: 0.1,
            y_m: 0.0,
            theta_rad: 0.0,
        },
        ..RobotDescription::example()
    }
}

fn config(seed: u64) -> Config {
    Config {
        start_x_m: 2.0,
        start_y_m: 5.0,
        seed,
        publish_hz: 1000.0,
        errors: Errors {
            wheel_diameter_ratio_pct: 0.4,
            wheelbase_pct: 0.0,
        },
        ..Config::default()
    }
}

/// Runs 3 s of the shipped simulation (1 kHz physics) with a fixed command sequence, sending a
/// command every millisecond as a motion controller would.
fn run(seed: u64) -> Recorder {
    let mut sim = Simulation::new(&config(seed), &robot(), world(), 0);
    let mut out = Recorder::default();
    for k in 0..3000u64 {
        let input = if k < 1500 {
            WheelInput::Effort(0.4, 0.45)
        } else {
            WheelInput::Speed(8.0, 6.0)
        };
        sim.command(Command::Wheels(input), k * 1_000_000).unwrap();
        sim.advance_to((k + 1) * 1_000_000, &mut out);
    }
    out
}

#[test]
fn same_seed_and_commands_give_the_same_trajectory_and_readings() {
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(a.truth.len(), 3000);
    assert!(!a.ticks.is_empty() && !a.estimates.is_empty() && !a.ranges.is_empty());
    assert_eq!(
        (&a.truth, &a.ticks, &a.estimates, &a.ranges),
        (&b.truth, &b.ticks, &b.estimates, &b.ranges)
    );
    assert_eq!(
        a.truth, c.truth,
        "the physics does not depend on the noise seed"
    );
    assert_ne!(a.ticks, c.ticks, "the noise does");
    assert!(a.truth[2999].x_m > 2.5, "it drove: {:?}", a.truth[2999]);
}

/// Wakes every 2 ms up to `until_ns`, as the process does.
fn advance(sim: &mut Simulation, until_ns: u64, out: &mut Recorder) {
    while sim.now_ns() + 2_000_000 <= until_ns {
        let next = sim.now_ns() + 2_000_000;
        sim.advance_to(next, out);
    }
}

#[test]
fn a_non_finite_command_brakes_and_a_command_for_another_plant_is_ignored() {
    let mut sim = Simulation::new(&config(1), &robot(), world(), 0);
    let mut out = Recorder::default();
    sim.command(Command::Wheels(WheelInput::Speed(10.0, 10.0)), 0)
        .unwrap();
    advance(&mut sim, 500_000_000, &mut out);
    let moving = sim.pose().x_m;
    assert!(moving > 2.05, "{moving}");
    assert_eq!(
        sim.command(
            Command::Twist(Twist2D {
                v_mps: 1.0,
                omega_radps: 0.0
            }),
            500_000_000
        ),
        Err(CommandError::WrongPlant)
    );
    assert_eq!(
        sim.command(
            Command::Wheels(WheelInput::Speed(f64::NAN, f64::INFINITY)),
            500_000_000
        ),
        Err(CommandError::NotFinite)
    );
    advance(&mut sim, 1_500_000_000, &mut out);
    let p = sim.pose();
    assert!(p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite());
    let stopped = sim.pose();
    advance(&mut sim, 1_600_000_000, &mut out);
    assert!(
        (sim.pose().x_m - stopped.x_m).abs() < 1e-6,
        "braked to a stop"
    );
}

#[test]
fn a_stale_command_trips_the_watchdog_once() {
    let mut sim = Simulation::new(&config(1), &robot(), world(), 0);
    let mut out = Recorder::default();
    sim.command(Command::Wheels(WheelInput::Speed(5.0, 5.0)), 0)
        .unwrap();
    advance(&mut sim, 1_000_000_000, &mut out);
    let trips = out
        .events
        .iter()
        .filter(|e| **e == SimEvent::WatchdogTripped)
        .count();
    assert_eq!(trips, 1, "{:?}", out.events);
}

#[test]
fn catching_up_after_a_stall_is_bounded_and_reported() {
    let mut sim = Simulation::new(&config(1), &robot(), world(), 0);
    let mut out = Recorder::default();
    // An hour's stall: at most MAX_CATCH_UP_NS of steps, the rest skipped.
    let hour_ns = 3_600_000_000_000;
    let n = sim.advance_to(hour_ns, &mut out);
    assert_eq!(n, MAX_CATCH_UP_NS / sim.step_ns());
    assert!(
        matches!(out.events[0], SimEvent::Skipped { ns } if ns >= hour_ns - MAX_CATCH_UP_NS - 1_000_000)
    );
    assert!(sim.now_ns() <= hour_ns && sim.now_ns() + sim.step_ns() > hour_ns);
    // Sensors resume on schedule, with no burst of stale readings.
    assert!(out.truth.len() as u64 <= MAX_CATCH_UP_NS / 1_000_000 + 1);
}

proptest::proptest! {
    #[test]
    fn any_commands_keep_the_state_finite(
        commands in proptest::collection::vec((-1e9f64..1e9, -1e9f64..1e9, 0u8..3), 1..40),
    ) {
        let mut sim = Simulation::new(&config(1), &robot(), world(), 0);
        let mut out = Recorder::default();
        for (k, (l, r, kind)) in commands.into_iter().enumerate() {
            let k = k as u64;
            let input = match kind {
                0 => WheelInput::Speed(l, r),
                1 => WheelInput::Effort(l, r),
                _ => WheelInput::Speed(f64::NAN, r),
            };
            let _ = sim.command(Command::Wheels(input), k * 20_000_000);
            sim.advance_to((k + 1) * 20_000_000, &mut out);
            let p = sim.pose();
            proptest::prop_assert!(p.x_m.is_finite() && p.y_m.is_finite() && p.theta_rad.is_finite());
        }
    }
}

#[test]
fn the_laser_sees_a_moving_obstacle() {
    let w = world();
    let origin = Point2D { x_m: 2.0, y_m: 2.0 };
    // The mover starts at (5, 2): 3 m ahead, surface at 2.7 m.
    let hit = w.cast(origin, 0.0, 8.0, &w.movers_at(0.0));
    assert!((hit - 2.7).abs() < 1e-9, "{hit}");
    // Two seconds later it has moved 1 m up and out of the beam.
    let miss = w.cast(origin, 0.0, 8.0, &w.movers_at(2.0));
    assert!(
        (miss - 8.0).abs() < 1e-9,
        "wall at x = 10 is 8 m away: {miss}"
    );
}

#[test]
fn a_mover_hitting_the_standing_robot_is_counted_apart() {
    let w = world();
    let mut contact = ContactMonitor::new(0.25);
    let still = strata_interfaces::msg::Twist2D::default();
    let robot = Pose2D {
        x_m: 5.0,
        y_m: 5.0,
        theta_rad: 0.0,
    };
    for k in 0..12_000 {
        let t = k as f64 * 1e-3;
        contact.update(&w, robot, still, &w.movers_at(t));
    }
    assert_eq!(contact.n_collisions, 0);
    assert_eq!(contact.n_collisions_while_stopped, 1, "{contact:?}");
    assert!(contact.min_clearance_m < 0.0);
    assert!(contact.min_mover_clearance_m < 0.0, "the mover's clearance");
    // A robot driving into a wall is a collision of its own.
    let mut drive = ContactMonitor::new(0.25);
    let moving = strata_interfaces::msg::Twist2D {
        v_mps: 0.5,
        omega_radps: 0.0,
    };
    drive.update(
        &w,
        Pose2D {
            x_m: 9.9,
            y_m: 1.0,
            theta_rad: 0.0,
        },
        moving,
        &[],
    );
    assert_eq!(
        (drive.n_collisions, drive.n_collisions_while_stopped),
        (1, 0)
    );
    assert_eq!(drive.min_mover_clearance_m, f64::INFINITY, "no mover there");
    assert_ne!(
        drive.bumper_bits & strata_interfaces::msg::Bumper::FRONT,
        0,
        "front bumper"
    );
}

/// A kidnapping carries the robot the asked distance to an open place and turns it; the
/// encoders do not see it. Against a wall, the drawn direction gives way to one that lands
/// inside the arena; with nowhere open, nothing moves.
#[test]
fn a_kidnapping_carries_the_robot_to_an_open_place_unseen_by_the_encoders() {
    let quiet = Config {
        encoder_noise_ticks: 0.0,
        ..config(1)
    };
    let mut sim = Simulation::new(&quiet, &robot(), world(), 0);
    let mut out = Recorder::default();
    advance(&mut sim, 100_000_000, &mut out);
    let ticks = *out.ticks.last().unwrap();
    let (from, to) = sim.kidnap(2.0, 12_345).expect("an open place");
    assert!(((to.x_m - from.x_m).hypot(to.y_m - from.y_m) - 2.0).abs() < 1e-9);
    let turn = (to.theta_rad - from.theta_rad)
        .sin()
        .atan2((to.theta_rad - from.theta_rad).cos());
    assert!((0.5..=1.5).contains(&turn.abs()), "{turn}");
    let clear = sim.world_for_tests().static_distance(Point2D {
        x_m: to.x_m,
        y_m: to.y_m,
    });
    assert!(clear >= robot().footprint_radius_m + 0.4, "{clear}");
    advance(&mut sim, 200_000_000, &mut out);
    assert_eq!(
        *out.ticks.last().unwrap(),
        ticks,
        "standing: the encoders read the same"
    );
    assert_eq!(sim.pose(), to);

    // At (0.8, 5) beside the west wall, every westward direction lands outside.
    let mut near_wall = config(1);
    near_wall.start_x_m = 0.8;
    let mut sim = Simulation::new(&near_wall, &robot(), world(), 0);
    let west = 1800; // seed % 3600 = 1800: 180°
    let (_, to) = sim.kidnap(1.5, west).expect("another direction");
    assert!(to.x_m > 0.65 && to.x_m < 9.35, "{to:?}");

    // A room too small for the robot to land anywhere 3 m away.
    let mut tiny = World::open_space();
    tiny.arena = Some(Arena {
        width_m: 2.0,
        height_m: 2.0,
    });
    let mut small = config(1);
    (small.start_x_m, small.start_y_m) = (1.0, 1.0);
    let mut sim = Simulation::new(&small, &robot(), tiny, 0);
    assert_eq!(sim.kidnap(3.0, 7), None);
    assert_eq!((sim.pose().x_m, sim.pose().y_m), (1.0, 1.0));
}
