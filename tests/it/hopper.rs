//! The hopper (deploy/hopper.toml): a 1 kHz loop across the sim and hopper_control processes,
//! judged by the hopper record `strata up --exit-when-done --json` prints and by the plant's
//! ground truth (`hopper_state`). The profile runs at a quarter of real time: a sample's
//! millisecond of deployment time is 4 ms of wall time, which this shared 2-core machine keeps
//! where it does not always keep 1 ms (at 1x under load the loop misses deadlines, the actuator's
//! watchdog takes the leg and apexes stray by centimetres). The loop at real time is measured,
//! not asserted: `strata bench hopper`.

use std::time::Duration;

use strata_interfaces::catalogue::{HOPPER_STATE, HOPPER_STATUS};
use strata_interfaces::msg::HopperPhase;
use strata_runtime::clock::{wait_until, Stopwatch};
use strata_runtime::iox;

use crate::harness::*;

const UP: Duration = Duration::from_secs(30);

/// deploy/hopper.toml with its profile replaced.
fn hopper_manifest(dir: &TempDir, profile: &str) -> std::path::PathBuf {
    let text = deploy_manifest("hopper");
    let start = text.find("profile = [").expect("profile");
    let end = start + text[start..].find(']').expect("end of profile") + 1;
    let text = format!("{}profile = {profile}{}", &text[..start], &text[end..]);
    let path = dir.0.join("hopper.toml");
    std::fs::write(&path, text).expect("write manifest");
    path
}

#[test]
fn the_hopper_regulates_its_apex_to_each_target_of_the_profile() {
    let _serial = serial();
    let prefix = unique("hop");
    let dir = TempDir::new(&prefix);
    let manifest = hopper_manifest(
        &dir,
        "[{ apex_m = 0.80, hops = 7 }, { apex_m = 0.90, hops = 7 }, { apex_m = 0.75, hops = 7 }]",
    );
    let plot = dir.0.join("hopper.png");
    let mut child = start_mission_at(
        &dir,
        &manifest,
        &prefix,
        &["--plot".as_ref(), plot.as_os_str()],
        "0.25",
    );
    let status = wait_exit(&mut child, Duration::from_secs(300)).unwrap_or_else(|| {
        signal(child.id(), libc::SIGKILL);
        let _ = child.wait();
        panic!(
            "the profile did not end within 300 s; log:\n{}",
            log_of(&dir)
        )
    });
    let report = summary_of(&dir);
    let hopper = &report["hopper"];
    let steps = hopper["steps"].as_array().expect("steps");
    let targets: Vec<f64> = steps
        .iter()
        .map(|s| s["target_m"].as_f64().unwrap())
        .collect();
    assert_eq!(targets, [0.80, 0.90, 0.75], "{report}");
    for s in steps {
        assert_eq!(s["hops"], 7, "{s}");
        let settled = s["settled_after_hops"].as_u64();
        assert!(
            settled.is_some_and(|n| n <= 5),
            "step {s}: not within 1 mm within 5 hops; report {report}"
        );
        assert!(s["max_error_after_settling_mm"].as_f64().unwrap() <= 1.0);
    }
    // The step down saturates the leg setting: §7's noise-free sequence is on target on hop 3.
    assert!(
        steps[2]["settled_after_hops"].as_u64().unwrap() >= 2,
        "{report}"
    );
    assert_eq!(hopper["n_bottomed_out"], 0);
    let samples = hopper["loop_latency"]["n"].as_u64().unwrap();
    assert!(samples > 10_000, "{report}");
    // The loop kept up: the actuator's watchdog took the leg only before the first command (at
    // most once), and at most 1 % of the 1 kHz deadlines were missed on this loaded machine.
    assert!(
        hopper["n_watchdog_holds"].as_u64().unwrap() <= 1,
        "{report}"
    );
    let missed = hopper["n_missed_deadlines"].as_u64().unwrap();
    assert!(
        missed * 100 <= samples,
        "{missed} missed of {samples}: {report}"
    );
    assert_eq!(report["job_done"], "hopper_control");
    assert_eq!(report["success"], true);
    assert!(
        status.success(),
        "strata up exit: {status}; log:\n{}",
        log_of(&dir)
    );
    let img = image::open(&plot).expect("the plot is a PNG");
    assert_eq!((img.width(), img.height()), (1400, 600));
    assert!(
        iox::shm_files(&prefix).is_empty(),
        "shared memory left behind"
    );
}

