use proptest::prelude::*;

use crate::catalogue::{self, TopicKind, TOPIC_NAMES};
use crate::fields::{Bounded, EnumField, Flag, IntEnum, Name};
use crate::msg::*;

#[track_caller]
fn check_json_round_trip<T>(value: &T)
where
    T: serde::Serialize + for<'de> serde::Deserialize<'de> + PartialEq + core::fmt::Debug,
{
    let text = serde_json::to_string(value).expect("serializes");
    let back: T = serde_json::from_str(&text).expect("deserializes");
    assert_eq!(&back, value, "json: {text}");
}

#[test]
fn messages_round_trip_through_json() {
    let mut scan = LaserScan {
        angle_min_rad: -1.5,
        angle_increment_rad: 0.01,
        range_max_m: 8.0,
        ..Default::default()
    };
    scan.ranges_m.set(&[1.0, 2.5, 8.0]).unwrap();
    check_json_round_trip(&scan);

    let mut path = Path {
        goal_id: 3,
        plan_id: 7,
        failure: EnumField::new(PlanFailure::None),
        length_m: 2.0,
        ..Default::default()
    };
    path.points
        .set(&[
            Point2D { x_m: 0.0, y_m: 0.0 },
            Point2D { x_m: 2.0, y_m: 0.0 },
        ])
        .unwrap();
    check_json_round_trip(&path);

    let estop = EmergencyStop {
        engage: Flag::TRUE,
        source: Name::new("cli").unwrap(),
        ..Default::default()
    };
    check_json_round_trip(&estop);

    let status = MissionStatus {
        state: EnumField::new(MissionState::Aborted),
        abort_reason: EnumField::new(AbortReason::NoPath),
        ..Default::default()
    };
    check_json_round_trip(&status);
    let text = serde_json::to_string(&status).unwrap();
    assert!(text.contains("\"state\":\"aborted\""), "{text}");
}

#[test]
fn invalid_enum_bytes_give_an_error() {
    let field = EnumField::<MissionState>::from_raw(42);
    let err = field.get().unwrap_err();
    assert_eq!(err.type_name, "MissionState");
    assert_eq!(err.value, 42);
    // Still printable, as the raw number.
    assert_eq!(serde_json::to_string(&field).unwrap(), "42");
    // And refused when parsed back.
    assert!(serde_json::from_str::<EnumField<MissionState>>("42").is_err());
    let err = serde_json::from_str::<EnumField<MissionState>>("\"flying\"").unwrap_err();
    assert!(
        err.to_string().contains("unknown MissionState `flying`"),
        "{err}"
    );
}

#[test]
fn invalid_flag_and_name_bytes_give_an_error() {
    assert!(Flag::from_raw(2).get().is_err());
    assert_eq!(Flag::from_raw(1).get(), Ok(true));
    assert!(Name::new(&"x".repeat(Name::CAPACITY + 1)).is_err());
    let mut bytes: [u8; core::mem::size_of::<Name>()] =
        unsafe { core::mem::transmute(Name::new("ok").unwrap()) };
    bytes[0] = 200; // stored length beyond capacity
    let name: Name = unsafe { core::mem::transmute(bytes) };
    assert!(name.as_str().is_err());
    bytes[0] = 2;
    bytes[1] = 0xff; // not UTF-8
    let name: Name = unsafe { core::mem::transmute(bytes) };
    assert!(name.as_str().is_err());
}

#[test]
fn corrupt_lengths_give_an_error() {
    let mut scan = LaserScan::default();
    scan.ranges_m.set_raw_len(LaserScan::MAX_BEAMS as u32 + 1);
    assert!(scan.ranges_m.as_slice().is_err());
    assert!(serde_json::to_string(&scan).is_err());
    let too_many: Vec<f32> = vec![1.0; LaserScan::MAX_BEAMS + 1];
    assert!(Bounded::<f32, { LaserScan::MAX_BEAMS }>::from_slice(&too_many).is_err());
    let json = serde_json::to_string(&too_many).unwrap();
    assert!(serde_json::from_str::<Bounded<f32, { LaserScan::MAX_BEAMS }>>(&json).is_err());
}

