//! The deployment manifest: the deployment, the robot description, and the processes.
//!
//! A manifest is deserialized into [`RawManifest`] (the TOML schema, unknown keys refused) and
//! then validated into [`Manifest`]: unique process names, known dependencies, no dependency
//! cycles, a usable iceoryx2 prefix. Every error names the file, the line and the key.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

pub use strata_core::robot::{MountPose, RobotDescription};

use crate::config::{self, line_of, FileError};
pub use strata_core::supervision::{RestartPolicy, Strategy};

/// The TOML schema of a manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawManifest {
    /// `[deployment]`.
    pub deployment: RawDeployment,
    /// `[robot]`.
    pub robot: RobotDescription,
    /// `[supervisor]`, optional.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    /// `[[process]]` entries.
    #[serde(default, rename = "process")]
    pub processes: Vec<RawProcess>,
    /// `[record]`, optional: record the deployment from its start, as a process named
    /// [`RECORDER_PROCESS`] running the `recorder` service with this table as its
    /// configuration would.
    pub record: Option<toml::Spanned<toml::Table>>,
}

/// The name of the process a manifest's `[record]` table adds.
pub const RECORDER_PROCESS: &str = "recorder";

/// `[deployment]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDeployment {
    /// Deployment name (letters, digits, `-`, `_`).
    pub name: String,
    /// Robot identifier, used in Zenoh keys (`strata/<robot_id>/<topic>`).
    pub robot_id: String,
    /// iceoryx2 prefix isolating this deployment's shared memory; default `strata_<name>_`.
    pub iceoryx2_prefix: Option<String>,
    /// Deployment seconds per wall second (default 1.0).
    #[serde(default = "one")]
    pub time_scale: f64,
    /// Where the deployment keeps what must outlive its processes (the executive's mission
    /// journal); relative to the manifest. Default: a per-user state folder named after the
    /// iceoryx2 prefix (see [`Manifest::state_dir_for`]).
    pub state_dir: Option<PathBuf>,
    /// `strata chaos` may inject faults into this deployment although it has no simulator (a
    /// real robot): the operator's explicit choice. Default false.
    #[serde(default)]
    pub chaos_allowed: bool,
}

fn one() -> f64 {
    1.0
}

/// `[supervisor]`: deadlines, the restart budget and the restart groups.
///
/// Every deadline here is wall time: a loaded machine stalls a process for the same wall time
/// whatever the deployment's time scale, so a test at 3x sees no false hangs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// A started process must report ready within this.
    pub startup_timeout_ms: u64,
    /// A process whose last heartbeat is older than this is hung. Processes beat five times
    /// per timeout (at most every 100 ms).
    pub heartbeat_timeout_ms: u64,
    /// How long a process gets to exit after SIGTERM before SIGKILL (wall time).
    pub stop_timeout_ms: u64,
    /// Restarts allowed per process within `restart_window_s`; one more is a crash loop and
    /// the supervisor gives up (emergency stop, shutdown).
    pub max_restarts: u32,
    /// Restarts allowed for the whole deployment within `restart_window_s` (default: three
    /// times `max_restarts`); one more is a systemic fault and the supervisor gives up.
    pub max_restarts_total: Option<u32>,
    /// The restart budget's window, seconds.
    pub restart_window_s: f64,
    /// Wait before restarting a process.
    pub restart_delay_ms: u64,
    /// `[[supervisor.group]]`: processes restarted together. A process in no group is restarted
    /// alone (`one_for_one`).
    #[serde(rename = "group")]
    pub groups: Vec<GroupConfig>,
    /// `replan = { ... }`: the supervisor's replanning rules (docs/replanning.md), read by the
    /// supervisor crate; absent, its defaults.
    pub replan: Option<toml::Table>,
}

/// `[[supervisor.group]]`: a restart group, as an Erlang/OTP supervisor's children.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupConfig {
    /// The group's name, for logs.
    pub name: String,
    /// What else restarts when one member fails.
    pub strategy: Strategy,
    /// Its members, by process name.
    pub processes: Vec<String>,
}

