//! Every message exchanged between Strata processes.
//!
//! All types are `#[repr(C)]`, `Copy`, contain no pointers, and carry a versioned iceoryx2 type
//! name (`strata/<Type>/v<N>`). iceoryx2 checks only name, size and alignment: **bump the version
//! in the type name whenever a layout changes**. Units are part of field names.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::fields::{Bounded, EnumField, Flag, Name, Text};
use crate::int_enum;

/// Starts every message: when it was stamped and its sequence number on its topic.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Deployment time at which the data was valid, in nanoseconds.
    pub stamp_ns: u64,
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
}

/// A 2-D pose in a named frame (map or odom, by topic).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct Pose2D {
    /// Position along x, metres.
    pub x_m: f64,
    /// Position along y, metres.
    pub y_m: f64,
    /// Heading, radians, counter-clockwise from +x.
    pub theta_rad: f64,
}

/// A 2-D body velocity (unicycle form).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct Twist2D {
    /// Forward speed, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub omega_radps: f64,
}

/// A point in the plane.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct Point2D {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
}

/// Velocity command to motion control (`cmd_vel`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/VelocityCommand/v1")]
#[serde(deny_unknown_fields)]
pub struct VelocityCommand {
    /// Stamp and sequence.
    pub header: Header,
    /// Commanded body velocity.
    pub twist: Twist2D,
}

/// Wheel odometry: pose in the odom frame and body velocity, from the encoders.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Odometry/v1")]
#[serde(deny_unknown_fields)]
pub struct Odometry {
    /// Stamp and sequence.
    pub header: Header,
    /// Pose in the odom frame.
    pub pose: Pose2D,
    /// Body velocity.
    pub twist: Twist2D,
    /// Distance travelled since start, metres.
    pub distance_m: f64,
}

/// The map-frame pose estimate (`pose`, `map → base_link`) that localization publishes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/PoseEstimate/v2")]
#[serde(deny_unknown_fields)]
pub struct PoseEstimate {
    /// Stamp and sequence.
    pub header: Header,
    /// Estimated pose in the map frame.
    pub pose: Pose2D,
    /// Covariance of (x, y, θ), row-major: m², m·rad, rad².
    pub covariance: [f64; 9],
}

impl PoseEstimate {
    /// A covariance with standard deviation `sigma_xy_m` in x and y and `sigma_theta_rad` in
    /// the heading, uncorrelated.
    pub fn diagonal(sigma_xy_m: f64, sigma_theta_rad: f64) -> [f64; 9] {
        let (xy, t) = (sigma_xy_m * sigma_xy_m, sigma_theta_rad * sigma_theta_rad);
        [xy, 0.0, 0.0, 0.0, xy, 0.0, 0.0, 0.0, t]
    }

    /// The position's standard deviation, √((σx² + σy²)/2), metres.
    pub fn sigma_xy_m(&self) -> f64 {
        (0.5 * (self.covariance[0] + self.covariance[4]))
            .max(0.0)
            .sqrt()
    }

    /// The heading's standard deviation, radians.
    pub fn sigma_theta_rad(&self) -> f64 {
        self.covariance[8].max(0.0).sqrt()
    }
}

int_enum! {
    /// What a [`WheelCommand`]'s values mean.
    #[derive(Default)]
    pub enum WheelCommandMode {
        /// Wheel speed setpoints, rad/s, for a driver with its own speed loop.
        #[default]
        Speed = 0 => "speed",
        /// Motor efforts in [-1, 1] (normalised voltage), for motion control's own PID.
        Effort = 1 => "effort",
    }
}

/// Command to the motor driver (`wheel_cmd`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/WheelCommand/v1")]
#[serde(deny_unknown_fields)]
pub struct WheelCommand {
    /// Stamp and sequence.
    pub header: Header,
    /// Speed setpoints or efforts.
    pub mode: EnumField<WheelCommandMode>,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Left wheel: rad/s (speed) or effort.
    pub left: f64,
    /// Right wheel: rad/s (speed) or effort.
    pub right: f64,
}

/// Wheel encoder readings (`wheel_state`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/WheelState/v1")]
#[serde(deny_unknown_fields)]
pub struct WheelState {
    /// Stamp and sequence.
    pub header: Header,
    /// Cumulative left encoder count.
    pub left_ticks: i64,
    /// Cumulative right encoder count.
    pub right_ticks: i64,
    /// Encoder counts per wheel revolution.
    pub ticks_per_rev: u32,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Measured left wheel speed, rad/s.
    pub left_radps: f64,
    /// Measured right wheel speed, rad/s.
    pub right_radps: f64,
}

/// Command for a car-like robot (Qu, Wang & Plaisted 2004): speed and steering rate (`car_cmd`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/CarCommand/v1")]
#[serde(deny_unknown_fields)]
pub struct CarCommand {
    /// Stamp and sequence.
    pub header: Header,
    /// Driving speed, m/s.
    pub speed_mps: f64,
    /// Steering angle rate, rad/s.
    pub steering_rate_radps: f64,
}

/// A planar laser scan (`scan`), beams counter-clockwise from `angle_min_rad`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/LaserScan/v1")]
#[serde(deny_unknown_fields)]
pub struct LaserScan {
    /// Stamp and sequence.
    pub header: Header,
    /// Angle of the first beam in the sensor frame, radians.
    pub angle_min_rad: f32,
    /// Angle between beams, radians.
    pub angle_increment_rad: f32,
    /// Shortest measurable range, metres.
    pub range_min_m: f32,
    /// Longest measurable range, metres; a beam that hit nothing reads this.
    pub range_max_m: f32,
    /// Measured ranges, metres.
    pub ranges_m: Bounded<f32, { LaserScan::MAX_BEAMS }>,
}

