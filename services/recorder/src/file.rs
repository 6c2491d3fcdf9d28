//! Recordings on disk: MCAP files (<https://mcap.dev>), written and read through the `mcap`
//! crate. This module is the one that reads and writes them.
//!
//! A recording has two kinds of channels:
//! - **Strata's own**, one per recorded topic, named as in the catalogue (`pose`, `scan`,
//!   `map`, `robot`): message encoding `json`, the payload exactly the wire form of
//!   `docs/wire.md`, the schema named by the versioned type (`strata/PoseEstimate/v2`, channel
//!   metadata `strata.type`). Replay reads these, and they decode to the very message recorded.
//! - **The Foxglove view**, `/<robot_id>/<suffix>` as `strata view` names them (`/r1/scan` as
//!   `foxglove.LaserScan`, `/r1/tf`, `/r1/map` ...), so that Foxglove shows the map, the robot,
//!   its scan and paths when the file is opened.
//!
//! Every message's `log_time` is the wall-clock (Unix) time it reached the recorder, its
//! `publish_time` the message's own deployment-time stamp.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use strata_wire::scene::{self, ChannelSpec};

/// The MCAP profile of Strata's recordings.
pub const PROFILE: &str = "strata";
/// The channel metadata key holding a Strata channel's type name.
pub const TYPE_KEY: &str = "strata.type";
/// The metadata record the recorder writes when it finishes: messages and drops per topic.
pub const TOTALS_METADATA: &str = "strata.recorder";
/// The metadata record describing the deployment recorded.
pub const DEPLOYMENT_METADATA: &str = "strata.deployment";

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// Zstandard (the default: smallest files).
    #[default]
    Zstd,
    /// LZ4 (fastest).
    Lz4,
    /// None.
    None,
}

impl Compression {
    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
            Self::None => None,
        }
    }
}

/// Writes one recording.
pub struct RecordWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// Strata channels by topic.
    strata: HashMap<String, u16>,
    /// Foxglove channels by full topic.
    views: HashMap<String, u16>,
    sequences: HashMap<u16, u32>,
}

impl RecordWriter {
    /// Creates `path` (replacing it) with chunks of at most `chunk_bytes`.
    pub fn create(path: &Path, compression: Compression, chunk_bytes: u64) -> anyhow::Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("strata ", env!("CARGO_PKG_VERSION")))
            .compression(compression.mcap())
            .chunk_size(Some(chunk_bytes))
            .create(BufWriter::new(file))
            .with_context(|| format!("cannot start the MCAP file {}", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            strata: HashMap::new(),
            views: HashMap::new(),
            sequences: HashMap::new(),
        })
    }

    fn failed(&self, what: &str) -> impl FnOnce(mcap::McapError) -> anyhow::Error + '_ {
        let what = what.to_string();
        move |e| anyhow::anyhow!("{}: {what}: {e}", self.path.display())
    }

    fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> anyhow::Result<u16> {
        let schema = serde_json::to_vec(&scene::json_schema(schema_name)).unwrap_or_default();
        let schema_id = self
            .writer
            .add_schema(schema_name, "jsonschema", &schema)
            .map_err(|e| anyhow::anyhow!("{}: schema {schema_name}: {e}", self.path.display()))?;
        self.writer
            .add_channel(schema_id, topic, "json", metadata)
            .map_err(|e| anyhow::anyhow!("{}: channel {topic}: {e}", self.path.display()))
    }

    fn put(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> anyhow::Result<()> {
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        *sequence = sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time,
            publish_time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(self.failed("message"))
    }

    /// One message of Strata topic `topic` (type `type_name`), its wire payload.
    pub fn write_strata(
        &mut self,
        topic: &str,
        type_name: &str,
        log_time: u64,
        publish_time: u64,
        payload: &[u8],
    ) -> anyhow::Result<()> {
        let id = match self.strata.get(topic) {
            Some(id) => *id,
            None => {
                let metadata = BTreeMap::from([(TYPE_KEY.to_string(), type_name.to_string())]);
                let id = self.channel(topic, type_name, &metadata)?;
                self.strata.insert(topic.to_string(), id);
                id
            }
        };
        self.put(id, log_time, publish_time, payload)
    }

    /// One message of the Foxglove view of robot `robot_id`.
    pub fn write_view(
        &mut self,
        robot_id: &str,
        spec: &ChannelSpec,
        log_time: u64,
        publish_time: u64,
        value: &serde_json::Value,
    ) -> anyhow::Result<()> {
        let topic = format!("/{robot_id}/{}", spec.suffix);
        let id = match self.views.get(&topic) {
            Some(id) => *id,
            None => {
                let id = self.channel(&topic, spec.schema_name, &BTreeMap::new())?;
                self.views.insert(topic, id);
                id
            }
        };
        let bytes = serde_json::to_vec(value).unwrap_or_default();
        self.put(id, log_time, publish_time, &bytes)
    }

    /// An attachment (the manifest, a process's configuration).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        log_time: u64,
    ) -> anyhow::Result<()> {
        self.writer
            .attach(&mcap::Attachment {
                log_time,
                create_time: log_time,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(self.failed("attachment"))
    }

    /// A metadata record.
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> anyhow::Result<()> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: entries,
            })
            .map_err(self.failed("metadata"))
    }

    /// Ends the current chunk and writes it out: a recorder killed after this loses nothing
    /// written before it.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer.flush().map_err(self.failed("flush"))
    }

    /// The file's size on disk: what has been written out (call after [`Self::flush`] for
    /// everything so far).
    pub fn bytes_written(&self) -> u64 {
        std::fs::metadata(&self.path).map_or(0, |m| m.len())
    }

    /// Writes the summary section (indexes, statistics) and closes the file.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.writer.finish().map_err(self.failed("summary"))?;
        let mut out = self.writer.into_inner();
        std::io::Write::flush(&mut out).with_context(|| format!("{}", self.path.display()))
    }
}

