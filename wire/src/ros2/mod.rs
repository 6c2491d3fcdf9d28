//! ROS 2's dialect on Zenoh, as `rmw_zenoh` (the ROS 2 Jazzy release) speaks it: topic keys,
//! CDR payloads with their encapsulation header, the attachment every sample carries, and the
//! liveliness tokens ROS 2's graph is built from. Pure: no session, no clock; the bridge
//! declares what these functions name. `docs/ros2.md` has a worked example of each.

pub mod convert;
pub mod msg;

use serde::de::DeserializeOwned;
use serde::Serialize;

/// The CDR encapsulation header of a little-endian plain-CDR payload (`CDR_LE`).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The largest payload taken from a ROS 2 peer, bytes; larger ones are refused unread.
pub const MAX_INBOUND_BYTES: usize = 64 * 1024;

/// A ROS 2 message type: its name and its type hash (REP 2011's `RIHS01_…`, the SHA-256 of
/// its type description), both as the Jazzy message packages define them. `docs/ros2.md` says
/// how the hashes were computed; a process test recomputes them with `rosbags`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// `package/msg/Name`.
    pub name: &'static str,
    /// `RIHS01_` and 64 hex digits.
    pub hash: &'static str,
}

impl RosType {
    /// The DDS type name rmw_zenoh puts in keys: `package::msg::dds_::Name_`.
    pub fn dds_name(&self) -> String {
        let mut parts = self.name.split('/');
        let (package, kind, name) = (
            parts.next().unwrap_or(""),
            parts.next().unwrap_or(""),
            parts.next().unwrap_or(""),
        );
        format!("{package}::{kind}::dds_::{name}_")
    }
}

/// `sensor_msgs/msg/LaserScan`.
pub const LASER_SCAN: RosType = RosType {
    name: "sensor_msgs/msg/LaserScan",
    hash: "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
};
/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: RosType = RosType {
    name: "nav_msgs/msg/Odometry",
    hash: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
};
/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub const POSE_WITH_COVARIANCE_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PoseWithCovarianceStamped",
    hash: "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
};
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PoseStamped",
    hash: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
};
/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: RosType = RosType {
    name: "tf2_msgs/msg/TFMessage",
    hash: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
};

/// `nav_msgs/msg/OccupancyGrid`.
pub const OCCUPANCY_GRID: RosType = RosType {
    name: "nav_msgs/msg/OccupancyGrid",
    hash: "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
};
/// `nav_msgs/msg/Path`.
pub const PATH: RosType = RosType {
    name: "nav_msgs/msg/Path",
    hash: "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
};

/// Every type this module encodes or decodes.
pub const TYPES: [RosType; 7] = [
    LASER_SCAN,
    ODOMETRY,
    POSE_WITH_COVARIANCE_STAMPED,
    POSE_STAMPED,
    TF_MESSAGE,
    OCCUPANCY_GRID,
    PATH,
];

/// Why a ROS 2 payload or name was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Ros2Error {
    /// Shorter than the encapsulation header.
    #[error("payload of {0} bytes: shorter than the 4-byte CDR encapsulation header")]
    Short(usize),
    /// Larger than [`MAX_INBOUND_BYTES`].
    #[error("payload of {0} bytes: over the {MAX_INBOUND_BYTES}-byte limit")]
    TooLarge(usize),
    /// Not little-endian plain CDR.
    #[error("encapsulation {0:02x?}: only little-endian plain CDR (00 01) is taken")]
    Encapsulation([u8; 2]),
    /// The CDR body does not decode as the type.
    #[error("CDR body does not decode as {ty}: {why}")]
    Body {
        /// The type expected.
        ty: &'static str,
        /// What the decoder said.
        why: String,
    },
    /// Bytes left over after the message.
    #[error("{0} bytes left over after the message")]
    Trailing(usize),
    /// A name ROS 2 would not take.
    #[error("`{0}`: a ROS 2 name is `/`-separated tokens of letters, digits and `_`, not starting with a digit")]
    Name(String),
    /// An attachment that is not rmw_zenoh's.
    #[error("attachment of {0} bytes: rmw_zenoh's is 33 (sequence, timestamp, 16-byte gid)")]
    Attachment(usize),
}