impl LaserScan {
    /// The most beams a scan holds.
    pub const MAX_BEAMS: usize = 1080;
}

/// Bumper contacts (`bumper`), one bit per bumper.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Bumper/v1")]
#[serde(deny_unknown_fields)]
pub struct Bumper {
    /// Stamp and sequence.
    pub header: Header,
    /// Contact bits; see [`Bumper::FRONT`] etc. Unknown bits make [`Bumper::contacts`] fail.
    pub contact_bits: u32,
}

/// A bumper bit was set that names no bumper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("unknown bumper bits {0:#x}")]
pub struct InvalidBumperBits(pub u32);

impl Bumper {
    /// Front bumper.
    pub const FRONT: u32 = 1 << 0;
    /// Left bumper.
    pub const LEFT: u32 = 1 << 1;
    /// Right bumper.
    pub const RIGHT: u32 = 1 << 2;
    /// Rear bumper.
    pub const REAR: u32 = 1 << 3;
    const ALL: u32 = Self::FRONT | Self::LEFT | Self::RIGHT | Self::REAR;

    /// The contact bits, or an error if an unknown bit is set.
    pub fn contacts(&self) -> Result<u32, InvalidBumperBits> {
        if self.contact_bits & !Self::ALL != 0 {
            Err(InvalidBumperBits(self.contact_bits))
        } else {
            Ok(self.contact_bits)
        }
    }

    /// Whether any bumper is pressed (an invalid field counts as pressed: fail safe).
    pub fn any_pressed(&self) -> bool {
        !self.contacts().is_ok_and(|bits| bits == 0)
    }
}

/// One moving obstacle as tracked by perception.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct TrackedObstacle {
    /// Track identifier, stable while the track lives.
    pub track_id: u32,
    /// Whether it moves or has moved (a person, also while pausing): the planner leaves people
    /// out of its map.
    pub person: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 3],
    /// Position in the map frame.
    pub position: Point2D,
    /// Velocity in the map frame, m/s.
    pub vx_mps: f64,
    /// Velocity in the map frame, m/s.
    pub vy_mps: f64,
    /// Radius of a bounding circle, metres.
    pub radius_m: f64,
}

/// Moving obstacles found in the laser scan (`tracked_obstacles`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/TrackedObstacles/v2")]
#[serde(deny_unknown_fields)]
pub struct TrackedObstacles {
    /// Stamp and sequence.
    pub header: Header,
    /// The tracks.
    pub obstacles: Bounded<TrackedObstacle, { TrackedObstacles::MAX_OBSTACLES }>,
}

impl TrackedObstacles {
    /// The most tracks a message holds.
    pub const MAX_OBSTACLES: usize = 64;
}

int_enum! {
    /// Why a plan was asked for.
    #[derive(Default)]
    pub enum PlanReason {
        /// A new goal.
        #[default]
        NewGoal = 0 => "new_goal",
        /// Behaviors reported the path blocked.
        Blocked = 1 => "blocked",
        /// Behaviors reported no progress.
        NoProgress = 2 => "no_progress",
        /// After a recovery manoeuvre.
        Recovery = 3 => "recovery",
        /// A restarted process asks for the current goal again.
        Resume = 4 => "resume",
        /// The robot left the path.
        Deviation = 5 => "deviation",
    }
}

int_enum! {
    /// Which global planner to use.
    #[derive(Default)]
    pub enum PlannerKind {
        /// The planner's configured default.
        #[default]
        Default = 0 => "default",
        /// NF1 wavefront.
        Nf1 = 1 => "nf1",
        /// A* on the grid.
        AStar = 2 => "a_star",
        /// Visibility graph over grown polygons.
        VisibilityGraph = 3 => "visibility_graph",
        /// Theta* (any-angle).
        ThetaStar = 4 => "theta_star",
        /// The generalised Voronoi diagram: the roadmap of maximal clearance.
        Voronoi = 5 => "voronoi",
    }
}

int_enum! {
    /// Why planning failed, or `None`.
    #[derive(Default)]
    pub enum PlanFailure {
        /// Planning succeeded.
        #[default]
        None = 0 => "none",
        /// The start lies in an obstacle.
        StartOccupied = 1 => "start_occupied",
        /// The goal lies in an obstacle.
        GoalOccupied = 2 => "goal_occupied",
        /// No path exists.
        NoPath = 3 => "no_path",
        /// The search's expansion budget ran out before it found the goal.
        BudgetExhausted = 4 => "budget_exhausted",
        /// The request was malformed (non-finite numbers, outside the map).
        InvalidRequest = 5 => "invalid_request",
        /// The path has more points than a message holds.
        TooLong = 6 => "too_long",
    }
}

/// A grid cell, by column and row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    /// Column.
    pub col: i32,
    /// Row.
    pub row: i32,
}

