//! `strata up`: start, message flow across processes, restart, hang detection, restart budget,
//! clean shutdown, and recovery after a supervisor crash.

use std::time::Duration;

use strata_interfaces::msg::{ExitKind, SupervisedState};
use strata_runtime::clock::wait_until;
use strata_runtime::iox;

use crate::harness::*;

const UP: Duration = Duration::from_secs(30);

#[test]
fn deployment_moves_the_robot_and_stops_clean() {
    let _serial = serial();
    let mut d = Deployment::start("move", 2.0, "", SIM_AND_TELEOP);
    let health = d.wait_running(UP);
    let pids: Vec<u32> = health
        .processes
        .as_slice()
        .unwrap()
        .iter()
        .map(|p| p.pid)
        .collect();
    // teleop's cmd_vel crosses to the sim process, whose ground truth crosses back to us.
    let moved = d.wait_ground_truth(UP, |gt| gt.pose.x_m > 0.2 && gt.twist.v_mps > 0.1);
    assert!(moved.is_some(), "the robot never moved; log:\n{}", d.log());
    let status = d.stop();
    assert!(
        status.success(),
        "strata up exit: {status}; log:\n{}",
        d.log()
    );
    for pid in pids {
        assert!(!pid_alive(pid), "process {pid} outlived the deployment");
    }
    d.assert_clean();
}

#[test]
fn killed_process_is_restarted_alone() {
    let _serial = serial();
    let mut d = Deployment::start("kill", 2.0, "", SIM_AND_TELEOP);
    let health = d.wait_running(UP);
    let sim_pid = process(&health, "sim").pid;
    let teleop_pid = process(&health, "teleop").pid;
    signal(sim_pid, libc::SIGKILL);
    let after = d
        .wait_health(UP, |h| {
            let sim = process(h, "sim");
            sim.n_restarts == 1
                && sim.pid != sim_pid
                && sim.state.get() == Ok(SupervisedState::Running)
        })
        .unwrap_or_else(|| panic!("sim was not restarted; log:\n{}", d.log()));
    assert_eq!(
        process(&after, "teleop").pid,
        teleop_pid,
        "one_for_one: teleop untouched"
    );
    // The restarted sim works: the robot moves again.
    let new_sim = process(&after, "sim").pid;
    assert!(pid_alive(new_sim));
    assert!(d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.1).is_some());
    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn hung_process_is_detected_and_restarted() {
    let _serial = serial();
    let mut d = Deployment::start("hang", 2.0, "heartbeat_timeout_ms = 500", SIM_AND_TELEOP);
    let health = d.wait_running(UP);
    let teleop_pid = process(&health, "teleop").pid;
    signal(teleop_pid, libc::SIGSTOP);
    let after = d
        .wait_health(UP, |h| {
            let t = process(h, "teleop");
            t.n_restarts == 1
                && t.pid != teleop_pid
                && t.state.get() == Ok(SupervisedState::Running)
        })
        .unwrap_or_else(|| panic!("hung teleop was not replaced; log:\n{}", d.log()));
    assert!(!pid_alive(teleop_pid), "the hung process was killed");
    assert_eq!(
        process(&after, "teleop").last_exit.get(),
        Ok(ExitKind::Hung),
        "killed for its missed heartbeat"
    );
    assert_eq!(process(&after, "sim").n_restarts, 0);
    assert!(d.stop().success());
    d.assert_clean();
}

#[test]
fn spent_restart_budget_stops_the_deployment() {
    let _serial = serial();
    let mut d = Deployment::start(
        "budget",
        2.0,
        "max_restarts = 2\nrestart_window_s = 600.0\nrestart_delay_ms = 10",
        SIM_AND_TELEOP,
    );
    let mut pid = process(&d.wait_running(UP), "sim").pid;
    for round in 0..3 {
        signal(pid, libc::SIGKILL);
        if round == 2 {
            break;
        }
        let h = d
            .wait_health(UP, |h| {
                let s = process(h, "sim");
                s.pid != pid && s.pid != 0 && s.state.get() == Ok(SupervisedState::Running)
            })
            .unwrap_or_else(|| panic!("no restart in round {round}; log:\n{}", d.log()));
        pid = process(&h, "sim").pid;
    }
    let status = d.wait_exit(UP);
    assert_eq!(
        status.code(),
        Some(2),
        "budget exhaustion exits with 2 (and with nothing else); log:\n{}",
        d.log()
    );
    d.assert_clean();
}

