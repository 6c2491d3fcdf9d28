//! The bridge: a deployment's topics read from another process over Zenoh (loopback only, a
//! port of the test's own), latched state for late joiners, one robot per id; commands;
//! authentication; the loops' isolation from the remote side (in network namespaces).

use std::process::Command;
use std::time::Duration;

use crate::harness::*;

const UP: Duration = Duration::from_secs(30);

fn bridge(port: u16) -> String {
    format!(
        r#"
[[process]]
name = "bridge"
service = "bridge"
depends_on = ["sim"]
[process.config]
topics = [{{ name = "ground_truth", rate_hz = 20.0 }}, {{ name = "health" }}, {{ name = "log" }}, {{ name = "estop_state" }}]
zenoh = {{ listen = ["tcp/127.0.0.1:{port}"] }}
"#
    )
}

fn echo(topic: &str, port: u16, count: &str) -> std::process::Output {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    strata(
        &[
            "topic",
            "echo",
            topic,
            "--remote",
            "r1",
            "--connect",
            &endpoint,
            "-n",
            count,
            "--timeout-s",
            "20",
        ],
        None,
    )
}

/// A viewer's Zenoh session, connected to the bridge on `port` (no authentication).
fn viewer_session(port: u16) -> zenoh::Session {
    session_as(port, None).expect("a zenoh session")
}