/// A path through the map (`path`, latched; also the body of a plan response).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Path/v2")]
#[serde(deny_unknown_fields)]
pub struct Path {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal this path leads to.
    pub goal_id: u64,
    /// The plan that produced it (increases with every replan).
    pub plan_id: u64,
    /// Why there is no path, or `none`.
    pub failure: EnumField<PlanFailure>,
    /// The planner that produced it (never `default`: the planner names the one it used).
    pub planner: EnumField<PlannerKind>,
    /// Length along the points, metres.
    pub length_m: f64,
    /// Way points in the map frame, start first.
    pub points: Bounded<Point2D, { Path::MAX_POINTS }>,
}

impl Path {
    /// The most points a path holds.
    pub const MAX_POINTS: usize = 2048;
}

/// A request to the planner (request-response `plan`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/PlanRequest/v2")]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal to plan for.
    pub goal_id: u64,
    /// Start pose (map frame).
    pub start: Pose2D,
    /// Goal pose (map frame).
    pub goal: Pose2D,
    /// Why the plan is asked for.
    pub reason: EnumField<PlanReason>,
    /// Which planner.
    pub planner: EnumField<PlannerKind>,
    /// Search budget, expanded cells (0 = the planner's default `max_expansions`).
    pub max_expansions: u32,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Cells to treat as blocked in addition to the costmap (a reported blockage).
    pub blocked_cells: Bounded<Cell, { PlanRequest::MAX_BLOCKED_CELLS }>,
}

impl PlanRequest {
    /// The most blocked cells a request carries.
    pub const MAX_BLOCKED_CELLS: usize = 256;
}

/// The planner's answer to a [`PlanRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/PlanResponse/v2")]
#[serde(deny_unknown_fields)]
pub struct PlanResponse {
    /// Stamp and sequence.
    pub header: Header,
    /// Time spent planning, microseconds.
    pub compute_us: u64,
    /// The path, or its failure reason.
    pub path: Path,
}

int_enum! {
    /// Goal options.
    #[derive(Default)]
    pub enum GoalKind {
        /// Reach the position; any final heading.
        #[default]
        Position = 0 => "position",
        /// Reach the position and the heading.
        Pose = 1 => "pose",
        /// Pass through the position without stopping (a waypoint).
        Waypoint = 2 => "waypoint",
    }
}

/// A navigation goal (`goal`, event class).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Goal/v1")]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// Stamp and sequence.
    pub header: Header,
    /// Identifier chosen by the sender (0 = assign one).
    pub goal_id: u64,
    /// Target pose in the map frame.
    pub pose: Pose2D,
    /// Position tolerance, metres (0 = default).
    pub tolerance_m: f64,
    /// Position, pose or waypoint.
    pub kind: EnumField<GoalKind>,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
}

/// The executive's answer to a goal it received (`goal_verdict`, event class): taken into the
/// mission (with the id it runs under and how many goals are ahead of it) or refused and why.
/// The bridge waits for it to answer a remote goal.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/GoalVerdict/v1")]
#[serde(deny_unknown_fields)]
pub struct GoalVerdict {
    /// Stamp and sequence.
    pub header: Header,
    /// The id the goal was sent with (0: none asked for).
    pub requested_id: u64,
    /// The id it runs under (the requested one unless 0 or already used; 0 when refused).
    pub goal_id: u64,
    /// Goals ahead of it in the mission when it was taken (0: it is next, or current).
    pub goals_ahead: u32,
    /// Whether the executive took it.
    pub accepted: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 3],
    /// Why it was refused (empty when accepted), cut to fit.
    pub reason: Text<{ GoalVerdict::MAX_REASON }>,
}

impl GoalVerdict {
    /// The most bytes of a reason.
    pub const MAX_REASON: usize = 95;
}

/// Cancels a goal (`cancel`, event class).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Cancel/v1")]
#[serde(deny_unknown_fields)]
pub struct Cancel {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal to cancel; 0 cancels the current goal and empties the queue.
    pub goal_id: u64,
}

int_enum! {
    /// State of the mission's current goal.
    #[derive(Default)]
    pub enum MissionState {
        /// No goal.
        #[default]
        Idle = 0 => "idle",
        /// Waiting for a path.
        Planning = 1 => "planning",
        /// Driving.
        Active = 2 => "active",
        /// Running a recovery manoeuvre.
        Recovering = 3 => "recovering",
        /// The goal was reached.
        Succeeded = 4 => "succeeded",
        /// The goal was given up; see the abort reason.
        Aborted = 5 => "aborted",
        /// The goal was cancelled.
        Cancelled = 6 => "cancelled",
    }
}

int_enum! {
    /// Why a goal was aborted.
    #[derive(Default)]
    pub enum AbortReason {
        /// Not aborted.
        #[default]
        None = 0 => "none",
        /// The planner found no path.
        NoPath = 1 => "no_path",
        /// Stuck after recovery.
        Stuck = 2 => "stuck",
        /// The goal timed out.
        Timeout = 3 => "timeout",
        /// The goal is invalid (outside the map, in an obstacle).
        InvalidGoal = 4 => "invalid_goal",
        /// An emergency stop or a failed process stopped the mission.
        SafetyStop = 5 => "safety_stop",
        /// Localization stayed lost longer than the supervisor's budget.
        LocalizationLost = 6 => "localization_lost",
    }
}

/// One goal of the mission and how it stands, in [`GoalHistory`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct GoalRecord {
    /// The goal's id.
    pub goal_id: u64,
    /// Its index in the mission.
    pub index: u32,
    /// Replans it needed (so far).
    pub replans: u32,
    /// Its pose, map frame.
    pub pose: Pose2D,
    /// Where it stands: active, planning, recovering, or how it ended.
    pub state: EnumField<MissionState>,
    /// Why it was aborted (`none` otherwise).
    pub abort_reason: EnumField<AbortReason>,
}

