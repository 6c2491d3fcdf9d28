//! The bridge process: iceoryx2 topics in, Zenoh puts out (`docs/wire.md`).
//!
//! Two sides, joined by one bounded drop-oldest queue:
//! - the **robot side** (the process's work loop): at `rate_hz` it takes the newest sample of
//!   every configured topic, applies the topic's rate limit and the robot's byte budget, encodes
//!   it, and pushes it into the queue. It never waits on the network;
//! - the **Zenoh side** (one thread): pops and puts, every publisher with congestion control
//!   `Drop`. The newest sample of each latched topic (path, mission status, health, ...) is also
//!   kept for a queryable on `strata/<robot_id>/**`, so a viewer that joins late gets the state at
//!   once.
//!
//! The robot's presence is the liveliness token `strata/<robot_id>/alive`; a bridge refuses to
//! start when a live robot on the network already holds it. Closing the Zenoh session is bounded
//! (a stalled peer cannot hold up the deployment's stop).

use std::collections::HashMap;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use serde::Deserialize;
use strata_interfaces::catalogue::{self, Message, QosClass, SliceTopic, Topic, TopicVisitor};
use strata_interfaces::msg::SupervisedState;
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, Node, ProcessContext, Subscriber, Wake};
use zenoh::Wait;

use crate::limit::{ByteBudget, Class, RateLimit};
use crate::origin::{Access, Attachment, Origin};
use crate::queue::DropOldest;
use strata_wire as wire;
use strata_wire::command::{self, Command, Decided, Permission, Reply};
use strata_wire::session::{close_bounded, zenoh_config, Mode, ZenohConfig};

/// One topic the bridge carries.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicConfig {
    /// The catalogue's topic name.
    pub name: String,
    /// At most this many samples per second (none: every sample the loop sees).
    #[serde(default)]
    pub rate_hz: Option<f64>,
}

/// `[process.config]` of a bridge process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The topics carried.
    pub topics: Vec<TopicConfig>,
    /// The robot's byte budget, bytes per second (0: none). Over it, scans drop first and small
    /// state last.
    pub byte_budget_bps: u64,
    /// Samples waiting for the network at most; the oldest is dropped when full.
    pub queue_depth: usize,
    /// How often the robot side looks for new samples, Hz (deployment time).
    pub rate_hz: f64,
    /// The Zenoh session.
    pub zenoh: ZenohConfig,
    /// Remote commands this robot takes (`goal`, `cancel`, `estop`, `estop_release`); none by
    /// default. Each is validated before it reaches a tier.
    pub commands: Vec<Permission>,
    /// At most this many commands of each kind per second; more are refused.
    pub command_rate_hz: f64,
    /// ROS 2 on the same Zenoh, in rmw_zenoh's dialect (off unless present).
    pub ros2: Option<crate::ros2::Ros2Config>,
}

impl Default for Config {
    fn default() -> Self {
        let topic = |name: &str, rate_hz: Option<f64>| TopicConfig {
            name: name.into(),
            rate_hz,
        };
        Self {
            topics: vec![
                topic("pose", Some(10.0)),
                topic("odom", Some(10.0)),
                topic("scan", Some(5.0)),
                topic("map", None),
                topic("path", None),
                topic("tracked_obstacles", Some(10.0)),
                topic("local_trajectory", Some(10.0)),
                topic("mission_status", None),
                topic("goal_history", None),
                topic("estop_state", None),
                topic("localization_status", None),
                topic("health", None),
                topic("log", None),
            ],
            byte_budget_bps: 2_000_000,
            queue_depth: 64,
            rate_hz: 50.0,
            zenoh: ZenohConfig::default(),
            commands: Vec::new(),
            command_rate_hz: 5.0,
            ros2: None,
        }
    }
}

/// The class a topic's samples have when bytes are short.
pub fn class_of(topic: &str, qos: QosClass) -> Class {
    match (topic, qos) {
        ("scan" | "map", _) => Class::Bulk,
        ("log", _) => Class::State,
        (_, QosClass::Latched) => Class::State,
        _ => Class::Stream,
    }
}

/// Finds whether a catalogue topic can be carried.
struct Carried {
    found: Option<Result<(), String>>,
}

impl TopicVisitor for Carried {
    fn visit<T: Message>(&mut self, _: Topic<T>) {
        self.found = Some(Ok(()));
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        self.found = Some(if topic.name == catalogue::MAP.name {
            Ok(())
        } else {
            Err(format!(
                "topic `{}` is a slice topic, which the bridge does not carry (only `map`)",
                topic.name
            ))
        });
    }
}

