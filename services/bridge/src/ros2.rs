//! The bridge's ROS 2 side (`[process.config.ros2]`): Strata's topics put again in ROS 2's
//! dialect (`strata_wire::ros2`), so that ROS 2 tools on rmw_zenoh see the robot. Each ROS 2
//! topic is one more slot of the bridge: the same rate limits, byte budget, bounded queue and
//! `Drop` congestion control as the Strata wire, so a stalled ROS 2 subscriber costs samples,
//! never the robot's time.

use serde::Deserialize;
use strata_interfaces::catalogue;
use strata_interfaces::check::Check;
use strata_interfaces::msg::{LocalizationStatus, Odometry, Pose2D};
use strata_runtime::{Node, ProcessContext, Subscriber};
use strata_wire::command::{Command, Permission};
use strata_wire::ros2::{self, convert, EntityKind, NodeId, Qos, RosType};
use zenoh::Wait;

use crate::limit::{Class, RateLimit};
use crate::service::{Slot, Source};

/// What a ROS 2 output carries, and its Nav2 default topic, type and QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Output {
    Scan,
    Odom,
    Pose,
    Tf,
    TfStatic,
    Costmap,
    Path,
    LocalTrajectory,
}

impl Output {
    const ALL: [Output; 8] = [
        Output::Scan,
        Output::Odom,
        Output::Pose,
        Output::Tf,
        Output::TfStatic,
        Output::Costmap,
        Output::Path,
        Output::LocalTrajectory,
    ];

    fn of(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.name() == name)
    }

    /// The name an entry of `publish` gives.
    fn name(self) -> &'static str {
        match self {
            Output::Scan => "scan",
            Output::Odom => "odom",
            Output::Pose => "pose",
            Output::Tf => "tf",
            Output::TfStatic => "tf_static",
            Output::Costmap => "costmap",
            Output::Path => "path",
            Output::LocalTrajectory => "local_trajectory",
        }
    }

    /// The ROS 2 topic, as Nav2 names it.
    fn default_topic(self) -> &'static str {
        match self {
            Output::Scan => "scan",
            Output::Odom => "odom",
            Output::Pose => "amcl_pose",
            Output::Tf => "tf",
            Output::TfStatic => "tf_static",
            Output::Costmap => "global_costmap/costmap",
            Output::Path => "plan",
            Output::LocalTrajectory => "local_plan",
        }
    }

    fn ros_type(self) -> RosType {
        match self {
            Output::Scan => ros2::LASER_SCAN,
            Output::Odom => ros2::ODOMETRY,
            Output::Pose => ros2::POSE_WITH_COVARIANCE_STAMPED,
            Output::Tf | Output::TfStatic => ros2::TF_MESSAGE,
            Output::Costmap => ros2::OCCUPANCY_GRID,
            Output::Path | Output::LocalTrajectory => ros2::PATH,
        }
    }

    fn qos(self) -> Qos {
        match self {
            Output::Scan => Qos::SENSOR,
            Output::TfStatic | Output::Costmap => Qos::LATCHED,
            _ => Qos::DEFAULT,
        }
    }

    /// How often a latched output (tf_static, the costmap, the path: state, not a stream) is
    /// put again, so that a late joiner has it soon (rmw_zenoh's transient-local cache for late
    /// joiners is not spoken yet); a new path waits at most half a second.
    fn repeat_hz(self) -> Option<f64> {
        match self {
            Output::TfStatic | Output::Costmap => Some(1.0),
            Output::Path => Some(2.0),
            _ => None,
        }
    }

    fn class(self) -> Class {
        match self {
            Output::Scan | Output::Costmap => Class::Bulk,
            Output::TfStatic | Output::Path => Class::State,
            _ => Class::Stream,
        }
    }
}

/// One entry of `publish`: a Strata output, written `"scan"` or
/// `{ strata = "scan", topic = "scan", rate_hz = 10.0 }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PublishEntry {
    /// The output with its default topic and rate.
    Name(String),
    /// The output with its topic and rate set.
    Full {
        /// `scan`, `odom`, `pose`, `tf` or `tf_static`.
        strata: String,
        /// The ROS 2 topic, relative to the namespace (default: Nav2's name).
        #[serde(default)]
        topic: Option<String>,
        /// At most this many samples per second (default: every one the bridge sees).
        #[serde(default)]
        rate_hz: Option<f64>,
    },
}

