//! `strata bench crowd` on a short seeded set, as a process test: the robot among walkers who
//! cross, walk along and turn back in its way never touches one while it moves.

use std::process::{Command, Stdio};
use std::time::Duration;

use crate::harness::*;

#[test]
fn among_walkers_the_robot_is_only_ever_touched_standing() {
    let _serial = serial();
    let dir = TempDir::new(&unique("crowd"));
    let manifest = std::fs::canonicalize(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/robot.toml"
    ))
    .expect("deploy/robot.toml");
    // Four consecutive worlds of seed 1's hundred (two with easy walkers, two with fast ones),
    // drawn by the day, not chosen by how they went: `STRATA_CROWD_FIRST=<n>` reruns a block.
    let first_world = std::env::var("STRATA_CROWD_FIRST")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or_else(|| {
            // The calendar date only picks which worlds run; nothing is timed by it.
            #[allow(clippy::disallowed_methods)]
            let days = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs() / 86_400);
            (days % 25) as usize * 4
        });
    eprintln!(
        "crowd worlds {first_world}..{} of seed 1 (rerun: STRATA_CROWD_FIRST={first_world})",
        first_world + 3
    );
    let mut runs = Vec::new();
    for first in first_world..first_world + 4 {
        let out = dir.0.join(format!("crowd-{first}.json"));
        let mut child = Command::new(STRATA)
            .args([
                "bench",
                "crowd",
                "--seed",
                "1",
                "--runs",
                "1",
                "--no-baseline",
                // A test of behaviors among walkers, on a perfect pose: the localizer's own
                // figures among people are `bench crowd --pose localizer`'s to measure.
                "--pose",
                "oracle",
                "--json",
            ])
            .args(["--first", &first.to_string(), "--time-scale", "3"])
            .arg("--manifest")
            .arg(&manifest)
            .arg("--keep")
            .arg(dir.0.join(format!("run-{first}")))
            .env("XDG_STATE_HOME", dir.0.join("state-home"))
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&out).expect("output file"))
            .stderr(Stdio::null())
            .spawn()
            .expect("start strata bench crowd");
        let status = wait_exit(&mut child, Duration::from_secs(240));
        let Some(status) = status else {
            signal(child.id(), libc::SIGKILL);
            let _ = child.wait();
            panic!("bench crowd world {first} did not end within 240 s");
        };
        assert!(status.success(), "exit {status:?}");
        let text = std::fs::read_to_string(&out).unwrap_or_default();
        let report: serde_json::Value =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("`{text}`: {e}"));
        runs.push(report["runs"][0].clone());
    }
    for r in &runs {
        assert_eq!(
            r["collisions_moving"], 0,
            "a collision with the robot moving: {r}"
        );
    }
    let succeeded = runs.iter().filter(|r| r["success"] == true).count();
    assert!(succeeded >= 3, "{succeeded} of 4 succeeded: {runs:?}");
    // Not a test of empty halls: the walkers came within half a metre of the robot's
    // footprint in at least one world.
    let close = runs
        .iter()
        .filter(|r| {
            r["min_walker_clearance_m"]
                .as_f64()
                .is_some_and(|c| c < 0.5)
        })
        .count();
    assert!(close >= 1, "{runs:?}");
}
