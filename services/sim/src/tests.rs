//! Whole-simulator properties: determinism and the laser seeing moving obstacles.

use rand::SeedableRng;
use strata_core::robot::MountPose;
use strata_interfaces::msg::{LaserScan, Point2D, Pose2D};

use crate::plant::{DiffDriveGeometry, DiffDrivePlant, Motor, WheelInput};
use crate::sensors::{ContactMonitor, Encoders, LaserConfig, Localization};
use strata_core::world::{Arena, Mover, World};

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
    });
    w
}

/// Everything a run observed: true poses, encoder counts, pose estimates, laser ranges.
type Observed = (Vec<Pose2D>, Vec<(i64, i64)>, Vec<Pose2D>, Vec<f32>);

/// Runs 3 s of physics and sensing with a fixed command sequence.
fn run(seed: u64) -> Observed {
    let w = world();
    let mut plant = DiffDrivePlant::new(
        DiffDriveGeometry {
            left_radius_m: 0.05,
            right_radius_m: 0.0502,
            wheelbase_m: 0.35,
        },
        Motor {
            no_load_speed_radps: 30.0,
            time_constant_s: 0.05,
        },
        Pose2D {
            x_m: 2.0,
            y_m: 5.0,
            theta_rad: 0.0,
        },
    );
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut enc = Encoders::new(4096, 0.5);
    let loc = Localization::default();
    let laser = LaserConfig::default();
    let mut contact = ContactMonitor::new(0.25);
    let (mut poses, mut ticks, mut estimates, mut ranges) = (vec![], vec![], vec![], vec![]);
    for k in 0..3000 {
        let input = if k < 1500 {
            WheelInput::Effort(0.4, 0.45)
        } else {
            WheelInput::Speed(8.0, 6.0)
        };
        plant.step(input, 1e-3);
        let t = k as f64 * 1e-3;
        let dynamic = w.movers_at(t);
        contact.update(&w, plant.pose(), plant.twist(), &dynamic);
        poses.push(plant.pose());
        if k % 5 == 0 {
            ticks.push(enc.read(plant.wheel_angles(), &mut rng));
        }
        if k % 50 == 0 {
            estimates.push(loc.estimate(plant.pose(), &mut rng));
        }
        if k % 100 == 0 {
            let mut scan = LaserScan::default();
            laser.scan(
                &w,
                plant.pose(),
                MountPose {
                    x_m: 0.1,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                &dynamic,
                &mut rng,
                &mut scan,
            );
            ranges.extend_from_slice(scan.ranges_m.as_slice().unwrap());
        }
    }
    (poses, ticks, estimates, ranges)
}

#[test]
fn same_seed_and_commands_give_the_same_trajectory_and_readings() {
    let a = run(7);
    let b = run(7);
    assert_eq!(a, b);
    let c = run(8);
    assert_eq!(a.0, c.0, "the physics does not depend on the noise seed");
    assert_ne!(a.1, c.1, "the noise does");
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
    assert_ne!(
        drive.bumper_bits & strata_interfaces::msg::Bumper::FRONT,
        0,
        "front bumper"
    );
}
