//! Strata's messages as ROS 2's: stamps on the Unix epoch, REP 105's frames, REP 117's
//! no-return beams, and the planar covariances inside ROS 2's 6×6 ones.

use strata_interfaces::msg as strata;

use super::msg::{
    Covariance6, Header, LaserScan, MapMetaData, OccupancyGrid, Odometry, Path, Point, Pose,
    PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, TfMessage, Time,
    Transform, TransformStamped, Twist, TwistWithCovariance, Vector3,
};

/// The variance given to what a planar robot does not estimate (z, roll, pitch): large, so
/// that a ROS 2 consumer fusing the pose does not trust it.
pub const UNKNOWN_VARIANCE: f64 = 1e6;

/// Odometry's stated standard deviations (motion control publishes none): 5 cm and 0.05 rad
/// in the pose, 0.05 m/s and 0.05 rad/s in the twist.
pub const ODOM_SIGMA: (f64, f64) = (0.05, 0.05);

/// REP 105's frame ids as one robot names them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    /// The map frame.
    pub map: String,
    /// The odometry frame.
    pub odom: String,
    /// The robot's body.
    pub base_link: String,
    /// The laser.
    pub laser: String,
}

impl Frames {
    /// `map`, `odom`, `base_link` and `laser`, each after `prefix` (empty: none).
    pub fn with_prefix(prefix: &str) -> Self {
        let f = |name: &str| format!("{prefix}{name}");
        Self {
            map: f("map"),
            odom: f("odom"),
            base_link: f("base_link"),
            laser: f("laser"),
        }
    }
}

/// Maps deployment time onto the Unix epoch: the deployment's start in Unix time plus the
/// deployment time of the stamp (so at a time scale other than 1 stamps run faster than the
/// wall clock, as the deployment does).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamps {
    /// The deployment's start (deployment time 0), Unix nanoseconds.
    pub start_unix_ns: u64,
}

impl Stamps {
    /// The ROS 2 time of deployment time `stamp_ns`.
    pub fn time(&self, stamp_ns: u64) -> Time {
        Time::from_unix_ns(self.start_unix_ns.saturating_add(stamp_ns))
    }

    /// A header at deployment time `stamp_ns` in `frame`.
    pub fn header(&self, stamp_ns: u64, frame: &str) -> Header {
        Header {
            stamp: self.time(stamp_ns),
            frame_id: frame.into(),
        }
    }
}

fn pose(p: &strata::Pose2D) -> Pose {
    Pose {
        position: Point {
            x: p.x_m,
            y: p.y_m,
            z: 0.0,
        },
        orientation: Quaternion::from_yaw(p.theta_rad),
    }
}

/// A planar (x, y, θ) covariance, row-major 3×3, in the 6×6 over (x, y, z, roll, pitch,
/// yaw): its terms where x, y and yaw meet, [`UNKNOWN_VARIANCE`] on z, roll and pitch.
pub fn covariance6(planar: &[f64; 9]) -> Covariance6 {
    const AXES: [usize; 3] = [0, 1, 5];
    let mut c = [0.0; 36];
    for (i, &r) in AXES.iter().enumerate() {
        for (j, &col) in AXES.iter().enumerate() {
            c[r * 6 + col] = planar[i * 3 + j];
        }
    }
    for k in [2, 3, 4] {
        c[k * 6 + k] = UNKNOWN_VARIANCE;
    }
    Covariance6(c)
}

/// A scan in the laser frame. A beam that returned nothing (Strata: at or beyond the
/// range limit) is `+inf`, as REP 117 asks; a non-finite one stays as it was.
pub fn laser_scan(scan: &strata::LaserScan, stamps: &Stamps, frames: &Frames) -> LaserScan {
    let ranges: Vec<f32> = scan
        .ranges_m
        .as_slice()
        .unwrap_or(&[])
        .iter()
        .map(|&r| {
            if r.is_finite() && r >= scan.range_max_m {
                f32::INFINITY
            } else {
                r
            }
        })
        .collect();
    let n = ranges.len().max(1) as f32;
    LaserScan {
        header: stamps.header(scan.header.stamp_ns, &frames.laser),
        angle_min: scan.angle_min_rad,
        angle_max: scan.angle_min_rad + (n - 1.0) * scan.angle_increment_rad,
        angle_increment: scan.angle_increment_rad,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: scan.range_min_m,
        range_max: scan.range_max_m,
        ranges,
        intensities: Vec::new(),
    }
}