impl Config {
    fn validate(&self) -> Result<(), String> {
        for t in &self.topics {
            let mut carried = Carried { found: None };
            catalogue::visit_topic(&t.name, &mut carried);
            match carried.found {
                None => {
                    return Err(format!(
                        "topic `{}` is not in the catalogue; it has: {}",
                        t.name,
                        catalogue::TOPIC_NAMES.join(", ")
                    ))
                }
                Some(Err(e)) => return Err(e),
                Some(Ok(())) => {}
            }
            if t.rate_hz.is_some_and(|hz| !(hz.is_finite() && hz > 0.0)) {
                return Err(format!("topics: `{}` rate_hz must be positive", t.name));
            }
        }
        if !(self.command_rate_hz.is_finite() && (0.1..=100.0).contains(&self.command_rate_hz)) {
            return Err("command_rate_hz must be between 0.1 and 100".into());
        }
        if !(self.rate_hz.is_finite() && (1.0..=1000.0).contains(&self.rate_hz)) {
            return Err("rate_hz must be between 1 and 1000".into());
        }
        if self.queue_depth == 0 || self.queue_depth > 100_000 {
            return Err("queue_depth must be between 1 and 100000".into());
        }
        if !(500..=60_000).contains(&self.zenoh.lease_ms) {
            return Err("zenoh.lease_ms must be between 500 and 60000".into());
        }
        if self.zenoh.mode == Mode::Client && self.zenoh.connect.is_empty() {
            return Err("zenoh.mode = \"client\" needs zenoh.connect (the router)".into());
        }
        if let Some(r) = &self.ros2 {
            r.validate()?;
            for i in r.inbound() {
                if !self.commands.contains(&i.permission()) {
                    return Err(format!(
                        "ros2.subscribe: `{}` is a remote {} command, which `commands` does not \
                         permit; add \"{}\" to `commands`",
                        i.kind(),
                        i.kind(),
                        i.kind()
                    ));
                }
            }
        }
        // Every endpoint must parse as Zenoh's own.
        zenoh_config(&self.zenoh, None).map(|_| ())
    }
}

/// Parses and validates a bridge process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    let config: Config = spec.parse_checked(|c: &Config| c.validate())?;
    if let Some(file) = &config.zenoh.config_file {
        zenoh_config(&config.zenoh, Some(&spec.resolve(file))).map_err(|m| spec.config_error(m))?;
    }
    Ok(config)
}

/// A sample on its way to the network.
#[derive(Debug, Clone)]
struct Outgoing {
    topic: usize,
    payload: Vec<u8>,
    /// rmw_zenoh's attachment, on a ROS 2 topic.
    attachment: Option<[u8; 33]>,
}

/// What both sides share.
struct Shared {
    queue: DropOldest<Outgoing>,
    /// The newest sample of each latched topic, for late joiners.
    latched: HashMap<usize, Vec<u8>>,
    /// The processes `health` last reported running, when it changed (for their liveliness).
    running: Option<Vec<String>>,
    stop: bool,
}

/// One carried topic on the robot side.
pub(crate) struct Slot {
    pub(crate) name: String,
    pub(crate) type_name: &'static str,
    pub(crate) class: Class,
    pub(crate) latched: bool,
    pub(crate) rate: RateLimit,
    pub(crate) source: Box<dyn Source>,
    /// A ROS 2 topic's key and attachment (none: a Strata topic, `strata/<robot_id>/<name>`).
    pub(crate) ros2: Option<crate::ros2::Ros2Link>,
}

/// What a topic has that is new, encoded: the newest sample of a stream or state, or every
/// waiting sample of a topic where each one counts (`log`).
pub(crate) trait Source {
    fn take(&mut self) -> Vec<Vec<u8>>;
}

struct Typed<T: Message> {
    subscriber: Subscriber<T>,
    every_sample: bool,
}

impl<T: Message> Source for Typed<T> {
    fn take(&mut self) -> Vec<Vec<u8>> {
        // A failed receive is a sample lost to the viewer, never a stop of the bridge.
        if self.every_sample {
            let mut out = Vec::new();
            let _ = self.subscriber.for_each(|m| out.push(wire::encode(m)));
            return out;
        }
        let latest = self.subscriber.take_latest().ok().flatten();
        latest.map(|m| vec![wire::encode(&m)]).unwrap_or_default()
    }
}

/// The robot description from the manifest, put once (latched): viewers draw its footprint.
struct Description {
    payload: Option<Vec<u8>>,
}

impl Source for Description {
    fn take(&mut self) -> Vec<Vec<u8>> {
        self.payload.take().into_iter().collect()
    }
}

/// The `map` slice topic, carried as [`wire::MapMessage`] (its newest grid).
struct MapSource {
    subscriber: strata_runtime::node::SliceSubscriber<strata_interfaces::msg::GridInfo>,
}

impl Source for MapSource {
    fn take(&mut self) -> Vec<Vec<u8>> {
        let mut newest = None;
        let _ = self
            .subscriber
            .for_each(|info, cells| newest = Some(wire::encode_map(info, cells)));
        newest.into_iter().collect()
    }
}

/// Opens the subscriber of a catalogue topic as a [`Slot`].
struct Opener<'a> {
    node: &'a Node,
    rate_hz: Option<f64>,
    slot: Option<anyhow::Result<Slot>>,
}

