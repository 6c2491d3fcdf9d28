//! `strata view` end to end: a deployment with a bridge, a viewer connected to it, and a
//! client of the Foxglove WebSocket protocol standing in for the Foxglove app (subscribe to
//! every channel, check every message against its channel's schema, publish a goal), and a viewer
//! killed and started again mid-mission. The page in a real headless Chromium
//! (`tests/browser/page.py`) is a test of its own, ignored where Chromium is not installed.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use base64::Engine as _;
use serde_json::{json, Value};
use strata_runtime::clock::Stopwatch;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::harness::*;

const UP: Duration = Duration::from_secs(40);

/// Checks `value` against the subset of JSON Schema the viewer's schemas use (`type`,
/// `properties`, `required`, `items`, `contentEncoding: base64`). `Err` names the path.
fn conforms(value: &Value, schema: &Value, path: &str) -> Result<(), String> {
    let fits = match schema["type"].as_str() {
        Some("object") => value.is_object(),
        Some("array") => value.is_array(),
        Some("number") => value.is_number(),
        Some("integer") => value.is_i64() || value.is_u64(),
        Some("string") => value.is_string(),
        Some("boolean") => value.is_boolean(),
        _ => true,
    };
    if !fits {
        return Err(format!("{path}: {value} is not {}", schema["type"]));
    }
    if schema["contentEncoding"] == "base64" {
        base64::engine::general_purpose::STANDARD
            .decode(value.as_str().unwrap_or(""))
            .map_err(|e| format!("{path}: not base64 ({e})"))?;
    }
    for key in schema["required"].as_array().into_iter().flatten() {
        let key = key.as_str().unwrap_or("");
        if value.get(key).is_none() {
            return Err(format!("{path}: `{key}` is missing"));
        }
    }
    if let Some(props) = schema["properties"].as_object() {
        for (key, sub) in props {
            if let Some(v) = value.get(key) {
                conforms(v, sub, &format!("{path}.{key}"))?;
            }
        }
    }
    if let (Some(items), Some(list)) = (schema.get("items"), value.as_array()) {
        for (i, v) in list.iter().enumerate() {
            conforms(v, items, &format!("{path}[{i}]"))?;
        }
    }
    Ok(())
}

/// A client of the Foxglove WebSocket protocol (`foxglove.sdk.v1`): what the Foxglove app does
/// when it connects.
struct FoxgloveClient {
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    /// Channel id → (topic, schema name, schema).
    channels: HashMap<u64, (String, String, Value)>,
    /// Subscription id → channel id.
    subscriptions: HashMap<u32, u64>,
    next_subscription: u32,
    /// The newest message of each topic.
    latest: HashMap<String, Value>,
    /// Messages per schema name, every one checked against its schema.
    n_checked: HashMap<String, u64>,
    /// Client channels advertised: topic → id.
    advertised: HashMap<String, u32>,
}