impl PublishEntry {
    fn strata(&self) -> &str {
        match self {
            PublishEntry::Name(n) | PublishEntry::Full { strata: n, .. } => n,
        }
    }

    /// The output, its fully qualified topic in namespace `ns` (the entry's, else Nav2's
    /// default) and its rate: what `validate` checks and `open` declares.
    fn resolve(&self, ns: &str) -> Result<(Output, String, Option<f64>), String> {
        let out = Output::of(self.strata()).ok_or_else(|| {
            format!(
                "ros2.publish: `{}` is not an output; the bridge has {}",
                self.strata(),
                Output::ALL.map(Output::name).join(", ")
            )
        })?;
        let (topic, rate) = match self {
            PublishEntry::Name(_) => (None, None),
            PublishEntry::Full { topic, rate_hz, .. } => (topic.as_deref(), *rate_hz),
        };
        if rate.is_some_and(|hz| !(hz.is_finite() && hz > 0.0)) {
            return Err(format!(
                "ros2.publish: `{}` rate_hz must be positive",
                out.name()
            ));
        }
        let fq = ros2::fully_qualified(ns, topic.unwrap_or(out.default_topic()))
            .map_err(|e| format!("ros2.publish `{}`: {e}", out.name()))?;
        Ok((out, fq, rate))
    }
}

/// `[process.config.ros2]`: off unless present.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Config {
    /// The ROS 2 domain (`ROS_DOMAIN_ID`), 0–232.
    #[serde(default)]
    pub domain_id: u32,
    /// The robot's namespace (`/robot1`); every topic is under it.
    pub namespace: String,
    /// Frame ids are `<frame_prefix>map`, `…odom`, `…base_link`, `…laser` (default: none;
    /// the namespace already keeps two robots' `tf` apart).
    #[serde(default)]
    pub frame_prefix: String,
    /// What goes out (default: every output: scan, odom, pose, tf, tf_static, costmap, path,
    /// local_trajectory).
    #[serde(default = "default_publish")]
    pub publish: Vec<PublishEntry>,
    /// What comes in from ROS 2 (none unless listed): `goal_pose` (RViz2's 2D Goal Pose, a
    /// goal: needs `goal` in the bridge's `commands`) and `initialpose` (RViz2's 2D Pose
    /// Estimate, for the localizer: needs `initial_pose`). Each is checked as a remote command.
    #[serde(default)]
    pub subscribe: Vec<String>,
}

fn default_publish() -> Vec<PublishEntry> {
    Output::ALL
        .iter()
        .map(|o| PublishEntry::Name(o.name().into()))
        .collect()
}

impl Ros2Config {
    /// Checks every name, rate and topic.
    pub fn validate(&self) -> Result<(), String> {
        if self.domain_id > 232 {
            return Err(format!(
                "ros2.domain_id {}: ROS 2 domains are 0 to 232",
                self.domain_id
            ));
        }
        let ns = ros2::namespace(&self.namespace).map_err(|e| format!("ros2.namespace: {e}"))?;
        for name in &self.subscribe {
            if Inbound::of(name).is_none() {
                return Err(format!(
                    "ros2.subscribe: `{name}` is not taken; the bridge takes {} (cmd_vel is not \
                     carried yet: there is no velocity mux in front of motion control)",
                    Inbound::ALL.map(Inbound::name).join(", ")
                ));
            }
        }
        let mut topics = Vec::new();
        for entry in &self.publish {
            let (_, fq, _) = entry.resolve(&ns)?;
            if topics.contains(&fq) {
                return Err(format!("ros2.publish: two outputs on `{fq}`"));
            }
            topics.push(fq);
        }
        Ok(())
    }
}

/// What comes in from ROS 2: RViz2's goal and pose estimate, each a remote command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Inbound {
    GoalPose,
    InitialPose,
}

impl Inbound {
    const ALL: [Inbound; 2] = [Inbound::GoalPose, Inbound::InitialPose];