#[test]
fn bumper_bits_are_checked() {
    let ok = Bumper {
        contact_bits: Bumper::FRONT | Bumper::LEFT,
        ..Default::default()
    };
    assert_eq!(ok.contacts(), Ok(3));
    let bad = Bumper {
        contact_bits: 1 << 9,
        ..Default::default()
    };
    assert!(bad.contacts().is_err());
    assert!(bad.any_pressed(), "a corrupt bumper reads as pressed");
}

#[test]
fn unknown_json_fields_are_refused() {
    let err = serde_json::from_str::<Header>(r#"{"stamp_ns":1,"seq":2,"extra":3}"#).unwrap_err();
    assert!(err.to_string().contains("extra"), "{err}");
}

#[test]
fn catalogue_is_complete_and_consistent() {
    let rows = catalogue::topics();
    // Every publish-subscribe topic, and the two request-response services (plan, replay_step).
    assert_eq!(rows.len(), TOPIC_NAMES.len() + 2);
    let mut names: Vec<_> = rows.iter().map(|r| r.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), rows.len(), "topic names are unique");
    for row in &rows {
        let version = row
            .type_name
            .strip_prefix("strata/")
            .and_then(|rest| rest.rsplit_once("/v"))
            .map(|(_, n)| n);
        assert!(
            version.is_some_and(|n| n.parse::<u32>().is_ok_and(|n| n >= 1)),
            "{} has a versioned type name, got {}",
            row.name,
            row.type_name
        );
    }
    assert!(rows.iter().any(|r| r.kind == TopicKind::Rpc));
}

#[test]
fn capacities_are_at_least_what_the_design_needs() {
    const { assert!(LaserScan::MAX_BEAMS >= 720) };
    const { assert!(Path::MAX_POINTS >= 2048) };
    // Messages stay well inside a shared-memory chunk budget.
    const { assert!(core::mem::size_of::<Path>() < 64 * 1024) };
    const { assert!(core::mem::size_of::<PlanResponse>() < 64 * 1024) };
}

fn mission_state() -> impl Strategy<Value = MissionState> {
    proptest::sample::select(MissionState::VARIANTS)
}

proptest! {
    #[test]
    fn any_u32_is_either_a_variant_or_an_error(raw in any::<u32>()) {
        match EnumField::<MissionState>::from_raw(raw).get() {
            Ok(v) => prop_assert_eq!(v.to_raw(), raw),
            Err(e) => prop_assert_eq!(e.value, raw),
        }
    }

    #[test]
    fn enum_fields_round_trip(state in mission_state()) {
        let field = EnumField::new(state);
        prop_assert_eq!(field.get(), Ok(state));
        let text = serde_json::to_string(&field).unwrap();
        let back: EnumField<MissionState> = serde_json::from_str(&text).unwrap();
        prop_assert_eq!(back.get(), Ok(state));
    }

    #[test]
    fn odometry_round_trips(x in -1e6f64..1e6, y in -1e6f64..1e6, th in -4.0f64..4.0, seq in any::<u64>()) {
        let odom = Odometry {
            header: Header { stamp_ns: seq / 2, seq },
            pose: Pose2D { x_m: x, y_m: y, theta_rad: th },
            ..Default::default()
        };
        check_json_round_trip(&odom);
    }

    #[test]
    fn arbitrary_bytes_never_panic_when_read(bytes in proptest::collection::vec(any::<u8>(), core::mem::size_of::<MissionStatus>())) {
        // Reading a message from bytes a faulty process wrote gives values or errors, never UB
        // or a panic: every field of MissionStatus is valid for any bit pattern as stored.
        let mut status = MissionStatus::default();
        // SAFETY: MissionStatus is repr(C) with only integer and float fields (the enum fields
        // are u32 inside), so any byte pattern is a valid value.
        unsafe {
            core::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (&mut status as *mut MissionStatus).cast::<u8>(),
                bytes.len(),
            );
        }
        let _ = status.state.get();
        let _ = status.abort_reason.get();
        let _ = serde_json::to_string(&status).unwrap();
    }
}
