//! `strata-wire`: what the robot's bridge and everything that talks to it off the robot (the
//! viewer, `strata topic --remote`, recordings) must agree on.
//!
//! - this module: the wire format of Strata's topics on Zenoh (`docs/wire.md`), pure;
//! - [`command`]: remote commands (goal, cancel, estop, initial pose): parsing, validation,
//!   replies, pure;
//! - [`scene`]: Strata messages as Foxglove's own schemas, for the viewer and for recordings
//!   (pure);
//! - [`ros2`]: ROS 2's dialect on Zenoh as rmw_zenoh speaks it (keys, CDR, attachments,
//!   liveliness tokens) and Strata's messages as ROS 2's (pure);
//! - [`session`]: a Zenoh session's configuration, sending a command, closing within a bound
//!   (the one module that does IO).
//!
//! The format:
//! - Key: `strata/<robot_id>/<topic>` (topic names as in the catalogue: `pose`, `scan`, ...);
//!   the bridge's presence is the liveliness token `strata/<robot_id>/alive`.
//! - Encoding: `application/json;<type name>`, the type name being the message's versioned
//!   iceoryx2 name (`strata/PoseEstimate/v2`). A reader refuses a type name it does not know.
//! - Payload: the message as one JSON object (UTF-8), exactly as `strata topic echo` prints it:
//!   field names carry their units (`x_m`, `stamp_ns`), enumerations are their names
//!   (`"active"`), flags are booleans, bounded lists are arrays of their valid elements.

#![warn(missing_docs)]

pub mod command;
pub mod ros2;
pub mod scene;
pub mod session;

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use strata_interfaces::msg::{GridInfo, ImageInfo};

/// The largest attachment read, bytes; a longer one is ignored (and said so).
pub const MAX_ATTACHMENT_BYTES: usize = 256;

/// What a sender attaches to a command query: its Zenoh session id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attachment {
    /// The sending session's Zenoh id (`Session::zid`), in hex.
    pub zid: String,
}

impl Attachment {
    /// The attachment a session sends.
    pub fn of(session: &zenoh::Session) -> Vec<u8> {
        serde_json::to_vec(&Attachment {
            zid: session.zid().to_string(),
        })
        .unwrap_or_default()
    }

    /// Reads an attachment; `Err` says what is wrong with it.
    pub fn parse(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() > MAX_ATTACHMENT_BYTES {
            return Err(format!(
                "attachment of {} bytes, at most {MAX_ATTACHMENT_BYTES}",
                bytes.len()
            ));
        }
        let a: Attachment =
            serde_json::from_slice(bytes).map_err(|e| format!("unreadable attachment: {e}"))?;
        if a.zid.is_empty() || a.zid.len() > 32 || !a.zid.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err("attachment zid must be 1 to 32 hex digits".into());
        }
        Ok(a)
    }
}

/// Where one command came from, as logged and put in its reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Origin {
    /// The Zenoh session id the sender declared (none: no readable attachment).
    pub zid: Option<String>,
    /// Whether that session is one of the bridge's direct peers (false through a router).
    pub direct_peer: bool,
    /// Who could have sent it, by the bridge's authentication and access-control settings.
    pub user: String,
}

/// The first chunk of every Strata key.
pub const ROOT: &str = "strata";

/// The key chunk of the robot's description (`strata/<robot_id>/robot`), put once, latched.
pub const ROBOT_TOPIC: &str = "robot";

/// The wire type of the robot's description: the manifest's `[robot]` table as JSON.
pub const ROBOT_TYPE: &str = "strata/RobotDescription/v1";

/// The wire type of the `map` topic: the `map` slice topic's [`GridInfo`] header and its cells.
pub const MAP_TYPE: &str = "strata/Map/v1";

/// The wire form of the `map` slice topic: `{"info": GridInfo, "cells_base64": "..."}`, the
/// cells row-major from row 0 (the row at `info.origin`), one byte each (0 free, 100 occupied,
/// 255 unknown), base64 (RFC 4648 standard alphabet, padded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapMessage {
    /// The grid's size, resolution and origin.
    pub info: GridInfo,
    /// The cells, base64.
    pub cells_base64: String,
}

/// The `map` topic's payload.
pub fn encode_map(info: &GridInfo, cells: &[u8]) -> Vec<u8> {
    encode(&MapMessage {
        info: *info,
        cells_base64: base64::engine::general_purpose::STANDARD.encode(cells),
    })
}

/// Reads a `map` payload (already decoded as JSON) into its header and cells, checking that the
/// cells are as many as the header says and no more than a grid may have.
pub fn decode_map(value: serde_json::Value) -> Result<(GridInfo, Vec<u8>), WireError> {
    let bad = |message: String| WireError::BadPayload {
        type_name: MAP_TYPE.to_string(),
        message,
    };
    let msg: MapMessage = serde_json::from_value(value).map_err(|e| bad(e.to_string()))?;
    let (w, h) = (msg.info.width_cells, msg.info.height_cells);
    strata_core::grid::check_size(f64::from(w), f64::from(h)).map_err(bad)?;
    if !(msg.info.resolution_m.is_finite() && msg.info.resolution_m > 0.0) {
        return Err(bad("resolution_m must be positive".into()));
    }
    let cells = base64::engine::general_purpose::STANDARD
        .decode(msg.cells_base64.as_bytes())
        .map_err(|e| bad(format!("cells_base64: {e}")))?;
    if cells.len() != w as usize * h as usize {
        return Err(bad(format!("{} cells for a {w} × {h} grid", cells.len())));
    }
    Ok((msg.info, cells))
}

/// The wire type of the `image` topic: the `image` slice topic's [`ImageInfo`] header and its
/// bytes.
pub const IMAGE_TYPE: &str = "strata/Image/v1";