    fn of(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == name)
    }

    /// Its ROS 2 topic (and the name in `subscribe`).
    fn name(self) -> &'static str {
        match self {
            Inbound::GoalPose => "goal_pose",
            Inbound::InitialPose => "initialpose",
        }
    }

    fn ros_type(self) -> RosType {
        match self {
            Inbound::GoalPose => ros2::POSE_STAMPED,
            Inbound::InitialPose => ros2::POSE_WITH_COVARIANCE_STAMPED,
        }
    }

    /// The remote command it stands for (the bridge's `commands` must permit it).
    pub(crate) fn permission(self) -> Permission {
        match self {
            Inbound::GoalPose => Permission::Goal,
            Inbound::InitialPose => Permission::InitialPose,
        }
    }

    /// The command kind, as refusals are logged and counted.
    pub(crate) fn kind(self) -> &'static str {
        match self {
            Inbound::GoalPose => "goal",
            Inbound::InitialPose => "initial_pose",
        }
    }
}

impl Ros2Config {
    /// The inbound topics listed in `subscribe`.
    pub(crate) fn inbound(&self) -> Vec<Inbound> {
        self.subscribe
            .iter()
            .filter_map(|n| Inbound::of(n))
            .collect()
    }
}

/// The samples of one inbound topic, in a bounded ring.
type RingSubscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>;

/// ROS 2 messages in: one subscription per listed topic, on any type and hash (so that a
/// peer with the wrong type is seen and refused), into a bounded ring (a flood costs old
/// samples, never a wait in Zenoh's threads).
pub(crate) struct Ros2Inbound {
    /// Each topic, the key rmw_zenoh puts its type on, and its subscription.
    subscribers: Vec<(Inbound, String, RingSubscriber)>,
    frames: convert::Frames,
    next_seq: u64,
}

/// One ROS 2 sample taken in: the command it stands for, or why it was refused.
pub(crate) struct Taken {
    pub inbound: Inbound,
    pub key: String,
    pub command: Result<Command, String>,
}

impl Ros2Inbound {
    /// Subscribes to every topic `config.subscribe` lists (none: `None`).
    pub(crate) fn open(
        session: &zenoh::Session,
        config: &Ros2Config,
    ) -> anyhow::Result<Option<Self>> {
        let inbound = config.inbound();
        if inbound.is_empty() {
            return Ok(None);
        }
        let ns = ros2::namespace(&config.namespace).map_err(anyhow::Error::msg)?;
        let mut subscribers = Vec::new();
        for i in inbound {
            let fq = ros2::fully_qualified(&ns, i.name()).map_err(anyhow::Error::msg)?;
            let sub = session
                .declare_subscriber(ros2::topic_key_any_type(config.domain_id, &fq))
                .with(zenoh::handlers::RingChannel::new(64))
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
            let wanted = ros2::topic_key(config.domain_id, &fq, &i.ros_type());
            subscribers.push((i, wanted, sub));
        }
        Ok(Some(Self {
            subscribers,
            frames: convert::Frames::with_prefix(&config.frame_prefix),
            next_seq: 0,
        }))
    }

    /// At most `max` waiting samples of each topic, each decoded and converted (or refused
    /// with the reason): the right type and hash on the key, a CDR body that decodes, a map
    /// frame, a rotation.
    pub(crate) fn take(&mut self, max: usize) -> Vec<Taken> {
        let mut samples = Vec::new();
        for (i, wanted, sub) in &self.subscribers {
            for _ in 0..max {
                let Ok(Some(sample)) = sub.try_recv() else {
                    break;
                };
                samples.push((*i, wanted, sample));
            }
        }
        let mut taken = Vec::with_capacity(samples.len());
        for (i, wanted, sample) in samples {
            self.next_seq += 1;
            let key = sample.key_expr().as_str().to_string();
            let payload = sample.payload().to_bytes();
            taken.push(Taken {
                inbound: i,
                command: convert_in(i, &key, wanted, &payload, &self.frames, self.next_seq),
                key,
            });
        }
        taken
    }
}

