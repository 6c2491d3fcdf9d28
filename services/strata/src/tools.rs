//! Inspection of a running deployment: `strata status`, `strata topic list|echo|hz`.

use std::io::Write;
use std::time::Duration;

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use strata_interfaces::catalogue::{self, SliceTopic, Topic, TopicVisitor, HEALTH};
use strata_interfaces::msg::DeploymentHealth;
use strata_interfaces::Message;
use strata_runtime::clock::{wait_until, Stopwatch};
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::{signals, Clock, Node};

/// Which deployment a tool looks at.
#[derive(Debug, Clone, clap::Args)]
pub struct Target {
    /// The deployment's manifest (its iceoryx2 prefix is read from it).
    #[arg(long, conflicts_with = "prefix")]
    pub manifest: Option<std::path::PathBuf>,
    /// The deployment's iceoryx2 prefix.
    #[arg(long)]
    pub prefix: Option<String>,
}

impl Target {
    /// The deployment's iceoryx2 config.
    pub fn iox(&self) -> anyhow::Result<IoxConfig> {
        let prefix = match (&self.manifest, &self.prefix) {
            (Some(path), _) => strata_runtime::Manifest::load(path)?.prefix,
            (None, Some(prefix)) => prefix.clone(),
            (None, None) => bail!("name the deployment with --manifest <file> or --prefix <p>"),
        };
        Ok(IoxConfig::for_prefix(&prefix)?)
    }

    fn node(&self, role: &str) -> anyhow::Result<Node> {
        let iox = self.iox()?;
        // Tools do not know the deployment's epoch; stamps they write are their own time.
        let node = Node::create(
            &format!("{role}-{}", std::process::id()),
            &iox,
            Clock::start(1.0)?,
        )?;
        Ok(node)
    }
}

/// Removes what a tool's own node left under a prefix nobody else uses (a tool started when no
/// deployment ran, or one that outlived it).
pub fn cleanup_if_unused(target: &Target) {
    if let Ok(iox) = target.iox() {
        if iox::alive_nodes(&iox).is_empty() {
            iox::cleanup_dead_nodes(&iox);
            let _ = iox::remove_all(&iox);
        }
    }
}

/// The latest deployment health, waiting up to `timeout` for the supervisor's latched sample.
pub fn read_health(target: &Target, timeout: Duration) -> anyhow::Result<DeploymentHealth> {
    let iox = target.iox()?;
    if !iox.root_dir().exists() {
        bail!(
            "no deployment under iceoryx2 prefix `{}`; is the deployment running?",
            iox.prefix()
        );
    }
    let node = target.node("status")?;
    let sub = node.subscriber(HEALTH)?;
    let health = wait_until(timeout, || sub.take_latest().ok().flatten());
    health.with_context(|| {
        format!(
            "no health report from a supervisor under prefix `{}` within {:?}; is the deployment running?",
            node.config().prefix(),
            timeout
        )
    })
}

/// `strata estop`: sends an engage (or release) that must reach a listener.
pub fn estop(target: &Target, engage: bool) -> anyhow::Result<()> {
    let node = target.node("estop")?;
    let publisher = node.publisher(strata_interfaces::catalogue::ESTOP)?;
    let msg = strata_interfaces::msg::EmergencyStop {
        engage: strata_interfaces::Flag::new(engage),
        source: strata_interfaces::Name::new("cli").unwrap_or_default(),
        ..Default::default()
    };
    // A new publisher connects to the subscribers on its first sends; retry briefly.
    let sent = wait_until(Duration::from_secs(2), || publisher.publish(msg).ok());
    // iceoryx2 discards samples of a publisher that leaves before a subscriber connected to it:
    // stay long enough for the receivers (woken by the notification) to read it.
    if sent.is_some() {
        strata_runtime::clock::pause(Duration::from_millis(500));
    }
    drop(publisher);
    drop(node);
    cleanup_if_unused(target);
    sent.map(|_| ()).context(
        "no process received the emergency stop (is motion control running under this prefix?)",
    )
}

