use super::convert::{self, Frames, Stamps};
use super::msg::*;
use super::*;
use strata_interfaces::msg as strata;

fn stamps() -> Stamps {
    Stamps {
        start_unix_ns: 1_700_000_000_000_000_000,
    }
}

#[test]
fn a_header_is_its_cdr_bytes_after_the_encapsulation() {
    let h = Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "map".into(),
    };
    let bytes = encode(&h);
    assert_eq!(
        bytes,
        [
            0, 1, 0, 0, // CDR_LE
            1, 0, 0, 0, // sec
            2, 0, 0, 0, // nanosec
            4, 0, 0, 0, // string length with its NUL
            b'm', b'a', b'p', 0,
        ]
    );
    assert_eq!(decode::<Header>(&LASER_SCAN, &bytes), Ok(h));
}

#[test]
fn a_float64_after_a_string_aligns_to_8_from_the_body_start() {
    // Odometry: header (4 + 4 + 4 + "odom\0" = 17 bytes), child frame (4 + "base_link\0" = 14,
    // at 20: ends at 34), then the pose's first float64 at 40 (aligned to 8, not 36).
    let o = Odometry {
        header: Header {
            stamp: Time::default(),
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: 1.5,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(0.0),
            },
            covariance: Covariance6::default(),
        },
        twist: TwistWithCovariance::default(),
    };
    let bytes = encode(&o);
    let body = &bytes[4..];
    assert_eq!(&body[34..40], &[0u8; 6], "padding");
    assert_eq!(&body[40..48], &1.5f64.to_le_bytes());
    // pose 7 f64 + covariance 36 + twist 6 + covariance 36 = 85 float64 after offset 40.
    assert_eq!(body.len(), 40 + 85 * 8);
    assert_eq!(decode::<Odometry>(&ODOMETRY, &bytes), Ok(o));
}

#[test]
fn every_message_comes_back_as_it_went() {
    let scan = strata::LaserScan {
        header: strata::Header {
            stamp_ns: 2_500_000_000,
            seq: 7,
        },
        angle_min_rad: -1.5,
        angle_increment_rad: 0.5,
        range_min_m: 0.1,
        range_max_m: 8.0,
        ranges_m: strata_interfaces::Bounded::from_slice(&[1.0, 8.0, 9.5, f32::NAN, 2.0]).unwrap(),
    };
    let frames = Frames::with_prefix("");
    let ros = convert::laser_scan(&scan, &stamps(), &frames);
    let back: LaserScan = decode(&LASER_SCAN, &encode(&ros)).unwrap();
    assert_eq!(back.header.frame_id, "laser");
    assert_eq!(back.header.stamp.unix_ns(), 1_700_000_002_500_000_000);
    assert_eq!(back.angle_max, 0.5);
    assert_eq!(back.ranges[0], 1.0);
    assert_eq!(
        back.ranges[1],
        f32::INFINITY,
        "a beam at the range limit returned nothing"
    );
    assert_eq!(back.ranges[2], f32::INFINITY);
    assert!(back.ranges[3].is_nan());
    assert_eq!(back.ranges[4], 2.0);

    let odom = strata::Odometry {
        header: strata::Header {
            stamp_ns: 1_000,
            seq: 1,
        },
        pose: strata::Pose2D {
            x_m: 1.0,
            y_m: -2.0,
            theta_rad: 0.75,
        },
        twist: strata::Twist2D {
            v_mps: 0.4,
            omega_radps: -0.2,
        },
        distance_m: 3.0,
    };
    let ros = convert::odometry(&odom, &stamps(), &frames);
    let back: Odometry = decode(&ODOMETRY, &encode(&ros)).unwrap();
    assert_eq!(back, ros);
    assert!((back.pose.pose.orientation.yaw() - 0.75).abs() < 1e-12);
    assert_eq!(back.twist.twist.angular.z, -0.2);
    assert_eq!(back.child_frame_id, "base_link");

    let map_to_odom = strata::Pose2D {
        x_m: 0.1,
        y_m: 0.2,
        theta_rad: 0.05,
    };
    let tf = convert::tf(&odom, Some(&map_to_odom), &stamps(), &frames);
    let back: TfMessage = decode(&TF_MESSAGE, &encode(&tf)).unwrap();
    let chain: Vec<(&str, &str)> = back
        .transforms
        .iter()
        .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
        .collect();
    assert_eq!(chain, [("map", "odom"), ("odom", "base_link")]);
    assert_eq!(back.transforms[0].transform.translation.y, 0.2);
}

