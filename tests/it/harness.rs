//! Starts real deployments with `strata up` and looks at them from outside.
//!
//! Every deployment gets its own iceoryx2 prefix and temporary folder; deployment tests hold a
//! global lock so they run one at a time (they compete for two cores). Every wait has a timeout.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use strata_interfaces::catalogue::{GROUND_TRUTH, HEALTH};
use strata_interfaces::msg::{DeploymentHealth, GroundTruth, ProcessHealth, SupervisedState};
use strata_runtime::clock::wait_until;
use strata_runtime::iox::{self, IoxConfig};
use strata_runtime::{Clock, Node};

/// The `XDG_STATE_HOME` of every deployment this harness starts, inside the test's own folder.
pub const STATE_HOME: &str = "state-home";

/// The state folder of a deployment this harness started in `dir` with `--prefix prefix`.
pub fn state_dir_of(dir: &TempDir, prefix: &str) -> PathBuf {
    strata_runtime::manifest::state_dir_in(&dir.0.join(STATE_HOME), prefix)
}

pub const STRATA: &str = env!("CARGO_BIN_EXE_strata");

static SERIAL: Mutex<()> = Mutex::new(());
static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// Holds the one-deployment-at-a-time lock (poisoning from a failed test is ignored).
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// `$STRATA_REFERENCE_DATA/<sub>`: the outside data a reference check reads (Moving AI's maps,
/// the OptiOdom runs, Carmen logs; README, "Reference data"). Such tests are ignored with the
/// reason "needs STRATA_REFERENCE_DATA", so a run that asks for them and has no data is a
/// failure that says what is missing, not a skip.
pub fn reference_data(sub: &str) -> PathBuf {
    let root = std::env::var_os("STRATA_REFERENCE_DATA").unwrap_or_else(|| {
        panic!("STRATA_REFERENCE_DATA is not set: point it at the reference data folder (README, \"Reference data\")")
    });
    let dir = PathBuf::from(root).join(sub);
    assert!(
        dir.is_dir(),
        "STRATA_REFERENCE_DATA has no {sub}/ folder: {} is missing",
        dir.display()
    );
    dir
}

/// The repository's own generated maps (`data/maps`, Moving AI's format).
pub fn generated_map(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/maps")
        .join(name)
}

/// A fresh name for prefixes and folders.
pub fn unique(tag: &str) -> String {
    format!(
        "it{}{}_{}_",
        std::process::id(),
        tag,
        COUNTER.fetch_add(1, Ordering::SeqCst)
    )
}

/// A temporary folder removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let path = std::env::temp_dir().join(format!("strata-{name}"));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create temp dir");
        Self(path)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub const ROBOT: &str = r#"
[robot]
footprint_radius_m = 0.25
wheel_radius_m = 0.05
wheelbase_m = 0.35
max_speed_mps = 0.8
max_reverse_speed_mps = 0.2
max_yaw_rate_radps = 2.0
max_accel_mps2 = 1.0
max_decel_mps2 = 2.0
max_yaw_accel_radps2 = 4.0
laser_mount = { x_m = 0.12, y_m = 0.0, theta_rad = 0.0 }
"#;

/// sim + teleop, the smallest deployment that moves. Tools are tested on its `pose`: the
/// simulator's oracle (no localizer runs here).
pub const SIM_AND_TELEOP: &str = r#"
[[process]]
name = "sim"
service = "sim"
[process.config]
pose_source = "oracle"
plant = "unicycle"
command_timeout_ms = 250

[[process]]
name = "teleop"
service = "teleop"
depends_on = ["sim"]
[process.config]
side_m = 1.0
speed_mps = 0.4
"#;

/// A manifest text for a deployment named `name`.
pub fn manifest_text(
    name: &str,
    prefix: &str,
    time_scale: f64,
    supervisor: &str,
    processes: &str,
) -> String {
    format!(
        "[deployment]\nname = \"{name}\"\nrobot_id = \"r1\"\niceoryx2_prefix = \"{prefix}\"\ntime_scale = {time_scale}\n{ROBOT}\n[supervisor]\n{supervisor}\n{processes}"
    )
}

/// The shipped example manifest `deploy/<name>.toml` with its `worlds/` and `config/` paths
/// made absolute, so it can be written anywhere.
pub fn deploy_manifest(name: &str) -> String {
    let deploy = std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy"))
        .expect("deploy folder");
    std::fs::read_to_string(deploy.join(format!("{name}.toml")))
        .expect("manifest")
        .replace("\"worlds/", &format!("\"{}/worlds/", deploy.display()))
        .replace("\"config/", &format!("\"{}/config/", deploy.display()))
}

