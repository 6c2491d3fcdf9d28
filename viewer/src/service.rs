//! `strata view`: a Zenoh session that listens to every robot, a Foxglove WebSocket server
//! (the official `foxglove` crate) that serves what it hears as Foxglove schemas, and a web page
//! that speaks the same protocol.
//!
//! Threads:
//! - Zenoh callbacks (samples, liveliness, query replies) only copy into one bounded channel
//!   (`try_send`: when full, the sample is dropped and counted; Zenoh is never held up);
//! - the **viewer loop** takes from it, converts ([`strata_wire::scene`]), logs to Foxglove channels,
//!   keeps the newest message of each channel for clients that subscribe late, and publishes
//!   `/fleet` four times a second;
//! - the **command thread** forwards what clients publish ([`crate::input`]) to the robot's
//!   bridge as queries, retried with the same sequence number until answered, and reports the
//!   reply on `/<robot_id>/command_reply`;
//! - a tokio runtime (2 workers) runs the WebSocket server and the page's HTTP server.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use foxglove::websocket::{Capability, ChannelView, Client, ClientChannel, ServerListener};
use foxglove::{ChannelBuilder, Context, RawChannel, Schema};
use serde_json::Value;
use strata_interfaces::catalogue;
use strata_runtime::clock::monotonic_ns;
use strata_wire as wire;
use strata_wire::command::Reply;
use zenoh::Wait;

use crate::fleet::{Fleet, Presence, RobotEntry};
use crate::input::{self, Request};
use strata_wire::scene::{self, ChannelSpec, CHANNELS, FLEET_CHANNEL};

/// How `strata view` is set up.
#[derive(Debug, Clone)]
pub struct Options {
    /// Zenoh endpoints to connect to (robots, or a router); none: multicast scouting on the LAN.
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on, for robots that connect to the viewer (none by default).
    pub listen: Vec<String>,
    /// A Zenoh configuration file (JSON5): authentication, access control, TLS.
    pub config_file: Option<PathBuf>,
    /// Where the page is served (127.0.0.1:8080 by default; port 0: any free port).
    pub http: SocketAddr,
    /// Where the Foxglove WebSocket server listens (127.0.0.1:8765 by default).
    pub foxglove: SocketAddr,
}

/// Topics asked for when a robot appears (its latched state), one query each: a query on
/// `strata/<id>/**` would also reach the robot's command queryable.
const LATCHED: &[&str] = &[
    wire::ROBOT_TOPIC,
    "map",
    "path",
    "mission_status",
    "goal_history",
    "estop_state",
    "localization_status",
    "health",
];

/// What the Zenoh side, the WebSocket server and the command thread tell the viewer loop.
enum Event {
    Sample {
        robot_id: String,
        topic: String,
        encoding: String,
        payload: Vec<u8>,
    },
    Alive {
        robot_id: String,
        alive: bool,
    },
    Process {
        robot_id: String,
        process: String,
        alive: bool,
    },
    Subscribed {
        channel: u64,
        sink: Option<foxglove::SinkId>,
    },
    Reply {
        robot_id: String,
        kind: &'static str,
        reply: Reply,
    },
}

/// The bounded hand-over from callbacks to the viewer loop: never blocks a callback.
#[derive(Clone)]
struct Inbox {
    tx: SyncSender<Event>,
    n_dropped: Arc<AtomicU64>,
}

impl Inbox {
    fn send(&self, e: Event) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(e) {
            self.n_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The WebSocket server's callbacks: subscriptions (for the latest message) and client
/// publishes (commands).
struct Listener {
    inbox: Inbox,
    commands: SyncSender<Request>,
    reply_to: Inbox,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.inbox.send(Event::Subscribed {
            channel: u64::from(channel.id()),
            sink: client.sink_id(),
        });
    }

    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        match input::parse(&channel.topic, payload) {
            Ok(request) => {
                let (robot_id, kind) = (request.robot_id.clone(), request.kind);
                if self.commands.try_send(request).is_err() {
                    tracing::warn!(robot_id = %robot_id, kind, "command refused: viewer busy");
                    self.reply_to.send(Event::Reply {
                        robot_id,
                        kind,
                        reply: refused("the viewer has too many commands in flight"),
                    });
                }
            }
            Err(e) => {
                tracing::warn!(topic = %channel.topic, error = %e, "client message refused");
                if let Some(robot_id) = channel.topic.trim_start_matches('/').split('/').next() {
                    if wire::valid_chunk(robot_id) {
                        self.reply_to.send(Event::Reply {
                            robot_id: robot_id.to_string(),
                            kind: "unknown",
                            reply: refused(&e.to_string()),
                        });
                    }
                }
            }
        }
    }
}