#[test]
fn independent_faults_in_different_processes_do_not_spend_the_budget() {
    let _serial = serial();
    // Two restarts per process: sim, teleop, sim, teleop is two each, not a crash loop (and
    // four in all, under the deployment's default of three budgets).
    let mut d = Deployment::start(
        "faults",
        2.0,
        "max_restarts = 2\nrestart_window_s = 600.0\nrestart_delay_ms = 10",
        SIM_AND_TELEOP,
    );
    let mut health = d.wait_running(UP);
    for (round, name) in ["sim", "teleop", "sim", "teleop"].iter().enumerate() {
        let before = *process(&health, name);
        signal(before.pid, libc::SIGKILL);
        health = d
            .wait_health(UP, |h| {
                let p = process(h, name);
                p.n_restarts == before.n_restarts + 1
                    && p.pid != before.pid
                    && h.processes
                        .as_slice()
                        .unwrap()
                        .iter()
                        .all(|p| p.state.get() == Ok(SupervisedState::Running))
            })
            .unwrap_or_else(|| panic!("{name} not restarted in round {round}; log:\n{}", d.log()));
    }
    assert_eq!(process(&health, "sim").n_restarts, 2);
    assert_eq!(process(&health, "teleop").n_restarts, 2);
    assert!(
        d.stop().success(),
        "the deployment ran on; log:\n{}",
        d.log()
    );
    d.assert_clean();
}

#[test]
fn supervisor_crash_takes_children_along_and_next_up_cleans() {
    let _serial = serial();
    let mut d = Deployment::start("crash", 2.0, "", SIM_AND_TELEOP);
    let health = d.wait_running(UP);
    let pids: Vec<u32> = health
        .processes
        .as_slice()
        .unwrap()
        .iter()
        .map(|p| p.pid)
        .collect();
    signal(d.supervisor_pid(), libc::SIGKILL);
    let mut child = d.child.take().unwrap();
    let _ = child.wait();
    let gone = wait_until(Duration::from_secs(10), || {
        pids.iter().all(|&p| !pid_alive(p)).then_some(())
    });
    assert!(gone.is_some(), "children outlived their supervisor");
    assert!(
        !iox::shm_files(&d.prefix).is_empty(),
        "a crash leaves dead nodes' memory behind"
    );

    // A new supervisor on the same prefix cleans up and runs.
    let again = Deployment::start_manifest(
        TempDir::new(&format!("{}again", d.prefix)),
        d.manifest.clone(),
        d.prefix.clone(),
    );
    let mut again = again;
    let health = again.wait_running(UP);
    assert!(
        health.n_dead_nodes_cleaned > 0,
        "the dead nodes were cleaned: {health:?}"
    );
    assert!(again.stop().success());
    again.assert_clean();
}

