//! The process layer of `strata up`: the loop that starts a deployment's processes, feeds the
//! [`Policy`] their heartbeats and exits, carries out its commands, publishes `health`, runs
//! the deployment's [`Duty`], and stops everything at the end.
//!
//! Borrowed from Erlang/OTP and systemd:
//! - children cannot outlive the supervisor (parent-death signal) and sit in their own process
//!   groups, so a terminal's Ctrl-C reaches only the supervisor, which stops them last started
//!   first and then removes everything the deployment left in shared memory;
//! - a death is seen at the next turn of the loop (every 5 ms at most), a hang by a missed
//!   heartbeat deadline (wall time);
//! - under systemd (`Type=notify`) it reports ready once every process is, and feeds the
//!   watchdog from the loop, so a hung supervisor is restarted by systemd.

use std::path::PathBuf;
use std::process::Child;
use std::time::Duration;

use anyhow::Context;
use iceoryx2::prelude::*;
use strata_interfaces::catalogue::{ESTOP, HEALTH, HEARTBEAT, JOB_DONE, LOG};
use strata_interfaces::msg::{
    DeploymentHealth, EmergencyStop, Heartbeat, ProcessHealth, ProcessState, SupervisedState,
};
use strata_interfaces::{EnumField, Flag, Name};
use strata_runtime::clock::{monotonic_ns, Stopwatch};
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::manifest::{Manifest, ProcessSpec};
use strata_runtime::node::{Input, Ipc};
use strata_runtime::{signals, Clock, Node};

use crate::budget::Spent;
use crate::duty::{Duty, Progress};
use crate::notify::Notifier;
use crate::policy::{ChildSpec, Command, Event, Exit, Group, KillReason, Limits, Policy};
use crate::process::{self, describe, exit_of, kill_group};

/// The supervisor's iceoryx2 node name; one live node of this name marks a prefix in use.
pub const SUPERVISOR_NODE: &str = "supervisor";

/// What [`run`] needs besides the validated manifest.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Environment every child gets on top of the deployment's own (`--robot-id`, …).
    pub overrides: Vec<(&'static str, String)>,
    /// End the deployment when its duty is done (a mission ended), or when a process declares
    /// the job done (`job_done`).
    pub exit_when_done: bool,
    /// The deployment's state folder (the mission journal and record).
    pub state_dir: PathBuf,
}

/// Why the deployment ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The deployment's duty is done: its mission ended (`--exit-when-done`).
    DutyDone,
    /// A process declared the deployment's job done (`--exit-when-done`).
    JobDone {
        /// The process.
        process: String,
        /// Whether it said the job succeeded.
        success: bool,
    },
    /// SIGINT / SIGTERM.
    Stopped,
    /// Every process ended and none is to be restarted.
    AllExited {
        /// Whether every process exited successfully.
        success: bool,
    },
    /// The restart budget was spent.
    BudgetExhausted {
        /// The process whose failure spent it.
        process: String,
    },
}

/// A child as the process layer knows it: its OS process and what its heartbeats report.
struct Proc {
    spec: ProcessSpec,
    child: Option<Child>,
    pid: u32,
    last_heartbeat_ns: u64,
    n_overruns: u64,
    n_stale_inputs: u64,
    n_send_errors: u64,
    n_rejected: u64,
}

struct Supervisor {
    manifest: Manifest,
    clock: Clock,
    iox: IoxConfig,
    policy: Policy,
    procs: Vec<Proc>,
    options: RunOptions,
    n_dead_nodes_cleaned: u32,
    notifier: Option<Notifier>,
    notified_ready: bool,
    cleaner: Cleaner,
}