/// The recent goals and their outcomes, newest last (`goal_history`, latched), so a viewer that
/// joins late sees what happened before it came.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/GoalHistory/v1")]
#[serde(deny_unknown_fields)]
pub struct GoalHistory {
    /// Stamp and sequence.
    pub header: Header,
    /// The last goals, the current one included.
    pub records: Bounded<GoalRecord, { GoalHistory::MAX_RECORDS }>,
}

impl GoalHistory {
    /// The most goals it holds.
    pub const MAX_RECORDS: usize = 16;
}

/// The mission as the executive sees it (`mission_status`, latched).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/MissionStatus/v1")]
#[serde(deny_unknown_fields)]
pub struct MissionStatus {
    /// Stamp and sequence.
    pub header: Header,
    /// The current (or last) goal.
    pub goal_id: u64,
    /// Index of the current goal in the mission, from 0.
    pub goal_index: u32,
    /// Goals in the mission so far.
    pub n_goals: u32,
    /// State of the current goal.
    pub state: EnumField<MissionState>,
    /// Why it was aborted, when it was.
    pub abort_reason: EnumField<AbortReason>,
    /// Replans for the current goal so far.
    pub replans: u32,
    /// Goals that succeeded so far.
    pub n_succeeded: u32,
    /// Distance left along the path, metres.
    pub distance_remaining_m: f64,
}

int_enum! {
    /// What the behaviors tier should do.
    #[derive(Default)]
    pub enum BehaviorKind {
        /// Stand still.
        #[default]
        Idle = 0 => "idle",
        /// Follow the current path, avoiding obstacles.
        FollowPath = 1 => "follow_path",
        /// Approach the goal pose directly.
        ReachGoal = 2 => "reach_goal",
        /// Turn in place to refresh the local map.
        RotateInPlace = 3 => "rotate_in_place",
        /// Back off a short distance.
        BackOff = 4 => "back_off",
    }
}

/// Activates a behavior (`behavior_cmd`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/BehaviorCommand/v1")]
#[serde(deny_unknown_fields)]
pub struct BehaviorCommand {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal this serves.
    pub goal_id: u64,
    /// The path to follow (matches `path.plan_id`).
    pub plan_id: u64,
    /// Which behavior.
    pub behavior: EnumField<BehaviorKind>,
    /// Whether the goal's heading matters (pose) or not (position, waypoint).
    pub goal_kind: EnumField<GoalKind>,
    /// The goal pose.
    pub goal: Pose2D,
    /// Position tolerance, metres.
    pub tolerance_m: f64,
}

int_enum! {
    /// How the active behavior is doing.
    #[derive(Default)]
    pub enum BehaviorState {
        /// Nothing active.
        #[default]
        Idle = 0 => "idle",
        /// Running and progressing.
        Running = 1 => "running",
        /// Finished successfully.
        Succeeded = 2 => "succeeded",
        /// The path is blocked (debounced); see `blocked_at`.
        Blocked = 3 => "blocked",
        /// No progress for too long.
        NoProgress = 4 => "no_progress",
        /// Failed otherwise.
        Failed = 5 => "failed",
    }
}

int_enum! {
    /// The local method behaviors drive with.
    #[derive(Default)]
    pub enum LocalMethod {
        /// Not known (no behavior active).
        #[default]
        None = 0 => "none",
        /// The dynamic window approach.
        Dwa = 1 => "dwa",
        /// VFH+.
        Vfh = 2 => "vfh",
        /// The potential field.
        Potential = 3 => "potential",
        /// Bug2.
        Bug2 = 4 => "bug2",
        /// Qu, Wang & Plaisted's analytic method for a car-like base.
        Car = 5 => "car",
    }
}

/// Progress and blockage of the active behavior (`behavior_status`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/BehaviorStatus/v2")]
#[serde(deny_unknown_fields)]
pub struct BehaviorStatus {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal being served.
    pub goal_id: u64,
    /// The path being followed.
    pub plan_id: u64,
    /// The active behavior.
    pub behavior: EnumField<BehaviorKind>,
    /// Its state.
    pub state: EnumField<BehaviorState>,
    /// The local method driving.
    pub method: EnumField<LocalMethod>,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Distance left along the path, metres.
    pub distance_remaining_m: f64,
    /// Where the path is blocked (valid when `state` is blocked).
    pub blocked_at: Point2D,
    /// Radius around `blocked_at` to treat as blocked, metres.
    pub blocked_radius_m: f64,
}

int_enum! {
    /// What the supervisor's replanning rules decided for the current goal.
    #[derive(Default)]
    pub enum NavigationAction {
        /// Nothing (never sent).
        #[default]
        None = 0 => "none",
        /// A new path was planned from the current pose and published on `path`.
        Replanned = 1 => "replanned",
        /// The replanning budget is spent: run the bounded recovery, then plan again.
        Recover = 2 => "recover",
        /// The goal cannot be reached; end it as aborted with `abort_reason`.
        Abort = 3 => "abort",
    }
}

