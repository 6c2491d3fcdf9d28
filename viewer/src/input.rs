//! What a viewer's client (the page, or the Foxglove app through client publish) may send, and
//! how it becomes a bridge command. Pure. The bridge validates every command again (map,
//! permissions, rates): this only refuses what cannot be a command at all, and says why.
//!
//! A client publishes JSON on one of a robot's command channels:
//!
//! | channel | payload |
//! |---|---|
//! | `/<id>/goal` or `/<id>/goal_pose` | a pose: `foxglove.PoseInFrame` or a ROS-style `PoseStamped` (`{pose: {position, orientation}}`), a point (`{point: {x, y}}`), or `{x_m, y_m, theta_rad?, tolerance_m?}` |
//! | `/<id>/cancel` | `{goal_id?}` (none or 0: the current goal and the queue) |
//! | `/<id>/estop` | `{engage: true|false}` |

use serde_json::{json, Map, Value};
use strata_bridge::command::MAX_COMMAND_BYTES;

/// A command to forward to a robot's bridge (without the sequence number and sender, which the
/// viewer adds).
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The robot.
    pub robot_id: String,
    /// `goal`, `cancel` or `estop`.
    pub kind: &'static str,
    /// The command's fields.
    pub body: Map<String, Value>,
}

/// Why a client message is not a command.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InputError {
    /// Not `/<robot_id>/<goal|goal_pose|cancel|estop>`.
    #[error("`{0}` is not a command channel (/<robot_id>/goal, goal_pose, cancel or estop)")]
    Topic(String),
    /// Over the size limit.
    #[error("{0} bytes is over the {MAX_COMMAND_BYTES}-byte limit of a command")]
    TooLarge(usize),
    /// Not JSON, or not the shape of its kind.
    #[error("{0}")]
    Payload(String),
}

fn finite(v: &Value, what: &str) -> Result<f64, InputError> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| InputError::Payload(format!("{what} must be a finite number")))
}

/// The heading of a quaternion about z, if it has a usable one (the identity reads as none:
/// a goal clicked without a direction is a position goal).
fn heading(q: &Value) -> Result<Option<f64>, InputError> {
    if q.is_null() {
        return Ok(None);
    }
    let get = |k: &str| finite(&q[k], &format!("orientation.{k}"));
    let (x, y, z, w) = (get("x")?, get("y")?, get("z")?, get("w")?);
    let norm = (x * x + y * y + z * z + w * w).sqrt();
    if norm < 1e-9 {
        return Err(InputError::Payload(
            "orientation is a zero quaternion".into(),
        ));
    }
    if (w / norm).abs() > 1.0 - 1e-12 {
        return Ok(None);
    }
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    Ok(Some(yaw))
}

fn goal(v: &Value) -> Result<Map<String, Value>, InputError> {
    let mut body = Map::new();
    let position = if v["pose"].is_object() {
        Some((&v["pose"]["position"], &v["pose"]["orientation"]))
    } else if v["point"].is_object() {
        Some((&v["point"], &Value::Null))
    } else {
        None
    };
    match position {
        Some((p, q)) => {
            body.insert("x_m".into(), finite(&p["x"], "position.x")?.into());
            body.insert("y_m".into(), finite(&p["y"], "position.y")?.into());
            if let Some(theta) = heading(q)? {
                body.insert("theta_rad".into(), theta.into());
            }
        }
        None => {
            body.insert("x_m".into(), finite(&v["x_m"], "x_m")?.into());
            body.insert("y_m".into(), finite(&v["y_m"], "y_m")?.into());
            for key in ["theta_rad", "tolerance_m"] {
                if !v[key].is_null() {
                    body.insert(key.into(), finite(&v[key], key)?.into());
                }
            }
        }
    }
    Ok(body)
}