/// Whether `pid` is a live (not zombie) process.
pub fn pid_alive(pid: u32) -> bool {
    if pid == 0 {
        return false;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => {
            let state = stat
                .rsplit(')')
                .next()
                .and_then(|s| s.split_whitespace().next());
            !matches!(state, Some("Z") | Some("X") | None)
        }
        Err(_) => false,
    }
}

pub fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// A running `strata up`.
pub struct Deployment {
    pub dir: TempDir,
    pub manifest: PathBuf,
    pub prefix: String,
    pub iox: IoxConfig,
    pub child: Option<Child>,
}

impl Deployment {
    /// Writes a manifest with `processes` and starts `strata up` on it.
    pub fn start(tag: &str, time_scale: f64, supervisor: &str, processes: &str) -> Self {
        let prefix = unique(tag);
        let dir = TempDir::new(&prefix);
        let manifest = dir.0.join("manifest.toml");
        std::fs::write(
            &manifest,
            manifest_text(tag, &prefix, time_scale, supervisor, processes),
        )
        .expect("write manifest");
        Self::start_manifest(dir, manifest, prefix)
    }

    pub fn start_manifest(dir: TempDir, manifest: PathBuf, prefix: String) -> Self {
        // A bridge in the manifest listens on a free loopback port: tests never collide.
        Self::start_manifest_with(
            dir,
            manifest,
            prefix,
            &["--zenoh-listen", "tcp/127.0.0.1:0"],
        )
    }

    /// Writes `manifest.toml` (deployment `name`, at 1x, default supervision) with
    /// `processes` into `dir`, and starts `strata up` on it with `args` only: the remote and
    /// viewer tests' bridges listen where their manifests say.
    pub fn start_in(
        dir: TempDir,
        prefix: String,
        name: &str,
        processes: &str,
        args: &[&str],
    ) -> Self {
        let manifest = dir.0.join("manifest.toml");
        std::fs::write(&manifest, manifest_text(name, &prefix, 1.0, "", processes))
            .expect("write manifest");
        Self::start_manifest_with(dir, manifest, prefix, args)
    }

    /// [`Deployment::start_manifest`] with `strata up` given `args` (and nothing else added).
    pub fn start_manifest_with(
        dir: TempDir,
        manifest: PathBuf,
        prefix: String,
        args: &[&str],
    ) -> Self {
        Self::start_manifest_env(dir, manifest, prefix, args, &[])
    }

