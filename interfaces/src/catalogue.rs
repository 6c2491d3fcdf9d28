//! The topic catalogue: every topic's name, message type and QoS class, defined once.
//!
//! Processes open topics only through these constants (the runtime's `Node::publisher(TOPIC)`),
//! so no two processes can disagree about a topic's type or QoS. iceoryx2 fixes a service's QoS
//! when the first process creates it and refuses later openers asking for more; deriving every
//! opener's QoS from this one table makes that impossible.

use core::marker::PhantomData;

use crate::msg::*;

/// How a topic behaves; see docs/design.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosClass {
    /// Sensor-like data: newest wins, never blocks the publisher.
    Stream,
    /// State that late joiners need (map, path, mission, health): history 1.
    Latched,
    /// Control setpoints (cmd_vel, wheel_cmd): newest wins; a stale setpoint is a fault the
    /// consumer detects by deadline.
    Setpoint,
    /// Commands that must not be lost (goal, cancel, estop): no overflow, checked delivery.
    Event,
}

/// The iceoryx2 quality of service derived from a [`QosClass`] and the topic's fan-out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// The class.
    pub class: QosClass,
    /// Per-subscriber queue depth.
    pub buffer: usize,
    /// Samples replayed to late joiners.
    pub history: usize,
    /// Whether a full queue overwrites its oldest sample (false: the send is refused).
    pub safe_overflow: bool,
    /// Publishers allowed at once (dead ports count until cleaned).
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
    /// Samples a subscriber may hold at once.
    pub max_borrowed: usize,
}

impl Qos {
    /// The QoS of a class with default fan-out: a few publishers (a restarted process briefly
    /// overlaps its dead predecessor) and room for tools (`strata topic echo`, the bridge).
    pub const fn of(class: QosClass) -> Qos {
        let (buffer, history, safe_overflow) = match class {
            QosClass::Stream => (4, 0, true),
            QosClass::Latched => (4, 1, true),
            QosClass::Setpoint => (2, 0, true),
            QosClass::Event => (32, 0, false),
        };
        Qos {
            class,
            buffer,
            history,
            safe_overflow,
            max_publishers: 4,
            max_subscribers: 12,
            max_borrowed: 2,
        }
    }

    /// The same QoS allowing `n` publishers.
    pub const fn with_publishers(mut self, n: usize) -> Qos {
        self.max_publishers = n;
        self
    }

    /// The same QoS allowing `n` subscribers.
    pub const fn with_subscribers(mut self, n: usize) -> Qos {
        self.max_subscribers = n;
        self
    }

    /// The same QoS with a queue of `n` per subscriber.
    pub const fn with_buffer(mut self, n: usize) -> Qos {
        self.buffer = n;
        self
    }
}

/// A typed topic: name, message type and QoS, bound together.
#[derive(Debug)]
pub struct Topic<T> {
    /// The topic's name (`odom`); the iceoryx2 service is `strata/<name>`, the Zenoh key
    /// `strata/<robot>/<name>`.
    pub name: &'static str,
    /// Its QoS.
    pub qos: Qos,
    kind: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T> Topic<T> {
    /// A topic named `name` with QoS `qos`.
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            kind: PhantomData,
        }
    }
}

/// A slice topic: a header type `H` and a variable-length payload of `T` (occupancy grids).
#[derive(Debug)]
pub struct SliceTopic<H, T> {
    /// The topic's name.
    pub name: &'static str,
    /// Its QoS.
    pub qos: Qos,
    /// Elements the first publisher preallocates; it grows (power of two) beyond that.
    pub initial_len: usize,
    /// Samples the publisher preallocates (0: iceoryx2's worst case for the QoS). Lower it for
    /// large payloads whose consumers never hold more than a few samples.
    pub preallocated_samples: usize,
    kind: PhantomData<fn() -> (H, T)>,
}

impl<H, T> Clone for SliceTopic<H, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<H, T> Copy for SliceTopic<H, T> {}

impl<H, T> SliceTopic<H, T> {
    /// A slice topic.
    pub const fn new(name: &'static str, qos: Qos, initial_len: usize) -> Self {
        Self {
            name,
            qos,
            initial_len,
            preallocated_samples: 0,
            kind: PhantomData,
        }
    }