/// File `part` of a recording split by size: `run.mcap` itself for part 0, then
/// `run_001.mcap`, `run_002.mcap` ...
pub fn part_path(base: &Path, part: u32) -> PathBuf {
    if part == 0 {
        return base.to_path_buf();
    }
    let stem = base.file_stem().unwrap_or_default().to_string_lossy();
    let name = match base.extension() {
        Some(ext) => format!("{stem}_{part:03}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{part:03}"),
    };
    base.with_file_name(name)
}

/// What `strata record info` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Info {
    /// The file.
    pub file: String,
    /// Its size, bytes.
    pub bytes: u64,
    /// Whether it ends with its summary section (a recorder that stopped normally); a file cut
    /// off by a killed recorder reads up to its last whole chunk.
    pub complete: bool,
    /// Messages, every channel.
    pub messages: u64,
    /// From the first message's arrival to the last's, seconds.
    pub duration_s: f64,
    /// Every channel.
    pub channels: Vec<ChannelInfo>,
    /// Attachment names.
    pub attachments: Vec<String>,
    /// Messages the recorder dropped, per topic (its bounded queue was full, or a receive
    /// failed); absent in a cut-off file.
    pub drops: Option<BTreeMap<String, u64>>,
    /// Samples the recorder took per topic (written or dropped); absent in a cut-off file.
    pub taken: Option<BTreeMap<String, u64>>,
    /// The deployment recorded (name, robot id, prefix, time scale).
    pub deployment: BTreeMap<String, String>,
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages.
    pub messages: u64,
    /// Messages per second of the recording's duration.
    pub rate_hz: f64,
}

/// Reads a whole file, refusing what is not MCAP.
pub fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!(
            "{}: not an MCAP file (it does not start with the MCAP magic bytes)",
            path.display()
        );
    }
    Ok(bytes)
}

/// One message read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Topic.
    pub topic: String,
    /// The Strata type name, for Strata channels.
    pub type_name: Option<String>,
    /// Arrival, Unix ns.
    pub log_time: u64,
    /// Deployment-time stamp, ns.
    pub publish_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// Every message of the file in file order, and whether the file ended cleanly: a cut-off or
