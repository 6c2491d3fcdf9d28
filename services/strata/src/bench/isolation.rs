//! `strata bench isolation`: whether the robot's loops notice the remote side.
//!
//! One run, four states, each a fresh deployment of the same manifest measured over the same
//! stretch of its mission:
//! 1. `no_bridge` — the manifest with its bridge process taken out;
//! 2. `viewer` — the bridge, and a `strata view` connected to it;
//! 3. `viewer_stopped` — the same, with the viewer SIGSTOPped for the whole window;
//! 4. `link_cut` — the same, with the link between robot and viewer down for the window.
//!
//! The robot's deployment runs in one network namespace and the viewer in another, joined by a
//! veth pair; the cut is `ip link set <veth> down` on the robot's side. Both namespaces are
//! made here and removed on the way out, so this needs root (`ip netns`).
//!
//! In each state the motion-control loop's period is read from `wheel_cmd` arrivals and the
//! behaviors cycle from `local_trajectory` arrivals (one per cycle), in this process, over
//! iceoryx2 (shared memory does not care about network namespaces). After the link comes back,
//! the time until the viewer reports the robot online again (fresh pose) is measured.

use std::io::BufRead;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use serde::Serialize;
use strata_interfaces::catalogue::{LOCAL_TRAJECTORY, WHEEL_CMD};
use strata_runtime::clock::{monotonic_ns, wait_until, Stopwatch};
use strata_runtime::node::{Input, Ipc};
use strata_runtime::{signals, Clock, Node};

use crate::child::{load_with_motion, start_in, wait_all_running, Running};
use strata_core::stats::percentile;

/// Options of `strata bench isolation` (the deployment needs motion, behaviors and a bridge
/// process).
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    #[command(flatten)]
    pub deployment: crate::bench::args::MeasuredDeployment,
    /// Rounds: each runs the four states once, in order, so noise is seen per state.
    #[arg(long, default_value_t = 1)]
    pub rounds: usize,
    /// The bridge's port inside the robot's namespace.
    #[arg(long, default_value_t = 7447)]
    pub port: u16,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// A loop's period over one window, milliseconds (deployment time).
#[derive(Debug, Clone, Serialize)]
pub struct Periods {
    /// Periods measured.
    pub samples: usize,
    /// Median.
    pub p50_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Longest.
    pub max_ms: f64,
}

/// One state's figures.
#[derive(Debug, Clone, Serialize)]
pub struct StateReport {
    /// `no_bridge`, `viewer`, `viewer_stopped` or `link_cut`.
    pub state: &'static str,
    /// Its round, from 0.
    pub round: usize,
    /// The motion-control loop (`wheel_cmd`).
    pub motion: Periods,
    /// The behaviors cycle (`local_trajectory`).
    pub behaviors: Periods,
    /// The viewer's last reported presence of the robot at the end of the window.
    pub viewer_presence: Option<String>,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The manifest measured.
    pub manifest: String,
    /// Window per state, seconds.
    pub seconds: f64,
    /// The states, in order, round after round.
    pub states: Vec<StateReport>,
    /// Per state over the rounds: the spread of the p99s.
    pub summary: Vec<Spread>,
    /// After the cut link came back: seconds until the viewer reported the robot online (the
    /// slowest round; none if it did not in some round).
    pub link_back_online_s: Option<f64>,
}

/// One state's p99s over the rounds, milliseconds: median, least, most.
#[derive(Debug, Clone, Serialize)]
pub struct Spread {
    /// The state.
    pub state: &'static str,
    /// Motion period p99: [median, min, max] over the rounds.
    pub motion_p99_ms: [f64; 3],
    /// Behaviors cycle p99: [median, min, max] over the rounds.
    pub behaviors_p99_ms: [f64; 3],
}

fn spread(mut values: Vec<f64>) -> [f64; 3] {
    values.sort_by(f64::total_cmp);
    [
        percentile(&values, 50.0),
        values.first().copied().unwrap_or(0.0),
        values.last().copied().unwrap_or(0.0),
    ]
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    NoBridge,
    Viewer,
    ViewerStopped,
    LinkCut,
}

impl State {
    const ALL: [State; 4] = [
        State::NoBridge,
        State::Viewer,
        State::ViewerStopped,
        State::LinkCut,
    ];

    fn name(self) -> &'static str {
        match self {
            State::NoBridge => "no_bridge",
            State::Viewer => "viewer",
            State::ViewerStopped => "viewer_stopped",
            State::LinkCut => "link_cut",
        }
    }
}