impl TopicVisitor for Opener<'_> {
    fn visit<T: Message>(&mut self, topic: Topic<T>) {
        self.slot = Some(
            self.node
                .subscriber(topic)
                .map_err(anyhow::Error::from)
                .map(|subscriber| Slot {
                    name: topic.name.to_string(),
                    type_name: catalogue::topics()
                        .iter()
                        .find(|info| info.name == topic.name)
                        .map_or("strata/unknown/v0", |info| info.type_name),
                    class: class_of(topic.name, topic.qos.class),
                    latched: topic.qos.class == QosClass::Latched,
                    rate: RateLimit::new(self.rate_hz),
                    source: Box::new(Typed {
                        subscriber,
                        every_sample: topic.name == "log",
                    }),
                    ros2: None,
                }),
        );
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        if topic.name != catalogue::MAP.name {
            self.slot = Some(Err(anyhow::anyhow!(
                "slice topic `{}` is not carried",
                topic.name
            )));
            return;
        }
        self.slot = Some(
            self.node
                .slice_subscriber(catalogue::MAP)
                .map_err(anyhow::Error::from)
                .map(|subscriber| Slot {
                    name: topic.name.to_string(),
                    type_name: wire::MAP_TYPE,
                    class: Class::Bulk,
                    latched: true,
                    rate: RateLimit::new(self.rate_hz),
                    source: Box::new(MapSource { subscriber }),
                    ros2: None,
                }),
        );
    }
}

fn z(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}

/// Both sides' state behind one lock, and the condition the Zenoh side waits on.
type SharedState = Arc<(Mutex<Shared>, Condvar)>;

/// Runs the bridge until SIGTERM.
pub fn run(ctx: ProcessContext) -> anyhow::Result<()> {
    let mut config = check_config(&ctx.process)?;
    if let Some(listen) = &ctx.zenoh_listen {
        config.zenoh.listen.clone_from(listen);
    }
    let robot_id = ctx.manifest.robot_id.clone();
    anyhow::ensure!(
        wire::valid_chunk(&robot_id),
        "robot_id `{robot_id}` cannot be a Zenoh key chunk (letters, digits, `_`, `-`)"
    );
    let (session, token, access) = open_session(&ctx, &config, &robot_id)?;

    let node = ctx.node()?;
    let mut slots = open_slots(&node, &config, &ctx)?;
    // ROS 2's topics are slots like the others; their liveliness tokens live as long as the
    // session (`ros2 node list`, `ros2 topic list`).
    let mut ros2_tokens = Vec::new();
    if let Some(r) = &config.ros2 {
        let side = crate::ros2::open(&node, &ctx, r, &session.zid())?;
        for key in &side.tokens {
            ros2_tokens.push(session.liveliness().declare_token(key).wait().map_err(z)?);
        }
        tracing::info!(
            domain_id = r.domain_id,
            namespace = %r.namespace,
            topics = side.slots.len(),
            "ROS 2 topics on (rmw_zenoh)"
        );
        slots.extend(side.slots);
    }
    let shared: SharedState = Arc::new((
        Mutex::new(Shared {
            queue: DropOldest::new(config.queue_depth),
            latched: HashMap::new(),
            running: None,
            stop: false,
        }),
        Condvar::new(),
    ));
    let keys: Vec<String> = slots
        .iter()
        .map(|s| match &s.ros2 {
            Some(r) => r.key.clone(),
            None => wire::key(&robot_id, &s.name),
        })
        .collect();
    // A ROS 2 sample's encoding is Zenoh's default: rmw_zenoh reads the type from the key.
    let encodings: Vec<String> = slots
        .iter()
        .map(|s| match s.ros2 {
            Some(_) => String::new(),
            None => wire::encoding(s.type_name),
        })
        .collect();
    let queryable = declare_latched(&session, &shared, &robot_id, &keys, &encodings)?;

    // The Zenoh side.
    let publishers = declare_publishers(&session, &slots, &keys, &encodings)?;
    let sender = {
        let shared = Arc::clone(&shared);
        let tokens = ProcessTokens {
            session: session.clone(),
            robot_id: robot_id.clone(),
            live: HashMap::new(),
        };
        strata_runtime::thread::spawn("bridge-zenoh", move || {
            send_loop(&shared, &publishers, tokens)
        })?
    };

    // The robot side. Remote commands: queries on strata/<robot_id>/cmd/<kind>, taken from a
    // bounded channel by the robot side (never a callback that waits), answered with a `Reply`.
    let mut robot_side = RobotSide {
        // Which processes run, for their liveliness tokens (whatever the topic list says).
        health: node.subscriber(catalogue::HEALTH)?,
        running_before: Vec::new(),
        commands: if config.commands.is_empty() {
            None
        } else {
            Some(Commands::open(&session, &node, &robot_id, &config, access)?)
        },
        budget: ByteBudget::new(config.byte_budget_bps),
        slots,
        shared: Arc::clone(&shared),
        reported_drops: 0,
        reported_ns: 0,
    };
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_secs_f64(1.0 / config.rate_hz));
    tracing::info!(
        robot_id = %robot_id,
        topics = robot_side.slots.len(),
        listen = ?config.zenoh.listen,
        connect = ?config.zenoh.connect,
        "bridge ready"
    );
    let result = exec.run(|wake| match wake {
        Wake::Tick { now_ns } => robot_side.tick(&node, now_ns),
        _ => Flow::Continue,
    });
    if let Ok(mut s) = shared.0.lock() {
        s.stop = true;
    }
    shared.1.notify_all();
    let _ = sender.join();
    drop(robot_side);
    drop(queryable);
    drop(ros2_tokens);
    drop(token);
    close_bounded(session, ctx.manifest.supervisor.stop_timeout_ms);
    result?;
    Ok(())
}

