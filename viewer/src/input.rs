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
//! | `/<id>/initialpose` or `/<id>/initial_pose` | a pose with covariance: ROS-style `PoseWithCovarianceStamped` (`{pose: {pose: {position, orientation}, covariance: [36]}}`, as Foxglove's *Publish pose estimate* sends it), `foxglove.PoseInFrame`, or `{x_m, y_m, theta_rad, sigma_xy_m?, sigma_theta_rad?}` |

use serde_json::{json, Map, Value};
use strata_wire::command::MAX_COMMAND_BYTES;

/// A command to forward to a robot's bridge (without the sequence number and sender, which the
/// viewer adds).
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The robot.
    pub robot_id: String,
    /// `goal`, `cancel`, `estop` or `initial_pose`.
    pub kind: &'static str,
    /// The command's fields.
    pub body: Map<String, Value>,
}

/// Why a client message is not a command.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InputError {
    /// Not `/<robot_id>/<goal|goal_pose|cancel|estop|initialpose|initial_pose>`.
    #[error(
        "`{0}` is not a command channel (/<robot_id>/goal, goal_pose, cancel, estop, initialpose or initial_pose)"
    )]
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

/// The spreads of a ROS covariance (6 × 6, row-major over x, y, z, roll, pitch, yaw): the
/// position's as the root of the mean of x's and y's variances, the heading's as yaw's. Zeros
/// (an estimate that gives none) leave the bridge's defaults.
fn spreads(cov: &Value, body: &mut Map<String, Value>) -> Result<(), InputError> {
    if cov.is_null() {
        return Ok(());
    }
    let c = cov
        .as_array()
        .filter(|c| c.len() == 36)
        .ok_or_else(|| InputError::Payload("covariance must be 36 numbers".into()))?;
    let var = |i: usize| {
        c[i].as_f64()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| {
                InputError::Payload(format!("covariance[{i}] must be a finite variance ≥ 0"))
            })
    };
    let (xx, yy, tt) = (var(0)?, var(7)?, var(35)?);
    if xx + yy > 0.0 {
        body.insert("sigma_xy_m".into(), (0.5 * (xx + yy)).sqrt().into());
    }
    if tt > 0.0 {
        body.insert("sigma_theta_rad".into(), tt.sqrt().into());
    }
    Ok(())
}

fn initial_pose(v: &Value) -> Result<Map<String, Value>, InputError> {
    let mut body = Map::new();
    // PoseWithCovarianceStamped nests the pose once more than PoseInFrame.
    let (pose, cov) = if v["pose"]["pose"].is_object() {
        (&v["pose"]["pose"], &v["pose"]["covariance"])
    } else {
        (&v["pose"], &Value::Null)
    };
    if pose.is_object() {
        let p = &pose["position"];
        body.insert("x_m".into(), finite(&p["x"], "position.x")?.into());
        body.insert("y_m".into(), finite(&p["y"], "position.y")?.into());
        let theta = heading(&pose["orientation"])?.unwrap_or(0.0);
        body.insert("theta_rad".into(), theta.into());
        spreads(cov, &mut body)?;
    } else {
        for key in ["x_m", "y_m", "theta_rad"] {
            body.insert(key.into(), finite(&v[key], key)?.into());
        }
        for key in ["sigma_xy_m", "sigma_theta_rad"] {
            if !v[key].is_null() {
                body.insert(key.into(), finite(&v[key], key)?.into());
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
    if !strata_wire::valid_chunk(robot_id) {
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
        "initialpose" | "initial_pose" => ("initial_pose", initial_pose(&v)?),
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
    fn a_ros_pose_estimate_a_foxglove_pose_and_a_strata_pose_are_initial_poses() {
        // As Foxglove's "Publish pose estimate" sends it: x/y σ 0.5 m, yaw σ 0.26 rad, facing -y.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mut cov = vec![0.0; 36];
        cov[0] = 0.25;
        cov[7] = 0.25;
        cov[35] = 0.0676;
        let estimate = json!({ "header": { "stamp": { "sec": 1, "nsec": 0 }, "frame_id": "map" },
            "pose": { "pose": { "position": { "x": 2.0, "y": -1.0, "z": 0.0 },
                                "orientation": { "x": 0.0, "y": 0.0, "z": -s, "w": s } },
                      "covariance": cov } });
        let r = parse("/r1/initialpose", estimate.to_string().as_bytes()).unwrap();
        assert_eq!((r.robot_id.as_str(), r.kind), ("r1", "initial_pose"));
        assert_eq!(
            (r.body["x_m"].as_f64(), r.body["y_m"].as_f64()),
            (Some(2.0), Some(-1.0))
        );
        let theta = r.body["theta_rad"].as_f64().unwrap();
        assert!(
            (theta + std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "{theta}"
        );
        assert!((r.body["sigma_xy_m"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert!((r.body["sigma_theta_rad"].as_f64().unwrap() - 0.26).abs() < 1e-12);

        // A pose without covariance (or the identity heading) keeps the bridge's defaults.
        let r = parse(
            "/r1/initial_pose",
            br#"{"pose":{"position":{"x":1,"y":1,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}}"#,
        )
        .unwrap();
        assert_eq!(r.body["theta_rad"], 0.0);
        assert!(r.body.get("sigma_xy_m").is_none());

        let r = parse(
            "/r1/initial_pose",
            br#"{"x_m":1,"y_m":2,"theta_rad":0.5,"sigma_xy_m":0.1}"#,
        )
        .unwrap();
        assert_eq!(r.body["sigma_xy_m"], 0.1);

        for (payload, why) in [
            (r#"{"x_m":1,"y_m":2}"#, "theta_rad must be"),
            (
                r#"{"pose":{"pose":{"position":{"x":1,"y":1}},"covariance":[1,2]}}"#,
                "36 numbers",
            ),
        ] {
            let e = parse("/r1/initialpose", payload.as_bytes())
                .unwrap_err()
                .to_string();
            assert!(e.contains(why), "{payload}: {e}");
        }
        let mut bad = vec![0.0; 36];
        bad[35] = -1.0;
        let negative = json!({ "pose": { "pose": { "position": { "x": 1.0, "y": 1.0 } },
                                         "covariance": bad } });
        let e = parse("/r1/initialpose", negative.to_string().as_bytes()).unwrap_err();
        assert!(e.to_string().contains("covariance[35]"), "{e}");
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
            channel in prop::sample::select(vec!["goal", "goal_pose", "cancel", "estop", "initialpose", "x"]),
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
