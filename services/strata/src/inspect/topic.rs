//! `strata topic list | echo | hz`: the catalogue's topics as a deployment publishes them,
//! read from shared memory, or over Zenoh from a robot's bridge (`--remote`).

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use iceoryx2::prelude::*;
use strata_interfaces::catalogue::{self, SliceTopic, Topic, TopicVisitor};
use strata_interfaces::Message;
use strata_runtime::clock::Stopwatch;
use strata_runtime::iox;
use strata_runtime::{signals, Node};

use super::{cleanup_if_unused, seconds, Remote, RemoteArgs, Target};

/// `strata topic`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List the deployment's topics (with `--remote`: what a robot's bridge carries, with rates).
    List {
        #[command(flatten)]
        target: Target,
        #[command(flatten)]
        remote: RemoteArgs,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Print a topic's messages as JSON lines (from a robot over Zenoh with `--remote`).
    Echo {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: Target,
        #[command(flatten)]
        remote: RemoteArgs,
        /// Stop after this many messages.
        #[arg(long, short = 'n')]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Measure a topic's rate (with `--remote`: as it arrives over Zenoh).
    Hz {
        /// The topic.
        topic: String,
        #[command(flatten)]
        target: Target,
        #[command(flatten)]
        remote: RemoteArgs,
        /// Measuring window, seconds.
        #[arg(long, default_value_t = 2.0)]
        window_s: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// `strata topic`: lists, echoes or measures topics, locally or over Zenoh with `--remote`.
pub fn run(command: Command) -> anyhow::Result<ExitCode> {
    strata_runtime::signals::install()?;
    match command {
        Command::List {
            target,
            remote,
            json,
        } => match remote.robot() {
            Some(robot) => topic_list_remote(&robot, json)?,
            None => topic_list(&target, json)?,
        },
        Command::Echo {
            topic,
            target,
            remote,
            count,
            timeout_s,
        } => {
            let timeout = timeout_s.map(|s| seconds(s, "--timeout-s")).transpose()?;
            match remote.robot() {
                Some(robot) => topic_echo_remote(&robot, &topic, count, timeout)?,
                None => {
                    let result = topic_echo(&target, &topic, count, timeout);
                    cleanup_if_unused(&target);
                    result?
                }
            }
        }
        Command::Hz {
            topic,
            target,
            remote,
            window_s,
            json,
        } => {
            let window = seconds(window_s, "--window-s")?;
            match remote.robot() {
                Some(robot) => {
                    let rate = topic_hz_remote(&robot, &topic, window)?;
                    if json {
                        println!("{}", serde_json::to_string(&rate)?);
                    } else {
                        println!(
                            "{topic}: {} messages, {:.2} Hz (wall), {:.2} Hz (deployment time), \
                             {:.0} bytes/s",
                            rate.messages, rate.wall_hz, rate.deployment_hz, rate.bytes_per_s
                        );
                    }
                }
                None => {
                    let rate = topic_hz(&target, &topic, window);
                    cleanup_if_unused(&target);
                    let rate = rate?;
                    if json {
                        println!("{}", serde_json::to_string(&rate)?);
                    } else {
                        println!(
                            "{topic}: {} messages, {:.2} Hz (wall), {:.2} Hz (deployment time)",
                            rate.messages, rate.wall_hz, rate.deployment_hz
                        );
                    }
                }
            }
        }
    }
    Ok(ExitCode::SUCCESS)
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
        strata_wire::valid_chunk(topic),
        "`{topic}` is not a topic name"
    );
    let session = remote.session()?;
    let key = strata_wire::key(&remote.robot_id, topic);
    let rows = remote_rates(&session, &key, window);
    strata_wire::session::close_bounded(session, 2000);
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
    let all = format!("{}/{}/*", strata_wire::ROOT, remote.robot_id);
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
    strata_wire::session::close_bounded(session, 2000);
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
    match strata_wire::decode(&encoding, &payload, known) {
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
    // The catalogue's types and the wire's own (the map with its cells, images, the robot).
    let known = strata_wire::known_types();
    let session = remote.session()?;
    let key = strata_wire::key(&remote.robot_id, topic);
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
