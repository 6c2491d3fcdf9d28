//! `strata bench missions`: one manifest's mission over a seeded set of runs, counting what
//! passive safety promises never happens — a collision with the robot moving — beside success.
//! Each run is the whole deployment (`strata up`, the simulator's and the localizer's seeds set
//! to the run's), or with `--chaos` a `strata chaos` run of that seed on the manifest. A process
//! test asserts a single run; this is where the rate over many is measured.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context as _};
use serde::Serialize;
use strata_supervisor::record::{MissionSummary, Outcome};

use crate::mission_run::{self, Up};
use strata_runtime::temp::TempDir;

/// Options of `strata bench missions`.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// The deployment whose mission is run.
    #[arg(long, default_value = "deploy/car.toml")]
    pub manifest: PathBuf,
    /// Runs, on seeds `--seed`, `--seed + 1`, ...
    #[arg(long, default_value_t = 50)]
    pub runs: u64,
    /// The first run's seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Deployment seconds per wall second (default: the manifest's).
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Run each seed as `strata chaos <manifest> --seed <seed> --no-baseline`, with
    /// `--chaos-count` faults over `--chaos-laps` laps of the mission.
    #[arg(long)]
    pub chaos: bool,
    /// Faults per chaos run.
    #[arg(long, default_value_t = 10)]
    pub chaos_count: u32,
    /// Laps of the mission per chaos run.
    #[arg(long, default_value_t = 1)]
    pub chaos_laps: u32,
    /// Keep every run's manifest, summary or report, and log in this folder.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One seed's run.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// Its seed.
    pub seed: u64,
    /// Every goal succeeded with no collision with the robot moving (chaos: every invariant
    /// that no load excuses held).
    pub success: bool,
    /// Goals that succeeded, of `goals`.
    pub succeeded: usize,
    /// Goals of the mission (laps included); 0 when the run gave no summary.
    pub goals: usize,
    /// Why goals that did not succeed ended, one entry each (`no_result` for a run that gave
    /// no summary).
    pub reasons: Vec<String>,
    /// Collisions with the robot moving (faster than 0.05 m/s at contact).
    pub collisions_moving: u32,
    /// Walkers running into the standing robot.
    pub collisions_standing: u32,
    /// Closest approach between the footprint and a walker, metres.
    pub min_walker_clearance_m: Option<f64>,
    /// Invariants that failed (chaos), wall-clock ones apart in `late`.
    pub failed: Vec<String>,
    /// Wall-clock invariants that missed their bound (chaos): a figure of the machine's load.
    pub late: Vec<String>,
    /// The simulator's warnings of each contact (pose, speed, the obstacle's bearing and
    /// velocity), as logged.
    pub contacts: Vec<String>,
}

/// The whole set.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The manifest run.
    pub manifest: String,
    /// Plain runs or chaos runs.
    pub mode: &'static str,
    /// The time scale, if given.
    pub time_scale: Option<f64>,
    /// Runs.
    pub runs: usize,
    /// Runs that succeeded.
    pub succeeded: usize,
    /// Collisions with the robot moving, summed.
    pub collisions_moving: u32,
    /// Runs with at least one collision with the robot moving.
    pub runs_with_collisions_moving: usize,
    /// Walkers running into the standing robot, summed.
    pub collisions_standing: u32,
    /// The smallest walker clearance of any run, metres.
    pub min_walker_clearance_m: Option<f64>,
    /// Each run.
    pub each: Vec<RunReport>,
}

