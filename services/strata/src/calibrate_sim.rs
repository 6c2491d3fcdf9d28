//! `strata calibrate umbmark --sim <manifest>`: UMBmark on the simulated robot, through the real
//! sim and motion processes.
//!
//! The manifest's sim and motion processes are started (in open space, under a fresh prefix);
//! this command drives the bidirectional square on odometry as the robot's own controller would,
//! measures each run's end error against ground truth (the motion-capture cameras of a real UMBmark test), computes the
//! corrections, writes them to a calibration file that motion control loads, runs the test again,
//! and iterates once more if the first pass is not enough.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use indicatif::ProgressBar;
use strata_interfaces::catalogue::{CMD_VEL, GROUND_TRUTH, HEALTH, ODOM};
use strata_interfaces::fields::IntEnum as _;
use strata_interfaces::msg::{
    DeploymentHealth, GroundTruth, Odometry, Pose2D, Twist2D, VelocityCommand,
};
use strata_motion::service::CalibrationFile;
use strata_motion::square::{end_error, Direction, SquareDriver, SquareParams};
use strata_motion::umbmark::{self, Calibration, EdWheelbase, Nominal, Runs};
use strata_runtime::clock::Stopwatch;

use crate::child::{load_with_motion, start};
use strata_runtime::{signals, Clock, Node};

/// Options of `strata calibrate umbmark --sim`.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The manifest with the sim and motion processes.
    pub manifest: PathBuf,
    /// Square side, metres.
    pub side_m: f64,
    /// Runs per direction.
    pub runs: usize,
    /// Calibration passes (1 or 2; a second pass runs only when the first misses the target).
    pub passes: usize,
    /// Improvement that makes a second pass unnecessary, percent.
    pub target_pct: f64,
    /// Time scale for the runs.
    pub time_scale: f64,
    /// Where to write the calibration file.
    pub output: PathBuf,
    /// Where to write the plot.
    pub plot: PathBuf,
    /// Print one JSON object.
    pub json: bool,
}

/// The end errors of one set of runs and the parameters they were driven with.
#[derive(Debug, Clone)]
struct Trial {
    params: CalibrationFile,
    runs: Runs,
    /// Runs thrown away and driven again, because the deployment restarted sim or motion
    /// while they ran.
    discarded: Vec<Discarded>,
}

/// A run that measured nothing: a restarted motion counts its odometry from zero again and a
/// restarted sim puts the robot back at the origin, so the end error compares two robots.
#[derive(Debug, Clone, serde::Serialize)]
struct Discarded {
    /// The calibration pass (0: before calibration).
    pass: usize,
    direction: &'static str,
    /// What restarted, and how the process had ended (`hung`: it missed its heartbeat).
    reason: String,
}

/// Runs of one trial that may be discarded before the calibration gives up: a deployment that
/// keeps restarting its base is not one to calibrate.
const MAX_DISCARDED: usize = 3;

fn nominal(params: &CalibrationFile, side_m: f64) -> Nominal {
    Nominal {
        side_m,
        wheelbase_m: params.wheelbase_m,
        left_diameter_m: params.left_diameter_m,
        right_diameter_m: params.right_diameter_m,
    }
}

fn pct(before: f64, after: f64) -> f64 {
    if before > 0.0 {
        100.0 * (before - after) / before
    } else {
        0.0
    }
}

