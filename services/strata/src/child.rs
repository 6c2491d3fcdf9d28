//! A deployment started as a child `strata up`, for commands that drive or measure one
//! (`calibrate umbmark --sim`, `bench motion`). Stopped and cleaned up on drop.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;
use strata_motion::service::{CalibrationFile, Config as MotionConfig};
use strata_runtime::clock::wait_until;
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::Manifest;

/// A running child deployment.
pub struct Running {
    child: Child,
    /// Its iceoryx2 config.
    pub iox: IoxConfig,
    log: PathBuf,
}

impl Running {
    /// What it logged so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Stops it with SIGINT (SIGKILL after 20 s).
    pub fn stop(self) -> anyhow::Result<()> {
        self.stop_and_inspect().map(|_| ())
    }

    /// Stops it as [`Running::stop`] does, and says what it left behind before this cleans it
    /// up: whether it exited by itself, and its shared-memory files and root folder.
    pub fn stop_and_inspect(mut self) -> anyhow::Result<Leftovers> {
        // SAFETY: plain syscall.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGINT);
        }
        let status = wait_until(Duration::from_secs(20), || {
            self.child.try_wait().ok().flatten()
        });
        let exited = status.is_some_and(|s| s.success());
        if status.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        Ok(Leftovers {
            exited_cleanly: exited,
            shm_files: iox::shm_files(self.iox.prefix()).len(),
            root_dir: self.iox.root_dir().exists(),
        })
    }
}

/// Waits until the deployment's `health` lists `n` processes (any number when `None`), every
/// one running; returns their pids.
pub fn wait_all_running(
    node: &strata_runtime::Node,
    n: Option<usize>,
    timeout: Duration,
) -> anyhow::Result<Option<Vec<u32>>> {
    use strata_interfaces::msg::SupervisedState;
    let health = node.subscriber(strata_interfaces::catalogue::HEALTH)?;
    Ok(wait_until(timeout, || {
        let h = health.take_latest().ok().flatten()?;
        let ps = h.processes.as_slice().ok()?;
        (!ps.is_empty()
            && n.is_none_or(|n| ps.len() == n)
            && ps
                .iter()
                .all(|p| p.state.get() == Ok(SupervisedState::Running)))
        .then(|| ps.iter().map(|p| p.pid).collect())
    }))
}

/// What a stopped deployment left behind (before [`Running`]'s own cleanup).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Leftovers {
    /// `strata up` exited with status 0 within 20 s of SIGINT.
    pub exited_cleanly: bool,
    /// Its shared-memory files still in `/dev/shm`.
    pub shm_files: usize,
    /// Its iceoryx2 root folder still exists.
    pub root_dir: bool,
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        clean_up(&self.iox);
    }
}

/// What a deployment that ended (or was killed) left in shared memory, removed: its processes
/// get 2 s to go (they die with their supervisor), then dead nodes and the root folder go.
pub fn clean_up(iox: &IoxConfig) {
    wait_until(Duration::from_secs(2), || {
        iox::alive_nodes(iox).is_empty().then_some(())
    });
    iox::cleanup_dead_nodes(iox);
    let _ = iox::remove_all(iox);
}

/// Starts `strata up <manifest>` with its output in `dir`; `prefix` must be the manifest's.
pub fn start(manifest: &Path, dir: &Path, prefix: &str) -> anyhow::Result<Running> {
    // An internal deployment: its bridge (if any) takes a free port, not the manifest's.
    start_in(manifest, dir, prefix, None, "tcp/127.0.0.1:0")
}

/// As [`start`], inside network namespace `netns` (`ip netns exec`) when given, with its
/// bridge listening on `listen`.
pub fn start_in(
    manifest: &Path,
    dir: &Path,
    prefix: &str,
    netns: Option<&str>,
    listen: &str,
) -> anyhow::Result<Running> {
    let log = dir.join(format!("{prefix}up.log"));
    let file = std::fs::File::create(&log)?;
    let exe = std::env::current_exe()?;
    let mut command = match netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(&exe);
            c
        }
        None => Command::new(&exe),
    };
    let child = command
        .arg("up")
        .arg(manifest)
        .arg("--prefix")
        .arg(prefix)
        .arg("--zenoh-listen")
        .arg(listen)
        // Its state folder (the mission journal) inside `dir`, which the caller removes.
        .env("XDG_STATE_HOME", dir.join("state"))
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .spawn()
        .context("cannot start the deployment")?;
    Ok(Running {
        child,
        iox: IoxConfig::for_prefix(prefix)?,
        log,
    })
}

/// A checked manifest, its motion process, and that process's configuration and calibration.
pub fn load_with_motion(
    path: &Path,
) -> anyhow::Result<(Manifest, ProcessSpec, MotionConfig, CalibrationFile)> {
    let manifest = Manifest::load(path)?;
    crate::services::check_manifest(&manifest)?;
    let motion = manifest
        .processes
        .iter()
        .find(|p| p.service == "motion")
        .cloned()
        .context("the manifest has no motion process")?;
    let (config, calibration) = strata_motion::check_config(&motion, &manifest.robot)?;
    Ok((manifest, motion, config, calibration))
}

/// Whether process `pid` exists (a zombie counts until it is reaped).
pub fn pid_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    pid != 0 && unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
}

/// Sends `signal` to process `pid`.
pub fn signal_pid(pid: u32, signal: libc::c_int) {
    if pid != 0 {
        // SAFETY: plain syscall; a process that is gone gives ESRCH, ignored.
        unsafe {
            libc::kill(pid as libc::pid_t, signal);
        }
    }
}
