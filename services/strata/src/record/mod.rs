//! `strata record`: a deployment's topics into an MCAP file ([`file`]), and the `recorder`
//! service that does it under supervision.
//!
//! The recorder never slows the robot (the bridge's rule): its loop only copies each new sample
//! out of shared memory into a bounded queue, counting what does not fit; a writer thread of its
//! own encodes (the wire JSON, and the Foxglove view through [`strata_viewer::scene::Renderer`],
//! the viewer's own mapping) and writes. Chunks close at least once a second, so a recorder
//! killed mid-run leaves a file readable up to its last second.

pub mod file;
pub mod replay;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use serde::Deserialize;
use strata_bridge::wire;
use strata_interfaces::catalogue::{self, Message, SliceTopic, Topic, TopicVisitor};
use strata_runtime::clock::wall_unix_ns;
use strata_runtime::config::FileError;
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::node::{Node, SliceSubscriber, Subscriber};
use strata_viewer::scene::{self, Renderer};

pub use file::Compression;

/// Topics never recorded by default: heartbeats (the `health` topic carries what they tell)
/// and injected faults.
const NOT_BY_DEFAULT: &[&str] = &["heartbeat", "fault"];

/// The `recorder` service's configuration (`[process.config]`), and `strata record`'s options.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// The file, relative to the manifest's folder (for the service) or the working directory
    /// (for `strata record`).
    pub output: PathBuf,
    /// Topics to record (empty: every catalogue topic but `heartbeat` and `fault`).
    pub topics: Vec<String>,
    /// Chunk compression.
    pub compression: Compression,
    /// Samples the queue between the loop and the writer holds; more are dropped and counted.
    pub queue: usize,
    /// Chunks close at this size, or after a second.
    pub chunk_kib: u64,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            output: PathBuf::from("strata.mcap"),
            topics: Vec::new(),
            compression: Compression::Zstd,
            queue: 4096,
            chunk_kib: 1024,
        }
    }
}

impl RecordConfig {
    /// Refuses unknown topics, naming the catalogue's, and an empty queue.
    pub fn validate(&self) -> Result<(), String> {
        for t in &self.topics {
            if !catalogue::TOPIC_NAMES.contains(&t.as_str()) {
                return Err(format!(
                    "topics: unknown topic `{t}`; the catalogue has: {}",
                    catalogue::TOPIC_NAMES.join(", ")
                ));
            }
        }
        if self.queue == 0 || self.chunk_kib == 0 {
            return Err("queue and chunk_kib must be at least 1".into());
        }
        if self.output.as_os_str().is_empty() {
            return Err("output must name a file".into());
        }
        Ok(())
    }

    /// The topics recorded.
    pub fn topic_names(&self) -> Vec<String> {
        if self.topics.is_empty() {
            catalogue::TOPIC_NAMES
                .iter()
                .filter(|t| !NOT_BY_DEFAULT.contains(t))
                .map(|t| (*t).to_string())
                .collect()
        } else {
            self.topics.clone()
        }
    }
}

/// Checks the `recorder` service's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<RecordConfig, FileError> {
    spec.parse_checked(RecordConfig::validate)
}

/// A sample copied out of shared memory, encoded later on the writer thread.
trait Captured: Send {
    fn encode(&self) -> Vec<u8>;
}

impl<T: Message + Send> Captured for T {
    fn encode(&self) -> Vec<u8> {
        wire::encode(self)
    }
}

struct MapSample {
    info: strata_interfaces::msg::GridInfo,
    cells: Vec<u8>,
}

impl Captured for MapSample {
    fn encode(&self) -> Vec<u8> {
        wire::encode_map(&self.info, &self.cells)
    }
}

struct Entry {
    topic: usize,
    log_time: u64,
    publish_time: u64,
    sample: Box<dyn Captured>,
}

/// One recorded topic: takes every new sample.
trait Tap {
    fn drain(&mut self, push: &mut dyn FnMut(u64, Box<dyn Captured>)) -> Result<(), String>;
}

struct TypedTap<T: Message>(Subscriber<T>);

