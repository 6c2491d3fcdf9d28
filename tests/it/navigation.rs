//! The main job: missions carried out by separate sim, motion, planner, behaviors and executive
//! processes, judged by the mission summary of `strata up --exit-when-done --json` (which the
//! supervisor builds from the simulator's ground truth). Deployment time runs at 3× real time.

use std::process::ExitStatus;
use std::time::Duration;

use crate::harness::*;

const TIME_SCALE: &str = "3";

/// A mission's run: exit status, summary, log, and the folder (holding `plot.png`).
struct Run {
    status: ExitStatus,
    summary: serde_json::Value,
    log: String,
    dir: TempDir,
}

/// The example manifest `name` with `edit` applied, its relative paths made absolute, written to
/// a fresh folder.
fn example(name: &str, edit: impl FnOnce(String) -> String) -> (TempDir, std::path::PathBuf) {
    let text = edit(deploy_manifest(name));
    let dir = TempDir::new(&unique(name));
    let path = dir.0.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("write manifest");
    (dir, path)
}

/// Starts `strata up <manifest> --exit-when-done --json` at 3× with `extra` arguments; its
/// summary goes to `dir/summary.json`, its log to `dir/up.log`.
fn start_mission(
    dir: &TempDir,
    manifest: &std::path::Path,
    prefix: &str,
    extra: &[&std::ffi::OsStr],
) -> std::process::Child {
    start_mission_at(dir, manifest, prefix, extra, TIME_SCALE)
}

/// A manifest's text with its executive's `goals = [...]` replaced by `goals`.
fn with_goals(text: String, goals: &str) -> String {
    let start = text.find("goals = [").expect("goals");
    let end = start + text[start..].find(']').expect("end of goals") + 1;
    format!("{}goals = {goals}{}", &text[..start], &text[end..])
}

/// Runs the mission of `manifest` to its end.
fn run_mission(tag: &str, dir: TempDir, manifest: &std::path::Path) -> Run {
    run_mission_at(tag, dir, manifest, TIME_SCALE)
}

/// [`run_mission`] at `time_scale`.
fn run_mission_at(tag: &str, dir: TempDir, manifest: &std::path::Path, time_scale: &str) -> Run {
    let prefix = unique(tag);
    let plot = dir.0.join("plot.png");
    let mut child = start_mission_at(
        &dir,
        manifest,
        &prefix,
        &["--plot".as_ref(), plot.as_os_str()],
        time_scale,
    );
    let status = wait_exit(&mut child, Duration::from_secs(300));
    let Some(status) = status else {
        signal(child.id(), libc::SIGKILL);
        let _ = child.wait();
        panic!(
            "the mission did not end within 300 s; log:\n{}",
            log_of(&dir)
        );
    };
    let (summary, log) = (summary_of(&dir), log_of(&dir));
    let iox = strata_runtime::iox::IoxConfig::for_prefix(&prefix).expect("prefix");
    assert!(
        strata_runtime::iox::shm_files(&prefix).is_empty() && !iox.root_dir().exists(),
        "the deployment left shared memory behind"
    );
    Run {
        status,
        summary,
        log,
        dir,
    }
}

fn goals(run: &Run) -> &Vec<serde_json::Value> {
    run.summary["goals"].as_array().expect("goals")
}

#[track_caller]
fn assert_all_succeeded(run: &Run, n_goals: usize) {
    let goals = goals(run);
    assert_eq!(goals.len(), n_goals, "{}\n{}", run.summary, run.log);
    // No contact with the robot moving, ever: that is what passive safety promises.
    assert_eq!(run.summary["collisions"], 0, "{}\n{}", run.summary, run.log);
    // A scripted walker is blind and can walk into the robot waiting for it (the simulator
    // counts that apart, `collisions_while_stopped`; `bench missions` measures how often).
    // Otherwise nothing may touch the footprint at all.
    let walked_into = run.summary["collisions_while_stopped"]
        .as_u64()
        .expect("collisions_while_stopped");
    for g in goals {
        assert_eq!(g["outcome"], "succeeded", "{g}\n{}", run.log);
        assert_eq!(g["reason"], "none");
        assert!(g["path_length_m"].as_f64().unwrap() > 0.5, "{g}");
        assert!(g["time_s"].as_f64().unwrap() > 0.0, "{g}");
        let clearance = g["min_clearance_m"].as_f64().unwrap();
        assert!(
            clearance > 0.0 || walked_into > 0,
            "{g}\n{}\n{}",
            run.summary,
            run.log
        );
    }
    assert!(run.status.success(), "exit {:?}", run.status);
    let plot = std::fs::metadata(run.dir.0.join("plot.png")).expect("plot written");
    assert!(plot.len() > 1000);
}