impl SupervisorConfig {
    /// The deployment-wide restart budget: `max_restarts_total`, or three per-process budgets.
    pub fn total_restarts(&self) -> u32 {
        self.max_restarts_total
            .unwrap_or(self.max_restarts.saturating_mul(3))
    }
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            startup_timeout_ms: 10_000,
            heartbeat_timeout_ms: 400,
            stop_timeout_ms: 3_000,
            max_restarts: 5,
            max_restarts_total: None,
            restart_window_s: 60.0,
            restart_delay_ms: 10,
            groups: Vec::new(),
            replan: None,
        }
    }
}

/// `[[process]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProcess {
    /// Unique name within the deployment.
    pub name: String,
    /// Which service it runs (`sim`, `teleop`, ...).
    pub service: String,
    /// Names of processes that must be ready first.
    #[serde(default)]
    pub depends_on: Vec<String>,
    /// Restart policy.
    #[serde(default)]
    pub restart: RestartPolicy,
    /// The service's configuration, inline.
    pub config: Option<toml::Spanned<toml::Table>>,
    /// The service's configuration, as a file relative to the manifest.
    pub config_file: Option<PathBuf>,
}

/// A validated manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// Where it was read from.
    pub path: PathBuf,
    /// Deployment name.
    pub name: String,
    /// Robot identifier.
    pub robot_id: String,
    /// iceoryx2 prefix.
    pub prefix: String,
    /// Time scale.
    pub time_scale: f64,
    /// `state_dir` as the manifest sets it (made absolute), if it does.
    pub state_dir: Option<PathBuf>,
    /// Whether `strata chaos` may run on it without a simulator.
    pub chaos_allowed: bool,
    /// The robot.
    pub robot: RobotDescription,
    /// Supervisor settings.
    pub supervisor: SupervisorConfig,
    /// Processes in start order (dependencies first).
    pub processes: Vec<ProcessSpec>,
}

/// A validated `[[process]]`.
#[derive(Debug, Clone)]
pub struct ProcessSpec {
    /// Unique name.
    pub name: String,
    /// Position of its `[[process]]` entry in the file, from 0.
    pub index: usize,
    /// Line of its `name` in the manifest, when found.
    pub line: Option<usize>,
    /// Service.
    pub service: String,
    /// Dependencies (by name).
    pub depends_on: Vec<String>,
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Its configuration table (inline or loaded from `config_file`; empty when none).
    pub config: toml::Table,
    /// Where the configuration came from, for error messages.
    pub config_source: PathBuf,
    /// Line of the configuration's start in `config_source`.
    pub config_line: Option<usize>,
    /// Key prefix of the configuration in `config_source` (`process[0].config`, or empty).
    pub config_key: String,
}

impl ProcessSpec {
    /// `path` as named in this process's configuration: relative to the file the configuration
    /// came from.
    pub fn resolve(&self, path: &Path) -> PathBuf {
        self.config_source
            .parent()
            .unwrap_or(Path::new("."))
            .join(path)
    }

    /// Parses this process's configuration as `T`; errors name the file, line and key.
    pub fn parse_config<T: serde::de::DeserializeOwned>(&self) -> Result<T, FileError> {
        config::from_table(
            &self.config_source,
            self.config_line,
            &self.config_key,
            &self.config,
        )
    }

    /// An error about this process's configuration table, naming its file, line and key.
    pub fn config_error(&self, message: impl Into<String>) -> FileError {
        let mut e = FileError::new(&self.config_source, message).at_key(self.config_key.clone());
        e.line = self.config_line;
        e
    }

    /// Parses the configuration as `T` and checks it with `validate`, whose message becomes a
    /// [`FileError`] at this process's table.
    pub fn parse_checked<T: serde::de::DeserializeOwned>(
        &self,
        validate: impl FnOnce(&T) -> Result<(), String>,
    ) -> Result<T, FileError> {
        let config: T = self.parse_config()?;
        validate(&config).map_err(|m| self.config_error(m))?;
        Ok(config)
    }
}

/// The longest prefix iceoryx2 0.10 can use: longer ones make its event listeners' Unix socket
/// paths too long (measured: 24 works, 25 fails with `ResourceCreationFailed`).
const MAX_PREFIX_LEN: usize = 24;