fn refused(reason: &str) -> Reply {
    Reply::refused(0, reason)
}

fn z(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}

/// The viewer's Zenoh session: a peer (listening only where asked), built by the bridge's own
/// config helper, so both sides agree on every setting.
pub fn open_session(
    connect: &[String],
    listen: &[String],
    config_file: Option<&std::path::Path>,
) -> anyhow::Result<zenoh::Session> {
    let z = strata_wire::session::ZenohConfig {
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        scouting: connect.is_empty() && listen.is_empty(),
        ..Default::default()
    };
    let mut config =
        strata_wire::session::zenoh_config(&z, config_file).map_err(anyhow::Error::msg)?;
    if config_file.is_none() {
        // Reconnect to a robot within half a second of its link coming back (Zenoh's default backs
        // off to 4 s); a viewer's attempts are cheap. A config file sets its own.
        config
            .insert_json5(
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 500, period_increase_factor: 2 }",
            )
            .map_err(|e| anyhow::anyhow!("zenoh connect/retry: {e}"))?;
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open a zenoh session: {e}"))
}

/// The page.
const INDEX_HTML: &str = include_str!("../assets/index.html");

async fn serve_page(listener: tokio::net::TcpListener, foxglove_port: u16) {
    use axum::http::header;
    use axum::routing::get;
    let config = serde_json::json!({ "foxglove_port": foxglove_port }).to_string();
    let app = axum::Router::new()
        .route(
            "/",
            get(|| async {
                (
                    [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
                    INDEX_HTML,
                )
            }),
        )
        .route(
            "/config.json",
            get(move || async move { ([(header::CONTENT_TYPE, "application/json")], config) }),
        );
    if let Err(e) = axum::serve(listener, app).await {
        tracing::error!(error = %e, "the page's HTTP server stopped");
    }
}

/// Where the viewer listens, once it does.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Ready {
    /// The page.
    pub http: String,
    /// The Foxglove WebSocket server.
    pub foxglove: String,
}