#[test]
fn a_killed_controller_leaves_the_leg_held_and_the_restarted_one_waits_for_a_touchdown() {
    let _serial = serial();
    let prefix = unique("hopkill");
    let dir = TempDir::new(&prefix);
    let manifest = hopper_manifest(&dir, "[{ apex_m = 0.85, hops = 1000 }]");
    // The controller writes its progress on a helper thread after each hop: the kill below
    // waits until the file holds the hops the status said were flown.
    let progress = state_dir_of(&dir, &prefix).join(strata_runtime::state::HOPPER_PROGRESS);
    let saved = || -> u32 {
        std::fs::read_to_string(&progress)
            .ok()
            .and_then(|t| t.trim().parse().ok())
            .unwrap_or(0)
    };
    let mut d = Deployment::start_manifest(dir, manifest, prefix);
    let health = d.wait_running(UP);
    let controller = process(&health, "hopper_control").pid;
    let seen = d.with_node(|node| {
        let truth = node.subscriber(HOPPER_STATE).ok()?;
        let status = node.subscriber(HOPPER_STATUS).ok()?;
        let mut last = None;
        let mut next =
            |timeout: Duration,
             cond: &mut dyn FnMut(&strata_interfaces::msg::HopperState) -> bool| {
                wait_until(timeout, || {
                    while let Ok(Some(s)) = truth.receive() {
                        last = Some(s);
                        if cond(&s) {
                            return Some(s);
                        }
                    }
                    None
                })
            };
        // Hopping under control, on target, then killed in the descent.
        let on_target = next(UP, &mut |s| {
            s.n_apexes >= 6
                && s.actuator_holding.get() == Ok(false)
                && (s.last_apex_m - 0.85).abs() < 1e-3
        })?;
        next(UP, &mut |s| s.phase.get() == Ok(HopperPhase::Descent))?;
        let mut flown_before = 0;
        while let Ok(Some(s)) = status.receive() {
            flown_before = s.profile_hops_flown;
        }
        wait_until(Duration::from_secs(2), || {
            (saved() >= flown_before).then_some(())
        })?;
        signal(controller, libc::SIGKILL);
        let killed = Stopwatch::start();
        let held = next(Duration::from_secs(2), &mut |s| {
            s.actuator_holding.get() == Ok(true)
        })?;
        let hold_ms = killed.elapsed().as_secs_f64() * 1e3;
        // The restarted controller commands nothing until it has seen a touchdown: the
        // actuator is released in stance.
        let released = next(Duration::from_secs(20), &mut |s| {
            s.actuator_holding.get() == Ok(false)
        })?;
        // The successor (its first status: no lift-off seen yet) carried on the profile where
        // its predecessor was.
        let resumed = wait_until(Duration::from_secs(5), || {
            let mut flown = None;
            while let Ok(Some(s)) = status.receive() {
                if s.n_liftoffs == 0 {
                    flown = Some(s.profile_hops_flown);
                }
            }
            flown
        });
        let apexes_at_release = released.n_apexes;
        let back = next(Duration::from_secs(30), &mut |s| {
            s.n_apexes >= apexes_at_release + 6 && (s.last_apex_m - 0.85).abs() < 1e-3
        });
        Some((
            on_target,
            held,
            hold_ms,
            released,
            back,
            last,
            flown_before,
            resumed,
        ))
    });
    let (_, held, hold_ms, released, back, last, flown_before, resumed) =
        seen.unwrap_or_else(|| panic!("the hopper never did what was expected; log:\n{}", d.log()));
    assert!(
        hold_ms < 500.0,
        "the watchdog took {hold_ms} ms to hold the leg"
    );
    assert!(held.n_bottomed_out == 0);
    assert!(
        flown_before >= 5,
        "hops flown before the kill: {flown_before}"
    );
    assert!(
        resumed.is_some_and(|f| f >= flown_before),
        "the restarted controller did not resume the profile: {flown_before} flown before, {resumed:?} after"
    );
    assert!(
        matches!(
            released.phase.get(),
            Ok(HopperPhase::Compression) | Ok(HopperPhase::Extension)
        ),
        "the restarted controller commanded before a touchdown: {released:?}"
    );
    assert!(
        back.is_some(),
        "the hop did not recover its target: {last:?}\n{}",
        d.log()
    );
    let last = last.unwrap();
    assert_eq!(last.n_bottomed_out, 0, "{last:?}");
    let health = d
        .wait_health(UP, |h| process(h, "hopper_control").n_restarts == 1)
        .expect("one restart");
    assert_eq!(process(&health, "sim").n_restarts, 0);
    let status = d.stop();
    assert!(
        status.success(),
        "strata up exit: {status}; log:\n{}",
        d.log()
    );
    d.assert_clean();
}