impl<T: Message + Send> Tap for TypedTap<T> {
    fn drain(&mut self, push: &mut dyn FnMut(u64, Box<dyn Captured>)) -> Result<(), String> {
        self.0
            .for_each(|m| push(m.header().stamp_ns, Box::new(*m)))
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

struct MapTap(SliceSubscriber<strata_interfaces::msg::GridInfo>);

impl Tap for MapTap {
    fn drain(&mut self, push: &mut dyn FnMut(u64, Box<dyn Captured>)) -> Result<(), String> {
        self.0
            .for_each(|info, cells| {
                let sample = MapSample {
                    info: *info,
                    cells: cells.to_vec(),
                };
                push(info.header.stamp_ns, Box::new(sample));
            })
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

struct Opener<'a> {
    node: &'a Node,
    tap: Option<anyhow::Result<(Box<dyn Tap>, &'static str)>>,
}

impl TopicVisitor for Opener<'_> {
    fn visit<T: Message>(&mut self, topic: Topic<T>) {
        let type_name = catalogue::topics()
            .iter()
            .find(|t| t.name == topic.name)
            .map_or("strata/unknown/v0", |t| t.type_name);
        self.tap = Some(
            self.node
                .subscriber(topic)
                .map(|s| (Box::new(TypedTap(s)) as Box<dyn Tap>, type_name))
                .map_err(anyhow::Error::from),
        );
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        self.tap = Some(if topic.name == catalogue::MAP.name {
            self.node
                .slice_subscriber(catalogue::MAP)
                .map(|s| (Box::new(MapTap(s)) as Box<dyn Tap>, wire::MAP_TYPE))
                .map_err(anyhow::Error::from)
        } else {
            Err(anyhow::anyhow!(
                "slice topic `{}` cannot be recorded",
                topic.name
            ))
        });
    }
}

/// What the deployment is, written into the file at the start.
pub struct Provenance<'a> {
    /// The manifest.
    pub manifest: &'a Manifest,
    /// The deployment's iceoryx2 prefix (the manifest's, or `--prefix`).
    pub prefix: &'a str,
    /// The deployment's time scale, if known.
    pub time_scale: Option<f64>,
}

/// Totals of one recording.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Totals {
    /// The file.
    pub file: String,
    /// Samples taken per topic.
    pub recorded: BTreeMap<String, u64>,
    /// Samples dropped per topic.
    pub dropped: BTreeMap<String, u64>,
}

/// A recording under way: the taps on this thread, the writer on its own.
pub struct Recorder {
    taps: Vec<(String, Box<dyn Tap>)>,
    tx: Option<SyncSender<Entry>>,
    taken: Arc<Vec<AtomicU64>>,
    dropped: Arc<Vec<AtomicU64>>,
    writer: Option<std::thread::JoinHandle<anyhow::Result<()>>>,
    path: PathBuf,
}

impl Recorder {
    /// Opens every topic of `config` on `node` and starts writing `path`: the manifest and every
    /// process's configuration as attachments, the deployment as metadata, the robot's
    /// description as the `robot` topic.
    pub fn start(
        node: &Node,
        config: &RecordConfig,
        path: &Path,
        provenance: &Provenance<'_>,
    ) -> anyhow::Result<Self> {
        let names = config.topic_names();
        let mut taps = Vec::new();
        let mut types = Vec::new();
        for name in &names {
            let mut opener = Opener { node, tap: None };
            catalogue::visit_topic(name, &mut opener);
            let (tap, type_name) = opener
                .tap
                .unwrap_or_else(|| Err(anyhow::anyhow!("unknown topic `{name}`")))?;
            taps.push((name.clone(), tap));
            types.push((name.clone(), type_name));
        }
        let mut writer = file::RecordWriter::create(
            path,
            config.compression,
            config.chunk_kib.saturating_mul(1024),
        )?;
        let manifest = provenance.manifest;
        let now = wall_unix_ns();
        let text = std::fs::read(&manifest.path).unwrap_or_default();
        writer.attach("manifest.toml", "application/toml", &text, now)?;
        for p in &manifest.processes {
            let table = toml::to_string(&p.config).unwrap_or_default();
            let name = format!("config/{}.toml", p.name);
            writer.attach(&name, "application/toml", table.as_bytes(), now)?;
        }
        writer.metadata(
            file::DEPLOYMENT_METADATA,
            BTreeMap::from([
                ("name".into(), manifest.name.clone()),
                ("robot_id".into(), manifest.robot_id.clone()),
                ("prefix".into(), provenance.prefix.to_string()),
                (
                    "time_scale".into(),
                    provenance
                        .time_scale
                        .map_or("unknown".into(), |t| t.to_string()),
                ),
                ("manifest".into(), manifest.path.display().to_string()),
            ]),
        )?;
        let robot_id = manifest.robot_id.clone();
        let robot = serde_json::to_vec(&manifest.robot).unwrap_or_default();
        let n = taps.len();
        let taken: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
        let dropped: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
        let (tx, rx) = std::sync::mpsc::sync_channel(config.queue);
        let thread = {
            let (taken, dropped) = (Arc::clone(&taken), Arc::clone(&dropped));
            std::thread::Builder::new()
                .name("recorder-writer".into())
                .spawn(move || {
                    write_loop(
                        &rx, writer, &types, &robot_id, &robot, now, &taken, &dropped,
                    )
                })?
        };
        Ok(Self {
            taps,
            tx: Some(tx),
            taken,
            dropped,
            writer: Some(thread),
            path: path.to_path_buf(),
        })
    }