/// Runs `strata bench missions`.
pub fn run(options: &Options) -> anyhow::Result<()> {
    if options.runs == 0 || options.runs > 10_000 {
        bail!("--runs must be between 1 and 10000");
    }
    if let Some(s) = options.time_scale {
        if !(s.is_finite() && s > 0.0 && s <= 10.0) {
            bail!("--time-scale must be in (0, 10], got {s}");
        }
    }
    let base_text = std::fs::read_to_string(&options.manifest)
        .with_context(|| format!("cannot read {}", options.manifest.display()))?;
    // Checked once, as `strata up` would.
    let manifest = strata_runtime::Manifest::from_str(&options.manifest, &base_text)?;
    let time_scale = options.time_scale.unwrap_or(manifest.time_scale);
    let base_dir = mission_run::base_dir(&options.manifest)?;
    let temp;
    let dir = match &options.keep {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
            d.clone()
        }
        None => {
            temp = TempDir::new("missions")?;
            temp.path().to_path_buf()
        }
    };
    let bar = crate::progress::bar(
        options.runs,
        "missions {pos}/{len} [{bar:30}] {msg}",
        options.json,
    );
    let mut each = Vec::new();
    for seed in options.seed..options.seed.saturating_add(options.runs) {
        let report = if options.chaos {
            chaos_run(options, seed, &dir)?
        } else {
            let prefix = prefix(seed);
            let text = derived(&base_text, &base_dir, seed, &prefix, time_scale)?;
            let tag = seed.to_string();
            let path = mission_run::write_manifest(&dir, &tag, &text)?;
            let up = Up {
                manifest: &path,
                prefix: &prefix,
                dir: &dir,
                tag: &tag,
                limit: Duration::from_secs_f64(900.0 / time_scale + 30.0),
                plot: options.keep.is_some(),
            };
            let summary = up.run()?;
            report_of(seed, summary.as_ref(), &contacts(&up.log()))
        };
        bar.set_message(format!(
            "seed {seed}: {}{}",
            if report.success { "ok" } else { "FAILED" },
            if report.collisions_moving > 0 {
                " COLLISION"
            } else {
                ""
            }
        ));
        bar.inc(1);
        each.push(report);
    }
    bar.finish_and_clear();
    let report = totals(options, time_scale, each);
    if options.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// A prefix of the run's own (at most 24 characters), so that a deployment still shutting
/// down cannot talk to the next.
fn prefix(seed: u64) -> String {
    format!("smis{}_{}_", std::process::id() % 100_000, seed % 100_000)
}

/// The base manifest with the run's prefix and time scale, the simulator's and the localizer's
/// seed set to `seed`, and its files absolute (it is written elsewhere).
fn derived(
    base: &str,
    base_dir: &Path,
    seed: u64,
    prefix: &str,
    time_scale: f64,
) -> anyhow::Result<String> {
    let mut doc: toml::Table = base.parse().context("base manifest")?;
    mission_run::set_deployment(&mut doc, prefix, time_scale)?;
    mission_run::absolute_paths(&mut doc, base_dir);
    let processes = doc
        .get_mut("process")
        .and_then(toml::Value::as_array_mut)
        .context("the manifest has no [[process]]")?;
    for p in processes.iter_mut() {
        if matches!(mission_run::service_of(p), "sim" | "localization") {
            if let Some(config) = p.get_mut("config").and_then(toml::Value::as_table_mut) {
                config.insert("seed".into(), (seed as i64).into());
            }
        }
    }
    Ok(toml::to_string(&doc)?)
}

/// One seed as `strata chaos`, judged from its JSON report.
fn chaos_run(options: &Options, seed: u64, dir: &Path) -> anyhow::Result<RunReport> {
    let out_path = dir.join(format!("chaos-{seed}.json"));
    let log_path = dir.join(format!("chaos-{seed}.log"));
    let logs = dir.join(format!("logs-{seed}"));
    let out = std::fs::File::create(&out_path)
        .with_context(|| format!("cannot write {}", out_path.display()))?;
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("cannot write {}", log_path.display()))?;
    let mut command = Command::new(std::env::current_exe()?);
    command
        .arg("chaos")
        .arg(&options.manifest)
        .args(["--seed", &seed.to_string()])
        .args(["--count", &options.chaos_count.to_string()])
        .args(["--laps", &options.chaos_laps.to_string()])
        .args(["--no-baseline", "--json"])
        .arg("--keep-logs")
        .arg(&logs);
    if let Some(s) = options.time_scale {
        command.args(["--time-scale", &s.to_string()]);
    }
    // chaos bounds its own run (--timeout-s, 1800 s by default); this guards against a hang.
    mission_run::run_bounded(
        command,
        "strata chaos",
        (out, log),
        Duration::from_secs(1900),
        Duration::from_secs(30),
        None,
    )?;
    let text = std::fs::read_to_string(&out_path).unwrap_or_default();
    let report: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_default();
    let mut contacts_seen = Vec::new();
    if let Ok(entries) = std::fs::read_dir(&logs) {
        let mut logs: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "log"))
            .collect();
        logs.sort();
        for log in logs {
            contacts_seen.extend(contacts(&log));
        }
    }
    if options.keep.is_none() {
        let _ = std::fs::remove_dir_all(&logs);
    }
    Ok(chaos_report_of(seed, &report, contacts_seen))
}