/// Writes a manifest holding only the sim (in open space, at the origin) and motion processes
/// of `manifest`, with motion loading `calibration`.
fn trial_manifest(
    manifest: &Path,
    dir: &Path,
    prefix: &str,
    time_scale: f64,
    calibration: &Path,
) -> anyhow::Result<PathBuf> {
    let text = std::fs::read_to_string(manifest)?;
    let mut doc: toml::Table = toml::from_str(&text)?;
    let deployment = doc
        .get_mut("deployment")
        .and_then(|d| d.as_table_mut())
        .context("manifest has no [deployment]")?;
    deployment.insert("iceoryx2_prefix".into(), prefix.into());
    deployment.insert("time_scale".into(), time_scale.into());
    let processes = doc
        .get_mut("process")
        .and_then(|p| p.as_array_mut())
        .context("manifest has no [[process]]")?;
    processes.retain(|p| {
        matches!(
            p.get("service").and_then(|s| s.as_str()),
            Some("sim") | Some("motion")
        )
    });
    let mut found = (false, false);
    for p in processes.iter_mut() {
        let table = p.as_table_mut().context("process entry is not a table")?;
        let service = table
            .get("service")
            .and_then(|s| s.as_str())
            .unwrap_or_default()
            .to_string();
        if table.contains_key("config_file") {
            bail!(
                "calibration needs inline `config` tables for sim and motion (found config_file)"
            );
        }
        let config = table
            .entry("config")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .context("config is not a table")?;
        match service.as_str() {
            "sim" => {
                found.0 = true;
                config.remove("world");
                for key in ["start_x_m", "start_y_m", "start_theta_rad"] {
                    config.insert(key.into(), 0.0.into());
                }
            }
            _ => {
                found.1 = true;
                config.insert(
                    "calibration_file".into(),
                    calibration.display().to_string().into(),
                );
                // UMBmark drives on odometry in open space; the laser has nothing to see.
                let mut stop = toml::Table::new();
                stop.insert("enabled".into(), false.into());
                config.insert("protective_stop".into(), stop.into());
            }
        }
        table.remove("depends_on");
    }
    if found != (true, true) {
        bail!("the manifest needs a `sim` and a `motion` process");
    }
    let out = dir.join("umbmark-manifest.toml");
    std::fs::write(&out, toml::to_string(&doc)?)?;
    Ok(out)
}

fn write_calibration(path: &Path, c: &CalibrationFile) -> anyhow::Result<()> {
    let text = format!(
        "# Odometry calibration written by `strata calibrate umbmark` (UMBmark, Borenstein & Feng).\n{}",
        toml::to_string(c)?
    );
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Newest odometry and ground truth.
struct Feeds<'a> {
    odom: strata_runtime::Subscriber<Odometry>,
    truth: strata_runtime::Subscriber<GroundTruth>,
    cmd: strata_runtime::Publisher<VelocityCommand>,
    health: strata_runtime::Subscriber<DeploymentHealth>,
    last_odom: Option<Odometry>,
    last_truth: Option<GroundTruth>,
    /// Restarts seen so far: per process, its restart count and how it last ended.
    restarts: Vec<(String, u32, String)>,
    /// A feed counted from zero again (a sequence number or odometry's distance went back).
    reset: bool,
    _node: &'a Node,
}

