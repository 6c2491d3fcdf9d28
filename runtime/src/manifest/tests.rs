use std::path::Path;

use super::*;

const GOOD: &str = r#"
[deployment]
name = "t"
robot_id = "r1"
time_scale = 2.0

[robot]
footprint_radius_m = 0.2
wheel_radius_m = 0.05
wheelbase_m = 0.3
max_speed_mps = 1.0
max_reverse_speed_mps = 0.2
max_yaw_rate_radps = 2.0
max_accel_mps2 = 1.0
max_decel_mps2 = 2.0
max_yaw_accel_radps2 = 4.0
laser_mount = { x_m = 0.1, y_m = 0.0, theta_rad = 0.0 }

[[process]]
name = "b"
service = "teleop"
depends_on = ["a"]

[[process]]
name = "a"
service = "sim"
restart = "transient"
[process.config]
rate_hz = 50
"#;

#[track_caller]
fn check_err(text: &str, key: &str, message_part: &str) {
    let err = Manifest::from_str(Path::new("m.toml"), text).unwrap_err();
    assert_eq!(err.key.as_deref(), Some(key), "{err}");
    assert!(err.message.contains(message_part), "{err}");
    assert!(err.line.is_some(), "error names a line: {err}");
}

#[test]
fn good_manifest_orders_by_dependency() {
    let m = Manifest::from_str(Path::new("m.toml"), GOOD).unwrap();
    let order: Vec<_> = m.processes.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(order, ["a", "b"]);
    assert_eq!(m.prefix, "strata_t_");
    assert_eq!(m.time_scale, 2.0);
    assert_eq!(m.process("a").unwrap().restart, RestartPolicy::Transient);
    assert_eq!(m.process("a").unwrap().config_line, Some(28));
}

#[test]
fn inline_config_errors_name_the_key_and_line() {
    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Cfg {
        rate_hz: String,
    }
    let m = Manifest::from_str(Path::new("m.toml"), GOOD).unwrap();
    let err = m.process("a").unwrap().parse_config::<Cfg>().unwrap_err();
    assert_eq!(
        err.key.as_deref(),
        Some("process[1].config.rate_hz"),
        "{err}"
    );
    assert_eq!(err.line, Some(28), "{err}");
}

#[test]
fn unknown_dependency_is_named() {
    let text = GOOD.replace("depends_on = [\"a\"]", "depends_on = [\"zz\"]");
    check_err(&text, "process[0].depends_on", "unknown process `zz`");
}

#[test]
fn cycle_is_named() {
    let text = GOOD.replace("restart = \"transient\"", "depends_on = [\"b\"]");
    let err = Manifest::from_str(Path::new("m.toml"), &text).unwrap_err();
    assert!(err.message.contains("dependency cycle"), "{err}");
    assert!(
        err.message.contains("a -> b -> a") || err.message.contains("b -> a -> b"),
        "{err}"
    );
}

#[test]
fn duplicate_names_are_refused() {
    let text = GOOD.replace("name = \"b\"", "name = \"a\"");
    check_err(&text, "process[1].name", "duplicate process name `a`");
}

#[test]
fn unknown_keys_are_refused_with_line() {
    let text = GOOD.replace("time_scale = 2.0", "time_scale = 2.0\nspeed = 3");
    let err = Manifest::from_str(Path::new("m.toml"), &text).unwrap_err();
    assert_eq!(err.line, Some(6), "{err}");
    assert!(err.message.contains("unknown field `speed`"), "{err}");
    assert!(err.to_string().starts_with("m.toml:6"), "{err}");
}

#[test]
fn bad_values_are_refused() {
    check_err(
        &GOOD.replace("time_scale = 2.0", "time_scale = 0.0"),
        "deployment.time_scale",
        "time scale",
    );
    check_err(
        &GOOD.replace("wheelbase_m = 0.3", "wheelbase_m = -0.3"),
        "robot.wheelbase_m",
        "greater than 0",
    );
    check_err(
        &GOOD.replace(
            "robot_id = \"r1\"",
            "robot_id = \"r1\"\niceoryx2_prefix = \"a/b\"",
        ),
        "deployment.iceoryx2_prefix",
        "may contain only",
    );
    let err = Manifest::from_str(
        Path::new("m.toml"),
        &GOOD.replace("restart = \"transient\"", "restart = \"sometimes\""),
    )
    .unwrap_err();
    assert!(err.message.contains("unknown variant `sometimes`"), "{err}");
    assert_eq!(err.key.as_deref(), Some("process[1].restart"), "{err}");
}

#[test]
fn restart_groups_are_read_and_checked() {
    let group = |strategy: &str, members: &str| {
        format!(
            "{GOOD}\n[[supervisor.group]]\nname = \"base\"\nstrategy = \"{strategy}\"\nprocesses = [{members}]\n"
        )
    };
    let m = Manifest::from_str(
        Path::new("m.toml"),
        &(group("rest_for_one", "\"a\", \"b\"")),
    )
    .unwrap();
    assert_eq!(
        m.supervisor.groups,
        vec![GroupConfig {
            name: "base".into(),
            strategy: Strategy::RestForOne,
            processes: vec!["a".into(), "b".into()],
        }]
    );
    check_err(
        &(group("one_for_all", "\"a\", \"zz\"")),
        "supervisor.group[0].processes",
        "restart group `base` names unknown process `zz`",
    );
    let err =
        Manifest::from_str(Path::new("m.toml"), &(group("some_for_one", "\"a\""))).unwrap_err();
    assert!(
        err.message.contains("unknown variant `some_for_one`"),
        "{err}"
    );
    let twice = (group("one_for_all", "\"a\"")).replace(
        "processes = [\"a\"]",
        "processes = [\"a\"]\n[[supervisor.group]]\nname = \"again\"\nstrategy = \"one_for_one\"\nprocesses = [\"a\"]",
    );
    let err = Manifest::from_str(Path::new("m.toml"), &twice).unwrap_err();
    assert!(
        err.message
            .contains("process `a` is in two restart groups, `base` and `again`"),
        "{err}"
    );
}

#[test]
fn a_record_table_adds_a_recorder_process_and_its_errors_name_the_table() {
    let text = format!("{GOOD}\n[record]\noutput = \"run.mcap\"\ntopics = [\"pose\"]\n");
    let m = Manifest::from_str(Path::new("m.toml"), &text).unwrap();
    let recorder = m.process(RECORDER_PROCESS).expect("a recorder process");
    assert_eq!(recorder.service, "recorder");
    assert_eq!(recorder.config["output"].as_str(), Some("run.mcap"));
    assert_eq!(recorder.config_line, Some(31), "the `[record]` line");
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Cfg {
        output: u32,
    }
    let err = recorder.parse_config::<Cfg>().unwrap_err();
    assert_eq!(err.key.as_deref(), Some("record.output"), "{err}");
    let twice = format!("{text}\n[[process]]\nname = \"recorder\"\nservice = \"recorder\"\n");
    check_err(&twice, "record", "keep one of the two");
}