/// Runs `strata bench isolation`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if !(options.deployment.seconds.is_finite() && options.deployment.seconds >= 1.0) {
        bail!("--seconds must be at least 1");
    }
    if options.rounds == 0 || options.rounds > 100 {
        bail!("--rounds must be between 1 and 100");
    }
    // SAFETY: plain syscall.
    if unsafe { libc::geteuid() } != 0 {
        bail!("bench isolation makes network namespaces (ip netns): run it as root");
    }
    signals::install()?;
    let (manifest, _, _, _) = load_with_motion(&options.deployment.manifest)?;
    let bridge = manifest
        .processes
        .iter()
        .find(|p| p.service == "bridge")
        .context("the manifest has no bridge process")?
        .name
        .clone();
    if !manifest.processes.iter().any(|p| p.service == "behaviors") {
        bail!("the manifest has no behaviors process");
    }
    let text = std::fs::read_to_string(&options.deployment.manifest)?;
    let mut with_bridge: toml::Table = toml::from_str(&text)?;
    // Its copies go to the bench's own folder, never beside the shipped manifests.
    crate::mission_run::absolute_paths(
        &mut with_bridge,
        &crate::mission_run::base_dir(&options.deployment.manifest)?,
    );
    let without_bridge = remove_process(with_bridge.clone(), &bridge);

    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("strata-bench-isolation-{pid}"));
    std::fs::create_dir_all(&dir)?;
    let net = Namespaces::create(pid)?;
    let mut states = Vec::new();
    let mut back_online: Vec<Option<f64>> = Vec::new();
    let runs = (0..options.rounds).flat_map(|r| State::ALL.into_iter().map(move |s| (r, s)));
    let result = (|| -> anyhow::Result<()> {
        for (k, (round, state)) in runs.enumerate() {
            if signals::termination_requested() {
                bail!("interrupted");
            }
            let doc = if state == State::NoBridge {
                &without_bridge
            } else {
                &with_bridge
            };
            let copy = dir.join(format!("manifest-{k}.toml"));
            std::fs::write(&copy, toml::to_string(doc)?)?;
            let prefix = format!("benchiso{pid}_{k}_");
            let measured = measure_state(
                state,
                &copy,
                &dir,
                &prefix,
                &net,
                options,
                manifest.time_scale,
            );
            let _ = std::fs::remove_file(&copy);
            let (mut report, online) = measured?;
            report.round = round;
            if state == State::LinkCut {
                back_online.push(online);
            }
            states.push(report);
        }
        Ok(())
    })();
    drop(net);
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    let summary = State::ALL
        .iter()
        .map(|state| {
            let of = |f: &dyn Fn(&StateReport) -> f64| {
                spread(
                    states
                        .iter()
                        .filter(|s| s.state == state.name())
                        .map(f)
                        .collect(),
                )
            };
            Spread {
                state: state.name(),
                motion_p99_ms: of(&|s| s.motion.p99_ms),
                behaviors_p99_ms: of(&|s| s.behaviors.p99_ms),
            }
        })
        .collect();
    let slowest = back_online
        .iter()
        .try_fold(0.0f64, |worst, s| s.map(|s| worst.max(s)));
    let report = Report {
        manifest: options.deployment.manifest.display().to_string(),
        seconds: options.deployment.seconds,
        states,
        summary,
        link_back_online_s: slowest,
    };
    print(&report, options.json);
    Ok(())
}

fn print(report: &Report, json: bool) {
    if json {
        println!("{}", serde_json::to_string(report).unwrap_or_default());
        return;
    }
    println!(
        "loop periods with the remote side in four states ({} s each, deployment ms):",
        report.seconds
    );
    println!(
        "{:<15} {:>5} {:>8} {:>8} {:>8}   {:>8} {:>8} {:>8}   viewer",
        "state", "round", "motion", "p99", "max", "behav.", "p99", "max"
    );
    for s in &report.states {
        println!(
            "{:<15} {:>5} {:>8.3} {:>8.3} {:>8.3}   {:>8.3} {:>8.3} {:>8.3}   {}",
            s.state,
            s.round,
            s.motion.p50_ms,
            s.motion.p99_ms,
            s.motion.max_ms,
            s.behaviors.p50_ms,
            s.behaviors.p99_ms,
            s.behaviors.max_ms,
            s.viewer_presence.as_deref().unwrap_or("-")
        );
    }
    if report.states.len() > State::ALL.len() {
        println!("p99 over the rounds, median [min, max]:");
        for s in &report.summary {
            let [m, lo, hi] = s.motion_p99_ms;
            let [bm, blo, bhi] = s.behaviors_p99_ms;
            println!(
                "{:<15} motion {m:.3} [{lo:.3}, {hi:.3}]   behaviors {bm:.3} [{blo:.3}, {bhi:.3}]",
                s.state
            );
        }
    }
    match report.link_back_online_s {
        Some(s) => println!("after the link came back the viewer had the robot online in {s:.2} s"),
        None => println!("after the link came back the viewer did not report the robot online"),
    }
}

