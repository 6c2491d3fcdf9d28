//! Strata messages as Foxglove's own schemas (JSON encoding), and the channels a robot has.
//! Pure: values in, values out.
//!
//! Every robot `<id>` gets channels named `/<id>/<suffix>` ([`CHANNELS`]). Frames are
//! `<id>/map` (the robot's map frame) and `<id>/base_link` (the robot), joined by the
//! `/<id>/tf` transform from its pose. Times are the robot's deployment time (`stamp_ns`): a
//! robot's clock is not the viewer's, so they are comparable within one robot only.

use std::collections::HashMap;

use crate as wire;
use crate::command::Reply;
use base64::Engine as _;
use serde_json::{json, Value};
use strata_interfaces::msg::{
    GoalHistory, GridInfo, HopperState, LaserScan, LocalTrajectory, LogLine, Path, PoseEstimate,
    TrackedObstacles,
};
use strata_interfaces::msg::{LogLevel, MissionState};

/// What a channel carries and how its messages are described.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// `/<robot_id>/<suffix>`.
    pub suffix: &'static str,
    /// The schema's name: a Foxglove schema (`foxglove.Grid`) or a Strata type.
    pub schema_name: &'static str,
}

const fn spec(suffix: &'static str, schema_name: &'static str) -> ChannelSpec {
    ChannelSpec {
        suffix,
        schema_name,
    }
}

/// Every channel of one robot.
pub const CHANNELS: &[ChannelSpec] = &[
    spec("map", "foxglove.Grid"),
    spec("tf", "foxglove.FrameTransform"),
    spec("pose", "foxglove.PoseInFrame"),
    spec("scan", "foxglove.LaserScan"),
    spec("path", "foxglove.PosesInFrame"),
    spec("local_trajectory", "foxglove.PosesInFrame"),
    spec("footprint", "foxglove.SceneUpdate"),
    spec("obstacles", "foxglove.SceneUpdate"),
    spec("goals", "foxglove.SceneUpdate"),
    spec("log", "foxglove.Log"),
    spec("mission_status", "strata/MissionStatus/v1"),
    spec("goal_history", "strata/GoalHistory/v1"),
    spec("estop_state", "strata/EstopState/v1"),
    spec("localization_status", "strata/LocalizationStatus/v1"),
    spec("health", "strata/DeploymentHealth/v3"),
    spec("robot", "strata/RobotDescription/v1"),
    spec("command_reply", "strata/CommandReply/v1"),
    spec("hopper", "foxglove.SceneUpdate"),
    spec("hopper_state", "strata/HopperState/v2"),
    spec("hopper_status", "strata/HopperStatus/v1"),
];

/// The viewer's own channel: every robot it knows, online or not, and how fresh its data is.
pub const FLEET_CHANNEL: ChannelSpec = spec("fleet", "strata/Fleet/v1");

/// Turns robots' samples (wire JSON, `docs/wire.md`) into their Foxglove messages, keeping what
/// later samples need: each robot's laser mount, from its description. One renderer serves the
/// viewer and the recorder, so a recording shows what the viewer shows.
#[derive(Debug, Default)]
pub struct Renderer {
    mounts: HashMap<String, (f64, f64, f64)>,
}

/// The topics [`Renderer::render`] draws; every other topic gives no Foxglove message.
pub const RENDERED_TOPICS: &[&str] = &[
    "map",
    "pose",
    "scan",
    "path",
    "local_trajectory",
    "tracked_obstacles",
    "goal_history",
    "log",
    "mission_status",
    "estop_state",
    "localization_status",
    "health",
    "hopper_state",
    "hopper_status",
    wire::ROBOT_TOPIC,
];

impl Renderer {
    /// Whether `topic` has a Foxglove view (a caller may skip decoding the others).
    pub fn draws(topic: &str) -> bool {
        RENDERED_TOPICS.contains(&topic)
    }