#[test]
fn the_default_mission_succeeds_without_a_collision() {
    let _serial = serial();
    let (dir, manifest) = example("robot", |t| t);
    let run = run_mission("nav_main", dir, &manifest);
    assert_all_succeeded(&run, 4);
    // The planner served each goal (its summary names the planners used), and the people
    // walking about came near the robot.
    for g in goals(&run) {
        assert!(
            g["planners"].as_array().is_some_and(|p| !p.is_empty()),
            "{g}"
        );
    }
    let walker = run.summary["min_walker_clearance_m"].as_f64();
    assert!(walker.is_some_and(|c| c < 3.0), "{}", run.summary);
}

#[test]
fn the_unicycle_arena_mission_succeeds() {
    let _serial = serial();
    let (dir, manifest) = example("arena", |t| t);
    let run = run_mission("nav_arena", dir, &manifest);
    assert_all_succeeded(&run, 4);
}

/// A manifest's text with `key = "value"` in the config of its process running `service`
/// (replacing the key's line there, or added to the config).
fn with_setting(text: String, service: &str, key: &str, value: &str) -> String {
    let line = format!("{key} = \"{value}\"");
    let at = text
        .find(&format!("service = \"{service}\""))
        .unwrap_or_else(|| panic!("no {service} process"));
    let config = at + text[at..].find("[process.config]\n").expect("its config") + 17;
    let end = text[config..]
        .find("[[process]]")
        .map_or(text.len(), |e| config + e);
    let block = &text[config..end];
    let block = match block.find(&format!("\n{key} = ")) {
        Some(i) => {
            let eol = block[i + 1..].find('\n').map_or(block.len(), |e| i + 1 + e);
            format!("{}\n{line}{}", &block[..i], &block[eol..])
        }
        None if block.starts_with(&format!("{key} = ")) => {
            let eol = block.find('\n').unwrap_or(block.len());
            format!("{line}{}", &block[eol..])
        }
        None => format!("{line}\n{block}"),
    };
    format!("{}{block}{}", &text[..config], &text[end..])
}

#[test]
fn settings_replace_or_add_their_line() {
    let text =
        "[[process]]\nservice = \"planner\"\n[process.config]\nplanner = \"a_star\"\nx = 1\n\
                [[process]]\nservice = \"behaviors\"\n[process.config]\nmap = \"m\"\n"
            .to_string();
    let t = with_setting(text.clone(), "planner", "planner", "nf1");
    assert!(
        t.contains("planner = \"nf1\"\nx = 1") && !t.contains("a_star"),
        "{t}"
    );
    let t = with_setting(text, "behaviors", "avoidance", "vfh");
    assert!(
        t.ends_with("[process.config]\navoidance = \"vfh\"\nmap = \"m\"\n"),
        "{t}"
    );
}

/// Every goal's report lists `name` among its `field` (`planners` or `local_methods`), and
/// nothing else.
#[track_caller]
fn assert_every_goal_used(run: &Run, field: &str, name: &str) {
    for g in goals(run) {
        assert_eq!(g[field], serde_json::json!([name]), "{g}");
    }
}

/// A mission carried out with one planner or local method in place of its default: every
/// goal succeeds without a collision, and every goal's report names that method alone.
struct Variant {
    /// The test's tag (its iceoryx2 prefix is made of it: short).
    tag: &'static str,
    /// The example manifest (`deploy/<example>.toml`).
    example: &'static str,
    /// The process and its configuration key set (`planner` or `avoidance`).
    service: &'static str,
    key: &'static str,
    value: &'static str,
    goals: usize,
    time_scale: &'static str,
}