/// One inbound sample as the command it stands for, numbered `seq`.
fn convert_in(
    i: Inbound,
    key: &str,
    wanted: &str,
    payload: &[u8],
    frames: &convert::Frames,
    seq: u64,
) -> Result<Command, String> {
    let ty = i.ros_type();
    if key != wanted {
        return Err(format!(
            "`{key}`: not {} with type hash {} (rmw_zenoh's key is `{wanted}`)",
            ty.name, ty.hash
        ));
    }
    match i {
        Inbound::GoalPose => {
            let msg: ros2::msg::PoseStamped =
                ros2::decode(&ty, payload).map_err(|e| e.to_string())?;
            convert::goal_command(&msg, frames, seq)
        }
        Inbound::InitialPose => {
            let msg: ros2::msg::PoseWithCovarianceStamped =
                ros2::decode(&ty, payload).map_err(|e| e.to_string())?;
            convert::initial_pose_command(&msg, frames, seq)
        }
    }
}

/// What a ROS 2 slot needs beyond a Strata one: its key and what its attachment carries.
pub(crate) struct Ros2Link {
    /// The topic key.
    pub key: String,
    /// The publisher's gid.
    pub gid: [u8; 16],
    /// The next sample's sequence number.
    pub next_seq: i64,
}

impl Ros2Link {
    /// The attachment of the next sample, put at `unix_ns`.
    pub fn next_attachment(&mut self, unix_ns: u64) -> [u8; 33] {
        self.next_seq += 1;
        ros2::attachment(
            self.next_seq,
            i64::try_from(unix_ns).unwrap_or(i64::MAX),
            &self.gid,
        )
    }
}

/// The ROS 2 side of one bridge: its slots and the liveliness tokens that announce them.
pub(crate) struct Ros2Side {
    /// One slot per output.
    pub slots: Vec<Slot>,
    /// The node's token, then one per publisher.
    pub tokens: Vec<String>,
}

/// The robot's ROS 2 node and one slot per configured output, numbered from 1 (the node's
/// entities; the node itself is 0).
pub(crate) fn open(
    node: &Node,
    ctx: &ProcessContext,
    config: &Ros2Config,
    zid: &zenoh::session::ZenohId,
) -> anyhow::Result<Ros2Side> {
    let ns = ros2::namespace(&config.namespace).map_err(anyhow::Error::msg)?;
    let ros_node = NodeId {
        domain_id: config.domain_id,
        zid: zid.to_string(),
        node_id: 0,
        namespace: ns.clone(),
        name: "strata_bridge".into(),
    };
    let frames = convert::Frames::with_prefix(&config.frame_prefix);
    let stamps = stamps_of(node);
    let mount = ctx.robot().laser_mount;
    let mount = Pose2D {
        x_m: mount.x_m,
        y_m: mount.y_m,
        theta_rad: mount.theta_rad,
    };
    let mut tokens = vec![ros_node.token()];
    let mut slots = Vec::new();
    // Subscriptions are numbered after the publishers.
    for (k, i) in config.inbound().into_iter().enumerate() {
        let fq = ros2::fully_qualified(&ns, i.name()).map_err(anyhow::Error::msg)?;
        let entity_id = u32::try_from(config.publish.len() + k + 1).unwrap_or(u32::MAX);
        tokens.push(ros_node.entity_token(
            entity_id,
            EntityKind::Subscription,
            &fq,
            &i.ros_type(),
            Qos::DEFAULT,
        ));
    }
    for (i, entry) in config.publish.iter().enumerate() {
        let (out, fq, rate_hz) = entry.resolve(&ns).map_err(anyhow::Error::msg)?;
        let ty = out.ros_type();
        let entity_id = u32::try_from(i + 1).unwrap_or(u32::MAX);
        tokens.push(ros_node.entity_token(entity_id, EntityKind::Publisher, &fq, &ty, out.qos()));
        let converter = Converter {
            stamps,
            frames: frames.clone(),
        };
        let source: Box<dyn Source> = match out {
            Output::Scan => Box::new(Converted {
                subscriber: node.subscriber(catalogue::SCAN)?,
                convert: |s, st, f| ros2::encode(&convert::laser_scan(s, st, f)),
                converter,
            }),
            Output::Odom => Box::new(Converted {
                subscriber: node.subscriber(catalogue::ODOM)?,
                convert: |o, st, f| ros2::encode(&convert::odometry(o, st, f)),
                converter,
            }),
            Output::Pose => Box::new(Converted {
                subscriber: node.subscriber(catalogue::POSE)?,
                convert: |p, st, f| ros2::encode(&convert::pose_estimate(p, st, f)),
                converter,
            }),
            Output::Tf => Box::new(TfOut {
                odoms: node.subscriber(catalogue::ODOM)?,
                statuses: node.subscriber(catalogue::LOCALIZATION_STATUS)?,
                map_to_odom: None,
                converter,
            }),
            Output::TfStatic => Box::new(Repeated {
                payload: Some(ros2::encode(&convert::tf_static(&mount, &stamps, &frames))),
            }),
            Output::Costmap => Box::new(CostmapOut {
                grids: node.slice_subscriber(catalogue::MAP)?,
                last: Repeated { payload: None },
                converter,
            }),
            Output::Path => Box::new(PathOut {
                paths: node.subscriber(catalogue::PATH)?,
                last: Repeated { payload: None },
                converter,
            }),
            Output::LocalTrajectory => Box::new(LocalPlanOut {
                trajectories: node.subscriber(catalogue::LOCAL_TRAJECTORY)?,
                converter,
            }),
        };
        slots.push(Slot {
            name: format!("ros2:{fq}"),
            type_name: ty.name,
            class: out.class(),
            latched: false,
            rate: RateLimit::new(rate_hz.or(out.repeat_hz())),
            source,
            ros2: Some(Ros2Link {
                key: ros2::topic_key(config.domain_id, &fq, &ty),
                gid: ros2::gid(&zid.to_le_bytes(), entity_id),
                next_seq: 0,
            }),
        });
    }
    Ok(Ros2Side { slots, tokens })
}