    /// Copies every new sample into the queue; returns how many it took.
    pub fn poll(&mut self) -> usize {
        let Some(tx) = &self.tx else { return 0 };
        let mut n = 0;
        for (k, (name, tap)) in self.taps.iter_mut().enumerate() {
            let (taken, dropped) = (&self.taken[k], &self.dropped[k]);
            let mut push = |stamp: u64, sample: Box<dyn Captured>| {
                n += 1;
                taken.fetch_add(1, Ordering::Relaxed);
                let entry = Entry {
                    topic: k,
                    log_time: wall_unix_ns(),
                    publish_time: stamp,
                    sample,
                };
                if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
                    tx.try_send(entry)
                {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            };
            if let Err(e) = tap.drain(&mut push) {
                dropped.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(topic = %name, error = %e, "receive failed");
            }
        }
        n
    }

    /// Stops taking samples, lets the writer finish the file (its summary and the totals), and
    /// returns the totals.
    pub fn finish(mut self) -> anyhow::Result<Totals> {
        self.poll();
        self.tx = None;
        if let Some(w) = self.writer.take() {
            w.join()
                .map_err(|_| anyhow::anyhow!("the recorder's writer thread panicked"))??;
        }
        Ok(self.totals())
    }

    fn totals(&self) -> Totals {
        let per = |v: &Vec<AtomicU64>| {
            self.taps
                .iter()
                .zip(v.iter())
                .map(|((name, _), c)| (name.clone(), c.load(Ordering::Relaxed)))
                .collect()
        };
        Totals {
            file: self.path.display().to_string(),
            recorded: per(&self.taken),
            dropped: per(&self.dropped),
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn write_loop(
    rx: &Receiver<Entry>,
    mut writer: file::RecordWriter,
    types: &[(String, &'static str)],
    robot_id: &str,
    robot: &[u8],
    started: u64,
    taken: &[AtomicU64],
    dropped: &[AtomicU64],
) -> anyhow::Result<()> {
    let mut renderer = Renderer::default();
    let mut put = |writer: &mut file::RecordWriter,
                   topic: &str,
                   type_name: &str,
                   log_time: u64,
                   publish_time: u64,
                   payload: &[u8]|
     -> anyhow::Result<()> {
        writer.write_strata(topic, type_name, log_time, publish_time, payload)?;
        if !Renderer::draws(topic) {
            return Ok(());
        }
        let Ok(value) = serde_json::from_slice(payload) else {
            return Ok(());
        };
        // A sample the view cannot draw is still recorded as it came.
        for (suffix, message) in renderer.render(robot_id, topic, value).unwrap_or_default() {
            if let Some(spec) = scene::CHANNELS.iter().find(|c| c.suffix == suffix) {
                writer.write_view(robot_id, spec, log_time, publish_time, &message)?;
            }
        }
        Ok(())
    };
    put(
        &mut writer,
        wire::ROBOT_TOPIC,
        wire::ROBOT_TYPE,
        started,
        0,
        robot,
    )?;
    let mut last_flush = wall_unix_ns();
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(e) => {
                let (topic, type_name) = &types[e.topic];
                let payload = e.sample.encode();
                put(
                    &mut writer,
                    topic,
                    type_name,
                    e.log_time,
                    e.publish_time,
                    &payload,
                )?;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = wall_unix_ns();
        if now.saturating_sub(last_flush) >= 1_000_000_000 {
            writer.flush()?;
            last_flush = now;
        }
    }
    let mut totals = BTreeMap::new();
    for (k, (name, _)) in types.iter().enumerate() {
        totals.insert(
            format!("recorded.{name}"),
            taken[k].load(Ordering::Relaxed).to_string(),
        );
        totals.insert(
            format!("dropped.{name}"),
            dropped[k].load(Ordering::Relaxed).to_string(),
        );
    }
    writer.metadata(file::TOTALS_METADATA, totals)?;
    writer.finish()
}

/// The `recorder` service: records until SIGTERM, then finishes the file.
pub fn run(ctx: strata_runtime::ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let path = ctx.process.resolve(&config.output);
    let node = ctx.node()?;
    let mut recorder = Recorder::start(
        &node,
        &config,
        &path,
        &Provenance {
            manifest: &ctx.manifest,
            prefix: ctx.iox.prefix(),
            time_scale: Some(ctx.clock.time_scale()),
        },
    )?;
    tracing::info!(file = %path.display(), "recording");
    let mut exec = strata_runtime::Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_millis(2));
    exec.run(|wake| {
        if let strata_runtime::Wake::Tick { .. } = wake {
            recorder.poll();
        }
        strata_runtime::Flow::Continue
    })?;
    let totals = recorder.finish()?;
    let dropped: u64 = totals.dropped.values().sum();
    if dropped > 0 {
        tracing::warn!(dropped, file = %totals.file, "recording finished with drops");
    } else {
        tracing::info!(file = %totals.file, "recording finished");
    }
    Ok(())
}

/// `strata record`: records a running deployment until `duration` or Ctrl-C.
pub fn record_running(
    node: &Node,
    manifest: &Manifest,
    config: &RecordConfig,
    duration: Option<Duration>,
) -> anyhow::Result<Totals> {
    let provenance = Provenance {
        manifest,
        prefix: &manifest.prefix,
        time_scale: None,
    };
    let mut recorder = Recorder::start(node, config, &config.output, &provenance)?;
    let watch = strata_runtime::clock::Stopwatch::start();
    while !strata_runtime::signals::termination_requested()
        && duration.is_none_or(|d| watch.elapsed() < d)
    {
        if recorder.poll() == 0 {
            strata_runtime::clock::pause(Duration::from_millis(2));
        }
    }
    recorder.finish()
}