/// damaged file gives the messages before the damage and the error that stopped the reading.
pub fn messages(bytes: &[u8]) -> (Vec<Record>, Option<String>) {
    let mut out = Vec::new();
    let damage = guarded(|| read_messages(bytes, &mut out)).unwrap_or_else(Some);
    (out, damage)
}

/// Runs a reading of untrusted bytes: the `mcap` crate can panic on some damaged lengths (an
/// arithmetic overflow), which becomes an error naming the damage.
fn guarded<T>(read: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(read))
        .map_err(|_| "damaged record lengths (the MCAP reader gave up)".to_string())
}

fn read_messages(bytes: &[u8], out: &mut Vec<Record>) -> Option<String> {
    let stream = match mcap::MessageStream::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    ) {
        Ok(s) => s,
        Err(e) => return Some(e.to_string()),
    };
    for m in stream {
        match m {
            Ok(m) => out.push(Record {
                topic: m.channel.topic.clone(),
                type_name: m.channel.metadata.get(TYPE_KEY).cloned(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            }),
            Err(e) => return Some(e.to_string()),
        }
    }
    None
}

/// The data of the attachment named `name`, if the recording has one.
pub fn attachment(bytes: &[u8], name: &str) -> Option<Vec<u8>> {
    extras(bytes)
        .0
        .into_iter()
        .find(|a| a.name == name)
        .map(|a| a.data.into_owned())
}

/// Top-level attachments and metadata records, up to the first damage.
fn extras(bytes: &[u8]) -> (Vec<mcap::Attachment<'static>>, Vec<mcap::records::Metadata>) {
    guarded(|| read_extras(bytes)).unwrap_or_default()
}

fn read_extras(bytes: &[u8]) -> (Vec<mcap::Attachment<'static>>, Vec<mcap::records::Metadata>) {
    let (mut attachments, mut metadata) = (Vec::new(), Vec::new());
    let Ok(reader) = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    ) else {
        return (attachments, metadata);
    };
    for record in reader {
        match record {
            Ok(mcap::records::Record::Attachment { header, data, .. }) => {
                attachments.push(mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                });
            }
            Ok(mcap::records::Record::Metadata(m)) => metadata.push(m),
            Ok(_) => {}
            Err(_) => break,
        }
    }
    (attachments, metadata)
}

/// The contents of a recording.
pub fn info(path: &Path) -> anyhow::Result<Info> {
    let bytes = read(path)?;
    let complete = guarded(|| matches!(mcap::Summary::read(&bytes), Ok(Some(_)))).unwrap_or(false);
    let (records, damage) = messages(&bytes);
    if records.is_empty() {
        if let Some(e) = &damage {
            bail!("{}: no message can be read: {e}", path.display());
        }
    }
    let (attachments, metadata) = extras(&bytes);
    let first = records.iter().map(|r| r.log_time).min().unwrap_or(0);
    let last = records.iter().map(|r| r.log_time).max().unwrap_or(0);
    let duration_s = last.saturating_sub(first) as f64 * 1e-9;
    let mut channels: BTreeMap<String, ChannelInfo> = BTreeMap::new();
    let schemas = schema_names(&bytes);
    for r in &records {
        let c = channels
            .entry(r.topic.clone())
            .or_insert_with(|| ChannelInfo {
                topic: r.topic.clone(),
                schema: schemas.get(&r.topic).cloned().unwrap_or_default(),
                messages: 0,
                rate_hz: 0.0,
            });
        c.messages += 1;
    }
    for c in channels.values_mut() {
        c.rate_hz = if duration_s > 0.0 {
            c.messages as f64 / duration_s
        } else {
            0.0
        };
    }
    let find = |name: &str| {
        metadata
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.metadata.clone())
    };
    let totals = |prefix: &str| {
        find(TOTALS_METADATA).map(|m| {
            m.into_iter()
                .filter_map(|(k, v)| Some((k.strip_prefix(prefix)?.to_string(), v.parse().ok()?)))
                .collect()
        })
    };
    let (drops, taken) = (totals("dropped."), totals("recorded."));
    Ok(Info {
        file: path.display().to_string(),
        bytes: bytes.len() as u64,
        complete: complete && damage.is_none(),
        messages: records.len() as u64,
        duration_s,
        channels: channels.into_values().collect(),
        attachments: attachments.into_iter().map(|a| a.name).collect(),
        drops,
        taken,
        deployment: find(DEPLOYMENT_METADATA).unwrap_or_default(),
    })
}