    /// The same topic preallocating `initial_len` elements per sample.
    pub const fn with_initial_len(mut self, initial_len: usize) -> Self {
        self.initial_len = initial_len;
        self
    }

    /// The same topic preallocating at most `n` samples.
    pub const fn with_preallocated_samples(mut self, n: usize) -> Self {
        self.preallocated_samples = n;
        self
    }
}

/// A request-response service: request type `Q`, response type `R`.
#[derive(Debug)]
pub struct RpcTopic<Q, R> {
    /// The service's name.
    pub name: &'static str,
    /// The event service clients notify after sending a request.
    pub request_events: &'static str,
    /// The event service servers notify after answering.
    pub response_events: &'static str,
    /// Requests a client may have in flight.
    pub max_active_requests: usize,
    /// Clients allowed at once.
    pub max_clients: usize,
    /// Servers allowed at once (a restarted server overlaps its dead predecessor).
    pub max_servers: usize,
    kind: PhantomData<fn() -> (Q, R)>,
}

impl<Q, R> Clone for RpcTopic<Q, R> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<Q, R> Copy for RpcTopic<Q, R> {}

const fn stream() -> Qos {
    Qos::of(QosClass::Stream)
}
const fn latched() -> Qos {
    Qos::of(QosClass::Latched)
}
const fn setpoint() -> Qos {
    Qos::of(QosClass::Setpoint)
}
const fn event() -> Qos {
    Qos::of(QosClass::Event)
}