impl Variant {
    /// The report's field that names the method.
    fn field(&self) -> &'static str {
        if self.service == "planner" {
            "planners"
        } else {
            "local_methods"
        }
    }
}

/// The table of variants: one process test each.
const VARIANTS: &[Variant] = &[
    Variant {
        tag: "nav_theta",
        example: "robot",
        service: "planner",
        key: "planner",
        value: "theta_star",
        goals: 4,
        time_scale: TIME_SCALE,
    },
    Variant {
        tag: "nav_voronoi",
        example: "robot",
        service: "planner",
        key: "planner",
        value: "voronoi",
        goals: 4,
        time_scale: TIME_SCALE,
    },
    // An unweighted wavefront's paths ran along the walls at the footprint, which behaviors saw
    // as blocking the path (both goals timed out, and later the first after door B's
    // blockage); NF1's steps are now weighted by the clearance costs.
    Variant {
        tag: "nav_nf1",
        example: "office",
        service: "planner",
        key: "planner",
        value: "nf1",
        goals: 2,
        time_scale: TIME_SCALE,
    },
    Variant {
        tag: "nav_visgraph",
        example: "arena",
        service: "planner",
        key: "planner",
        value: "visibility_graph",
        goals: 4,
        time_scale: TIME_SCALE,
    },
    Variant {
        tag: "nav_vfh",
        example: "office",
        service: "behaviors",
        key: "avoidance",
        value: "vfh",
        goals: 2,
        time_scale: TIME_SCALE,
    },
    Variant {
        tag: "nav_potential",
        example: "robot",
        service: "behaviors",
        key: "avoidance",
        value: "potential",
        goals: 4,
        time_scale: TIME_SCALE,
    },
    // At 2x: goal 3 goes through the 1 m gap between the box and the circle, where Bug2 once
    // turned round at each switch between the two boundaries and timed out
    // (docs/local-avoidance.md).
    Variant {
        tag: "nav_bug2",
        example: "arena",
        service: "behaviors",
        key: "avoidance",
        value: "bug2",
        goals: 4,
        time_scale: "2",
    },
];

/// Runs the variant of the table whose method is `value`, and checks it; the run, for more.
fn run_variant(value: &str) -> Run {
    let v = VARIANTS
        .iter()
        .find(|v| v.value == value)
        .unwrap_or_else(|| panic!("no variant `{value}` in the table"));
    let _serial = serial();
    let (dir, manifest) = example(v.example, |t| with_setting(t, v.service, v.key, v.value));
    let run = run_mission_at(v.tag, dir, &manifest, v.time_scale);
    assert_all_succeeded(&run, v.goals);
    assert_every_goal_used(&run, v.field(), v.value);
    run
}

#[test]
fn theta_star_paths_carry_out_the_default_mission() {
    run_variant("theta_star");
}

#[test]
fn voronoi_paths_carry_out_the_default_mission() {
    run_variant("voronoi");
}

#[test]
fn nf1_paths_carry_out_the_office_mission() {
    run_variant("nf1");
}

#[test]
fn visibility_graph_paths_carry_out_the_arena_mission() {
    run_variant("visibility_graph");
}

#[test]
fn vfh_follows_the_office_mission_round_the_blocked_door() {
    let run = run_variant("vfh");
    assert!(
        goals(&run)[0]["replans"].as_u64().unwrap() >= 1,
        "{}",
        run.summary
    );
}

#[test]
fn the_potential_field_carries_out_the_default_mission() {
    run_variant("potential");
}

#[test]
fn bug2_carries_out_the_arena_mission() {
    run_variant("bug2");
}

#[test]
fn every_variant_of_the_table_has_its_test() {
    let source = include_str!("navigation.rs");
    for v in VARIANTS {
        assert_eq!(
            source
                .matches(&format!("run_variant(\"{}\")", v.value))
                .count(),
            1,
            "variant `{}` has no test of its own (or more than one)",
            v.value
        );
    }
}