impl Feeds<'_> {
    fn poll(&mut self) -> anyhow::Result<bool> {
        let mut fresh = false;
        if let Some(o) = self.odom.take_latest()? {
            if let Some(last) = self.last_odom {
                self.reset |= o.header.seq < last.header.seq || o.distance_m < last.distance_m;
            }
            self.last_odom = Some(o);
            fresh = true;
        }
        if let Some(t) = self.truth.take_latest()? {
            if let Some(last) = self.last_truth {
                self.reset |= t.header.seq < last.header.seq;
            }
            self.last_truth = Some(t);
        }
        if let Some(h) = self.health.take_latest()? {
            for p in h.processes.as_slice().unwrap_or_default() {
                let name = p.process.as_str().unwrap_or("?");
                let exit = || {
                    p.last_exit
                        .get()
                        .map(|e| e.name())
                        .unwrap_or("?")
                        .to_string()
                };
                // Strings only for a process not seen yet or one that restarted since.
                match self.restarts.iter_mut().find(|(n, _, _)| n == name) {
                    Some(entry) if entry.1 != p.n_restarts => {
                        *entry = (name.to_string(), p.n_restarts, exit());
                    }
                    Some(_) => {}
                    None => self.restarts.push((name.to_string(), p.n_restarts, exit())),
                }
            }
        }
        Ok(fresh)
    }

    /// Why a run is discarded: the processes that restarted during it, or a feed that
    /// counted from zero again.
    fn why_discarded(&self) -> String {
        let restarted: Vec<String> = self
            .restarts
            .iter()
            .filter(|(_, n, _)| *n > 0)
            .map(|(name, n, exit)| format!("{name} (restarts {n}, last ended {exit})"))
            .collect();
        if restarted.is_empty() {
            "odometry or ground truth counted from zero again".to_string()
        } else {
            format!("restarted: {}", restarted.join(", "))
        }
    }

    /// Total restarts seen so far.
    fn n_restarts(&self) -> u32 {
        self.restarts.iter().map(|(_, n, _)| n).sum()
    }

    fn send(&self, twist: Twist2D) {
        let _ = self.cmd.publish(VelocityCommand {
            twist,
            ..Default::default()
        });
    }

    /// Waits up to `limit` for the first odometry and ground truth; whether both came.
    fn first_samples(&mut self, limit: Duration) -> anyhow::Result<bool> {
        let up = Stopwatch::start();
        while self.last_odom.is_none() || self.last_truth.is_none() {
            if up.elapsed() > limit {
                return Ok(false);
            }
            self.poll()?;
            strata_runtime::clock::pause(Duration::from_millis(5));
        }
        Ok(true)
    }

    /// Commands `driver`'s square on each fresh odometry sample until it is done; false when
    /// `watch` passed `limit` first (or termination was asked for).
    fn drive(
        &mut self,
        driver: &mut SquareDriver,
        watch: &Stopwatch,
        limit: Duration,
    ) -> anyhow::Result<bool> {
        while !driver.done() {
            if watch.elapsed() > limit || signals::termination_requested() {
                return Ok(false);
            }
            if self.poll()? {
                let odom = self.last_odom.map(|o| o.pose).unwrap_or_default();
                self.send(driver.command(odom));
            } else {
                strata_runtime::clock::pause(Duration::from_micros(500));
            }
        }
        Ok(true)
    }

    /// Commands zero until the robot has stood still for `settle_ns` of deployment time; returns
    /// (ground truth, odometry) poses then.
    fn settle(
        &mut self,
        settle_ns: u64,
        watch: &Stopwatch,
        limit: Duration,
    ) -> anyhow::Result<(Pose2D, Pose2D)> {
        let mut still_since: Option<u64> = None;
        loop {
            if watch.elapsed() > limit || signals::termination_requested() {
                bail!("the robot did not settle in time");
            }
            self.send(Twist2D::default());
            if self.poll()? {
                let (Some(o), Some(t)) = (self.last_odom, self.last_truth) else {
                    continue;
                };
                let still = o.twist.v_mps.abs() < 1e-3 && o.twist.omega_radps.abs() < 1e-3;
                match (still, still_since) {
                    (true, None) => still_since = Some(o.header.stamp_ns),
                    (true, Some(since)) if o.header.stamp_ns - since >= settle_ns => {
                        return Ok((t.pose, o.pose));
                    }
                    (false, _) => still_since = None,
                    _ => {}
                }
            } else {
                strata_runtime::clock::pause(Duration::from_millis(1));
            }
        }
    }
}

fn run_trial(
    options: &SimOptions,
    dir: &Path,
    params: CalibrationFile,
    trial_index: usize,
    bar: &ProgressBar,
) -> anyhow::Result<Trial> {
    let prefix = format!("umb{}_{trial_index}_", std::process::id());
    let calibration = dir.join(format!("calibration-{trial_index}.toml"));
    write_calibration(&calibration, &params)?;
    let manifest = trial_manifest(
        &options.manifest,
        dir,
        &prefix,
        options.time_scale,
        &calibration,
    )?;
    let running = start(&manifest, dir, &prefix)?;
    let result = (|| -> anyhow::Result<Trial> {
        let node = Node::create(
            &format!("umbmark-{}", std::process::id()),
            &running.iox,
            Clock::start(1.0)?,
        )?;
        let mut feeds = Feeds {
            odom: node.subscriber(ODOM)?,
            truth: node.subscriber(GROUND_TRUTH)?,
            cmd: node.publisher(CMD_VEL)?,
            health: node.subscriber(HEALTH)?,
            last_odom: None,
            last_truth: None,
            restarts: Vec::new(),
            reset: false,
            _node: &node,
        };
        if !feeds.first_samples(Duration::from_secs(60))? {
            bail!(
                "no odometry or ground truth from the deployment; its log:\n{}",
                running.log_text()
            );
        }
        let square = SquareParams {
            side_m: options.side_m,
            ..Default::default()
        };
        // A generous wall-clock limit per run: 20 times the nominal run time.
        let run_s = (4.0 * options.side_m / square.speed_mps
            + 4.0 * std::f64::consts::FRAC_PI_2 / square.yaw_rate_radps
            + 10.0)
            / options.time_scale;
        let limit = Duration::from_secs_f64((run_s * 20.0).max(60.0));
        let settle_ns = 300_000_000;
        let mut runs = Runs::default();
        let mut discarded = Vec::new();
        for (direction, n) in [
            (Direction::Cw, options.runs),
            (Direction::Ccw, options.runs),
        ] {
            let mut done = 0;
            while done < n {
                let watch = Stopwatch::start();
                let (gt0, odo0) = feeds.settle(settle_ns, &watch, limit)?;
                let restarts_before = feeds.n_restarts();
                feeds.reset = false;
                let mut driver = SquareDriver::new(square, direction, odo0);
                if !feeds.drive(&mut driver, &watch, limit)? {
                    bail!(
                        "a UMBmark run did not finish in time; deployment log:\n{}",
                        running.log_text()
                    );
                }
                let (gt1, odo1) = feeds.settle(settle_ns, &watch, limit)?;
                if feeds.reset || feeds.n_restarts() != restarts_before {
                    let reason = feeds.why_discarded();
                    tracing::warn!(trial_index, ?direction, %reason, "UMBmark run discarded");
                    discarded.push(Discarded {
                        pass: trial_index,
                        direction: match direction {
                            Direction::Cw => "cw",
                            Direction::Ccw => "ccw",
                        },
                        reason,
                    });
                    if discarded.len() > MAX_DISCARDED {
                        bail!(
                            "the deployment restarted sim or motion during {} runs of pass {trial_index}; \
                             no calibration from that (last: {}); deployment log:\n{}",
                            discarded.len(),
                            discarded.last().map(|d| d.reason.as_str()).unwrap_or_default(),
                            running.log_text()
                        );
                    }
                    continue;
                }
                let error = end_error(gt0, gt1, odo0, odo1);
                match direction {
                    Direction::Cw => runs.cw.push(error),
                    Direction::Ccw => runs.ccw.push(error),
                }
                done += 1;
                bar.inc(1);
            }
        }
        Ok(Trial {
            params,
            runs,
            discarded,
        })
    })();
    running.stop()?;
    result
}