#[test]
fn the_planar_covariance_sits_on_x_y_and_yaw_with_the_rest_unknown() {
    let planar = [1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0];
    let c = convert::covariance6(&planar).0;
    assert_eq!((c[0], c[1], c[5]), (1.0, 2.0, 3.0));
    assert_eq!((c[6], c[7], c[11]), (2.0, 4.0, 5.0));
    assert_eq!((c[30], c[31], c[35]), (3.0, 5.0, 6.0));
    for k in [2, 3, 4] {
        assert_eq!(c[k * 6 + k], convert::UNKNOWN_VARIANCE);
    }
    for (i, row) in c.chunks(6).enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert_eq!(*v, c[j * 6 + i], "symmetric at ({i}, {j})");
        }
    }
}

#[test]
fn bad_payloads_are_refused_with_what_is_wrong() {
    let good = encode(&PoseStamped::default());
    assert_eq!(
        decode::<PoseStamped>(&POSE_STAMPED, &good[..2]),
        Err(Ros2Error::Short(2))
    );
    let mut big_endian = good.clone();
    big_endian[1] = 0;
    assert_eq!(
        decode::<PoseStamped>(&POSE_STAMPED, &big_endian),
        Err(Ros2Error::Encapsulation([0, 0]))
    );
    assert!(matches!(
        decode::<PoseStamped>(&POSE_STAMPED, &good[..good.len() - 8]),
        Err(Ros2Error::Body { .. })
    ));
    let mut long = good.clone();
    long.extend_from_slice(&[0; 8]);
    assert_eq!(
        decode::<PoseStamped>(&POSE_STAMPED, &long),
        Err(Ros2Error::Trailing(8))
    );
    let huge = vec![0u8; MAX_INBOUND_BYTES + 1];
    assert_eq!(
        decode::<PoseStamped>(&POSE_STAMPED, &huge),
        Err(Ros2Error::TooLarge(MAX_INBOUND_BYTES + 1))
    );
    // A sequence that claims four billion elements in a short payload.
    let mut claims = CDR_LE.to_vec();
    claims.extend_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        decode::<TfMessage>(&TF_MESSAGE, &claims),
        Err(Ros2Error::Body { .. })
    ));
}

#[test]
fn keys_and_tokens_are_rmw_zenohs() {
    assert_eq!(LASER_SCAN.dds_name(), "sensor_msgs::msg::dds_::LaserScan_");
    let ns = namespace("robot1").unwrap();
    assert_eq!(ns, "/robot1");
    let topic = fully_qualified(&ns, "scan").unwrap();
    assert_eq!(topic, "/robot1/scan");
    assert_eq!(
        topic_key(0, &topic, &LASER_SCAN),
        "0/robot1/scan/sensor_msgs::msg::dds_::LaserScan_/\
         RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
    );
    assert_eq!(topic_key_any_type(0, &topic), "0/robot1/scan/*/*");
    let node = NodeId {
        domain_id: 0,
        zid: "a1b2".into(),
        node_id: 0,
        namespace: ns,
        name: "strata_bridge".into(),
    };
    assert_eq!(
        node.token(),
        "@ros2_lv/0/a1b2/0/0/NN/%/%robot1/strata_bridge"
    );
    assert_eq!(
        node.entity_token(3, EntityKind::Publisher, &topic, &LASER_SCAN, Qos::SENSOR),
        "@ros2_lv/0/a1b2/0/3/MP/%/%robot1/strata_bridge/%robot1%scan/\
         sensor_msgs::msg::dds_::LaserScan_/\
         RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828/2::,5:,:,:,,"
    );
    assert_eq!(Qos::LATCHED.encode(), ":1:,1:,:,:,,");
    assert_eq!(namespace("/"), Ok("/".into()));
    assert!(namespace("robot 1").is_err());
    assert!(fully_qualified("/robot1", "1scan").is_err());
    assert!(fully_qualified("/robot1", "a//b").is_err());
}

#[test]
fn the_attachment_is_sequence_timestamp_and_gid() {
    let gid = gid(&[0xab; 16], 7);
    let a = attachment(5, 1_700_000_000_000_000_000, &gid);
    assert_eq!(&a[..8], &5i64.to_le_bytes());
    assert_eq!(a[16], 16);
    assert_eq!(&a[29..], &7u32.to_le_bytes());
    assert_eq!(
        parse_attachment(&a),
        Ok((5, 1_700_000_000_000_000_000, gid))
    );
    assert_eq!(parse_attachment(&a[..32]), Err(Ros2Error::Attachment(32)));
}