/// Removes dead nodes' resources on a thread of its own, when asked.
struct Cleaner {
    requests: Option<std::sync::mpsc::Sender<()>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Cleaner {
    fn start(iox: IoxConfig) -> anyhow::Result<Self> {
        let (requests, rx) = std::sync::mpsc::channel::<()>();
        let worker = strata_runtime::thread::spawn("iox-cleanup", move || {
            while rx.recv().is_ok() {
                // Requests that came meanwhile are served by this one round.
                while rx.try_recv().is_ok() {}
                let cleanup = iox::cleanup_dead_nodes(&iox);
                if cleanup.removed > 0 {
                    tracing::info!(removed = cleanup.removed, "removed resources of dead nodes");
                }
            }
        })
        .context("cannot start the cleanup thread")?;
        Ok(Self {
            requests: Some(requests),
            worker: Some(worker),
        })
    }

    fn request(&self) {
        if let Some(r) = &self.requests {
            let _ = r.send(());
        }
    }

    /// Lets a round under way end, and stops the thread.
    fn finish(&mut self) {
        self.requests = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl Supervisor {
    /// Carries out the policy's commands, feeding back what they cause; `Some` when one
    /// escalates.
    fn execute(&mut self, mut commands: Vec<Command>) -> Option<(usize, Spent)> {
        let mut escalation = None;
        let mut k = 0;
        while k < commands.len() {
            let command = commands[k].clone();
            k += 1;
            let now = monotonic_ns();
            match command {
                Command::Spawn(i) => {
                    let event = match self.spawn(i) {
                        Ok(()) => Event::Spawned(i),
                        Err(e) => {
                            tracing::error!(process = %self.procs[i].spec.name, error = %format!("{e:#}"), "cannot start");
                            Event::SpawnFailed(i)
                        }
                    };
                    commands.extend(self.policy.on(event, now));
                }
                Command::Kill { child, reason } => {
                    let p = &mut self.procs[child];
                    let why = match reason {
                        KillReason::Hung => "missed heartbeat deadline".to_string(),
                        KillReason::StartupDeadline => "missed startup deadline".to_string(),
                        KillReason::Sibling { failed } => format!(
                            "restart group: `{}` failed",
                            self.policy.specs()[failed].name
                        ),
                    };
                    tracing::warn!(process = %p.spec.name, pid = p.pid, reason = %why, "killing process");
                    kill_group(p.pid, libc::SIGKILL);
                    let exit = match p.child.take().map(|mut c| c.wait()) {
                        Some(Ok(status)) => exit_of(status),
                        _ => Exit::Signal,
                    };
                    p.pid = 0;
                    commands.extend(self.policy.on(Event::Exited { child, exit }, now));
                }
                Command::Escalate { child, spent } => {
                    let s = &self.manifest.supervisor;
                    let process = &self.policy.specs()[child].name;
                    match spent {
                        Spent::CrashLoop { restarts } => tracing::error!(
                            process = %process,
                            restarts,
                            max_restarts = s.max_restarts,
                            window_s = s.restart_window_s,
                            "crash loop: the process keeps failing"
                        ),
                        Spent::Systemic { restarts } => tracing::error!(
                            process = %process,
                            restarts,
                            max_restarts_total = s.total_restarts(),
                            window_s = s.restart_window_s,
                            "systemic fault: too many processes keep failing"
                        ),
                    }
                    escalation.get_or_insert((child, spent));
                }
            }
        }
        escalation
    }

    fn spawn(&mut self, i: usize) -> anyhow::Result<()> {
        let child = process::spawn(
            &self.procs[i].spec,
            &self.manifest.path,
            &self.clock,
            self.iox.prefix(),
            &self.options.overrides,
        )?;
        let restarts = self.policy.child(i).n_restarts;
        if restarts > 0 {
            // The process it replaces left a dead node (ports holding slots in the topics it
            // used). Removing them takes tens of milliseconds, so it happens beside the loop,
            // while the new process starts; the topics have slots to spare for both.
            self.cleaner.request();
        }
        let p = &mut self.procs[i];
        p.pid = child.id();
        p.child = Some(child);
        p.last_heartbeat_ns = 0;
        if restarts > 0 {
            tracing::info!(process = %p.spec.name, pid = p.pid, restarts, "restarted");
        } else {
            tracing::info!(process = %p.spec.name, pid = p.pid, "started");
        }
        Ok(())
    }

    fn on_heartbeat(&mut self, hb: &Heartbeat) -> Vec<Command> {
        let Ok(name) = hb.process.as_str() else {
            return Vec::new();
        };
        let Some(i) = self
            .procs
            .iter()
            .position(|p| p.spec.name == name && p.pid == hb.pid && p.child.is_some())
        else {
            return Vec::new();
        };
        let p = &mut self.procs[i];
        p.last_heartbeat_ns = self.clock.now_ns();
        p.n_overruns = hb.n_overruns;
        p.n_stale_inputs = hb.n_stale_inputs;
        p.n_send_errors = hb.n_send_errors;
        p.n_rejected = hb.n_rejected;
        let ready = matches!(
            hb.state.get(),
            Ok(ProcessState::Ready) | Ok(ProcessState::Degraded)
        );
        let was = self.policy.child(i).state;
        let commands = self
            .policy
            .on(Event::Heartbeat { child: i, ready }, monotonic_ns());
        let c = self.policy.child(i);
        if was == SupervisedState::Starting && c.state == SupervisedState::Running {
            let startup_ms = monotonic_ns().saturating_sub(c.started_ns) / 1_000_000;
            tracing::info!(process = %self.procs[i].spec.name, startup_ms, "ready");
        }
        commands
    }

    /// Reaps every child that ended and tells the policy.
    fn reap(&mut self) -> Vec<Command> {
        let mut commands = Vec::new();
        for i in 0..self.procs.len() {
            let p = &mut self.procs[i];
            let Some(Ok(Some(status))) = p.child.as_mut().map(|c| c.try_wait()) else {
                continue;
            };
            let exit = exit_of(status);
            if exit == Exit::Normal {
                tracing::info!(process = %p.spec.name, pid = p.pid, "{}", describe(status));
            } else {
                tracing::warn!(process = %p.spec.name, pid = p.pid, "{}", describe(status));
            }
            p.child = None;
            p.pid = 0;
            commands.extend(
                self.policy
                    .on(Event::Exited { child: i, exit }, monotonic_ns()),
            );
        }
        commands
    }

    fn health(&self) -> DeploymentHealth {
        let mut msg = DeploymentHealth {
            deployment: Name::new(&self.manifest.name).unwrap_or_default(),
            supervisor_pid: std::process::id(),
            n_dead_nodes_cleaned: self.n_dead_nodes_cleaned,
            n_output_lines_dropped: process::dropped_lines(),
            ..Default::default()
        };
        for (i, p) in self.procs.iter().enumerate() {
            let c = self.policy.child(i);
            let _ = msg.processes.push(ProcessHealth {
                process: Name::new(&p.spec.name).unwrap_or_default(),
                state: EnumField::new(c.state),
                pid: p.pid,
                n_restarts: c.n_restarts,
                last_exit: EnumField::new(c.last_exit),
                last_heartbeat_ns: p.last_heartbeat_ns,
                n_overruns: p.n_overruns,
                n_stale_inputs: p.n_stale_inputs,
                n_send_errors: p.n_send_errors,
                n_rejected: p.n_rejected,
            });
        }
        msg
    }

    /// What a change of which is published at once: each process's state and pid.
    fn signature(&self) -> Vec<(SupervisedState, u32)> {
        (0..self.procs.len())
            .map(|i| (self.policy.child(i).state, self.procs[i].pid))
            .collect()
    }

    fn notify(&self, message: &str) {
        if let Some(n) = &self.notifier {
            if let Err(e) = n.send(message) {
                tracing::debug!(error = %e, "systemd notification not sent");
            }
        }
    }

    /// Tells systemd once every process is running for the first time.
    fn notify_ready(&mut self) {
        if self.notified_ready {
            return;
        }
        let n = self.procs.len();
        if (0..n).all(|i| self.policy.child(i).state == SupervisedState::Running) {
            self.notified_ready = true;
            self.notify(&format!("READY=1\nSTATUS=all {n} processes ready"));
        }
    }

    /// Stops every live process, last started first: SIGTERM, then SIGKILL after the timeout.
    fn stop_all(&mut self) {
        let timeout = Duration::from_millis(self.manifest.supervisor.stop_timeout_ms);
        for i in self.policy.stop() {
            let p = &mut self.procs[i];
            let Some(mut child) = p.child.take() else {
                continue;
            };
            kill_group(p.pid, libc::SIGTERM);
            let watch = Stopwatch::start();
            let stopped = loop {
                if process::has_exited(p.pid) {
                    break true;
                }
                if watch.elapsed() >= timeout {
                    break false;
                }
                strata_runtime::clock::pause(Duration::from_millis(5));
            };
            if !stopped {
                tracing::warn!(process = %p.spec.name, pid = p.pid, "did not stop in time, killing");
            }
            // Still unreaped: whatever is left in its group (or the child itself) goes now.
            kill_group(p.pid, libc::SIGKILL);
            let exit = match child.wait() {
                Ok(status) => {
                    if stopped {
                        tracing::info!(process = %p.spec.name, pid = p.pid, "stopped ({})", describe(status));
                    }
                    exit_of(status)
                }
                Err(e) => {
                    tracing::warn!(process = %p.spec.name, error = %e, "cannot reap");
                    Exit::Signal
                }
            };
            p.pid = 0;
            self.policy
                .on(Event::Exited { child: i, exit }, monotonic_ns());
        }
    }
}

/// Runs a validated deployment until it is stopped; returns how it ended and the report of its
/// duty, which `duty` builds on the loop's node (none if the loop failed before it was built).
///
/// Whatever way the loop ends — a signal, the duty's end, a spent budget, an error, a panic —
/// the children are stopped and the deployment's shared memory is cleaned.
pub fn run<D: Duty>(
    manifest: Manifest,
    options: RunOptions,
    duty: impl FnOnce(&Node) -> anyhow::Result<D>,
) -> anyhow::Result<(Outcome, Option<D::Report>)> {
    let iox = IoxConfig::for_prefix(&manifest.prefix)?;
    let clock = Clock::start(manifest.time_scale)?;
    signals::install().context("cannot install signal handlers")?;
    let notifier = Notifier::from_env().map_err(anyhow::Error::msg)?;

    // A crashed earlier run may have left dead nodes; a live supervisor means the prefix is in
    // use. (Other live nodes may be tools already waiting for the deployment.)
    let cleanup = iox::cleanup_dead_nodes(&iox);
    if cleanup.removed > 0 {
        tracing::info!(
            removed = cleanup.removed,
            "cleaned dead nodes of an earlier run"
        );
    }
    let alive = iox::alive_nodes(&iox);
    if alive.iter().any(|n| n == SUPERVISOR_NODE) {
        anyhow::bail!(
            "iceoryx2 prefix `{}` is in use by a running deployment (live nodes: {}); stop it or choose another prefix",
            manifest.prefix,
            alive.join(", ")
        );
    }
    tracing::info!(
        deployment = %manifest.name,
        prefix = %manifest.prefix,
        time_scale = manifest.time_scale,
        processes = manifest.processes.len(),
        "deployment starting"
    );
    let procs = manifest
        .processes
        .iter()
        .cloned()
        .map(|spec| Proc {
            spec,
            child: None,
            pid: 0,
            last_heartbeat_ns: 0,
            n_overruns: 0,
            n_stale_inputs: 0,
            n_send_errors: 0,
            n_rejected: 0,
        })
        .collect();
    let state_dir = options.state_dir.clone();
    let mut sup = Supervisor {
        policy: policy_of(&manifest),
        manifest,
        clock,
        iox: iox.clone(),
        procs,
        options,
        n_dead_nodes_cleaned: u32::try_from(cleanup.removed).unwrap_or(u32::MAX),
        notifier,
        notified_ready: false,
        cleaner: Cleaner::start(iox.clone())?,
    };
    let mut report = None;
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_loop(&mut sup, duty, &mut report)
    }))
    .unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(anyhow::anyhow!("the supervisor's loop panicked: {what}"))
    });
    sup.notify("STOPPING=1");
    sup.stop_all();
    sup.cleaner.finish();
    // Everything of ours is gone now; our own node was dropped inside run_loop.
    let cleanup = iox::cleanup_dead_nodes(&iox);
    if cleanup.failed > 0 {
        tracing::warn!(
            failed = cleanup.failed,
            "some dead nodes could not be cleaned"
        );
    }
    let still_alive = iox::alive_nodes(&iox);
    if !still_alive.is_empty() {
        // Tools such as `strata topic echo` may still be attached; their memory stays theirs.
        tracing::warn!(
            nodes = %still_alive.join(", "),
            "other nodes still use the prefix; leaving its shared memory to them"
        );
    } else if let Err(e) = iox::remove_all(&iox) {
        tracing::warn!(error = %e, "could not remove all shared memory of the deployment");
    }
    // A deployment that ended normally leaves no mission to resume; one that spent its restart
    // budget or failed keeps its journal, so that the next `strata up` carries the mission on.
    if matches!(
        result,
        Ok(Outcome::Stopped
            | Outcome::AllExited { .. }
            | Outcome::DutyDone
            | Outcome::JobDone { .. })
    ) {
        if let Err(e) = strata_runtime::state::clear(&state_dir) {
            tracing::warn!(dir = %state_dir.display(), error = %e, "could not clear the state folder");
        }
    }
    let dropped = process::dropped_lines();
    if dropped > 0 {
        tracing::warn!(
            lines = dropped,
            "lines of the processes' output could not be written and were dropped"
        );
    }
    let outcome = result?;
    tracing::info!(?outcome, "deployment ended");
    Ok((outcome, report))
}