    /// The Foxglove messages (channel suffix, message) of one sample of robot `id`'s `topic`;
    /// none for a topic that is carried but not drawn (odom, ground truth, ...). An error names
    /// what in the sample does not read as its type.
    pub fn render(
        &mut self,
        id: &str,
        topic: &str,
        value: Value,
    ) -> Result<Vec<(&'static str, Value)>, String> {
        fn typed<T: serde::de::DeserializeOwned>(v: Value) -> Result<T, String> {
            serde_json::from_value(v).map_err(|e| e.to_string())
        }
        Ok(match topic {
            "map" => {
                let (info, cells) = wire::decode_map(value).map_err(|e| e.to_string())?;
                vec![("map", grid(id, &info, &cells))]
            }
            "pose" => {
                let p = typed(value)?;
                vec![("tf", transform(id, &p)), ("pose", pose_in_frame(id, &p))]
            }
            "scan" => {
                let s = typed(value)?;
                let mount = self.mounts.get(id).copied().unwrap_or_default();
                vec![("scan", laser_scan(id, &s, mount))]
            }
            "path" => vec![("path", path(id, &typed(value)?))],
            "local_trajectory" => {
                vec![("local_trajectory", local_trajectory(id, &typed(value)?))]
            }
            "tracked_obstacles" => vec![("obstacles", obstacles(id, &typed(value)?))],
            "goal_history" => {
                let h = typed(value.clone())?;
                vec![("goals", goals(id, &h)), ("goal_history", value)]
            }
            "log" => vec![("log", log(&typed(value)?))],
            "mission_status" => vec![("mission_status", value)],
            "estop_state" => vec![("estop_state", value)],
            "localization_status" => vec![("localization_status", value)],
            "health" => vec![("health", value)],
            "hopper_state" => {
                let h = typed(value.clone())?;
                vec![("hopper", hopper(id, &h)), ("hopper_state", value)]
            }
            "hopper_status" => vec![("hopper_status", value)],
            t if t == wire::ROBOT_TOPIC => {
                let robot: strata_core::robot::RobotDescription = typed(value.clone())?;
                let m = robot.laser_mount;
                self.mounts
                    .insert(id.to_string(), (m.x_m, m.y_m, m.theta_rad));
                vec![
                    ("footprint", footprint(id, robot.footprint_radius_m)),
                    ("robot", value),
                ]
            }
            _ => {
                debug_assert!(!Self::draws(topic), "{topic} is listed as drawn");
                Vec::new()
            }
        })
    }
}

/// A Foxglove time (`{sec, nsec}`) from nanoseconds.
pub fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn quaternion(theta_rad: f64) -> Value {
    let (s, c) = (theta_rad / 2.0).sin_cos();
    json!({ "x": 0.0, "y": 0.0, "z": s, "w": c })
}