/// Stamps on the Unix epoch: the deployment's start (deployment time 0) read once from the
/// wall clock and the monotonic clock together.
fn stamps_of(node: &Node) -> convert::Stamps {
    let clock = node.clock();
    let since_start =
        strata_runtime::clock::monotonic_ns().saturating_sub(clock.epoch_monotonic_ns());
    convert::Stamps {
        start_unix_ns: strata_runtime::clock::wall_unix_ns().saturating_sub(since_start),
    }
}

/// Stamps and frames, shared by every output.
struct Converter {
    stamps: convert::Stamps,
    frames: convert::Frames,
}

/// The newest sample of `sub` that passes its checks (a malformed one is never put).
fn newest<T: strata_interfaces::Message + Check>(sub: &Subscriber<T>) -> Option<T> {
    let mut newest = None;
    while let Ok(Some(m)) = sub.receive() {
        if m.check().is_ok() {
            newest = Some(m);
        }
    }
    newest
}

/// A stream as ROS 2's: its newest checked sample, converted.
struct Converted<T: strata_interfaces::Message> {
    subscriber: Subscriber<T>,
    convert: fn(&T, &convert::Stamps, &convert::Frames) -> Vec<u8>,
    converter: Converter,
}

impl<T: strata_interfaces::Message + Check> Source for Converted<T> {
    fn take(&mut self) -> Vec<Vec<u8>> {
        let c = &self.converter;
        newest(&self.subscriber)
            .map(|m| (self.convert)(&m, &c.stamps, &c.frames))
            .into_iter()
            .collect()
    }
}

/// `odom → base_link` with every odometry sample, and `map → odom` from the localizer's last
/// correction once it has published one.
struct TfOut {
    odoms: Subscriber<Odometry>,
    statuses: Subscriber<LocalizationStatus>,
    map_to_odom: Option<Pose2D>,
    converter: Converter,
}

impl Source for TfOut {
    fn take(&mut self) -> Vec<Vec<u8>> {
        if let Some(s) = newest(&self.statuses) {
            if s.correction_age_s >= 0.0 {
                self.map_to_odom = Some(s.map_to_odom);
            }
        }
        let c = &self.converter;
        newest(&self.odoms)
            .map(|o| {
                ros2::encode(&convert::tf(
                    &o,
                    self.map_to_odom.as_ref(),
                    &c.stamps,
                    &c.frames,
                ))
            })
            .into_iter()
            .collect()
    }
}