/// `strata hop`: gives the hopper controller a new apex target and waits until it takes it.
pub fn hop(target: &Target, apex_m: f64) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{HOPPER_STATUS, HOPPER_TARGET};
    if !apex_m.is_finite() {
        bail!("the apex height must be a finite number");
    }
    let node = target.node("hop")?;
    let status = node.subscriber(HOPPER_STATUS)?;
    let publisher = node.publisher(HOPPER_TARGET)?;
    let msg = strata_interfaces::msg::HopperTarget {
        apex_m,
        source: strata_interfaces::Name::new("cli").unwrap_or_default(),
        ..Default::default()
    };
    // Sent until the controller's status shows the target (its first sends may precede the
    // connection), for at most 3 s.
    let taken = wait_until(Duration::from_secs(3), || {
        let _ = publisher.publish(msg);
        strata_runtime::clock::pause(Duration::from_millis(50));
        status
            .take_latest()
            .ok()
            .flatten()
            .filter(|s| (s.target_apex_m - apex_m).abs() < 1e-9)
    });
    drop(publisher);
    drop(status);
    drop(node);
    cleanup_if_unused(target);
    taken.map(|_| ()).context(
        "the hopper controller did not take the target (is hopper_control running under this \
         prefix, and is the height within its range? its log says why it refused)",
    )
}