/// Channel topic → schema name, from the channel records wherever they are.
fn schema_names(bytes: &[u8]) -> HashMap<String, String> {
    guarded(|| read_schema_names(bytes)).unwrap_or_default()
}

fn read_schema_names(bytes: &[u8]) -> HashMap<String, String> {
    let mut out = HashMap::new();
    let Ok(stream) =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return out;
    };
    for m in stream {
        let Ok(m) = m else { break };
        if !out.contains_key(&m.channel.topic) {
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            out.insert(m.channel.topic.clone(), schema);
        }
    }
    out
}

/// Copies what can be read of `input` (every whole chunk, attachment and metadata record) into
/// a complete file at `output`, with a summary; returns how many messages it kept and what
/// stopped the reading, if anything. `input` is only read.
pub fn recover(input: &Path, output: &Path) -> anyhow::Result<(u64, Option<String>)> {
    anyhow::ensure!(
        std::fs::canonicalize(input).ok() != std::fs::canonicalize(output).ok(),
        "--recover writes a new file: give an output other than {}",
        input.display()
    );
    let bytes = read(input)?;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .with_context(|| format!("{}", input.display()))?;
    let file =
        File::create(output).with_context(|| format!("cannot create {}", output.display()))?;
    let mut writer = mcap::WriteOptions::new()
        .profile(PROFILE)
        .create(BufWriter::new(file))
        .with_context(|| format!("cannot start {}", output.display()))?;
    let mut n = 0u64;
    let mut damage = None;
    let copied = guarded(|| -> anyhow::Result<()> {
        for m in stream {
            match m {
                Ok(m) => {
                    writer
                        .write(&m)
                        .with_context(|| format!("{}", output.display()))?;
                    n += 1;
                }
                Err(e) => {
                    damage = Some(e.to_string());
                    break;
                }
            }
        }
        Ok(())
    });
    match copied {
        Ok(written) => written?,
        Err(e) => damage = Some(e),
    }
    let (attachments, metadata) = extras(&bytes);
    for a in &attachments {
        writer
            .attach(a)
            .with_context(|| format!("{}", output.display()))?;
    }
    for m in &metadata {
        writer
            .write_metadata(m)
            .with_context(|| format!("{}", output.display()))?;
    }
    writer
        .finish()
        .with_context(|| format!("{}", output.display()))?;
    Ok((n, damage))
}

#[cfg(test)]
mod tests {
    use super::*;

    use strata_runtime::temp::TempDir;

    /// `run.mcap` in a test's own folder (removed when `dir` is dropped, passed or not).
    fn run(dir: &TempDir) -> PathBuf {
        dir.path().join("run.mcap")
    }

    fn write_sample(path: &Path, compression: Compression, n: u64) {
        let mut w = RecordWriter::create(path, compression, 4096).unwrap();
        w.attach(
            "manifest.toml",
            "application/toml",
            b"[deployment]\nname = \"t\"\n",
            1,
        )
        .unwrap();
        let spec = scene::CHANNELS.iter().find(|c| c.suffix == "pose").unwrap();
        for k in 0..n {
            let payload = format!("{{\"k\":{k}}}");
            w.write_strata(
                "pose",
                "strata/PoseEstimate/v2",
                1_000 + k,
                k * 10,
                payload.as_bytes(),
            )
            .unwrap();
            w.write_view(
                "r1",
                spec,
                1_000 + k,
                k * 10,
                &serde_json::json!({ "k": k }),
            )
            .unwrap();
            if k % 50 == 49 {
                w.flush().unwrap();
            }
        }
        w.metadata(
            TOTALS_METADATA,
            BTreeMap::from([("dropped.pose".into(), "3".into())]),
        )
        .unwrap();
        w.finish().unwrap();
    }