/// The catalogue: one row per topic. It generates the topic constants, [`visit_topic`] and
/// [`TOPIC_NAMES`], so the three cannot disagree.
macro_rules! catalogue {
    (
        messages {
            $( $(#[$m:meta])* $c:ident: $t:ty = $name:literal, $qos:expr; )*
        }
        slices {
            $( $(#[$sm:meta])* $sc:ident: $h:ty = $sname:literal, $sqos:expr, $len:expr; )*
        }
    ) => {
        $( $(#[$m])* pub const $c: Topic<$t> = Topic::new($name, $qos); )*
        $( $(#[$sm])* pub const $sc: SliceTopic<$h, u8> = SliceTopic::new($sname, $sqos, $len); )*

        /// The names of every publish-subscribe topic in the catalogue.
        pub const TOPIC_NAMES: &[&str] = &[$($name,)* $($sname,)*];

        /// Calls the visitor's method with the typed topic named `name`; false when none has
        /// that name.
        ///
        /// This is how tools such as `strata topic echo` handle any topic without a match per
        /// tool.
        pub fn visit_topic(name: &str, visitor: &mut impl TopicVisitor) -> bool {
            $( if name == $c.name { visitor.visit($c); return true; } )*
            $( if name == $sc.name { visitor.visit_slice($sc); return true; } )*
            false
        }
    };
}

catalogue! {
    messages {
        /// Body velocity command, behaviors → motion.
        CMD_VEL: VelocityCommand = "cmd_vel", setpoint();
        /// Wheel speed setpoints, motion → sim / motor driver.
        WHEEL_CMD: WheelCommand = "wheel_cmd", setpoint();
        /// Car-like command, behaviors → motion.
        CAR_CMD: CarCommand = "car_cmd", setpoint();
        /// Car-like command after motion control's limits and stops, motion → sim / driver.
        CAR_DRIVE: CarCommand = "car_drive", setpoint();
        /// Encoder readings, sim / driver → motion.
        WHEEL_STATE: WheelState = "wheel_state", stream();
        /// Wheel odometry, motion → everyone.
        ODOM: Odometry = "odom", stream();
        /// Map-frame pose estimate, localization → navigation (at the odometry's rate; queued
        /// deep enough that a reader places a scan with the pose of its stamp).
        POSE: PoseEstimate = "pose", Qos::of(QosClass::Stream).with_buffer(32);
        /// A pose to localize from (the CLI's `localize set-pose`, an operator), to the
        /// localizer: its covariance sets the particles' spread.
        INITIAL_POSE: PoseEstimate = "initial_pose", event();
        /// How sure localization is, and its `map → odom` correction (latched).
        LOCALIZATION_STATUS: LocalizationStatus = "localization_status", latched();
        /// Laser scans.
        SCAN: LaserScan = "scan", stream();
        /// Bumper contacts.
        BUMPER: Bumper = "bumper", stream();
        /// Moving obstacles found by perception.
        TRACKED_OBSTACLES: TrackedObstacles = "tracked_obstacles", stream();
        /// Simulator ground truth (tests and viewers only).
        GROUND_TRUTH: GroundTruth = "ground_truth", stream();
        /// The current path, planner → behaviors, viewers.
        PATH: Path = "path", latched();
        /// Navigation goals (from the CLI, the bridge, the manifest).
        GOAL: Goal = "goal", event();
        /// The executive's answer to each goal: taken (under which id) or refused and why.
        GOAL_VERDICT: GoalVerdict = "goal_verdict", event();
        /// Goal cancellation.
        CANCEL: Cancel = "cancel", event();
        /// Emergency stop engage / release.
        ESTOP: EmergencyStop = "estop", event();
        /// The emergency stop as motion control holds it.
        ESTOP_STATE: EstopState = "estop_state", latched();
        /// The local trajectory behaviors chose.
        LOCAL_TRAJECTORY: LocalTrajectory = "local_trajectory", stream();
        /// The recent goals and their outcomes, executive → viewers.
        GOAL_HISTORY: GoalHistory = "goal_history", latched();
        /// Mission progress, executive → supervisor, viewers.
        MISSION_STATUS: MissionStatus = "mission_status", latched();
        /// Behavior activation, executive → behaviors.
        BEHAVIOR_CMD: BehaviorCommand = "behavior_cmd", latched();
        /// Behavior progress and blockage, behaviors → executive, supervisor.
        BEHAVIOR_STATUS: BehaviorStatus = "behavior_status", stream();
        /// Replanning decisions, supervisor → executive.
        NAVIGATION_EVENTS: NavigationEvent = "navigation_events", event();
        /// Heartbeats of every process (one publisher each), → supervisor.
        HEARTBEAT: Heartbeat = "heartbeat", Qos::of(QosClass::Stream)
            .with_publishers(DeploymentHealth::MAX_PROCESSES + 8)
            .with_buffer(DeploymentHealth::MAX_PROCESSES * 2);
        /// The supervisor's view of the deployment.
        HEALTH: DeploymentHealth = "health", latched();
        /// Warn-and-above log lines of every process (one publisher each).
        LOG: LogLine = "log", Qos::of(QosClass::Stream)
            .with_publishers(DeploymentHealth::MAX_PROCESSES + 8)
            .with_buffer(64);
        /// Injected faults, `strata chaos` → a process (heard only under chaos).
        FAULT: Fault = "fault", event();
        /// A process declares the deployment's job done, → supervisor.
        JOB_DONE: JobDone = "job_done", event();
        /// The hopper's sensors, sim → hopper_control, 1 kHz.
        HOPPER_SENSORS: HopperSensors = "hopper_sensors", stream();
        /// The hopper's actuator command, hopper_control → sim, one per sensor sample.
        HOPPER_CMD: HopperCommand = "hopper_cmd", setpoint();
        /// The hopper's ground truth, sim → tests, tools, supervisor (1 kHz, queued so that
        /// tools draining it now and then miss nothing).
        HOPPER_STATE: HopperState = "hopper_state", Qos::of(QosClass::Stream).with_buffer(256);
        /// The hopper controller's state.
        HOPPER_STATUS: HopperStatus = "hopper_status", latched();
        /// A wanted apex height, → hopper_control.
        HOPPER_TARGET: HopperTarget = "hopper_target", latched();
    }
    slices {
        /// The static occupancy grid (one byte per cell, row-major; see [`GridInfo`]).
        MAP: GridInfo = "map", latched(), 512 * 512;
        /// Camera images (see [`ImageInfo`]); 4 MiB preallocated per sample, few samples: they
        /// are large.
        IMAGE: ImageInfo = "image", Qos::of(QosClass::Stream).with_subscribers(4).with_buffer(2), 4 << 20;
    }
}

/// Plan requests, executive and supervisor → planner.
pub const PLAN: RpcTopic<PlanRequest, PlanResponse> = RpcTopic {
    name: "plan",
    request_events: "plan/requests",
    response_events: "plan/responses",
    max_active_requests: 4,
    max_clients: 8,
    max_servers: 2,
    kind: PhantomData,
};

/// Lock-step replay: the replayer asks behaviors to run one cycle at a replay time and waits for
/// the answer (`strata replay --step`).
pub const REPLAY_STEP: RpcTopic<ReplayStep, StepDone> = RpcTopic {
    name: "replay_step",
    request_events: "replay_step/requests",
    response_events: "replay_step/responses",
    max_active_requests: 2,
    max_clients: 2,
    max_servers: 2,
    kind: PhantomData,
};

/// What a topic carries, for tools that handle topics by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicKind {
    /// Fixed-size messages.
    Message,
    /// A header plus a slice.
    Slice,
    /// Request-response.
    Rpc,
}

/// One catalogue row, for tools (`strata topic list`).
#[derive(Debug, Clone, Copy)]
pub struct TopicInfo {
    /// Topic name.
    pub name: &'static str,
    /// Message type name as iceoryx2 sees it.
    pub type_name: &'static str,
    /// Its QoS class (`None` for request-response).
    pub class: Option<QosClass>,
    /// What it carries.
    pub kind: TopicKind,
}

/// Receives a typed topic from [`visit_topic`].
pub trait TopicVisitor {
    /// A fixed-size message topic.
    fn visit<T: Message>(&mut self, topic: Topic<T>);
    /// A slice topic.
    fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>);
}

/// Everything a message type must be to travel on a topic.
pub trait Message:
    iceoryx2::prelude::ZeroCopySend
    + Copy
    + Default
    + core::fmt::Debug
    + serde::Serialize
    + for<'de> serde::Deserialize<'de>
    + Send
    + 'static
{
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutably.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! impl_message {
    ($($t:ty),* $(,)?) => {
        $(impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        })*
    };
}

impl_message!(
    VelocityCommand,
    Odometry,
    PoseEstimate,
    LocalizationStatus,
    WheelCommand,
    WheelState,
    CarCommand,
    LaserScan,
    Bumper,
    TrackedObstacles,
    Path,
    PlanRequest,
    PlanResponse,
    Goal,
    GoalVerdict,
    Cancel,
    MissionStatus,
    GoalHistory,
    BehaviorCommand,
    BehaviorStatus,
    NavigationEvent,
    EmergencyStop,
    EstopState,
    Fault,
    LocalTrajectory,
    LogLine,
    Heartbeat,
    DeploymentHealth,
    GridInfo,
    ImageInfo,
    GroundTruth,
    JobDone,
    HopperSensors,
    HopperCommand,
    HopperState,
    HopperStatus,
    HopperTarget,
    BenchHeader,
    ReplayStep,
    StepDone,
);

/// Every catalogue row.
pub fn topics() -> Vec<TopicInfo> {
    struct Collect(Vec<TopicInfo>);
    impl TopicVisitor for Collect {
        fn visit<T: Message>(&mut self, topic: Topic<T>) {
            self.0.push(TopicInfo {
                name: topic.name,
                // SAFETY: reading the name has no preconditions; the trait marks it unsafe
                // only because implementors must keep layouts in sync.
                type_name: unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() },
                class: Some(topic.qos.class),
                kind: TopicKind::Message,
            });
        }
        fn visit_slice<H: Message>(&mut self, topic: SliceTopic<H, u8>) {
            self.0.push(TopicInfo {
                name: topic.name,
                // SAFETY: as above.
                type_name: unsafe { <H as iceoryx2::prelude::ZeroCopySend>::type_name() },
                class: Some(topic.qos.class),
                kind: TopicKind::Slice,
            });
        }
    }
    let mut out = Collect(Vec::new());
    for name in TOPIC_NAMES {
        visit_topic(name, &mut out);
    }
    out.0.push(TopicInfo {
        name: PLAN.name,
        // SAFETY: as above.
        type_name: unsafe { <PlanRequest as iceoryx2::prelude::ZeroCopySend>::type_name() },
        class: None,
        kind: TopicKind::Rpc,
    });
    out.0.push(TopicInfo {
        name: REPLAY_STEP.name,
        // SAFETY: as above.
        type_name: unsafe { <ReplayStep as iceoryx2::prelude::ZeroCopySend>::type_name() },
        class: None,
        kind: TopicKind::Rpc,
    });
    out.0
}