/// Wheel odometry: the pose in `odom`, the body twist in `base_link`, with the stated
/// [`ODOM_SIGMA`] covariances.
pub fn odometry(o: &strata::Odometry, stamps: &Stamps, frames: &Frames) -> Odometry {
    let (sigma_pose, sigma_twist) = ODOM_SIGMA;
    let planar = |s: f64| [s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, s * s];
    Odometry {
        header: stamps.header(o.header.stamp_ns, &frames.odom),
        child_frame_id: frames.base_link.clone(),
        pose: PoseWithCovariance {
            pose: pose(&o.pose),
            covariance: covariance6(&planar(sigma_pose)),
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 {
                    x: o.twist.v_mps,
                    y: 0.0,
                    z: 0.0,
                },
                angular: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: o.twist.omega_radps,
                },
            },
            covariance: covariance6(&planar(sigma_twist)),
        },
    }
}

/// The localizer's pose in `map`, as AMCL publishes it (`amcl_pose`).
pub fn pose_estimate(
    p: &strata::PoseEstimate,
    stamps: &Stamps,
    frames: &Frames,
) -> PoseWithCovarianceStamped {
    PoseWithCovarianceStamped {
        header: stamps.header(p.header.stamp_ns, &frames.map),
        pose: PoseWithCovariance {
            pose: pose(&p.pose),
            covariance: covariance6(&p.covariance),
        },
    }
}

fn transform(
    stamps: &Stamps,
    stamp_ns: u64,
    parent: &str,
    child: &str,
    p: &strata::Pose2D,
) -> TransformStamped {
    TransformStamped {
        header: stamps.header(stamp_ns, parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: p.x_m,
                y: p.y_m,
                z: 0.0,
            },
            rotation: Quaternion::from_yaw(p.theta_rad),
        },
    }
}

/// `tf`: `odom → base_link` from the odometry and, once the localizer has published one,
/// `map → odom` from its correction (never rebuilt from `pose` and `odom`), stamped with the
/// odometry's time.
pub fn tf(
    o: &strata::Odometry,
    map_to_odom: Option<&strata::Pose2D>,
    stamps: &Stamps,
    frames: &Frames,
) -> TfMessage {
    let stamp = o.header.stamp_ns;
    let mut transforms = Vec::with_capacity(2);
    if let Some(c) = map_to_odom {
        transforms.push(transform(stamps, stamp, &frames.map, &frames.odom, c));
    }
    transforms.push(transform(
        stamps,
        stamp,
        &frames.odom,
        &frames.base_link,
        &o.pose,
    ));
    TfMessage { transforms }
}

/// `tf_static`: `base_link → laser`, the laser's mount.
pub fn tf_static(mount: &strata::Pose2D, stamps: &Stamps, frames: &Frames) -> TfMessage {
    TfMessage {
        transforms: vec![transform(
            stamps,
            0,
            &frames.base_link,
            &frames.laser,
            mount,
        )],
    }
}

/// A Strata grid (the `map` slice topic: the planner's map, laser marks included) as an
/// occupancy grid in `map`: free 0, occupied 100, unknown -1; cells row-major from (0, 0), as
/// both lay them out.
pub fn occupancy_grid(
    info: &strata::GridInfo,
    cells: &[u8],
    stamps: &Stamps,
    frames: &Frames,
) -> OccupancyGrid {
    let data = cells
        .iter()
        .map(|&c| match c {
            strata::GridInfo::FREE => 0,
            strata::GridInfo::UNKNOWN => -1,
            c => i8::try_from(c.min(100)).unwrap_or(100),
        })
        .collect();
    OccupancyGrid {
        header: stamps.header(info.header.stamp_ns, &frames.map),
        info: MapMetaData {
            map_load_time: stamps.time(info.header.stamp_ns),
            resolution: info.resolution_m as f32,
            width: info.width_cells,
            height: info.height_cells,
            origin: pose(&info.origin),
        },
        data,
    }
}

fn path_of(points: impl Iterator<Item = strata::Pose2D>, header: &Header) -> Path {
    Path {
        header: header.clone(),
        poses: points
            .map(|p| PoseStamped {
                header: header.clone(),
                pose: pose(&p),
            })
            .collect(),
    }
}

