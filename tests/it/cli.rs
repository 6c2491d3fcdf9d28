//! The `strata` command's other subcommands: check, status, topic, bench ipc.

use std::path::Path;
use std::time::Duration;

use crate::harness::*;

fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

#[test]
fn every_shipped_manifest_checks() {
    let deploy = repo_root().join("deploy");
    let mut n = 0;
    for entry in std::fs::read_dir(&deploy).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let out = strata(&["check", path.to_str().unwrap()], None);
            assert!(
                out.status.success(),
                "{}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            n += 1;
        }
    }
    assert!(n >= 1, "deploy/ holds manifests");
}

/// The shipped systemd unit is a notify service with a watchdog and no private /tmp, and
/// `systemd-analyze verify` accepts it (with this build's binary and checkout put in).
#[test]
fn the_systemd_unit_is_a_notify_service_systemd_accepts() {
    let unit = std::fs::read_to_string(repo_root().join("deploy/strata.service")).unwrap();
    let keys: Vec<&str> = unit
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains('='))
        .collect();
    for want in [
        "Type=notify",
        "NotifyAccess=main",
        "PrivateTmp=no",
        "RemoveIPC=no",
    ] {
        assert!(keys.contains(&want), "the unit sets {want}");
    }
    assert!(keys.iter().any(|k| k.starts_with("WatchdogSec=")));
    let Ok(analyze) = which("systemd-analyze") else {
        // Only where systemd is installed; the unit's keys are checked above either way.
        eprintln!("systemd-analyze not installed: unit not verified");
        return;
    };
    let root = std::fs::canonicalize(repo_root()).unwrap();
    let local = unit
        .replace("/usr/local/bin/strata", STRATA)
        .replace("/opt/strata", root.to_str().unwrap())
        .replace("User=strata", "");
    let dir = TempDir::new(&unique("unit"));
    let path = dir.0.join("strata.service");
    std::fs::write(&path, local).unwrap();
    let out = std::process::Command::new(analyze)
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !stderr.contains("strata.service:"),
        "systemd-analyze verify: {}{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
}

fn which(tool: &str) -> Result<std::path::PathBuf, ()> {
    std::env::var_os("PATH")
        .and_then(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join(tool))
                .find(|p| p.is_file())
        })
        .ok_or(())
}

#[track_caller]
fn check_rejects(text: &str, expected: &[&str]) {
    let dir = TempDir::new(&unique("check"));
    let path = dir.0.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let out = strata(&["check", path.to_str().unwrap()], None);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    for part in expected {
        assert!(err.contains(part), "expected `{part}` in: {err}");
    }
}

#[test]
fn check_refuses_a_planner_keeping_less_than_behaviors_margin_where_there_is_room() {
    let robot = deploy_manifest("robot");
    // Behaviors keep 0.12 m; the planner's smoothing keeps 0.15 m beyond the footprint.
    let bad = robot.replace("safety_margin_m = 0.12", "safety_margin_m = 0.2");
    assert_ne!(bad, robot);
    check_rejects(
        &bad,
        &[
            "bad.toml",
            "smoothing_clearance_m",
            "smaller than behaviors' safety_margin_m 0.2",
        ],
    );
}

#[test]
fn check_refuses_bad_replanning_rules_and_the_old_place_for_them() {
    let robot = deploy_manifest("robot");
    let bad = robot.replace("nominal_speed_mps = 0.5", "nominal_speed_mps = 0.0");
    assert_ne!(bad, robot);
    check_rejects(
        &bad,
        &[
            "bad.toml",
            "supervisor.replan",
            "nominal_speed_mps must be greater than 0",
        ],
    );
    // The rules are the supervisor's now: in the executive's config they are an unknown key.
    let old = robot.replace("goals = [", "replan = { deviation_m = 2.0 }\ngoals = [");
    check_rejects(&old, &["bad.toml", "unknown field `replan`"]);
}

#[test]
fn check_refuses_worlds_and_rates_that_would_crash_or_hang_the_processes() {
    // A 1e9 m arena rasterises to 4e20 cells: refused at check time, naming the setting.
    let dir = TempDir::new(&unique("huge"));
    let world = dir.0.join("huge.toml");
    std::fs::write(&world, "[arena]\nwidth_m = 1e9\nheight_m = 1e9\n").unwrap();
    let default_world = repo_root().join("deploy/worlds/default.toml");
    let default_world = std::fs::canonicalize(default_world).unwrap();
    let robot = deploy_manifest("robot");
    assert!(robot.contains(default_world.to_str().unwrap()));
    let huge = robot.replace(default_world.to_str().unwrap(), world.to_str().unwrap());
    check_rejects(
        &huge,
        &[
            "bad.toml:",
            "huge.toml is too large",
            "at most 16777216",
            "resolution_m",
        ],
    );
    // A physics rate of 1e12 Hz would be a step of 0 ns.
    check_rejects(
        &robot.replace("physics_hz = 1000.0", "physics_hz = 1e12"),
        &["bad.toml:", "physics_hz must be between 100 and 200000"],
    );
}