/// The wire form of the `image` slice topic: `{"info": ImageInfo, "data_base64": "..."}`, the
/// rows top to bottom, `info.step_bytes` each, base64 (standard alphabet, padded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageMessage {
    /// Size and encoding.
    pub info: ImageInfo,
    /// The bytes, base64.
    pub data_base64: String,
}

/// An `image` sample's wire payload.
pub fn encode_image(info: &ImageInfo, data: &[u8]) -> Vec<u8> {
    encode(&ImageMessage {
        info: *info,
        data_base64: base64::engine::general_purpose::STANDARD.encode(data),
    })
}

/// Reads an `image` payload (already decoded as JSON) into its header and bytes, checking the
/// encoding, that a row holds its pixels and that the bytes are the rows the header says.
pub fn decode_image(value: serde_json::Value) -> Result<(ImageInfo, Vec<u8>), WireError> {
    let bad = |message: String| WireError::BadPayload {
        type_name: IMAGE_TYPE.to_string(),
        message,
    };
    let msg: ImageMessage = serde_json::from_value(value).map_err(|e| bad(e.to_string()))?;
    let info = msg.info;
    let encoding = info.encoding.as_str().unwrap_or("");
    let Some(bpp) = ImageInfo::bytes_per_pixel(encoding) else {
        return Err(bad(format!(
            "unknown encoding `{encoding}` (mono8, rgb8, bgr8, rgba8, bgra8)"
        )));
    };
    if u64::from(info.step_bytes) < u64::from(info.width_px) * u64::from(bpp) {
        return Err(bad(format!(
            "step_bytes {} is shorter than a row of {} {encoding} pixels",
            info.step_bytes, info.width_px
        )));
    }
    let data = base64::engine::general_purpose::STANDARD
        .decode(msg.data_base64.as_bytes())
        .map_err(|e| bad(format!("data_base64: {e}")))?;
    let want = u64::from(info.step_bytes) * u64::from(info.height_px);
    if data.len() as u64 != want {
        return Err(bad(format!(
            "{} bytes for {} rows of {} bytes",
            data.len(),
            info.height_px,
            info.step_bytes
        )));
    }
    Ok((info, data))
}

/// Every type name a Strata reader of this version knows: the catalogue's, and the map's.
pub fn known_types() -> Vec<&'static str> {
    let mut known: Vec<&'static str> = strata_interfaces::catalogue::topics()
        .iter()
        .map(|t| t.type_name)
        .collect();
    known.extend([MAP_TYPE, IMAGE_TYPE, ROBOT_TYPE]);
    known
}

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

    const KNOWN: &[&str] = &["strata/PoseEstimate/v2", "strata/Path/v2"];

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
        let enc = encoding("strata/PoseEstimate/v2");
        assert_eq!(enc, "application/json;strata/PoseEstimate/v2");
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
    fn a_map_round_trips_and_a_map_that_lies_about_its_size_is_refused() {
        let info = GridInfo {
            width_cells: 3,
            height_cells: 2,
            resolution_m: 0.5,
            ..Default::default()
        };
        let cells = [0, 100, 255, 0, 0, 100];
        let bytes = encode_map(&info, &cells);
        let v = decode(&encoding(MAP_TYPE), &bytes, &known_types()).unwrap();
        assert_eq!(decode_map(v.clone()).unwrap(), (info, cells.to_vec()));

        let mut short = v.clone();
        short["info"]["width_cells"] = 4.into();
        assert!(decode_map(short)
            .unwrap_err()
            .to_string()
            .contains("6 cells for a 4 × 2"));
        let mut huge = v.clone();
        huge["info"]["width_cells"] = 100_000.into();
        huge["info"]["height_cells"] = 100_000.into();
        assert!(decode_map(huge).is_err());
        let mut garbled = v;
        garbled["cells_base64"] = "***".into();
        assert!(decode_map(garbled)
            .unwrap_err()
            .to_string()
            .contains("cells_base64"));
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

    #[test]
    fn an_image_goes_over_the_wire_and_bad_ones_are_refused_by_name() {
        let info = ImageInfo {
            width_px: 3,
            height_px: 2,
            step_bytes: 10,
            encoding: strata_interfaces::Name::new("rgb8").unwrap(),
            ..Default::default()
        };
        let data: Vec<u8> = (0..20).collect();
        let value: serde_json::Value = serde_json::from_slice(&encode_image(&info, &data)).unwrap();
        assert_eq!(decode_image(value.clone()), Ok((info, data.clone())));
        let refused = |info: ImageInfo, data: &[u8], want: &str| {
            let v: serde_json::Value = serde_json::from_slice(&encode_image(&info, data)).unwrap();
            let e = decode_image(v).unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
        };
        refused(info, &data[..19], "19 bytes for 2 rows of 10 bytes");
        let narrow = ImageInfo {
            step_bytes: 8,
            ..info
        };
        refused(narrow, &data[..16], "shorter than a row");
        let odd = ImageInfo {
            encoding: strata_interfaces::Name::new("yuv422").unwrap(),
            ..info
        };
        refused(odd, &data, "unknown encoding `yuv422`");
    }

    #[test]
    fn attachments_are_read_strictly() {
        assert_eq!(Attachment::parse(br#"{"zid":"a1b2"}"#).unwrap().zid, "a1b2");
        for bad in [
            &br#"{"zid":""}"#[..],
            br#"{"zid":"not hex"}"#,
            br#"{"zid":"a1","user":"x"}"#,
            b"\xff\xfe",
            &[b' '; 300],
        ] {
            assert!(Attachment::parse(bad).is_err(), "{bad:?}");
        }
    }
}
