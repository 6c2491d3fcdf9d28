//! `strata replay`: a recording's topics published into a fresh deployment, timed by deployment
//! time, in place of the processes it replaces; and the `replayer` service that does it.
//!
//! `strata replay run.mcap --manifest M --replace sim` starts M's deployment without `sim`, and
//! with a `replayer` process publishing what `sim` published in the recording (scans, poses,
//! wheel states, bumpers, ground truth): the planner and behaviors then run live on yesterday's
//! data. Each message goes out when the deployment clock reaches its recorded stamp, measured
//! from the replayer's start (and `--start`), its stamp rewritten to that time: the live
//! processes see fresh data. `--speed X` runs the deployment at time scale X.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use serde::Deserialize;
use strata_bridge::wire;
use strata_interfaces::catalogue::{self, Message, SliceTopic, Topic, TopicVisitor};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::node::{Node, Publisher, SlicePublisher};

use super::file;

/// The `replayer` service's configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// The recording (absolute, or relative to the manifest's folder).
    pub file: PathBuf,
    /// The topics to publish (each must be recorded).
    pub topics: Vec<String>,
    /// Skip the recording's first seconds.
    #[serde(default)]
    pub start_s: f64,
    /// Start again at the end, for ever.
    #[serde(default, rename = "loop")]
    pub repeat: bool,
}

/// Checks the `replayer` service's configuration (not the file: that is read at start).
pub fn check_config(spec: &ProcessSpec) -> Result<ReplayConfig, FileError> {
    spec.parse_checked(|c: &ReplayConfig| {
        if !(c.start_s.is_finite() && c.start_s >= 0.0) {
            return Err("start_s must be a non-negative number of seconds".into());
        }
        if c.topics.is_empty() {
            return Err("topics: name at least one topic to publish".into());
        }
        Ok(())
    })
}

/// One message to publish, decoded and checked before the replay begins.
struct Due {
    /// Deployment-time offset from the replay's start, ns.
    at_ns: u64,
    topic: usize,
    payload: Vec<u8>,
}

/// A publisher of one topic from wire JSON.
trait Outlet {
    /// Checks that `payload` decodes as the topic's type.
    fn check(&self, payload: &[u8]) -> Result<(), String>;
    /// Publishes `payload` stamped `stamp_ns`.
    fn publish(&self, payload: &[u8], stamp_ns: u64) -> Result<(), String>;
}

struct TypedOutlet<T: Message>(Publisher<T>);