/// `msg` as a ROS 2 payload: the encapsulation header, then its CDR body.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = CDR_LE.to_vec();
    // Serializing into a Vec fails only for types CDR cannot carry (maps, unsized
    // sequences): none of this module's.
    if let Ok(body) = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg) {
        out.extend_from_slice(&body);
    }
    out
}

/// A ROS 2 payload of type `ty` as `T`: the header checked (little-endian plain CDR), the
/// size bounded, the body decoded and nothing left over but alignment padding.
pub fn decode<T: DeserializeOwned>(ty: &RosType, payload: &[u8]) -> Result<T, Ros2Error> {
    if payload.len() > MAX_INBOUND_BYTES {
        return Err(Ros2Error::TooLarge(payload.len()));
    }
    if payload.len() < 4 {
        return Err(Ros2Error::Short(payload.len()));
    }
    if payload[..2] != CDR_LE[..2] {
        return Err(Ros2Error::Encapsulation([payload[0], payload[1]]));
    }
    let body = &payload[4..];
    let (msg, used) =
        cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body).map_err(|e| {
            Ros2Error::Body {
                ty: ty.name,
                why: e.to_string(),
            }
        })?;
    // A writer may pad the end to a multiple of 4 (the encapsulation options say how much).
    let left = body.len() - used;
    if left > 3 {
        return Err(Ros2Error::Trailing(left));
    }
    Ok(msg)
}

/// Whether `name` is a valid ROS 2 name token sequence (`robot1`, `global_costmap/costmap`).
fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.split('/').all(|t| {
            !t.is_empty()
                && !t.starts_with(|c: char| c.is_ascii_digit())
                && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

/// A namespace as ROS 2 writes it: `/` or `/a/b`. Refuses what ROS 2 would not take.
pub fn namespace(ns: &str) -> Result<String, Ros2Error> {
    let inner = ns.trim_matches('/');
    if inner.is_empty() {
        return Ok("/".into());
    }
    if !valid_name(inner) {
        return Err(Ros2Error::Name(ns.into()));
    }
    Ok(format!("/{inner}"))
}

/// The fully qualified name of the relative topic `topic` in the namespace `ns` (as
/// [`namespace`] returns it): `/robot1` and `scan` give `/robot1/scan`.
pub fn fully_qualified(ns: &str, topic: &str) -> Result<String, Ros2Error> {
    let t = topic.trim_start_matches('/');
    if !valid_name(t) {
        return Err(Ros2Error::Name(topic.into()));
    }
    Ok(if ns == "/" {
        format!("/{t}")
    } else {
        format!("{ns}/{t}")
    })
}

/// The key a topic's samples are put on:
/// `<domain_id>/<fully qualified topic without its leading />/<DDS type>/<type hash>`.
pub fn topic_key(domain_id: u32, fq_topic: &str, ty: &RosType) -> String {
    format!(
        "{domain_id}/{}/{}/{}",
        fq_topic.trim_start_matches('/'),
        ty.dds_name(),
        ty.hash
    )
}

/// The key that matches every sample of `fq_topic` whatever its type and hash (to see, and
/// count, a peer that publishes the wrong type).
pub fn topic_key_any_type(domain_id: u32, fq_topic: &str) -> String {
    format!("{domain_id}/{}/*/*", fq_topic.trim_start_matches('/'))
}

/// A name inside a liveliness key: `/` becomes `%` (so that a name is one key chunk), and
/// the empty name is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        return "%".into();
    }
    name.replace('/', "%")
}

