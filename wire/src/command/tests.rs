use proptest::prelude::*;
use strata_interfaces::msg::{GridInfo, Pose2D};

use super::*;

const ALL: &[Permission] = &[
    Permission::Goal,
    Permission::Cancel,
    Permission::Estop,
    Permission::EstopRelease,
    Permission::InitialPose,
];

#[track_caller]
fn refused(kind: &str, payload: &str, reason_part: &str) {
    let reply = parse(kind, payload.as_bytes()).unwrap_err();
    assert_eq!(reply.outcome, Outcome::Refused);
    assert!(
        reply.reason.contains(reason_part),
        "`{payload}`: {}",
        reply.reason
    );
}

#[test]
fn good_commands_parse() {
    let goal = parse("goal", br#"{"seq":3,"sender":"op","x_m":1.5,"y_m":2.0}"#).unwrap();
    assert_eq!(goal.id(), ("op", 3));
    assert_eq!(goal.permission(), Permission::Goal);
    let release = parse("estop", br#"{"seq":4,"sender":"op","engage":false}"#).unwrap();
    assert_eq!(release.permission(), Permission::EstopRelease);
    assert!(parse("cancel", br#"{"seq":5,"sender":"op"}"#).is_ok());
}

#[test]
fn bad_commands_are_refused_with_their_reason() {
    refused("goal", "{", "malformed goal command");
    refused(
        "goal",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"z":3}"#,
        "unknown field",
    );
    refused(
        "goal",
        r#"{"seq":1,"sender":"op","x_m":"far","y_m":2}"#,
        "invalid type",
    );
    refused(
        "goal",
        r#"{"seq":1,"sender":"op","x_m":1e400,"y_m":2}"#,
        "malformed",
    );
    refused("goal", r#"{"seq":1,"sender":"","x_m":1,"y_m":2}"#, "sender");
    refused(
        "goal",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"tolerance_m":-1}"#,
        "tolerance",
    );
    refused(
        "estop",
        r#"{"seq":1,"sender":"op"}"#,
        "missing field `engage`",
    );
    refused("teleport", "{}", "unknown command");
    let big = format!(r#"{{"seq":1,"sender":"{}"}}"#, "x".repeat(2000));
    refused("cancel", &big, "at most 1024");
}

#[test]
fn an_initial_pose_takes_default_spreads_and_refuses_bad_ones() {
    let p = parse(
        "initial_pose",
        br#"{"seq":9,"sender":"op","x_m":1.0,"y_m":2.0,"theta_rad":-0.5}"#,
    )
    .unwrap();
    assert_eq!(p.permission(), Permission::InitialPose);
    let Command::InitialPose(p) = p else {
        panic!("{p:?}")
    };
    assert_eq!(
        (p.sigma_xy(), p.sigma_theta()),
        (
            InitialPoseCommand::SIGMA_XY_M,
            InitialPoseCommand::SIGMA_THETA_RAD
        )
    );
    refused(
        "initial_pose",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2}"#,
        "missing field `theta_rad`",
    );
    refused(
        "initial_pose",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"theta_rad":0,"sigma_xy_m":0}"#,
        "sigma_xy_m must be above 0",
    );
    refused(
        "initial_pose",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"theta_rad":0,"sigma_xy_m":11}"#,
        "at most 10",
    );
    refused(
        "initial_pose",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"theta_rad":0,"sigma_theta_rad":4}"#,
        "sigma_theta_rad",
    );
    refused(
        "initial_pose",
        r#"{"seq":1,"sender":"op","x_m":1,"y_m":2,"theta_rad":1e999}"#,
        "malformed",
    );
    let pose = parse(
        "initial_pose",
        br#"{"seq":2,"sender":"op","x_m":1,"y_m":2,"theta_rad":0}"#,
    )
    .unwrap();
    assert!(
        permitted(&pose, &[Permission::Goal]).is_err(),
        "off unless listed"
    );
}