/// The supervisor's navigation decisions for the executive (`navigation_events`, event class).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/NavigationEvent/v1")]
#[serde(deny_unknown_fields)]
pub struct NavigationEvent {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal it concerns.
    pub goal_id: u64,
    /// The new path's plan id (when replanned).
    pub plan_id: u64,
    /// What was decided.
    pub action: EnumField<NavigationAction>,
    /// Why (blocked, no progress, deviation), when replanned or recovering.
    pub trigger: EnumField<PlanReason>,
    /// Why the goal ends, when aborted.
    pub abort_reason: EnumField<AbortReason>,
    /// Replans for this goal so far.
    pub replans: u32,
}

/// Engages or releases the emergency stop (`estop`, event class; latched in motion control).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/EmergencyStop/v1")]
#[serde(deny_unknown_fields)]
pub struct EmergencyStop {
    /// Stamp and sequence.
    pub header: Header,
    /// True engages, false releases.
    pub engage: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 7],
    /// Who sent it (`cli`, `supervisor`, `bridge`, ...).
    pub source: Name,
}

int_enum! {
    /// What an injected fault does (`fault`, only heard under `strata chaos`).
    #[derive(Default)]
    pub enum FaultKind {
        /// Nothing.
        #[default]
        None = 0 => "none",
        /// The process panics.
        Panic = 1 => "panic",
        /// The process aborts (SIGABRT).
        Abort = 2 => "abort",
        /// The process's loop stalls for `duration_ms` (wall time).
        Stall = 3 => "stall",
        /// The simulator publishes no laser scans for `duration_ms`.
        ScanDrop = 4 => "scan_drop",
        /// The simulator's scans carry NaN ranges for `duration_ms`.
        ScanNan = 5 => "scan_nan",
        /// The simulator's pose estimate stays where it is for `duration_ms`.
        PoseFreeze = 6 => "pose_freeze",
        /// The simulator's pose estimate jumps by `magnitude` millimetres, in a direction
        /// drawn from `seed`, for `duration_ms`.
        PoseJump = 7 => "pose_jump",
        /// The simulator carries the robot `magnitude` millimetres away, to a free place in a
        /// direction drawn from `seed`, and turns it; the encoders see nothing (a kidnapping).
        Kidnap = 8 => "kidnap",
    }
}

/// A fault to inject into one process (`fault`, event class). Processes listen for it only
/// when `strata chaos` started their deployment (`STRATA_CHAOS=1`), never otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Fault/v1")]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// Stamp and sequence.
    pub header: Header,
    /// The process meant (its manifest name); others ignore it.
    pub process: Name,
    /// What to do.
    pub kind: EnumField<FaultKind>,
    /// How long, milliseconds (stalls: wall time; sensor faults: deployment time).
    pub duration_ms: u32,
    /// How much (the pose jump, millimetres).
    pub magnitude: u32,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 4],
    /// Randomness the fault may use (a direction).
    pub seed: u64,
}

int_enum! {
    /// How sure localization is of the pose.
    #[derive(Default)]
    pub enum LocalizationState {
        /// Not localized yet: started, or given a new initial pose.
        #[default]
        Initializing = 0 => "initializing",
        /// One tight estimate, and the scans fit the map there.
        Localized = 1 => "localized",
        /// It was localized, but the scans fit worse or no correction came for a while.
        Degraded = 2 => "degraded",
        /// The scans no longer fit: the pose is not to be trusted.
        Lost = 3 => "lost",
    }
}

impl LocalizationState {
    /// Whether navigation may act on the pose: neither lost nor starting over.
    pub fn trusts_pose(self) -> bool {
        !matches!(self, Self::Lost | Self::Initializing)
    }

    /// Whether scans may be drawn into a map with the pose: neither degraded nor lost.
    pub fn marks_map(self) -> bool {
        !matches!(self, Self::Degraded | Self::Lost)
    }
}

int_enum! {
    /// How localization estimates the pose.
    #[derive(Default)]
    pub enum LocalizationMethod {
        /// Monte Carlo localization (a particle filter on a likelihood field).
        #[default]
        Mcl = 0 => "mcl",
        /// Line features matched to the map's segments, an extended Kalman filter.
        EkfLines = 1 => "ekf_lines",
    }
}

/// What localization makes of its pose (`localization_status`, latched): published on every
/// change of state and once a second.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/LocalizationStatus/v1")]
#[serde(deny_unknown_fields)]
pub struct LocalizationStatus {
    /// Stamp and sequence.
    pub header: Header,
    /// The state.
    pub state: EnumField<LocalizationState>,
    /// The method.
    pub method: EnumField<LocalizationMethod>,
    /// Particles held (MCL).
    pub particles: u32,
    /// Features matched in the last update (EKF); 0 for MCL.
    pub matched_features: u32,
    /// Initial poses taken from `initial_pose` since the process started.
    pub poses_set: u32,
    /// Initial poses refused (off the map, in an obstacle, not finite).
    pub poses_refused: u32,
    /// Effective sample size of the particles' weights.
    pub n_eff: f64,
    /// Share of the last update's beams that fit the map at the estimate, 0–1.
    pub match_score: f64,
    /// Deployment time since the last correction, seconds (−1: none yet).
    pub correction_age_s: f64,
    /// The `map → odom` correction.
    pub map_to_odom: Pose2D,
    /// Odometry resets noticed (a restarted motion control counts from zero again).
    pub odom_resets: u64,
    /// Odometry samples ignored as not finite.
    pub bad_odometry: u64,
    /// Scan beams ignored as not finite.
    pub bad_ranges: u64,
}