/// Runs the viewer until `stop` says so. `ready` is called once both servers listen.
pub fn run(
    options: &Options,
    stop: &dyn Fn() -> bool,
    ready: impl FnOnce(&Ready),
    mut on_presence: impl FnMut(&RobotEntry),
) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("viewer-io")
        .enable_all()
        .build()?;
    let session = open_session(
        &options.connect,
        &options.listen,
        options.config_file.as_deref(),
    )?;

    let (tx, rx) = std::sync::mpsc::sync_channel(4096);
    let inbox = Inbox {
        tx,
        n_dropped: Arc::new(AtomicU64::new(0)),
    };
    let (command_tx, command_rx) = std::sync::mpsc::sync_channel::<Request>(16);

    let context = Context::new();
    let listener = Arc::new(Listener {
        inbox: inbox.clone(),
        commands: command_tx,
        reply_to: inbox.clone(),
    });
    let server = foxglove::WebSocketServer::new()
        .name("strata view")
        .bind(options.foxglove.ip().to_string(), options.foxglove.port())
        .context(&context)
        .capabilities([Capability::ClientPublish])
        .supported_encodings(["json"])
        .listener(listener);
    let server = runtime
        .block_on(server.start())
        .map_err(|e| anyhow::anyhow!("foxglove server on {}: {e}", options.foxglove))?;
    let foxglove_port = server.port();
    let http = runtime
        .block_on(tokio::net::TcpListener::bind(options.http))
        .map_err(|e| anyhow::anyhow!("page on {}: {e}", options.http))?;
    let http_addr = http.local_addr()?;
    runtime.spawn(serve_page(http, foxglove_port));

    // Every topic of every robot (two chunks: not commands, not process tokens).
    let samples = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(format!("{}/*/*", wire::ROOT))
            .callback(move |sample| forward(&inbox, &sample))
            .wait()
            .map_err(z)?
    };
    let alive = {
        let inbox = inbox.clone();
        session
            .liveliness()
            .declare_subscriber(format!("{}/**", wire::ROOT))
            .history(true)
            .callback(move |sample| {
                let alive = sample.kind() == zenoh::sample::SampleKind::Put;
                let key = sample.key_expr().as_str();
                let chunks: Vec<&str> = key.split('/').collect();
                match chunks.as_slice() {
                    [_, id, "alive"] => inbox.send(Event::Alive {
                        robot_id: (*id).to_string(),
                        alive,
                    }),
                    [_, id, "process", name] => inbox.send(Event::Process {
                        robot_id: (*id).to_string(),
                        process: (*name).to_string(),
                        alive,
                    }),
                    _ => {}
                }
            })
            .wait()
            .map_err(z)?
    };

    let sender_id = format!("viewer-{}", std::process::id());
    let done = Arc::new(AtomicBool::new(false));
    let commands = {
        let (session, inbox, done) = (session.clone(), inbox.clone(), Arc::clone(&done));
        strata_runtime::thread::spawn("viewer-commands", move || {
            command_loop(&session, &sender_id, &command_rx, &inbox, &done)
        })?
    };

    // The fleet channel exists before the first client can connect.
    let mut view = View::new(context, session.clone(), inbox.clone());
    let address = Ready {
        http: format!("http://{http_addr}/"),
        foxglove: format!("ws://{}:{foxglove_port}", options.foxglove.ip()),
    };
    tracing::info!(page = %address.http, foxglove = %address.foxglove, "viewer ready");
    ready(&address);

    view_loop(&mut view, &rx, stop, &mut on_presence);

    drop(samples);
    drop(alive);
    drop(view);
    done.store(true, Ordering::Relaxed);
    let _ = commands.join();
    // The server's tasks end once each client's connection has closed; a browser that does not
    // answer the close must not hold the exit (the viewer stops within seconds of a SIGTERM).
    let stopped = runtime.block_on(async {
        tokio::time::timeout(Duration::from_secs(2), server.stop().wait()).await
    });
    if stopped.is_err() {
        tracing::warn!("the Foxglove server's clients did not close within 2 s: leaving them");
    }
    strata_wire::session::close_bounded(session, 4000);
    runtime.shutdown_timeout(Duration::from_secs(2));
    Ok(())
}

/// A Zenoh sample of `strata/<robot_id>/<topic>` into the inbox.
fn forward(inbox: &Inbox, sample: &zenoh::sample::Sample) {
    let key = sample.key_expr().as_str();
    let mut chunks = key.split('/').skip(1);
    let (Some(robot_id), Some(topic)) = (chunks.next(), chunks.next()) else {
        return;
    };
    if topic == "alive" {
        return;
    }
    inbox.send(Event::Sample {
        robot_id: robot_id.to_string(),
        topic: topic.to_string(),
        encoding: sample.encoding().to_string(),
        payload: sample.payload().to_bytes().into_owned(),
    });
}