/// The planner's path (`plan`), in `map`: each point heading for the next (the last one as
/// the one before it).
pub fn plan(p: &strata::Path, stamps: &Stamps, frames: &Frames) -> Path {
    let points = p.points.as_slice().unwrap_or(&[]);
    let heading = |i: usize| {
        let (a, b) = match (points.get(i), points.get(i + 1)) {
            (Some(a), Some(b)) => (a, b),
            _ if i > 0 => (&points[i - 1], &points[i]),
            _ => return 0.0,
        };
        (b.y_m - a.y_m).atan2(b.x_m - a.x_m)
    };
    let header = stamps.header(p.header.stamp_ns, &frames.map);
    path_of(
        points.iter().enumerate().map(|(i, q)| strata::Pose2D {
            x_m: q.x_m,
            y_m: q.y_m,
            theta_rad: heading(i),
        }),
        &header,
    )
}

/// The trajectory behaviors chose (`local_plan`), in `map`.
pub fn local_plan(t: &strata::LocalTrajectory, stamps: &Stamps, frames: &Frames) -> Path {
    let header = stamps.header(t.header.stamp_ns, &frames.map);
    path_of(t.poses.as_slice().unwrap_or(&[]).iter().copied(), &header)
}

/// The heading of a planar orientation: refused when the quaternion is not finite or has no
/// length; normalized otherwise (a sender's rounding is not an error).
pub fn yaw_of(q: &Quaternion) -> Result<f64, String> {
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !norm.is_finite() || norm < 1e-6 {
        return Err(format!(
            "orientation ({}, {}, {}, {}) is not a rotation",
            q.x, q.y, q.z, q.w
        ));
    }
    let n = |v: f64| v / norm;
    Ok(Quaternion {
        x: n(q.x),
        y: n(q.y),
        z: n(q.z),
        w: n(q.w),
    }
    .yaw())
}

/// A header's frame must be the map's (an empty one is taken as the map's, as RViz2 leaves it
/// to its fixed frame).
fn in_map(header: &Header, frames: &Frames) -> Result<(), String> {
    if header.frame_id.is_empty() || header.frame_id == frames.map {
        Ok(())
    } else {
        Err(format!(
            "frame `{}`: only poses in `{}` are taken",
            header.frame_id, frames.map
        ))
    }
}

/// RViz2's *2D Goal Pose* (`geometry_msgs/msg/PoseStamped` on `goal_pose`) as the remote goal
/// command it stands for, to be validated and carried out like any other.
pub fn goal_command(
    msg: &super::msg::PoseStamped,
    frames: &Frames,
    seq: u64,
) -> Result<crate::command::Command, String> {
    in_map(&msg.header, frames)?;
    Ok(crate::command::Command::Goal(crate::command::GoalCommand {
        seq,
        sender: "ros2:goal_pose".into(),
        x_m: msg.pose.position.x,
        y_m: msg.pose.position.y,
        theta_rad: Some(yaw_of(&msg.pose.orientation)?),
        tolerance_m: None,
    }))
}

/// RViz2's *2D Pose Estimate* (`geometry_msgs/msg/PoseWithCovarianceStamped` on
/// `initialpose`) as an initial-pose command: the spreads from the covariance's x, y and yaw
/// variances (none given, all zero: the command's defaults).
pub fn initial_pose_command(
    msg: &PoseWithCovarianceStamped,
    frames: &Frames,
    seq: u64,
) -> Result<crate::command::Command, String> {
    in_map(&msg.header, frames)?;
    let c = &msg.pose.covariance.0;
    let (var_xy, var_yaw) = (0.5 * (c[0] + c[7]), c[35]);
    // None given (0): the command's defaults; negative or NaN: a spread its checks refuse.
    let sigma = |v: f64| {
        if v == 0.0 {
            None
        } else if v > 0.0 {
            Some(v.sqrt())
        } else {
            Some(f64::NAN)
        }
    };
    let p = &msg.pose.pose;
    Ok(crate::command::Command::InitialPose(
        crate::command::InitialPoseCommand {
            seq,
            sender: "ros2:initialpose".into(),
            x_m: p.position.x,
            y_m: p.position.y,
            theta_rad: yaw_of(&p.orientation)?,
            sigma_xy_m: sigma(var_xy),
            sigma_theta_rad: sigma(var_yaw),
        },
    ))
}