impl FoxgloveClient {
    fn connect(url: &str) -> Self {
        let mut request = url.into_client_request().unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (ws, response) = tungstenite::connect(request).expect("connect to the viewer");
        assert_eq!(
            response.headers()["sec-websocket-protocol"],
            "foxglove.sdk.v1"
        );
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_millis(200)))
                .unwrap();
        }
        Self {
            ws,
            channels: HashMap::new(),
            subscriptions: HashMap::new(),
            next_subscription: 1,
            latest: HashMap::new(),
            n_checked: HashMap::new(),
            advertised: HashMap::new(),
        }
    }

    /// Reads what has arrived (up to 200 ms of waiting): subscribes to every channel the server
    /// advertises, decodes every message, and checks it against its channel's schema.
    fn pump(&mut self) {
        let msg = match self.ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return
            }
            Err(e) => panic!("viewer connection: {e}"),
        };
        match msg {
            Message::Text(text) => {
                let op: Value = serde_json::from_str(&text).unwrap();
                if op["op"] == "advertise" {
                    let mut ids = Vec::new();
                    for c in op["channels"].as_array().unwrap() {
                        let id = c["id"].as_u64().unwrap();
                        assert_eq!(c["encoding"], "json", "{c}");
                        assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
                        let schema: Value =
                            serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
                        self.channels.insert(
                            id,
                            (
                                c["topic"].as_str().unwrap().to_string(),
                                c["schemaName"].as_str().unwrap().to_string(),
                                schema,
                            ),
                        );
                        ids.push(id);
                    }
                    self.subscribe(&ids);
                } else if op["op"] == "status" {
                    self.resubscribe_refused(op["message"].as_str().unwrap_or_default());
                }
            }
            Message::Binary(bytes) => {
                assert!(bytes.len() >= 13, "a message frame has a 13-byte header");
                if bytes[0] != 1 {
                    return;
                }
                let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
                let channel = self.subscriptions[&sub];
                let (topic, schema_name, schema) = &self.channels[&channel];
                let value: Value = serde_json::from_slice(&bytes[13..])
                    .unwrap_or_else(|e| panic!("{topic}: not JSON ({e})"));
                if let Err(e) = conforms(&value, schema, topic) {
                    panic!("{topic} ({schema_name}) does not match its schema: {e}\n{value}");
                }
                *self.n_checked.entry(schema_name.clone()).or_default() += 1;
                self.latest.insert(topic.clone(), value);
            }
            _ => {}
        }
    }

    /// foxglove 0.30.3 sends a channel's advertisement before it files the channel as
    /// advertised, so a subscription sent back at once can be refused with "Unknown channel ID".
    /// A channel the server did advertise is then subscribed again under a new subscription id.
    fn resubscribe_refused(&mut self, status: &str) {
        let Some(channel) = status
            .strip_prefix("Unknown channel ID: ")
            .and_then(|id| id.trim().parse::<u64>().ok())
        else {
            return;
        };
        if !self.channels.contains_key(&channel) {
            return;
        }
        self.subscriptions.retain(|_, c| *c != channel);
        self.subscribe(&[channel]);
    }

    /// Subscribes to `channels`, each under a new subscription id.
    fn subscribe(&mut self, channels: &[u64]) {
        let mut subs = Vec::new();
        for &id in channels {
            let sub = self.next_subscription;
            self.next_subscription += 1;
            self.subscriptions.insert(sub, id);
            subs.push(json!({ "id": sub, "channelId": id }));
        }
        let subscribe = json!({ "op": "subscribe", "subscriptions": subs });
        self.ws.send(Message::text(subscribe.to_string())).unwrap();
    }

    /// Pumps until `condition` holds on the newest messages, or `timeout`.
    fn wait<T>(
        &mut self,
        timeout: Duration,
        mut condition: impl FnMut(&HashMap<String, Value>) -> Option<T>,
    ) -> Option<T> {
        let watch = Stopwatch::start();
        loop {
            if let Some(t) = condition(&self.latest) {
                return Some(t);
            }
            if watch.elapsed() > timeout {
                return None;
            }
            self.pump();
        }
    }

    /// Client publish: advertises `topic` once, then sends `payload` on it.
    fn publish(&mut self, topic: &str, schema_name: &str, payload: &Value) {
        let next = self.advertised.len() as u32 + 1;
        let id = *self.advertised.entry(topic.to_string()).or_insert(next);
        if id == next {
            let advertise = json!({ "op": "advertise", "channels": [
                { "id": id, "topic": topic, "encoding": "json", "schemaName": schema_name }] });
            self.ws.send(Message::text(advertise.to_string())).unwrap();
        }
        let mut frame = vec![1u8];
        frame.extend_from_slice(&id.to_le_bytes());
        frame.extend_from_slice(payload.to_string().as_bytes());
        self.ws.send(Message::binary(frame)).unwrap();
    }

    /// Publishes and waits for the viewer's reply on `/<robot>/command_reply` (a new one).
    fn command(&mut self, robot: &str, what: &str, schema: &str, payload: &Value) -> Value {
        let replies = format!("/{robot}/command_reply");
        let before = self.latest.get(&replies).cloned();
        self.publish(&format!("/{robot}/{what}"), schema, payload);
        self.wait(Duration::from_secs(15), |l| {
            l.get(&replies)
                .filter(|r| Some(*r) != before.as_ref())
                .cloned()
        })
        .unwrap_or_else(|| panic!("no reply to {what} {payload}"))
    }
}

