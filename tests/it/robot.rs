//! The simulated robot and motion control as processes: driving, the driver watchdog when
//! motion control dies, the protective stop, and the emergency stop.

use std::time::Duration;

use strata_interfaces::msg::SupervisedState;

use crate::harness::*;

const UP: Duration = Duration::from_secs(30);

fn stack(world: &str, sim_extra: &str, teleop: &str) -> String {
    format!(
        r#"
[[process]]
name = "sim"
service = "sim"
[process.config]
{world}
start_x_m = 1.0
start_y_m = 1.0
command_timeout_ms = 250
{sim_extra}

[[process]]
name = "motion"
service = "motion"
depends_on = ["sim"]
[process.config]
cmd_timeout_ms = 300

[[process]]
name = "teleop"
service = "teleop"
depends_on = ["motion"]
[process.config]
{teleop}
"#
    )
}

fn world_file(dir: &std::path::Path, text: &str) -> String {
    std::fs::write(dir.join("world.toml"), text).unwrap();
    "world = \"world.toml\"".to_string()
}

#[test]
fn the_stack_drives_and_killing_motion_stops_the_robot_within_the_watchdog() {
    let _serial = serial();
    let mut d = Deployment::start(
        "wdog",
        2.0,
        "restart_delay_ms = 5000",
        &stack("", "", "side_m = 50.0\nspeed_mps = 0.4"),
    );
    let health = d.wait_running(UP);
    let moving = d
        .wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.35)
        .unwrap_or_else(|| panic!("robot never reached speed; log:\n{}", d.log()));
    assert!(moving.pose.x_m > 1.0);
    let motion_pid = process(&health, "motion").pid;
    // The last ground truth before the kill stamps the kill in deployment time.
    let before = d.wait_ground_truth(UP, |_| true).unwrap();
    signal(motion_pid, libc::SIGKILL);
    let stopped = d
        .wait_ground_truth(UP, |gt| {
            gt.twist.v_mps.abs() < 0.01 && gt.twist.omega_radps.abs() < 0.01
        })
        .unwrap_or_else(|| panic!("robot kept moving; log:\n{}", d.log()));
    let took_ms = (stopped.header.stamp_ns - before.header.stamp_ns) as f64 * 1e-6;
    // Watchdog 250 ms + braking from 0.4 m/s with a 50 ms motor + sampling.
    assert!(
        took_ms < 250.0 + 400.0,
        "stopped {took_ms} ms after the kill"
    );
    assert!(
        stopped.watchdog_braking.get().unwrap(),
        "the motor driver's watchdog stopped it: {stopped:?}"
    );
    // The supervisor restarts motion after its delay, and the robot drives on.
    assert!(
        d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.35)
            .is_some(),
        "{}",
        d.log()
    );
    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn the_protective_stop_halts_the_robot_before_a_wall() {
    let _serial = serial();
    let dir = TempDir::new(&unique("wallw"));
    let world = world_file(&dir.0, "[arena]\nwidth_m = 4.0\nheight_m = 2.0\n");
    // Teleop drives straight at the wall 3 m ahead, 0.6 m/s.
    let mut d = Deployment::start(
        "wall",
        2.0,
        "",
        &stack(
            &world.replace(
                "world.toml",
                &dir.0.join("world.toml").display().to_string(),
            ),
            "",
            "side_m = 10.0\nspeed_mps = 0.6",
        ),
    );
    d.wait_running(UP);
    d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.3)
        .expect("moving");
    let halted = d
        .wait_ground_truth(UP, |gt| gt.pose.x_m > 2.5 && gt.twist.v_mps.abs() < 0.01)
        .unwrap_or_else(|| panic!("robot did not stop at the wall; log:\n{}", d.log()));
    assert_eq!(halted.n_collisions, 0, "{halted:?}");
    assert!(!halted.in_collision.get().unwrap());
    assert!(halted.min_clearance_m > 0.0, "{halted:?}");
    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn the_emergency_stop_latches_until_released() {
    let _serial = serial();
    let mut d = Deployment::start(
        "estop",
        2.0,
        "",
        &stack("", "", "side_m = 50.0\nspeed_mps = 0.3"),
    );
    d.wait_running(UP);
    d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.25)
        .expect("moving");
    // Motion control reports the stop it holds on `estop_state` (latched).
    let estop_state = |d: &Deployment| echo_one("estop_state", &d.prefix, "10", &d.log());
    assert_eq!(estop_state(&d)["latched"], false);
    let out = strata(&["estop", "--prefix", &d.prefix], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stopped = d
        .wait_ground_truth(UP, |gt| gt.twist.v_mps.abs() < 0.01)
        .unwrap_or_else(|| panic!("estop did not stop the robot; log:\n{}", d.log()));
    // Latched: teleop keeps commanding, the robot stays put.
    let later = d
        .wait_ground_truth(UP, |gt| {
            gt.header.stamp_ns > stopped.header.stamp_ns + 1_000_000_000
        })
        .unwrap();
    assert!(
        (later.pose.x_m - stopped.pose.x_m).abs() < 0.02,
        "{stopped:?} {later:?}"
    );
    let held = estop_state(&d);
    assert_eq!(
        (held["latched"].as_bool(), held["source"].as_str()),
        (Some(true), Some("cli")),
        "{held}"
    );
    let out = strata(&["estop", "--release", "--prefix", &d.prefix], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.25)
            .is_some(),
        "moves again"
    );
    let h = d.wait_health(UP, |_| true).unwrap();
    assert_eq!(
        process(&h, "motion").state.get(),
        Ok(SupervisedState::Running)
    );
    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn the_car_like_robot_drives_through_motion_control_and_stops_on_the_dead_man() {
    use strata_interfaces::catalogue::{CAR_CMD, GROUND_TRUTH};
    use strata_interfaces::msg::CarCommand;
    use strata_runtime::clock::{wait_until, Stopwatch};
    use strata_runtime::{Clock, Node};

    let _serial = serial();
    let mut d = Deployment::start(
        "car",
        2.0,
        "",
        r#"
[[process]]
name = "sim"
service = "sim"
[process.config]
plant = "car"
car = { axle_distance_m = 0.4, max_steering_rad = 0.5, max_steering_rate_radps = 1.0 }

[[process]]
name = "motion"
service = "motion"
depends_on = ["sim"]
[process.config]
drive = "car"
cmd_timeout_ms = 300
"#,
    );
    d.wait_running(UP);
    let node = Node::create("it-car", &d.iox, Clock::start(1.0).unwrap()).unwrap();
    let cmd = node.publisher(CAR_CMD).unwrap();
    let truth = node.subscriber(GROUND_TRUTH).unwrap();
    let watch = Stopwatch::start();
    let mut last = None;
    while watch.elapsed() < Duration::from_secs(3) {
        // Steer left for the first 0.25 s, then hold the angle.
        let rate = if watch.elapsed() < Duration::from_millis(250) {
            0.8
        } else {
            0.0
        };
        cmd.publish(CarCommand {
            speed_mps: 0.4,
            steering_rate_radps: rate,
            ..Default::default()
        })
        .unwrap();
        if let Some(t) = truth.take_latest().unwrap() {
            last = Some(t);
        }
        strata_runtime::clock::pause(Duration::from_millis(20));
    }
    let moving = last.expect("ground truth");
    assert!(moving.twist.v_mps > 0.3, "{moving:?}");
    assert!(
        moving.pose.theta_rad > 0.3 && moving.pose.y_m > 0.05,
        "turned left: {moving:?}"
    );
    drop(cmd);
    // No more commands: motion's dead-man and the driver watchdog bring it to rest.
    let stopped = wait_until(Duration::from_secs(10), || {
        truth
            .take_latest()
            .ok()
            .flatten()
            .filter(|t| t.twist.v_mps.abs() < 0.01)
    });
    assert!(stopped.is_some(), "car stopped; log:\n{}", d.log());
    drop(truth);
    drop(node);
    assert!(d.stop().success());
    d.assert_clean();
}
