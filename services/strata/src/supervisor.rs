//! `strata up`: starts a deployment's processes, watches them, restarts them, and stops them.
//!
//! Borrowed from Erlang/OTP and systemd:
//! - processes start in dependency order, each only once its dependencies reported ready
//!   (their first heartbeat), within a startup deadline;
//! - a death is seen at once (`waitpid`), a hang by a missed heartbeat deadline;
//! - restart policy per process (permanent / transient / temporary) and one restart budget
//!   (intensity within a window) for the deployment; when it is spent the supervisor engages the
//!   emergency stop and shuts everything down with a report;
//! - children cannot outlive the supervisor (parent-death signal) and sit in their own process
//!   groups, so a terminal's Ctrl-C reaches only the supervisor, which stops them in reverse
//!   order and then removes everything the deployment left in shared memory.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use strata_executive::replan::ReplanConfig;
use strata_interfaces::catalogue::{ESTOP, HEALTH, HEARTBEAT, LOG};
use strata_interfaces::msg::{
    DeploymentHealth, EmergencyStop, ExitKind, Heartbeat, ProcessHealth, ProcessState,
    SupervisedState,
};
use strata_interfaces::{EnumField, Flag, Name};
use strata_runtime::clock::{monotonic_ns, Stopwatch};
use strata_runtime::context::{
    ENV_EPOCH_NS, ENV_MANIFEST, ENV_PREFIX, ENV_PROCESS, ENV_ROBOT_ID, ENV_TIME_SCALE,
    ENV_ZENOH_LISTEN,
};
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::manifest::{Manifest, ProcessSpec, RestartPolicy};
use strata_runtime::node::{Input, Ipc};
use strata_runtime::{signals, Clock, Node};

use crate::budget::{RestartBudget, Spent};
use crate::navsup::{MissionSummary, NavSupervisor, Track};

/// The supervisor's iceoryx2 node name; one live node of this name marks a prefix in use.
const SUPERVISOR_NODE: &str = "supervisor";

/// Options of `strata up`.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// The manifest.
    pub manifest: PathBuf,
    /// Overrides the manifest's iceoryx2 prefix.
    pub prefix: Option<String>,
    /// Overrides the manifest's time scale.
    pub time_scale: Option<f64>,
    /// End the deployment when the mission ends (needs an executive process).
    pub exit_when_done: bool,
    /// Draw the world, the planned paths and the driven trajectory here at the end.
    pub plot: Option<PathBuf>,
    /// Overrides the manifest's robot id.
    pub robot_id: Option<String>,
    /// Overrides the endpoints the deployment's bridge listens on.
    pub zenoh_listen: Vec<String>,
}