#[test]
fn a_second_deployment_on_a_live_prefix_is_refused() {
    let _serial = serial();
    let mut d = Deployment::start("twice", 1.0, "", SIM_AND_TELEOP);
    d.wait_running(UP);
    let out = strata(
        &["up", d.manifest.to_str().unwrap(), "--prefix", &d.prefix],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is in use by a running deployment"), "{err}");
    // The first one is unharmed.
    assert!(d.wait_ground_truth(UP, |gt| gt.twist.v_mps > 0.1).is_some());
    assert!(d.stop().success());
    d.assert_clean();
}

/// `strata up … 2>&1 | head -3`: the reader of the deployment's output goes away, and logging
/// must not stop the robot. The deployment runs on, restarts what dies, and stops clean.
#[test]
fn a_closed_log_pipe_does_not_stop_the_deployment() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let _serial = serial();
    let prefix = unique("pipe");
    let dir = TempDir::new(&prefix);
    let manifest = dir.0.join("manifest.toml");
    std::fs::write(
        &manifest,
        manifest_text("pipe", &prefix, 1.0, "", SIM_AND_TELEOP),
    )
    .unwrap();
    // One pipe for both, as `2>&1 |` makes.
    let (reader, writer) = std::io::pipe().expect("pipe");
    let up = Command::new(STRATA)
        .arg("up")
        .arg(&manifest)
        .args(["--prefix", &prefix])
        .env("STRATA_LOG", "info")
        .stdin(Stdio::null())
        .stdout(writer.try_clone().unwrap())
        .stderr(writer)
        .spawn()
        .expect("start strata up");
    let mut lines = BufReader::new(reader).lines();
    for _ in 0..3 {
        lines.next().expect("a line").expect("readable");
    }
    // `head` exits: nobody reads any more.
    drop(lines);
    let mut d = Deployment {
        iox: strata_runtime::iox::IoxConfig::for_prefix(&prefix).unwrap(),
        dir,
        manifest,
        prefix,
        child: Some(up),
    };
    let health = d.wait_running(UP);
    let teleop = process(&health, "teleop").pid;
    // It still supervises (a restart logs plenty into the closed pipe) ...
    signal(teleop, libc::SIGKILL);
    let restarted = d.wait_health(UP, |h| {
        let p = process(h, "teleop");
        p.n_restarts == 1 && p.state.get() == Ok(SupervisedState::Running)
    });
    assert!(restarted.is_some(), "teleop was not restarted");
    // The lines nobody could read were dropped and counted.
    let counted = d.wait_health(UP, |h| h.n_output_lines_dropped > 0);
    assert!(counted.is_some(), "dropped lines are counted in health");
    let up = d.child.as_mut().unwrap();
    assert!(
        wait_exit(up, Duration::from_secs(2)).is_none(),
        "strata up died"
    );
    // ... and stops clean.
    let status = d.stop();
    assert!(status.success(), "exit {status:?}");
    d.assert_clean();
}

/// systemd's notify protocol against a socket of our own: `READY=1` only once every process
/// runs, `WATCHDOG=1` within the period asked for, `STOPPING=1` at the end.
#[test]
fn systemd_hears_ready_watchdog_and_stopping() {
    use std::os::unix::net::UnixDatagram;
    let _serial = serial();
    let prefix = unique("notify");
    let dir = TempDir::new(&prefix);
    let socket_path = dir.0.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).expect("bind the notify socket");
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let manifest = dir.0.join("manifest.toml");
    std::fs::write(
        &manifest,
        manifest_text("notify", &prefix, 2.0, "", SIM_AND_TELEOP),
    )
    .expect("write manifest");
    let mut d = Deployment::start_manifest_env(
        dir,
        manifest,
        prefix,
        &[],
        &[
            ("NOTIFY_SOCKET", socket_path.display().to_string()),
            // A watchdog of 1 s: the supervisor must beat every 0.5 s.
            ("WATCHDOG_USEC", "1000000".into()),
        ],
    );
    let receive = |want: &str, timeout: Duration| -> Option<(String, Vec<String>)> {
        let mut seen = Vec::new();
        let found = wait_until(timeout, || {
            let mut buf = [0u8; 512];
            let len = socket.recv(&mut buf).ok()?;
            let msg = String::from_utf8_lossy(&buf[..len]).into_owned();
            seen.push(msg.clone());
            msg.lines().any(|l| l == want).then_some(msg)
        });
        found.map(|m| (m, seen))
    };
    let (ready, before) =
        receive("READY=1", UP).unwrap_or_else(|| panic!("no READY=1; log:\n{}", d.log()));
    assert!(ready.contains("STATUS=all 2 processes ready"), "{ready}");
    assert!(
        before.iter().all(|m| !m.contains("READY=1") || m == &ready),
        "READY once: {before:?}"
    );
    // At READY every process was running (health is published every 100 ms, so look now).
    let health = d.wait_running(Duration::from_secs(5));
    assert!(health
        .processes
        .as_slice()
        .unwrap()
        .iter()
        .all(|p| p.n_restarts == 0));
    for beat in 0..3 {
        assert!(
            receive("WATCHDOG=1", Duration::from_millis(900)).is_some(),
            "watchdog beat {beat} missing; log:\n{}",
            d.log()
        );
    }
    let mut child = d.child.take().expect("running");
    signal(child.id(), libc::SIGTERM);
    assert!(
        receive("STOPPING=1", Duration::from_secs(10)).is_some(),
        "no STOPPING=1; log:\n{}",
        d.log()
    );
    let status = wait_exit(&mut child, Duration::from_secs(20)).expect("strata up exits");
    assert!(status.success(), "{status}");
    d.assert_clean();
}