/// A running `strata view`, killed if the test fails before it stops it.
/// A running `strata view` and the file its stderr goes to.
struct Viewer(Option<Child>, std::path::PathBuf);

impl Viewer {
    fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.1).unwrap_or_default()
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `strata view` on free ports, connected to `endpoint`, logging into `log`; returns it and
/// its addresses.
fn start_viewer(endpoint: &str, log: &std::path::Path) -> (Viewer, Value) {
    start_viewer_of(&[endpoint], log)
}

/// `strata view` connected to every one of `endpoints`.
fn start_viewer_of(endpoints: &[&str], log_path: &std::path::Path) -> (Viewer, Value) {
    let log = std::fs::File::create(log_path).expect("viewer log");
    let mut child = Command::new(STRATA)
        .arg("view")
        .args(endpoints.iter().flat_map(|e| ["--connect", e]))
        .arg("--json")
        .args(["--http", "127.0.0.1:0", "--foxglove", "127.0.0.1:0"])
        .env("STRATA_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("start strata view");
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    // The first line is the addresses; the presence lines after it are read and passed on
    // (the viewer never writes into a full pipe).
    strata_runtime::thread::spawn("viewer-stdout", move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let _ = tx.send(line);
        }
    })
    .expect("a thread for the viewer's output");
    let line = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the viewer prints its addresses");
    let ready: Value = serde_json::from_str(&line).expect("one JSON line");
    (Viewer(Some(child), log_path.to_path_buf()), ready)
}

fn stop_viewer(mut viewer: Viewer) {
    let mut child = viewer.0.take().expect("a running viewer");
    signal(child.id(), libc::SIGTERM);
    let status = wait_exit(&mut child, Duration::from_secs(10));
    let status = status.unwrap_or_else(|| panic!("the viewer stops; log:\n{}", viewer.log()));
    assert!(
        status.success(),
        "viewer exit: {status}; log:\n{}",
        viewer.log()
    );
}

/// The page, in Debian's headless Chromium driven by Selenium (`tests/browser/page.py`): its
/// JSON report. Chromium, its driver and Selenium must be there (`.ci/run` installs them); the
/// test that calls this is ignored without them.
fn browser(url: &str, goal: (f64, f64), screenshot: &std::path::Path) -> Value {
    for tool in ["/usr/bin/chromium", "/usr/bin/chromedriver"] {
        assert!(
            std::path::Path::new(tool).exists(),
            "{tool} is missing: install Debian's chromium, chromium-driver and python3-selenium"
        );
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/browser/page.py");
    // Chromium's temporary files go into a folder of the test's own, removed afterwards (the
    // script removes its profile and the singleton-socket folder Chromium makes in /tmp).
    let tmp = TempDir::new(&unique("chromium"));
    let out = Command::new("/usr/bin/python3")
        .env("TMPDIR", &tmp.0)
        .arg(script)
        .args(["--url", url, "--goal"])
        .arg(format!("{},{}", goal.0, goal.1))
        .arg("--screenshot")
        .arg(screenshot)
        .output()
        .expect("run the browser check");
    let mut report: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "the browser check prints JSON:\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    if !out.status.success() {
        report["stderr"] = String::from_utf8_lossy(&out.stderr).into();
    }
    report
}

