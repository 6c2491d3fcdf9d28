//! `strata record`: a deployment's topics into an MCAP file ([`file`]), and the `recorder`
//! service that does it under supervision.
//!
//! The recorder never slows the robot (the bridge's rule): its loop only copies each new sample
//! out of shared memory into a bounded queue, counting what does not fit; a writer thread of its
//! own encodes (the wire JSON, and the Foxglove view through [`strata_wire::scene::Renderer`],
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
use strata_interfaces::catalogue::{self, Message, SliceTopic, Topic, TopicVisitor};
use strata_runtime::clock::wall_unix_ns;
use strata_runtime::config::FileError;
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::node::{Node, SliceSubscriber, Subscriber};
use strata_wire as wire;
use strata_wire::scene::{self, Renderer};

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
    /// Start a new file once the current one reaches this size (`"1GiB"`, `"512MiB"`, or
    /// bytes): `run.mcap`, then `run_001.mcap`, `run_002.mcap` ... Each file is whole on its
    /// own. None: one file.
    pub split_size: Option<ByteSize>,
}

/// A size in bytes, written `1GiB`, `512MiB`, `64KiB`, `10MB` or as a number of bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct ByteSize(pub u64);

impl std::str::FromStr for ByteSize {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
        let (digits, unit) = t.split_at(split);
        let unit_bytes: u64 = match unit.trim() {
            "" | "B" => 1,
            "KiB" => 1 << 10,
            "MiB" => 1 << 20,
            "GiB" => 1 << 30,
            "kB" | "KB" => 1_000,
            "MB" => 1_000_000,
            "GB" => 1_000_000_000,
            other => {
                return Err(format!(
                    "`{text}`: unknown unit `{other}` (use B, KiB, MiB, GiB, kB, MB or GB)"
                ))
            }
        };
        let n: u64 = digits
            .parse()
            .map_err(|_| format!("`{text}` is not a size such as 1GiB or 512MiB"))?;
        n.checked_mul(unit_bytes)
            .map(ByteSize)
            .ok_or_else(|| format!("`{text}` is too large"))
    }
}

impl<'de> Deserialize<'de> for ByteSize {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Bytes(u64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Bytes(n) => Ok(ByteSize(n)),
            Raw::Text(t) => t.parse().map_err(serde::de::Error::custom),
        }
    }
}