impl<T: Message> Outlet for TypedOutlet<T> {
    fn check(&self, payload: &[u8]) -> Result<(), String> {
        serde_json::from_slice::<T>(payload)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    fn publish(&self, payload: &[u8], stamp_ns: u64) -> Result<(), String> {
        let mut msg: T = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
        msg.header_mut().stamp_ns = stamp_ns.max(1);
        self.0.publish(msg).map(|_| ()).map_err(|e| e.to_string())
    }
}

struct MapOutlet(SlicePublisher<strata_interfaces::msg::GridInfo>);

impl Outlet for MapOutlet {
    fn check(&self, payload: &[u8]) -> Result<(), String> {
        let value = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
        wire::decode_map(value)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    fn publish(&self, payload: &[u8], stamp_ns: u64) -> Result<(), String> {
        let value = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
        let (mut info, cells) = wire::decode_map(value).map_err(|e| e.to_string())?;
        info.header.stamp_ns = stamp_ns.max(1);
        self.0
            .publish(info, &cells)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

struct Opener<'a> {
    node: &'a Node,
    outlet: Option<anyhow::Result<Box<dyn Outlet>>>,
}

impl TopicVisitor for Opener<'_> {
    fn visit<T: Message>(&mut self, topic: Topic<T>) {
        self.outlet = Some(
            self.node
                .publisher(topic)
                .map(|p| Box::new(TypedOutlet(p)) as Box<dyn Outlet>)
                .map_err(anyhow::Error::from),
        );
    }
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
        self.outlet = Some(if topic.name == catalogue::MAP.name {
            self.node
                .slice_publisher(catalogue::MAP)
                .map(|p| Box::new(MapOutlet(p)) as Box<dyn Outlet>)
                .map_err(anyhow::Error::from)
        } else {
            Err(anyhow::anyhow!(
                "slice topic `{}` cannot be replayed",
                topic.name
            ))
        });
    }
}

/// Checks that a payload of the `usize`-th topic decodes as its type.
type PayloadCheck<'a> = dyn Fn(usize, &[u8]) -> Result<(), String> + 'a;

/// The recorded messages of `topics`, in stamp order, as offsets from the first one at or after
/// `start_s`; and the recording's span from there, ns. Errors name the file and what is wrong:
/// a topic the catalogue lacks, one the file does not hold, a type this version does not know,
/// a payload that does not decode.
fn load(
    path: &Path,
    topics: &[String],
    start_s: f64,
    check: &PayloadCheck<'_>,
) -> anyhow::Result<(Vec<Due>, u64)> {
    let bytes = file::read(path)?;
    let (records, damage) = file::messages(&bytes);
    if let Some(d) = &damage {
        tracing::warn!(file = %path.display(), error = %d, "replaying up to the damage");
    }
    let known = wire::known_types();
    let expected: BTreeMap<&str, &str> = catalogue::topics()
        .iter()
        .map(|t| (t.name, t.type_name))
        .chain([("map", wire::MAP_TYPE)])
        .collect();
    for t in topics {
        let Some(type_name) = expected.get(t.as_str()) else {
            bail!(
                "topic `{t}` is not in the catalogue; it has: {}",
                catalogue::TOPIC_NAMES.join(", ")
            );
        };
        let recorded: Vec<&str> = records
            .iter()
            .filter(|r| &r.topic == t)
            .filter_map(|r| r.type_name.as_deref())
            .collect();
        if recorded.is_empty() {
            // What the replaced processes publish but the recording lacks (a hopper's topics
            // in a wheeled robot's recording) stays silent.
            tracing::info!(topic = %t, "not in the recording: not replayed");
            continue;
        }
        if let Some(other) = recorded.iter().find(|n| **n != *type_name) {
            if known.contains(other) {
                bail!(
                    "{}: topic `{t}` was recorded as `{other}`, but this version's is `{type_name}`",
                    path.display()
                );
            }
            bail!(
                "{}: topic `{t}` has the unknown type `{other}` (this version knows {})",
                path.display(),
                known.join(", ")
            );
        }
    }
    let start_ns = (start_s * 1e9) as u64;
    let mut chosen: Vec<(u64, usize, Vec<u8>)> = records
        .into_iter()
        .filter(|r| r.type_name.is_some())
        .filter_map(|r| {
            let k = topics.iter().position(|t| *t == r.topic)?;
            Some((r.publish_time, k, r.data))
        })
        .collect();
    chosen.sort_by_key(|(t, _, _)| *t);
    let first = chosen.first().map_or(0, |(t, _, _)| *t) + start_ns;
    let mut due = Vec::with_capacity(chosen.len());
    for (t, k, payload) in chosen {
        if t < first {
            continue;
        }
        check(k, &payload).map_err(|e| {
            anyhow::anyhow!(
                "{}: a `{}` message stamped {t} ns does not decode: {e}",
                path.display(),
                topics[k]
            )
        })?;
        due.push(Due {
            at_ns: t - first,
            topic: k,
            payload,
        });
    }
    if due.is_empty() {
        bail!(
            "{}: nothing to replay after --start {start_s} s",
            path.display()
        );
    }
    let span = due.last().map_or(0, |d| d.at_ns) + 1;
    Ok((due, span))
}

/// The `replayer` service.
pub fn run(ctx: strata_runtime::ProcessContext) -> anyhow::Result<()> {
    let config = check_config(&ctx.process)?;
    let path = ctx.process.resolve(&config.file);
    let node = ctx.node()?;
    let mut outlets = Vec::new();
    for t in &config.topics {
        let mut opener = Opener {
            node: &node,
            outlet: None,
        };
        catalogue::visit_topic(t, &mut opener);
        outlets.push(
            opener
                .outlet
                .unwrap_or_else(|| Err(anyhow::anyhow!("unknown topic `{t}`")))
                .with_context(|| format!("publishing `{t}`"))?,
        );
    }
    let (due, span) = load(&path, &config.topics, config.start_s, &|k, p| {
        outlets[k].check(p)
    })?;
    tracing::info!(file = %path.display(), messages = due.len(), "replaying");
    let mut exec = strata_runtime::Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_millis(1));
    let base = node.clock().now_ns();
    let (mut next, mut lap) = (0usize, 0u64);
    let mut n_failed = 0u64;
    exec.run(|wake| {
        let strata_runtime::Wake::Tick { now_ns } = wake else {
            return strata_runtime::Flow::Continue;
        };
        loop {
            if next == due.len() {
                if !config.repeat {
                    return strata_runtime::Flow::Continue;
                }
                next = 0;
                lap += 1;
            }
            let d = &due[next];
            let at = base + lap * span + d.at_ns;
            if at > now_ns {
                break;
            }
            if let Err(e) = outlets[d.topic].publish(&d.payload, at) {
                n_failed += 1;
                tracing::debug!(topic = %config.topics[d.topic], error = %e, "not published");
            }
            next += 1;
        }
        strata_runtime::Flow::Continue
    })?;
    if n_failed > 0 {
        tracing::warn!(n_failed, "replayed messages not delivered");
    }
    Ok(())
}