#[test]
fn check_refuses_mission_goals_off_the_map_or_inside_an_obstacle() {
    let robot = deploy_manifest("robot");
    let goal = "{ x_m = 8.6, y_m = 6.8 }";
    assert!(robot.contains(goal));
    check_rejects(
        &robot.replace(goal, "{ x_m = 1e12, y_m = 6.8 }"),
        &[
            "bad.toml:",
            ".goals[1]",
            "goal 2 at (1000000000000, 6.8) is outside the map",
            "default.toml",
        ],
    );
    // Inside the shelf from (2.5, 2.0) to (6.5, 2.8).
    check_rejects(
        &robot.replace(goal, "{ x_m = 4.5, y_m = 2.4 }"),
        &[".goals[1]", "goal 2 at (4.5, 2.4) is inside an obstacle"],
    );
}

#[test]
fn check_refuses_an_unknown_planner_or_avoidance_and_lists_the_known_ones() {
    let robot = deploy_manifest("robot");
    check_rejects(
        &robot.replace("avoidance = \"dwa\"", "avoidance = \"vfh+\""),
        &[
            "bad.toml:",
            ".avoidance",
            "unknown variant `vfh+`",
            "`dwa`, `vfh`, `potential`, `bug2`",
        ],
    );
    check_rejects(
        &robot.replace("planner = \"a_star\"", "planner = \"rrt\""),
        &[
            "bad.toml:",
            ".planner",
            "unknown variant `rrt`",
            "`a_star`, `nf1`, `theta_star`, `visibility_graph`, `voronoi`",
        ],
    );
}

#[test]
fn check_names_file_line_and_key() {
    let good = manifest_text("c", "c_", 1.0, "", SIM_AND_TELEOP);
    check_rejects(
        &good.replace("speed_mps = 0.4", "speed_mps = 0.4\ntop_speed = 1"),
        &[
            "bad.toml:",
            "process[1].config",
            "unknown field `top_speed`",
        ],
    );
    check_rejects(
        &good.replace("service = \"teleop\"", "service = \"teleport\""),
        &[
            "bad.toml:",
            "process[1].service",
            "unknown service `teleport`",
        ],
    );
    check_rejects(
        &good.replace("depends_on = [\"sim\"]", "depends_on = [\"simulator\"]"),
        &[
            "bad.toml:",
            "process[1].depends_on",
            "unknown process `simulator`",
        ],
    );
    check_rejects(
        &good.replace("speed_mps = 0.4", "speed_mps = -1.0"),
        &["bad.toml:", "process[1].config", "speed_mps must be"],
    );
    check_rejects("[deployment\n", &["bad.toml:1"]);
    check_rejects(
        &good.replace("wheelbase_m = 0.35", "wheelbase_m = \"wide\""),
        &["robot.wheelbase_m", "invalid type"],
    );
}