#[test]
fn permissions_keep_release_apart_from_engage() {
    let release = parse("estop", br#"{"seq":1,"sender":"op","engage":false}"#).unwrap();
    let engage = parse("estop", br#"{"seq":2,"sender":"op","engage":true}"#).unwrap();
    let only_estop = [Permission::Estop];
    assert!(permitted(&engage, &only_estop).is_ok());
    assert!(permitted(&release, &only_estop)
        .unwrap_err()
        .reason
        .contains("EstopRelease"));
    assert!(permitted(&release, ALL).is_ok());
    assert!(permitted(&engage, &[]).is_err(), "off unless listed");
}

#[test]
fn goals_must_fall_on_free_cells_of_the_map() {
    // 4 × 2 cells of 0.5 m from (-1, 0); cell (2, 1) is an obstacle.
    let info = GridInfo {
        width_cells: 4,
        height_cells: 2,
        resolution_m: 0.5,
        origin: Pose2D {
            x_m: -1.0,
            y_m: 0.0,
            theta_rad: 0.0,
        },
        ..Default::default()
    };
    let mut cells = vec![GridInfo::FREE; 8];
    cells[4 + 2] = GridInfo::OCCUPIED;
    assert!(on_free_cell(&info, &cells, -0.9, 0.1).is_ok());
    assert!(on_free_cell(&info, &cells, 0.2, 0.7)
        .unwrap_err()
        .contains("inside an obstacle"));
    assert!(on_free_cell(&info, &cells, 5.0, 0.1)
        .unwrap_err()
        .contains("outside the map"));
    assert!(on_free_cell(&info, &cells[..3], 0.0, 0.0).is_err());
}

#[test]
fn a_retry_gets_the_same_reply_and_an_old_number_is_refused() {
    let mut decided = Decided::default();
    assert_eq!(decided.earlier("op", 5), None);
    let reply = Reply::accepted(5, Some(42));
    decided.record("op", 5, &reply);
    assert_eq!(decided.earlier("op", 5), Some(reply));
    assert_eq!(decided.earlier("op", 4).unwrap().outcome, Outcome::Refused);
    assert_eq!(decided.earlier("op", 6), None);
    assert_eq!(decided.earlier("other", 1), None);
}

#[test]
fn a_goal_reply_carries_the_executives_verdict() {
    use strata_interfaces::msg::GoalVerdict;
    use strata_interfaces::{Flag, Text};
    let taken = GoalVerdict {
        requested_id: 7,
        goal_id: 9,
        goals_ahead: 2,
        accepted: Flag::TRUE,
        ..Default::default()
    };
    let reply = Reply::from_verdict(3, &taken);
    assert_eq!(
        (reply.seq, reply.outcome, reply.goal_id),
        (3, Outcome::Accepted, Some(9))
    );
    let v = reply.verdict.unwrap();
    assert_eq!((v.accepted, v.goal_id, v.goals_ahead), (true, 9, 2));

    let refused = GoalVerdict {
        requested_id: 7,
        reason: Text::truncated("goal tolerance must be finite and not negative"),
        ..Default::default()
    };
    let reply = Reply::from_verdict(4, &refused);
    assert_eq!(reply.outcome, Outcome::Refused);
    assert_eq!(
        reply.reason,
        "the executive refused the goal: goal tolerance must be finite and not negative"
    );
    assert!(!reply.verdict.unwrap().accepted);
    // A corrupt flag byte is not taken for acceptance.
    let corrupt = GoalVerdict {
        accepted: Flag::from_raw(7),
        ..taken
    };
    assert_eq!(Reply::from_verdict(5, &corrupt).outcome, Outcome::Refused);
}

/// One field of a near-valid goal command: its JSON text (`None`: left out) and whether it is
/// acceptable.
#[derive(Debug, Clone)]
struct Field(Option<String>, bool);

fn field(name: &'static str, choices: Vec<(Option<String>, bool)>) -> impl Strategy<Value = Field> {
    proptest::sample::select(choices)
        .prop_map(move |(text, ok)| Field(text.map(|t| format!("\"{name}\": {t}")), ok))
}

fn number_field(
    name: &'static str,
    required: bool,
    range: std::ops::Range<f64>,
) -> impl Strategy<Value = Field> {
    let valid = range.clone().prop_map(|x| (Some(format!("{x:?}")), true));
    let invalid = proptest::sample::select(vec![
        (Some("\"1.0\"".to_string()), false),
        (Some("1e400".to_string()), false),
        (Some("null".to_string()), !required),
        (Some("[1.0]".to_string()), false),
        (None, !required),
    ]);
    prop_oneof![3 => valid, 1 => invalid]
        .prop_map(move |(text, ok)| Field(text.map(|t| format!("\"{name}\": {t}")), ok))
}

proptest! {
    /// Goal commands one field away from valid (a field missing, of the wrong type, out of
    /// range, too long, an unknown one added): each is refused exactly when a field is wrong,
    /// and an accepted one carries the numbers sent.
    #[test]
    fn near_valid_goals_are_accepted_exactly_when_every_field_is(
        seq in field("seq", vec![
            (Some("7".into()), true),
            (Some("-1".into()), false),
            (Some("\"7\"".into()), false),
            (Some("18446744073709551616".into()), false),
            (None, false),
        ]),
        sender in field("sender", vec![
            (Some("\"op\"".into()), true),
            (Some(format!("\"{}\"", "s".repeat(47))), true),
            (Some(format!("\"{}\"", "s".repeat(48))), false),
            (Some("\"\"".into()), false),
            (Some("\"a\\u0001b\"".into()), false),
            (Some("3".into()), false),
            (None, false),
        ]),
        x in number_field("x_m", true, -1e6..1e6),
        y in number_field("y_m", true, -1e6..1e6),
        theta in number_field("theta_rad", false, -10.0..10.0),
        tolerance in prop_oneof![
            3 => number_field("tolerance_m", false, 0.0..10.0),
            1 => proptest::sample::select(vec![
                (Some("10.5".to_string()), false),
                (Some("-0.1".to_string()), false),
            ]).prop_map(|(t, ok)| Field(t.map(|t| format!("\"tolerance_m\": {t}")), ok)),
        ],
        extra in field("speed_mps", vec![(None, true), (Some("1.0".into()), false)]),
    ) {
        let fields = [&seq, &sender, &x, &y, &theta, &tolerance, &extra];
        let text = format!(
            "{{{}}}",
            fields.iter().filter_map(|f| f.0.clone()).collect::<Vec<_>>().join(", ")
        );
        let valid = fields.iter().all(|f| f.1);
        let parsed = parse("goal", text.as_bytes());
        prop_assert_eq!(parsed.is_ok(), valid, "{}: {:?}", text, parsed);
        if let Ok(Command::Goal(g)) = parsed {
            prop_assert!(g.x_m.is_finite() && g.y_m.is_finite());
            prop_assert!(g.tolerance_m.is_none_or(|t| (0.0..=10.0).contains(&t)));
            prop_assert_eq!(g.seq, 7);
        }
    }

    /// Whatever bytes arrive, parsing never panics, and nothing that is not a well-formed
    /// command of its kind is accepted.
    #[test]
    fn arbitrary_bytes_never_pass(bytes in proptest::collection::vec(any::<u8>(), 0..2048),
                                  kind in "(goal|cancel|estop|[a-z]{1,8})") {
        if let Ok(c) = parse(&kind, &bytes) {
            let text = std::str::from_utf8(&bytes).expect("accepted commands are JSON");
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            prop_assert!(v.is_object());
            prop_assert!(!c.id().0.is_empty());
        }
    }
}

#[test]
fn refusals_are_counted_in_full_and_logged_at_most_once_a_second() {
    let mut log = RefusalLog::default();
    const MS: u64 = 1_000_000;
    // 200 malformed goals within 100 ms: one line, the rest counted.
    let logged: Vec<Option<u64>> = (0..200).map(|k| log.refused("goal", k * MS / 2)).collect();
    assert_eq!(logged[0], Some(0));
    assert!(logged[1..].iter().all(Option::is_none));
    assert_eq!(log.total(), 200);
    // A second later the next line says 199 were left out.
    assert_eq!(log.refused("cancel", 1100 * MS), Some(199));
    assert_eq!(log.refused("cancel", 1200 * MS), None);
    assert_eq!(log.by_kind()["goal"], 200);
    assert_eq!(log.by_kind()["cancel"], 2);
    // Kinds named by senders are bounded.
    for k in 0..100 {
        log.refused(&format!("kind{k}"), 5000 * MS);
    }
    assert!(log.by_kind().len() <= RefusalLog::MAX_KINDS + 1);
    assert_eq!(log.total(), 302);
}