/// Reads a client's message on `topic` as a command.
pub fn parse(topic: &str, payload: &[u8]) -> Result<Request, InputError> {
    if payload.len() > MAX_COMMAND_BYTES {
        return Err(InputError::TooLarge(payload.len()));
    }
    let mut chunks = topic.trim_start_matches('/').split('/');
    let (Some(robot_id), Some(channel), None) = (chunks.next(), chunks.next(), chunks.next())
    else {
        return Err(InputError::Topic(topic.to_string()));
    };
    if !strata_bridge::wire::valid_chunk(robot_id) {
        return Err(InputError::Topic(topic.to_string()));
    }
    let v: Value = serde_json::from_slice(payload)
        .map_err(|e| InputError::Payload(format!("not JSON: {e}")))?;
    if !v.is_object() {
        return Err(InputError::Payload("not a JSON object".into()));
    }
    let (kind, body) = match channel {
        "goal" | "goal_pose" => ("goal", goal(&v)?),
        "cancel" => {
            let id = match &v["goal_id"] {
                Value::Null => 0,
                id => id.as_u64().ok_or_else(|| {
                    InputError::Payload("goal_id must be a non-negative integer".into())
                })?,
            };
            (
                "cancel",
                json!({ "goal_id": id })
                    .as_object()
                    .cloned()
                    .unwrap_or_default(),
            )
        }
        "estop" => {
            let engage = v["engage"]
                .as_bool()
                .ok_or_else(|| InputError::Payload("engage must be true or false".into()))?;
            (
                "estop",
                json!({ "engage": engage })
                    .as_object()
                    .cloned()
                    .unwrap_or_default(),
            )
        }
        _ => return Err(InputError::Topic(topic.to_string())),
    };
    Ok(Request {
        robot_id: robot_id.to_string(),
        kind,
        body,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_foxglove_pose_a_ros_pose_a_point_and_a_strata_goal_are_goals() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let pose = format!(
            r#"{{"timestamp":{{"sec":0,"nsec":0}},"frame_id":"r1/map",
               "pose":{{"position":{{"x":1.5,"y":2.0,"z":0}},"orientation":{{"x":0,"y":0,"z":{s},"w":{s}}}}}}}"#
        );
        let r = parse("/r1/goal", pose.as_bytes()).unwrap();
        assert_eq!((r.robot_id.as_str(), r.kind), ("r1", "goal"));
        assert_eq!(r.body["x_m"], 1.5);
        let theta = r.body["theta_rad"].as_f64().unwrap();
        assert!((theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);

        let ros = br#"{"header":{"stamp":{"sec":1,"nsec":2},"frame_id":"map"},
                       "pose":{"position":{"x":3,"y":4,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}}"#;
        let r = parse("/r1/goal_pose", ros).unwrap();
        assert_eq!(r.body["x_m"], 3.0);
        assert!(r.body.get("theta_rad").is_none(), "identity: position only");

        let r = parse("/r1/goal", br#"{"point":{"x":-1,"y":0.5,"z":0}}"#).unwrap();
        assert_eq!(
            (r.body["x_m"].as_f64(), r.body["y_m"].as_f64()),
            (Some(-1.0), Some(0.5))
        );

        let r = parse("r2/goal", br#"{"x_m":1,"y_m":2,"tolerance_m":0.3}"#).unwrap();
        assert_eq!(r.robot_id, "r2");
        assert_eq!(r.body["tolerance_m"], 0.3);
    }

    #[test]
    fn cancel_and_estop_read_their_fields() {
        let r = parse("/r1/cancel", b"{}").unwrap();
        assert_eq!((r.kind, &r.body["goal_id"]), ("cancel", &json!(0)));
        let r = parse("/r1/estop", br#"{"engage":false}"#).unwrap();
        assert_eq!((r.kind, &r.body["engage"]), ("estop", &json!(false)));
    }

    #[test]
    fn what_is_not_a_command_is_refused_with_the_reason() {
        let cases: &[(&str, &[u8], &str)] = &[
            ("/r1/teleport", b"{}", "not a command channel"),
            ("/r*/goal", b"{}", "not a command channel"),
            ("/r1/goal/x", b"{}", "not a command channel"),
            ("/r1/goal", b"[1,2]", "not a JSON object"),
            ("/r1/goal", b"{nope", "not JSON"),
            (
                "/r1/goal",
                br#"{"x_m":"1","y_m":2}"#,
                "x_m must be a finite number",
            ),
            ("/r1/goal", br#"{"point":{"x":1e999,"y":0}}"#, "not JSON"),
            (
                "/r1/goal",
                br#"{"pose":{"position":{"x":1,"y":2},"orientation":{"x":0,"y":0,"z":0,"w":0}}}"#,
                "zero quaternion",
            ),
            ("/r1/cancel", br#"{"goal_id":-3}"#, "goal_id"),
            ("/r1/estop", br#"{"engage":"yes"}"#, "engage must be"),
        ];
        for (topic, payload, why) in cases {
            let e = parse(topic, payload).unwrap_err().to_string();
            assert!(
                e.contains(why),
                "{topic} {}: {e}",
                String::from_utf8_lossy(payload)
            );
        }
        let big = vec![b' '; MAX_COMMAND_BYTES + 1];
        assert_eq!(
            parse("/r1/goal", &big),
            Err(InputError::TooLarge(MAX_COMMAND_BYTES + 1))
        );
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic_and_goals_are_finite(
            payload in proptest::collection::vec(any::<u8>(), 0..1100),
            channel in prop::sample::select(vec!["goal", "goal_pose", "cancel", "estop", "x"]),
        ) {
            if let Ok(r) = parse(&format!("/r1/{channel}"), &payload) {
                for v in r.body.values() {
                    if let Some(x) = v.as_f64() {
                        prop_assert!(x.is_finite());
                    }
                }
            }
        }
    }
}