/// A chaos run's report: its collisions and the invariants that failed.
fn chaos_report_of(seed: u64, report: &serde_json::Value, contacts: Vec<String>) -> RunReport {
    let invariants = report["invariants"].as_array().cloned().unwrap_or_default();
    let name = |i: &serde_json::Value| {
        format!(
            "{}: {} (bound {})",
            i["name"].as_str().unwrap_or("?"),
            i["measured"].as_str().unwrap_or("?"),
            i["bound"].as_str().unwrap_or("?")
        )
    };
    let failing = |wall: bool| -> Vec<String> {
        invariants
            .iter()
            .filter(|i| i["holds"] != true && (i["wall_clock"] == true) == wall)
            .map(name)
            .collect()
    };
    let mut failed = failing(false);
    if report.is_null() {
        failed.push("no_result: strata chaos gave no report".into());
    }
    let count = |k: &str| report[k].as_u64().unwrap_or(0) as u32;
    let aborted = report["goals_aborted"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    RunReport {
        seed,
        success: failed.is_empty(),
        succeeded: count("goals_succeeded") as usize,
        goals: count("goals_expected") as usize,
        reasons: aborted
            .iter()
            .map(|g| g[1].as_str().unwrap_or("?").to_string())
            .collect(),
        collisions_moving: count("collisions_moving"),
        collisions_standing: count("collisions_stopped"),
        min_walker_clearance_m: None,
        failed,
        late: failing(true),
        contacts,
    }
}

/// A plain run's report from its summary.
fn report_of(seed: u64, summary: Option<&MissionSummary>, contacts: &[String]) -> RunReport {
    let goals = summary.map_or(&[][..], |s| &s.goals[..]);
    let succeeded = goals
        .iter()
        .filter(|g| g.outcome == Outcome::Succeeded)
        .count();
    let collisions_moving = summary.map_or(0, |s| s.collisions);
    let mut reasons: Vec<String> = goals
        .iter()
        .filter(|g| g.outcome != Outcome::Succeeded)
        .map(|g| g.reason.name().to_string())
        .collect();
    if summary.is_none() {
        reasons.push("no_result".into());
    }
    RunReport {
        seed,
        success: summary.is_some_and(MissionSummary::success) && collisions_moving == 0,
        succeeded,
        goals: goals.len(),
        reasons,
        collisions_moving,
        collisions_standing: summary.map_or(0, |s| s.collisions_while_stopped),
        min_walker_clearance_m: summary.and_then(|s| s.min_walker_clearance_m),
        failed: Vec::new(),
        late: Vec::new(),
        contacts: contacts.to_vec(),
    }
}

/// The simulator's `collision` warnings in a log.
fn contacts(log: &Path) -> Vec<String> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains("collision") && l.contains("robot_moving"))
        .map(str::to_string)
        .collect()
}

fn totals(options: &Options, time_scale: f64, each: Vec<RunReport>) -> Report {
    let clearance = each
        .iter()
        .filter_map(|r| r.min_walker_clearance_m)
        .min_by(f64::total_cmp);
    Report {
        manifest: options.manifest.display().to_string(),
        mode: if options.chaos { "chaos" } else { "up" },
        time_scale: Some(time_scale),
        runs: each.len(),
        succeeded: each.iter().filter(|r| r.success).count(),
        collisions_moving: each.iter().map(|r| r.collisions_moving).sum(),
        runs_with_collisions_moving: each.iter().filter(|r| r.collisions_moving > 0).count(),
        collisions_standing: each.iter().map(|r| r.collisions_standing).sum(),
        min_walker_clearance_m: clearance,
        each,
    }
}