/// Whether `prefix` is usable as an iceoryx2 prefix and a file name.
pub fn validate_prefix(prefix: &str) -> Result<(), String> {
    if prefix.is_empty() || prefix.len() > MAX_PREFIX_LEN {
        return Err(format!(
            "iceoryx2 prefix `{prefix}` must be 1 to {MAX_PREFIX_LEN} characters"
        ));
    }
    if !prefix
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(format!(
            "iceoryx2 prefix `{prefix}` may contain only ASCII letters, digits, `_` and `-`"
        ));
    }
    Ok(())
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= strata_interfaces::Name::CAPACITY
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// The state folder of a deployment under iceoryx2 prefix `prefix` whose state home
/// (`$XDG_STATE_HOME`) is `base`: `<base>/strata/<prefix without its trailing _>`.
pub fn state_dir_in(base: &Path, prefix: &str) -> PathBuf {
    base.join("strata").join(prefix.trim_end_matches('_'))
}

impl Manifest {
    /// Reads and validates the manifest at `path`.
    pub fn load(path: &Path) -> Result<Self, FileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| FileError::new(path, format!("cannot read: {e}")))?;
        Self::from_str(path, &text)
    }

    /// Validates the manifest text `text`, read from `path`.
    pub fn from_str(path: &Path, text: &str) -> Result<Self, FileError> {
        let mut raw: RawManifest = config::from_str(path, text)?;
        let src = Source { path, text };
        let from_record = src.add_recorder(&mut raw)?;
        let prefix = src.check_deployment(&raw.deployment)?;
        check_robot(&raw.robot).map_err(|(key, m)| {
            let field = key.rsplit('.').next().unwrap_or(&key).to_string();
            src.err_at(&key, &field, m)
        })?;
        src.check_supervisor(&raw.supervisor)?;
        if raw.processes.len() > strata_interfaces::msg::DeploymentHealth::MAX_PROCESSES {
            return Err(FileError::new(
                path,
                format!(
                    "{} processes; a deployment has at most {}",
                    raw.processes.len(),
                    strata_interfaces::msg::DeploymentHealth::MAX_PROCESSES
                ),
            ));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let mut specs = src.process_specs(&raw.processes, base)?;
        if from_record {
            // Its configuration's errors name the table the user wrote.
            if let Some(recorder) = specs.last_mut() {
                recorder.config_key = "record".into();
            }
        }
        src.check_references(&specs, &raw.supervisor)?;
        let order = start_order(&specs).map_err(|cycle| {
            FileError::new(path, format!("dependency cycle: {}", cycle.join(" -> ")))
                .at_key("process.depends_on")
        })?;
        let processes = order.into_iter().map(|i| specs[i].clone()).collect();
        let d = raw.deployment;
        Ok(Manifest {
            path: path.to_path_buf(),
            state_dir: d.state_dir.as_ref().map(|dir| base.join(dir)),
            name: d.name,
            robot_id: d.robot_id,
            prefix,
            time_scale: d.time_scale,
            chaos_allowed: d.chaos_allowed,
            robot: raw.robot,
            supervisor: raw.supervisor,
            processes,
        })
    }

    /// The deployment's state folder when it runs under iceoryx2 prefix `prefix`: the
    /// manifest's `state_dir`, or `$XDG_STATE_HOME/strata/<prefix>` (`~/.local/state/strata/…`
    /// without it; the temporary folder without a home). Named after the prefix, as two
    /// deployments running at once never share one.
    pub fn state_dir_for(&self, prefix: &str) -> PathBuf {
        if let Some(dir) = &self.state_dir {
            return dir.clone();
        }
        let base = std::env::var_os("XDG_STATE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| {
                std::env::var_os("HOME")
                    .filter(|v| !v.is_empty())
                    .map(|h| PathBuf::from(h).join(".local/state"))
            })
            .unwrap_or_else(|| std::env::temp_dir().join("strata-state"));
        state_dir_in(&base, prefix)
    }

    /// The process named `name`.
    pub fn process(&self, name: &str) -> Option<&ProcessSpec> {
        self.processes.iter().find(|p| p.name == name)
    }

    /// Startup deadline in deployment time.
    pub fn startup_timeout(&self) -> Duration {
        Duration::from_millis(self.supervisor.startup_timeout_ms)
    }
}