#[test]
fn status_and_topic_tools_see_a_running_deployment() {
    let _serial = serial();
    let mut d = Deployment::start("tools", 1.0, "", SIM_AND_TELEOP);
    d.wait_running(Duration::from_secs(30));
    let manifest = d.manifest.to_str().unwrap().to_string();

    let out = strata(&["status", "--manifest", &manifest], None);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("sim") && text.contains("teleop") && text.contains("running"),
        "{text}"
    );

    let out = strata(&["topic", "list", "--prefix", &d.prefix], None);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("cmd_vel") && text.contains("strata/VelocityCommand/v1"),
        "{text}"
    );

    let out = strata(
        &[
            "topic",
            "echo",
            "cmd_vel",
            "--prefix",
            &d.prefix,
            "-n",
            "3",
            "--timeout-s",
            "10",
        ],
        None,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(lines[0]["twist"]["v_mps"].is_number());

    let out = strata(
        &[
            "topic",
            "hz",
            "pose",
            "--prefix",
            &d.prefix,
            "--window-s",
            "1",
            "--json",
        ],
        None,
    );
    let rate: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let hz = rate["deployment_hz"].as_f64().unwrap();
    assert!(
        (hz - 20.0).abs() < 2.0,
        "pose is published at 20 Hz: {rate}"
    );

    let out = strata(
        &["topic", "echo", "no_such_topic", "--prefix", &d.prefix],
        None,
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown topic `no_such_topic`"));

    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn status_without_a_deployment_says_so() {
    let prefix = unique("none");
    let out = strata(&["status", "--prefix", &prefix], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is the deployment running?"));
    // An echo that finds nothing leaves nothing behind either.
    let out = strata(
        &[
            "topic",
            "echo",
            "odom",
            "--prefix",
            &prefix,
            "--timeout-s",
            "0.2",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(strata_runtime::iox::shm_files(&prefix).is_empty());
    assert!(!std::path::Path::new(strata_runtime::iox::ROOT_BASE)
        .join(&prefix)
        .exists());
}

#[test]
fn bench_ipc_measures_every_transport() {
    let _serial = serial();
    let rows = strata_json_lines(&[
        "bench",
        "ipc",
        "--sizes",
        "8,65536",
        "--rounds",
        "1",
        "--samples",
        "20",
        "--warmup",
        "5",
        "--json",
    ]);
    assert_eq!(rows.len(), 8, "{rows:?}");
    for transport in ["strata", "iceoryx2", "zenoh-tcp", "uds"] {
        for size in [8, 65536] {
            let row = rows
                .iter()
                .find(|r| r["transport"] == transport && r["payload_bytes"] == size)
                .unwrap_or_else(|| panic!("no row for {transport} {size}"));
            assert_eq!(row["samples"], 20);
            let (p50, p99) = (
                row["p50_us"].as_f64().unwrap(),
                row["p99_us"].as_f64().unwrap(),
            );
            assert!(p50 > 0.0 && p99 >= p50, "{row}");
            // A ping-pong on one machine: well under 50 ms at the median, and a p99 not a
            // stall (a lost wake-up shows as a timeout-sized figure).
            assert!(p50 < 50_000.0 && p99 < 1_000_000.0, "{row}");
        }
    }
}

#[test]
fn bench_motion_reports_the_control_period() {
    let _serial = serial();
    let manifest = repo_root().join("deploy/robot.toml");
    let v = strata_json(&[
        "bench",
        "motion",
        "--manifest",
        manifest.to_str().unwrap(),
        "--seconds",
        "1",
        "--json",
    ]);
    assert_eq!(v["rate_hz"], 200.0);
    assert!(v["samples"].as_u64().unwrap() > 50, "{v}");
    let (p50, p99, max) = (
        v["period_p50_ms"].as_f64().unwrap(),
        v["period_p99_ms"].as_f64().unwrap(),
        v["period_max_ms"].as_f64().unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{v}");
    // A 200 Hz loop: the median period is its 5 ms, within a 2x band for the machine's load.
    assert!((2.5..=10.0).contains(&p50), "{v}");
    let overruns = v["overruns"].as_u64().expect("overruns counted");
    assert!(overruns <= v["samples"].as_u64().unwrap(), "{v}");
}

#[test]
fn bench_updown_starts_and_stops_a_deployment_and_leaves_nothing_behind() {
    let _serial = serial();
    let manifest = repo_root().join("deploy/robot.toml");
    let bad = strata(&["bench", "updown", "--cycles", "0"], None);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--cycles must be between 1 and 100000"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let v = strata_json(&[
        "bench",
        "updown",
        "--manifest",
        manifest.to_str().unwrap(),
        "--cycles",
        "3",
        "--json",
    ]);
    assert_eq!(v["cycles"], 3, "{v}");
    assert_eq!(v["processes"], 7, "{v}");
    for leak in [
        "unclean_stops",
        "leaked_processes",
        "leaked_shm_files",
        "leaked_root_dirs",
    ] {
        assert_eq!(v[leak], 0, "{leak}: {v}");
    }
    for phase in ["ready", "stop", "cycle"] {
        let (p50, p99) = (
            v[phase]["p50_ms"].as_f64().unwrap(),
            v[phase]["p99_ms"].as_f64().unwrap(),
        );
        assert!(p50 > 0.0 && p99 >= p50, "{phase}: {v}");
        // Seven processes up (or down) in seconds, not a timeout's worth.
        assert!(p99 < 20_000.0, "{phase}: {v}");
    }
}

#[test]
fn bench_paths_times_every_planner_on_a_world() {
    let _serial = serial();
    let world = repo_root().join("deploy/worlds/arena.toml");
    let out = strata(
        &[
            "bench",
            "paths",
            "--world",
            world.to_str().unwrap(),
            "--queries",
            "12",
            "--json",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    let names: Vec<&str> = lines
        .iter()
        .map(|v| v["planner"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["a_star", "nf1", "theta_star", "voronoi", "visibility_graph"]
    );
    // The Voronoi roadmap keeps more clearance than the grid searches (Theta*, any-angle with
    // clearance costs, comes close to it on this world and beats it by 0.02-0.04 m).
    let clearance = |name: &str| {
        lines.iter().find(|v| v["planner"] == name).unwrap()["mean_clearance_m"]
            .as_f64()
            .unwrap()
    };
    for other in ["a_star", "nf1"] {
        assert!(
            clearance("voronoi") > clearance(other),
            "voronoi {} against {other} {}",
            clearance("voronoi"),
            clearance(other)
        );
    }
    for v in &lines {
        assert_eq!(v["queries"], 12);
        let (p50, p99) = (v["p50_us"].as_f64().unwrap(), v["p99_us"].as_f64().unwrap());
        assert!(p50 > 0.0 && p50 <= p99, "{v}");
        assert!(v["found"].as_u64().unwrap() > 0, "{v}");
        assert!(v["mean_length_m"].as_f64().unwrap() > 1.0, "{v}");
    }
    // A grid world (Moving AI's format, 1 m cells) has no shapes: no visibility graph (the four
    // grid planners).
    let map = generated_map("rooms512-32-0.map");
    let out = strata(
        &[
            "bench",
            "paths",
            "--world",
            map.to_str().unwrap(),
            "--queries",
            "3",
            "--resolution-m",
            "1.0",
            "--json",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 4);
}