/// The Zenoh session, with the robot's liveliness token declared: refused when a live robot
/// on the network already has this robot's id (one robot per id: never impersonate one).
fn open_session(
    ctx: &ProcessContext,
    config: &Config,
    robot_id: &str,
) -> anyhow::Result<(zenoh::Session, zenoh::liveliness::LivelinessToken, Access)> {
    let file = config
        .zenoh
        .config_file
        .as_ref()
        .map(|f| ctx.process.resolve(f));
    let zconfig = zenoh_config(&config.zenoh, file.as_deref()).map_err(anyhow::Error::msg)?;
    let access = Access::of(&zconfig);
    let session = zenoh::open(zconfig).wait().map_err(z)?;
    let alive = wire::alive_key(robot_id);
    let existing = session
        .liveliness()
        .get(&alive)
        .timeout(Duration::from_millis(500))
        .wait()
        .map_err(z)?;
    if existing.into_iter().any(|reply| reply.result().is_ok()) {
        close_bounded(session, ctx.manifest.supervisor.stop_timeout_ms);
        anyhow::bail!("a live robot on the network already has robot_id `{robot_id}`");
    }
    let token = session
        .liveliness()
        .declare_token(&alive)
        .wait()
        .map_err(z)?;
    Ok((session, token, access))
}

/// A slot per configured topic, and the robot's description (footprint, limits, laser
/// mount), always carried, once.
fn open_slots(node: &Node, config: &Config, ctx: &ProcessContext) -> anyhow::Result<Vec<Slot>> {
    let mut slots = Vec::new();
    for t in &config.topics {
        let mut opener = Opener {
            node,
            rate_hz: t.rate_hz,
            slot: None,
        };
        catalogue::visit_topic(&t.name, &mut opener);
        let slot = opener
            .slot
            .unwrap_or_else(|| Err(anyhow::anyhow!("unknown topic `{}`", t.name)))?;
        slots.push(slot);
    }
    slots.push(Slot {
        name: wire::ROBOT_TOPIC.to_string(),
        type_name: wire::ROBOT_TYPE,
        class: Class::State,
        latched: true,
        rate: RateLimit::new(None),
        source: Box::new(Description {
            payload: Some(wire::encode(ctx.robot())),
        }),
        ros2: None,
    });
    Ok(slots)
}

/// Late joiners: the newest sample of every latched topic, on request.
fn declare_latched(
    session: &zenoh::Session,
    shared: &SharedState,
    robot_id: &str,
    keys: &[String],
    encodings: &[String],
) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let shared = Arc::clone(shared);
    let (keys, encodings) = (keys.to_vec(), encodings.to_vec());
    // Parsed once here, not for every query.
    let exprs = keys
        .iter()
        .map(|k| zenoh::key_expr::KeyExpr::try_from(k.clone()).map_err(z))
        .collect::<anyhow::Result<Vec<_>>>()?;
    session
        .declare_queryable(format!("{}/{robot_id}/**", wire::ROOT))
        .callback(move |query| {
            let wanted = query.key_expr().clone();
            let answers: Vec<(usize, Vec<u8>)> = {
                let Ok(s) = shared.0.lock() else { return };
                s.latched
                    .iter()
                    .filter(|(i, _)| exprs[**i].intersects(&wanted))
                    .map(|(i, p)| (*i, p.clone()))
                    .collect()
            };
            for (i, payload) in answers {
                let reply = query
                    .reply(keys[i].as_str(), payload)
                    .encoding(zenoh::bytes::Encoding::from(encodings[i].as_str()))
                    .wait();
                if let Err(e) = reply {
                    tracing::debug!(error = %e, "reply not sent");
                }
            }
        })
        .wait()
        .map_err(z)
}

/// A publisher per slot, never blocking (congestion control `Drop`), state before streams
/// before bulk.
fn declare_publishers(
    session: &zenoh::Session,
    slots: &[Slot],
    keys: &[String],
    encodings: &[String],
) -> anyhow::Result<Vec<zenoh::pubsub::Publisher<'static>>> {
    let mut publishers = Vec::new();
    for (i, slot) in slots.iter().enumerate() {
        let priority = match slot.class {
            Class::State => zenoh::qos::Priority::InteractiveHigh,
            Class::Stream => zenoh::qos::Priority::Data,
            Class::Bulk => zenoh::qos::Priority::DataLow,
        };
        publishers.push(
            session
                .declare_publisher(keys[i].clone())
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .priority(priority)
                .encoding(zenoh::bytes::Encoding::from(encodings[i].as_str()))
                .wait()
                .map_err(z)?,
        );
    }
    Ok(publishers)
}

/// The bridge's robot side: it only takes what is new from shared memory and pushes it into
/// the bounded queue; it never waits for the network.
struct RobotSide {
    health: Subscriber<strata_interfaces::msg::DeploymentHealth>,
    running_before: Vec<String>,
    commands: Option<Commands>,
    budget: ByteBudget,
    slots: Vec<Slot>,
    shared: SharedState,
    reported_drops: u64,
    reported_ns: u64,
}