/// A manifest's text while it is checked: errors name its file, and the line of what they
/// point at.
struct Source<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Source<'_> {
    /// The line where `needle` first stands.
    fn line(&self, needle: &str) -> Option<usize> {
        self.text
            .find(needle)
            .map(|offset| line_of(self.text, offset))
    }

    /// An error at `key`, on the line of `needle`.
    fn err_at(&self, key: &str, needle: &str, message: String) -> FileError {
        let mut err = FileError::new(self.path, message).at_key(key);
        err.line = self.line(needle);
        err
    }

    /// `[record]` as the process it stands for; true when there was one.
    fn add_recorder(&self, raw: &mut RawManifest) -> Result<bool, FileError> {
        let Some(record) = raw.record.take() else {
            return Ok(false);
        };
        if raw.processes.iter().any(|p| p.name == RECORDER_PROCESS) {
            let mut e = FileError::new(
                self.path,
                format!(
                    "`[record]` adds a process named `{RECORDER_PROCESS}`, and the manifest \
                     already has one; keep one of the two"
                ),
            )
            .at_key("record");
            e.line = Some(line_of(self.text, record.span().start));
            return Err(e);
        }
        raw.processes.push(RawProcess {
            name: RECORDER_PROCESS.into(),
            service: "recorder".into(),
            depends_on: Vec::new(),
            restart: RestartPolicy::default(),
            config: Some(record),
            config_file: None,
        });
        Ok(true)
    }

    /// `[deployment]`: its names and time scale; the iceoryx2 prefix it runs under.
    fn check_deployment(&self, d: &RawDeployment) -> Result<String, FileError> {
        if !valid_name(&d.name) {
            return Err(self.err_at(
                "deployment.name",
                "name",
                format!(
                    "`{}` is not a valid name (1-{} ASCII letters, digits, `_`, `-`)",
                    d.name,
                    strata_interfaces::Name::CAPACITY
                ),
            ));
        }
        if !valid_name(&d.robot_id) {
            return Err(self.err_at(
                "deployment.robot_id",
                "robot_id",
                format!("`{}` is not a valid robot id", d.robot_id),
            ));
        }
        let prefix = d
            .iceoryx2_prefix
            .clone()
            .unwrap_or_else(|| format!("strata_{}_", d.name));
        validate_prefix(&prefix)
            .map_err(|m| self.err_at("deployment.iceoryx2_prefix", "iceoryx2_prefix", m))?;
        crate::clock::Clock::with_epoch(0, d.time_scale)
            .map_err(|e| self.err_at("deployment.time_scale", "time_scale", e.to_string()))?;
        Ok(prefix)
    }

    /// `[supervisor]`'s deadlines and restart window.
    fn check_supervisor(&self, s: &SupervisorConfig) -> Result<(), FileError> {
        if s.startup_timeout_ms == 0 || s.heartbeat_timeout_ms == 0 {
            return Err(self.err_at(
                "supervisor",
                "[supervisor]",
                "startup_timeout_ms and heartbeat_timeout_ms must be greater than 0".into(),
            ));
        }
        if !(s.restart_window_s.is_finite() && s.restart_window_s > 0.0) {
            return Err(self.err_at(
                "supervisor.restart_window_s",
                "restart_window_s",
                "must be a positive number of seconds".into(),
            ));
        }
        Ok(())
    }

    /// Each `[[process]]`, named once and configured once (inline or from a file relative to
    /// `base`), in the manifest's order.
    fn process_specs(
        &self,
        processes: &[RawProcess],
        base: &Path,
    ) -> Result<Vec<ProcessSpec>, FileError> {
        let mut specs: Vec<ProcessSpec> = Vec::new();
        for (i, p) in processes.iter().enumerate() {
            let key = format!("process[{i}]");
            let name_line = self.line(&format!("\"{}\"", p.name));
            let name_err = |m: String| {
                let mut e = FileError::new(self.path, m).at_key(format!("{key}.name"));
                e.line = name_line;
                e
            };
            if !valid_name(&p.name) {
                return Err(name_err(format!(
                    "`{}` is not a valid process name (1-{} ASCII letters, digits, `_`, `-`)",
                    p.name,
                    strata_interfaces::Name::CAPACITY
                )));
            }
            if specs.iter().any(|s| s.name == p.name) {
                return Err(name_err(format!("duplicate process name `{}`", p.name)));
            }
            let (config, config_source, config_line, config_key) = match (&p.config, &p.config_file)
            {
                (Some(_), Some(_)) => {
                    return Err(name_err(
                        "set either `config` or `config_file`, not both".into(),
                    ))
                }
                (Some(table), None) => (
                    table.get_ref().clone(),
                    self.path.to_path_buf(),
                    Some(line_of(self.text, table.span().start)),
                    format!("{key}.config"),
                ),
                (None, Some(file)) => {
                    let file = base.join(file);
                    let table: toml::Table = config::load(&file)?;
                    (table, file, None, String::new())
                }
                (None, None) => (
                    toml::Table::new(),
                    self.path.to_path_buf(),
                    None,
                    key.clone(),
                ),
            };
            specs.push(ProcessSpec {
                name: p.name.clone(),
                index: i,
                line: name_line,
                service: p.service.clone(),
                depends_on: p.depends_on.clone(),
                restart: p.restart,
                config,
                config_source,
                config_line,
                config_key,
            });
        }
        Ok(specs)
    }

    /// Every process a dependency or a restart group names exists, and none is in two groups.
    fn check_references(
        &self,
        specs: &[ProcessSpec],
        supervisor: &SupervisorConfig,
    ) -> Result<(), FileError> {
        let known = |name: &str| specs.iter().any(|s| s.name == name);
        for (i, p) in specs.iter().enumerate() {
            for dep in &p.depends_on {
                if !known(dep) {
                    let mut e = FileError::new(
                        self.path,
                        format!("process `{}` depends on unknown process `{dep}`", p.name),
                    )
                    .at_key(format!("process[{i}].depends_on"));
                    e.line = self.line(&format!("\"{dep}\""));
                    return Err(e);
                }
            }
        }
        let mut grouped: HashMap<&str, &str> = HashMap::new();
        for (g, group) in supervisor.groups.iter().enumerate() {
            let key = format!("supervisor.group[{g}].processes");
            for member in &group.processes {
                let mut e = FileError::new(self.path, String::new()).at_key(key.clone());
                e.line = self.line(&format!("\"{member}\""));
                if !known(member) {
                    e.message = format!(
                        "restart group `{}` names unknown process `{member}`",
                        group.name
                    );
                    return Err(e);
                }
                if let Some(other) = grouped.insert(member, &group.name) {
                    e.message = format!(
                        "process `{member}` is in two restart groups, `{other}` and `{}`",
                        group.name
                    );
                    return Err(e);
                }
            }
        }
        Ok(())
    }
}