/// Draws the end points before and after calibration, for CW and CCW, with their centroids.
fn plot(path: &Path, before: &Runs, after: &Runs) -> anyhow::Result<()> {
    crate::plot::umbmark(path, (&before.cw, &before.ccw), (&after.cw, &after.ccw))
}

/// Runs `strata calibrate umbmark --sim`.
pub fn umbmark_sim(options: &SimOptions) -> anyhow::Result<()> {
    if !(options.side_m.is_finite() && options.side_m > 0.0) || options.runs == 0 {
        bail!("--side-m must be positive and --runs at least 1");
    }
    if !(1..=3).contains(&options.passes) {
        bail!("--passes must be 1, 2 or 3");
    }
    signals::install()?;
    let (_, _, _, start_params) = load_with_motion(&options.manifest)?;
    let manifest_path = std::fs::canonicalize(&options.manifest)?;
    let options = SimOptions {
        manifest: manifest_path,
        ..options.clone()
    };
    // The runs' own folder, removed however the calibration ends.
    let temp = strata_runtime::temp::TempDir::new("umbmark")?;
    let dir = temp.path();
    let total_runs = (2 * options.runs * (options.passes + 1)) as u64;
    let bar = crate::progress::bar(
        total_runs,
        "{msg:>18} [{bar:40}] {pos}/{len} runs ({elapsed})",
        options.json,
    );
    bar.set_message("before calibration");
    let before = run_trial(&options, dir, start_params, 0, &bar)?;
    let mut trials = vec![before.clone()];
    let mut calibrations: Vec<Calibration> = Vec::new();
    for pass in 1..=options.passes {
        let last = trials.last().expect("at least one trial");
        let c = umbmark::calibrate(
            &nominal(&last.params, options.side_m),
            &last.runs,
            EdWheelbase::Nominal,
        )?;
        calibrations.push(c);
        let params = CalibrationFile {
            wheelbase_m: c.b_m,
            left_diameter_m: c.d_left_m,
            right_diameter_m: c.d_right_m,
        };
        bar.set_message(format!("after pass {pass}"));
        let after = run_trial(&options, dir, params, pass, &bar)?;
        let improved = (
            pct(umbmark_mean(&before.runs.cw), umbmark_mean(&after.runs.cw)),
            pct(
                umbmark_mean(&before.runs.ccw),
                umbmark_mean(&after.runs.ccw),
            ),
        );
        trials.push(after);
        if improved.0 >= options.target_pct && improved.1 >= options.target_pct {
            break;
        }
    }
    bar.finish_and_clear();
    let after = trials.last().expect("trials");
    write_calibration(&options.output, &after.params)?;
    plot(&options.plot, &before.runs, &after.runs)?;
    let b = umbmark::calibrate(
        &nominal(&before.params, options.side_m),
        &before.runs,
        EdWheelbase::Nominal,
    )?;
    let a = umbmark::calibrate(
        &nominal(&after.params, options.side_m),
        &after.runs,
        EdWheelbase::Nominal,
    )?;
    print_result(&options, &trials, &calibrations, &b, &a);
    Ok(())
}

