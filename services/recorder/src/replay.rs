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
use strata_interfaces::catalogue::{self, Message, SliceTopic, Topic, TopicVisitor};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::node::{Node, Publisher, SlicePublisher};
use strata_wire as wire;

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
    /// Lock-step: behaviors run one cycle per step, at the recorded times of their commands,
    /// each answered before the next step's inputs go out (behaviors must run `lockstep`).
    #[serde(default)]
    pub step: bool,
    /// Lock-step: where to write each step's command, one JSON object per line.
    #[serde(default)]
    pub commands_out: Option<PathBuf>,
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
        if c.step && c.repeat {
            return Err("step and loop cannot go together: replay time would go back".into());
        }
        if c.commands_out.is_some() && !c.step {
            return Err("commands_out is written in lock-step only (step = true)".into());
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

/// Reads a slice topic's wire JSON into its header and bytes (`wire::decode_map`, ...).
type Decode<H> = fn(serde_json::Value) -> Result<(H, Vec<u8>), wire::WireError>;

/// A slice topic's publisher from its wire JSON (`map`, `image`).
struct SliceOutlet<H: Message> {
    publisher: SlicePublisher<H>,
    decode: Decode<H>,
}

impl<H: Message> SliceOutlet<H> {
    fn decoded(&self, payload: &[u8]) -> Result<(H, Vec<u8>), String> {
        let value = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
        (self.decode)(value).map_err(|e| e.to_string())
    }
}

impl<H: Message> Outlet for SliceOutlet<H> {
    fn check(&self, payload: &[u8]) -> Result<(), String> {
        self.decoded(payload).map(|_| ())
    }
    fn publish(&self, payload: &[u8], stamp_ns: u64) -> Result<(), String> {
        let (mut header, bytes) = self.decoded(payload)?;
        header.header_mut().stamp_ns = stamp_ns.max(1);
        self.publisher
            .publish(header, &bytes)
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
        fn open<H: Message>(
            node: &Node,
            topic: SliceTopic<H, u8>,
            decode: Decode<H>,
        ) -> anyhow::Result<Box<dyn Outlet>> {
            let publisher = node.slice_publisher(topic)?;
            Ok(Box::new(SliceOutlet { publisher, decode }))
        }
        self.outlet = Some(if topic.name == catalogue::MAP.name {
            open(self.node, catalogue::MAP, wire::decode_map)
        } else if topic.name == catalogue::IMAGE.name {
            open(self.node, catalogue::IMAGE, wire::decode_image)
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

/// The recording's messages, up to any damage (said in the log).
fn read_records(path: &Path) -> anyhow::Result<Vec<file::Record>> {
    let bytes = file::read(path)?;
    let (records, damage) = file::messages(&bytes);
    if let Some(d) = &damage {
        tracing::warn!(file = %path.display(), error = %d, "replaying up to the damage");
    }
    Ok(records)
}

/// The recorded messages of `topics`, in stamp order, as offsets from the first one at or after
/// `start_s`; the recording's span from there, and the stamp the offsets count from, ns. Errors
/// name the file and what is wrong: a topic the catalogue lacks, one the file does not hold, a
/// type this version does not know, a payload that does not decode.
fn load(
    path: &Path,
    records: Vec<file::Record>,
    topics: &[String],
    start_s: f64,
    check: &PayloadCheck<'_>,
) -> anyhow::Result<(Vec<Due>, u64, u64)> {
    let known = wire::known_types();
    let expected: BTreeMap<&str, &str> = catalogue::topics()
        .iter()
        .map(|t| (t.name, t.type_name))
        .chain([("map", wire::MAP_TYPE), ("image", wire::IMAGE_TYPE)])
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
    Ok((due, span, first))
}

/// One lock-step: the recorded time behaviors ran, and the command they gave then.
#[derive(Debug, Clone, PartialEq)]
struct Step {
    at_ns: u64,
    recorded: Command,
}

/// A behaviors command, as recorded or as replayed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
enum Command {
    CmdVel(strata_interfaces::msg::VelocityCommand),
    CarCmd(strata_interfaces::msg::CarCommand),
}

impl Command {
    /// The same motion asked for (stamps and sequence numbers aside), bit for bit.
    fn same_motion(&self, other: &Command) -> bool {
        let bits = |c: &Command| match c {
            Command::CmdVel(m) => (0, m.twist.v_mps.to_bits(), m.twist.omega_radps.to_bits()),
            Command::CarCmd(m) => (1, m.speed_mps.to_bits(), m.steering_rate_radps.to_bits()),
        };
        bits(self) == bits(other)
    }
}

/// The lock-steps of a recording: every `cmd_vel` and `car_cmd` behaviors published at or after
/// `first_ns`, in stamp order (one per cycle they ran). Pure.
fn steps_of(path: &Path, records: &[file::Record], first_ns: u64) -> anyhow::Result<Vec<Step>> {
    let mut steps = Vec::new();
    for r in records.iter().filter(|r| r.type_name.is_some()) {
        let recorded = match r.topic.as_str() {
            "cmd_vel" => serde_json::from_slice(&r.data).map(Command::CmdVel),
            "car_cmd" => serde_json::from_slice(&r.data).map(Command::CarCmd),
            _ => continue,
        }
        .map_err(|e| {
            anyhow::anyhow!(
                "{}: a `{}` message stamped {} ns does not decode: {e}",
                path.display(),
                r.topic,
                r.publish_time
            )
        })?;
        if r.publish_time >= first_ns {
            steps.push(Step {
                at_ns: r.publish_time,
                recorded,
            });
        }
    }
    steps.sort_by_key(|s| s.at_ns);
    anyhow::ensure!(
        !steps.is_empty(),
        "{}: lock-step needs the recording's `cmd_vel` or `car_cmd` (when behaviors ran), and it has none",
        path.display()
    );
    Ok(steps)
}

/// What one lock-step gave, a line of `commands_out`.
#[derive(Debug, serde::Serialize)]
struct StepLine {
    step: u64,
    now_ns: u64,
    /// What behaviors published in the step (None: nothing).
    command: Option<Command>,
    recorded: Command,
    /// `command` asks for the recorded motion, bit for bit.
    same_as_recorded: bool,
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
    let records = read_records(&path)?;
    let check = |k: usize, p: &[u8]| outlets[k].check(p);
    if config.step {
        let every_step = steps_of(&path, &records, 0)?;
        let (due, _, first) = load(&path, records, &config.topics, config.start_s, &check)?;
        // The steps count from the first replayed message, as the replay does.
        let steps: Vec<Step> = every_step
            .into_iter()
            .filter(|s| s.at_ns >= first)
            .collect();
        anyhow::ensure!(
            !steps.is_empty(),
            "{}: behaviors gave no command after --start {} s",
            path.display(),
            config.start_s
        );
        return lockstep(&ctx, &node, &config, &outlets, &due, first, &steps);
    }
    let (due, span, _) = load(&path, records, &config.topics, config.start_s, &check)?;
    tracing::info!(file = %path.display(), messages = due.len(), "replaying");
    let mut exec = strata_runtime::Executor::new(&node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_millis(1));
    let base = node.clock().now_ns();
    let (mut next, mut lap) = (0usize, 0u64);
    let mut n_failed = 0u64;
    // A live executive's mission ends the deployment; without one, the recording's end does.
    let job_done = node.publisher(catalogue::JOB_DONE)?;
    let mission_live = ctx
        .manifest
        .processes
        .iter()
        .any(|p| p.service == "executive");
    let mut declared = false;
    exec.run(|wake| {
        let strata_runtime::Wake::Tick { now_ns } = wake else {
            return strata_runtime::Flow::Continue;
        };
        loop {
            if next == due.len() {
                if !config.repeat {
                    if !mission_live && !declared {
                        declared = true;
                        tracing::info!(messages = due.len(), "the recording has been replayed");
                        let _ = job_done.publish(done_message(&ctx.process.name, true));
                    }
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

/// The lock-step replay: for each step, the recorded messages up to its time go out with their
/// recorded stamps, then behaviors are asked to run a cycle at that time, and the next step
/// waits for their answer. Nothing depends on how fast either side runs, so two replays of one
/// file give the same commands. At the end the job is declared done.
fn lockstep(
    ctx: &strata_runtime::ProcessContext,
    node: &Node,
    config: &ReplayConfig,
    outlets: &[Box<dyn Outlet>],
    due: &[Due],
    first_ns: u64,
    steps: &[Step],
) -> anyhow::Result<()> {
    use strata_interfaces::msg::ReplayStep;
    use strata_runtime::clock::{ReplayClock, Stopwatch};

    let client = node.client(catalogue::REPLAY_STEP)?;
    let cmd_vel = node.subscriber(catalogue::CMD_VEL)?;
    let car_cmd = node.subscriber(catalogue::CAR_CMD)?;
    let job_done = node.publisher(catalogue::JOB_DONE)?;
    let mut exec = strata_runtime::Executor::new(node, ctx.heartbeat_period())?;
    exec.tick_every(Duration::from_millis(1));
    exec.add_input(&client, None);
    tracing::info!(
        steps = steps.len(),
        messages = due.len(),
        "replaying in lock-step"
    );
    let mut clock = ReplayClock::new();
    let (mut k, mut next) = (0usize, 0usize);
    let mut pending: Option<(
        strata_runtime::node::PendingRequest<ReplayStep, strata_interfaces::msg::StepDone>,
        Stopwatch,
    )> = None;
    let mut lines: Vec<StepLine> = Vec::with_capacity(steps.len());
    let (mut n_failed, mut n_refused, mut n_resent) = (0u64, 0u64, 0u64);
    let mut done = false;
    let mut result: anyhow::Result<()> = Ok(());
    exec.run(|_| {
        // At most one answer taken and one step sent per wake: the loop keeps beating.
        'wake: {
            if done {
                break 'wake;
            }
            if let Some((p, sent)) = &pending {
                match p.try_response() {
                    Ok(Some(answer)) if answer.step == k as u64 => {
                        if answer.accepted.get() != Ok(true) {
                            n_refused += 1;
                        }
                        let stamp = steps[k].at_ns;
                        let command = command_at(&cmd_vel, &car_cmd, stamp);
                        let recorded = steps[k].recorded;
                        lines.push(StepLine {
                            step: k as u64,
                            now_ns: stamp,
                            same_as_recorded: command.is_some_and(|c| c.same_motion(&recorded)),
                            command,
                            recorded,
                        });
                        pending = None;
                        k += 1;
                    }
                    // An answer to an earlier sending of a step: the latest is awaited.
                    Ok(Some(_)) => {}
                    Ok(None) | Err(_) => {
                        // No server yet (behaviors starting, or restarted): ask again.
                        let lost = !p.is_connected() && sent.elapsed() > Duration::from_millis(100);
                        if !(lost || sent.elapsed() > Duration::from_secs(10)) {
                            break 'wake;
                        }
                        n_resent += 1;
                        pending = None;
                    }
                }
                if pending.is_some() {
                    break 'wake;
                }
            }
            if k == steps.len() {
                done = true;
                result = finish_lockstep(ctx, config, &lines, (n_refused, n_resent), &job_done);
                break 'wake;
            }
            // The step's inputs, with their recorded stamps, then the step itself.
            let at = steps[k].at_ns;
            while next < due.len() && first_ns + due[next].at_ns <= at {
                let d = &due[next];
                if let Err(e) = outlets[d.topic].publish(&d.payload, first_ns + d.at_ns) {
                    n_failed += 1;
                    tracing::debug!(topic = %config.topics[d.topic], error = %e, "not published");
                }
                next += 1;
            }
            let now_ns = match clock.advance_to(at) {
                Ok(t) => t,
                Err(e) => {
                    result = Err(e.into());
                    done = true;
                    break 'wake;
                }
            };
            match client.request(ReplayStep {
                now_ns,
                step: k as u64,
                ..Default::default()
            }) {
                Ok(p) => pending = Some((p, Stopwatch::start())),
                Err(e) => {
                    tracing::debug!(error = %e, "step not sent; trying again");
                    break 'wake;
                }
            }
        }
        if done && result.is_err() {
            return strata_runtime::Flow::Stop;
        }
        strata_runtime::Flow::Continue
    })?;
    if n_failed > 0 {
        tracing::debug!(n_failed, "replayed messages nobody heard");
    }
    result
}

/// The command behaviors answered a step with: the one stamped with the step's time.
fn command_at(
    cmd_vel: &strata_runtime::Subscriber<strata_interfaces::msg::VelocityCommand>,
    car_cmd: &strata_runtime::Subscriber<strata_interfaces::msg::CarCommand>,
    stamp: u64,
) -> Option<Command> {
    match (cmd_vel.take_latest(), car_cmd.take_latest()) {
        (_, Ok(Some(c))) if c.header.stamp_ns == stamp => Some(Command::CarCmd(c)),
        (Ok(Some(c)), _) if c.header.stamp_ns == stamp => Some(Command::CmdVel(c)),
        _ => None,
    }
}

/// The end of a lock-step replay: what it found said, the step lines written where asked,
/// and `job_done` (a success when no step was refused and each got its command).
fn finish_lockstep(
    ctx: &strata_runtime::ProcessContext,
    config: &ReplayConfig,
    lines: &[StepLine],
    (n_refused, n_resent): (u64, u64),
    job_done: &strata_runtime::Publisher<strata_interfaces::msg::JobDone>,
) -> anyhow::Result<()> {
    let same = lines.iter().filter(|l| l.same_as_recorded).count();
    let missing = lines.iter().filter(|l| l.command.is_none()).count();
    tracing::info!(
        steps = lines.len(),
        same_as_recorded = same,
        without_command = missing,
        refused = n_refused,
        resent = n_resent,
        "lock-step replay done"
    );
    let mut result = Ok(());
    if let Some(out) = &config.commands_out {
        let out = ctx.process.resolve(out);
        result = write_lines(&out, lines);
    }
    let success = result.is_ok() && n_refused == 0 && missing == 0;
    let _ = job_done.publish(done_message(&ctx.process.name, success));
    result
}

/// The replayer's `job_done`.
fn done_message(process: &str, success: bool) -> strata_interfaces::msg::JobDone {
    strata_interfaces::msg::JobDone {
        process: strata_interfaces::Name::new(process).unwrap_or_default(),
        success: strata_interfaces::Flag::new(success),
        ..Default::default()
    }
}

/// Writes one JSON object per line, through a temporary file renamed into place.
fn write_lines(path: &Path, lines: &[StepLine]) -> anyhow::Result<()> {
    let mut text = String::new();
    for l in lines {
        text.push_str(&serde_json::to_string(l)?);
        text.push('\n');
    }
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    tracing::info!(file = %path.display(), "lock-step commands written");
    Ok(())
}

/// How a recording is replayed into a deployment.
#[derive(Debug, Clone, Copy)]
pub struct ReplayOptions<'a> {
    /// The recording.
    pub file: &'a Path,
    /// The processes it stands in for (none: every one but bridges and recorders).
    pub replace: &'a [String],
    /// Start again at the end.
    pub repeat: bool,
    /// Skip the recording's first seconds.
    pub start_s: f64,
    /// Lock-step: behaviors run a cycle per recorded command, on replay time.
    pub step: bool,
    /// Lock-step: where the replayer writes each step's command.
    pub commands_out: Option<&'a Path>,
}

/// The topics behaviors take in; lock-step replays are deterministic when all come from the
/// recording.
pub const BEHAVIOR_INPUTS: [&str; 5] = ["pose", "odom", "scan", "path", "behavior_cmd"];

/// The manifest text of the replay's deployment: `manifest_text` without the replaced
/// processes, with a `replay` process publishing what they published, which their dependants
/// now depend on. Pure.
pub fn replay_manifest(
    manifest_text: &str,
    options: &ReplayOptions<'_>,
    published_by: &dyn Fn(&str) -> Option<&'static [&'static str]>,
) -> anyhow::Result<String> {
    let ReplayOptions {
        replace,
        repeat,
        step,
        commands_out,
        ..
    } = *options;
    anyhow::ensure!(
        !(step && repeat),
        "--step and --loop cannot go together: replay time would go back"
    );
    anyhow::ensure!(
        commands_out.is_none() || step,
        "--commands is written in lock-step only (--step)"
    );
    let mut doc: toml::Table = toml::from_str(manifest_text).context("the manifest")?;
    let Some(toml::Value::Array(processes)) = doc.get_mut("process") else {
        bail!("the manifest has no [[process]]");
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
    let mut topics = replayed_topics(processes, &replaced, published_by)?;
    if step {
        set_lockstep(processes, &replaced, &mut topics)?;
    }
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
    record_beside(&mut doc);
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
    processes.insert(0, replayer_entry(options, topics));
    Ok(toml::to_string(&doc)?)
}

/// A `[[process]]` entry's name.
fn name_of(p: &toml::Value) -> Option<String> {
    p.get("name")
        .and_then(toml::Value::as_str)
        .map(String::from)
}

/// A `[[process]]` entry's service.
fn service_of(p: &toml::Value) -> Option<String> {
    p.get("service")
        .and_then(toml::Value::as_str)
        .map(String::from)
}

/// What the replaced processes published, less what a process kept live publishes: a topic
/// has one publisher (a simulator that gave no pose leaves `pose` to the live localizer).
fn replayed_topics(
    processes: &[toml::Value],
    replaced: &[String],
    published_by: &dyn Fn(&str) -> Option<&'static [&'static str]>,
) -> anyhow::Result<Vec<String>> {
    let mut topics: Vec<String> = Vec::new();
    for r in replaced {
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
    for p in processes {
        if name_of(p).is_some_and(|n| replaced.contains(&n)) {
            continue;
        }
        if let Some(live) = service_of(p).as_deref().and_then(published_by) {
            topics.retain(|t| !live.contains(&t.as_str()));
        }
    }
    Ok(topics)
}

/// Lock-step: the one live behaviors process steps on the replayer's requests, and the
/// recorded mission's status is not replayed (its end would stop the deployment before the
/// last steps).
fn set_lockstep(
    processes: &mut [toml::Value],
    replaced: &[String],
    topics: &mut Vec<String>,
) -> anyhow::Result<()> {
    topics.retain(|t| t != "mission_status");
    let live: Vec<&str> = BEHAVIOR_INPUTS
        .into_iter()
        .filter(|t| !topics.iter().any(|r| r == t))
        .collect();
    if !live.is_empty() {
        tracing::warn!(
            live = %live.join(", "),
            "lock-step with behaviors' inputs published live: replays may differ"
        );
    }
    let mut n_behaviors = 0;
    for p in processes.iter_mut() {
        let kept = name_of(p).is_none_or(|n| !replaced.contains(&n));
        if !kept || service_of(p).as_deref() != Some("behaviors") {
            continue;
        }
        n_behaviors += 1;
        let Some(table) = p.as_table_mut() else {
            continue;
        };
        let config = table
            .entry("config")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(c) = config {
            c.insert("lockstep".into(), true.into());
        }
    }
    anyhow::ensure!(
        n_behaviors == 1,
        "--step needs exactly one live behaviors process; the replay would have {n_behaviors}"
    );
    Ok(())
}

/// A recorder kept live (a process or a `[record]` table) records the replay beside the
/// original, never over the file read.
fn record_beside(doc: &mut toml::Table) {
    let replay_output = |t: &mut toml::Table| {
        let output = t
            .get("output")
            .and_then(toml::Value::as_str)
            .unwrap_or("strata.mcap")
            .to_string();
        let replayed = Path::new(&output).with_extension("replay.mcap");
        t.insert("output".into(), replayed.display().to_string().into());
    };
    if let Some(toml::Value::Array(processes)) = doc.get_mut("process") {
        for p in processes.iter_mut() {
            if service_of(p).as_deref() != Some("recorder") {
                continue;
            }
            if let Some(table) = p.as_table_mut() {
                let config = table
                    .entry("config")
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                if let toml::Value::Table(t) = config {
                    replay_output(t);
                }
            }
        }
    }
    if let Some(toml::Value::Table(t)) = doc.get_mut("record") {
        replay_output(t);
    }
}

/// The `replay` process: the replayer publishing `topics` from the recording.
fn replayer_entry(options: &ReplayOptions<'_>, topics: Vec<String>) -> toml::Value {
    let mut config = toml::Table::new();
    config.insert("file".into(), options.file.display().to_string().into());
    config.insert(
        "topics".into(),
        toml::Value::Array(topics.into_iter().map(toml::Value::String).collect()),
    );
    config.insert("start_s".into(), options.start_s.into());
    config.insert("loop".into(), options.repeat.into());
    config.insert("step".into(), options.step.into());
    if let Some(out) = options.commands_out {
        config.insert("commands_out".into(), out.display().to_string().into());
    }
    let mut entry = toml::Table::new();
    entry.insert("name".into(), "replay".into());
    entry.insert("service".into(), "replayer".into());
    entry.insert("config".into(), toml::Value::Table(config));
    toml::Value::Table(entry)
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
name = "executive"
service = "executive"

[[process]]
name = "behaviors"
service = "behaviors"
depends_on = ["motion"]
[process.config]
rate_hz = 10.0

[[process]]
name = "bridge"
service = "bridge"
"#;

    fn published(service: &str) -> Option<&'static [&'static str]> {
        match service {
            "sim" => Some(&["scan", "pose"]),
            "motion" => Some(&["odom"]),
            "executive" => Some(&["behavior_cmd", "mission_status"]),
            "behaviors" => Some(&["cmd_vel"]),
            "bridge" => Some(&["goal"]),
            _ => None,
        }
    }

    fn options<'a>(file: &'a Path, replace: &'a [String]) -> ReplayOptions<'a> {
        ReplayOptions {
            file,
            replace,
            repeat: false,
            start_s: 0.0,
            step: false,
            commands_out: None,
        }
    }

    fn names(text: &str) -> Vec<String> {
        let doc: toml::Table = toml::from_str(text).unwrap();
        doc["process"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap().to_string())
            .collect()
    }

    #[test]
    fn replacing_a_process_puts_the_replayer_in_its_place() {
        let replace = ["sim".to_string()];
        let text = replay_manifest(
            MANIFEST,
            &ReplayOptions {
                start_s: 2.5,
                ..options(Path::new("/r/run.mcap"), &replace)
            },
            &published,
        )
        .unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let processes = doc["process"].as_array().unwrap();
        assert_eq!(
            names(&text),
            ["replay", "motion", "executive", "behaviors", "bridge"]
        );
        let replay = &processes[0]["config"];
        assert_eq!(replay["topics"].as_array().unwrap().len(), 2);
        assert_eq!(replay["start_s"].as_float(), Some(2.5));
        assert_eq!(replay["file"].as_str(), Some("/r/run.mcap"));
        assert_eq!(replay["step"].as_bool(), Some(false));
        let deps = processes[1]["depends_on"].as_array().unwrap();
        assert_eq!(deps, &vec![toml::Value::String("replay".into())]);
        assert!(
            processes[3]["config"].get("lockstep").is_none(),
            "behaviors untouched"
        );
    }

    #[test]
    fn without_replace_everything_but_bridges_is_replayed_and_unknown_names_are_refused() {
        let text = replay_manifest(
            MANIFEST,
            &ReplayOptions {
                repeat: true,
                ..options(Path::new("f"), &[])
            },
            &published,
        )
        .unwrap();
        assert_eq!(names(&text), ["replay", "bridge"]);
        let e = replay_manifest(
            MANIFEST,
            &options(Path::new("f"), &["planner".into()]),
            &published,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no process `planner`"), "{e}");
    }

    #[test]
    fn lock_step_puts_behaviors_in_lock_step_and_leaves_the_mission_end_to_the_replay() {
        let replace = ["sim", "motion", "executive"].map(String::from);
        let out = Path::new("/r/steps.jsonl");
        let text = replay_manifest(
            MANIFEST,
            &ReplayOptions {
                step: true,
                commands_out: Some(out),
                ..options(Path::new("/r/run.mcap"), &replace)
            },
            &published,
        )
        .unwrap();
        assert_eq!(names(&text), ["replay", "behaviors", "bridge"]);
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let processes = doc["process"].as_array().unwrap();
        let replay = &processes[0]["config"];
        assert_eq!(replay["step"].as_bool(), Some(true));
        assert_eq!(replay["commands_out"].as_str(), Some("/r/steps.jsonl"));
        let topics: Vec<&str> = replay["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap())
            .collect();
        assert_eq!(
            topics,
            ["behavior_cmd", "odom", "pose", "scan"],
            "mission_status left out"
        );
        assert_eq!(processes[1]["config"]["lockstep"].as_bool(), Some(true));
        assert_eq!(processes[1]["config"]["rate_hz"].as_float(), Some(10.0));
    }

    #[test]
    fn a_recorder_in_the_replay_never_writes_over_the_recording() {
        let manifest = format!(
            "{MANIFEST}\n[[process]]\nname = \"rec\"\nservice = \"recorder\"\n\n[record]\noutput = \"logs/run.mcap\"\n"
        );
        let replace = ["sim".to_string()];
        let text = replay_manifest(
            &manifest,
            &options(Path::new("r.mcap"), &replace),
            &published,
        )
        .unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(
            doc["record"]["output"].as_str(),
            Some("logs/run.replay.mcap")
        );
        let rec = doc["process"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"].as_str() == Some("rec"))
            .unwrap();
        assert_eq!(rec["config"]["output"].as_str(), Some("strata.replay.mcap"));
    }

    #[test]
    fn lock_step_refuses_a_loop_a_replay_without_behaviors_and_commands_without_steps() {
        let replace = ["sim".to_string()];
        let cases = [
            (
                ReplayOptions {
                    step: true,
                    repeat: true,
                    ..options(Path::new("f"), &replace)
                },
                "cannot go together",
            ),
            (
                ReplayOptions {
                    step: true,
                    ..options(Path::new("f"), &[])
                },
                "exactly one live behaviors process",
            ),
            (
                ReplayOptions {
                    commands_out: Some(Path::new("c.jsonl")),
                    ..options(Path::new("f"), &replace)
                },
                "lock-step only",
            ),
        ];
        for (o, want) in cases {
            let e = replay_manifest(MANIFEST, &o, &published)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e}");
        }
    }

    #[test]
    fn the_steps_are_the_recorded_commands_from_the_first_replayed_message() {
        let record = |topic: &str, t: u64, data: &str| file::Record {
            topic: topic.into(),
            type_name: Some("t".into()),
            log_time: t,
            publish_time: t,
            data: data.as_bytes().to_vec(),
        };
        let cmd = |v: f64| {
            serde_json::to_string(&strata_interfaces::msg::VelocityCommand {
                twist: strata_interfaces::msg::Twist2D {
                    v_mps: v,
                    omega_radps: 0.0,
                },
                ..Default::default()
            })
            .unwrap()
        };
        let records = vec![
            record("cmd_vel", 300, &cmd(0.3)),
            record("pose", 100, "{}"),
            record("cmd_vel", 50, &cmd(0.1)),
            record("cmd_vel", 200, &cmd(0.2)),
        ];
        let steps = steps_of(Path::new("r.mcap"), &records, 100).unwrap();
        let at: Vec<u64> = steps.iter().map(|s| s.at_ns).collect();
        assert_eq!(at, [200, 300]);
        assert!(steps[0]
            .recorded
            .same_motion(&Command::CmdVel(serde_json::from_str(&cmd(0.2)).unwrap())));
        assert!(!steps[0].recorded.same_motion(&steps[1].recorded));
        let e = steps_of(Path::new("r.mcap"), &records[1..2], 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs the recording's `cmd_vel`"), "{e}");
        let bad = [record("cmd_vel", 5, "{\"twist\": 3}")];
        let e = steps_of(Path::new("r.mcap"), &bad, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not decode"), "{e}");
    }
}