fn json_lines(out: &std::process::Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

#[test]
fn a_remote_reader_gets_streams_and_latched_state_and_a_second_robot_id_is_refused() {
    let _serial = serial();
    let port = free_port();
    let processes = format!("{SIM_AND_TELEOP}{}", bridge(port));
    let prefix = unique("bridge");
    let dir = TempDir::new(&prefix);
    // The bridge's own endpoint, as configured: the remote reader connects to it.
    let mut d = Deployment::start_in(dir, prefix, "bridge", &processes, &[]);
    d.wait_running(UP);

    // A stream: ground truth, as JSON objects with their fields.
    let out = echo("ground_truth", port, "3");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        d.log()
    );
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 3);
    assert!(lines[0]["pose"]["x_m"].is_number(), "{}", lines[0]);
    let (t0, t2) = (
        lines[0]["header"]["stamp_ns"].as_u64().unwrap(),
        lines[2]["header"]["stamp_ns"].as_u64().unwrap(),
    );
    assert!(t2 > t0, "newer samples follow: {t0} then {t2}");

    // Latched state reaches a late joiner at once, from the bridge's cache (health changes only
    // when the deployment does, so waiting for the next change would take long).
    let watch = strata_runtime::clock::Stopwatch::start();
    let out = echo("health", port, "1");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let health = &json_lines(&out)[0];
    let names: Vec<&str> = health["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["process"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["sim", "teleop", "bridge"], "{health}");
    assert!(
        watch.elapsed() < Duration::from_secs(10),
        "latched state came at once"
    );

    // Latching proper, on a topic nothing streams here (no motion control): one `estop_state`,
    // the same sample published until a subscriber that is there sees the bridge carry it; a
    // reader that joins afterwards gets that sample, which only the bridge's cache can give.
    {
        use strata_interfaces::msg::{EstopState, Header};
        use strata_interfaces::Flag;
        use strata_runtime::{Clock, Node};
        use zenoh::Wait;
        let session = viewer_session(port);
        let carried = session
            .declare_subscriber("strata/r1/estop_state")
            .with(zenoh::handlers::RingChannel::new(4))
            .wait()
            .unwrap();
        let node = Node::create("it-latch", &d.iox, Clock::start(1.0).unwrap()).unwrap();
        let estop = node
            .publisher(strata_interfaces::catalogue::ESTOP_STATE)
            .unwrap();
        let stamp = 4_242_000_000u64;
        let sent = strata_runtime::clock::wait_until(UP, || {
            let _ = estop.publish(EstopState {
                header: Header {
                    stamp_ns: stamp,
                    ..Default::default()
                },
                latched: Flag::new(true),
                ..Default::default()
            });
            carried
                .recv_timeout(Duration::from_millis(200))
                .ok()
                .flatten()
        });
        assert!(sent.is_some(), "the bridge carried no estop_state");
        drop(estop);
        let watch = strata_runtime::clock::Stopwatch::start();
        let out = echo("estop_state", port, "1");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let latched = &json_lines(&out)[0];
        assert_eq!(latched["header"]["stamp_ns"], stamp, "{latched}");
        assert_eq!(latched["latched"], true, "{latched}");
        assert!(
            watch.elapsed() < Duration::from_secs(10),
            "latched state came at once"
        );
    }

    // `status --remote` reads the same health over Zenoh.
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = strata(
        &["status", "--remote", "r1", "--connect", &endpoint, "--json"],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let remote: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(remote["processes"].as_array().unwrap().len(), 3, "{remote}");

    // One liveliness token per running process: a killed process's token goes, and comes back
    // with its restart.
    let session = viewer_session(port);
    let live = |session: &zenoh::Session| -> Vec<String> {
        use zenoh::Wait;
        let replies = session
            .liveliness()
            .get("strata/r1/process/*")
            .timeout(Duration::from_secs(2))
            .wait()
            .unwrap();
        let mut names: Vec<String> = replies
            .into_iter()
            .filter_map(|r| r.result().ok().map(|s| s.key_expr().to_string()))
            .collect();
        names.sort();
        names
    };
    let all = [
        "strata/r1/process/bridge",
        "strata/r1/process/sim",
        "strata/r1/process/teleop",
    ];
    let appeared = strata_runtime::clock::wait_until(UP, || (live(&session) == all).then_some(()));
    assert!(appeared.is_some(), "{:?}", live(&session));
    let teleop = process(&d.wait_running(UP), "teleop").pid;
    signal(teleop, libc::SIGKILL);
    let restarted = d.wait_health(UP, |h| {
        let t = process(h, "teleop");
        t.pid != teleop && t.n_restarts == 1
    });
    assert!(restarted.is_some(), "{}", d.log());
    let back = strata_runtime::clock::wait_until(UP, || (live(&session) == all).then_some(()));
    assert!(
        back.is_some(),
        "teleop's token is back: {:?}",
        live(&session)
    );
    // Warn-and-above lines reach the `log` topic from the runtime's tracing layer: the
    // supervisor's report of a killed process arrives as a JSON line.
    let log = {
        use zenoh::Wait;
        session
            .declare_subscriber("strata/r1/log")
            .with(zenoh::handlers::RingChannel::new(64))
            .wait()
            .unwrap()
    };
    // A put is dropped where no subscriber is known yet, and the declaration above returns
    // before it reaches the bridge: that lost the first warning. Declarations travel in order
    // on the link, so once a subscriber declared after it gets health (10 Hz), the bridge
    // knows of the log subscriber too.
    {
        use zenoh::Wait;
        let health = session
            .declare_subscriber("strata/r1/health")
            .with(zenoh::handlers::RingChannel::new(4))
            .wait()
            .unwrap();
        let known = strata_runtime::clock::wait_until(UP, || health.try_recv().ok().flatten());
        assert!(known.is_some(), "no health on strata/r1/health");
    }
    let pid = process(&d.wait_running(UP), "teleop").pid;
    signal(pid, libc::SIGKILL);
    let warned = strata_runtime::clock::wait_until(UP, || {
        let sample = log.try_recv().ok().flatten()?;
        let v: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes()).ok()?;
        (v["process"] == "supervisor").then(|| (sample.encoding().to_string(), v))
    });
    let (encoding, line) = warned.expect("a supervisor warning on strata/r1/log");
    assert_eq!(encoding, "application/json;strata/LogLine/v1");
    assert_eq!(line["level"], "warn", "{line}");
    assert!(
        line["message"].as_str().unwrap().contains("teleop"),
        "{line}"
    );
    drop(log);
    drop(session);

    // Another deployment whose bridge joins the first one's network: with the same robot_id it
    // finds that robot live and refuses to start (the restart budget then ends the deployment);
    // with another robot_id it runs.
    let twin = |tag: &str, robot_id: &str| {
        let prefix = unique(tag);
        let dir = TempDir::new(&prefix);
        let manifest = dir.0.join("manifest.toml");
        let processes = format!("{SIM_AND_TELEOP}{}", bridge(port)).replace(
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]"),
            &format!("listen = [], connect = [\"tcp/127.0.0.1:{port}\"]"),
        );
        let supervisor = "max_restarts = 1\nrestart_window_s = 600.0\nrestart_delay_ms = 10";
        let text = manifest_text(tag, &prefix, 1.0, supervisor, &processes)
            .replace("robot_id = \"r1\"", &format!("robot_id = \"{robot_id}\""));
        std::fs::write(&manifest, text).unwrap();
        Deployment::start_manifest_with(dir, manifest, prefix, &[])
    };
    let mut same = twin("bridge_same", "r1");
    let status = same.wait_exit(UP);
    assert_eq!(status.code(), Some(2), "{}", same.log());
    same.assert_clean();
    let mut other = twin("bridge_other", "r2");
    let health = other.wait_running(UP);
    assert_eq!(
        process(&health, "bridge").n_restarts,
        0,
        "another robot_id is welcome"
    );
    assert!(other.stop().success());
    other.assert_clean();

    assert!(d.stop().success());
    d.assert_clean();
}