/// The last payload, put again at every take (latched state for late joiners: tf_static's
/// `base_link → laser`, the newest costmap).
struct Repeated {
    payload: Option<Vec<u8>>,
}

impl Source for Repeated {
    fn take(&mut self) -> Vec<Vec<u8>> {
        self.payload.iter().cloned().collect()
    }
}

/// The planner's grid (Strata's `map` topic, laser marks included) as Nav2's global costmap.
struct CostmapOut {
    grids: strata_runtime::node::SliceSubscriber<strata_interfaces::msg::GridInfo>,
    last: Repeated,
    converter: Converter,
}

impl Source for CostmapOut {
    fn take(&mut self) -> Vec<Vec<u8>> {
        let c = &self.converter;
        let mut newest = None;
        let _ = self.grids.for_each(|info, cells| {
            let whole = u64::from(info.width_cells) * u64::from(info.height_cells);
            if whole == cells.len() as u64
                && info.resolution_m.is_finite()
                && info.resolution_m > 0.0
            {
                newest = Some(ros2::encode(&convert::occupancy_grid(
                    info, cells, &c.stamps, &c.frames,
                )));
            }
        });
        if newest.is_some() {
            self.last.payload = newest;
        }
        self.last.take()
    }
}

struct PathOut {
    paths: Subscriber<strata_interfaces::msg::Path>,
    last: Repeated,
    converter: Converter,
}

impl Source for PathOut {
    fn take(&mut self) -> Vec<Vec<u8>> {
        let c = &self.converter;
        // A path has no checks of its own: its points are carried as they are.
        if let Ok(Some(p)) = self.paths.take_latest() {
            self.last.payload = Some(ros2::encode(&convert::plan(&p, &c.stamps, &c.frames)));
        }
        self.last.take()
    }
}

struct LocalPlanOut {
    trajectories: Subscriber<strata_interfaces::msg::LocalTrajectory>,
    converter: Converter,
}

impl Source for LocalPlanOut {
    fn take(&mut self) -> Vec<Vec<u8>> {
        let c = &self.converter;
        self.trajectories
            .take_latest()
            .ok()
            .flatten()
            .map(|t| ros2::encode(&convert::local_plan(&t, &c.stamps, &c.frames)))
            .into_iter()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Ros2Config, String> {
        let c: Ros2Config = toml::from_str(text).map_err(|e| e.to_string())?;
        c.validate().map(|()| c)
    }

    #[test]
    fn the_defaults_publish_every_output_under_the_namespace() {
        let c = parse("namespace = \"/robot1\"").unwrap();
        assert_eq!(c.domain_id, 0);
        let names: Vec<&str> = c.publish.iter().map(PublishEntry::strata).collect();
        assert_eq!(
            names,
            [
                "scan",
                "odom",
                "pose",
                "tf",
                "tf_static",
                "costmap",
                "path",
                "local_trajectory"
            ]
        );
        let c = parse(
            "namespace = \"robot1\"\npublish = [\"scan\", { strata = \"pose\", topic = \"localization/pose\", rate_hz = 2.0 }]",
        )
        .unwrap();
        assert_eq!(c.publish.len(), 2);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let cases = [
            ("namespace = \"/robot 1\"", "ros2.namespace"),
            ("namespace = \"/r\"\ndomain_id = 300", "0 to 232"),
            (
                "namespace = \"/r\"\npublish = [\"lidar\"]",
                "`lidar` is not an output",
            ),
            (
                "namespace = \"/r\"\npublish = [{ strata = \"scan\", rate_hz = 0.0 }]",
                "rate_hz must be positive",
            ),
            (
                "namespace = \"/r\"\npublish = [{ strata = \"scan\", topic = \"1x\" }]",
                "ros2.publish `scan`",
            ),
            (
                "namespace = \"/r\"\npublish = [\"odom\", { strata = \"pose\", topic = \"odom\" }]",
                "two outputs on `/r/odom`",
            ),
            (
                "namespace = \"/r\"\nsubscribe = [\"cmd_vel\"]",
                "cmd_vel is not carried yet",
            ),
        ];
        for (text, wanted) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.contains(wanted), "{text}: {e}");
        }
        assert!(parse("namespace = \"/r\"\nbogus = 1").is_err());
    }
}