impl RobotSide {
    fn tick(&mut self, node: &Node, now_ns: u64) -> Flow {
        if let Some(c) = self.commands.as_mut() {
            c.poll(now_ns);
            node.count_rejected(std::mem::take(&mut c.unreported_refusals));
        }
        if let Ok(Some(h)) = self.health.take_latest() {
            let running: Vec<String> = h
                .processes
                .as_slice()
                .unwrap_or(&[])
                .iter()
                .filter(|p| p.state.get() == Ok(SupervisedState::Running))
                .filter_map(|p| p.process.as_str().ok().map(str::to_string))
                .collect();
            if running != self.running_before {
                if let Ok(mut s) = self.shared.0.lock() {
                    s.running = Some(running.clone());
                }
                self.shared.1.notify_one();
                self.running_before = running;
            }
        }
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if !slot.rate.allow(now_ns) {
                continue;
            }
            for payload in slot.source.take() {
                let latched = slot.latched.then(|| payload.clone());
                let fits = self.budget.allow(now_ns, payload.len(), slot.class);
                let Ok(mut s) = self.shared.0.lock() else {
                    return Flow::Stop;
                };
                if let Some(p) = latched {
                    s.latched.insert(i, p);
                }
                if fits {
                    let attachment = slot
                        .ros2
                        .as_mut()
                        .map(|r| r.next_attachment(strata_runtime::clock::wall_unix_ns()));
                    s.queue.push(Outgoing {
                        topic: i,
                        payload,
                        attachment,
                    });
                }
                drop(s);
                self.shared.1.notify_one();
            }
        }
        // Drops are reported at most every 5 s (deployment time).
        let dropped = self
            .shared
            .0
            .lock()
            .map(|s| s.queue.n_dropped())
            .unwrap_or(0)
            + self.budget.n_refused();
        if dropped > self.reported_drops && now_ns.saturating_sub(self.reported_ns) >= 5_000_000_000
        {
            tracing::warn!(
                dropped,
                "bridge dropped samples (queue full or over the byte budget)"
            );
            (self.reported_drops, self.reported_ns) = (dropped, now_ns);
        }
        Flow::Continue
    }
}

/// One liveliness token per running process: `strata/<robot_id>/process/<name>`.
struct ProcessTokens {
    session: zenoh::Session,
    robot_id: String,
    live: HashMap<String, zenoh::liveliness::LivelinessToken>,
}

impl ProcessTokens {
    fn reconcile(&mut self, running: &[String]) {
        self.live.retain(|name, _| running.contains(name));
        for name in running {
            if self.live.contains_key(name) || !wire::valid_chunk(name) {
                continue;
            }
            let key = format!("{}/{}/process/{name}", wire::ROOT, self.robot_id);
            match self.session.liveliness().declare_token(key).wait() {
                Ok(token) => {
                    self.live.insert(name.clone(), token);
                }
                Err(e) => tracing::debug!(error = %e, process = %name, "no liveliness token"),
            }
        }
    }
}

/// Pops and puts until told to stop. Every put is `Drop`: a slow or stalled peer costs samples,
/// never a wait. Between puts it keeps the processes' liveliness tokens up to date.
fn send_loop(
    shared: &(Mutex<Shared>, Condvar),
    publishers: &[zenoh::pubsub::Publisher<'static>],
    mut tokens: ProcessTokens,
) {
    loop {
        let next = {
            let Ok(mut s) = shared.0.lock() else { return };
            loop {
                if s.stop {
                    return;
                }
                if let Some(running) = s.running.take() {
                    drop(s);
                    tokens.reconcile(&running);
                    s = match shared.0.lock() {
                        Ok(guard) => guard,
                        Err(_) => return,
                    };
                    continue;
                }
                if let Some(out) = s.queue.pop() {
                    break out;
                }
                s = match shared.1.wait_timeout(s, Duration::from_millis(100)) {
                    Ok((guard, _)) => guard,
                    Err(_) => return,
                };
            }
        };
        let mut put = publishers[next.topic].put(next.payload);
        if let Some(a) = next.attachment {
            put = put.attachment(a.to_vec());
        }
        if let Err(e) = put.wait() {
            tracing::debug!(error = %e, "put failed");
        }
    }
}

/// A command waiting for its effect before it is answered.
struct Pending {
    query: zenoh::query::Query,
    kind: String,
    origin: Origin,
    sender: String,
    seq: u64,
    deadline_ns: u64,
    awaiting: Awaiting,
}

/// What a pending command waits for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Awaiting {
    /// An e-stop engage: motion control reporting the stop latched.
    Latched,
    /// A goal: the executive's verdict on the goal sent under this id.
    Verdict(u64),
    /// An initial pose: the localizer's status counting it taken or refused (its counts of
    /// poses set and refused when it was sent).
    PoseAnswer { set: u32, refused: u32 },
}

/// How long a command waits for its effect (a latch, a verdict) before it is answered without.
const AWAIT_NS: u64 = 2_000_000_000;

/// Verdicts remembered for goals still waiting (a few: one per goal in flight).
const MAX_VERDICTS: usize = 64;