#[test]
fn the_car_crosses_the_hall_round_the_pillar_and_past_the_people() {
    let _serial = serial();
    // At 1×: the car's crossing among people is the most timing-sensitive mission (it starts
    // against scripted walkers). One run, asserted once: `strata bench missions --manifest
    // deploy/car.toml --runs 50` measures the rate over seeds.
    let (dir, manifest) = example("car", |t| t);
    let run = run_mission_at("nav_car", dir, &manifest, "1");
    assert_all_succeeded(&run, 1);
    assert_every_goal_used(&run, "local_methods", "car");
    // The planner's route bends round the pillar, about 10 m.
    let g = &goals(&run)[0];
    assert!(g["path_length_m"].as_f64().unwrap() > 10.0, "{g}");
}

#[test]
fn a_door_blocked_on_the_way_makes_the_robot_replan_through_the_other() {
    let _serial = serial();
    let (dir, manifest) = example("office", |t| t);
    let run = run_mission("nav_office", dir, &manifest);
    assert_all_succeeded(&run, 2);
    let first = &goals(&run)[0];
    assert!(
        first["replans"].as_u64().unwrap() >= 1,
        "{first}\n{}",
        run.log
    );
    // The door that appeared blocked the path: the replan was the blockage's.
    assert!(
        first["replan_triggers"]["blocked"].as_u64().unwrap() >= 1,
        "{first}"
    );
    // Its latencies are in the summary: the obstacle's appearance to the report, the report
    // to the confirmed decision, the compute, and the decision to the robot on its new path.
    let timings = first["replan_timings"].as_array().expect("replan_timings");
    let blocked = timings
        .iter()
        .find(|t| t["trigger"] == "blocked")
        .unwrap_or_else(|| panic!("no blocked replan timed: {first}"));
    let ms = |key: &str| {
        blocked[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} missing: {blocked}"))
    };
    assert!(ms("appeared_to_report_ms") > 0.0, "{blocked}");
    assert!(ms("report_to_decision_ms") >= 0.0, "{blocked}");
    assert!(ms("compute_ms") > 0.0, "{blocked}");
    let to_path = ms("decision_to_new_path_ms");
    assert!(to_path > 0.0 && to_path < 2000.0, "{blocked}");
    assert_every_goal_used(&run, "planners", "a_star");
    assert_every_goal_used(&run, "local_methods", "dwa");
    // Through door B, the detour is far longer than the 12 m straight through door A.
    assert!(first["path_length_m"].as_f64().unwrap() > 15.0, "{first}");
}

#[test]
fn the_robot_drives_through_a_standard_door_and_a_gap_narrower_than_it_is_no_path() {
    let _serial = serial();
    // deploy/worlds/doors.toml: a 0.8 m door (0.15 m to spare each side of the 0.5 m robot),
    // then a 0.45 m gap. The footprint alone is lethal for the planner; behaviors take the door
    // slowly instead of refusing it.
    let (dir, manifest) = example("robot", |t| {
        with_goals(
            t.replace("worlds/default.toml", "worlds/doors.toml"),
            "[{ x_m = 6.0, y_m = 2.5 }, { x_m = 10.0, y_m = 2.5 }]",
        )
    });
    let run = run_mission("nav_doors", dir, &manifest);
    let goals = goals(&run);
    assert_eq!(goals.len(), 2, "{}", run.summary);
    assert_eq!(
        goals[0]["outcome"], "succeeded",
        "{}\n{}",
        goals[0], run.log
    );
    assert!(
        goals[0]["min_clearance_m"].as_f64().unwrap() > 0.0,
        "{}",
        goals[0]
    );
    assert_eq!(goals[1]["outcome"], "aborted", "{}", goals[1]);
    assert_eq!(goals[1]["reason"], "no_path", "{}", goals[1]);
    assert_eq!(run.summary["collisions"], 0, "{}", run.summary);
}

