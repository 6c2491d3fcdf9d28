//! The localization tier in the loop: the default mission, whose simulator gives no pose,
//! navigated on what the localizer makes of odometry and laser alone.

use std::time::Duration;

use strata_interfaces::catalogue::{HEALTH, POSE};
use strata_interfaces::msg::SupervisedState;
use strata_runtime::clock::wait_until;
use strata_runtime::iox::IoxConfig;
use strata_runtime::{Clock, Node};

use crate::harness::*;

/// The default deployment as shipped: the simulator gives no pose, a `localization` process
/// estimates it.
fn localized_robot(dir: &TempDir) -> std::path::PathBuf {
    let text = deploy_manifest("robot");
    assert!(
        text.contains("pose_source = \"none\""),
        "the default manifest localizes"
    );
    let path = dir.0.join("robot.toml");
    std::fs::write(&path, text).expect("write manifest");
    path
}

#[test]
fn the_default_mission_succeeds_on_the_localizers_pose_alone() {
    let _serial = serial();
    let dir = TempDir::new(&unique("loc"));
    let manifest = localized_robot(&dir);
    let prefix = unique("loc");
    let mut child = start_mission_at(&dir, &manifest, &prefix, &[], "3");
    // While the mission runs, `pose` has one publisher: the localizer (the simulator opens no
    // pose port).
    let node = Node::create(
        &format!("it-loc-{}", std::process::id()),
        &IoxConfig::for_prefix(&prefix).expect("prefix"),
        Clock::start(1.0).expect("clock"),
    )
    .expect("node");
    let health = node.subscriber(HEALTH).expect("health");
    let running = wait_until(Duration::from_secs(60), || {
        health.take_latest().ok().flatten().filter(|h| {
            let procs = h.processes.as_slice().unwrap_or(&[]);
            procs
                .iter()
                .any(|p| p.process.as_str() == Ok("localization"))
                && procs
                    .iter()
                    .all(|p| p.state.get() == Ok(SupervisedState::Running))
        })
    });
    assert!(running.is_some(), "deployment up; log:\n{}", log_of(&dir));
    assert_eq!(node.publisher_count(POSE).expect("pose service"), 1);
    drop(health);
    drop(node);
    // The localizer's status, latched: how sure it is and its map → odom correction.
    let status = echo_one(
        "localization_status",
        &prefix,
        "10",
        "the localizer's status",
    );
    assert_eq!(status["method"], "mcl", "{status}");
    assert!(status["particles"].as_u64().unwrap() >= 500, "{status}");
    assert!(status["map_to_odom"]["x_m"].is_number(), "{status}");
    // An initial pose off the map or inside a shelf is refused by name; the mission goes on.
    for (x, y) in [("40", "3"), ("4.5", "2.4")] {
        let out = strata(
            &["localize", "set-pose", "--prefix", &prefix, x, y, "0"],
            None,
        );
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && said.contains("refused"),
            "({x}, {y}): {said}"
        );
    }

    let status = wait_exit(&mut child, Duration::from_secs(300));
    let summary = summary_of(&dir);
    assert!(
        status.is_some_and(|s| s.success()),
        "{summary}\n{}",
        log_of(&dir)
    );
    assert_eq!(summary["collisions"], 0, "{summary}");
    // Judged against the ground truth at each estimate's stamp.
    let e = &summary["pose_error"];
    assert!(e["samples"].as_u64().unwrap() > 1000, "{e}");
    let rmse = e["position_rmse_m"].as_f64().unwrap();
    let max = e["position_max_m"].as_f64().unwrap();
    let heading = e["heading_rmse_deg"].as_f64().unwrap();
    assert!(rmse <= 0.06 && max <= 0.2 && heading <= 1.0, "{e}");
    assert!(
        strata_runtime::iox::shm_files(&prefix).is_empty(),
        "{prefix} left shared memory"
    );
}