/// Sends `payload` as a `kind` command over `session` and returns the bridge's reply.
fn command(session: &zenoh::Session, kind: &str, payload: &str) -> serde_json::Value {
    use zenoh::Wait;
    let replies = session
        .get(format!("strata/arena1/cmd/{kind}"))
        .payload(payload.to_string())
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    let sample = replies
        .into_iter()
        .find_map(|r| r.result().ok().cloned())
        .unwrap_or_else(|| panic!("no reply to {kind} `{payload}`"));
    assert_eq!(
        sample.encoding().to_string(),
        "application/json;strata/CommandReply/v1"
    );
    serde_json::from_slice(&sample.payload().to_bytes()).unwrap()
}

#[test]
fn remote_commands_are_validated_answered_and_carried_out() {
    let _serial = serial();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let text = arena_taking_commands(
        &endpoint,
        "commands = [\"goal\", \"cancel\", \"estop\", \"estop_release\", \"initial_pose\"]\n\
         command_rate_hz = 100.0",
    );
    let prefix = unique("cmds");
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("arena.toml");
    std::fs::write(&manifest, text).unwrap();
    let d = Deployment::start_manifest_with(dir, manifest, prefix, &["--time-scale", "3"]);
    d.wait_running(UP);

    // The robot's pose from the command line, for its localizer: taken once the planner's map
    // and the localizer's status are there (the robot stands at its start, (1, 1, 0)).
    let taken = strata_runtime::clock::wait_until(UP, || {
        let out = strata(
            &[
                "localize",
                "set-pose",
                "--remote",
                "arena1",
                "--connect",
                &endpoint,
                "--sigma-xy",
                "0.1",
                "1.0",
                "1.0",
                "0.0",
            ],
            None,
        );
        out.status.success().then_some(out)
    })
    .unwrap_or_else(|| panic!("no initial pose taken; log:\n{}", d.log()));
    let reply: serde_json::Value = serde_json::from_slice(&taken.stdout).unwrap();
    assert_eq!(reply["outcome"], "accepted", "{reply}");

    // A goal from the command line: accepted once the planner's map is there.
    let accepted = strata_runtime::clock::wait_until(UP, || {
        let out = strata(
            &[
                "goal",
                "--remote",
                "arena1",
                "--connect",
                &endpoint,
                "6.3",
                "1.5",
            ],
            None,
        );
        out.status.success().then_some(out)
    })
    .unwrap_or_else(|| panic!("no goal accepted; log:\n{}", d.log()));
    let reply: serde_json::Value = serde_json::from_slice(&accepted.stdout).unwrap();
    assert_eq!(reply["outcome"], "accepted", "{reply}");
    assert!(reply["goal_id"].as_u64().unwrap() > 0, "{reply}");
    // The executive's own verdict: taken, under the id the bridge gave it, first in line.
    assert_eq!(reply["verdict"]["accepted"], true, "{reply}");
    assert_eq!(reply["verdict"]["goal_id"], reply["goal_id"], "{reply}");
    assert_eq!(reply["verdict"]["goals_ahead"], 0, "{reply}");
    // Where it came from, as the bridge logged it: the CLI's session, a direct peer.
    assert_eq!(reply["origin"]["direct_peer"], true, "{reply}");
    assert!(reply["origin"]["zid"].as_str().is_some(), "{reply}");
    assert_eq!(reply["origin"]["user"], "anyone (no authentication)");

    let session = viewer_session(port);
    // A retry (same sender and number) gets the same reply and is not carried out again.
    let first = command(
        &session,
        "goal",
        r#"{"seq":7,"sender":"t","x_m":6.3,"y_m":1.5}"#,
    );
    let again = command(
        &session,
        "goal",
        r#"{"seq":7,"sender":"t","x_m":6.3,"y_m":1.5}"#,
    );
    assert_eq!(first, again);
    // Queued behind the CLI's goal; this sender declared no session.
    assert_eq!(first["verdict"]["goals_ahead"], 1, "{first}");
    assert!(first["origin"]["zid"].is_null(), "{first}");
    assert_eq!(first["origin"]["direct_peer"], false, "{first}");

    // Bad input of every kind is refused, with the reason.
    let big = format!(r#"{{"seq":1,"sender":"{}"}}"#, "x".repeat(4000));
    for (kind, payload, reason) in [
        ("goal", "{not json", "malformed"),
        (
            "goal",
            r#"{"seq":1,"sender":"t","x_m":1,"y_m":1,"speed":9}"#,
            "unknown field",
        ),
        (
            "goal",
            r#"{"seq":1,"sender":"t","x_m":1e400,"y_m":1}"#,
            "malformed",
        ),
        (
            "goal",
            r#"{"seq":8,"sender":"t","x_m":1000.0,"y_m":1.5}"#,
            "outside the map",
        ),
        (
            "goal",
            r#"{"seq":6,"sender":"t","x_m":2.0,"y_m":2.0}"#,
            "older",
        ),
        (
            "initial_pose",
            r#"{"seq":9,"sender":"t","x_m":1000.0,"y_m":1.0,"theta_rad":0}"#,
            "outside the map",
        ),
        (
            "initial_pose",
            r#"{"seq":10,"sender":"t","x_m":1.0,"y_m":1.0,"theta_rad":0,"sigma_xy_m":-1}"#,
            "sigma_xy_m",
        ),
        ("cancel", big.as_str(), "at most 1024"),
        ("teleport", "{}", "unknown command"),
    ] {
        let reply = command(&session, kind, payload);
        assert_eq!(reply["outcome"], "refused", "{kind} {payload}: {reply}");
        assert!(
            reply["reason"].as_str().unwrap().contains(reason),
            "{kind}: {reply}"
        );
    }
    // A flood of malformed commands: all refused, the bridge stays up.
    for k in 0..200 {
        let reply = command(
            &session,
            "estop",
            &format!("{{\"seq\":{k},\"engage\":\"yes\"}}"),
        );
        assert_eq!(reply["outcome"], "refused");
    }

    // A remote e-stop is acknowledged once motion control holds it; its release is separate.
    let stop = command(
        &session,
        "estop",
        r#"{"seq":20,"sender":"t","engage":true}"#,
    );
    assert_eq!(stop["outcome"], "accepted", "{stop}");
    let state = remote_one("arena1", "estop_state", &endpoint).expect("estop_state");
    assert_eq!(state["latched"], true, "{state}");
    assert_eq!(state["source"], "bridge:t", "{state}");
    let release = command(
        &session,
        "estop",
        r#"{"seq":21,"sender":"t","engage":false}"#,
    );
    assert_eq!(release["outcome"], "accepted", "{release}");
    let cancel = command(&session, "cancel", r#"{"seq":22,"sender":"t"}"#);
    assert_eq!(cancel["outcome"], "accepted", "{cancel}");

    // A viewer joining now learns what became of the goals: the latched goal history.
    let goal_id = reply["goal_id"].as_u64().unwrap();
    let ended = strata_runtime::clock::wait_until(UP, || {
        let history = remote_one("arena1", "goal_history", &endpoint)?;
        let record = history["records"]
            .as_array()?
            .iter()
            .find(|r| r["goal_id"].as_u64() == Some(goal_id))?
            .clone();
        (record["state"] == "cancelled").then_some(record)
    });
    assert!(
        ended.is_some(),
        "the cancelled goal in goal_history; log:\n{}",
        d.log()
    );

    drop(session);
    bridge_survived_and_stops(d);
}

/// The bridge never fell over; the deployment then stops cleanly.
fn bridge_survived_and_stops(mut d: Deployment) {
    let health = d.wait_running(UP);
    assert_eq!(
        process(&health, "bridge").n_restarts,
        0,
        "the bridge never fell over"
    );
    assert!(d.stop().success());
    d.assert_clean();
}

/// The `k`th bad command of the flood: malformed, oversized, out of range, non-finite, of
/// unknown fields or wrong types, for every kind.
fn bad_command(k: u64) -> (&'static str, String) {
    match k % 8 {
        0 => ("goal", "{not json".to_string()),
        1 => (
            "goal",
            format!(
                r#"{{"seq":{k},"sender":"flood","pad":"{}"}}"#,
                "x".repeat(1500)
            ),
        ),
        2 => (
            "goal",
            format!(r#"{{"seq":{k},"sender":"flood","x_m":1000.0,"y_m":1.0}}"#),
        ),
        3 => (
            "goal",
            format!(r#"{{"seq":{k},"sender":"flood","x_m":1e400,"y_m":1.0}}"#),
        ),
        4 => (
            "goal",
            format!(r#"{{"seq":{k},"sender":"flood","x_m":1.0,"y_m":1.0,"speed":9}}"#),
        ),
        5 => ("cancel", format!(r#"{{"seq":"{k}","sender":"flood"}}"#)),
        6 => (
            "estop",
            format!(r#"{{"seq":{k},"sender":"flood","engage":"yes"}}"#),
        ),
        _ => (
            "estop",
            format!(r#"{{"seq":{k},"sender":"flood","engage":false}}"#),
        ),
    }
}

#[test]
fn ten_thousand_bad_commands_are_refused_while_valid_goals_are_carried_out() {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;
    use zenoh::Wait;
    let _serial = serial();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // The default command rate (5 per kind per second); no `estop_release`.
    let text = arena_taking_commands(&endpoint, "commands = [\"goal\", \"cancel\", \"estop\"]");
    let prefix = unique("flood");
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("arena.toml");
    std::fs::write(&manifest, text).unwrap();
    let d = Deployment::start_manifest_with(dir, manifest, prefix, &["--time-scale", "2"]);
    d.wait_running(UP);
    let session = viewer_session(port);

    let valid = [(6.3, 1.5), (4.9, 3.0), (1.0, 3.0), (1.0, 1.0)];
    let mut goal_ids = Vec::new();
    let mut seq = 0;
    let mut send_valid = |session: &zenoh::Session, i: usize| {
        let (x, y) = valid[i];
        // The first waits for the planner's map (each try a new number: a retry of the same
        // number would get the same answer).
        let reply = strata_runtime::clock::wait_until(UP, || {
            seq += 1;
            let payload = format!(r#"{{"seq":{seq},"sender":"operator","x_m":{x},"y_m":{y}}}"#);
            let r = command(session, "goal", &payload);
            (r["reason"] != "no map yet: the planner publishes it").then_some(r)
        })
        .expect("a reply once the map is there");
        assert_eq!(reply["outcome"], "accepted", "valid goal {i}: {reply}");
        goal_ids.push(reply["goal_id"].as_u64().unwrap());
    };
    send_valid(&session, 0);

    // 10,000 bad commands in waves of 250 queries in flight, a valid goal between waves now and
    // then (within the rate limit): every bad one is answered and refused, every valid one
    // accepted.
    let (replies, accepted) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let total = 10_000u64;
    let mut sent = 0u64;
    let mut next_valid = 1;
    while sent < total {
        for _ in 0..250 {
            let (kind, payload) = bad_command(sent);
            let (replies, accepted) = (Arc::clone(&replies), Arc::clone(&accepted));
            // Block, not Drop: a reply inherits its query's congestion control, and with Drop
            // Zenoh may drop replies when 250 come back at once on a loaded machine (one CI run
            // on 2026-12-20: 1473 of 1500 answered). This test counts every answer.
            session
                .get(format!("strata/arena1/cmd/{kind}"))
                .payload(payload)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .timeout(Duration::from_secs(20))
                .callback(move |reply| {
                    let Ok(sample) = reply.result() else { return };
                    replies.fetch_add(1, Ordering::Relaxed);
                    let v: serde_json::Value =
                        serde_json::from_slice(&sample.payload().to_bytes()).unwrap_or_default();
                    if v["outcome"] != "refused" {
                        accepted.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .unwrap();
            sent += 1;
        }
        let answered = strata_runtime::clock::wait_until(Duration::from_secs(30), || {
            (replies.load(Ordering::Relaxed) >= sent).then_some(())
        });
        assert!(
            answered.is_some(),
            "{} of {sent} answered; log:\n{}",
            replies.load(Ordering::Relaxed),
            d.log()
        );
        if sent.is_multiple_of(2500) && next_valid < valid.len() {
            send_valid(&session, next_valid);
            next_valid += 1;
        }
    }
    assert_eq!(replies.load(Ordering::Relaxed), total);
    assert_eq!(
        accepted.load(Ordering::Relaxed),
        0,
        "no bad command accepted"
    );
    while next_valid < valid.len() {
        send_valid(&session, next_valid);
        next_valid += 1;
    }

    // A burst of valid cancels (of a goal that does not exist) over the rate limit: only what
    // the rate allows is accepted, the rest refused as over the rate.
    let mut over = 0;
    for k in 0..30 {
        let r = command(
            &session,
            "cancel",
            &format!(r#"{{"seq":{},"sender":"burst","goal_id":999999}}"#, k + 1),
        );
        if r["outcome"] == "refused" {
            assert!(r["reason"].as_str().unwrap().starts_with("over "), "{r}");
            over += 1;
        }
    }
    assert!(over >= 20, "{over} of 30 refused as over the rate");

    // The robot carries out the four valid goals.
    let done = strata_runtime::clock::wait_until(Duration::from_secs(120), || {
        let history = remote_one("arena1", "goal_history", &endpoint)?;
        let records = history["records"].as_array()?.clone();
        goal_ids
            .iter()
            .all(|id| {
                records
                    .iter()
                    .any(|r| r["goal_id"].as_u64() == Some(*id) && r["state"] == "succeeded")
            })
            .then_some(records)
    });
    assert!(
        done.is_some(),
        "goals {goal_ids:?} succeeded; history {:?}; log:\n{}",
        remote_one("arena1", "goal_history", &endpoint),
        d.log()
    );
    drop(session);
    bridge_survived_and_stops(d);
}

/// A Zenoh session connected to the bridge on `port`, as `user` with `password` (none: no
/// authentication); `None` when Zenoh refuses to open it.
fn session_as(port: u16, user: Option<(&str, &str)>) -> Option<zenoh::Session> {
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    let mut settings = vec![
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", "[]".to_string()),
        ("connect/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
    ];
    if let Some((user, password)) = user {
        settings.push((
            "transport/auth/usrpwd",
            format!(r#"{{ user: "{user}", password: "{password}" }}"#),
        ));
    }
    for (key, value) in settings {
        config.insert_json5(key, &value).unwrap();
    }
    zenoh::open(config).wait().ok()
}

/// What a session gets from robot r1 in 3 s: ground-truth samples, and the reply to a goal
/// command, if it is answered at all.
fn what_it_gets(session: &zenoh::Session) -> (usize, Option<serde_json::Value>) {
    use zenoh::Wait;
    let sub = session
        .declare_subscriber("strata/r1/ground_truth")
        .with(zenoh::handlers::FifoChannel::new(1000))
        .wait()
        .unwrap();
    let watch = strata_runtime::clock::Stopwatch::start();
    let replies = session
        .get("strata/r1/cmd/goal")
        .payload(r#"{"seq":1,"sender":"auth-test","x_m":1.0,"y_m":1.0}"#)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .timeout(Duration::from_secs(3))
        .wait()
        .unwrap();
    let answered = replies.into_iter().find_map(|r| {
        let sample = r.result().ok()?;
        serde_json::from_slice(&sample.payload().to_bytes()).ok()
    });
    // A query nobody can answer returns at once: listen the full 3 s either way.
    strata_runtime::clock::pause(Duration::from_secs(3).saturating_sub(watch.elapsed()));
    let mut n = 0;
    while let Ok(Some(_)) = sub.try_recv() {
        n += 1;
    }
    (n, answered)
}

#[test]
fn with_authentication_and_access_control_only_known_users_see_and_only_operators_command() {
    let _serial = serial();
    let port = free_port();
    let prefix = unique("auth");
    let dir = TempDir::new(&prefix);
    // The robot's Zenoh config file: user/password authentication against a dictionary, and
    // an access-control list: viewers watch, operators also command.
    let credentials = dir.0.join("credentials.txt");
    std::fs::write(&credentials, "viewer:viewerpw\noperator:operatorpw\n").unwrap();
    let zenoh_file = dir.0.join("zenoh.json5");
    std::fs::write(
        &zenoh_file,
        format!(
            r#"{{
  transport: {{ auth: {{ usrpwd: {{ user: "r1", password: "robotpw", dictionary_file: "{}" }} }} }},
  access_control: {{
    enabled: true,
    default_permission: "deny",
    rules: [
      {{ id: "watch", permission: "allow", flows: ["ingress", "egress"],
        messages: ["put", "declare_subscriber", "query", "reply", "liveliness_token",
                   "declare_liveliness_subscriber", "liveliness_query"],
        key_exprs: ["strata/r1/*", "strata/r1/process/*"] }},
      {{ id: "command", permission: "allow", flows: ["ingress", "egress"],
        messages: ["query", "reply", "declare_queryable"],
        key_exprs: ["strata/r1/cmd/*"] }},
    ],
    subjects: [
      {{ id: "viewers", usernames: ["viewer", "operator"] }},
      {{ id: "operators", usernames: ["operator"] }},
    ],
    policies: [
      {{ rules: ["watch"], subjects: ["viewers"] }},
      {{ rules: ["command"], subjects: ["operators"] }},
    ],
  }},
}}"#,
            credentials.display()
        ),
    )
    .unwrap();
    let processes = format!(
        r#"{SIM_AND_TELEOP}
[[process]]
name = "bridge"
service = "bridge"
depends_on = ["sim"]
[process.config]
topics = [{{ name = "ground_truth", rate_hz = 20.0 }}]
commands = ["goal"]
zenoh = {{ listen = ["tcp/127.0.0.1:{port}"], config_file = "{}" }}
"#,
        zenoh_file.display()
    );
    let d = Deployment::start_in(dir, prefix, "auth", &processes, &[]);
    d.wait_running(UP);

    // The operator sees the robot and is answered (the goal is refused for want of a map:
    // there is no planner here, but the bridge heard it).
    let operator = session_as(port, Some(("operator", "operatorpw"))).expect("operator session");
    let seen = strata_runtime::clock::wait_until(UP, || {
        let (n, answered) = what_it_gets(&operator);
        answered.filter(|_| n > 0)
    });
    let reply =
        seen.unwrap_or_else(|| panic!("the operator watches and commands; log:\n{}", d.log()));
    // The bridge names who could have sent it, from its access-control list.
    assert_eq!(
        reply["origin"]["user"], "one of [operator] (by the access-control list)",
        "{reply}"
    );
    // A viewer sees it but its commands reach nothing.
    let viewer = session_as(port, Some(("viewer", "viewerpw"))).expect("viewer session");
    let (n, answered) = what_it_gets(&viewer);
    assert!(n > 0, "the viewer watches");
    assert!(answered.is_none(), "a viewer's command is not even heard");
    drop((operator, viewer));
    // No password, or the wrong one: nothing in, nothing out.
    for (who, user) in [
        ("no password", None),
        ("the wrong password", Some(("operator", "guess"))),
        ("an unknown user", Some(("mallory", "operatorpw"))),
    ] {
        if let Some(s) = session_as(port, user) {
            let (n, answered) = what_it_gets(&s);
            assert_eq!((n, answered), (0, None), "{who}: nothing");
        }
    }
    bridge_survived_and_stops(d);
}

/// `strata bench isolation` in network namespaces it makes (root with iproute2, as `.ci/run`
/// has; ignored elsewhere, and a failure, not a skip, when asked for without them). The robot's loops
/// run on in every state — no bridge, a viewer, a stopped viewer, a cut link — and once the link
/// is back the viewer has the robot online within 2 s.
#[test]
#[ignore = "needs root and iproute2 (network namespaces)"]
fn the_loops_run_on_whatever_the_viewer_does_and_the_viewer_is_live_within_2_s_of_the_link() {
    let _serial = serial();
    // SAFETY: plain syscall.
    let root = unsafe { libc::geteuid() } == 0;
    let have_ip = Command::new("ip").arg("-V").output().is_ok();
    assert!(
        root && have_ip,
        "network namespaces need root (root: {root}) and iproute2's `ip` (found: {have_ip})"
    );
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/robot.toml");
    let port = free_port().to_string();
    let v = strata_json(&[
        "bench",
        "isolation",
        "--manifest",
        manifest.to_str().unwrap(),
        "--seconds",
        "4",
        "--port",
        &port,
        "--json",
    ]);
    let states: Vec<&str> = v["states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["state"].as_str().unwrap())
        .collect();
    assert_eq!(
        states,
        ["no_bridge", "viewer", "viewer_stopped", "link_cut"],
        "{v}"
    );
    for s in v["states"].as_array().unwrap() {
        for lp in ["motion", "behaviors"] {
            let p = &s[lp];
            // 4 s of a 200 Hz and a 20 Hz loop: most of their periods arrived.
            let least = if lp == "motion" { 400 } else { 40 };
            assert!(p["samples"].as_u64().unwrap() >= least, "{lp}: {s}");
            let (p50, p99) = (p["p50_ms"].as_f64().unwrap(), p["p99_ms"].as_f64().unwrap());
            assert!(p50 > 0.0 && p99 >= p50, "{s}");
        }
    }
    // The remote side's states do not reach the loops: each state's p99 within a noise band of
    // the run without a bridge (3x plus 2 ms: identical runs on this shared 2-core machine
    // differ by up to 1.6x at p99; a loop that waits on the viewer or the link would lose
    // whole periods, or seconds while the viewer is stopped or the link is down).
    let states = v["states"].as_array().unwrap();
    for lp in ["motion", "behaviors"] {
        let alone = states[0][lp]["p99_ms"].as_f64().unwrap();
        for s in &states[1..] {
            let p99 = s[lp]["p99_ms"].as_f64().unwrap();
            assert!(
                p99 <= 3.0 * alone + 2.0,
                "{lp} p99 {p99} ms in {} against {alone} ms without a bridge: {v}",
                s["state"]
            );
        }
    }
    // The cut was real: by its end the viewer no longer had the robot online.
    let cut = &v["states"][3];
    assert_ne!(cut["viewer_presence"], "online", "{cut}");
    assert_eq!(v["states"][1]["viewer_presence"], "online", "{v}");
    let back = v["link_back_online_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("the viewer never came back: {v}"));
    assert!(back <= 2.0, "online {back} s after the link came back");
    // The namespaces are gone.
    let left = Command::new("ip").args(["netns", "list"]).output().unwrap();
    assert!(
        !String::from_utf8_lossy(&left.stdout).contains("strata-iso-"),
        "namespaces left behind"
    );
}