#[test]
fn an_unreachable_goal_is_aborted_with_its_reason_and_the_mission_goes_on() {
    let _serial = serial();
    // First a goal inside the closed store room, then one back near the start.
    let (dir, manifest) = example("office", |t| {
        with_goals(t, "[{ x_m = 14.2, y_m = 8.2 }, { x_m = 3.0, y_m = 1.5 }]")
    });
    let run = run_mission("nav_nopath", dir, &manifest);
    let goals = goals(&run);
    assert_eq!(goals.len(), 2, "{}", run.summary);
    assert_eq!(goals[0]["outcome"], "aborted", "{}", run.summary);
    assert_eq!(goals[0]["reason"], "no_path", "{}", run.summary);
    assert_eq!(
        goals[1]["outcome"], "succeeded",
        "{}\n{}",
        run.summary, run.log
    );
    assert_eq!(run.summary["collisions"], 0);
    assert_eq!(run.status.code(), Some(1), "not every goal succeeded");
}

#[test]
fn goals_sent_with_strata_goal_run_and_strata_cancel_ends_them() {
    let _serial = serial();
    let (dir, manifest) = example("arena", |t| with_goals(t, "[]"));
    let prefix = unique("nav_goal");
    let mut up = start_mission(&dir, &manifest, &prefix, &[]);
    let log = || log_of(&dir);
    // The executive runs once the deployment is up; `strata goal` waits for its acknowledgement.
    let queued = strata_runtime::clock::wait_until(Duration::from_secs(30), || {
        let out = strata(&["goal", "--prefix", &prefix, "6.3", "1.5"], None);
        out.status.success().then_some(out)
    });
    let out = queued.unwrap_or_else(|| panic!("goal never acknowledged; log:\n{}", log()));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(text.contains("queued: (6.3, 1.5)"), "{text}");
    // Bad input is refused before anything is sent.
    let bad = strata(&["goal", "--prefix", &prefix, "nan", "1"], None);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("finite"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    // Once the mission reports the goal active (its latched status), cancel everything.
    let moving = strata_runtime::clock::wait_until(Duration::from_secs(30), || {
        let out = strata(
            &[
                "topic",
                "echo",
                "mission_status",
                "--prefix",
                &prefix,
                "-n",
                "1",
                "--timeout-s",
                "2",
            ],
            None,
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let status: serde_json::Value = serde_json::from_str(text.lines().next()?).ok()?;
        (status["state"] == "active").then_some(())
    });
    assert!(moving.is_some(), "{}", log());
    // Behaviors publish the local trajectory they chose: the command's arc, ahead of the robot.
    let trajectory = echo_one("local_trajectory", &prefix, "10", &log());
    assert_eq!(
        trajectory["poses"].as_array().unwrap().len(),
        32,
        "{trajectory}"
    );
    assert_eq!(trajectory["horizon_s"], 2.0);
    let out = strata(&["cancel", "--prefix", &prefix], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let status = wait_exit(&mut up, Duration::from_secs(60)).unwrap_or_else(|| {
        signal(up.id(), libc::SIGKILL);
        panic!("the mission did not end after the cancel; log:\n{}", log())
    });
    let summary = summary_of(&dir);
    assert_eq!(
        summary["goals"][0]["outcome"],
        "cancelled",
        "{summary}\n{}",
        log()
    );
    assert_eq!(status.code(), Some(1));
}

/// The default mission with its state folder inside the test's folder, started at 3×.
fn journalled_mission(tag: &str) -> (TempDir, std::path::PathBuf, String) {
    let (dir, manifest) = example("robot", |t| {
        t.replace("[deployment]", "[deployment]\nstate_dir = \"state\"")
    });
    (dir, manifest, unique(tag))
}

/// Waits until the mission drives goal `index`.
fn wait_driving(prefix: &str, index: u64, log: &dyn Fn() -> String) {
    let driving = strata_runtime::clock::wait_until(Duration::from_secs(60), || {
        let out = strata(
            &[
                "topic",
                "echo",
                "mission_status",
                "--prefix",
                prefix,
                "-n",
                "1",
                "--timeout-s",
                "2",
            ],
            None,
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let status: serde_json::Value = serde_json::from_str(text.lines().next()?).ok()?;
        (status["goal_index"] == index && status["state"] == "active").then_some(())
    });
    assert!(
        driving.is_some(),
        "goal {index} never active; log:\n{}",
        log()
    );
}

/// Waits for the mission to end and checks its summary: each goal of the four once, in order,
/// all reached, nothing hit; and the state folder cleared (the mission is done).
fn assert_whole_mission(up: &mut std::process::Child, dir: &TempDir) {
    let status = wait_exit(up, Duration::from_secs(300)).unwrap_or_else(|| {
        signal(up.id(), libc::SIGKILL);
        panic!("the mission did not end; log:\n{}", log_of(dir))
    });
    let summary = summary_of(dir);
    let goals = summary["goals"].as_array().unwrap();
    let indices: Vec<u64> = goals.iter().map(|g| g["index"].as_u64().unwrap()).collect();
    assert_eq!(indices, [0, 1, 2, 3], "{summary}\n{}", log_of(dir));
    for g in goals {
        assert_eq!(g["outcome"], "succeeded", "{g}\n{}", log_of(dir));
        assert!(g["path_length_m"].as_f64().unwrap() > 0.5, "{g}");
    }
    assert_eq!(summary["collisions"], 0, "{summary}");
    assert!(status.success(), "exit {status:?}");
    let left: Vec<String> = std::fs::read_dir(dir.0.join("state"))
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        !dir.0.join("state").exists(),
        "the journal and record are gone once the mission is done; left: {left:?}"
    );
}

fn journal_in(dir: &TempDir) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.0.join("state/mission.json")).ok()?;
    serde_json::from_str(&text).ok()
}

#[test]
fn a_killed_executive_carries_the_mission_on_from_its_journal() {
    let _serial = serial();
    let (dir, manifest, prefix) = journalled_mission("journal_ex");
    let mut up = start_mission(&dir, &manifest, &prefix, &[]);
    let log = || log_of(&dir);
    wait_driving(&prefix, 1, &log);
    // The journal holds the first goal as ended, the other three pending.
    let journal = journal_in(&dir).unwrap_or_else(|| panic!("no journal; log:\n{}", log()));
    assert_eq!(journal["ended"].as_array().unwrap().len(), 1, "{journal}");
    assert_eq!(journal["pending"].as_array().unwrap().len(), 3, "{journal}");
    let health = echo_one("health", &prefix, "5", &log());
    let executive = health["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["process"] == "executive")
        .expect("an executive")["pid"]
        .as_u64()
        .unwrap() as u32;
    signal(executive, libc::SIGKILL);

    assert_whole_mission(&mut up, &dir);
}

#[test]
fn after_strata_up_is_killed_the_next_up_resumes_the_mission_from_its_journal() {
    let _serial = serial();
    let (dir, manifest, prefix) = journalled_mission("journal_up");
    let mut up = start_mission(&dir, &manifest, &prefix, &[]);
    let log = || log_of(&dir);
    wait_driving(&prefix, 1, &log);
    // The supervisor dies at once (its children with it): nothing is cleaned, nothing written.
    signal(up.id(), libc::SIGKILL);
    let _ = up.wait();
    let journal = journal_in(&dir).unwrap_or_else(|| panic!("no journal; log:\n{}", log()));
    assert!(
        !journal["ended"].as_array().unwrap().is_empty(),
        "{journal}"
    );

    // The second life: the same manifest and prefix, as after a power cycle. Its summary
    // covers both lives: the goals the first one finished keep the figures it measured.
    let mut up = start_mission(&dir, &manifest, &prefix, &[]);
    assert_whole_mission(&mut up, &dir);
    let iox = strata_runtime::iox::IoxConfig::for_prefix(&prefix).expect("prefix");
    assert!(
        strata_runtime::iox::shm_files(&prefix).is_empty() && !iox.root_dir().exists(),
        "shared memory left behind"
    );
}