/// The manifest without process `name` (and without it in anyone's `depends_on`).
fn remove_process(mut doc: toml::Table, name: &str) -> toml::Table {
    if let Some(toml::Value::Array(processes)) = doc.get_mut("process") {
        processes.retain(|p| p.get("name").and_then(|n| n.as_str()) != Some(name));
        for p in processes.iter_mut() {
            if let Some(toml::Value::Array(deps)) = p.get_mut("depends_on") {
                deps.retain(|d| d.as_str() != Some(name));
            }
        }
    }
    doc
}

fn measure_state(
    state: State,
    manifest: &Path,
    dir: &Path,
    prefix: &str,
    net: &Namespaces,
    options: &Options,
    scale: f64,
) -> anyhow::Result<(StateReport, Option<f64>)> {
    let listen = format!("tcp/{}:{}", Namespaces::ROBOT_ADDR, options.port);
    let running = start_in(manifest, dir, prefix, Some(&net.robot), &listen)?;
    let node = Node::create(
        &format!("bench-isolation-{}", std::process::id()),
        &running.iox,
        Clock::start(1.0)?,
    )?;
    wait_up(&node, &running)?;
    let mut viewer = if state == State::NoBridge {
        None
    } else {
        let mut v = Viewer::start(net, options.port)?;
        if v.wait_for("online", Duration::from_secs(30)).is_none() {
            bail!(
                "the viewer never saw the robot online; deployment log:\n{}",
                running.log_text()
            );
        }
        Some(v)
    };
    // Settle: the mission under way, the viewer's first burst of latched state over.
    strata_runtime::clock::pause(Duration::from_secs(2));
    match (state, &viewer) {
        (State::ViewerStopped, Some(v)) => v.signal(libc::SIGSTOP),
        (State::LinkCut, _) => net.link(false)?,
        _ => {}
    }
    let windows = record(&node, Duration::from_secs_f64(options.deployment.seconds));
    // What the viewer made of the robot by the end of the window.
    let viewer_presence = viewer.as_mut().and_then(|v| {
        v.drain();
        v.last.clone()
    });
    let mut online_after = None;
    match (state, &mut viewer) {
        (State::ViewerStopped, Some(v)) => v.signal(libc::SIGCONT),
        (State::LinkCut, Some(v)) => {
            net.link(true)?;
            let watch = Stopwatch::start();
            online_after = v
                .wait_for("online", Duration::from_secs(20))
                .map(|_| watch.elapsed().as_secs_f64());
        }
        _ => {}
    }
    drop(viewer);
    drop(node);
    let log = running.log_text();
    running.stop()?;
    let (motion, behaviors) = windows?;
    let report = StateReport {
        state: state.name(),
        round: 0,
        motion: periods(&motion, scale)
            .with_context(|| format!("{}: wheel_cmd; log:\n{log}", state.name()))?,
        behaviors: periods(&behaviors, scale)
            .with_context(|| format!("{}: local_trajectory; log:\n{log}", state.name()))?,
        viewer_presence,
    };
    Ok((report, online_after))
}

fn wait_up(node: &Node, running: &Running) -> anyhow::Result<()> {
    if wait_all_running(node, None, Duration::from_secs(30))?.is_none() {
        bail!(
            "the deployment did not come up; its log:\n{}",
            running.log_text()
        );
    }
    Ok(())
}