fn pose(x: f64, y: f64, theta_rad: f64) -> Value {
    json!({ "position": { "x": x, "y": y, "z": 0.0 }, "orientation": quaternion(theta_rad) })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// The robot's map frame.
pub fn map_frame(robot_id: &str) -> String {
    format!("{robot_id}/map")
}

/// The robot's own frame.
pub fn base_frame(robot_id: &str) -> String {
    format!("{robot_id}/base_link")
}

/// `map` as `foxglove.Grid`: one UINT8 field (0 free, 100 occupied, 255 unknown).
pub fn grid(robot_id: &str, info: &GridInfo, cells: &[u8]) -> Value {
    json!({
        "timestamp": time(info.header.stamp_ns),
        "frame_id": map_frame(robot_id),
        "pose": pose(info.origin.x_m, info.origin.y_m, info.origin.theta_rad),
        "column_count": info.width_cells,
        "cell_size": { "x": info.resolution_m, "y": info.resolution_m },
        "row_stride": info.width_cells,
        "cell_stride": 1,
        "fields": [{ "name": "occupancy", "offset": 0, "type": 1 }],
        "data": base64::engine::general_purpose::STANDARD.encode(cells),
    })
}

/// `pose` as the map → robot `foxglove.FrameTransform`.
pub fn transform(robot_id: &str, p: &PoseEstimate) -> Value {
    let q = quaternion(p.pose.theta_rad);
    json!({
        "timestamp": time(p.header.stamp_ns),
        "parent_frame_id": map_frame(robot_id),
        "child_frame_id": base_frame(robot_id),
        "translation": { "x": p.pose.x_m, "y": p.pose.y_m, "z": 0.0 },
        "rotation": q,
    })
}

/// `pose` as `foxglove.PoseInFrame` in the map frame.
pub fn pose_in_frame(robot_id: &str, p: &PoseEstimate) -> Value {
    json!({
        "timestamp": time(p.header.stamp_ns),
        "frame_id": map_frame(robot_id),
        "pose": pose(p.pose.x_m, p.pose.y_m, p.pose.theta_rad),
    })
}

/// `scan` as `foxglove.LaserScan` in the robot's frame, at the laser's mount pose. A beam
/// without a return (not finite) is sent as 0, which Foxglove does not draw as a hit.
pub fn laser_scan(robot_id: &str, s: &LaserScan, mount: (f64, f64, f64)) -> Value {
    let ranges: Vec<f64> = s
        .ranges_m
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|&r| if r.is_finite() { f64::from(r) } else { 0.0 })
        .collect();
    let start = f64::from(s.angle_min_rad);
    let end = start + f64::from(s.angle_increment_rad) * ranges.len().saturating_sub(1) as f64;
    json!({
        "timestamp": time(s.header.stamp_ns),
        "frame_id": base_frame(robot_id),
        "pose": pose(mount.0, mount.1, mount.2),
        "start_angle": start,
        "end_angle": end,
        "ranges": ranges,
        "intensities": [],
    })
}

/// `path` as `foxglove.PosesInFrame` (an empty list when planning failed).
pub fn path(robot_id: &str, p: &Path) -> Value {
    let poses: Vec<Value> = p
        .points
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|q| pose(q.x_m, q.y_m, 0.0))
        .collect();
    json!({ "timestamp": time(p.header.stamp_ns), "frame_id": map_frame(robot_id), "poses": poses })
}

/// `local_trajectory` as `foxglove.PosesInFrame`.
pub fn local_trajectory(robot_id: &str, t: &LocalTrajectory) -> Value {
    let poses: Vec<Value> = t
        .poses
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|q| pose(q.x_m, q.y_m, q.theta_rad))
        .collect();
    json!({ "timestamp": time(t.header.stamp_ns), "frame_id": map_frame(robot_id), "poses": poses })
}

fn entity(stamp_ns: u64, frame_id: String, id: String) -> serde_json::Map<String, Value> {
    let mut e = serde_json::Map::new();
    e.insert("timestamp".into(), time(stamp_ns));
    e.insert("frame_id".into(), frame_id.into());
    e.insert("id".into(), id.into());
    e.insert("lifetime".into(), time(0));
    e.insert("frame_locked".into(), true.into());
    e.insert("metadata".into(), json!([]));
    for list in [
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(list.into(), json!([]));
    }
    e
}

fn replace_all(stamp_ns: u64, entities: Vec<Value>) -> Value {
    json!({
        "deletions": [{ "timestamp": time(stamp_ns), "type": 1, "id": "" }],
        "entities": entities,
    })
}

/// The robot's footprint (a circle of its radius, with a heading tick) as a
/// `foxglove.SceneUpdate` in the robot's frame.
pub fn footprint(robot_id: &str, radius_m: f64) -> Value {
    let n = 32;
    let mut points: Vec<Value> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / f64::from(n);
            json!({ "x": radius_m * a.cos(), "y": radius_m * a.sin(), "z": 0.0 })
        })
        .collect();
    // Back to the front, then in to the centre: the heading.
    points.push(json!({ "x": radius_m, "y": 0.0, "z": 0.0 }));
    points.push(json!({ "x": 0.0, "y": 0.0, "z": 0.0 }));
    let mut e = entity(0, base_frame(robot_id), "footprint".into());
    e.insert(
        "lines".into(),
        json!([{
            "type": 0,
            "pose": pose(0.0, 0.0, 0.0),
            "thickness": 0.03,
            "scale_invariant": false,
            "points": points,
            "color": color(0.1, 0.4, 0.9, 1.0),
            "colors": [],
            "indices": [],
        }]),
    );
    replace_all(0, vec![Value::Object(e)])
}