/// The emergency stop as motion control holds it (`estop_state`, latched): published when it
/// changes and when motion starts.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/EstopState/v1")]
#[serde(deny_unknown_fields)]
pub struct EstopState {
    /// Stamp and sequence.
    pub header: Header,
    /// Whether the stop is latched (the wheels are braked).
    pub latched: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 7],
    /// What engaged or released it last (`cli`, `bridge`, `bumper`, ...).
    pub source: Name,
}

/// The local trajectory behaviors chose (`local_trajectory`): the arc its current command
/// drives over the next `horizon_s`, from the pose it planned from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/LocalTrajectory/v1")]
#[serde(deny_unknown_fields)]
pub struct LocalTrajectory {
    /// Stamp and sequence.
    pub header: Header,
    /// The goal being served (0: none).
    pub goal_id: u64,
    /// The command.
    pub command: Twist2D,
    /// How far ahead the poses reach, seconds.
    pub horizon_s: f64,
    /// The poses along the arc, map frame, the first one step ahead.
    pub poses: Bounded<Pose2D, { LocalTrajectory::MAX_POSES }>,
}

impl LocalTrajectory {
    /// The most poses a trajectory holds.
    pub const MAX_POSES: usize = 32;
}

int_enum! {
    /// The level of a log line.
    #[derive(Default)]
    pub enum LogLevel {
        /// Recovered trouble.
        #[default]
        Warn = 3 => "warn",
        /// Failed, but still running.
        Error = 4 => "error",
    }
}

/// One warn-or-above log line of a process (`log`), from the runtime's bounded tracing layer.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/LogLine/v1")]
#[serde(deny_unknown_fields)]
pub struct LogLine {
    /// Stamp and sequence (the stamp is when the line was published, deployment time).
    pub header: Header,
    /// Its level.
    pub level: EnumField<LogLevel>,
    /// Lines this process dropped before this one (its bounded queue was full).
    pub n_dropped_before: u32,
    /// The process that logged it.
    pub process: Name,
    /// The module that logged it.
    pub target: Name,
    /// The message and its fields (`key=value`), cut to fit.
    pub message: Text<{ LogLine::MAX_MESSAGE }>,
}

impl LogLine {
    /// The most bytes of a message.
    pub const MAX_MESSAGE: usize = 199;
}

int_enum! {
    /// A process's own view of itself.
    #[derive(Default)]
    pub enum ProcessState {
        /// Opening ports.
        #[default]
        Starting = 0 => "starting",
        /// Ports open, working.
        Ready = 1 => "ready",
        /// Working, but an input is stale.
        Degraded = 2 => "degraded",
        /// Shutting down.
        Stopping = 3 => "stopping",
    }
}

/// Liveness from inside a process's work loop (`heartbeat`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/Heartbeat/v3")]
#[serde(deny_unknown_fields)]
pub struct Heartbeat {
    /// Stamp and sequence.
    pub header: Header,
    /// The process's name in the manifest.
    pub process: Name,
    /// Its state.
    pub state: EnumField<ProcessState>,
    /// Its OS process id.
    pub pid: u32,
    /// Loop iterations so far.
    pub n_iterations: u64,
    /// Ticks that started late or ran past their period.
    pub n_overruns: u64,
    /// Missed input deadlines so far.
    pub n_stale_inputs: u64,
    /// Messages this process failed to send so far (it carried on without them).
    pub n_send_errors: u64,
    /// Messages this process received and refused so far (invalid enums, flags, lengths, or
    /// numbers its own limit checks reject).
    pub n_rejected: u64,
}

int_enum! {
    /// A process as the supervisor sees it.
    #[derive(Default)]
    pub enum SupervisedState {
        /// Not started yet.
        #[default]
        Pending = 0 => "pending",
        /// Started, not ready yet.
        Starting = 1 => "starting",
        /// Ready and heart beating.
        Running = 2 => "running",
        /// Died or hung; waiting to restart.
        Restarting = 3 => "restarting",
        /// Restart budget spent, or exited for good.
        Failed = 4 => "failed",
        /// Exited normally (transient or temporary).
        Exited = 5 => "exited",
        /// Stopped by the supervisor.
        Stopped = 6 => "stopped",
    }
}

int_enum! {
    /// How a supervised process last ended.
    #[derive(Default)]
    pub enum ExitKind {
        /// It has not ended yet.
        #[default]
        None = 0 => "none",
        /// It exited with status 0.
        Normal = 1 => "normal",
        /// It exited with a non-zero status.
        Error = 2 => "error",
        /// A signal killed it (from outside the supervisor).
        Signal = 3 => "signal",
        /// It missed its heartbeat deadline and the supervisor killed it.
        Hung = 4 => "hung",
        /// It missed its startup deadline and the supervisor killed it.
        StartupDeadline = 5 => "startup_deadline",
    }
}

/// One supervised process, in [`DeploymentHealth`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[serde(deny_unknown_fields)]
pub struct ProcessHealth {
    /// The process's name in the manifest.
    pub process: Name,
    /// Its state.
    pub state: EnumField<SupervisedState>,
    /// Its OS process id (0 when not running).
    pub pid: u32,
    /// Restarts so far.
    pub n_restarts: u32,
    /// How it last ended.
    pub last_exit: EnumField<ExitKind>,
    /// Deployment time of the last heartbeat (0 = none yet).
    pub last_heartbeat_ns: u64,
    /// Loop overruns, as last reported.
    pub n_overruns: u64,
    /// Missed input deadlines, as last reported.
    pub n_stale_inputs: u64,
    /// Failed sends, as last reported.
    pub n_send_errors: u64,
    /// Refused messages, as last reported.
    pub n_rejected: u64,
}