fn check_robot(r: &RobotDescription) -> Result<(), (String, String)> {
    r.check().map_err(|(key, m)| (format!("robot.{key}"), m))
}

/// Topological order of `specs` by `depends_on`; on a cycle, the names along it.
fn start_order(specs: &[ProcessSpec]) -> Result<Vec<usize>, Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Visiting,
        Done,
    }
    let index: BTreeMap<&str, usize> = specs
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.as_str(), i))
        .collect();
    let mut marks = vec![Mark::New; specs.len()];
    let mut order = Vec::with_capacity(specs.len());
    fn visit(
        i: usize,
        specs: &[ProcessSpec],
        index: &BTreeMap<&str, usize>,
        marks: &mut [Mark],
        order: &mut Vec<usize>,
        stack: &mut Vec<usize>,
    ) -> Result<(), Vec<String>> {
        match marks[i] {
            Mark::Done => return Ok(()),
            Mark::Visiting => {
                let from = stack.iter().position(|&s| s == i).unwrap_or(0);
                let mut cycle: Vec<String> = stack[from..]
                    .iter()
                    .map(|&s| specs[s].name.clone())
                    .collect();
                cycle.push(specs[i].name.clone());
                return Err(cycle);
            }
            Mark::New => {}
        }
        marks[i] = Mark::Visiting;
        stack.push(i);
        for dep in &specs[i].depends_on {
            visit(index[dep.as_str()], specs, index, marks, order, stack)?;
        }
        stack.pop();
        marks[i] = Mark::Done;
        order.push(i);
        Ok(())
    }
    for i in 0..specs.len() {
        visit(i, specs, &index, &mut marks, &mut order, &mut Vec::new())?;
    }
    Ok(order)
}

#[cfg(test)]
mod tests;