/// `strata goal`: queues a goal with the executive and waits until the mission counts it.
pub fn goal(
    target: &Target,
    x_m: f64,
    y_m: f64,
    theta_rad: Option<f64>,
    tolerance_m: f64,
) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{GOAL, MISSION_STATUS};
    use strata_interfaces::msg::{Goal, GoalKind, Pose2D};
    if !(x_m.is_finite() && y_m.is_finite() && theta_rad.is_none_or(f64::is_finite)) {
        bail!("the goal must be finite numbers");
    }
    if !(tolerance_m.is_finite() && tolerance_m >= 0.0) {
        bail!("--tolerance must be a finite number ≥ 0");
    }
    let node = target.node("goal")?;
    let status = node.subscriber(MISSION_STATUS)?;
    let publisher = node.publisher(GOAL)?;
    let before = wait_until(Duration::from_secs(1), || {
        status.take_latest().ok().flatten()
    })
    .map_or(0, |s| s.n_goals);
    // An id of our own, so the goal can be cancelled by it.
    let goal_id = (u64::from(std::process::id()) << 20)
        | (strata_runtime::clock::monotonic_ns() >> 10 & 0xFFFFF);
    let msg = Goal {
        goal_id,
        pose: Pose2D {
            x_m,
            y_m,
            theta_rad: theta_rad.unwrap_or(0.0),
        },
        tolerance_m,
        kind: strata_interfaces::EnumField::new(if theta_rad.is_some() {
            GoalKind::Pose
        } else {
            GoalKind::Position
        }),
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    // The executive acknowledges by counting the goal in `mission_status`.
    let acked = sent.and_then(|_| {
        wait_until(Duration::from_secs(3), || {
            status
                .take_latest()
                .ok()
                .flatten()
                .filter(|s| s.n_goals > before)
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    let s =
        acked.context("the executive did not acknowledge the goal (is the deployment running?)")?;
    println!(
        "goal {goal_id} queued: ({x_m}, {y_m}); the mission has {} goals",
        s.n_goals
    );
    Ok(())
}

/// `strata localize set-pose`: gives the localizer an initial pose and waits until its status
/// counts it taken or refused.
pub fn set_pose(
    target: &Target,
    x_m: f64,
    y_m: f64,
    theta_rad: f64,
    sigma_xy_m: f64,
    sigma_theta_rad: f64,
) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{INITIAL_POSE, LOCALIZATION_STATUS};
    use strata_interfaces::msg::{Pose2D, PoseEstimate};
    if ![x_m, y_m, theta_rad].iter().all(|v| v.is_finite()) {
        bail!("the pose must be finite numbers");
    }
    if ![sigma_xy_m, sigma_theta_rad]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    {
        bail!("--sigma-xy and --sigma-theta must be finite numbers ≥ 0");
    }
    let node = target.node("set-pose")?;
    let status = node.subscriber(LOCALIZATION_STATUS)?;
    let publisher = node.publisher(INITIAL_POSE)?;
    let before = wait_until(Duration::from_secs(2), || {
        status.take_latest().ok().flatten()
    })
    .context("no localization status (is a localizer running under this prefix?)")?;
    let msg = PoseEstimate {
        pose: Pose2D {
            x_m,
            y_m,
            theta_rad,
        },
        covariance: PoseEstimate::diagonal(sigma_xy_m, sigma_theta_rad),
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    let answer = sent.and_then(|_| {
        wait_until(Duration::from_secs(3), || {
            status.take_latest().ok().flatten().filter(|s| {
                s.poses_set > before.poses_set || s.poses_refused > before.poses_refused
            })
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    let s = answer.context("the localizer did not answer the pose (is it running?)")?;
    if s.poses_refused > before.poses_refused {
        bail!(
            "the localizer refused ({x_m}, {y_m}): off the map, in an obstacle, or not finite              (its log names the nearest free cell)"
        );
    }
    println!("pose ({x_m}, {y_m}, {theta_rad}) taken: the localizer starts again around it");
    Ok(())
}

/// `strata cancel`: cancels one goal, or the current goal and the queue.
pub fn cancel(target: &Target, goal_id: u64) -> anyhow::Result<()> {
    use strata_interfaces::catalogue::{CANCEL, MISSION_STATUS};
    use strata_interfaces::msg::{Cancel, MissionState};
    let node = target.node("cancel")?;
    let status = node.subscriber(MISSION_STATUS)?;
    let publisher = node.publisher(CANCEL)?;
    let msg = Cancel {
        goal_id,
        ..Default::default()
    };
    let sent = wait_until(Duration::from_secs(2), || {
        publisher.publish(msg).ok().filter(|n| *n > 0)
    });
    // Acknowledged when the mission shows the goal cancelled; a queued goal shows nothing, so
    // give the executive time to read the event instead.
    let acked = sent.and_then(|_| {
        wait_until(Duration::from_secs(1), || {
            status.take_latest().ok().flatten().filter(|s| {
                s.state.get() == Ok(MissionState::Cancelled)
                    && (goal_id == 0 || s.goal_id == goal_id)
            })
        })
    });
    drop((publisher, status, node));
    cleanup_if_unused(target);
    sent.context("no executive received the cancel (is the deployment running?)")?;
    match acked {
        Some(s) => println!("goal {} cancelled", s.goal_id),
        None => println!("cancel sent"),
    }
    Ok(())
}

/// `strata status`.
pub fn status(target: &Target, json: bool) -> anyhow::Result<()> {
    let health = read_health(target, Duration::from_secs(3))?;
    print_health(&health, json)
}

/// `strata status --remote <robot_id>`: the robot's `health` from its bridge over Zenoh.
pub fn status_remote(remote: &Remote, json: bool) -> anyhow::Result<()> {
    use zenoh::Wait;
    let rows = catalogue::topics();
    let known: Vec<&str> = rows.iter().map(|r| r.type_name).collect();
    let session = remote.session()?;
    let key = strata_bridge::wire::key(&remote.robot_id, "health");
    let replies = session
        .get(&key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .timeout(Duration::from_secs(3))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let mut health = None;
    for reply in replies {
        if let Ok(sample) = reply.result() {
            let encoding = sample.encoding().to_string();
            let value =
                strata_bridge::wire::decode(&encoding, &sample.payload().to_bytes(), &known)?;
            health = Some(serde_json::from_value::<DeploymentHealth>(value)?);
            break;
        }
    }
    let _ = session.close().wait();
    let Some(health) = health else {
        bail!(
            "no health from robot `{}`; is its bridge reachable and does it carry `health`?",
            remote.robot_id
        );
    };
    print_health(&health, json)
}

fn print_health(health: &DeploymentHealth, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(health)?);
        return Ok(());
    }
    let now_ns = health.header.stamp_ns;
    println!(
        "deployment {} (supervisor pid {}, deployment time {:.1} s)",
        health.deployment.as_str().unwrap_or("?"),
        health.supervisor_pid,
        now_ns as f64 * 1e-9
    );
    println!(
        "{:<16} {:<11} {:>8} {:>8} {:>14} {:>9} {:>7} {:>11}",
        "PROCESS", "STATE", "PID", "RESTARTS", "HEARTBEAT AGO", "OVERRUNS", "STALE", "SEND ERRORS"
    );
    for p in health.processes.as_slice()? {
        let ago = if p.last_heartbeat_ns == 0 {
            "-".to_string()
        } else {
            format!(
                "{:.0} ms",
                now_ns.saturating_sub(p.last_heartbeat_ns) as f64 * 1e-6
            )
        };
        let state = p
            .state
            .get()
            .map(|s| s.to_string())
            .unwrap_or_else(|e| e.to_string());
        println!(
            "{:<16} {:<11} {:>8} {:>8} {:>14} {:>9} {:>7} {:>11}",
            p.process.as_str().unwrap_or("?"),
            state,
            p.pid,
            p.n_restarts,
            ago,
            p.n_overruns,
            p.n_stale_inputs,
            p.n_send_errors
        );
    }
    Ok(())
}

/// `strata topic list`.
pub fn topic_list(target: &Target, json: bool) -> anyhow::Result<()> {
    let iox = target.iox()?;
    let mut rows: Vec<(String, String, usize, usize)> = Vec::new();
    ipc::Service::list(iox.iceoryx2(), |service| {
        let name = service.static_details.name().to_string();
        let is_pubsub = matches!(
            service.static_details.messaging_pattern(),
            iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(
                _
            )
        );
        if let (Some(topic), true) = (iox::topic_of(&name), is_pubsub) {
            let (n_alive, n_dead) = service
                .dynamic_details
                .as_ref()
                .map(|d| {
                    let alive = d
                        .nodes
                        .iter()
                        .filter(|n| matches!(n, iceoryx2::node::NodeState::Alive(_)))
                        .count();
                    (alive, d.nodes.len() - alive)
                })
                .unwrap_or((0, 0));
            rows.push((topic.to_string(), String::new(), n_alive, n_dead));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("cannot list services: {e:?}"))?;
    let catalogue = catalogue::topics();
    for row in &mut rows {
        row.1 = catalogue
            .iter()
            .find(|t| t.name == row.0)
            .map(|t| t.type_name.to_string())
            .unwrap_or_else(|| "(not in the catalogue)".into());
    }
    rows.sort();
    if json {
        for (name, type_name, n_pub, n_sub) in &rows {
            println!(
                "{}",
                serde_json::json!({"topic": name, "type": type_name, "nodes": n_pub, "dead_nodes": n_sub})
            );
        }
    } else {
        println!(
            "{:<20} {:<30} {:>5} {:>4}",
            "TOPIC", "TYPE", "NODES", "DEAD"
        );
        for (name, type_name, n_pub, n_sub) in &rows {
            println!("{name:<20} {type_name:<30} {n_pub:>5} {n_sub:>4}");
        }
    }
    Ok(())
}

struct Echo<'a> {
    node: &'a Node,
    count: Option<u64>,
    timeout: Option<Duration>,
    result: anyhow::Result<u64>,
}

impl TopicVisitor for Echo<'_> {
    fn visit<T: Message>(&mut self, topic: Topic<T>) {
        self.result = (|| {
            let sub = self.node.subscriber(topic)?;
            let out = std::io::stdout();
            let mut n = 0u64;
            let watch = Stopwatch::start();
            while !signals::termination_requested()
                && self.count.is_none_or(|c| n < c)
                && self.timeout.is_none_or(|t| watch.elapsed() < t)
            {
                match sub.receive()? {
                    Some(msg) => {
                        let mut lock = out.lock();
                        serde_json::to_writer(&mut lock, &msg)?;
                        writeln!(lock)?;
                        n += 1;
                    }
                    None => strata_runtime::clock::pause(Duration::from_millis(2)),
                }
            }
            Ok(n)
        })();
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        self.result = (|| {
            let sub = self.node.slice_subscriber(topic)?;
            let mut n = 0u64;
            let watch = Stopwatch::start();
            while !signals::termination_requested()
                && self.count.is_none_or(|c| n < c)
                && self.timeout.is_none_or(|t| watch.elapsed() < t)
            {
                let got = sub.for_each(|header, bytes| {
                    println!(
                        "{}",
                        serde_json::json!({"header": header, "payload_bytes": bytes.len()})
                    );
                })?;
                n += got as u64;
                if got == 0 {
                    strata_runtime::clock::pause(Duration::from_millis(2));
                }
            }
            Ok(n)
        })();
    }
}

/// `strata topic echo`: prints messages as JSON lines.
pub fn topic_echo(
    target: &Target,
    topic: &str,
    count: Option<u64>,
    timeout: Option<Duration>,
) -> anyhow::Result<()> {
    let node = target.node("echo")?;
    let mut echo = Echo {
        node: &node,
        count,
        timeout,
        result: Ok(0),
    };
    if !catalogue::visit_topic(topic, &mut echo) {
        bail!(
            "unknown topic `{topic}`; the catalogue has: {}",
            catalogue::TOPIC_NAMES.join(", ")
        );
    }
    echo.result.map(|_| ())
}

struct Hz<'a> {
    node: &'a Node,
    window: Duration,
    result: anyhow::Result<(u64, Vec<u64>)>,
}

impl TopicVisitor for Hz<'_> {
    fn visit<T: Message>(&mut self, topic: Topic<T>) {
        self.result = (|| {
            let sub = self.node.subscriber(topic)?;
            let mut stamps = Vec::new();
            let watch = Stopwatch::start();
            while watch.elapsed() < self.window && !signals::termination_requested() {
                let n = sub.for_each(|m| stamps.push(m.header().stamp_ns))?;
                if n == 0 {
                    strata_runtime::clock::pause(Duration::from_millis(1));
                }
            }
            Ok((stamps.len() as u64, stamps))
        })();
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        self.result = (|| {
            let sub = self.node.slice_subscriber(topic)?;
            let mut stamps = Vec::new();
            let watch = Stopwatch::start();
            while watch.elapsed() < self.window && !signals::termination_requested() {
                let n = sub.for_each(|h, _| stamps.push(h.header().stamp_ns))?;
                if n == 0 {
                    strata_runtime::clock::pause(Duration::from_millis(1));
                }
            }
            Ok((stamps.len() as u64, stamps))
        })();
    }
}

/// Rate figures from `strata topic hz`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Rate {
    /// Messages received.
    pub messages: u64,
    /// Wall-clock rate, Hz.
    pub wall_hz: f64,
    /// Rate in deployment time, from the stamps, Hz.
    pub deployment_hz: f64,
}

/// `strata topic hz`: counts messages for `window` (wall time).
pub fn topic_hz(target: &Target, topic: &str, window: Duration) -> anyhow::Result<Rate> {
    let node = target.node("hz")?;
    let mut hz = Hz {
        node: &node,
        window,
        result: Ok((0, Vec::new())),
    };
    if !catalogue::visit_topic(topic, &mut hz) {
        bail!(
            "unknown topic `{topic}`; the catalogue has: {}",
            catalogue::TOPIC_NAMES.join(", ")
        );
    }
    let (n, stamps) = hz.result?;
    let deployment_hz = match (stamps.first(), stamps.last()) {
        (Some(&a), Some(&b)) if b > a && stamps.len() > 1 => {
            (stamps.len() - 1) as f64 / ((b - a) as f64 * 1e-9)
        }
        _ => 0.0,
    };
    Ok(Rate {
        messages: n,
        wall_hz: n as f64 / window.as_secs_f64(),
        deployment_hz,
    })
}

/// Where a remote tool finds a robot: its `robot_id` and the endpoints to connect to (none:
/// multicast scouting on the LAN).
#[derive(Debug, Clone)]
pub struct Remote {
    /// The robot's id (its bridge publishes `strata/<robot_id>/...`).
    pub robot_id: String,
    /// Zenoh endpoints to connect to, such as `tcp/192.168.1.20:7447`.
    pub connect: Vec<String>,
}

impl Remote {
    /// A Zenoh session of a remote tool: the viewer's, listening nowhere (scouting the LAN when
    /// no endpoint is given).
    fn session(&self) -> anyhow::Result<zenoh::Session> {
        anyhow::ensure!(
            strata_bridge::wire::valid_chunk(&self.robot_id),
            "`{}` is not a robot id",
            self.robot_id
        );
        strata_viewer::service::open_session(&self.connect, &[], None)
    }
}

/// `strata topic hz --remote`: one topic's rate as it arrives over Zenoh.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RemoteRate {
    /// The key listened to.
    pub key: String,
    /// The samples' type, from their encoding.
    pub type_name: String,
    /// Samples received in the window.
    pub messages: u64,
    /// Arrival rate, Hz (the viewer's clock).
    pub wall_hz: f64,
    /// Rate from the robot's stamps (deployment time), Hz.
    pub deployment_hz: f64,
    /// Payload bytes per second.
    pub bytes_per_s: f64,
}

/// `strata topic hz <topic> --remote <robot_id>`.
pub fn topic_hz_remote(
    remote: &Remote,
    topic: &str,
    window: Duration,
) -> anyhow::Result<RemoteRate> {
    anyhow::ensure!(
        strata_bridge::wire::valid_chunk(topic),
        "`{topic}` is not a topic name"
    );
    let session = remote.session()?;
    let key = strata_bridge::wire::key(&remote.robot_id, topic);
    let rows = remote_rates(&session, &key, window);
    strata_bridge::service::close_bounded(session, 2000);
    Ok(rows?
        .remove(&key)
        .unwrap_or_else(|| RemoteRate::none(key, "")))
}

/// `strata topic list --remote <robot_id>`: every topic the robot's bridge carries, with its
/// type and its rate over 2 s (latched topics from the bridge's queryable, so they show even
/// when they do not change).
pub fn topic_list_remote(remote: &Remote, json: bool) -> anyhow::Result<()> {
    use std::collections::BTreeMap;
    use zenoh::Wait;
    let session = remote.session()?;
    let all = format!("{}/{}/*", strata_bridge::wire::ROOT, remote.robot_id);
    let window = Duration::from_secs(2);
    let listen = std::thread::scope(|scope| {
        let streams = scope.spawn(|| remote_rates(&session, &all, window));
        let latched = session
            .get(&all)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .timeout(Duration::from_secs(2))
            .wait()
            .map(|replies| {
                replies
                    .into_iter()
                    .filter_map(|r| r.result().ok().cloned())
                    .map(|s| (s.key_expr().to_string(), s.encoding().to_string()))
                    .collect::<Vec<_>>()
            });
        (streams.join(), latched)
    });
    strata_bridge::service::close_bounded(session, 2000);
    let (streams, latched) = listen;
    let mut rows: BTreeMap<String, RemoteRate> =
        streams.map_err(|_| anyhow::anyhow!("the listening thread failed"))??;
    for (key, encoding) in latched.map_err(|e| anyhow::anyhow!("zenoh: {e}"))? {
        rows.entry(key.clone())
            .or_insert_with(|| RemoteRate::none(key, &encoding));
    }
    if rows.is_empty() {
        bail!(
            "nothing from robot `{}` in 2 s: is its bridge reachable?",
            remote.robot_id
        );
    }
    for r in rows.values() {
        if json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            println!(
                "{:<40} {:<32} {:>7.2} Hz {:>10.0} B/s",
                r.key, r.type_name, r.wall_hz, r.bytes_per_s
            );
        }
    }
    Ok(())
}

impl RemoteRate {
    /// A key seen with no sample counted (yet).
    fn none(key: String, encoding: &str) -> Self {
        Self {
            key,
            type_name: encoding
                .strip_prefix("application/json;")
                .unwrap_or(encoding)
                .to_string(),
            messages: 0,
            wall_hz: 0.0,
            deployment_hz: 0.0,
            bytes_per_s: 0.0,
        }
    }
}

/// Counts the samples of every key under `wildcard` for `window`: arrival rate, rate by the
/// robot's stamps, bytes per second.
fn remote_rates(
    session: &zenoh::Session,
    wildcard: &str,
    window: Duration,
) -> anyhow::Result<std::collections::BTreeMap<String, RemoteRate>> {
    use zenoh::Wait;
    let subscriber = session
        .declare_subscriber(wildcard)
        .with(zenoh::handlers::FifoChannel::new(100_000))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let watch = Stopwatch::start();
    let mut rows: std::collections::BTreeMap<String, RemoteRate> = Default::default();
    // Per key: the first and last robot stamps, and how many samples had one.
    let mut stamps: std::collections::HashMap<String, (u64, u64, u64)> = Default::default();
    while watch.elapsed() < window {
        let Ok(Some(sample)) = subscriber.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let key = sample.key_expr().to_string();
        let encoding = sample.encoding().to_string();
        let payload = sample.payload().to_bytes();
        let row = rows
            .entry(key.clone())
            .or_insert_with(|| RemoteRate::none(key.clone(), &encoding));
        row.messages += 1;
        row.bytes_per_s += payload.len() as f64;
        let stamp = serde_json::from_slice::<serde_json::Value>(&payload)
            .ok()
            .and_then(|v| v["header"]["stamp_ns"].as_u64());
        if let Some(t) = stamp {
            let e = stamps.entry(key).or_insert((t, t, 0));
            (e.0, e.1, e.2) = (e.0.min(t), e.1.max(t), e.2 + 1);
        }
    }
    for (key, row) in &mut rows {
        row.wall_hz = row.messages as f64 / window.as_secs_f64();
        row.bytes_per_s /= window.as_secs_f64();
        if let Some(&(first, last, n)) = stamps.get(key) {
            if last > first {
                row.deployment_hz = (n - 1) as f64 / ((last - first) as f64 * 1e-9);
            }
        }
    }
    Ok(rows)
}

/// Prints one remote sample as a JSON line; a sample of an unknown type or version is refused
/// (on standard error), never misread. Returns whether it was printed.
fn print_remote(sample: &zenoh::sample::Sample, known: &[&str]) -> anyhow::Result<bool> {
    let encoding = sample.encoding().to_string();
    let payload = sample.payload().to_bytes();
    match strata_bridge::wire::decode(&encoding, &payload, known) {
        Ok(value) => {
            let mut out = std::io::stdout().lock();
            serde_json::to_writer(&mut out, &value)?;
            writeln!(out)?;
            Ok(true)
        }
        Err(e) => {
            eprintln!("{}: {e}", sample.key_expr());
            Ok(false)
        }
    }
}

/// `strata topic echo <topic> --remote <robot_id>`: the robot's topic over Zenoh, as JSON lines
/// (latched state first, from the bridge's queryable).
pub fn topic_echo_remote(
    remote: &Remote,
    topic: &str,
    count: Option<u64>,
    timeout: Option<Duration>,
) -> anyhow::Result<()> {
    use zenoh::Wait;
    if !catalogue::TOPIC_NAMES.contains(&topic) {
        bail!(
            "unknown topic `{topic}`; the catalogue has: {}",
            catalogue::TOPIC_NAMES.join(", ")
        );
    }
    let rows = catalogue::topics();
    let known: Vec<&str> = rows.iter().map(|r| r.type_name).collect();
    let session = remote.session()?;
    let key = strata_bridge::wire::key(&remote.robot_id, topic);
    let z = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let subscriber = session
        .declare_subscriber(&key)
        .with(zenoh::handlers::RingChannel::new(64))
        .wait()
        .map_err(z)?;
    let mut n = 0u64;
    let watch = Stopwatch::start();
    // Latched state at once; never a blocking reply (a reply inherits the query's QoS).
    let replies = session
        .get(&key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .timeout(Duration::from_secs(2))
        .wait()
        .map_err(z)?;
    for reply in replies {
        if count.is_some_and(|c| n >= c) {
            break;
        }
        if let Ok(sample) = reply.result() {
            n += u64::from(print_remote(sample, &known)?);
        }
    }
    while !signals::termination_requested()
        && count.is_none_or(|c| n < c)
        && timeout.is_none_or(|t| watch.elapsed() < t)
    {
        if let Some(sample) = subscriber
            .recv_timeout(Duration::from_millis(100))
            .map_err(z)?
        {
            n += u64::from(print_remote(&sample, &known)?);
        }
    }
    drop(subscriber);
    let _ = session.close().wait();
    if count.is_some_and(|c| n < c) {
        bail!(
            "{n} of {} messages of `{topic}` from robot `{}` before the timeout; is its bridge \
             reachable?",
            count.unwrap_or(0),
            remote.robot_id
        );
    }
    Ok(())
}

/// Sends a remote command (`goal`, `cancel`, `estop`) to a robot's bridge and waits for its
/// reply, retrying with the same sequence number until one comes (the bridge answers a retry
/// with its first reply, so nothing is carried out twice). Prints the reply as JSON; a refusal
/// is an error.
pub fn remote_command(
    remote: &Remote,
    kind: &str,
    mut body: serde_json::Map<String, serde_json::Value>,
) -> anyhow::Result<()> {
    use zenoh::Wait;
    let sender = format!("cli-{}", std::process::id());
    body.insert("seq".into(), 1.into());
    body.insert("sender".into(), sender.into());
    let payload = serde_json::to_vec(&body)?;
    let session = remote.session()?;
    let reply = strata_bridge::service::send_command(
        &session,
        &remote.robot_id,
        kind,
        &payload,
        Duration::from_secs(10),
        &|| false,
    );
    let Some(reply) = reply else {
        bail!(
            "no reply from robot `{}` to `{kind}`: is its bridge reachable and does it take \
             commands?",
            remote.robot_id
        );
    };
    let _ = session.close().wait();
    println!("{}", serde_json::to_string(&reply)?);
    if reply.outcome == strata_bridge::command::Outcome::Refused {
        bail!("`{kind}` refused: {}", reply.reason);
    }
    Ok(())
}