/// `strata check` refuses what would break localization before anything starts: an oracle pose
/// beside a localizer, bad filter parameters, unknown keys. (An initial pose inside an obstacle
/// is refused when the localizer loads its map: `localizer::tests`.)
#[test]
fn check_refuses_two_pose_publishers_and_bad_localizer_settings_by_name() {
    let dir = TempDir::new(&unique("locbad"));
    let good = std::fs::read_to_string(localized_robot(&dir)).unwrap();
    let check = |text: &str| {
        let path = dir.0.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = strata(&["check", path.to_str().unwrap()], None);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    assert_eq!(check(&good).0, Some(0), "{}", check(&good).1);
    let (code, err) = check(&good.replace("pose_source = \"none\"", "pose_source = \"oracle\""));
    assert_eq!(code, Some(1));
    assert!(
        err.contains("pose_source") && err.contains("pose has one publisher"),
        "{err}"
    );
    let (code, err) = check(&good.replace("sigma_hit = 0.05", "sigma_hit = -1.0"));
    assert_eq!(code, Some(1));
    assert!(err.contains("mcl.sigma_hit"), "{err}");
    // An unknown key in the filter's table.
    let (code, err) =
        check(&good.replace("update_min_a = 0.1 }", "update_min_a = 0.1, beams = 3 }"));
    assert_eq!(code, Some(1));
    assert!(err.contains("beams"), "{err}");
    // The line EKF: its table checked too, and the method named as the manifest spells it.
    const POSE: &str = "initial_pose = { x_m = 1.0, y_m = 1.0, theta_rad = 0.0 }\n";
    assert!(good.contains(POSE));
    let ekf = good.replace(POSE, &format!("{POSE}method = \"ekf_lines\"\n"));
    assert_eq!(check(&ekf).0, Some(0), "{}", check(&ekf).1);
    let (code, err) = check(&ekf.replace(
        "method = \"ekf_lines\"\n",
        "method = \"ekf_lines\"\nekf_lines = { min_overlap = 2.0 }\n",
    ));
    assert_eq!(code, Some(1));
    assert!(err.contains("ekf_lines.min_overlap"), "{err}");
    let (code, err) = check(&good.replace(POSE, &format!("{POSE}method = \"ekf\"\n")));
    assert_eq!(code, Some(1));
    assert!(err.contains("ekf_lines"), "{err}");
}

/// The root mean square of `key` over estimate lines.
fn rms_of(lines: &[serde_json::Value], key: &str) -> f64 {
    let values: Vec<f64> = lines.iter().filter_map(|l| l[key].as_f64()).collect();
    assert!(!values.is_empty(), "no {key} in the estimates");
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// Monte Carlo localization's settings for these logs, one for both: they hold one scan every
/// 0.2–4 m, so the odometry model's noise is far lower than Nav2's 0.2 and the likelihood field
/// sharper than its 0.2 m (each scan must pin the pose by itself), and augmented MCL's random
/// particles are off (on maps this large, one lands on a plausible wrong place and takes the estimate;
/// see the note in docs/localization.md).
const SPARSE_LOG_MCL: &str = "alpha1 = 0.02, alpha2 = 0.02, alpha3 = 0.02, alpha4 = 0.02, \
    recovery_alpha_fast = 0.0, recovery_alpha_slow = 0.0, laser_max_beams = 180, sigma_hit = 0.05, \
    min_particles = 2000, max_particles = 5000";

/// Two real corrected Carmen logs (Radish: Freiburg building 101, Örebro): each builds its map
/// from the log's poses — the FLASER spacing chosen by the beam count gives the sharper map
/// (more beams end on a wall cell) — then localizes with `mcl` on odometry made from those
/// poses with a seeded 1–3 % scale error in translation and rotation plus noise: at most a
/// fifth of the odometry's RMSE and RMSE ≤ 0.10 m on both.
#[test]
#[ignore = "needs STRATA_REFERENCE_DATA"]
fn reference_real_carmen_logs_are_mapped_and_localized_on_corrupted_odometry() {
    let _serial = serial();
    let dir = TempDir::new(&unique("carmen"));
    let carmen = reference_data("carmen");
    for (name, other, bound) in [
        ("freiburg-101-corrected.log.gz", "inclusive", 0.10),
        ("orebro-corrected.log.gz", "from-start", 0.10),
    ] {
        let log = carmen.join(name);
        let log = log.to_str().unwrap();
        let stem = name.split('-').next().unwrap();
        let map_with = |spacing: &str| {
            let out = dir.0.join(format!("{stem}-{spacing}.yaml"));
            let built = strata_json(&[
                "map",
                "from-log",
                "--log",
                log,
                "--resolution",
                "0.05",
                "--flaser-spacing",
                spacing,
                "--out",
                out.to_str().unwrap(),
                "--json",
            ]);
            (out, built)
        };
        let (map, sharp) = map_with("auto");
        let (_, smeared) = map_with(other);
        let hits = |v: &serde_json::Value| v["hits"].as_u64().unwrap();
        assert!(
            hits(&sharp) > hits(&smeared),
            "{name}: by count {sharp}, {other} {smeared}"
        );
        let lines = strata_json_lines(&[
            "localize",
            "run",
            "--map",
            map.to_str().unwrap(),
            "--log",
            log,
            "--truth-from-log",
            "--initial-pose-from-log",
            "--perturb-odometry",
            "1",
            "--mcl",
            SPARSE_LOG_MCL,
            "--json",
        ]);
        assert!(lines.len() > 200, "{name}: {} estimates", lines.len());
        let (rmse, odom) = (rms_of(&lines, "error_m"), rms_of(&lines, "odom_error_m"));
        eprintln!("{name}: RMSE {rmse:.3} m, odometry alone {odom:.3} m");
        assert!(rmse <= bound, "{name}: RMSE {rmse} m");
        assert!(
            rmse <= odom / 5.0,
            "{name}: RMSE {rmse} m, odometry {odom} m"
        );
        for l in &lines {
            for key in ["stamp_s", "x_m", "y_m", "theta_rad"] {
                assert!(l[key].is_number(), "{l}");
            }
            assert!(l["state"].is_string(), "{l}");
        }
    }
}

/// A building-sized grid map (1600 × 800 cells at 0.05 m: 80 × 40 m, about Freiburg 101's size,
/// five times what the `map` topic held before): the planner publishes it whole, the localizer
/// localizes on it and the mission plans and drives across it.
#[test]
fn a_building_sized_map_publishes_localizes_and_plans() {
    let _serial = serial();
    let dir = TempDir::new(&unique("bigmap"));
    let (w, h) = (1600usize, 800usize);
    let mut rows = vec![vec![b'.'; w]; h];
    // Walls around the map, and a block and a shelf near the start for the laser to see. Cell
    // (c, r) of the file covers x ∈ [0.05 c, 0.05 (c + 1)), y from the top (file row 0 at
    // y = 40 m).
    let mut wall = |x0: f64, y0: f64, x1: f64, y1: f64| {
        let (c0, c1) = ((x0 / 0.05) as usize, (x1 / 0.05) as usize);
        let (r0, r1) = ((y0 / 0.05) as usize, (y1 / 0.05) as usize);
        for r in r0..r1.min(h) {
            rows[h - 1 - r][c0..c1.min(w)].fill(b'@');
        }
    };
    wall(0.0, 0.0, 80.0, 0.1);
    wall(0.0, 39.9, 80.0, 40.0);
    wall(0.0, 0.0, 0.1, 40.0);
    wall(79.9, 0.0, 80.0, 40.0);
    wall(5.0, 3.5, 6.0, 5.5);
    wall(2.0, 7.0, 12.0, 7.3);
    wall(9.0, 0.0, 9.3, 2.0);
    let mut text = format!("type octile\nheight {h}\nwidth {w}\nmap\n");
    for r in &rows {
        text.push_str(std::str::from_utf8(r).unwrap());
        text.push('\n');
    }
    std::fs::write(dir.0.join("big.map"), text).unwrap();
    let world = dir.0.join("big.toml");
    std::fs::write(
        &world,
        "[grid_map]\nfile = \"big.map\"\nresolution_m = 0.05\n",
    )
    .unwrap();
    let deploy_world = std::fs::canonicalize(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/worlds/default.toml"
    ))
    .unwrap();
    let text = deploy_manifest("robot")
        .replace(
            &format!("\"{}\"", deploy_world.display()),
            &format!("\"{}\"", world.display()),
        )
        .replace("start_x_m = 1.0", "start_x_m = 2.0")
        .replace("start_y_m = 1.0", "start_y_m = 2.0")
        .replace(
            "initial_pose = { x_m = 1.0, y_m = 1.0, theta_rad = 0.0 }",
            "initial_pose = { x_m = 2.0, y_m = 2.0, theta_rad = 0.0 }",
        );
    let start = text.find("goals = [").expect("goals");
    let end = start + text[start..].find(']').expect("end of goals") + 1;
    let text = format!(
        "{}goals = [{{ x_m = 11.0, y_m = 4.0 }}, {{ x_m = 3.0, y_m = 5.0 }}]{}",
        &text[..start],
        &text[end..]
    );
    assert!(
        !text.contains("default.toml\""),
        "every tier on the big map"
    );
    let manifest = dir.0.join("big.toml.manifest.toml");
    std::fs::write(&manifest, &text).unwrap();
    let prefix = unique("bigmap");
    let mut child = start_mission_at(&dir, &manifest, &prefix, &[], "2");
    // The planner's map, whole, on the `map` topic.
    let map = echo_one("map", &prefix, "60", &log_of(&dir));
    assert_eq!(map["header"]["width_cells"], 1600, "{map}");
    assert_eq!(map["header"]["height_cells"], 800, "{map}");
    assert_eq!(map["payload_bytes"], 1600 * 800, "{map}");
    let status = wait_exit(&mut child, Duration::from_secs(400));
    let summary = summary_of(&dir);
    assert!(
        status.is_some_and(|s| s.success()),
        "{summary}\n{}",
        log_of(&dir)
    );
    assert_eq!(summary["collisions"], 0, "{summary}");
    let e = &summary["pose_error"];
    assert!(e["position_rmse_m"].as_f64().unwrap() <= 0.1, "{e}");
    assert!(
        strata_runtime::iox::shm_files(&prefix).is_empty(),
        "{prefix} left shared memory"
    );
}

/// `strata localize set-pose` on a running deployment: the localizer takes the pose, starts
/// again around it (`initializing`; the robot holds) and is localized again; a goal sent after
/// it succeeds.
#[test]
fn a_pose_set_from_the_cli_is_taken_and_the_robot_localizes_again() {
    let _serial = serial();
    let dir = TempDir::new(&unique("setpose"));
    let text = deploy_manifest("arena");
    let start = text.find("goals = [").expect("goals");
    let end = start + text[start..].find(']').expect("end of goals") + 1;
    let text = format!("{}goals = []{}", &text[..start], &text[end..]);
    let manifest = dir.0.join("arena.toml");
    std::fs::write(&manifest, text).unwrap();
    let prefix = unique("setpose");
    let mut child = start_mission_at(&dir, &manifest, &prefix, &[], "2");
    let state = |want: &str| {
        wait_until(Duration::from_secs(30), || {
            let s = echo_one("localization_status", &prefix, "5", &log_of(&dir));
            (s["state"] == want).then_some(s)
        })
    };
    let first = state("localized").unwrap_or_else(|| panic!("never localized:\n{}", log_of(&dir)));
    assert_eq!(first["poses_set"], 0, "{first}");
    // Where the robot stands (the arena's start), a little unsure.
    let out = strata(
        &[
            "localize",
            "set-pose",
            "--prefix",
            &prefix,
            "1.0",
            "1.0",
            "0.0",
            "--sigma-xy",
            "0.1",
            "--sigma-theta",
            "0.05",
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        log_of(&dir)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("taken"));
    let again =
        state("localized").unwrap_or_else(|| panic!("not localized again:\n{}", log_of(&dir)));
    assert_eq!(again["poses_set"], 1, "{again}");
    let queued = wait_until(Duration::from_secs(30), || {
        let out = strata(&["goal", "--prefix", &prefix, "4.9", "3.0"], None);
        out.status.success().then_some(out)
    });
    assert!(
        queued.is_some(),
        "goal never acknowledged:\n{}",
        log_of(&dir)
    );
    let status = wait_exit(&mut child, Duration::from_secs(200));
    let summary = summary_of(&dir);
    assert!(
        status.is_some_and(|s| s.success()),
        "{summary}\n{}",
        log_of(&dir)
    );
    assert_eq!(summary["collisions"], 0, "{summary}");
    assert!(
        strata_runtime::iox::shm_files(&prefix).is_empty(),
        "{prefix} left shared memory"
    );
}

/// `strata bench localization` runs a whole mission with the localizer in the loop and reports
/// its errors against the ground truth, and the filter's CPU per update on its recording.
/// The bench with the line EKF in the loop: a mission on the arena, a global localization from
/// a seeded free start (no initial pose), the EKF's CPU per update, and MCL's particle count
/// over a replay of the mission: many while it searches, fewer once converged, more again
/// after the replay's odometry jump.
#[test]
fn bench_localization_reports_a_missions_errors_and_the_filters_cpu() {
    let _serial = serial();
    let arena = std::fs::canonicalize(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/arena.toml"
    ))
    .unwrap();
    let listing = |dir: &std::path::Path| {
        let mut names: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.file_name())
            .collect();
        names.sort();
        names
    };
    let before = listing(arena.parent().unwrap());
    let report = strata_json(&[
        "bench",
        "localization",
        "--manifest",
        arena.to_str().unwrap(),
        "--method",
        "ekf_lines",
        "--seeds",
        "1",
        "--no-oracle",
        "--global-starts",
        "1",
        "--time-scale",
        "3",
        "--json",
    ]);
    let runs = report["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "{report}");
    assert_eq!(runs[0]["world"], "arena", "{report}");
    assert_eq!(runs[0]["pose"], "ekf_lines", "{report}");
    assert_eq!(runs[0]["success"], true, "{report}");
    assert!(
        runs[0]["position_rmse_m"].as_f64().unwrap() <= 0.05,
        "{report}"
    );
    let cpu = &report["cpu"][0];
    assert_eq!(cpu["method"], "ekf_lines", "{report}");
    assert!(cpu["updates"].as_u64().unwrap() > 20, "{report}");
    let global = &report["global"][0];
    assert!(
        global["converged_s"].as_f64().is_some_and(|t| t <= 10.0),
        "converged within 10 s: {global}"
    );
    let counts: Vec<u64> = report["particles_over_time"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["particles"].as_u64().unwrap())
        .collect();
    let half = counts.len() / 2;
    assert!(half > 5, "{counts:?}");
    let settled = counts[half - 2];
    assert!(counts[0] > settled, "fewer once converged: {counts:?}");
    assert!(
        counts[half..].iter().any(|&n| n > settled),
        "more after the jump: {counts:?}"
    );
    // The manifests it derived went to a folder of its own, never beside the arena's.
    assert_eq!(listing(arena.parent().unwrap()), before);
}