/// The hopper seen from the side in its map frame (x along, z up): the body a cube at its
/// height, the leg a line down from it to the foot, the last apex a tick.
pub fn hopper(robot_id: &str, s: &HopperState) -> Value {
    let at = |z: f64| json!({ "position": { "x": 0.0, "y": 0.0, "z": z }, "orientation": quaternion(0.0) });
    let stamp = s.header.stamp_ns;
    let mut e = entity(stamp, map_frame(robot_id), "hopper".into());
    let foot = (s.height_m - s.leg_length_m).max(0.0);
    e.insert(
        "cubes".into(),
        json!([{ "pose": at(s.height_m), "size": { "x": 0.2, "y": 0.2, "z": 0.1 },
                 "color": color(0.1, 0.4, 0.9, 1.0) }]),
    );
    e.insert(
        "lines".into(),
        json!([
            { "type": 0, "pose": at(0.0), "thickness": 0.02, "scale_invariant": false,
              "points": [{ "x": 0.0, "y": 0.0, "z": s.height_m }, { "x": 0.0, "y": 0.0, "z": foot }],
              "color": color(0.2, 0.2, 0.2, 1.0), "colors": [], "indices": [] },
            { "type": 0, "pose": at(0.0), "thickness": 0.01, "scale_invariant": false,
              "points": [{ "x": -0.2, "y": 0.0, "z": s.last_apex_m }, { "x": 0.2, "y": 0.0, "z": s.last_apex_m }],
              "color": color(0.1, 0.6, 0.2, 1.0), "colors": [], "indices": [] },
        ]),
    );
    replace_all(stamp, vec![Value::Object(e)])
}

/// Tracked obstacles as cylinders with their velocity as arrows (one second's travel).
pub fn obstacles(robot_id: &str, t: &TrackedObstacles) -> Value {
    let stamp = t.header.stamp_ns;
    let entities = t
        .obstacles
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|o| {
            let mut e = entity(stamp, map_frame(robot_id), format!("track/{}", o.track_id));
            let (x, y) = (o.position.x_m, o.position.y_m);
            e.insert(
                "cylinders".into(),
                json!([{
                    "pose": pose(x, y, 0.0),
                    "size": { "x": 2.0 * o.radius_m, "y": 2.0 * o.radius_m, "z": 0.2 },
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": color(0.9, 0.5, 0.1, 0.7),
                }]),
            );
            let speed = o.vx_mps.hypot(o.vy_mps);
            if speed > 1e-3 {
                e.insert(
                    "arrows".into(),
                    json!([{
                        "pose": pose(x, y, o.vy_mps.atan2(o.vx_mps)),
                        "shaft_length": speed,
                        "shaft_diameter": 0.04,
                        "head_length": 0.12,
                        "head_diameter": 0.12,
                        "color": color(0.9, 0.2, 0.1, 1.0),
                    }]),
                );
            }
            Value::Object(e)
        })
        .collect();
    replace_all(stamp, entities)
}

/// The colour of a goal's state: green succeeded, red aborted, grey cancelled, blue otherwise.
fn state_color(state: Option<MissionState>) -> Value {
    match state {
        Some(MissionState::Succeeded) => color(0.1, 0.7, 0.2, 1.0),
        Some(MissionState::Aborted) => color(0.85, 0.1, 0.1, 1.0),
        Some(MissionState::Cancelled) => color(0.5, 0.5, 0.5, 1.0),
        _ => color(0.2, 0.3, 0.9, 1.0),
    }
}

