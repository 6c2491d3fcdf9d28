//! One whole deployment run to the end of its mission, for the benchmarks that drive many:
//! `strata up --exit-when-done --json` as a child, on a manifest derived from a base, with a
//! bound on the wall time, its summary read back, and what a killed run left in shared memory
//! cleaned up.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::Context as _;
use strata_runtime::clock::wait_until;
use strata_supervisor::record::MissionSummary;

/// The keys of a process's `config` that name files, relative to the manifest.
const PATH_KEYS: [&str; 3] = ["world", "map", "calibration_file"];

/// The folder a manifest's relative paths are read from, absolute.
pub fn base_dir(manifest: &Path) -> anyhow::Result<PathBuf> {
    let dir = manifest.parent().unwrap_or(Path::new(""));
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    std::fs::canonicalize(dir).with_context(|| format!("cannot find {}", dir.display()))
}

/// Makes every file a manifest names (a process's `config_file`, and the `world`, `map` and
/// `calibration_file` of its inline config) absolute against `base_dir`, so that the manifest
/// can be written anywhere.
pub fn absolute_paths(doc: &mut toml::Table, base_dir: &Path) {
    let absolute = |v: &mut toml::Value| {
        if let Some(s) = v.as_str() {
            if Path::new(s).is_relative() {
                *v = base_dir.join(s).display().to_string().into();
            }
        }
    };
    let Some(processes) = doc.get_mut("process").and_then(toml::Value::as_array_mut) else {
        return;
    };
    for p in processes.iter_mut().filter_map(toml::Value::as_table_mut) {
        if let Some(file) = p.get_mut("config_file") {
            absolute(file);
        }
        if let Some(config) = p.get_mut("config").and_then(toml::Value::as_table_mut) {
            for key in PATH_KEYS {
                if let Some(v) = config.get_mut(key) {
                    absolute(v);
                }
            }
        }
    }
}

/// Sets `[deployment]`'s iceoryx2 prefix and time scale and drops its state folder (each run
/// keeps its state under its own `XDG_STATE_HOME`).
pub fn set_deployment(doc: &mut toml::Table, prefix: &str, time_scale: f64) -> anyhow::Result<()> {
    let deployment = doc
        .entry("deployment")
        .or_insert_with(|| toml::Value::Table(Default::default()))
        .as_table_mut()
        .context("[deployment] is not a table")?;
    deployment.insert("iceoryx2_prefix".into(), prefix.into());
    deployment.insert("time_scale".into(), time_scale.into());
    deployment.remove("state_dir");
    Ok(())
}

/// Writes a derived manifest (its files already absolute) into `dir` as `manifest-<tag>.toml`:
/// never beside the shipped manifests.
pub fn write_manifest(dir: &Path, tag: &str, text: &str) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("manifest-{tag}.toml"));
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// The service of a `[[process]]` entry.
pub fn service_of(p: &toml::Value) -> &str {
    p.get("service")
        .and_then(toml::Value::as_str)
        .unwrap_or_default()
}

/// One run's files in `dir`, named by `tag`: `summary-<tag>.json` (stdout), `up-<tag>.log`
/// (stderr) and `state-<tag>/` (the state folder).
pub struct Up<'a> {
    /// The manifest to run.
    pub manifest: &'a Path,
    /// Its iceoryx2 prefix (to clean up after a killed run).
    pub prefix: &'a str,
    /// Where the run's files go.
    pub dir: &'a Path,
    /// Names the run's files.
    pub tag: &'a str,
    /// Wall time after which the run is interrupted (then killed 20 s later).
    pub limit: Duration,
    /// Also plot the run into `plot-<tag>.png`.
    pub plot: bool,
}

