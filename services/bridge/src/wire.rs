//! The wire format of Strata's topics on Zenoh (`docs/wire.md`). Pure.
//!
//! - Key: `strata/<robot_id>/<topic>` (topic names as in the catalogue: `pose`, `scan`, ...);
//!   the bridge's presence is the liveliness token `strata/<robot_id>/alive`.
//! - Encoding: `application/json;<type name>`, the type name being the message's versioned
//!   iceoryx2 name (`strata/PoseEstimate/v1`). A reader refuses a type name it does not know.
//! - Payload: the message as one JSON object (UTF-8), exactly as `strata topic echo` prints it:
//!   field names carry their units (`x_m`, `stamp_ns`), enumerations are their names
//!   (`"active"`), flags are booleans, bounded lists are arrays of their valid elements.

use serde::Serialize;

/// The first chunk of every Strata key.
pub const ROOT: &str = "strata";

/// Why a sample cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The encoding is not `application/json;strata/<Type>/vN`.
    #[error("encoding `{0}` is not a Strata encoding (application/json;strata/<Type>/vN)")]
    NotStrata(String),
    /// A type (or a version of it) this reader does not know: refused rather than misread.
    #[error("type `{0}` is unknown to this reader (another version?): refused")]
    UnknownType(String),
    /// The payload is not the JSON object its type promises.
    #[error("payload is not valid JSON for `{type_name}`: {message}")]
    BadPayload {
        /// The type it claimed to be.
        type_name: String,
        /// What was wrong.
        message: String,
    },
}

/// A robot id or topic usable as one key chunk: non-empty, no `/`, `*`, `$`, `?`, `#`.
pub fn valid_chunk(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// The key of `topic` of robot `robot_id`.
pub fn key(robot_id: &str, topic: &str) -> String {
    format!("{ROOT}/{robot_id}/{topic}")
}

/// The key a remote command of `kind` (`goal`, `cancel`, `estop`) is sent to, as a query.
pub fn command_key(robot_id: &str, kind: &str) -> String {
    format!("{ROOT}/{robot_id}/cmd/{kind}")
}

/// The robot's liveliness token.
pub fn alive_key(robot_id: &str) -> String {
    format!("{ROOT}/{robot_id}/alive")
}

/// The encoding string of a message of `type_name`.
pub fn encoding(type_name: &str) -> String {
    format!("application/json;{type_name}")
}

/// The message as its wire payload.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    // Strata's message types serialise without failing (no maps with non-string keys).
    serde_json::to_vec(msg).unwrap_or_default()
}

/// The type name an encoding string declares, if it is one of `known`.
pub fn check_type<'a>(encoding: &'a str, known: &[&str]) -> Result<&'a str, WireError> {
    let Some(type_name) = encoding
        .strip_prefix("application/json;")
        .filter(|t| t.starts_with("strata/"))
    else {
        return Err(WireError::NotStrata(encoding.to_string()));
    };
    if known.contains(&type_name) {
        Ok(type_name)
    } else {
        Err(WireError::UnknownType(type_name.to_string()))
    }
}

/// Decodes a payload of a known type into a JSON value (its fields as the type defines them).
pub fn decode(
    encoding: &str,
    payload: &[u8],
    known: &[&str],
) -> Result<serde_json::Value, WireError> {
    let type_name = check_type(encoding, known)?;
    let value: serde_json::Value =
        serde_json::from_slice(payload).map_err(|e| WireError::BadPayload {
            type_name: type_name.to_string(),
            message: e.to_string(),
        })?;
    if !value.is_object() {
        return Err(WireError::BadPayload {
            type_name: type_name.to_string(),
            message: "not a JSON object".into(),
        });
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::msg::{Pose2D, PoseEstimate};

    const KNOWN: &[&str] = &["strata/PoseEstimate/v1", "strata/Path/v2"];

    #[test]
    fn a_message_round_trips_with_its_type_in_the_encoding() {
        let msg = PoseEstimate {
            pose: Pose2D {
                x_m: 1.5,
                y_m: -2.0,
                theta_rad: 0.1,
            },
            ..Default::default()
        };
        let bytes = encode(&msg);
        let enc = encoding("strata/PoseEstimate/v1");
        assert_eq!(enc, "application/json;strata/PoseEstimate/v1");
        let v = decode(&enc, &bytes, KNOWN).unwrap();
        assert_eq!(v["pose"]["x_m"], 1.5);
        let back: PoseEstimate = serde_json::from_value(v).unwrap();
        assert_eq!(back, msg);
    }

    #[test]
    fn unknown_versions_foreign_encodings_and_bad_payloads_are_refused() {
        assert_eq!(
            check_type("application/json;strata/PoseEstimate/v9", KNOWN),
            Err(WireError::UnknownType("strata/PoseEstimate/v9".into()))
        );
        assert!(matches!(
            check_type("application/cbor", KNOWN),
            Err(WireError::NotStrata(_))
        ));
        assert!(matches!(
            decode("application/json;strata/Path/v2", b"[1,2]", KNOWN),
            Err(WireError::BadPayload { .. })
        ));
        assert!(matches!(
            decode("application/json;strata/Path/v2", b"{not json", KNOWN),
            Err(WireError::BadPayload { .. })
        ));
    }

    #[test]
    fn key_chunks_are_checked() {
        assert!(valid_chunk("r1") && valid_chunk("robot-7_b"));
        for bad in ["", "a/b", "r*", "r$1", "x?y", "a#b", &"x".repeat(65)] {
            assert!(!valid_chunk(bad), "{bad}");
        }
        assert_eq!(key("r1", "pose"), "strata/r1/pose");
        assert_eq!(alive_key("r1"), "strata/r1/alive");
    }
}