    /// [`Deployment::start_manifest_with`], with `envs` added to `strata up`'s environment.
    pub fn start_manifest_env(
        dir: TempDir,
        manifest: PathBuf,
        prefix: String,
        args: &[&str],
        envs: &[(&str, String)],
    ) -> Self {
        let log = std::fs::File::create(dir.0.join("up.log")).expect("log file");
        let child = Command::new(STRATA)
            .arg("up")
            .args(args)
            .arg(&manifest)
            .arg("--prefix")
            .arg(&prefix)
            .env("STRATA_LOG", "info")
            // The default state folder (the mission journal) inside the test's own folder.
            .env("XDG_STATE_HOME", dir.0.join(STATE_HOME))
            .envs(envs.iter().map(|(k, v)| (*k, v.as_str())))
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("start strata up");
        Self {
            iox: IoxConfig::for_prefix(&prefix).expect("prefix"),
            dir,
            manifest,
            prefix,
            child: Some(child),
        }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.0.join("up.log")).unwrap_or_default()
    }

    pub fn supervisor_pid(&self) -> u32 {
        self.child.as_ref().map_or(0, |c| c.id())
    }

    /// A short-lived node of our own under the deployment's prefix (dropped right after use, so
    /// it never keeps the deployment's shared memory alive).
    pub fn with_node<T>(&self, f: impl FnOnce(&Node) -> Option<T>) -> Option<T> {
        let node = Node::create(
            &format!("it-{}", std::process::id()),
            &self.iox,
            Clock::start(1.0).expect("clock"),
        )
        .ok()?;
        f(&node)
    }

    /// Waits until the supervisor's health report satisfies `cond`.
    pub fn wait_health(
        &self,
        timeout: Duration,
        mut cond: impl FnMut(&DeploymentHealth) -> bool,
    ) -> Option<DeploymentHealth> {
        self.with_node(|node| {
            let sub = node.subscriber(HEALTH).ok()?;
            wait_until(timeout, || {
                sub.take_latest().ok().flatten().filter(|h| cond(h))
            })
        })
    }

    /// Waits until every process is running; returns the report.
    pub fn wait_running(&self, timeout: Duration) -> DeploymentHealth {
        self.wait_health(timeout, |h| {
            let procs = h.processes.as_slice().unwrap_or(&[]);
            !procs.is_empty()
                && procs
                    .iter()
                    .all(|p| p.state.get() == Ok(SupervisedState::Running))
        })
        .unwrap_or_else(|| panic!("deployment did not come up; log:\n{}", self.log()))
    }

    /// Waits for a ground-truth message satisfying `cond`.
    pub fn wait_ground_truth(
        &self,
        timeout: Duration,
        mut cond: impl FnMut(&GroundTruth) -> bool,
    ) -> Option<GroundTruth> {
        self.with_node(|node| {
            let sub = node.subscriber(GROUND_TRUTH).ok()?;
            wait_until(timeout, || {
                let mut found = None;
                while let Ok(Some(m)) = sub.receive() {
                    if cond(&m) {
                        found = Some(m);
                    }
                }
                found
            })
        })
    }

    /// Stops the deployment with SIGINT and returns its exit status.
    pub fn stop(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("deployment running");
        signal(child.id(), libc::SIGINT);
        wait_exit(&mut child, Duration::from_secs(20))
            .unwrap_or_else(|| panic!("strata up did not stop; log:\n{}", self.log()))
    }

    /// Waits for `strata up` to exit by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let mut child = self.child.take().expect("deployment running");
        wait_exit(&mut child, timeout)
            .unwrap_or_else(|| panic!("strata up did not exit; log:\n{}", self.log()))
    }

    /// Asserts nothing of the deployment is left in shared memory or the root path.
    pub fn assert_clean(&self) {
        let files = iox::shm_files(&self.prefix);
        assert!(
            files.is_empty(),
            "shared memory left behind: {files:?}\n{}",
            self.log()
        );
        assert!(
            !self.iox.root_dir().exists(),
            "iceoryx2 root folder left behind: {}",
            self.iox.root_dir().display()
        );
    }
}

impl Drop for Deployment {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            signal(child.id(), libc::SIGKILL);
            let _ = child.wait();
        }
        // Best-effort cleanup after a failed test.
        wait_until(Duration::from_secs(2), || {
            (iox::alive_nodes(&self.iox).is_empty()).then_some(())
        });
        iox::cleanup_dead_nodes(&self.iox);
        let _ = iox::remove_all(&self.iox);
    }
}

/// A loopback TCP port the OS has free now (bound to port 0, then let go), never one this test
/// process handed out before: two runs of the tests never share one, as ports taken from the
/// pid could.
pub fn free_port() -> u16 {
    static GIVEN: Mutex<Vec<u16>> = Mutex::new(Vec::new());
    let mut given = GIVEN.lock().unwrap_or_else(|e| e.into_inner());
    loop {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free loopback port")
            .port();
        if !given.contains(&port) {
            given.push(port);
            return port;
        }
    }
}

pub fn wait_exit(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    wait_until(timeout, || child.try_wait().ok().flatten())
}

/// The report's entry for process `name`.
pub fn process<'a>(health: &'a DeploymentHealth, name: &str) -> &'a ProcessHealth {
    health
        .processes
        .as_slice()
        .expect("valid report")
        .iter()
        .find(|p| p.process.as_str() == Ok(name))
        .unwrap_or_else(|| panic!("no process {name} in {health:?}"))
}

/// Runs the strata command with `args` to completion.
pub fn strata(args: &[&str], cwd: Option<&Path>) -> Output {
    strata_within(args, cwd, STRATA_TIMEOUT)
}

/// The longest a `strata` command of a test may run (the longest, a chaos run or a bench, take
/// a few minutes): past it the command is killed and the test fails, never hangs.
pub const STRATA_TIMEOUT: Duration = Duration::from_secs(900);