/// The loop on its node, with the duty built on it; the duty reports before the node goes.
fn run_loop<D: Duty>(
    sup: &mut Supervisor,
    duty: impl FnOnce(&Node) -> anyhow::Result<D>,
    report: &mut Option<D::Report>,
) -> anyhow::Result<Outcome> {
    let node = Node::create(SUPERVISOR_NODE, &sup.iox, sup.clock)?;
    let mut duty = duty(&node)?;
    let result = supervise(sup, &node, &mut duty);
    *report = Some(duty.into_report());
    result
}

fn supervise(sup: &mut Supervisor, node: &Node, duty: &mut impl Duty) -> anyhow::Result<Outcome> {
    let heartbeats = node.subscriber(HEARTBEAT)?;
    let job_done = node.subscriber(JOB_DONE)?;
    let health = node.publisher(HEALTH)?;
    let estop = node.publisher(ESTOP)?;
    let log = node.publisher(LOG)?;
    let supervisor_name = Name::new(SUPERVISOR_NODE).unwrap_or_default();
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let hb_guard = waitset
        .attach_notification(heartbeats.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _tick = waitset
        .attach_interval(Duration::from_millis(5))
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let watchdog_every = sup
        .notifier
        .as_ref()
        .and_then(Notifier::watchdog)
        .map(|d| d.as_nanos() as u64 / 2);
    let mut last_watchdog_ns = 0u64;
    let mut last_health_ns = 0u64;
    let mut last_signature = Vec::new();
    loop {
        if signals::termination_requested() {
            return Ok(Outcome::Stopped);
        }
        let mut got_heartbeat = false;
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&hb_guard) {
                        got_heartbeat = true;
                    }
                    CallbackProgression::Continue
                },
                Duration::from_millis(50),
            )
            .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
        if got_heartbeat {
            heartbeats.drain_notifications();
        }
        let mut commands = Vec::new();
        while let Some(hb) = heartbeats.receive()? {
            commands.extend(sup.on_heartbeat(&hb));
        }
        commands.extend(sup.reap());
        commands.extend(sup.policy.tick(monotonic_ns()));
        if let Some((child, _)) = sup.execute(commands) {
            let process = sup.policy.specs()[child].name.clone();
            tracing::error!(
                process = %process,
                "restart budget spent: engaging the emergency stop and shutting down"
            );
            let _ = estop.publish(EmergencyStop {
                engage: Flag::TRUE,
                source: supervisor_name,
                ..Default::default()
            });
            let _ = health.publish(sup.health());
            return Ok(Outcome::BudgetExhausted { process });
        }
        sup.notify_ready();
        let now = monotonic_ns();
        if let Some(every) = watchdog_every {
            if now.saturating_sub(last_watchdog_ns) >= every {
                last_watchdog_ns = now;
                sup.notify("WATCHDOG=1");
            }
        }
        // Every 100 ms, and at once when a process changes state (a death, a restart), so
        // that those watching see it when the supervisor does.
        let signature = sup.signature();
        if now.saturating_sub(last_health_ns) >= 100_000_000 || signature != last_signature {
            last_health_ns = now;
            last_signature = signature;
            let _ = health.publish(sup.health());
            strata_runtime::telemetry::publish_lines(&log, supervisor_name);
        }
        let now_s = sup.clock.now_ns() as f64 * 1e-9;
        if duty.poll(now_s) == Progress::Done && sup.options.exit_when_done {
            tracing::info!("the deployment's duty is done");
            return Ok(Outcome::DutyDone);
        }
        while let Ok(Some(done)) = job_done.receive() {
            let process = done.process.as_str().unwrap_or("?").to_string();
            let success = done.success.get().unwrap_or(false);
            tracing::info!(process = %process, success, "the job is done");
            if sup.options.exit_when_done {
                duty.on_job_done(now_s);
                return Ok(Outcome::JobDone { process, success });
            }
        }
        if let Some(success) = sup.policy.finished() {
            let _ = health.publish(sup.health());
            return Ok(Outcome::AllExited { success });
        }
    }
}