/// What `calibrate umbmark --sim` found, as JSON or a table: before (`b`) and after (`a`) the
/// last pass, every pass's calibration, and the runs discarded and driven again.
fn print_result(
    options: &SimOptions,
    trials: &[Trial],
    calibrations: &[Calibration],
    b: &Calibration,
    a: &Calibration,
) {
    let after = trials.last().expect("trials");
    let improvement_cw = pct(b.mean_radial_cw_m, a.mean_radial_cw_m);
    let improvement_ccw = pct(b.mean_radial_ccw_m, a.mean_radial_ccw_m);
    if options.json {
        println!(
            "{}",
            serde_json::json!({
                "side_m": options.side_m,
                "runs_per_direction": options.runs,
                "passes": trials.len() - 1,
                "mean_radial_before_cw_m": b.mean_radial_cw_m,
                "mean_radial_before_ccw_m": b.mean_radial_ccw_m,
                "mean_radial_after_cw_m": a.mean_radial_cw_m,
                "mean_radial_after_ccw_m": a.mean_radial_ccw_m,
                "improvement_cw_pct": improvement_cw,
                "improvement_ccw_pct": improvement_ccw,
                "e_max_syst_before_m": b.e_max_syst_m,
                "e_max_syst_after_m": a.e_max_syst_m,
                "calibration": {
                    "b_m": after.params.wheelbase_m,
                    "d_left_m": after.params.left_diameter_m,
                    "d_right_m": after.params.right_diameter_m,
                },
                "passes_detail": calibrations,
                "discarded_runs": trials.iter().flat_map(|t| t.discarded.iter()).collect::<Vec<_>>(),
                "convention": {"integration": "exact_arc", "ed_wheelbase": "nominal"},
                "calibration_file": options.output,
                "plot": options.plot,
            })
        );
    } else {
        println!(
            "UMBmark in simulation: {} m square, {} runs each way, {} calibration pass(es)",
            options.side_m,
            options.runs,
            trials.len() - 1
        );
        println!("convention: exact-arc odometry, E_d with the nominal wheelbase");
        for d in trials.iter().flat_map(|t| t.discarded.iter()) {
            println!(
                "discarded and driven again: a {} run of pass {} ({})",
                d.direction, d.pass, d.reason
            );
        }
        println!(
            "{:<10} {:>14} {:>14} {:>12}",
            "", "before (mm)", "after (mm)", "improvement"
        );
        println!(
            "{:<10} {:>14.1} {:>14.1} {:>11.1}%",
            "CW mean",
            b.mean_radial_cw_m * 1e3,
            a.mean_radial_cw_m * 1e3,
            improvement_cw
        );
        println!(
            "{:<10} {:>14.1} {:>14.1} {:>11.1}%",
            "CCW mean",
            b.mean_radial_ccw_m * 1e3,
            a.mean_radial_ccw_m * 1e3,
            improvement_ccw
        );
        println!(
            "{:<10} {:>14.1} {:>14.1} {:>11.1}%",
            "E_max,syst",
            b.e_max_syst_m * 1e3,
            a.e_max_syst_m * 1e3,
            pct(b.e_max_syst_m, a.e_max_syst_m)
        );
        println!(
            "calibrated: b = {:.6} m, D_L = {:.6} m, D_R = {:.6} m -> {}",
            after.params.wheelbase_m,
            after.params.left_diameter_m,
            after.params.right_diameter_m,
            options.output.display()
        );
        println!(
            "plot: {} (CW before red, CCW before blue, CW after orange, CCW after cyan; grid 5 cm)",
            options.plot.display()
        );
    }
}

fn umbmark_mean(errors: &[(f64, f64)]) -> f64 {
    errors.iter().map(|(x, y)| x.hypot(*y)).sum::<f64>() / errors.len().max(1) as f64
}