/// Arrival times of `wheel_cmd` and `local_trajectory` over `window`, monotonic ns.
fn record(node: &Node, window: Duration) -> anyhow::Result<(Vec<u64>, Vec<u64>)> {
    let wheel = node.subscriber(WHEEL_CMD)?;
    let trajectory = node.subscriber(LOCAL_TRAJECTORY)?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _w = waitset
        .attach_notification(wheel.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _t = waitset
        .attach_notification(trajectory.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _ = wheel.take_latest()?;
    let _ = trajectory.take_latest()?;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let watch = Stopwatch::start();
    while watch.elapsed() < window && !signals::termination_requested() {
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_millis(100),
            )
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        wheel.drain_notifications();
        trajectory.drain_notifications();
        let now = monotonic_ns();
        wheel.for_each(|_| a.push(now))?;
        trajectory.for_each(|_| b.push(now))?;
    }
    Ok((a, b))
}

fn periods(arrivals: &[u64], scale: f64) -> anyhow::Result<Periods> {
    if arrivals.len() < 10 {
        bail!("only {} samples arrived", arrivals.len());
    }
    let p = crate::bench::motion::sorted_periods_ms(arrivals, scale);
    Ok(Periods {
        samples: p.len(),
        p50_ms: percentile(&p, 50.0),
        p99_ms: percentile(&p, 99.0),
        max_ms: *p.last().unwrap_or(&0.0),
    })
}

/// Two network namespaces joined by a veth pair: the robot's (`ROBOT_ADDR`) and the viewer's.
/// Removed (with the pair) on drop.
struct Namespaces {
    robot: String,
    viewer: String,
    robot_link: String,
}

impl Namespaces {
    const ROBOT_ADDR: &'static str = "10.213.0.1";
    const VIEWER_ADDR: &'static str = "10.213.0.2";

    fn create(pid: u32) -> anyhow::Result<Self> {
        let net = Namespaces {
            robot: format!("strata-iso-r{pid}"),
            viewer: format!("strata-iso-v{pid}"),
            robot_link: format!("sir{pid}"),
        };
        let viewer_link = format!("siv{pid}");
        let robot_addr = format!("{}/30", Self::ROBOT_ADDR);
        let viewer_addr = format!("{}/30", Self::VIEWER_ADDR);
        let (r, v) = (net.robot.as_str(), net.viewer.as_str());
        let steps: Vec<Vec<&str>> = vec![
            vec!["netns", "add", r],
            vec!["netns", "add", v],
            vec!["-n", r, "link", "set", "lo", "up"],
            vec!["-n", v, "link", "set", "lo", "up"],
            vec![
                "-n",
                r,
                "link",
                "add",
                &net.robot_link,
                "type",
                "veth",
                "peer",
                "name",
                &viewer_link,
                "netns",
                v,
            ],
            vec!["-n", r, "addr", "add", &robot_addr, "dev", &net.robot_link],
            vec!["-n", v, "addr", "add", &viewer_addr, "dev", &viewer_link],
            vec!["-n", r, "link", "set", &net.robot_link, "up"],
            vec!["-n", v, "link", "set", &viewer_link, "up"],
        ];
        for args in steps {
            ip(&args)?;
        }
        Ok(net)
    }

    /// Brings the robot's end of the link up or down.
    fn link(&self, up: bool) -> anyhow::Result<()> {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.robot, "link", "set", &self.robot_link, state])
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the pair, and with it the other end.
        let _ = ip(&["netns", "del", &self.robot]);
        let _ = ip(&["netns", "del", &self.viewer]);
    }
}

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .context("cannot run `ip` (iproute2)")?;
    if !out.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// `strata view` in the viewer's namespace, its presence lines read on a thread.
struct Viewer {
    child: Child,
    lines: Receiver<String>,
    /// The last presence it reported.
    last: Option<String>,
}

impl Viewer {
    fn start(net: &Namespaces, port: u16) -> anyhow::Result<Self> {
        let mut child = Command::new("ip")
            .args(["netns", "exec", &net.viewer])
            .arg(std::env::current_exe()?)
            .args(["view", "--json", "--http", "127.0.0.1:0", "--foxglove"])
            .arg("127.0.0.1:0")
            .arg("--connect")
            .arg(format!("tcp/{}:{port}", Namespaces::ROBOT_ADDR))
            .env("STRATA_LOG", "error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start the viewer")?;
        let stdout = child.stdout.take().context("viewer stdout")?;
        let (tx, lines) = std::sync::mpsc::channel();
        strata_runtime::thread::spawn("bench-viewer-out", move || {
            for line in std::io::BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                let presence = serde_json::from_str::<serde_json::Value>(&line)
                    .ok()
                    .and_then(|v| v.get("presence")?.as_str().map(String::from));
                if let Some(p) = presence {
                    if tx.send(p).is_err() {
                        break;
                    }
                }
            }
        })?;
        Ok(Self {
            child,
            lines,
            last: None,
        })
    }

    /// Waits until the viewer reports `presence`.
    fn wait_for(&mut self, presence: &str, timeout: Duration) -> Option<()> {
        let watch = Stopwatch::start();
        while watch.elapsed() < timeout {
            match self.lines.recv_timeout(Duration::from_millis(20)) {
                Ok(p) => {
                    let hit = p == presence;
                    self.last = Some(p);
                    if hit {
                        return Some(());
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return None,
            }
        }
        None
    }

    /// Takes the lines reported so far.
    fn drain(&mut self) {
        while let Ok(p) = self.lines.try_recv() {
            self.last = Some(p);
        }
    }

    fn signal(&self, signal: libc::c_int) {
        // SAFETY: plain syscall on our own child.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, signal);
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        self.signal(libc::SIGCONT);
        self.signal(libc::SIGTERM);
        if wait_until(Duration::from_secs(5), || {
            self.child.try_wait().ok().flatten()
        })
        .is_none()
        {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