/// The bridge's command side: the queryable, the ports to the tiers, and what was decided.
struct Commands {
    queries: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    allowed: Vec<Permission>,
    rates: HashMap<&'static str, RateLimit>,
    rate_hz: f64,
    decided: Decided,
    refusals: command::RefusalLog,
    /// Refusals not yet added to the node's `n_rejected`.
    unreported_refusals: u64,
    goal: strata_runtime::Publisher<strata_interfaces::msg::Goal>,
    cancel: strata_runtime::Publisher<strata_interfaces::msg::Cancel>,
    estop: strata_runtime::Publisher<strata_interfaces::msg::EmergencyStop>,
    estop_state: Subscriber<strata_interfaces::msg::EstopState>,
    latched: Option<bool>,
    initial_pose: strata_runtime::Publisher<strata_interfaces::msg::PoseEstimate>,
    localization: Subscriber<strata_interfaces::msg::LocalizationStatus>,
    /// The localizer's latest counts of poses set and refused.
    poses: Option<(u32, u32)>,
    map: strata_runtime::node::SliceSubscriber<strata_interfaces::msg::GridInfo>,
    grid: Option<(strata_interfaces::msg::GridInfo, Vec<u8>)>,
    verdicts: Subscriber<strata_interfaces::msg::GoalVerdict>,
    recent_verdicts: std::collections::VecDeque<strata_interfaces::msg::GoalVerdict>,
    pending: Vec<Pending>,
    next_goal: u64,
    session: zenoh::Session,
    access: Access,
    /// ROS 2's goals and pose estimates (`ros2.subscribe`), checked as these commands are.
    ros2_in: Option<crate::ros2::Ros2Inbound>,
}

const REPLY_ENCODING: &str = "application/json;strata/CommandReply/v1";

impl Commands {
    fn open(
        session: &zenoh::Session,
        node: &Node,
        robot_id: &str,
        config: &Config,
        access: Access,
    ) -> anyhow::Result<Self> {
        let queries = session
            .declare_queryable(format!("{}/{robot_id}/cmd/*", wire::ROOT))
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(z)?;
        tracing::info!(allowed = ?config.commands, authenticated = access.authenticated, "remote commands on");
        Ok(Self {
            queries,
            allowed: config.commands.clone(),
            rates: HashMap::new(),
            rate_hz: config.command_rate_hz,
            decided: Decided::default(),
            refusals: command::RefusalLog::default(),
            unreported_refusals: 0,
            goal: node.publisher(catalogue::GOAL)?,
            cancel: node.publisher(catalogue::CANCEL)?,
            estop: node.publisher(catalogue::ESTOP)?,
            estop_state: node.subscriber(catalogue::ESTOP_STATE)?,
            latched: None,
            initial_pose: node.publisher(catalogue::INITIAL_POSE)?,
            localization: node.subscriber(catalogue::LOCALIZATION_STATUS)?,
            poses: None,
            map: node.slice_subscriber(catalogue::MAP)?,
            grid: None,
            verdicts: node.subscriber(catalogue::GOAL_VERDICT)?,
            recent_verdicts: std::collections::VecDeque::new(),
            pending: Vec::new(),
            next_goal: (u64::from(std::process::id()) << 32) | 1,
            session: session.clone(),
            access,
            ros2_in: match &config.ros2 {
                Some(r) => crate::ros2::Ros2Inbound::open(session, r)?,
                None => None,
            },
        })
    }

    /// Takes the waiting queries (a bounded number per tick) and answers what it can.
    fn poll(&mut self, now_ns: u64) {
        let _ = self
            .map
            .for_each(|info, cells| self.grid = Some((*info, cells.to_vec())));
        if let Ok(Some(s)) = self.estop_state.take_latest() {
            self.latched = s.latched.get().ok();
        }
        if let Ok(Some(s)) = self.localization.take_latest() {
            self.poses = Some((s.poses_set, s.poses_refused));
        }
        while let Ok(Some(v)) = self.verdicts.receive() {
            if self.recent_verdicts.len() >= MAX_VERDICTS {
                self.recent_verdicts.pop_front();
            }
            self.recent_verdicts.push_back(v);
        }
        for _ in 0..32 {
            let Ok(Some(query)) = self.queries.try_recv() else {
                break;
            };
            self.handle(query, now_ns);
        }
        self.take_ros2(now_ns);
        // E-stops are answered once motion control reports the state they asked for; goals
        // once the executive gives its verdict.
        let pending = std::mem::take(&mut self.pending);
        for p in pending {
            let reply = match p.awaiting {
                Awaiting::Latched if self.latched == Some(true) => Reply::accepted(p.seq, None),
                Awaiting::Latched if now_ns >= p.deadline_ns => Reply::refused(
                    p.seq,
                    "motion control did not report the stop latched within 2 s",
                ),
                Awaiting::Verdict(goal_id) => match self.verdict_on(goal_id) {
                    Some(verdict) => Reply::from_verdict(p.seq, verdict),
                    None if now_ns >= p.deadline_ns => {
                        let mut reply = Reply::accepted(p.seq, Some(goal_id));
                        reply.reason = "delivered; the executive gave no verdict within 2 s".into();
                        reply
                    }
                    None => {
                        self.pending.push(p);
                        continue;
                    }
                },
                Awaiting::PoseAnswer { set, refused } => match self.poses {
                    Some((_, r)) if r > refused => Reply::refused(
                        p.seq,
                        "the localizer refused the pose (its log names why and the nearest free cell)",
                    ),
                    Some((s, _)) if s > set => Reply::accepted(p.seq, None),
                    _ if now_ns >= p.deadline_ns => Reply::refused(
                        p.seq,
                        "delivered; the localizer did not answer within 2 s",
                    ),
                    _ => {
                        self.pending.push(p);
                        continue;
                    }
                },
                Awaiting::Latched => {
                    self.pending.push(p);
                    continue;
                }
            };
            let reply = self.finish(&p.kind, &p.sender, p.origin, reply, now_ns);
            self.decided.record(&p.sender, p.seq, &reply);
            respond(&p.query, &reply);
        }
    }