impl Up<'_> {
    /// The run's log file (the deployment's stderr).
    pub fn log(&self) -> PathBuf {
        self.dir.join(format!("up-{}.log", self.tag))
    }

    /// Runs the deployment to the end of its mission (or the limit) and returns its summary:
    /// `None` when it wrote none (killed, or it failed to start: the log says why).
    pub fn run(&self) -> anyhow::Result<Option<MissionSummary>> {
        let summary = self.dir.join(format!("summary-{}.json", self.tag));
        let out = std::fs::File::create(&summary)
            .with_context(|| format!("cannot write {}", summary.display()))?;
        let log = std::fs::File::create(self.log())
            .with_context(|| format!("cannot write {}", self.log().display()))?;
        let mut command = Command::new(std::env::current_exe()?);
        command.arg("up");
        if self.plot {
            command
                .arg("--plot")
                .arg(self.dir.join(format!("plot-{}.png", self.tag)));
        }
        command
            .arg(self.manifest)
            .args(["--exit-when-done", "--json"])
            .args(["--zenoh-listen", "tcp/127.0.0.1:0"])
            .env(
                "XDG_STATE_HOME",
                self.dir.join(format!("state-{}", self.tag)),
            );
        // The goals' own timeouts end a stuck mission; the limit only guards against a hang.
        run_bounded(
            command,
            "strata up",
            (out, log),
            self.limit,
            Duration::from_secs(20),
            Some(self.prefix),
        )?;
        let text = std::fs::read_to_string(&summary).unwrap_or_default();
        Ok(serde_json::from_str::<MissionSummary>(text.trim()).ok())
    }
}

/// Runs `command` (a `strata` subcommand: no chaos or systemd environment, stdin closed) with
/// its stdout and stderr into `files`, interrupted (SIGINT) past `limit` and killed `grace`
/// later; after a kill, what its processes left in shared memory under `prefix` is removed.
pub fn run_bounded(
    mut command: Command,
    what: &str,
    files: (std::fs::File, std::fs::File),
    limit: Duration,
    grace: Duration,
    prefix: Option<&str>,
) -> anyhow::Result<()> {
    let mut child = command
        .env_remove("NOTIFY_SOCKET")
        .env_remove(strata_runtime::fault::ENV_CHAOS)
        .stdin(Stdio::null())
        .stdout(files.0)
        .stderr(files.1)
        .spawn()
        .with_context(|| format!("cannot start {what}"))?;
    if wait_until(limit, || child.try_wait().ok().flatten()).is_none() {
        crate::child::signal_pid(child.id(), libc::SIGINT);
        if wait_until(grace, || child.try_wait().ok().flatten()).is_none() {
            let _ = child.kill();
            let _ = child.wait();
            // Its processes die with it (PR_SET_PDEATHSIG); what they left in shared memory
            // goes here.
            if let Some(iox) =
                prefix.and_then(|p| strata_runtime::iox::IoxConfig::for_prefix(p).ok())
            {
                crate::child::clean_up(&iox);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_files_become_absolute_and_absolute_ones_stay() {
        let mut doc: toml::Table = r#"
            [[process]]
            name = "sim"
            service = "sim"
            [process.config]
            world = "worlds/a.toml"
            seed = 3
            [[process]]
            name = "motion"
            service = "motion"
            config_file = "config/motion.toml"
            [[process]]
            name = "planner"
            service = "planner"
            [process.config]
            map = "/maps/b.yaml"
        "#
        .parse()
        .unwrap();
        absolute_paths(&mut doc, Path::new("/base"));
        let p = doc["process"].as_array().unwrap();
        assert_eq!(
            p[0]["config"]["world"].as_str(),
            Some("/base/worlds/a.toml")
        );
        assert_eq!(p[0]["config"]["seed"].as_integer(), Some(3));
        assert_eq!(
            p[1]["config_file"].as_str(),
            Some("/base/config/motion.toml")
        );
        assert_eq!(p[2]["config"]["map"].as_str(), Some("/maps/b.yaml"));
        assert_eq!(service_of(&p[1]), "motion");
    }
}