/// The manifest text of the replay's deployment: `manifest_text` without the replaced
/// processes, with a `replay` process publishing what they published, which their dependants
/// now depend on. Pure.
pub fn replay_manifest(
    manifest_text: &str,
    file: &Path,
    replace: &[String],
    published_by: &dyn Fn(&str) -> Option<&'static [&'static str]>,
    repeat: bool,
    start_s: f64,
) -> anyhow::Result<String> {
    let mut doc: toml::Table = toml::from_str(manifest_text).context("the manifest")?;
    let Some(toml::Value::Array(processes)) = doc.get_mut("process") else {
        bail!("the manifest has no [[process]]");
    };
    let name_of = |p: &toml::Value| {
        p.get("name")
            .and_then(toml::Value::as_str)
            .map(String::from)
    };
    let service_of = |p: &toml::Value| {
        p.get("service")
            .and_then(toml::Value::as_str)
            .map(String::from)
    };
    let keep_live = ["bridge", "recorder"];
    let replaced: Vec<String> = if replace.is_empty() {
        processes
            .iter()
            .filter(|p| service_of(p).is_none_or(|s| !keep_live.contains(&s.as_str())))
            .filter_map(name_of)
            .collect()
    } else {
        replace.to_vec()
    };
    let mut topics: Vec<String> = Vec::new();
    for r in &replaced {
        let Some(p) = processes.iter().find(|p| name_of(p).as_deref() == Some(r)) else {
            bail!("--replace {r}: the manifest has no process `{r}`");
        };
        let service = service_of(p).unwrap_or_default();
        let Some(published) = published_by(&service) else {
            bail!("--replace {r}: unknown service `{service}`");
        };
        topics.extend(published.iter().map(|t| (*t).to_string()));
    }
    topics.sort();
    topics.dedup();
    anyhow::ensure!(
        !topics.is_empty(),
        "the replaced processes ({}) publish nothing to replay",
        replaced.join(", ")
    );
    processes.retain(|p| name_of(p).is_none_or(|n| !replaced.contains(&n)));
    for p in processes.iter_mut() {
        if let Some(toml::Value::Array(deps)) = p.get_mut("depends_on") {
            let before = deps.len();
            deps.retain(|d| d.as_str().is_none_or(|d| !replaced.iter().any(|r| r == d)));
            if deps.len() != before {
                deps.push(toml::Value::String("replay".into()));
            }
        }
    }
    // A recorder kept live records the replay beside the original, never over the file read.
    for p in processes.iter_mut() {
        if service_of(p).as_deref() != Some("recorder") {
            continue;
        }
        if let Some(toml::Value::Table(t)) = p.get_mut("config") {
            let output = t
                .get("output")
                .and_then(toml::Value::as_str)
                .unwrap_or("strata.mcap")
                .to_string();
            let replayed = Path::new(&output).with_extension("replay.mcap");
            t.insert("output".into(), replayed.display().to_string().into());
        } else {
            let mut t = toml::Table::new();
            t.insert("output".into(), "strata.replay.mcap".into());
            if let Some(table) = p.as_table_mut() {
                table.insert("config".into(), toml::Value::Table(t));
            }
        }
    }
    // Restart groups name the replayer where they named what it replaces.
    if let Some(toml::Value::Array(groups)) =
        doc.get_mut("supervisor").and_then(|s| s.get_mut("group"))
    {
        for g in groups.iter_mut() {
            if let Some(toml::Value::Array(members)) = g.get_mut("processes") {
                let before = members.len();
                members.retain(|m| m.as_str().is_none_or(|m| !replaced.iter().any(|r| r == m)));
                if members.len() != before {
                    members.push(toml::Value::String("replay".into()));
                }
            }
        }
    }
    let Some(toml::Value::Array(processes)) = doc.get_mut("process") else {
        bail!("the manifest has no [[process]]");
    };
    let mut config = toml::Table::new();
    config.insert("file".into(), file.display().to_string().into());
    config.insert(
        "topics".into(),
        toml::Value::Array(topics.into_iter().map(toml::Value::String).collect()),
    );
    config.insert("start_s".into(), start_s.into());
    config.insert("loop".into(), repeat.into());
    let mut entry = toml::Table::new();
    entry.insert("name".into(), "replay".into());
    entry.insert("service".into(), "replayer".into());
    entry.insert("config".into(), toml::Value::Table(config));
    processes.insert(0, toml::Value::Table(entry));
    Ok(toml::to_string(&doc)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MANIFEST: &str = r#"
[deployment]
name = "t"

[[process]]
name = "sim"
service = "sim"

[[process]]
name = "motion"
service = "motion"
depends_on = ["sim"]

[[process]]
name = "bridge"
service = "bridge"
"#;

    fn published(service: &str) -> Option<&'static [&'static str]> {
        match service {
            "sim" => Some(&["scan", "pose"]),
            "motion" => Some(&["odom"]),
            "bridge" => Some(&["goal"]),
            _ => None,
        }
    }

    #[test]
    fn replacing_a_process_puts_the_replayer_in_its_place() {
        let text = replay_manifest(
            MANIFEST,
            Path::new("/r/run.mcap"),
            &["sim".into()],
            &published,
            false,
            2.5,
        )
        .unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let processes = doc["process"].as_array().unwrap();
        let names: Vec<&str> = processes
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["replay", "motion", "bridge"]);
        let replay = &processes[0]["config"];
        assert_eq!(replay["topics"].as_array().unwrap().len(), 2);
        assert_eq!(replay["start_s"].as_float(), Some(2.5));
        assert_eq!(replay["file"].as_str(), Some("/r/run.mcap"));
        let deps = processes[1]["depends_on"].as_array().unwrap();
        assert_eq!(deps, &vec![toml::Value::String("replay".into())]);
    }

    #[test]
    fn without_replace_everything_but_bridges_is_replayed_and_unknown_names_are_refused() {
        let text = replay_manifest(MANIFEST, Path::new("f"), &[], &published, true, 0.0).unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let names: Vec<&str> = doc["process"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["replay", "bridge"]);
        let e = replay_manifest(
            MANIFEST,
            Path::new("f"),
            &["planner".into()],
            &published,
            false,
            0.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no process `planner`"), "{e}");
    }
}