    /// ROS 2's goals and pose estimates: each refused with its reason, or checked and carried
    /// out as the remote command it stands for (no reply: ROS 2 topics have none; the log
    /// line and `health`'s refusal count say what happened).
    fn take_ros2(&mut self, now_ns: u64) {
        let Some(inbound) = self.ros2_in.as_mut() else {
            return;
        };
        for taken in inbound.take(32) {
            let origin = Origin {
                zid: None,
                direct_peer: false,
                user: self.access.who(&taken.key),
            };
            let kind = taken.inbound.kind();
            let checked = taken
                .command
                .map_err(|reason| Reply::refused(0, reason))
                .and_then(command::validate);
            let (sender, reply) = match checked {
                Err(reply) => ("ros2".to_string(), reply),
                Ok(c) => {
                    let (sender, seq) = (c.id().0.to_string(), c.id().1);
                    let reply = match self.decide(&c, now_ns) {
                        Ok(Effect::Done(r)) | Err(r) => r,
                        Ok(Effect::Await(_)) => {
                            let mut r = Reply::accepted(seq, None);
                            r.reason = "delivered (a ROS 2 topic has no reply)".into();
                            r
                        }
                    };
                    (sender, reply)
                }
            };
            self.finish(kind, &sender, origin, reply, now_ns);
        }
    }

    fn verdict_on(&self, goal_id: u64) -> Option<&strata_interfaces::msg::GoalVerdict> {
        self.recent_verdicts
            .iter()
            .rev()
            .find(|v| v.requested_id == goal_id)
    }

    fn handle(&mut self, query: zenoh::query::Query, now_ns: u64) {
        let kind = query
            .key_expr()
            .as_str()
            .rsplit('/')
            .next()
            .unwrap_or("")
            .to_string();
        let payload = query
            .payload()
            .map(|p| p.to_bytes().to_vec())
            .unwrap_or_default();
        let origin = self.origin_of(&query);
        let command = match command::parse(&kind, &payload) {
            Ok(c) => c,
            Err(reply) => {
                let reply = self.finish(&kind, "?", origin, reply, now_ns);
                return respond(&query, &reply);
            }
        };
        let (sender, seq) = {
            let (s, n) = command.id();
            (s.to_string(), n)
        };
        if let Some(earlier) = self.decided.earlier(&sender, seq) {
            return respond(&query, &earlier);
        }
        let decision = self.decide(&command, now_ns);
        match decision {
            Ok(Effect::Await(awaiting)) => {
                self.pending.push(Pending {
                    query,
                    kind,
                    origin,
                    sender,
                    seq,
                    deadline_ns: now_ns + AWAIT_NS,
                    awaiting,
                });
            }
            Ok(Effect::Done(reply)) | Err(reply) => {
                let reply = self.finish(&kind, &sender, origin, reply, now_ns);
                self.decided.record(&sender, seq, &reply);
                respond(&query, &reply);
            }
        }
    }

    /// Where a command query came from: the session it declares, whether that session is a
    /// direct peer now, and who could have sent it.
    fn origin_of(&self, query: &zenoh::query::Query) -> Origin {
        let zid = query
            .attachment()
            .map(|a| Attachment::parse(&a.to_bytes()).map(|a| a.zid))
            .transpose()
            .unwrap_or_else(|e| {
                tracing::debug!(error = %e, "command attachment ignored");
                None
            });
        let direct_peer = zid.as_deref().is_some_and(|zid| {
            self.session
                .info()
                .peers_zid()
                .wait()
                .chain(self.session.info().routers_zid().wait())
                .any(|peer| peer.to_string() == zid)
        });
        Origin {
            zid,
            direct_peer,
            user: self.access.who(query.key_expr().as_str()),
        }
    }

    /// The per-kind rate limit, counted over commands that passed every other check: a flood of
    /// malformed or out-of-range commands cannot use up the rate of valid ones.
    fn within_rate(&mut self, kind: &'static str, now_ns: u64, seq: u64) -> Result<(), Reply> {
        let rate_hz = self.rate_hz;
        let allowed = self
            .rates
            .entry(kind)
            .or_insert_with(|| RateLimit::new(Some(rate_hz)))
            .allow(now_ns);
        if allowed {
            Ok(())
        } else {
            Err(Reply::refused(
                seq,
                format!("over {rate_hz} {kind} commands a second"),
            ))
        }
    }