#[test]
fn a_yaw_comes_back_from_its_quaternion() {
    for yaw in [-3.1, -1.0, 0.0, 0.3, 1.6, 3.1] {
        assert!(
            (Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12,
            "{yaw}"
        );
    }
}

#[test]
fn rviz_goals_and_pose_estimates_become_checked_commands() {
    use crate::command::{self, Command};
    let frames = Frames::with_prefix("");
    let mut goal = PoseStamped {
        header: Header {
            stamp: Time::default(),
            frame_id: "map".into(),
        },
        pose: Pose {
            position: Point {
                x: 2.0,
                y: 1.0,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(1.0),
        },
    };
    let Command::Goal(g) = convert::goal_command(&goal, &frames, 3).unwrap() else {
        panic!("a goal")
    };
    assert_eq!((g.x_m, g.y_m, g.seq), (2.0, 1.0, 3));
    assert!((g.theta_rad.unwrap() - 1.0).abs() < 1e-12);

    goal.header.frame_id = "odom".into();
    assert!(convert::goal_command(&goal, &frames, 4)
        .unwrap_err()
        .contains("only poses in `map`"));
    goal.header.frame_id = String::new();
    goal.pose.orientation = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 0.0,
    };
    assert!(convert::goal_command(&goal, &frames, 5)
        .unwrap_err()
        .contains("not a rotation"));
    // A NaN position passes the conversion and is refused by the checks every command passes.
    goal.pose.orientation = Quaternion::from_yaw(0.0);
    goal.pose.position.x = f64::NAN;
    let c = convert::goal_command(&goal, &frames, 6).unwrap();
    assert!(command::validate(c).is_err());

    // RViz2's 2D Pose Estimate: variances 0.25 (x, y) and 0.0685 (yaw).
    let mut cov = [0.0; 36];
    (cov[0], cov[7], cov[35]) = (0.25, 0.25, 0.0685);
    let mut estimate = PoseWithCovarianceStamped {
        header: Header {
            stamp: Time::default(),
            frame_id: "map".into(),
        },
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: 1.0,
                    y: 2.0,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(-0.5),
            },
            covariance: Covariance6(cov),
        },
    };
    let c =
        command::validate(convert::initial_pose_command(&estimate, &frames, 1).unwrap()).unwrap();
    let Command::InitialPose(p) = c else {
        panic!("a pose")
    };
    assert!((p.sigma_xy() - 0.5).abs() < 1e-12);
    assert!((p.sigma_theta() - 0.0685f64.sqrt()).abs() < 1e-12);
    assert!((p.theta_rad + 0.5).abs() < 1e-12);
    estimate.pose.covariance.0[0] = -1.0;
    estimate.pose.covariance.0[7] = -1.0;
    let c = convert::initial_pose_command(&estimate, &frames, 2).unwrap();
    assert!(
        command::validate(c).is_err(),
        "a negative variance is refused"
    );
    estimate.pose.covariance = Covariance6::default();
    let Command::InitialPose(p) =
        command::validate(convert::initial_pose_command(&estimate, &frames, 3).unwrap()).unwrap()
    else {
        panic!("a pose")
    };
    assert_eq!(p.sigma_xy(), command::InitialPoseCommand::SIGMA_XY_M);
}

#[test]
fn grids_and_paths_carry_their_cells_and_headings() {
    let frames = Frames::with_prefix("r1/");
    let info = strata::GridInfo {
        width_cells: 3,
        height_cells: 2,
        resolution_m: 0.05,
        origin: strata::Pose2D {
            x_m: -1.0,
            y_m: 2.0,
            theta_rad: 0.0,
        },
        ..Default::default()
    };
    let cells = [0, 100, 255, 0, 0, 100];
    let grid = convert::occupancy_grid(&info, &cells, &stamps(), &frames);
    let back: OccupancyGrid = decode(&OCCUPANCY_GRID, &encode(&grid)).unwrap();
    assert_eq!(back.data, [0, 100, -1, 0, 0, 100]);
    assert_eq!((back.info.width, back.info.height), (3, 2));
    assert_eq!(back.info.origin.position.x, -1.0);
    assert_eq!(back.header.frame_id, "r1/map");

    let path = strata::Path {
        points: strata_interfaces::Bounded::from_slice(&[
            strata::Point2D { x_m: 0.0, y_m: 0.0 },
            strata::Point2D { x_m: 1.0, y_m: 1.0 },
            strata::Point2D { x_m: 1.0, y_m: 2.0 },
        ])
        .unwrap(),
        ..Default::default()
    };
    let ros = convert::plan(&path, &stamps(), &frames);
    let back: super::msg::Path = decode(&PATH, &encode(&ros)).unwrap();
    let yaws: Vec<f64> = back
        .poses
        .iter()
        .map(|p| p.pose.orientation.yaw())
        .collect();
    let q = std::f64::consts::FRAC_PI_4;
    assert!((yaws[0] - q).abs() < 1e-12, "towards the next point");
    assert!((yaws[1] - 2.0 * q).abs() < 1e-12);
    assert!(
        (yaws[2] - 2.0 * q).abs() < 1e-12,
        "the last as the one before it"
    );
    assert_eq!(back.poses[2].pose.position.y, 2.0);
}