/// Why the deployment ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The mission ended (`--exit-when-done`).
    MissionDone {
        /// Each goal's outcome.
        summary: MissionSummary,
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

struct Supervised {
    spec: ProcessSpec,
    child: Option<Child>,
    pid: u32,
    state: SupervisedState,
    n_restarts: u32,
    started_ns: u64,
    last_heartbeat_ns: u64,
    n_overruns: u64,
    n_stale_inputs: u64,
    n_send_errors: u64,
    restart_at_ns: Option<u64>,
    last_exit_ok: bool,
    last_exit: ExitKind,
}

impl Supervised {
    fn new(spec: ProcessSpec) -> Self {
        Self {
            spec,
            child: None,
            pid: 0,
            state: SupervisedState::Pending,
            n_restarts: 0,
            started_ns: 0,
            last_heartbeat_ns: 0,
            n_overruns: 0,
            n_stale_inputs: 0,
            n_send_errors: 0,
            restart_at_ns: None,
            last_exit_ok: true,
            last_exit: ExitKind::None,
        }
    }

    fn is_alive(&self) -> bool {
        self.child.is_some()
    }
}

/// How a process ended, for logs and the restart policy.
fn describe_exit(status: ExitStatus) -> (String, bool) {
    match (status.code(), status.signal()) {
        (Some(0), _) => ("exited with status 0".into(), true),
        (Some(code), _) => (format!("exited with status {code}"), false),
        (None, Some(sig)) => (format!("killed by signal {sig}"), false),
        _ => ("ended".into(), false),
    }
}

fn exit_kind(status: ExitStatus) -> ExitKind {
    match (status.code(), status.signal()) {
        (Some(0), _) => ExitKind::Normal,
        (Some(_), _) => ExitKind::Error,
        _ => ExitKind::Signal,
    }
}

fn spawn(
    spec: &ProcessSpec,
    manifest_path: &Path,
    clock: &Clock,
    prefix: &str,
    overrides: &[(&'static str, String)],
) -> anyhow::Result<Child> {
    let exe = std::env::current_exe().context("cannot find the strata executable")?;
    let supervisor_pid = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(exe);
    cmd.arg("service")
        .arg(&spec.service)
        .env(ENV_MANIFEST, manifest_path)
        .env(ENV_PROCESS, &spec.name)
        .env(ENV_EPOCH_NS, clock.epoch_monotonic_ns().to_string())
        .env(ENV_TIME_SCALE, clock.time_scale().to_string())
        .env(ENV_PREFIX, prefix)
        .env("STRATA_LOG_PLAIN", "1")
        .envs(overrides.iter().map(|(k, v)| (*k, v.as_str())))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: the closure runs in the forked child before exec and calls only async-signal-safe
    // functions (setpgid, prctl, getppid, _exit).
    unsafe {
        cmd.pre_exec(move || {
            // Own process group: a terminal's Ctrl-C reaches only the supervisor.
            if libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // Die with the supervisor. SIGKILL, because a stopped (hung) child would never act
            // on SIGTERM.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The supervisor may have died between fork and prctl.
            if libc::getppid() != supervisor_pid {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("cannot start process `{}`", spec.name))?;
    for (stream, is_err) in [
        (
            child
                .stdout
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            false,
        ),
        (
            child
                .stderr
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            true,
        ),
    ] {
        let Some(stream) = stream else { continue };
        let name = spec.name.clone();
        std::thread::Builder::new()
            .name(format!("out-{name}"))
            .spawn(move || forward_output(&name, stream, is_err))
            .context("cannot start an output thread")?;
    }
    Ok(child)
}

/// Copies a child's output line by line, prefixed with its name. Standard output goes to our
/// standard output, standard error to ours.
fn forward_output(name: &str, stream: Box<dyn std::io::Read + Send>, is_err: bool) {
    let reader = BufReader::new(stream);
    for line in reader.split(b'\n') {
        let Ok(line) = line else { break };
        let text = String::from_utf8_lossy(&line);
        if is_err {
            let _ = writeln!(std::io::stderr().lock(), "{name:>10} | {text}");
        } else {
            let _ = writeln!(std::io::stdout().lock(), "{name:>10} | {text}");
        }
    }
}

/// Signals a child's process group and the child itself.
///
/// Only call this while the child is not yet reaped (alive, or a zombie): until `waitpid`
/// collects it, its pid — and so its group's id — cannot be given to another process, so the
/// signal cannot reach a stranger that reused the number.
fn kill_group(pid: u32, signal: libc::c_int) {
    if pid == 0 {
        return;
    }
    // SAFETY: plain syscalls; a process group that no longer exists gives ESRCH, ignored.
    unsafe {
        libc::kill(-(pid as libc::pid_t), signal);
        libc::kill(pid as libc::pid_t, signal);
    }
}

/// Whether child `pid` has exited, without reaping it (`WNOWAIT`): it stays a zombie, so its
/// pid stays reserved for [`kill_group`].
fn has_exited(pid: u32) -> bool {
    // SAFETY: waitid writes only into `info`, which is zeroed and ours.
    unsafe {
        let mut info: libc::siginfo_t = std::mem::zeroed();
        let rc = libc::waitid(
            libc::P_PID,
            pid as libc::id_t,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        );
        // rc < 0: not our child any more (already reaped): it has exited.
        rc < 0 || info.si_pid() != 0
    }
}

struct Supervisor {
    manifest: Manifest,
    clock: Clock,
    iox: IoxConfig,
    procs: Vec<Supervised>,
    budget: RestartBudget,
    /// The executive's replanning rules, when the deployment has an executive.
    replan: Option<ReplanConfig>,
    exit_when_done: bool,
    /// What navigation did, for `--plot`.
    track: Option<Track>,
    /// Dead nodes of an earlier run cleaned at start (reported in `health`).
    n_dead_nodes_cleaned: u32,
    /// Environment the children get for `--robot-id` and `--zenoh-listen`.
    overrides: Vec<(&'static str, String)>,
    /// The deployment's state folder (the mission journal and record).
    state_dir: PathBuf,
}

impl Supervisor {
    fn deps_ready(&self, i: usize) -> bool {
        self.procs[i].spec.depends_on.iter().all(|dep| {
            self.procs
                .iter()
                .any(|p| &p.spec.name == dep && p.state == SupervisedState::Running)
        })
    }

    fn start(&mut self, i: usize) -> anyhow::Result<()> {
        let cleanup = iox::cleanup_dead_nodes(&self.iox);
        if cleanup.removed > 0 {
            tracing::info!(removed = cleanup.removed, "removed resources of dead nodes");
        }
        let child = spawn(
            &self.procs[i].spec,
            &self.manifest.path,
            &self.clock,
            self.iox.prefix(),
            &self.overrides,
        )?;
        let p = &mut self.procs[i];
        p.pid = child.id();
        p.child = Some(child);
        p.state = SupervisedState::Starting;
        p.started_ns = self.clock.now_ns();
        p.last_heartbeat_ns = 0;
        p.restart_at_ns = None;
        tracing::info!(process = %p.spec.name, pid = p.pid, "started");
        Ok(())
    }

    fn on_heartbeat(&mut self, hb: &Heartbeat) {
        let Ok(name) = hb.process.as_str() else {
            return;
        };
        let now = self.clock.now_ns();
        let Some(p) = self
            .procs
            .iter_mut()
            .find(|p| p.spec.name == name && p.pid == hb.pid && p.is_alive())
        else {
            return;
        };
        p.last_heartbeat_ns = now;
        p.n_overruns = hb.n_overruns;
        p.n_stale_inputs = hb.n_stale_inputs;
        p.n_send_errors = hb.n_send_errors;
        if p.state == SupervisedState::Starting
            && matches!(
                hb.state.get(),
                Ok(ProcessState::Ready) | Ok(ProcessState::Degraded)
            )
        {
            p.state = SupervisedState::Running;
            let startup_ms = now.saturating_sub(p.started_ns) / 1_000_000;
            tracing::info!(process = %p.spec.name, startup_ms, "ready");
        }
    }

    /// Records a restart of `process`; false when it spends the budget (said why).
    fn spend_restart(&mut self, process: &str, now: u64) -> bool {
        match self.budget.spend(process, now) {
            Ok(()) => true,
            Err(spent) => {
                let s = &self.manifest.supervisor;
                match spent {
                    Spent::CrashLoop { restarts } => tracing::error!(
                        process,
                        restarts,
                        max_restarts = s.max_restarts,
                        window_s = s.restart_window_s,
                        "crash loop: the process keeps failing"
                    ),
                    Spent::Systemic { restarts } => tracing::error!(
                        process,
                        restarts,
                        max_restarts_total = s.total_restarts(),
                        window_s = s.restart_window_s,
                        "systemic fault: too many processes keep failing"
                    ),
                }
                false
            }
        }
    }

    /// Reaps exits, detects hangs and missed startup deadlines, schedules restarts.
    /// Returns the name of a process whose failure spent the restart budget.
    fn watch(&mut self) -> Option<String> {
        let now = self.clock.now_ns();
        let heartbeat_timeout_ns = self.manifest.supervisor.heartbeat_timeout_ms * 1_000_000;
        let startup_timeout_ns = self.manifest.supervisor.startup_timeout_ms * 1_000_000;
        let restart_delay_ns = self.manifest.supervisor.restart_delay_ms * 1_000_000;
        for i in 0..self.procs.len() {
            let p = &mut self.procs[i];
            // Hang: alive but silent past the deadline. Kill it; the exit is reaped below.
            if p.is_alive() {
                let hung = p.state == SupervisedState::Running
                    && now.saturating_sub(p.last_heartbeat_ns) > heartbeat_timeout_ns;
                let late = p.state == SupervisedState::Starting
                    && now.saturating_sub(p.started_ns) > startup_timeout_ns;
                if hung || late {
                    tracing::warn!(
                        process = %p.spec.name,
                        pid = p.pid,
                        reason = if hung { "missed heartbeat deadline" } else { "missed startup deadline" },
                        "killing process"
                    );
                    kill_group(p.pid, libc::SIGKILL);
                    if let Some(child) = p.child.as_mut() {
                        let _ = child.wait();
                    }
                    p.child = None;
                    p.last_exit_ok = false;
                    p.last_exit = if hung {
                        ExitKind::Hung
                    } else {
                        ExitKind::StartupDeadline
                    };
                    p.state = SupervisedState::Restarting;
                    p.restart_at_ns = None;
                }
            }
            let p = &mut self.procs[i];
            let exited = match p.child.as_mut().map(|c| c.try_wait()) {
                Some(Ok(Some(status))) => Some(status),
                _ => None,
            };
            if let Some(status) = exited {
                let (how, ok) = describe_exit(status);
                if ok {
                    tracing::info!(process = %p.spec.name, pid = p.pid, "{how}");
                } else {
                    tracing::warn!(process = %p.spec.name, pid = p.pid, "{how}");
                }
                p.child = None;
                p.last_exit_ok = ok;
                p.last_exit = exit_kind(status);
                p.state = SupervisedState::Restarting;
                p.restart_at_ns = None;
            }
            // Decide on a process that just ended.
            let p = &mut self.procs[i];
            if p.state == SupervisedState::Restarting && p.restart_at_ns.is_none() {
                let restart = match p.spec.restart {
                    RestartPolicy::Permanent => true,
                    RestartPolicy::Transient => !p.last_exit_ok,
                    RestartPolicy::Temporary => false,
                };
                if !restart {
                    p.state = if p.last_exit_ok {
                        SupervisedState::Exited
                    } else {
                        SupervisedState::Failed
                    };
                    p.pid = 0;
                    continue;
                }
                let name = p.spec.name.clone();
                if !self.spend_restart(&name, now) {
                    self.procs[i].state = SupervisedState::Failed;
                    return Some(name);
                }
                let p = &mut self.procs[i];
                p.restart_at_ns = Some(now + restart_delay_ns);
                p.pid = 0;
            }
        }
        None
    }

    /// Starts every process whose turn has come: pending ones whose dependencies are ready, and
    /// restarts whose delay has passed.
    fn launch_due(&mut self) -> anyhow::Result<()> {
        let now = self.clock.now_ns();
        for i in 0..self.procs.len() {
            let due = match self.procs[i].state {
                SupervisedState::Pending => self.deps_ready(i),
                SupervisedState::Restarting => {
                    self.procs[i].restart_at_ns.is_some_and(|t| now >= t)
                }
                _ => false,
            };
            if due {
                let restarting = self.procs[i].state == SupervisedState::Restarting;
                self.start(i)?;
                if restarting {
                    self.procs[i].n_restarts += 1;
                    tracing::info!(
                        process = %self.procs[i].spec.name,
                        restarts = self.procs[i].n_restarts,
                        "restarted"
                    );
                }
            }
        }
        Ok(())
    }

    fn health(&self) -> DeploymentHealth {
        let mut msg = DeploymentHealth {
            deployment: Name::new(&self.manifest.name).unwrap_or_default(),
            supervisor_pid: std::process::id(),
            n_dead_nodes_cleaned: self.n_dead_nodes_cleaned,
            ..Default::default()
        };
        for p in &self.procs {
            let _ = msg.processes.push(ProcessHealth {
                process: Name::new(&p.spec.name).unwrap_or_default(),
                state: EnumField::new(p.state),
                pid: p.pid,
                n_restarts: p.n_restarts,
                last_exit: EnumField::new(p.last_exit),
                last_heartbeat_ns: p.last_heartbeat_ns,
                n_overruns: p.n_overruns,
                n_stale_inputs: p.n_stale_inputs,
                n_send_errors: p.n_send_errors,
            });
        }
        msg
    }

    fn all_done(&self) -> Option<bool> {
        let done = self
            .procs
            .iter()
            .all(|p| matches!(p.state, SupervisedState::Exited | SupervisedState::Failed));
        done.then(|| {
            self.procs
                .iter()
                .all(|p| p.state == SupervisedState::Exited)
        })
    }

    /// Stops every live process, last started first: SIGTERM, then SIGKILL after the timeout.
    fn stop_all(&mut self) {
        let timeout = Duration::from_millis(self.manifest.supervisor.stop_timeout_ms);
        for p in self.procs.iter_mut().rev() {
            let Some(mut child) = p.child.take() else {
                continue;
            };
            kill_group(p.pid, libc::SIGTERM);
            let watch = Stopwatch::start();
            let stopped = loop {
                if has_exited(p.pid) {
                    break true;
                }
                if watch.elapsed() >= timeout {
                    break false;
                }
                #[allow(
                    clippy::disallowed_methods,
                    reason = "the SIGTERM grace period is wall time"
                )]
                strata_runtime::clock::pause(Duration::from_millis(5));
            };
            if !stopped {
                tracing::warn!(process = %p.spec.name, pid = p.pid, "did not stop in time, killing");
            }
            // Still unreaped: whatever is left in its group (or the child itself) goes now.
            kill_group(p.pid, libc::SIGKILL);
            match child.wait() {
                Ok(status) if stopped => {
                    let (how, _) = describe_exit(status);
                    tracing::info!(process = %p.spec.name, pid = p.pid, "stopped ({how})");
                }
                Ok(_) => {}
                Err(e) => tracing::warn!(process = %p.spec.name, error = %e, "cannot reap"),
            }
            p.state = SupervisedState::Stopped;
            p.pid = 0;
        }
    }
}

/// Runs a deployment until it is stopped; returns how it ended.
pub fn up(options: &UpOptions) -> anyhow::Result<Outcome> {
    let mut manifest = Manifest::load(&options.manifest)?;
    manifest.path = std::fs::canonicalize(&manifest.path)
        .with_context(|| format!("cannot resolve {}", manifest.path.display()))?;
    let mut overrides = Vec::new();
    if let Some(id) = &options.robot_id {
        anyhow::ensure!(
            strata_bridge::wire::valid_chunk(id),
            "--robot-id `{id}`: letters, digits, `_` and `-` only"
        );
        manifest.robot_id = id.clone();
        overrides.push((ENV_ROBOT_ID, id.clone()));
    }
    if !options.zenoh_listen.is_empty() {
        anyhow::ensure!(
            options
                .zenoh_listen
                .iter()
                .all(|e| !e.is_empty() && !e.contains(',')),
            "--zenoh-listen takes one endpoint each, such as tcp/127.0.0.1:7447"
        );
        overrides.push((ENV_ZENOH_LISTEN, options.zenoh_listen.join(",")));
    }
    if let Some(prefix) = &options.prefix {
        strata_runtime::manifest::validate_prefix(prefix).map_err(anyhow::Error::msg)?;
        manifest.prefix = prefix.clone();
    }
    if let Some(scale) = options.time_scale {
        manifest.time_scale = scale;
    }
    crate::services::check_manifest(&manifest)?;
    // What must outlive the processes (the mission journal) lives here; the children learn it
    // from the environment, as it follows `--prefix`.
    let state_dir = manifest.state_dir_for(&manifest.prefix);
    overrides.push((
        strata_runtime::context::ENV_STATE_DIR,
        state_dir.display().to_string(),
    ));
    let replan = manifest
        .processes
        .iter()
        .find(|p| p.service == "executive")
        .map(|p| strata_executive::service::check_config(p).map(|c| c.replan))
        .transpose()?;
    if options.exit_when_done && replan.is_none() {
        bail!(
            "--exit-when-done needs a mission: {} has no process running the `executive` service",
            manifest.path.display()
        );
    }
    let world = match &options.plot {
        Some(_) => plot_world(&manifest)?,
        None => None,
    };
    let iox = IoxConfig::for_prefix(&manifest.prefix)?;
    let clock = Clock::start(manifest.time_scale)?;
    signals::install().context("cannot install signal handlers")?;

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
        bail!(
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
        .map(Supervised::new)
        .collect();
    let budget = RestartBudget::new(
        manifest.supervisor.max_restarts,
        manifest.supervisor.total_restarts(),
        (manifest.supervisor.restart_window_s * 1e9) as u64,
    );
    let mut sup = Supervisor {
        manifest,
        clock,
        iox: iox.clone(),
        procs,
        budget,
        replan,
        exit_when_done: options.exit_when_done,
        track: None,
        n_dead_nodes_cleaned: u32::try_from(cleanup.removed).unwrap_or(u32::MAX),
        overrides,
        state_dir: state_dir.clone(),
    };
    // Whatever way the loop ends, a panic included, the children are stopped and the shared
    // memory cleaned below.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_loop(&mut sup)))
        .unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(anyhow::anyhow!("the supervisor's loop panicked: {what}"))
        });
    sup.stop_all();
    if let (Some(out), Some(track)) = (&options.plot, &sup.track) {
        let (grid, movers) = match &world {
            Some((grid, movers)) => (Some(grid), mover_tracks(movers, track.end_s)),
            None => (None, Vec::new()),
        };
        let title = format!(
            "{}: planned paths and the driven trajectory",
            sup.manifest.name
        );
        let scene = crate::plot::Scene {
            world: grid,
            movers: &movers,
            title: &title,
        };
        match crate::plot::mission(out, &scene, track) {
            Ok(()) => tracing::info!(file = %out.display(), "plot written"),
            Err(e) => tracing::warn!(error = %e, "no plot"),
        }
    }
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
        Ok(Outcome::Stopped | Outcome::AllExited { .. } | Outcome::MissionDone { .. })
    ) {
        if let Err(e) = strata_runtime::state::clear(&state_dir) {
            tracing::warn!(dir = %state_dir.display(), error = %e, "could not clear the state folder");
        }
    }
    let outcome = result?;
    tracing::info!(?outcome, "deployment ended");
    Ok(outcome)
}

/// The simulator's static world to draw, and its movers.
type PlotWorld = (
    strata_core::grid::OccupancyGrid,
    Vec<strata_core::world::Mover>,
);

fn plot_world(manifest: &Manifest) -> anyhow::Result<Option<PlotWorld>> {
    let Some(sim) = manifest.processes.iter().find(|p| p.service == "sim") else {
        return Ok(None);
    };
    let (_, world) = strata_sim::check_config(sim)?;
    // A coarser raster for a world too large to draw at 2 cm.
    let resolution_m = if world.raster_size(0.02).is_ok() {
        0.02
    } else {
        0.5
    };
    let grid = world.rasterize(resolution_m).map_err(anyhow::Error::msg)?;
    Ok(grid.map(|g| (g, world.movers.clone())))
}

/// Each mover's position every 0.1 s from the start to `end_s`.
fn mover_tracks(movers: &[strata_core::world::Mover], end_s: f64) -> Vec<Vec<(f64, f64)>> {
    let n = (end_s.clamp(0.0, 3600.0) / 0.1) as usize;
    movers
        .iter()
        .map(|m| {
            (0..=n)
                .map(|k| {
                    let c = strata_core::world::mover_at(m, k as f64 * 0.1).centre;
                    (c.x_m, c.y_m)
                })
                .collect()
        })
        .collect()
}

fn run_loop(sup: &mut Supervisor) -> anyhow::Result<Outcome> {
    let node = Node::create(SUPERVISOR_NODE, &sup.iox, sup.clock)?;
    let mut nav = match sup.replan {
        Some(config) => Some(NavSupervisor::new(
            &node,
            config,
            Some(sup.state_dir.join(strata_runtime::state::MISSION_RECORD)),
        )?),
        None => None,
    };
    let result = supervise(sup, &node, nav.as_mut());
    sup.track = nav.map(|n| n.track().clone());
    result
}

fn supervise(
    sup: &mut Supervisor,
    node: &Node,
    mut nav: Option<&mut NavSupervisor>,
) -> anyhow::Result<Outcome> {
    let heartbeats = node.subscriber(HEARTBEAT)?;
    let health = node.publisher(HEALTH)?;
    let estop = node.publisher(ESTOP)?;
    let log = node.publisher(LOG)?;
    let supervisor_name = Name::new("supervisor").unwrap_or_default();
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let hb_guard = waitset
        .attach_notification(heartbeats.listener())
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let _tick = waitset
        .attach_interval(Duration::from_millis(20))
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))?;
    let mut last_health_ns = 0u64;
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
        while let Some(hb) = heartbeats.receive()? {
            sup.on_heartbeat(&hb);
        }
        if let Some(process) = sup.watch() {
            tracing::error!(
                process = %process,
                "restart budget spent: engaging the emergency stop and shutting down"
            );
            let _ = estop.publish(EmergencyStop {
                engage: Flag::TRUE,
                source: Name::new("supervisor").unwrap_or_default(),
                ..Default::default()
            });
            let _ = health.publish(sup.health());
            return Ok(Outcome::BudgetExhausted { process });
        }
        sup.launch_due()?;
        let now = monotonic_ns();
        if now.saturating_sub(last_health_ns) >= 100_000_000 {
            last_health_ns = now;
            let _ = health.publish(sup.health());
            strata_runtime::telemetry::publish_lines(&log, supervisor_name);
        }
        if let Some(nav) = nav.as_deref_mut() {
            nav.poll(sup.clock.now_ns() as f64 * 1e-9);
            if sup.exit_when_done && nav.mission_done() {
                let summary = nav.summary();
                tracing::info!(
                    goals = summary.goals.len(),
                    collisions = summary.collisions,
                    success = summary.success(),
                    "mission ended"
                );
                return Ok(Outcome::MissionDone { summary });
            }
        }
        if let Some(success) = sup.all_done() {
            let _ = health.publish(sup.health());
            return Ok(Outcome::AllExited { success });
        }
    }
}