/// The policy of a validated manifest's processes and restart groups.
fn policy_of(manifest: &Manifest) -> Policy {
    let index = |name: &str| manifest.processes.iter().position(|p| p.name == name);
    let specs = manifest
        .processes
        .iter()
        .map(|p| ChildSpec {
            name: p.name.clone(),
            restart: p.restart,
            depends_on: p.depends_on.iter().filter_map(|d| index(d)).collect(),
        })
        .collect();
    let groups = manifest
        .supervisor
        .groups
        .iter()
        .map(|g| {
            let mut members: Vec<usize> = g.processes.iter().filter_map(|m| index(m)).collect();
            members.sort_unstable();
            Group {
                name: g.name.clone(),
                strategy: g.strategy,
                members,
            }
        })
        .collect();
    let s = &manifest.supervisor;
    let ms = 1_000_000;
    let limits = Limits {
        startup_timeout_ns: s.startup_timeout_ms * ms,
        heartbeat_timeout_ns: s.heartbeat_timeout_ms * ms,
        restart_delay_ns: s.restart_delay_ms * ms,
        max_restarts: s.max_restarts,
        max_restarts_total: s.total_restarts(),
        restart_window_ns: (s.restart_window_s * 1e9) as u64,
    };
    Policy::new(specs, groups, limits)
}