fn print_report(r: &Report) {
    println!(
        "{:>6} {:<7} {:>7} {:>5} {:>5} {:>9}  reasons / failed",
        "seed", "result", "goals", "hitM", "hitS", "clear_m"
    );
    for e in &r.each {
        let mut why: Vec<&str> = e.reasons.iter().map(String::as_str).collect();
        why.extend(e.failed.iter().map(String::as_str));
        println!(
            "{:>6} {:<7} {:>3}/{:<3} {:>5} {:>5} {:>9}  {}",
            e.seed,
            if e.success { "ok" } else { "FAILED" },
            e.succeeded,
            e.goals,
            e.collisions_moving,
            e.collisions_standing,
            e.min_walker_clearance_m
                .map_or("-".into(), |c| format!("{c:.3}")),
            why.join("; ")
        );
        for c in &e.contacts {
            println!("         contact: {c}");
        }
    }
    println!(
        "{} ({}, time scale {}): {} of {} runs succeeded; collisions with the robot moving: {} in {} runs; walkers into the standing robot: {}; closest walker {}",
        r.manifest,
        r.mode,
        r.time_scale.map_or("-".into(), |s| s.to_string()),
        r.succeeded,
        r.runs,
        r.collisions_moving,
        r.runs_with_collisions_moving,
        r.collisions_standing,
        r.min_walker_clearance_m
            .map_or("-".into(), |c| format!("{c:.3} m"))
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_gets_its_seed_prefix_and_absolute_files() {
        let base = r#"
            [deployment]
            name = "t"
            iceoryx2_prefix = "t_"
            state_dir = "/var/lib/t"
            [[process]]
            name = "sim"
            service = "sim"
            [process.config]
            world = "worlds/w.toml"
            seed = 11
            [[process]]
            name = "executive"
            service = "executive"
            [process.config]
            goals = []
        "#;
        let text = derived(base, Path::new("/d"), 7, "p7_", 2.0).unwrap();
        let doc: toml::Table = text.parse().unwrap();
        assert_eq!(doc["deployment"]["iceoryx2_prefix"].as_str(), Some("p7_"));
        assert_eq!(doc["deployment"]["time_scale"].as_float(), Some(2.0));
        assert!(doc["deployment"].get("state_dir").is_none());
        let sim = &doc["process"][0]["config"];
        assert_eq!(sim["seed"].as_integer(), Some(7));
        assert_eq!(sim["world"].as_str(), Some("/d/worlds/w.toml"));
        assert!(doc["process"][1]["config"].get("seed").is_none());
    }

    #[test]
    fn a_chaos_report_counts_its_goals_collisions_and_failed_invariants() {
        let report = serde_json::json!({
            "collisions_moving": 1,
            "collisions_stopped": 2,
            "goals_expected": 2,
            "goals_succeeded": 1,
            "goals_aborted": [[2, "no_progress"]],
            "invariants": [
                {"name": "collisions_moving", "holds": false, "measured": "1", "bound": "0", "wall_clock": false},
                {"name": "restart_to_publishing", "holds": false, "measured": "466 ms", "bound": "200 ms", "wall_clock": true},
                {"name": "goals", "holds": true, "measured": "", "bound": "", "wall_clock": false}
            ]
        });
        let r = chaos_report_of(4, &report, vec![]);
        assert!(!r.success);
        assert_eq!((r.succeeded, r.goals), (1, 2));
        assert_eq!(r.reasons, vec!["no_progress".to_string()]);
        assert_eq!((r.collisions_moving, r.collisions_standing), (1, 2));
        assert_eq!(r.failed.len(), 1, "{:?}", r.failed);
        assert_eq!(r.late.len(), 1);
        let none = chaos_report_of(5, &serde_json::Value::Null, vec![]);
        assert!(!none.success && none.failed[0].starts_with("no_result"));
    }
}