/// The recent goals as spheres coloured by outcome, each labelled with its id and state.
pub fn goals(robot_id: &str, h: &GoalHistory) -> Value {
    let stamp = h.header.stamp_ns;
    let entities = h
        .records
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|r| {
            let mut e = entity(stamp, map_frame(robot_id), format!("goal/{}", r.goal_id));
            let state = r.state.get().ok();
            let name = serde_json::to_value(r.state)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| "unknown".into());
            let (x, y) = (r.pose.x_m, r.pose.y_m);
            e.insert(
                "spheres".into(),
                json!([{ "pose": pose(x, y, 0.0), "size": { "x": 0.25, "y": 0.25, "z": 0.25 },
                         "color": state_color(state) }]),
            );
            e.insert(
                "texts".into(),
                json!([{ "pose": pose(x, y + 0.3, 0.0), "billboard": true, "font_size": 14.0,
                         "scale_invariant": true, "color": state_color(state),
                         "text": format!("goal {} {name}", r.goal_id) }]),
            );
            Value::Object(e)
        })
        .collect();
    replace_all(stamp, entities)
}

/// A `log` line as `foxglove.Log` (warn 3, error 4).
pub fn log(l: &LogLine) -> Value {
    let level = match l.level.get() {
        Ok(LogLevel::Error) => 4,
        _ => 3,
    };
    let text = |t: Result<&str, _>| t.unwrap_or("?").to_string();
    let mut message = text(l.message.as_str());
    if l.n_dropped_before > 0 {
        message = format!(
            "({} lines dropped before this one) {message}",
            l.n_dropped_before
        );
    }
    json!({
        "timestamp": time(l.header.stamp_ns),
        "level": level,
        "message": message,
        "name": text(l.process.as_str()),
        "file": text(l.target.as_str()),
        "line": 0,
    })
}

/// A command's reply, with what the viewer was asked to send.
pub fn command_reply(kind: &str, reply: &Reply) -> Value {
    let mut v = serde_json::to_value(reply).unwrap_or_else(|_| json!({}));
    if let Some(o) = v.as_object_mut() {
        o.insert("kind".into(), kind.into());
    }
    v
}

fn t_schema() -> Value {
    json!({ "type": "object", "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } } })
}

fn vec3_schema() -> Value {
    json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } })
}

fn quat_schema() -> Value {
    json!({ "type": "object", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" },
        "w": { "type": "number" } } })
}

fn pose_schema() -> Value {
    json!({ "type": "object", "properties": {
        "position": vec3_schema(), "orientation": quat_schema() } })
}

fn color_schema() -> Value {
    json!({ "type": "object", "properties": {
        "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" },
        "a": { "type": "number" } } })
}

