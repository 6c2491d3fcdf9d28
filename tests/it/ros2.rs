//! ROS 2 on the bridge's Zenoh: a peer that is not Strata (`tests/ros2/peer.py`: Python's Zenoh
//! and rosbags' own CDR codec and Jazzy type hashes) reads `deploy/robot-ros2.toml`'s robot the
//! way rmw_zenoh does, and what it decodes is checked against Strata's own topics.

use std::process::{Command, Stdio};
use std::time::Duration;

use strata_runtime::clock::wait_until;

use crate::harness::*;

const UP: Duration = Duration::from_secs(30);

/// The peer's report: every sample it took, decoded by rosbags, and the graph it saw.
fn peer_report(python: &str, endpoint: &str, dir: &TempDir, goal: &str) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/ros2/peer.py");
    let out_path = dir.0.join("peer.json");
    let err_path = dir.0.join("peer.err");
    let mut child = Command::new(python)
        .args([
            script,
            "--connect",
            endpoint,
            "--seconds",
            "5",
            "--goal",
            goal,
        ])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).expect("peer output"))
        .stderr(std::fs::File::create(&err_path).expect("peer errors"))
        .spawn()
        .expect("start the Python peer");
    let status = wait_exit(&mut child, Duration::from_secs(60)).unwrap_or_else(|| {
        let _ = child.kill();
        panic!("the Python peer did not end within 60 s")
    });
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    assert!(status.success(), "the peer failed: {err}");
    let text = std::fs::read_to_string(&out_path).expect("peer report");
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("peer report: {e}: {text}"))
}

/// A ROS 2 range as the peer reported it ("inf" for no return), as an `f32`.
fn ros_range(v: &serde_json::Value) -> Option<f32> {
    match v {
        serde_json::Value::String(s) if s == "inf" => Some(f32::INFINITY),
        v => v.as_f64().map(|r| r as f32),
    }
}

/// Whether Strata's scan `s` becomes exactly the ROS 2 ranges `ros`: the same beams, a beam at
/// or past the range limit as `+inf`.
fn same_scan(s: &serde_json::Value, ros: &[Option<f32>]) -> bool {
    let max = s["range_max_m"].as_f64().unwrap_or(0.0) as f32;
    let Some(ranges) = s["ranges_m"].as_array() else {
        return false;
    };
    ranges.len() == ros.len()
        && ranges.iter().zip(ros).all(|(r, ros)| {
            let r = r.as_f64().map(|r| r as f32);
            match (r, ros) {
                (Some(r), Some(ros)) if r >= max => ros.is_infinite(),
                (Some(r), Some(ros)) => r == *ros,
                _ => false,
            }
        })
}

