//! Recording and replay: the default mission recorded by a supervised `recorder`, read back by
//! `strata record info` and the `mcap` crate, replayed with `--replace sim` into a live
//! planner and behaviors, and in lock-step twice with the same commands.

use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;

use crate::harness::*;

/// The default example recording itself from the start (`[record]`: a supervised `recorder`
/// process) to `run.mcap` beside the manifest.
fn recorded_example(dir: &TempDir) -> std::path::PathBuf {
    let text = format!(
        "{}\n[record]\noutput = \"run.mcap\"\n",
        deploy_manifest("robot")
    );
    let path = dir.0.join("robot.toml");
    std::fs::write(&path, text).expect("write manifest");
    path
}

fn info(file: &std::path::Path) -> Value {
    strata_json(&["record", "info", file.to_str().unwrap(), "--json"])
}

/// The pose stream of a recording's Strata channel, stamps left out.
fn poses(file: &std::path::Path) -> Vec<(f64, f64, f64)> {
    let bytes = std::fs::read(file).expect("recording");
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("a whole message"))
        .filter(|m| m.channel.topic == "pose")
        .map(|m| {
            let v: Value = serde_json::from_slice(&m.data).expect("wire JSON");
            let p = &v["pose"];
            (
                p["x_m"].as_f64().unwrap(),
                p["y_m"].as_f64().unwrap(),
                p["theta_rad"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// Reads a recording with Python's `mcap` package: every message (JSON), the summary's
/// statistics and the attachments, printed as one JSON object.
const PYTHON_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    counts = {}
    for schema, channel, message in reader.iter_messages():
        assert schema.encoding == "jsonschema", schema.encoding
        json.loads(message.data)
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    names = [a.name for a in reader.iter_attachments()]
print(json.dumps({"messages": summary.statistics.message_count, "counts": counts,
                  "attachments": names}))
"#;

/// Runs `strata replay FILE --manifest M ARGS --exit-when-done --json` to its end, logs in
/// `{label}.log`; returns its JSON outcome.
fn replay(
    dir: &TempDir,
    file: &std::path::Path,
    manifest: &std::path::Path,
    args: &[&str],
    label: &str,
) -> Value {
    let out = std::fs::File::create(dir.0.join(format!("{label}.json"))).unwrap();
    let err = std::fs::File::create(dir.0.join(format!("{label}.log"))).unwrap();
    let mut child = Command::new(STRATA)
        .arg("replay")
        .arg(file)
        .arg("--manifest")
        .arg(manifest)
        .args(args)
        .args([
            "--zenoh-listen",
            "tcp/127.0.0.1:0",
            "--exit-when-done",
            "--json",
        ])
        .env("STRATA_LOG", "info")
        .env("XDG_STATE_HOME", dir.0.join(format!("state-{label}")))
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("start strata replay");
    let log = || std::fs::read_to_string(dir.0.join(format!("{label}.log"))).unwrap_or_default();
    let status = wait_exit(&mut child, Duration::from_secs(300));
    if status.is_none() {
        signal(child.id(), libc::SIGKILL);
        let _ = child.wait();
    }
    assert!(
        status.is_some_and(|s| s.success()),
        "{label}: {status:?}\n{}",
        log()
    );
    let text = std::fs::read_to_string(dir.0.join(format!("{label}.json"))).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{label}: {e}: {text}\n{}", log()))
}

#[test]
fn the_default_mission_is_recorded_read_back_and_replayed_into_live_navigation() {
    let _serial = serial();
    let dir = TempDir::new(&unique("record"));
    let manifest = recorded_example(&dir);
    let prefix = unique("rec");
    let mut child = start_mission_at(&dir, &manifest, &prefix, &[], "3");
    let status = wait_exit(&mut child, Duration::from_secs(300));
    assert!(
        status.is_some_and(|s| s.success()),
        "the recorded mission: {status:?}\n{}",
        log_of(&dir)
    );
    let file = dir.0.join("run.mcap");
    let recorded = info(&file);
    assert_eq!(recorded["complete"], true, "{recorded}");
    assert_eq!(
        recorded["deployment"]["prefix"],
        prefix.as_str(),
        "{recorded}"
    );
    assert_eq!(recorded["deployment"]["time_scale"], "3", "{recorded}");

    // Offline: the localizer on the recording itself, and on its Carmen export, read back by
    // the same reader as Radish's logs; a map built from the export's true poses.
    let world = std::fs::canonicalize(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/worlds/default.toml"
    ))
    .unwrap();
    let carmen = dir.0.join("run.log");
    let out = strata(
        &[
            "record",
            "export",
            file.to_str().unwrap(),
            "--carmen",
            carmen.to_str().unwrap(),
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for log in [&file, &carmen] {
        let lines = strata_json_lines(&[
            "localize",
            "run",
            "--map",
            world.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
            "--truth-from-log",
            "--initial-pose-from-log",
            // The shipped manifests' settings.
            "--mcl",
            "alpha1 = 0.05, alpha2 = 0.05, alpha3 = 0.05, alpha4 = 0.05, sigma_hit = 0.05, update_min_d = 0.1, update_min_a = 0.1",
            "--json",
        ]);
        assert!(
            lines.len() > 50,
            "{}: {} estimates",
            log.display(),
            lines.len()
        );
        let errors: Vec<f64> = lines.iter().filter_map(|l| l["error_m"].as_f64()).collect();
        let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(rmse <= 0.10, "{}: RMSE {rmse} m", log.display());
    }
    let built = strata_json(&[
        "map",
        "from-log",
        "--log",
        carmen.to_str().unwrap(),
        "--out",
        dir.0.join("built.yaml").to_str().unwrap(),
        "--json",
    ]);
    assert!(built["occupied_cells"].as_u64().unwrap() > 100, "{built}");
    assert!(dir.0.join("built.pgm").exists());
    let channel = |i: &Value, topic: &str| -> u64 {
        i["channels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["topic"] == topic)
            .and_then(|c| c["messages"].as_u64())
            .unwrap_or(0)
    };
    // Strata's own channels and the Foxglove view of the same data.
    for topic in [
        "pose",
        "scan",
        "path",
        "map",
        "cmd_vel",
        "health",
        "robot",
        "mission_status",
    ] {
        assert!(channel(&recorded, topic) > 0, "{topic}: {recorded}");
    }
    for topic in [
        "/robot1/scan",
        "/robot1/tf",
        "/robot1/map",
        "/robot1/path",
        "/robot1/footprint",
    ] {
        assert!(channel(&recorded, topic) > 0, "{topic}: {recorded}");
    }
    let attachments = recorded["attachments"].as_array().unwrap();
    assert!(
        attachments.iter().any(|a| a == "manifest.toml"),
        "{recorded}"
    );
    assert!(
        attachments.iter().any(|a| a == "config/planner.toml"),
        "{recorded}"
    );
    // Every sample taken is written or counted as dropped (a loaded machine drops; the robot
    // never waits for the recorder).
    let (drops, taken) = (&recorded["drops"], &recorded["taken"]);
    for (topic, n) in taken.as_object().expect("totals of a finished recording") {
        let written = channel(&recorded, topic);
        assert_eq!(
            written + drops[topic].as_u64().unwrap(),
            n.as_u64().unwrap(),
            "{topic}: {recorded}"
        );
    }

    // The Foxglove view decodes against the schemas the file carries.
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert!(!summary.chunk_indexes.is_empty());
    let mut n_view = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let schema: Value = serde_json::from_slice(&schema.data).unwrap();
        let value: Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic.starts_with('/') {
            for (key, _) in schema["properties"].as_object().into_iter().flatten() {
                assert!(
                    value.get(key).is_some(),
                    "{}: no `{key}` in {value}",
                    m.channel.topic
                );
            }
            n_view += 1;
        }
    }
    assert!(n_view > 100);

    // Replayed in place of the simulator and the localizer: the planner and behaviors run live
    // on the recorded scans and poses, and a recorder in the replay keeps what they did.
    let replay_prefix = unique("rep");
    replay(
        &dir,
        &file,
        &manifest,
        &[
            "--replace",
            "sim,localization",
            "--speed",
            "3",
            "--prefix",
            &replay_prefix,
        ],
        "replay",
    );
    let replayed_file = dir.0.join("run.replay.mcap");
    let replayed = info(&replayed_file);
    assert!(channel(&replayed, "cmd_vel") > 50, "{replayed}");
    assert!(channel(&replayed, "path") > 0, "{replayed}");
    // The poses the live tiers saw are the recorded ones, value for value.
    let bits = |p: &(f64, f64, f64)| (p.0.to_bits(), p.1.to_bits(), p.2.to_bits());
    let (a, b) = (poses(&file), poses(&replayed_file));
    let recorded_poses: std::collections::HashSet<_> = a.iter().map(bits).collect();
    assert!(b.len() > a.len() / 2, "{} of {} poses", b.len(), a.len());
    assert!(b.iter().all(|p| recorded_poses.contains(&bits(p))));

    // Lock-step, twice, with every input of behaviors from the recording: behaviors compute
    // the same commands, bit for bit, however the machine's load moved the two runs.
    let step_prefix = unique("stp");
    let mut streams = Vec::new();
    for run in ["step1", "step2"] {
        let commands = dir.0.join(format!("{run}.jsonl"));
        let outcome = replay(
            &dir,
            &file,
            &manifest,
            &[
                "--replace",
                "sim,motion,localization,planner,executive",
                "--step",
                "--commands",
                commands.to_str().unwrap(),
                "--prefix",
                &step_prefix,
            ],
            run,
        );
        assert_eq!(outcome["job_done"], "replay", "{outcome}");
        assert_eq!(outcome["success"], true, "{outcome}");
        streams.push(std::fs::read_to_string(&commands).expect("the steps' commands"));
    }
    assert!(streams[0] == streams[1], "two lock-step replays differ");
    let steps: Vec<Value> = streams[0]
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    // A step per command behaviors gave in the recording, each answered with one.
    assert_eq!(steps.len() as u64, channel(&recorded, "cmd_vel"));
    let mut moving = 0;
    for (k, step) in steps.iter().enumerate() {
        let replayed = &step["command"]["cmd_vel"];
        assert_eq!(replayed["header"]["seq"], k as u64, "{step}");
        assert_eq!(replayed["header"]["stamp_ns"], step["now_ns"], "{step}");
        assert_eq!(
            step["recorded"]["cmd_vel"]["header"]["stamp_ns"],
            step["now_ns"]
        );
        if replayed["twist"]["v_mps"].as_f64().unwrap() > 0.1 {
            moving += 1;
        }
    }
    assert!(
        moving > steps.len() / 4,
        "{moving} of {} steps drove",
        steps.len()
    );

    // Nothing of any deployment is left behind, and the derived manifests are gone.
    for p in [&prefix, &replay_prefix, &step_prefix] {
        assert!(
            strata_runtime::iox::shm_files(p).is_empty(),
            "{p} left shared memory"
        );
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir.0)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(".replay-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// Python's `mcap` package, an independent reader (`.ci/run` installs it in a venv and names its
/// interpreter in `STRATA_MCAP_PYTHON`), reads a recording of the default mission as
/// `strata record info` does: the same messages per channel and the manifest attached.
#[test]
#[ignore = "needs STRATA_MCAP_PYTHON, a Python with the mcap package"]
fn python_mcap_reads_a_recording_as_strata_does() {
    let python = std::env::var("STRATA_MCAP_PYTHON")
        .expect("STRATA_MCAP_PYTHON names a Python interpreter with the `mcap` package");
    let _serial = serial();
    let dir = TempDir::new(&unique("recpy"));
    let manifest = recorded_example(&dir);
    let mut child = start_mission_at(&dir, &manifest, &unique("rpy"), &[], "3");
    let status = wait_exit(&mut child, Duration::from_secs(300));
    assert!(
        status.is_some_and(|s| s.success()),
        "the recorded mission: {status:?}\n{}",
        log_of(&dir)
    );
    let file = dir.0.join("run.mcap");
    let recorded = info(&file);
    let out = Command::new(python)
        .args(["-c", PYTHON_READER])
        .arg(&file)
        .output()
        .expect("run Python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: Value = serde_json::from_slice(&out.stdout).expect("the reader's JSON");
    assert_eq!(read["messages"], recorded["messages"], "{read}");
    for c in recorded["channels"].as_array().unwrap() {
        assert_eq!(
            read["counts"][c["topic"].as_str().unwrap()],
            c["messages"],
            "{read}"
        );
    }
    assert!(read["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a == "manifest.toml"));
}

#[test]
fn replay_and_info_refuse_bad_files_by_name_and_leave_them_alone() {
    let dir = TempDir::new(&unique("recbad"));
    let bad = dir.0.join("bad.mcap");
    std::fs::write(&bad, b"this is not a recording").unwrap();
    let out = strata(&["record", "info", bad.to_str().unwrap()], None);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not an MCAP file"), "{err}");
    let manifest = dir.0.join("robot.toml");
    std::fs::write(&manifest, deploy_manifest("robot")).unwrap();
    let out = strata(
        &[
            "replay",
            bad.to_str().unwrap(),
            "--manifest",
            manifest.to_str().unwrap(),
        ],
        None,
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not an MCAP file"), "{err}");
    assert_eq!(std::fs::read(&bad).unwrap(), b"this is not a recording");
}

#[test]
fn bench_record_measures_the_motion_loop_with_the_recorder_off_and_on() {
    let _serial = serial();
    let out = strata(
        &[
            "bench",
            "record",
            "--manifest",
            "deploy/robot.toml",
            "--seconds",
            "2",
            "--rounds",
            "1",
            "--json",
        ],
        Some(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .as_path(),
        ),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let settings = report["settings"].as_array().unwrap();
    let names: Vec<&str> = settings
        .iter()
        .map(|s| s["recorder"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "off",
            "zstd",
            "lz4",
            "none",
            "off+image",
            "zstd+image",
            "none+image"
        ]
    );
    for s in settings {
        // Motion control runs at 200 Hz whatever the recorder does: the period's median within
        // a 2x band of its 5 ms, and its p99 not a stall (10x); load moves the p99, a starved
        // loop or a figure in the wrong unit would not pass.
        let (p50, p99) = (
            s["period_p50_ms"].as_f64().unwrap(),
            s["period_p99_ms"].as_f64().unwrap(),
        );
        assert!(
            (2.5..=10.0).contains(&p50) && (p50..=50.0).contains(&p99),
            "{s}"
        );
        if !s["recorder"].as_str().unwrap().starts_with("off") {
            assert!(s["throughput_mb_s"].as_f64().unwrap() > 0.0, "{s}");
            assert!(s["mb_per_minute"].as_f64().unwrap() > 0.0, "{s}");
            assert!(s["recorder_cpu"].as_f64().is_some(), "{s}");
        }
    }
    // Uncompressed is the largest; the camera's frames are recorded, and weigh.
    let size = |k: usize| settings[k]["mb_per_minute"].as_f64().unwrap();
    assert!(size(3) > size(1) && size(3) > size(2), "{report}");
    assert!(size(5) > size(1) && size(6) > size(3), "{report}");
    for k in [5, 6] {
        assert!(settings[k]["image_fps"].as_f64().unwrap() > 0.0, "{report}");
    }
}