fn object(properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    json!({ "type": "object", "properties": properties, "required": required })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn primitive(name: &str) -> Value {
    json!({ "type": name })
}

/// The JSON Schema of a channel's messages, written from Foxglove's published field lists for
/// its schemas (bytes are base64 strings, enumerations integers, times `{sec, nsec}`), and
/// `{"type": "object"}` with the Strata type name for Strata's own messages (their fields are
/// those of `docs/wire.md`).
pub fn json_schema(schema_name: &str) -> Value {
    let string = || primitive("string");
    let number = || primitive("number");
    let integer = || primitive("integer");
    let boolean = || primitive("boolean");
    match schema_name {
        "foxglove.Grid" => object(json!({
            "timestamp": t_schema(), "frame_id": string(), "pose": pose_schema(),
            "column_count": integer(),
            "cell_size": { "type": "object", "properties": { "x": number(), "y": number() } },
            "row_stride": integer(), "cell_stride": integer(),
            "fields": array(object(json!({ "name": string(), "offset": integer(),
                                           "type": integer() }))),
            "data": { "type": "string", "contentEncoding": "base64" },
        })),
        "foxglove.FrameTransform" => object(json!({
            "timestamp": t_schema(), "parent_frame_id": string(), "child_frame_id": string(),
            "translation": vec3_schema(), "rotation": quat_schema(),
        })),
        "foxglove.PoseInFrame" => object(json!({
            "timestamp": t_schema(), "frame_id": string(), "pose": pose_schema(),
        })),
        "foxglove.PosesInFrame" => object(json!({
            "timestamp": t_schema(), "frame_id": string(), "poses": array(pose_schema()),
        })),
        "foxglove.LaserScan" => object(json!({
            "timestamp": t_schema(), "frame_id": string(), "pose": pose_schema(),
            "start_angle": number(), "end_angle": number(),
            "ranges": array(number()), "intensities": array(number()),
        })),
        "foxglove.Log" => object(json!({
            "timestamp": t_schema(), "level": integer(), "message": string(), "name": string(),
            "file": string(), "line": integer(),
        })),
        "foxglove.SceneUpdate" => {
            let line = object(json!({
                "type": integer(), "pose": pose_schema(), "thickness": number(),
                "scale_invariant": boolean(), "points": array(vec3_schema()),
                "color": color_schema(), "colors": array(color_schema()),
                "indices": array(integer()),
            }));
            let sphere = object(json!({ "pose": pose_schema(), "size": vec3_schema(),
                                        "color": color_schema() }));
            let cylinder = object(json!({ "pose": pose_schema(), "size": vec3_schema(),
                "bottom_scale": number(), "top_scale": number(), "color": color_schema() }));
            let arrow = object(json!({ "pose": pose_schema(), "shaft_length": number(),
                "shaft_diameter": number(), "head_length": number(), "head_diameter": number(),
                "color": color_schema() }));
            let text = object(json!({ "pose": pose_schema(), "billboard": boolean(),
                "font_size": number(), "scale_invariant": boolean(), "color": color_schema(),
                "text": string() }));
            let entity = json!({ "type": "object", "properties": {
                "timestamp": t_schema(), "frame_id": string(), "id": string(),
                "lifetime": t_schema(), "frame_locked": boolean(),
                "metadata": array(object(json!({ "key": string(), "value": string() }))),
                "arrows": array(arrow), "cubes": array(sphere.clone()),
                "spheres": array(sphere), "cylinders": array(cylinder), "lines": array(line),
                "triangles": array(json!({ "type": "object" })), "texts": array(text),
                "models": array(json!({ "type": "object" })) },
                "required": ["timestamp", "frame_id", "id"] });
            object(json!({
                "deletions": array(object(json!({ "timestamp": t_schema(), "type": integer(),
                                                  "id": string() }))),
                "entities": array(entity),
            }))
        }
        _ => json!({ "type": "object", "title": schema_name }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::fields::Bounded;
    use strata_interfaces::msg::{Header, Point2D, Pose2D, TrackedObstacle};

    #[test]
    fn the_topics_listed_as_drawn_are_the_ones_drawn() {
        use strata_interfaces::catalogue::{self, Message, SliceTopic, Topic, TopicVisitor};
        struct Sample(Option<Value>);
        impl TopicVisitor for Sample {
            fn visit<T: Message>(&mut self, _: Topic<T>) {
                self.0 = serde_json::to_value(T::default()).ok();
            }
            fn visit_slice<H: Message>(&mut self, _: SliceTopic<H, u8>) {}
        }
        let mut renderer = Renderer::default();
        let mut n_drawn = 0;
        for name in catalogue::TOPIC_NAMES {
            let mut sample = Sample(None);
            catalogue::visit_topic(name, &mut sample);
            let Some(value) = sample.0 else { continue };
            let out = renderer.render("r", name, value);
            if Renderer::draws(name) {
                // A default message may be refused, never silently dropped.
                assert!(
                    out.as_ref().map_or(true, |v| !v.is_empty()),
                    "{name}: {out:?}"
                );
                n_drawn += 1;
            } else {
                assert_eq!(out, Ok(Vec::new()), "{name}");
            }
        }
        assert!(n_drawn >= 10);
    }

    #[test]
    fn a_map_becomes_a_grid_with_one_byte_per_cell() {
        let info = GridInfo {
            header: Header {
                stamp_ns: 2_500_000_001,
                seq: 1,
            },
            width_cells: 3,
            height_cells: 2,
            resolution_m: 0.05,
            origin: Pose2D {
                x_m: -1.0,
                y_m: 2.0,
                theta_rad: 0.0,
            },
        };
        let g = grid("r1", &info, &[0, 100, 255, 0, 0, 100]);
        assert_eq!(g["frame_id"], "r1/map");
        assert_eq!(g["timestamp"], json!({ "sec": 2, "nsec": 500_000_001 }));
        assert_eq!(g["column_count"], 3);
        assert_eq!(g["row_stride"], 3);
        assert_eq!(g["cell_stride"], 1);
        assert_eq!(g["pose"]["position"]["x"], -1.0);
        assert_eq!(g["fields"][0]["type"], 1);
        // "AGT/AABk": the six bytes, base64.
        assert_eq!(g["data"], "AGT/AABk");
    }

    #[test]
    fn a_pose_is_a_transform_with_the_heading_as_a_quaternion() {
        let p = PoseEstimate {
            pose: Pose2D {
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: std::f64::consts::FRAC_PI_2,
            },
            ..Default::default()
        };
        let t = transform("r1", &p);
        assert_eq!(t["parent_frame_id"], "r1/map");
        assert_eq!(t["child_frame_id"], "r1/base_link");
        let z = t["rotation"]["z"].as_f64().unwrap();
        let w = t["rotation"]["w"].as_f64().unwrap();
        assert!((z - 0.5f64.sqrt()).abs() < 1e-12 && (w - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_scan_keeps_every_beam_and_its_angles() {
        let mut s = LaserScan {
            angle_min_rad: -1.0,
            angle_increment_rad: 0.5,
            ..Default::default()
        };
        s.ranges_m = Bounded::from_slice(&[1.0, f32::INFINITY, 2.0, f32::NAN, 3.0]).unwrap();
        let v = laser_scan("r1", &s, (0.1, 0.0, 0.0));
        assert_eq!(v["ranges"], json!([1.0, 0.0, 2.0, 0.0, 3.0]));
        assert_eq!(v["start_angle"], -1.0);
        assert_eq!(v["end_angle"], 1.0);
        assert_eq!(v["pose"]["position"]["x"], 0.1);
    }

    #[test]
    fn obstacles_replace_the_previous_ones_and_show_their_velocity() {
        let t = TrackedObstacles {
            obstacles: Bounded::from_slice(&[
                TrackedObstacle {
                    track_id: 7,
                    position: Point2D { x_m: 1.0, y_m: 1.0 },
                    vx_mps: 0.0,
                    vy_mps: 1.2,
                    radius_m: 0.3,
                    ..Default::default()
                },
                TrackedObstacle {
                    track_id: 8,
                    radius_m: 0.2,
                    ..Default::default()
                },
            ])
            .unwrap(),
            ..Default::default()
        };
        let v = obstacles("r1", &t);
        assert_eq!(v["deletions"][0]["type"], 1);
        let e = v["entities"].as_array().unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0]["id"], "track/7");
        assert_eq!(e[0]["cylinders"][0]["size"]["x"], 0.6);
        assert_eq!(e[0]["arrows"][0]["shaft_length"], 1.2);
        // Standing still: no arrow.
        assert_eq!(e[1]["arrows"], json!([]));
    }

    #[test]
    fn the_hopper_is_a_body_at_its_height_on_its_leg() {
        let s = HopperState {
            height_m: 0.7,
            leg_length_m: 0.45,
            last_apex_m: 0.8,
            ..Default::default()
        };
        let v = hopper("h1", &s);
        let e = &v["entities"][0];
        assert_eq!(e["frame_id"], "h1/map");
        assert_eq!(e["cubes"][0]["pose"]["position"]["z"], 0.7);
        let leg = &e["lines"][0]["points"];
        assert_eq!(leg[1]["z"].as_f64().unwrap(), 0.7 - 0.45);
        assert_eq!(e["lines"][1]["points"][0]["z"], 0.8);
    }

    #[test]
    fn every_channel_has_a_schema_and_foxglove_bytes_are_marked_base64() {
        for c in CHANNELS.iter().chain([&FLEET_CHANNEL]) {
            assert_eq!(json_schema(c.schema_name)["type"], "object", "{}", c.suffix);
        }
        let grid = json_schema("foxglove.Grid");
        assert_eq!(grid["properties"]["data"]["contentEncoding"], "base64");
    }
}
