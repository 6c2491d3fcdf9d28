//! The process layer's system calls: starting a child, signalling its process group, reaping,
//! and copying its output.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use strata_runtime::context::{
    ENV_EPOCH_NS, ENV_MANIFEST, ENV_PREFIX, ENV_PROCESS, ENV_TIME_SCALE,
};
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::Clock;

use crate::policy::Exit;

/// Lines of the children's output that could not be written (a closed pipe, a full disk):
/// dropped, and counted here, as logging must never stop the robot.
static DROPPED_LINES: AtomicU64 = AtomicU64::new(0);

/// How many lines of output were dropped so far: the children's that could not be forwarded,
/// and the supervisor's own log lines that could not be written.
pub fn dropped_lines() -> u64 {
    DROPPED_LINES.load(Ordering::Relaxed) + strata_runtime::telemetry::stderr_failures()
}

/// Starts `spec` as `strata service <service>`, in its own process group, dying with us.
pub fn spawn(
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
        // systemd's variables are the supervisor's alone.
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .env_remove("WATCHDOG_PID")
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
    let streams: [(Option<Box<dyn std::io::Read + Send>>, bool); 2] = [
        (child.stdout.take().map(|s| Box::new(s) as _), false),
        (child.stderr.take().map(|s| Box::new(s) as _), true),
    ];
    for (stream, is_err) in streams {
        let Some(stream) = stream else { continue };
        let name = spec.name.clone();
        strata_runtime::thread::spawn(format!("out-{name}"), move || {
            forward_output(&name, stream, is_err)
        })
        .context("cannot start an output thread")?;
    }
    Ok(child)
}

/// Copies a child's output line by line, prefixed with its name: standard output to ours,
/// standard error to ours. A line that cannot be written is dropped and counted; the child's
/// pipe is still drained, so the child never blocks on a full pipe.
fn forward_output(name: &str, stream: Box<dyn std::io::Read + Send>, is_err: bool) {
    let reader = BufReader::new(stream);
    for line in reader.split(b'\n') {
        let Ok(line) = line else { break };
        let text = String::from_utf8_lossy(&line);
        let written = if is_err {
            writeln!(std::io::stderr().lock(), "{name:>10} | {text}")
        } else {
            writeln!(std::io::stdout().lock(), "{name:>10} | {text}")
        };
        if written.is_err() {
            DROPPED_LINES.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Signals a child's process group and the child itself.
///
/// Only call this while the child is not yet reaped (alive, or a zombie): until `waitpid`
/// collects it, its pid — and so its group's id — cannot be given to another process, so the
/// signal cannot reach a stranger that reused the number.
pub fn kill_group(pid: u32, signal: libc::c_int) {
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
pub fn has_exited(pid: u32) -> bool {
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

/// How a process ended, for the policy.
pub fn exit_of(status: ExitStatus) -> Exit {
    match (status.code(), status.signal()) {
        (Some(0), _) => Exit::Normal,
        (Some(_), _) => Exit::Error,
        _ => Exit::Signal,
    }
}

/// How a process ended, for logs.
pub fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with status {code}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "ended".into(),
    }
}