/// Forwards client commands to the robots' bridges, one at a time, each retried with its
/// sequence number until answered (at most 10 s).
fn command_loop(
    session: &zenoh::Session,
    sender: &str,
    requests: &Receiver<Request>,
    inbox: &Inbox,
    done: &AtomicBool,
) {
    let mut seq = 0u64;
    while !done.load(Ordering::Relaxed) {
        let request = match requests.recv_timeout(Duration::from_millis(100)) {
            Ok(r) => r,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        seq += 1;
        let mut body = request.body.clone();
        body.insert("seq".into(), seq.into());
        body.insert("sender".into(), sender.into());
        let payload = serde_json::to_vec(&body).unwrap_or_default();
        let reply = strata_wire::session::send_command(
            session,
            &request.robot_id,
            request.kind,
            &payload,
            Duration::from_secs(10),
            &|| done.load(Ordering::Relaxed),
        )
        .unwrap_or_else(|| {
            refused("no reply from the robot's bridge (unreachable, or no commands)")
        });
        tracing::info!(
            robot_id = %request.robot_id,
            kind = request.kind,
            seq,
            outcome = ?reply.outcome,
            reason = %reply.reason,
            "command answered"
        );
        inbox.send(Event::Reply {
            robot_id: request.robot_id,
            kind: request.kind,
            reply,
        });
    }
}

/// The viewer loop's state.
struct View {
    context: Arc<Context>,
    session: zenoh::Session,
    inbox: Inbox,
    fleet: Fleet,
    fleet_channel: Arc<RawChannel>,
    channels: HashMap<(String, &'static str), Arc<RawChannel>>,
    /// The newest message of every channel, by channel id, for clients that subscribe late.
    latest: HashMap<u64, (Arc<RawChannel>, Vec<u8>)>,
    /// Per robot: laser mount (x, y, θ).
    renderer: scene::Renderer,
    known: Vec<&'static str>,
    /// The type each topic must carry, by topic name (the catalogue's, the map's, the robot's).
    expected: HashMap<&'static str, &'static str>,
    n_refused: u64,
    started_ns: u64,
    /// Each robot's presence as last reported.
    presence: HashMap<String, Presence>,
}

fn build_channel(context: &Arc<Context>, topic: &str, spec: &ChannelSpec) -> Arc<RawChannel> {
    let schema = Schema::new(
        spec.schema_name,
        "jsonschema",
        serde_json::to_vec(&scene::json_schema(spec.schema_name)).unwrap_or_default(),
    );
    ChannelBuilder::new(topic)
        .context(context)
        .message_encoding("json")
        .schema(schema)
        .build_raw()
        .unwrap_or_else(|_| unreachable_channel())
}

/// `build_raw` fails only without a message encoding, which [`build_channel`] always sets.
fn unreachable_channel() -> Arc<RawChannel> {
    unreachable!("a channel with a message encoding always builds")
}

impl View {
    fn new(context: Arc<Context>, session: zenoh::Session, inbox: Inbox) -> Self {
        let fleet_channel = build_channel(&context, "/fleet", &FLEET_CHANNEL);
        Self {
            context,
            session,
            inbox,
            fleet: Fleet::default(),
            fleet_channel,
            channels: HashMap::new(),
            latest: HashMap::new(),
            renderer: scene::Renderer::default(),
            known: wire::known_types(),
            expected: catalogue::topics()
                .iter()
                .map(|t| (t.name, t.type_name))
                .chain([
                    ("map", wire::MAP_TYPE),
                    ("image", wire::IMAGE_TYPE),
                    (wire::ROBOT_TOPIC, wire::ROBOT_TYPE),
                ])
                .collect(),
            n_refused: 0,
            started_ns: monotonic_ns(),
            presence: HashMap::new(),
        }
    }

    fn now_ns(&self) -> u64 {
        monotonic_ns().saturating_sub(self.started_ns)
    }

    fn log(&mut self, robot_id: &str, suffix: &'static str, value: &Value) {
        let Some(spec) = CHANNELS.iter().find(|c| c.suffix == suffix) else {
            return;
        };
        let channel = self
            .channels
            .entry((robot_id.to_string(), spec.suffix))
            .or_insert_with(|| build_channel(&self.context, &format!("/{robot_id}/{suffix}"), spec))
            .clone();
        let bytes = serde_json::to_vec(value).unwrap_or_default();
        channel.log(&bytes);
        self.latest
            .insert(u64::from(channel.id()), (channel, bytes));
    }

    /// Asks a robot's bridge for its latched state (replies come back as samples).
    fn ask_latched(&self, robot_id: &str) {
        self.ask(robot_id, LATCHED);
    }

    /// Asks again for the latched topics a live robot has not sent yet: the first answer may
    /// have come before the robot had them (a planner still loading its map), or been lost.
    fn ask_lacking(&self) {
        for (robot_id, topics) in self.fleet.lacking(LATCHED) {
            self.ask(&robot_id, &topics);
        }
    }

    fn ask(&self, robot_id: &str, topics: &[&str]) {
        for topic in topics {
            let inbox = self.inbox.clone();
            let asked = self
                .session
                .get(wire::key(robot_id, topic))
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .timeout(Duration::from_secs(2))
                .callback(move |reply| {
                    if let Ok(sample) = reply.result() {
                        forward(&inbox, sample);
                    }
                })
                .wait();
            if let Err(e) = asked {
                tracing::debug!(robot_id, topic, error = %e, "latched query not sent");
            }
        }
    }

    fn refuse(&mut self, robot_id: &str, topic: &str, why: &str) {
        self.n_refused += 1;
        tracing::warn!(robot_id, topic, why, "sample refused");
    }

    fn on_sample(&mut self, robot_id: &str, topic: &str, encoding: &str, payload: &[u8]) {
        if !wire::valid_chunk(robot_id) {
            return;
        }
        let value = match wire::decode(encoding, payload, &self.known) {
            Ok(v) => v,
            Err(e) => return self.refuse(robot_id, topic, &e.to_string()),
        };
        let expected = self.expected.get(topic).copied();
        let declared = encoding.strip_prefix("application/json;").unwrap_or("");
        if expected != Some(declared) {
            return self.refuse(robot_id, topic, &format!("`{declared}` on topic `{topic}`"));
        }
        if self.fleet.on_sample(robot_id, topic, self.now_ns()) {
            self.ask_latched(robot_id);
        }
        if let Err(e) = self.render(robot_id, topic, value) {
            self.refuse(robot_id, topic, &e);
        }
    }

    /// One sample as its Foxglove messages ([`scene::Renderer`]), logged on the robot's channels.
    fn render(&mut self, id: &str, topic: &str, value: Value) -> Result<(), String> {
        for (suffix, message) in self.renderer.render(id, topic, value)? {
            self.log(id, suffix, &message);
        }
        Ok(())
    }

    fn on_event(&mut self, event: Event) {
        match event {
            Event::Sample {
                robot_id,
                topic,
                encoding,
                payload,
            } => self.on_sample(&robot_id, &topic, &encoding, &payload),
            Event::Alive { robot_id, alive } => {
                if !wire::valid_chunk(&robot_id) {
                    return;
                }
                tracing::info!(robot_id = %robot_id, alive, "robot liveliness");
                if self.fleet.on_alive(&robot_id, alive, self.now_ns()) {
                    self.ask_latched(&robot_id);
                }
            }
            Event::Process {
                robot_id,
                process,
                alive,
            } => {
                if wire::valid_chunk(&robot_id) {
                    self.fleet.on_process(&robot_id, &process, alive);
                }
            }
            Event::Subscribed { channel, sink } => {
                if let Some((c, bytes)) = self.latest.get(&channel) {
                    c.log_to_sink(bytes, sink);
                }
                if channel == u64::from(self.fleet_channel.id()) {
                    let _ = self.publish_fleet();
                }
            }
            Event::Reply {
                robot_id,
                kind,
                reply,
            } => self.log(
                &robot_id,
                "command_reply",
                &scene::command_reply(kind, &reply),
            ),
        }
    }

    /// Publishes `/fleet`; returns the robots whose presence changed since the last time.
    fn publish_fleet(&mut self) -> Vec<RobotEntry> {
        let report = self.fleet.report(self.now_ns());
        let changed: Vec<RobotEntry> = report
            .robots
            .iter()
            .filter(|r| self.presence.insert(r.robot_id.clone(), r.presence) != Some(r.presence))
            .cloned()
            .collect();
        let mut v = serde_json::to_value(&report).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            o.insert("n_refused".into(), self.n_refused.into());
            o.insert(
                "n_dropped".into(),
                self.inbox.n_dropped.load(Ordering::Relaxed).into(),
            );
        }
        self.fleet_channel
            .log(&serde_json::to_vec(&v).unwrap_or_default());
        changed
    }
}

fn view_loop(
    view: &mut View,
    rx: &Receiver<Event>,
    stop: &dyn Fn() -> bool,
    on_presence: &mut dyn FnMut(&RobotEntry),
) {
    let mut last_fleet_ns = 0u64;
    let mut last_ask_ns = 0u64;
    while !stop() {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(event) => view.on_event(event),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = view.now_ns();
        if now.saturating_sub(last_fleet_ns) >= 250_000_000 {
            last_fleet_ns = now;
            for robot in view.publish_fleet() {
                on_presence(&robot);
            }
        }
        if now.saturating_sub(last_ask_ns) >= 2_000_000_000 {
            last_ask_ns = now;
            view.ask_lacking();
        }
    }
}