/// The QoS of a publisher or subscription, as the liveliness token states it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (else best effort).
    pub reliable: bool,
    /// Transient local (else volatile): late joiners get the last sample.
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// Sensor data: best effort, volatile, keep last 5 (ROS 2's `SensorDataQoS`).
    pub const SENSOR: Qos = Qos {
        reliable: false,
        transient_local: false,
        depth: 5,
    };
    /// ROS 2's default: reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos {
        reliable: true,
        transient_local: false,
        depth: 10,
    };
    /// Latched state (maps, `tf_static`): reliable, transient local, keep last 1.
    pub const LATCHED: Qos = Qos {
        reliable: true,
        transient_local: true,
        depth: 1,
    };

    /// rmw_zenoh's QoS chunk:
    /// `<reliability>:<durability>:<history>,<depth>:<deadline>:<lifespan>:<liveliness>`, the
    /// enum values of `rmw/types.h` (reliable 1, best effort 2; transient local 1, volatile 2;
    /// keep last 1), a default left empty; deadline, lifespan and liveliness are ROS 2's
    /// defaults (infinite, automatic), so empty.
    pub fn encode(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        format!("{reliability}:{durability}:,{}:,:,:,,", self.depth)
    }
}

/// What a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node (`NN`).
    Node,
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl EntityKind {
    /// The token's two letters.
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
        }
    }
}

/// The node a robot's ROS 2 entities belong to, as its liveliness tokens name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeId {
    /// The ROS 2 domain.
    pub domain_id: u32,
    /// The Zenoh session id (lower-case hex, as Zenoh prints it).
    pub zid: String,
    /// The node's number within the session.
    pub node_id: u32,
    /// Its namespace (`/robot1`).
    pub namespace: String,
    /// Its name.
    pub name: String,
}

impl NodeId {
    /// The node's own token:
    /// `@ros2_lv/<domain>/<zid>/<node>/<node>/NN/<enclave>/<namespace>/<name>`.
    pub fn token(&self) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{}/NN/%/{}/{}",
            self.domain_id,
            self.zid,
            self.node_id,
            self.node_id,
            self.mangled_namespace(),
            mangle(&self.name)
        )
    }

    /// A publisher's or subscription's token: the node's chunks with the entity's id and
    /// kind, then `<topic>/<DDS type>/<type hash>/<qos>`.
    pub fn entity_token(
        &self,
        entity_id: u32,
        kind: EntityKind,
        fq_topic: &str,
        ty: &RosType,
        qos: Qos,
    ) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{}/%/{}/{}/{}/{}/{}/{}",
            self.domain_id,
            self.zid,
            self.node_id,
            kind.code(),
            self.mangled_namespace(),
            mangle(&self.name),
            mangle(fq_topic),
            ty.dds_name(),
            ty.hash,
            qos.encode()
        )
    }

    fn mangled_namespace(&self) -> String {
        if self.namespace == "/" {
            "%".into()
        } else {
            mangle(&self.namespace)
        }
    }
}

/// The attachment rmw_zenoh puts on every sample, in zenoh-ext's serialization: the sequence
/// number and the source timestamp (Unix ns) as little-endian `i64`, then the publisher's
/// 16-byte gid as a sequence (its length, 16, as one LEB128 byte, then the bytes).
pub fn attachment(sequence: i64, source_timestamp_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut out = [0u8; 33];
    out[..8].copy_from_slice(&sequence.to_le_bytes());
    out[8..16].copy_from_slice(&source_timestamp_ns.to_le_bytes());
    out[16] = 16;
    out[17..].copy_from_slice(gid);
    out
}

/// The sequence number, source timestamp and gid of an rmw_zenoh attachment.
pub fn parse_attachment(bytes: &[u8]) -> Result<(i64, i64, [u8; 16]), Ros2Error> {
    if bytes.len() != 33 || bytes[16] != 16 {
        return Err(Ros2Error::Attachment(bytes.len()));
    }
    let word = |r: std::ops::Range<usize>| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[r]);
        i64::from_le_bytes(b)
    };
    let mut gid = [0u8; 16];
    gid.copy_from_slice(&bytes[17..]);
    Ok((word(0..8), word(8..16), gid))
}

/// A publisher's gid: 16 bytes from the session id and the entity id, so that every
/// publisher of a session has its own.
pub fn gid(zid: &[u8], entity_id: u32) -> [u8; 16] {
    let mut g = [0u8; 16];
    for (i, b) in zid.iter().take(12).enumerate() {
        g[i] = *b;
    }
    g[12..].copy_from_slice(&entity_id.to_le_bytes());
    g
}

#[cfg(test)]
mod tests;