    /// Carries the command out: its answer, or what the answer waits for.
    fn decide(&mut self, command: &Command, now_ns: u64) -> Result<Effect, Reply> {
        use strata_interfaces::msg::{Cancel, EmergencyStop, Goal, GoalKind, Pose2D, PoseEstimate};
        use strata_interfaces::{EnumField, Flag, Name};
        let seq = command.id().1;
        command::permitted(command, &self.allowed)?;
        let sent = |r: Result<usize, strata_runtime::node::SendError>| {
            r.map_err(|e| Reply::refused(seq, format!("not delivered to the robot: {e}")))
        };
        match command {
            Command::Goal(g) => {
                let Some((info, cells)) = &self.grid else {
                    return Err(Reply::refused(seq, "no map yet: the planner publishes it"));
                };
                command::on_free_cell(info, cells, g.x_m, g.y_m)
                    .map_err(|m| Reply::refused(seq, m))?;
                self.within_rate("goal", now_ns, seq)?;
                let goal_id = self.next_goal;
                self.next_goal += 1;
                sent(self.goal.publish(Goal {
                    goal_id,
                    pose: Pose2D {
                        x_m: g.x_m,
                        y_m: g.y_m,
                        theta_rad: g.theta_rad.unwrap_or(0.0),
                    },
                    tolerance_m: g.tolerance_m.unwrap_or(0.0),
                    kind: EnumField::new(if g.theta_rad.is_some() {
                        GoalKind::Pose
                    } else {
                        GoalKind::Position
                    }),
                    ..Default::default()
                }))?;
                Ok(Effect::Await(Awaiting::Verdict(goal_id)))
            }
            Command::Cancel(c) => {
                self.within_rate("cancel", now_ns, seq)?;
                sent(self.cancel.publish(Cancel {
                    goal_id: c.goal_id,
                    ..Default::default()
                }))?;
                Ok(Effect::Done(Reply::accepted(seq, None)))
            }
            Command::InitialPose(p) => {
                let Some((info, cells)) = &self.grid else {
                    return Err(Reply::refused(seq, "no map yet: the planner publishes it"));
                };
                command::on_free_cell(info, cells, p.x_m, p.y_m)
                    .map_err(|m| Reply::refused(seq, m))?;
                let Some((set, refused)) = self.poses else {
                    return Err(Reply::refused(
                        seq,
                        "no localization status yet: is a localizer running?",
                    ));
                };
                self.within_rate("initial_pose", now_ns, seq)?;
                sent(self.initial_pose.publish(PoseEstimate {
                    pose: Pose2D {
                        x_m: p.x_m,
                        y_m: p.y_m,
                        theta_rad: p.theta_rad,
                    },
                    covariance: PoseEstimate::diagonal(p.sigma_xy(), p.sigma_theta()),
                    ..Default::default()
                }))?;
                Ok(Effect::Await(Awaiting::PoseAnswer { set, refused }))
            }
            Command::Estop(e) => {
                self.within_rate("estop", now_ns, seq)?;
                sent(self.estop.publish(EmergencyStop {
                    engage: Flag::new(e.engage),
                    source: Name::truncated(&format!("bridge:{}", e.sender)),
                    ..Default::default()
                }))?;
                if e.engage {
                    // Accepted only once motion control reports it held.
                    Ok(Effect::Await(Awaiting::Latched))
                } else {
                    Ok(Effect::Done(Reply::accepted(seq, None)))
                }
            }
        }
    }
}

/// What carrying a command out led to.
enum Effect {
    /// Its answer.
    Done(Reply),
    /// Answered once this is seen (or the wait runs out).
    Await(Awaiting),
}

impl Commands {
    /// Logs a decided command with where it came from (refusals at most once a second, the
    /// next line saying how many were left out, and counted in the bridge's `n_rejected` in
    /// `health`), and puts that in its reply.
    fn finish(
        &mut self,
        kind: &str,
        sender: &str,
        origin: Origin,
        mut reply: Reply,
        now_ns: u64,
    ) -> Reply {
        let zid = origin.zid.as_deref().unwrap_or("undeclared");
        if reply.outcome == command::Outcome::Accepted {
            tracing::info!(
                kind, sender, zid, direct_peer = origin.direct_peer, user = %origin.user,
                seq = reply.seq, goal_id = ?reply.goal_id, note = %reply.reason,
                "remote command accepted"
            );
        } else {
            self.unreported_refusals += 1;
            if let Some(suppressed) = self.refusals.refused(kind, now_ns) {
                tracing::warn!(
                    kind, sender, zid, direct_peer = origin.direct_peer, user = %origin.user,
                    seq = reply.seq, reason = %reply.reason, suppressed,
                    refused = self.refusals.total(), by_kind = ?self.refusals.by_kind(),
                    "remote command refused"
                );
            }
        }
        reply.origin = Some(Box::new(origin));
        reply
    }
}

fn respond(query: &zenoh::query::Query, reply: &Reply) {
    let payload = serde_json::to_vec(reply).unwrap_or_default();
    let sent = query
        .reply(query.key_expr().clone(), payload)
        .encoding(zenoh::bytes::Encoding::from(REPLY_ENCODING))
        .wait();
    if let Err(e) = sent {
        tracing::debug!(error = %e, "command reply not sent");
    }
}