/// The supervisor's view of the deployment (`health`, latched).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/DeploymentHealth/v3")]
#[serde(deny_unknown_fields)]
pub struct DeploymentHealth {
    /// Stamp and sequence.
    pub header: Header,
    /// Deployment name.
    pub deployment: Name,
    /// Supervisor's OS process id.
    pub supervisor_pid: u32,
    /// Dead nodes of an earlier run on this prefix that the supervisor cleaned at start.
    pub n_dead_nodes_cleaned: u32,
    /// Lines of the processes' output the supervisor could not write (a closed pipe): dropped
    /// and counted, as logging never stops the robot.
    pub n_output_lines_dropped: u64,
    /// Every process of the manifest.
    pub processes: Bounded<ProcessHealth, { DeploymentHealth::MAX_PROCESSES }>,
}

impl DeploymentHealth {
    /// The most processes a deployment has.
    pub const MAX_PROCESSES: usize = 32;
}

/// Describes the cells of an occupancy grid (the user header of the `map` slice topic).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/GridInfo/v1")]
#[serde(deny_unknown_fields)]
pub struct GridInfo {
    /// Stamp and sequence.
    pub header: Header,
    /// Columns.
    pub width_cells: u32,
    /// Rows.
    pub height_cells: u32,
    /// Edge length of a cell, metres.
    pub resolution_m: f64,
    /// Map-frame pose of cell (0, 0)'s outer corner.
    pub origin: Pose2D,
}

impl GridInfo {
    /// Cell value: free.
    pub const FREE: u8 = 0;
    /// Cell value: occupied.
    pub const OCCUPIED: u8 = 100;
    /// Cell value: unknown.
    pub const UNKNOWN: u8 = 255;
}

/// Describes an image's pixels (the user header of the `image` slice topic): `height_px` rows
/// top to bottom, `step_bytes` bytes each, pixels as `encoding` names them (`rgba8`, `rgb8`,
/// `mono8`, as Foxglove's `RawImage` and ROS's `sensor_msgs/Image`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/ImageInfo/v1")]
#[serde(deny_unknown_fields)]
pub struct ImageInfo {
    /// Stamp and sequence.
    pub header: Header,
    /// Columns.
    pub width_px: u32,
    /// Rows.
    pub height_px: u32,
    /// Bytes per row.
    pub step_bytes: u32,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: u32,
    /// Pixel encoding.
    pub encoding: Name,
}

impl ImageInfo {
    /// Bytes per pixel of `encoding`, if this version knows it.
    pub fn bytes_per_pixel(encoding: &str) -> Option<u32> {
        match encoding {
            "mono8" => Some(1),
            "rgb8" | "bgr8" => Some(3),
            "rgba8" | "bgra8" => Some(4),
            _ => None,
        }
    }
}

/// Simulator ground truth (`ground_truth`), for tests and viewers only; navigation never reads it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/GroundTruth/v3")]
#[serde(deny_unknown_fields)]
pub struct GroundTruth {
    /// Stamp and sequence.
    pub header: Header,
    /// True pose in the map frame.
    pub pose: Pose2D,
    /// True body velocity.
    pub twist: Twist2D,
    /// Collisions so far in which the robot was moving (faster than 0.05 m/s at contact).
    pub n_collisions: u32,
    /// Collisions so far in which a moving obstacle ran into the standing robot.
    pub n_collisions_while_stopped: u32,
    /// Smallest distance between footprint and any obstacle so far, metres.
    pub min_clearance_m: f64,
    /// Smallest distance between footprint and any mover (a walker) so far, metres; `f64::MAX`
    /// in a world without movers.
    pub min_mover_clearance_m: f64,
    /// Deployment time at which the latest appearing obstacle appeared, nanoseconds (0: none
    /// yet), for the replanning latencies in the mission summary.
    pub appeared_ns: u64,
    /// Clearance now (same measure), metres.
    pub clearance_m: f64,
    /// Whether the footprint overlaps an obstacle now.
    pub in_collision: Flag,
    /// Whether the motor driver's watchdog is braking the wheels (its command went stale).
    pub watchdog_braking: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 6],
}

int_enum! {
    /// Phase of the hopper's hop cycle (Harbick & Sukhatme 2001).
    #[derive(Default)]
    pub enum HopperPhase {
        /// Not known (a controller that has not yet seen enough of the cycle).
        #[default]
        Unknown = 0 => "unknown",
        /// Lift-off to apex.
        Ascent = 1 => "ascent",
        /// Apex to touchdown.
        Descent = 2 => "descent",
        /// Touchdown to the bottom of the stance.
        Compression = 3 => "compression",
        /// Bottom to lift-off.
        Extension = 4 => "extension",
    }
}

/// The hopper's sensors, sampled together (`hopper_sensors`, 1 kHz): what a controller knows.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/HopperSensors/v1")]
#[serde(deny_unknown_fields)]
pub struct HopperSensors {
    /// `stamp_ns`: when the sample was taken; `seq`: the sample's number.
    pub header: Header,
    /// Leg potentiometer: leg length, metres.
    pub leg_length_m: f64,
    /// Body accelerometer: specific force along the vertical (0 in free fall, +g standing),
    /// m/s², with the sensor's bias and noise.
    pub accel_mps2: f64,
    /// Foot contact switch.
    pub contact: Flag,
    /// Whether the actuator's watchdog holds the leg (no fresh command).
    pub actuator_holding: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 6],
}