/// [`strata`] killed, and the test failed, if it runs past `timeout`.
#[track_caller]
pub fn strata_within(args: &[&str], cwd: Option<&Path>, timeout: Duration) -> Output {
    let mut cmd = Command::new(STRATA);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    let mut child = cmd.spawn().expect("run strata");
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        strata_runtime::thread::spawn("strata-output", move || {
            let mut bytes = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut bytes);
            }
            bytes
        })
        .expect("a thread for the command's output")
    };
    let stdout = drain(child.stdout.take().map(|p| Box::new(p) as _));
    let stderr = drain(child.stderr.take().map(|p| Box::new(p) as _));
    let status = wait_exit(&mut child, timeout);
    if status.is_none() {
        signal(child.id(), libc::SIGKILL);
        let _ = child.wait();
    }
    let out = Output {
        status: status.unwrap_or_else(|| child.wait().expect("reap strata")),
        stdout: stdout.join().unwrap_or_default(),
        stderr: stderr.join().unwrap_or_default(),
    };
    assert!(
        status.is_some(),
        "`strata {}` ran past {timeout:?} and was killed; stderr:\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs the strata command, asserts it succeeded, and parses its output as one JSON object.
#[track_caller]
pub fn strata_json(args: &[&str]) -> serde_json::Value {
    let out = strata(args, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// Runs the strata command, asserts it succeeded, and parses one JSON object per output line.
#[track_caller]
pub fn strata_json_lines(args: &[&str]) -> Vec<serde_json::Value> {
    let out = strata(args, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect()
}

/// The first message `strata topic echo <topic> --prefix <prefix>` prints within `timeout_s`, as
/// JSON (panics with `context` when none comes).
/// The first message of robot `robot_id`'s `topic` that `strata topic echo --remote` prints
/// through the bridge on `endpoint` (within 10 s), as JSON.
pub fn remote_one(robot_id: &str, topic: &str, endpoint: &str) -> Option<serde_json::Value> {
    let out = strata(
        &[
            "topic",
            "echo",
            topic,
            "--remote",
            robot_id,
            "--connect",
            endpoint,
            "-n",
            "1",
            "--timeout-s",
            "10",
        ],
        None,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().next()?).ok()
}

pub fn echo_one(topic: &str, prefix: &str, timeout_s: &str, context: &str) -> serde_json::Value {
    let out = strata(
        &[
            "topic",
            "echo",
            topic,
            "--prefix",
            prefix,
            "-n",
            "1",
            "--timeout-s",
            timeout_s,
        ],
        None,
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .next()
        .unwrap_or_else(|| panic!("no {topic} message; {context}"));
    serde_json::from_str(line).expect("a JSON line")
}

/// The arena's manifest with no goals of its own and a bridge on `endpoint` that takes remote
/// commands: `bridge_settings` are added to its config (`commands = [...]`, rates).
pub fn arena_taking_commands(endpoint: &str, bridge_settings: &str) -> String {
    let text = deploy_manifest("arena");
    let start = text.find("goals = [").expect("goals");
    let end = start + text[start..].find(']').expect("end of goals") + 1;
    let text = format!("{}goals = []{}", &text[..start], &text[end..]).replace(
        "zenoh = { listen = [\"tcp/127.0.0.1:7449\"] }",
        &format!("{bridge_settings}\nzenoh = {{ listen = [\"{endpoint}\"] }}"),
    );
    assert!(text.contains(bridge_settings), "the arena's bridge config");
    text
}

/// Starts `strata up <manifest> --exit-when-done --json` at `time_scale` with `extra`
/// arguments; its summary goes to `dir/summary.json`, its log to `dir/up.log`.
pub fn start_mission_at(
    dir: &TempDir,
    manifest: &std::path::Path,
    prefix: &str,
    extra: &[&std::ffi::OsStr],
    time_scale: &str,
) -> std::process::Child {
    let stdout = std::fs::File::create(dir.0.join("summary.json")).expect("summary file");
    let stderr = std::fs::File::create(dir.0.join("up.log")).expect("log file");
    Command::new(STRATA)
        .arg("up")
        // A bridge in the manifest listens on a free loopback port: tests never collide.
        .args(["--zenoh-listen", "tcp/127.0.0.1:0"])
        .arg(manifest)
        .args(["--prefix", prefix, "--time-scale", time_scale])
        .args(["--exit-when-done", "--json"])
        .args(extra)
        .env("STRATA_LOG", "info")
        // The default state folder (the mission journal) inside the test's own folder.
        .env("XDG_STATE_HOME", dir.0.join(STATE_HOME))
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .expect("start strata up")
}

pub fn log_of(dir: &TempDir) -> String {
    std::fs::read_to_string(dir.0.join("up.log")).unwrap_or_default()
}

/// The summary `strata up` printed (panics with the log when it is not one JSON object).
pub fn summary_of(dir: &TempDir) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.0.join("summary.json")).unwrap_or_default();
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("summary `{text}` is not JSON ({e}); log:\n{}", log_of(dir)))
}