/// The arena deployment taking remote goals and e-stops, with a bridge on `endpoint`.
fn arena_with_commands(endpoint: &str, tag: &str) -> Deployment {
    let text = arena_taking_commands(
        endpoint,
        "commands = [\"goal\", \"cancel\", \"estop\", \"estop_release\", \"initial_pose\"]\n\
         command_rate_hz = 50.0",
    );
    let prefix = unique(tag);
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("arena.toml");
    std::fs::write(&manifest, text).unwrap();
    let d = Deployment::start_manifest_with(dir, manifest, prefix, &["--time-scale", "2"]);
    d.wait_running(UP);
    d
}

/// The page in a real browser: drawn, a goal sent by clicking and carried out; the e-stop
/// buttons engage and release it. A screenshot is saved.
#[test]
#[ignore = "needs Debian's chromium, chromium-driver and python3-selenium"]
fn the_page_in_headless_chromium_sends_a_goal_and_engages_and_releases_the_estop() {
    let _serial = serial();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut d = arena_with_commands(&endpoint, "page");
    let (viewer, ready) = start_viewer(&endpoint, &d.dir.0.join("view.log"));
    let mut client = FoxgloveClient::connect(ready["foxglove"].as_str().unwrap());
    let map = client.wait(UP, |l| l.contains_key("/arena1/map").then_some(()));
    assert!(
        map.is_some(),
        "the map reaches the viewer; log:\n{}",
        d.log()
    );
    let shot = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("strata-view.png");
    let report = browser(ready["http"].as_str().unwrap(), (1.0, 3.0), &shot);
    // How far the page got, and what the deployment and the viewer said meanwhile (the goal
    // may wait for localization, the stream may stall: the logs tell which).
    assert!(
        report.get("error").is_none(),
        "browser check failed: {report}\ndeployment log:\n{}\nviewer log:\n{}",
        d.log(),
        viewer.log()
    );
    assert_eq!(report["goal_reply"]["outcome"], "accepted", "{report}");
    assert_eq!(report["goal_state"], "succeeded", "{report}");
    assert_eq!(report["estop_after_engage"], true, "{report}");
    assert_eq!(report["estop_after_release"], false, "{report}");
    assert!(shot.exists());
    assert!(d.stop().success());
    d.assert_clean();
    stop_viewer(viewer);
}