/// The hopper controller's actuator command (`hopper_cmd`), one per sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/HopperCommand/v2")]
#[serde(deny_unknown_fields)]
pub struct HopperCommand {
    /// Stamp and sequence of the command.
    pub header: Header,
    /// Force of the leg actuator on the lower leg, newtons (positive: lengthens the leg).
    pub leg_force_n: f64,
    /// The sensor sample this command answers (`HopperSensors::header.seq`).
    pub sensor_seq: u64,
    /// That sample's stamp.
    pub sensor_stamp_ns: u64,
}

/// The hopper's ground truth and its actuator's record (`hopper_state`, sim → tests and tools;
/// no controller reads it).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/HopperState/v2")]
#[serde(deny_unknown_fields)]
pub struct HopperState {
    /// Stamp and sequence.
    pub header: Header,
    /// Body height, metres.
    pub height_m: f64,
    /// Body speed, m/s (up positive).
    pub speed_mps: f64,
    /// Leg length, metres.
    pub leg_length_m: f64,
    /// The last apex's height, metres (0 before the first).
    pub last_apex_m: f64,
    /// Deployment time of the last apex.
    pub last_apex_ns: u64,
    /// Apexes so far.
    pub n_apexes: u64,
    /// Commands applied so far.
    pub n_commands: u64,
    /// Sensor samples that went out before the command answering the one before had arrived
    /// (counted only while the controller commands).
    pub n_missed_deadlines: u64,
    /// The last applied command's latency: its sensor sample's stamp to its application, ns.
    pub last_latency_ns: u64,
    /// Stances that hit the leg's lower stop.
    pub n_bottomed_out: u64,
    /// Phase.
    pub phase: EnumField<HopperPhase>,
    /// Whether the actuator's watchdog holds the leg.
    pub actuator_holding: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 3],
}

/// The hopper controller's state (`hopper_status`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/HopperStatus/v1")]
#[serde(deny_unknown_fields)]
pub struct HopperStatus {
    /// Stamp and sequence.
    pub header: Header,
    /// The apex height the coming touchdown's setting aims at, metres.
    pub target_apex_m: f64,
    /// The apex height the flight under way was planned for, metres (0: not planned by this
    /// controller, such as the first flight after a start).
    pub flight_target_m: f64,
    /// The leg setting for the coming touchdown, metres.
    pub leg_set_m: f64,
    /// The apex the last lift-off reaches, predicted from the sensors, metres.
    pub predicted_apex_m: f64,
    /// The last lift-off speed, estimated from the sensors, m/s.
    pub liftoff_speed_mps: f64,
    /// Lift-offs seen.
    pub n_liftoffs: u64,
    /// The height profile's step the next lift-off plans for (0-based).
    pub profile_step: u32,
    /// Lift-offs planned under the profile.
    pub profile_hops_planned: u32,
    /// Apexes flown on settings the profile planned.
    pub profile_hops_flown: u32,
    /// The phase, estimated from the sensors only.
    pub phase: EnumField<HopperPhase>,
    /// Whether the last setting hit the allowed range's bound.
    pub saturated: Flag,
    /// Whether the profile has ended.
    pub profile_done: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 6],
}

/// A wanted apex height (`hopper_target`): `strata hop`, the bridge or an executive → the
/// hopper controller, which then leaves its profile.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/HopperTarget/v1")]
#[serde(deny_unknown_fields)]
pub struct HopperTarget {
    /// Stamp and sequence.
    pub header: Header,
    /// The apex height, metres.
    pub apex_m: f64,
    /// Who asked (`cli`, `bridge`, ...).
    pub source: Name,
}

/// A process declares the deployment's job done (`job_done`): `strata up --exit-when-done`
/// ends the deployment on it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/JobDone/v1")]
#[serde(deny_unknown_fields)]
pub struct JobDone {
    /// Stamp and sequence.
    pub header: Header,
    /// The process.
    pub process: Name,
    /// Whether the job succeeded.
    pub success: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 7],
}

/// A lock-step replay's request (request-response `replay_step`, replayer → behaviors): run one
/// cycle at replay time `now_ns`, on the inputs published so far, and answer when it is done.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/ReplayStep/v1")]
#[serde(deny_unknown_fields)]
pub struct ReplayStep {
    /// Stamp and sequence.
    pub header: Header,
    /// The replay time of the cycle, ns (deployment time of the recording).
    pub now_ns: u64,
    /// The step's number, from 0.
    pub step: u64,
}

/// The answer to a [`ReplayStep`]: the cycle ran (and published what it publishes) or was
/// refused.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/StepDone/v1")]
#[serde(deny_unknown_fields)]
pub struct StepDone {
    /// Stamp and sequence.
    pub header: Header,
    /// The step's replay time, echoed.
    pub now_ns: u64,
    /// The step's number, echoed.
    pub step: u64,
    /// False when the step was refused: its time was before the last one's.
    pub accepted: Flag,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 7],
}

/// Header of the IPC benchmark's slice payload: the round trip's sequence number and the
/// sender's monotonic send time in `header`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
#[type_name("strata/BenchHeader/v1")]
#[serde(deny_unknown_fields)]
pub struct BenchHeader {
    /// `seq` = round-trip number, `stamp_ns` = sender's monotonic clock at send.
    pub header: Header,
}