    #[test]
    fn a_recording_reads_back_whole_with_the_mcap_crate_and_its_summary() {
        for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
            let dir = TempDir::new(&format!("mcap-{compression:?}")).unwrap();
            let path = run(&dir);
            write_sample(&path, compression, 200);
            let bytes = std::fs::read(&path).unwrap();
            // The independent reader's summary and indexes.
            let summary = mcap::Summary::read(&bytes)
                .unwrap()
                .expect("a summary section");
            let stats = summary.stats.clone().expect("statistics");
            assert_eq!(stats.message_count, 400);
            assert_eq!(stats.channel_count, 2);
            assert_eq!(stats.attachment_count, 1);
            assert!(!summary.chunk_indexes.is_empty());
            for index in &summary.chunk_indexes {
                let messages = summary.read_message_indexes(&bytes, index).unwrap();
                assert!(!messages.is_empty());
            }
            let (records, damage) = messages(&bytes);
            assert_eq!(damage, None);
            let pose: Vec<&Record> = records.iter().filter(|r| r.topic == "pose").collect();
            assert_eq!(pose.len(), 200);
            assert_eq!(pose[7].data, b"{\"k\":7}");
            assert_eq!(pose[7].publish_time, 70);
            assert_eq!(pose[7].type_name.as_deref(), Some("strata/PoseEstimate/v2"));
            let info = info(&path).unwrap();
            assert!(info.complete);
            assert_eq!(info.messages, 400);
            assert_eq!(info.attachments, vec!["manifest.toml".to_string()]);
            assert_eq!(info.drops.unwrap()["pose"], 3);
            let view = info
                .channels
                .iter()
                .find(|c| c.topic == "/r1/pose")
                .unwrap();
            assert_eq!(view.schema, "foxglove.PoseInFrame");
        }
    }

    #[test]
    fn a_cut_off_recording_reads_to_its_last_chunk_and_recovers_into_a_whole_file() {
        let dir = TempDir::new("mcap-cut").unwrap();
        let path = run(&dir);
        write_sample(&path, Compression::Zstd, 200);
        let bytes = std::fs::read(&path).unwrap();
        // Killed mid-run: no summary, and the last chunk half written.
        let cut = path.with_file_name("cut.mcap");
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let last = summary.chunk_indexes.last().unwrap();
        let end = (last.chunk_start_offset + last.chunk_length / 2) as usize;
        std::fs::write(&cut, &bytes[..end]).unwrap();
        let before = std::fs::read(&cut).unwrap();

        let info = info(&cut).unwrap();
        assert!(!info.complete);
        assert!(
            info.messages >= 300 && info.messages < 400,
            "{}",
            info.messages
        );
        assert_eq!(info.drops, None);

        let fixed = path.with_file_name("fixed.mcap");
        let (n, damage) = recover(&cut, &fixed).unwrap();
        assert_eq!(n, info.messages);
        assert!(damage.is_some());
        let fixed_bytes = std::fs::read(&fixed).unwrap();
        let summary = mcap::Summary::read(&fixed_bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, n);
        assert!(info_ok(&fixed));
        // The damaged input is untouched.
        assert_eq!(std::fs::read(&cut).unwrap(), before);
    }

    fn info_ok(path: &Path) -> bool {
        info(path).is_ok_and(|i| i.complete)
    }

    #[test]
    fn what_is_not_mcap_is_refused_by_name() {
        let dir = TempDir::new("mcap-bad").unwrap();
        let path = run(&dir);
        std::fs::write(&path, b"not an mcap file at all").unwrap();
        let e = info(&path).unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.extend_from_slice(&[0xff; 64]);
        std::fs::write(&path, &bytes).unwrap();
        let e = info(&path).unwrap_err().to_string();
        assert!(e.contains("no message can be read"), "{e}");
    }
}