#[test]
fn the_viewer_serves_foxglove_and_carries_goals_and_estops_back() {
    let _serial = serial();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut d = arena_with_commands(&endpoint, "view");

    let viewer_log = d.dir.0.join("view.log");
    let (viewer, ready) = start_viewer(&endpoint, &viewer_log);
    let mut client = FoxgloveClient::connect(ready["foxglove"].as_str().unwrap());

    // The robot appears, with its map, pose, scan, footprint and state, all in Foxglove's
    // schemas.
    let fleet = client.wait(UP, |l| {
        let f = l.get("/fleet")?;
        let r = f["robots"]
            .as_array()?
            .iter()
            .find(|r| r["robot_id"] == "arena1")?;
        (r["presence"] == "online").then(|| r.clone())
    });
    assert!(fleet.is_some(), "arena1 online; log:\n{}", d.log());
    let have_all = client.wait(UP, |l| {
        [
            "/arena1/map",
            "/arena1/tf",
            "/arena1/pose",
            "/arena1/scan",
            "/arena1/footprint",
            "/arena1/obstacles",
            "/arena1/mission_status",
            "/arena1/estop_state",
            "/arena1/localization_status",
            "/arena1/health",
            "/arena1/robot",
        ]
        .iter()
        .all(|t| l.contains_key(*t))
        .then_some(())
    });
    assert!(
        have_all.is_some(),
        "topics so far: {:?}",
        client.latest.keys().collect::<Vec<_>>()
    );
    // The same from a terminal: what the bridge carries, its types and rates.
    let rows = strata_json_lines(&[
        "topic",
        "list",
        "--remote",
        "arena1",
        "--connect",
        &endpoint,
        "--json",
    ]);
    let keys: Vec<&str> = rows.iter().filter_map(|r| r["key"].as_str()).collect();
    for key in [
        "strata/arena1/pose",
        "strata/arena1/map",
        "strata/arena1/health",
    ] {
        assert!(keys.contains(&key), "{key} in {keys:?}");
    }
    let pose = rows
        .iter()
        .find(|r| r["key"] == "strata/arena1/pose")
        .unwrap();
    assert_eq!(pose["type_name"], "strata/PoseEstimate/v2", "{pose}");
    let hz = strata_json(&[
        "topic",
        "hz",
        "pose",
        "--remote",
        "arena1",
        "--connect",
        &endpoint,
        "--window-s",
        "2",
        "--json",
    ]);
    // The bridge's pose rate limit: 10 Hz of deployment time.
    let rate = hz["deployment_hz"].as_f64().unwrap();
    assert!((7.0..=11.0).contains(&rate), "{hz}");

    let grid = &client.latest["/arena1/map"];
    assert_eq!(grid["frame_id"], "arena1/map");
    let cells = base64::engine::general_purpose::STANDARD
        .decode(grid["data"].as_str().unwrap())
        .unwrap();
    let columns = grid["column_count"].as_u64().unwrap() as usize;
    assert!(columns > 0 && cells.len().is_multiple_of(columns));
    assert!(
        cells.contains(&100) && cells.contains(&0),
        "walls and floor"
    );
    for schema in [
        "foxglove.Grid",
        "foxglove.FrameTransform",
        "foxglove.PoseInFrame",
        "foxglove.LaserScan",
        "foxglove.SceneUpdate",
    ] {
        assert!(
            client.n_checked.get(schema).copied().unwrap_or(0) > 0,
            "{schema}"
        );
    }

    // Foxglove's "Publish pose estimate" (a ROS PoseWithCovarianceStamped on
    // `/<robot_id>/initialpose`): the robot's start, taken by its localizer.
    let mut cov = vec![0.0; 36];
    cov[0] = 0.01;
    cov[7] = 0.01;
    cov[35] = 0.01;
    let estimate = json!({ "header": { "stamp": { "sec": 0, "nsec": 0 }, "frame_id": "arena1/map" },
        "pose": { "pose": { "position": { "x": 1.0, "y": 1.0, "z": 0.0 },
                            "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } },
                  "covariance": cov } });
    let taken = client.command(
        "arena1",
        "initialpose",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        &estimate,
    );
    assert_eq!(taken["outcome"], "accepted", "{taken}");
    let counted = client.wait(Duration::from_secs(10), |l| {
        let s = l.get("/arena1/localization_status")?;
        (s["poses_set"].as_u64()? >= 1).then_some(())
    });
    assert!(
        counted.is_some(),
        "{:?}",
        client.latest.get("/arena1/localization_status")
    );

    // A goal through client publish (as Foxglove's "publish pose" does): validated by the
    // bridge, carried out by the robot.
    let pose = json!({ "timestamp": { "sec": 0, "nsec": 0 }, "frame_id": "arena1/map",
        "pose": { "position": { "x": 6.3, "y": 1.5, "z": 0.0 },
                  "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } } });
    let reply = client.command("arena1", "goal", "foxglove.PoseInFrame", &pose);
    assert_eq!(reply["outcome"], "accepted", "{reply}");
    let goal_id = reply["goal_id"].as_u64().unwrap();
    // One in an obstacle or off the map is refused by the bridge, with the reason.
    let off = json!({ "point": { "x": 100.0, "y": 1.5, "z": 0.0 } });
    let refused = client.command("arena1", "goal", "foxglove.Point3InFrame", &off);
    assert_eq!(refused["outcome"], "refused", "{refused}");
    assert!(refused["reason"]
        .as_str()
        .unwrap()
        .contains("outside the map"));
    let path = client.wait(UP, |l| {
        let p = l.get("/arena1/path")?;
        (p["poses"].as_array()?.len() >= 2).then(|| p.clone())
    });
    assert!(path.is_some(), "a path is planned; log:\n{}", d.log());

    // The viewer is killed mid-mission and started again: a new client gets the map and the
    // path at once (the bridge's latched state), and the mission goes on.
    signal(viewer.id(), libc::SIGKILL);
    drop(viewer);
    let (viewer, ready) = start_viewer(&endpoint, &viewer_log);
    let mut client = FoxgloveClient::connect(ready["foxglove"].as_str().unwrap());
    let back = client.wait(Duration::from_secs(10), |l| {
        (l.contains_key("/arena1/map") && l.contains_key("/arena1/path")).then_some(())
    });
    assert!(back.is_some(), "latched state after a restart");
    let done = client.wait(UP, |l| {
        let m = l.get("/arena1/mission_status")?;
        (m["goal_id"].as_u64() == Some(goal_id) && m["state"] == "succeeded").then_some(())
    });
    assert!(
        done.is_some(),
        "the remote goal succeeded; log:\n{}",
        d.log()
    );
    // The goal's outcome on the map, from the goal history.
    let label = client.wait(Duration::from_secs(10), |l| {
        let e = l.get("/arena1/goals")?["entities"].as_array()?.clone();
        let goal = e.iter().find(|e| e["id"] == format!("goal/{goal_id}"))?;
        let text = goal["texts"][0]["text"].as_str()?.to_string();
        text.contains("succeeded").then_some(text)
    });
    assert!(label.is_some(), "{:?}", client.latest.get("/arena1/goals"));

    // E-stop and release through client publish.
    let stop = client.command(
        "arena1",
        "estop",
        "strata/estop",
        &json!({ "engage": true }),
    );
    assert_eq!(stop["outcome"], "accepted", "{stop}");
    let latched = client.wait(Duration::from_secs(10), |l| {
        (l.get("/arena1/estop_state")?["latched"] == true).then_some(())
    });
    assert!(latched.is_some());
    let release = client.command(
        "arena1",
        "estop",
        "strata/estop",
        &json!({ "engage": false }),
    );
    assert_eq!(release["outcome"], "accepted", "{release}");
    // Nonsense from a client is refused by the viewer, with the reason, and reaches no robot.
    let nonsense = client.command(
        "arena1",
        "estop",
        "strata/estop",
        &json!({ "engage": "yes" }),
    );
    assert_eq!(nonsense["outcome"], "refused");
    assert!(nonsense["reason"].as_str().unwrap().contains("engage"));

    // A robot that goes away is shown offline, not frozen.
    assert!(d.stop().success());
    d.assert_clean();
    let offline = client.wait(Duration::from_secs(15), |l| {
        let r = l.get("/fleet")?["robots"].as_array()?.first()?.clone();
        (r["presence"] == "offline").then_some(r)
    });
    assert!(offline.is_some(), "{:?}", client.latest.get("/fleet"));
    stop_viewer(viewer);
}

#[test]
fn two_deployments_on_one_machine_both_appear_in_one_viewer_and_each_goes_offline_alone() {
    let _serial = serial();
    let ids = ["fleet_a", "fleet_b"];
    let endpoints: Vec<String> = (0..2)
        .map(|_| format!("tcp/127.0.0.1:{}", free_port()))
        .collect();
    // Two deployments of the same manifest, told apart by `--robot-id` and their own port.
    let mut deployments: Vec<Deployment> = ids
        .iter()
        .zip(&endpoints)
        .map(|(id, endpoint)| {
            let processes = format!(
                r#"{SIM_AND_TELEOP}
[[process]]
name = "bridge"
service = "bridge"
depends_on = ["sim"]
[process.config]
topics = [{{ name = "pose", rate_hz = 10.0 }}, {{ name = "health" }}]
zenoh = {{ listen = ["{endpoint}"] }}
"#
            );
            let prefix = unique(id);
            let dir = TempDir::new(&prefix);
            let d = Deployment::start_in(dir, prefix, "fleet", &processes, &["--robot-id", id]);
            d.wait_running(UP);
            d
        })
        .collect();

    let viewer_log = deployments[0].dir.0.join("view.log");
    let refs: Vec<&str> = endpoints.iter().map(String::as_str).collect();
    let (viewer, ready) = start_viewer_of(&refs, &viewer_log);
    let mut client = FoxgloveClient::connect(ready["foxglove"].as_str().unwrap());
    let presence = |l: &HashMap<String, Value>, id: &str| -> Option<String> {
        l.get("/fleet")?["robots"]
            .as_array()?
            .iter()
            .find(|r| r["robot_id"] == id)
            .and_then(|r| r["presence"].as_str().map(String::from))
    };
    let both = client.wait(UP, |l| {
        (ids.iter()
            .all(|id| presence(l, id).as_deref() == Some("online"))
            && l.contains_key("/fleet_a/pose")
            && l.contains_key("/fleet_b/pose"))
        .then_some(())
    });
    assert!(
        both.is_some(),
        "both robots online with their poses; fleet: {:?}; viewer log:\n{}",
        client.latest.get("/fleet"),
        std::fs::read_to_string(&viewer_log).unwrap_or_default()
    );
    // Each robot's data is its own: two different simulated robots.
    let a = client.latest["/fleet_a/pose"].clone();
    assert!(
        a["frame_id"].as_str().unwrap().starts_with("fleet_a/"),
        "{a}"
    );

    // The second goes away: it is offline, the first stays online.
    let mut b = deployments.pop().unwrap();
    assert!(b.stop().success());
    let apart = client.wait(UP, |l| {
        (presence(l, "fleet_b").as_deref() == Some("offline")
            && presence(l, "fleet_a").as_deref() == Some("online"))
        .then_some(())
    });
    assert!(
        apart.is_some(),
        "fleet_b offline, fleet_a online; fleet: {:?}",
        client.latest.get("/fleet")
    );
    drop(client);
    stop_viewer(viewer);
    let mut a = deployments.pop().unwrap();
    assert!(a.stop().success());
}

#[test]
fn the_viewer_shows_the_hoppers_height_and_its_controllers_targets() {
    let _serial = serial();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let prefix = unique("viewhop");
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("hopper.toml");
    std::fs::write(&manifest, deploy_manifest("hopper")).unwrap();
    let mut d =
        Deployment::start_manifest_with(dir, manifest, prefix, &["--zenoh-listen", &endpoint]);
    d.wait_running(UP);
    let viewer_log = d.dir.0.join("view.log");
    let (viewer, ready) = start_viewer(&endpoint, &viewer_log);
    let mut client = FoxgloveClient::connect(ready["foxglove"].as_str().unwrap());
    // The body drawn at its height (a hop goes from the ground contact near 0.4 m to the apex
    // near 0.8 m), the ground truth and the controller's status passed on as they are.
    let seen = client.wait(UP, |l| {
        let z = l.get("/hopper1/hopper")?["entities"][0]["cubes"][0]["pose"]["position"]["z"]
            .as_f64()?;
        let state = l.get("/hopper1/hopper_state")?;
        let status = l.get("/hopper1/hopper_status")?;
        (z > 0.3 && z < 1.0 && status["target_apex_m"].as_f64()? > 0.6)
            .then(|| (z, state["height_m"].as_f64(), status.clone()))
    });
    let (z, height, status) = seen.unwrap_or_else(|| {
        panic!(
            "no hopper in the viewer; latest: {:?}; viewer log:\n{}",
            client.latest.keys().collect::<Vec<_>>(),
            std::fs::read_to_string(&viewer_log).unwrap_or_default()
        )
    });
    assert!(height.is_some_and(|h| h > 0.3 && h < 1.0), "{z} {height:?}");
    assert_eq!(status["target_apex_m"], 0.8, "{status}");
    stop_viewer(viewer);
    assert!(d.stop().success(), "{}", d.log());
    d.assert_clean();
}