#[test]
#[ignore = "needs STRATA_ROS2_PYTHON, a Python with eclipse-zenoh and rosbags"]
fn a_ros2_peer_decodes_every_topic_with_rosbags_and_sees_the_robots_graph() {
    let _serial = serial();
    let python = std::env::var("STRATA_ROS2_PYTHON")
        .expect("STRATA_ROS2_PYTHON names a Python with eclipse-zenoh and rosbags");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let prefix = unique("ros2");
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("manifest.toml");
    let text = deploy_manifest("robot-ros2").replace("tcp/127.0.0.1:7447", &endpoint);
    std::fs::write(&manifest, text).expect("manifest");
    let mut d = Deployment::start_manifest_with(dir, manifest, prefix.clone(), &[]);
    d.wait_running(UP);

    // Strata's own scans from shared memory, read while the peer reads ROS 2's.
    let echo = {
        let prefix = prefix.clone();
        strata_runtime::thread::spawn("strata-echo-scan", move || {
            strata(
                &[
                    "topic",
                    "echo",
                    "scan",
                    "--prefix",
                    &prefix,
                    "-n",
                    "70",
                    "--timeout-s",
                    "20",
                ],
                None,
            )
        })
        .expect("echo thread")
    };
    // The goal the peer sends as RViz2's 2D Goal Pose would, taken off the `goal` topic.
    let goals = {
        let prefix = prefix.clone();
        strata_runtime::thread::spawn("strata-echo-goal", move || {
            strata(
                &[
                    "topic",
                    "echo",
                    "goal",
                    "--prefix",
                    &prefix,
                    "-n",
                    "1",
                    "--timeout-s",
                    "30",
                ],
                None,
            )
        })
        .expect("echo thread")
    };
    let report = peer_report(&python, &endpoint, &d.dir, "8.8,1.0,0.5");
    let echo = echo.join().expect("echo thread");
    assert!(echo.status.success(), "{}", d.log());
    let strata_scans: Vec<serde_json::Value> = String::from_utf8_lossy(&echo.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();

    assert_eq!(report["errors"], serde_json::json!([]), "{report}");
    let topics = &report["topics"];
    let wanted = [
        ("/robot1/scan", "sensor_msgs/msg/LaserScan"),
        ("/robot1/odom", "nav_msgs/msg/Odometry"),
        (
            "/robot1/amcl_pose",
            "geometry_msgs/msg/PoseWithCovarianceStamped",
        ),
        ("/robot1/tf", "tf2_msgs/msg/TFMessage"),
        ("/robot1/tf_static", "tf2_msgs/msg/TFMessage"),
        (
            "/robot1/global_costmap/costmap",
            "nav_msgs/msg/OccupancyGrid",
        ),
        ("/robot1/plan", "nav_msgs/msg/Path"),
        ("/robot1/local_plan", "nav_msgs/msg/Path"),
    ];
    for (topic, ty) in wanted {
        let t = &topics[topic];
        assert_eq!(t["type"], ty, "{topic}: {report}");
        // The path comes as it changes: once is enough.
        assert!(t["samples"].as_u64().unwrap_or(0) >= 1, "{topic}: {t}");
        // The hash on the key is the one rosbags computes from the Jazzy definitions.
        assert_eq!(t["hash_on_key"], t["hash_rosbags"], "{topic}");
        let attachments = t["attachments"].as_array().expect("attachments");
        assert!(
            !attachments.is_empty(),
            "{topic}: every sample has rmw_zenoh's attachment"
        );
        let seqs: Vec<i64> = attachments
            .iter()
            .map(|a| a["sequence"].as_i64().unwrap())
            .collect();
        assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{topic}: {seqs:?}");
        let wall = report["wall_unix_ns"].as_i64().unwrap();
        for a in attachments {
            assert_eq!(a["gid_len"], 16);
            let age = wall - a["source_timestamp_ns"].as_i64().unwrap();
            assert!((0..60_000_000_000).contains(&age), "{topic}: {a}");
        }
    }

    // The scan: the laser frame, stamps on the Unix epoch (time scale 1), and the very ranges
    // of one of Strata's own scans, a beam that returned nothing as +inf.
    let scans = topics["/robot1/scan"]["summaries"].as_array().unwrap();
    let wall = report["wall_unix_ns"].as_i64().unwrap();
    for s in scans {
        assert_eq!(s["frame_id"], "laser");
        let age = wall - s["stamp_ns"].as_i64().unwrap();
        assert!((0..60_000_000_000).contains(&age), "stamp {s}");
    }
    let first = &scans[0];
    let ros: Vec<Option<f32>> = first["ranges"]
        .as_array()
        .unwrap()
        .iter()
        .map(ros_range)
        .collect();
    assert!(
        strata_scans.iter().any(|s| same_scan(s, &ros)),
        "no Strata scan of {} has the ROS 2 scan's ranges",
        strata_scans.len()
    );
    let own = &strata_scans[0];
    assert_eq!(
        first["angle_increment"].as_f64().map(|v| v as f32),
        own["angle_increment_rad"].as_f64().map(|v| v as f32)
    );
    assert_eq!(
        first["angle_min"].as_f64().map(|v| v as f32),
        own["angle_min_rad"].as_f64().map(|v| v as f32)
    );

    // Frames as REP 105 names them, the map → odom correction included.
    let chains = topics["/robot1/tf"]["chains"].as_array().unwrap();
    assert!(
        chains.contains(&serde_json::json!([["map", "odom"], ["odom", "base_link"]])),
        "{chains:?}"
    );
    let stat = &topics["/robot1/tf_static"]["summaries"][0];
    assert_eq!(stat["chain"], serde_json::json!([["base_link", "laser"]]));
    assert_eq!(stat["translations"], serde_json::json!([[0.12, 0.0]]));
    let odom = &topics["/robot1/odom"]["summaries"][0];
    assert_eq!(
        (odom["frame_id"].as_str(), odom["child_frame_id"].as_str()),
        (Some("odom"), Some("base_link"))
    );
    let pose = &topics["/robot1/amcl_pose"]["summaries"][0];
    assert_eq!(pose["frame_id"], "map");
    assert_eq!(pose["symmetric"], true);
    let diag = pose["covariance_diagonal"].as_array().unwrap();
    for i in [2, 3, 4] {
        assert_eq!(diag[i], 1e6, "z, roll and pitch unknown: {pose}");
    }
    assert!(diag[0].as_f64().unwrap() > 0.0 && diag[0].as_f64().unwrap() < 1.0);

    // The graph: one node, and a publisher token per topic with its type, hash and QoS.
    let tokens = report["tokens"].as_array().expect("tokens");
    let nodes: Vec<&serde_json::Value> = tokens.iter().filter(|t| t["kind"] == "node").collect();
    assert_eq!(nodes.len(), 1, "{tokens:?}");
    assert_eq!(nodes[0]["namespace"], "/robot1");
    assert_eq!(nodes[0]["node"], "strata_bridge");
    for (topic, ty) in wanted {
        let publisher = tokens
            .iter()
            .find(|t| t["kind"] == "publisher" && t["topic"] == topic)
            .unwrap_or_else(|| panic!("no publisher token for {topic}: {tokens:?}"));
        assert_eq!(publisher["type"], ty);
        assert_eq!(publisher["hash"], topics[topic]["hash_rosbags"]);
        assert_eq!(publisher["zid"], nodes[0]["zid"]);
    }
    let scan_token = tokens
        .iter()
        .find(|t| t["topic"] == "/robot1/scan")
        .unwrap();
    assert_eq!(scan_token["qos"]["reliability"], "best_effort");
    let static_token = tokens
        .iter()
        .find(|t| t["topic"] == "/robot1/tf_static")
        .unwrap();
    assert_eq!(static_token["qos"]["durability"], "transient_local");

    // The costmap: the planner's grid, cell for cell (-1 unknown, 0 free, 100 occupied are
    // Strata's 255, 0, 100): the very cells of one of the maps the bridge put on the Strata
    // wire meanwhile, which the peer also read.
    let grid = &topics["/robot1/global_costmap/costmap"]["last"];
    let own = remote_one("robot1", "map", &endpoint).expect("the map over the Strata wire");
    assert_eq!(grid["frame_id"], "map");
    assert_eq!(grid["width"], own["info"]["width_cells"]);
    assert_eq!(grid["height"], own["info"]["height_cells"]);
    assert_eq!(
        grid["resolution"].as_f64().map(|r| r as f32),
        own["info"]["resolution_m"].as_f64().map(|r| r as f32)
    );
    assert_eq!(grid["origin"][0], own["info"]["origin"]["x_m"]);
    assert_eq!(grid["origin"][1], own["info"]["origin"]["y_m"]);
    let strata_maps = report["strata_maps"]
        .as_array()
        .expect("the Strata wire's maps");
    assert!(
        strata_maps.contains(&grid["data_base64"]),
        "the ROS 2 costmap is none of the {} grids the planner published meanwhile",
        strata_maps.len()
    );
    let plan = &topics["/robot1/plan"]["summaries"][0];
    assert_eq!(plan["frame_id"], "map");
    assert!(plan["points"].as_array().unwrap().len() >= 2, "{plan}");

    // In: the goal arrived as a goal, the pose estimate reached the localizer, and the five
    // bad messages were refused and counted (the bridge's `n_rejected` in `health`).
    let goal = goals.join().expect("goal echo");
    assert!(goal.status.success(), "no goal: {}", d.log());
    let goal: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&goal.stdout)
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(goal["pose"]["x_m"], 8.8, "{goal}");
    assert_eq!(goal["pose"]["y_m"], 1.0, "{goal}");
    assert!((goal["pose"]["theta_rad"].as_f64().unwrap() - 0.5).abs() < 1e-9);
    let sent: Vec<&str> = report["published"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["what"].as_str())
        .collect();
    assert_eq!(
        sent,
        [
            "goal",
            "initialpose",
            "truncated",
            "wrong_hash",
            "oversized",
            "nan",
            "odom_frame"
        ]
    );
    let taken = wait_until(Duration::from_secs(10), || {
        let status = echo_one("localization_status", &prefix, "5", "localization status");
        let health = echo_one("health", &prefix, "5", "health");
        let bridge = health["processes"]
            .as_array()?
            .iter()
            .find(|p| p["process"] == "bridge")?
            .clone();
        (status["poses_set"].as_u64()? >= 1 && bridge["n_rejected"].as_u64()? >= 5)
            .then_some((status, bridge))
    });
    assert!(
        taken.is_some(),
        "pose not set or refusals not counted: {}",
        d.log()
    );
    let (_, bridge) = taken.unwrap();
    assert_eq!(
        bridge["n_rejected"], 5,
        "exactly the five bad messages: {bridge}"
    );

    assert!(d.stop().success(), "{}", d.log());
    d.assert_clean();
}