/// The smallest `split_size`: smaller files would be mostly their preamble.
pub const MIN_SPLIT: ByteSize = ByteSize(64 << 10);

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            output: PathBuf::from("strata.mcap"),
            topics: Vec::new(),
            compression: Compression::Zstd,
            queue: 4096,
            chunk_kib: 1024,
            split_size: None,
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
        if self.split_size.is_some_and(|s| s < MIN_SPLIT) {
            return Err(format!(
                "split_size must be at least {} KiB",
                MIN_SPLIT.0 >> 10
            ));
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

/// A slice topic's sample (`map`, `image`): its header and bytes, and how they go on the wire.
struct SliceSample<H> {
    header: H,
    bytes: Vec<u8>,
    encode: fn(&H, &[u8]) -> Vec<u8>,
}

impl<H: Send> Captured for SliceSample<H> {
    fn encode(&self) -> Vec<u8> {
        (self.encode)(&self.header, &self.bytes)
    }
}

struct SliceTap<H: Message> {
    subscriber: SliceSubscriber<H>,
    encode: fn(&H, &[u8]) -> Vec<u8>,
}

impl<H: Message + Send> Tap for SliceTap<H> {
    fn drain(&mut self, push: &mut dyn FnMut(u64, Box<dyn Captured>)) -> Result<(), String> {
        let encode = self.encode;
        self.subscriber
            .for_each(|header, bytes| {
                let sample = SliceSample {
                    header: *header,
                    bytes: bytes.to_vec(),
                    encode,
                };
                push(header.header().stamp_ns, Box::new(sample));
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
        fn open<H: Message + Send>(
            node: &Node,
            topic: SliceTopic<H, u8>,
            encode: fn(&H, &[u8]) -> Vec<u8>,
            type_name: &'static str,
        ) -> anyhow::Result<(Box<dyn Tap>, &'static str)> {
            let subscriber = node.slice_subscriber(topic)?;
            Ok((Box::new(SliceTap { subscriber, encode }), type_name))
        }
        self.tap = Some(if topic.name == catalogue::MAP.name {
            open(self.node, catalogue::MAP, wire::encode_map, wire::MAP_TYPE)
        } else if topic.name == catalogue::IMAGE.name {
            open(
                self.node,
                catalogue::IMAGE,
                wire::encode_image,
                wire::IMAGE_TYPE,
            )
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
    /// The (first) file.
    pub file: String,
    /// Every file written, in order (more than one when split).
    pub files: Vec<String>,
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
    writer: Option<std::thread::JoinHandle<anyhow::Result<Vec<PathBuf>>>>,
    path: PathBuf,
    files: Vec<PathBuf>,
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
            let latched = catalogue::topics().iter().any(|t| {
                t.name == name.as_str() && t.class == Some(strata_interfaces::QosClass::Latched)
            });
            types.push(TopicType {
                name: name.clone(),
                type_name,
                latched,
            });
        }
        let manifest = provenance.manifest;
        let now = wall_unix_ns();
        let mut attachments = vec![(
            "manifest.toml".to_string(),
            std::fs::read(&manifest.path).unwrap_or_default(),
        )];
        for p in &manifest.processes {
            let table = toml::to_string(&p.config).unwrap_or_default();
            attachments.push((format!("config/{}.toml", p.name), table.into_bytes()));
        }
        let preamble = Preamble {
            base: path.to_path_buf(),
            compression: config.compression,
            chunk_bytes: config.chunk_kib.saturating_mul(1024),
            split_bytes: config.split_size.map(|s| s.0),
            flush_every_ns: 1_000_000_000,
            attachments,
            deployment: BTreeMap::from([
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
            robot_id: manifest.robot_id.clone(),
            robot: serde_json::to_vec(&manifest.robot).unwrap_or_default(),
            started: now,
        };
        // The first file is opened here, so that a path that cannot be written fails the start.
        let first = preamble.open(0, None)?;
        let n = taps.len();
        let taken: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
        let dropped: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
        let (tx, rx) = std::sync::mpsc::sync_channel(config.queue);
        let thread = {
            let (taken, dropped) = (Arc::clone(&taken), Arc::clone(&dropped));
            strata_runtime::thread::spawn("recorder-writer", move || {
                write_loop(&rx, &preamble, first, &types, &taken, &dropped)
            })?
        };
        Ok(Self {
            taps,
            tx: Some(tx),
            taken,
            dropped,
            writer: Some(thread),
            path: path.to_path_buf(),
            files: Vec::new(),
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
            self.files = w
                .join()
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
            files: self.files.iter().map(|f| f.display().to_string()).collect(),
            recorded: per(&self.taken),
            dropped: per(&self.dropped),
        }
    }
}

/// A recorded topic, for the writer.
struct TopicType {
    name: String,
    type_name: &'static str,
    /// Its QoS is latched: its last message is repeated at the start of each split file.
    latched: bool,
}

/// What every file of a recording starts with, and how files are made.
struct Preamble {
    base: PathBuf,
    compression: Compression,
    chunk_bytes: u64,
    split_bytes: Option<u64>,
    /// Chunks close (and the split size is checked) this often, wall ns.
    flush_every_ns: u64,
    /// The manifest and every process's configuration.
    attachments: Vec<(String, Vec<u8>)>,
    deployment: BTreeMap<String, String>,
    robot_id: String,
    /// The robot's description, wire JSON.
    robot: Vec<u8>,
    started: u64,
}

impl Preamble {
    /// Creates file `part` of the recording (see [`file::part_path`]) with its attachments and
    /// metadata; `previous` names the file before it.
    fn open(
        &self,
        part: u32,
        previous: Option<&Path>,
    ) -> anyhow::Result<(PathBuf, file::RecordWriter)> {
        let path = file::part_path(&self.base, part);
        let mut writer = file::RecordWriter::create(&path, self.compression, self.chunk_bytes)?;
        for (name, data) in &self.attachments {
            writer.attach(name, "application/toml", data, self.started)?;
        }
        let mut deployment = self.deployment.clone();
        if let Some(previous) = previous {
            deployment.insert("part".into(), part.to_string());
            let name = previous.file_name().unwrap_or_default();
            deployment.insert("previous".into(), name.to_string_lossy().into_owned());
        }
        writer.metadata(file::DEPLOYMENT_METADATA, deployment)?;
        Ok((path, writer))
    }
}

/// Writes one message (topic, type, log time, publish time, wire payload) and its view.
type PutFn<'a> =
    dyn FnMut(&mut file::RecordWriter, &str, &str, u64, u64, &[u8]) -> anyhow::Result<()> + 'a;

/// The writer thread: encodes each queued sample, writes it (and its Foxglove view), closes a
/// chunk every second, and when the file reaches the split size starts the next one with the
/// robot and the last message of each latched topic, so each file stands alone. Returns the
/// files written.
fn write_loop(
    rx: &Receiver<Entry>,
    preamble: &Preamble,
    first: (PathBuf, file::RecordWriter),
    types: &[TopicType],
    taken: &[AtomicU64],
    dropped: &[AtomicU64],
) -> anyhow::Result<Vec<PathBuf>> {
    let robot_id = preamble.robot_id.as_str();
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
    let totals = || {
        let mut totals = BTreeMap::new();
        for (k, t) in types.iter().enumerate() {
            totals.insert(
                format!("recorded.{}", t.name),
                taken[k].load(Ordering::Relaxed).to_string(),
            );
            totals.insert(
                format!("dropped.{}", t.name),
                dropped[k].load(Ordering::Relaxed).to_string(),
            );
        }
        totals
    };
    let (path, mut writer) = first;
    let mut files = vec![path];
    let robot = |writer: &mut file::RecordWriter, put: &mut PutFn<'_>| {
        put(
            writer,
            wire::ROBOT_TOPIC,
            wire::ROBOT_TYPE,
            preamble.started,
            0,
            &preamble.robot,
        )
    };
    robot(&mut writer, &mut put)?;
    // The last message of each latched topic: (log time, publish time, payload).
    let mut latched: BTreeMap<usize, (u64, u64, Vec<u8>)> = BTreeMap::new();
    let mut last_flush = wall_unix_ns();
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(e) => {
                let t = &types[e.topic];
                let payload = e.sample.encode();
                put(
                    &mut writer,
                    &t.name,
                    t.type_name,
                    e.log_time,
                    e.publish_time,
                    &payload,
                )?;
                if t.latched {
                    latched.insert(e.topic, (e.log_time, e.publish_time, payload));
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = wall_unix_ns();
        if now.saturating_sub(last_flush) >= preamble.flush_every_ns {
            writer.flush()?;
            last_flush = now;
            let full = preamble
                .split_bytes
                .is_some_and(|limit| writer.bytes_written() >= limit);
            if full {
                // The counts so far close this file; the next starts whole.
                writer.metadata(file::TOTALS_METADATA, totals())?;
                let previous = files.last().cloned().unwrap_or_default();
                let part = files.len() as u32;
                let (path, next) = preamble.open(part, Some(&previous))?;
                std::mem::replace(&mut writer, next).finish()?;
                tracing::info!(file = %path.display(), part, "recording continues in a new file");
                files.push(path);
                robot(&mut writer, &mut put)?;
                for (k, (log_time, publish_time, payload)) in &latched {
                    let t = &types[*k];
                    put(
                        &mut writer,
                        &t.name,
                        t.type_name,
                        *log_time,
                        *publish_time,
                        payload,
                    )?;
                }
            }
        }
    }
    writer.metadata(file::TOTALS_METADATA, totals())?;
    writer.finish()?;
    Ok(files)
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

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::msg::{EstopState, VelocityCommand};

    #[test]
    fn sizes_read_with_their_units_and_bad_ones_are_named() {
        let parse = |t: &str| t.parse::<ByteSize>();
        assert_eq!(parse("1GiB"), Ok(ByteSize(1 << 30)));
        assert_eq!(parse("512MiB"), Ok(ByteSize(512 << 20)));
        assert_eq!(parse("64KiB"), Ok(ByteSize(65_536)));
        assert_eq!(parse("10MB"), Ok(ByteSize(10_000_000)));
        assert_eq!(parse("4096"), Ok(ByteSize(4096)));
        assert!(parse("1 TiB").unwrap_err().contains("unknown unit `TiB`"));
        assert!(parse("GiB").unwrap_err().contains("not a size"));
        assert!(parse("99999999999GiB").unwrap_err().contains("too large"));
        let c: RecordConfig = toml::from_str("split_size = \"2MiB\"").unwrap();
        assert_eq!(c.split_size, Some(ByteSize(2 << 20)));
        let c: RecordConfig = toml::from_str("split_size = 1000").unwrap();
        assert!(c.validate().unwrap_err().contains("at least 64 KiB"));
        assert!(toml::from_str::<RecordConfig>("split_size = \"2PB\"").is_err());
    }

    #[test]
    fn a_split_recording_is_files_each_whole_with_the_latched_state_and_nothing_lost() {
        let dir = std::env::temp_dir().join(format!("strata-split-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let base = dir.join("run.mcap");
        let preamble = Preamble {
            base: base.clone(),
            compression: Compression::None,
            chunk_bytes: 16 << 10,
            split_bytes: Some(64 << 10),
            flush_every_ns: 0,
            attachments: vec![("manifest.toml".into(), b"[deployment]".to_vec())],
            deployment: BTreeMap::from([("name".into(), "t".into())]),
            robot_id: "r1".into(),
            robot: b"{}".to_vec(),
            started: 1,
        };
        let types = [
            TopicType {
                name: "estop_state".into(),
                type_name: "strata/EstopState/v1",
                latched: true,
            },
            TopicType {
                name: "cmd_vel".into(),
                type_name: "strata/VelocityCommand/v1",
                latched: false,
            },
        ];
        let (taken, dropped) = (
            [AtomicU64::new(1), AtomicU64::new(3000)],
            [AtomicU64::new(0), AtomicU64::new(0)],
        );
        let (tx, rx) = std::sync::mpsc::sync_channel(8192);
        let entry = |topic: usize, k: u64, sample: Box<dyn Captured>| Entry {
            topic,
            log_time: 10 + k,
            publish_time: k,
            sample,
        };
        tx.send(entry(0, 0, Box::<EstopState>::default())).unwrap();
        for k in 1..=3000u64 {
            let mut cmd = VelocityCommand::default();
            cmd.header.seq = k;
            cmd.twist.v_mps = k as f64 * 1e-4;
            tx.send(entry(1, k, Box::new(cmd))).unwrap();
        }
        drop(tx);
        let first = preamble.open(0, None).unwrap();
        let files = write_loop(&rx, &preamble, first, &types, &taken, &dropped).unwrap();
        assert!(files.len() >= 3, "{files:?}");
        assert_eq!(files[0], base);
        assert_eq!(files[1], dir.join("run_001.mcap"));
        let mut seqs = Vec::new();
        for (part, f) in files.iter().enumerate() {
            let info = file::info(f).unwrap();
            assert!(info.complete, "{f:?}");
            assert_eq!(info.attachments, ["manifest.toml"]);
            if part > 0 {
                assert_eq!(info.deployment["part"], part.to_string());
                let previous = files[part - 1].file_name().unwrap().to_string_lossy();
                assert_eq!(info.deployment["previous"], previous);
                // Split files stop near the size asked (one chunk over at most).
                let size = std::fs::metadata(&files[part - 1]).unwrap().len();
                assert!(size < (64 + 40) << 10, "{size}");
            }
            let (records, damage) = file::messages(&std::fs::read(f).unwrap());
            assert_eq!(damage, None);
            let on = |t: &str| records.iter().filter(|r| r.topic == t).count();
            assert_eq!(on("robot"), 1, "{f:?}");
            assert_eq!(
                on("estop_state"),
                1,
                "the latched state opens every file: {f:?}"
            );
            for r in records.iter().filter(|r| r.topic == "cmd_vel") {
                let cmd: VelocityCommand = serde_json::from_slice(&r.data).unwrap();
                seqs.push(cmd.header.seq);
            }
        }
        assert_eq!(
            seqs,
            (1..=3000).collect::<Vec<_>>(),
            "every message, once, in order"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
