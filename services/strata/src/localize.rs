//! Localization and mapping on recorded logs: `strata localize run`, `strata map from-log`,
//! and the Carmen export of recordings (`strata record export --carmen`).
//!
//! A log is a Carmen log (`.log`, `.clf`, plain or gzip'd) or a Strata MCAP recording; both
//! become the localizer's [`Log`] (odometry and scans in stamp order, the truth when known).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use strata_interfaces::msg::{GroundTruth, LaserScan, Odometry, Pose2D};
use strata_localization::carmen::{self, FlaserSpacing, ReadOptions};
use strata_localization::mapping::{self, MapperConfig};
use strata_localization::offline::{self, Log, Perturbation, Scan};
use strata_localization::service::{self, InitialPose, Method};

use strata_recorder::file;

/// FLASER's beam spacing, as a flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum Spacing {
    /// By the beam count: odd counts −90° to +90° inclusive, even ones from −90° at 180°/n
    /// (what Örebro's 181 beams and Freiburg 101's 360 show).
    #[default]
    Auto,
    /// −90° to +90°, both included: 180°/(n − 1).
    Inclusive,
    /// From −90°, 180°/n apart.
    FromStart,
}

impl From<Spacing> for FlaserSpacing {
    fn from(s: Spacing) -> Self {
        match s {
            Spacing::Auto => FlaserSpacing::Auto,
            Spacing::Inclusive => FlaserSpacing::Inclusive,
            Spacing::FromStart => FlaserSpacing::FromStart,
        }
    }
}

/// Where a log comes from and how to read it.
#[derive(Debug, Args)]
pub struct LogArgs {
    /// The log: a Carmen log (`.log`, `.clf`, plain or `.gz`) or a Strata MCAP recording.
    #[arg(long)]
    pub log: PathBuf,
    /// How a FLASER line's beams spread over its 180°.
    #[arg(long, value_enum, default_value_t)]
    pub flaser_spacing: Spacing,
}

/// `strata localize run`.
#[derive(Debug, Args)]
pub struct RunOptions {
    /// The static map: a map_server `.yaml` or a world `.toml`.
    #[arg(long)]
    pub map: PathBuf,
    #[command(flatten)]
    pub log: LogArgs,
    /// Where the robot starts, `x y θ` (none: global localization over the map's free space).
    #[arg(long, num_args = 3, value_names = ["X", "Y", "THETA"], allow_hyphen_values = true)]
    pub initial_pose: Option<Vec<f64>>,
    /// Start at the log's first true pose (needs `--truth-from-log`).
    #[arg(long, requires = "truth_from_log", conflicts_with = "initial_pose")]
    pub initial_pose_from_log: bool,
    /// The initial pose's position standard deviation, metres.
    #[arg(long, default_value_t = 0.1)]
    pub sigma_xy: f64,
    /// The initial pose's heading standard deviation, radians.
    #[arg(long, default_value_t = 0.1)]
    pub sigma_theta: f64,
    /// The method.
    #[arg(long, value_enum, default_value_t)]
    pub method: MethodArg,
    /// A rasterised world's cell size, metres.
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// The filter's seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Monte Carlo localization's settings, as a manifest's `mcl` table holds them
    /// (`--mcl 'alpha1 = 0.05, sigma_hit = 0.05'`); unnamed keys keep their defaults.
    #[arg(long, value_name = "KEYS")]
    pub mcl: Option<String>,
    /// The line-based EKF's settings, as a manifest's `ekf_lines` table holds them
    /// (`--ekf-lines 'map_sigma_m = 0.03'`).
    #[arg(long, value_name = "KEYS")]
    pub ekf_lines: Option<String>,
    /// The log's poses are right (a corrected Carmen log; a recording's ground truth): each
    /// line carries the error against them, and the odometry alone's.
    #[arg(long)]
    pub truth_from_log: bool,
    /// Replace the odometry by the true poses corrupted with a seeded systematic scale error
    /// of 1–3 % in translation and in rotation plus noise (needs `--truth-from-log`).
    #[arg(long, value_name = "SEED", requires = "truth_from_log")]
    pub perturb_odometry: Option<u64>,
    /// Print one JSON object per scan (`stamp_s`, `x_m`, `y_m`, `theta_rad`, `state`, with the
    /// truth also `error_m`, `heading_error_rad`, `odom_error_m`); the summary goes to stderr.
    #[arg(long)]
    pub json: bool,
}

/// The localization method, as a flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum MethodArg {
    /// Monte Carlo localization.
    #[default]
    Mcl,
    /// RoboX's line-feature EKF.
    #[value(name = "ekf_lines")]
    EkfLines,
}

impl MethodArg {
    /// The method's name, as manifests spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mcl => "mcl",
            Self::EkfLines => "ekf_lines",
        }
    }
}

/// `strata map from-log`.
#[derive(Debug, Args)]
pub struct FromLogOptions {
    #[command(flatten)]
    pub log: LogArgs,
    /// Cell size, metres.
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// Beams longer than this clear cells up to it and mark nothing, metres.
    #[arg(long, default_value_t = 30.0)]
    pub max_range: f64,
    /// The map_server description to write; its PGM goes beside it.
    #[arg(long)]
    pub out: PathBuf,
    /// Print what was built as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Reads a log, Carmen or MCAP, with the truth when `with_truth`.
pub fn read_log(args: &LogArgs, with_truth: bool) -> anyhow::Result<Log> {
    let path = &args.log;
    let head = std::fs::read(path)
        .with_context(|| format!("cannot read {}", path.display()))
        .map(|b| b.starts_with(mcap::MAGIC))?;
    let log = if head {
        mcap_log(path, with_truth)?
    } else {
        let text = read_text(path).map_err(anyhow::Error::msg)?;
        let parsed = carmen::parse(
            &text,
            ReadOptions {
                flaser_spacing: args.flaser_spacing.into(),
            },
        )
        .with_context(|| format!("{}", path.display()))?;
        let skipped: Vec<String> = parsed
            .skipped
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect();
        eprintln!(
            "{}: {} scans, {} ODOM lines{}{}",
            path.display(),
            parsed.scans.len(),
            parsed.odometry.len(),
            if skipped.is_empty() {
                String::new()
            } else {
                format!(", skipped {}", skipped.join(", "))
            },
            if parsed.ordered_by_line {
                "; its stamps are zero or go backwards: ordered by line"
            } else {
                ""
            }
        );
        parsed.to_log(with_truth)
    };
    log.validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(log)
}

/// Decompresses a gzip'd log (`.gz`), or passes plain text through; the error names the file.
pub fn read_text(path: &std::path::Path) -> Result<String, String> {
    use std::io::Read as _;
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = String::new();
        flate2::read::MultiGzDecoder::new(&bytes[..])
            .read_to_string(&mut out)
            .map_err(|e| format!("{}: not a readable gzip'd text log: {e}", path.display()))?;
        out
    } else {
        String::from_utf8(bytes).map_err(|e| format!("{}: not a text log: {e}", path.display()))?
    };
    Ok(text)
}

/// A Strata recording as a log: `odom`, `scan`, and `ground_truth` at each scan's stamp.
pub fn read_recording(path: &Path, with_truth: bool) -> anyhow::Result<Log> {
    mcap_log(path, with_truth)
}

fn mcap_log(path: &Path, with_truth: bool) -> anyhow::Result<Log> {
    let bytes = file::read(path)?;
    let (records, damage) = file::messages(&bytes);
    if let Some(d) = damage {
        eprintln!("{}: read up to damage: {d}", path.display());
    }
    let decode = |topic: &str, r: &file::Record| -> anyhow::Result<()> {
        bail!(
            "{}: a `{topic}` message stamped {} ns does not decode: {}",
            path.display(),
            r.publish_time,
            String::from_utf8_lossy(&r.data)
                .chars()
                .take(80)
                .collect::<String>()
        )
    };
    let mount = laser_mount(&bytes);
    let mut log = Log::default();
    let mut truth: Vec<(u64, Pose2D)> = Vec::new();
    for r in &records {
        match r.topic.as_str() {
            "odom" => match serde_json::from_slice::<Odometry>(&r.data) {
                Ok(m) => log.odometry.push((m.header.stamp_ns, m.pose)),
                Err(_) => decode("odom", r)?,
            },
            "scan" => match serde_json::from_slice::<LaserScan>(&r.data) {
                Ok(m) => {
                    let Ok(ranges) = m.ranges_m.as_slice() else {
                        bail!(
                            "{}: a scan stamped {} ns claims more beams than it holds",
                            path.display(),
                            m.header.stamp_ns
                        );
                    };
                    log.scans.push(Scan {
                        stamp_ns: m.header.stamp_ns,
                        angle_min_rad: f64::from(m.angle_min_rad),
                        angle_increment_rad: f64::from(m.angle_increment_rad),
                        range_min_m: f64::from(m.range_min_m),
                        range_max_m: f64::from(m.range_max_m),
                        ranges_m: ranges.to_vec(),
                        mount,
                        truth: None,
                    });
                }
                Err(_) => decode("scan", r)?,
            },
            "ground_truth" if with_truth => match serde_json::from_slice::<GroundTruth>(&r.data) {
                Ok(m) => truth.push((m.header.stamp_ns, m.pose)),
                Err(_) => decode("ground_truth", r)?,
            },
            _ => {}
        }
    }
    if log.scans.is_empty() || log.odometry.is_empty() {
        bail!(
            "{}: the recording has no `{}` topic: localization needs `scan` and `odom`",
            path.display(),
            if log.scans.is_empty() { "scan" } else { "odom" }
        );
    }
    log.odometry.sort_by_key(|(t, _)| *t);
    log.scans.sort_by_key(|s| s.stamp_ns);
    truth.sort_by_key(|(t, _)| *t);
    if with_truth {
        if truth.is_empty() {
            bail!(
                "{}: --truth-from-log needs the `ground_truth` topic in the recording",
                path.display()
            );
        }
        for s in &mut log.scans {
            s.truth = Some(interpolate(&truth, s.stamp_ns));
        }
    }
    Ok(log)
}

/// The laser's mount from the `[robot]` table of the manifest the recording carries (the
/// robot's centre when it has none).
fn laser_mount(bytes: &[u8]) -> Pose2D {
    let manifest = file::attachment(bytes, "manifest.toml")
        .and_then(|b| String::from_utf8(b).ok())
        .and_then(|t| t.parse::<toml::Table>().ok());
    let mount = manifest
        .as_ref()
        .and_then(|m| m.get("robot")?.get("laser_mount")?.as_table().cloned());
    let get = |k: &str| {
        mount
            .as_ref()
            .and_then(|m| m.get(k))
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
            .filter(|v| v.is_finite())
            .unwrap_or(0.0)
    };
    Pose2D {
        x_m: get("x_m"),
        y_m: get("y_m"),
        theta_rad: get("theta_rad"),
    }
}

/// The pose at `t` between the samples around it (held before the first and after the last).
fn interpolate(samples: &[(u64, Pose2D)], t: u64) -> Pose2D {
    strata_core::pose_history::at(samples, t).unwrap_or_default()
}

/// `strata localize run`.
pub fn run(o: &RunOptions) -> anyhow::Result<()> {
    // A map_server map is used on its own grid, its unknown cells apart.
    let (grid, unknown, edges) = if o.map.extension().is_some_and(|e| e == "yaml" || e == "yml") {
        let (grid, unknown) = strata_core::world::load_ros_map_layers(&o.map)?;
        (grid, Some(unknown), None)
    } else {
        let world = strata_core::world::load(&o.map)?;
        let grid = world
            .rasterize(o.resolution)
            .map_err(|e| anyhow::anyhow!("{}: {e}", o.map.display()))?
            .ok_or_else(|| {
                anyhow::anyhow!("{}: open space, nothing to localize on", o.map.display())
            })?;
        (grid, None, crate::services::polygon_edges(&world))
    };
    let mut log = read_log(&o.log, o.truth_from_log)?;
    if let Some(seed) = o.perturb_odometry {
        let truth: Vec<(u64, Pose2D)> = log
            .scans
            .iter()
            .filter_map(|s| s.truth.map(|t| (s.stamp_ns, t)))
            .collect();
        let p = Perturbation::seeded(seed);
        eprintln!(
            "odometry replaced by the true poses with a {:+.2} % translation and {:+.2} % rotation scale error plus noise",
            100.0 * p.translation_scale,
            100.0 * p.rotation_scale
        );
        log.odometry = offline::perturb(&truth, &p, seed);
    }
    let first_truth = log.scans.iter().find_map(|s| s.truth);
    let initial = match o.initial_pose.as_deref() {
        Some([x, y, t]) => Some(Pose2D {
            x_m: *x,
            y_m: *y,
            theta_rad: *t,
        }),
        _ if o.initial_pose_from_log => first_truth,
        _ => None,
    };
    let initial_pose = initial.map(|p| InitialPose {
        x_m: p.x_m,
        y_m: p.y_m,
        theta_rad: p.theta_rad,
        sigma_xy_m: o.sigma_xy,
        sigma_theta_rad: o.sigma_theta,
    });
    let config = service::Config {
        map: o.map.clone(),
        resolution_m: o.resolution,
        method: match o.method {
            MethodArg::Mcl => Method::Mcl,
            MethodArg::EkfLines => Method::EkfLines,
        },
        initial_pose,
        seed: o.seed,
        mcl: table_settings("mcl", o.mcl.as_deref())?,
        ekf_lines: table_settings("ekf-lines", o.ekf_lines.as_deref())?,
    };
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("the localizer's settings: {e}"))?;
    let mut localizer = service::localizer(&config, &grid, unknown.as_deref(), edges.as_deref())
        .map_err(anyhow::Error::msg)?;
    let estimates = offline::run(&mut localizer, &log, initial);
    let mut out = std::io::stdout().lock();
    for e in &estimates {
        if o.json {
            writeln!(out, "{}", serde_json::to_string(e)?)?;
        } else {
            writeln!(
                out,
                "{:>10.3} s  x {:>8.3}  y {:>8.3}  θ {:>7.3}  {}{}",
                e.stamp_s,
                e.x_m,
                e.y_m,
                e.theta_rad,
                e.state,
                e.error_m
                    .map_or(String::new(), |v| format!("  error {v:.3} m"))
            )?;
        }
    }
    if o.truth_from_log {
        let rmse = offline::rms(estimates.iter().filter_map(|e| e.error_m));
        let odom = offline::rms(estimates.iter().filter_map(|e| e.odom_error_m));
        let max = estimates
            .iter()
            .filter_map(|e| e.error_m)
            .fold(0.0_f64, f64::max);
        let heading = offline::rms(estimates.iter().filter_map(|e| e.heading_error_rad));
        eprintln!(
            "{} estimates: position RMSE {rmse:.3} m, max {max:.3} m, heading RMSE {:.2}°; the odometry alone: RMSE {odom:.3} m",
            estimates.len(),
            heading.to_degrees()
        );
    }
    Ok(())
}

/// `--mcl`'s keys as an `mcl` table.
/// A filter's settings from `--<flag> KEYS` (an inline TOML table's keys); defaults without.
fn table_settings<T: serde::de::DeserializeOwned + Default>(
    flag: &str,
    keys: Option<&str>,
) -> anyhow::Result<T> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Wrapper<T> {
        table: T,
    }
    let Some(keys) = keys else {
        return Ok(T::default());
    };
    toml::from_str::<Wrapper<T>>(&format!("table = {{ {keys} }}"))
        .map(|w| w.table)
        .map_err(|e| anyhow::anyhow!("--{flag}: {}", e.message()))
}

/// `strata map from-log`.
pub fn from_log(o: &FromLogOptions) -> anyhow::Result<()> {
    let log = read_log(&o.log, true)?;
    let scans: Vec<(Pose2D, strata_localization::mcl::ScanView<'_>)> = log
        .scans
        .iter()
        .filter_map(|s| s.truth.map(|t| (t, s.view())))
        .collect();
    let config = MapperConfig {
        resolution_m: o.resolution,
        max_range_m: o.max_range,
        ..MapperConfig::default()
    };
    let map = mapping::build(&scans, &config)
        .map_err(|e| anyhow::anyhow!("{}: {e}", o.log.log.display()))?;
    let stem = o
        .out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    let image = format!("{stem}.pgm");
    let dir = o.out.parent().unwrap_or(Path::new("."));
    std::fs::write(dir.join(&image), map.to_pgm())
        .with_context(|| format!("cannot write {}", dir.join(&image).display()))?;
    std::fs::write(&o.out, map.yaml(&image))
        .with_context(|| format!("cannot write {}", o.out.display()))?;
    let summary = serde_json::json!({
        "map": o.out,
        "image": dir.join(&image),
        "scans": scans.len(),
        "width": map.width,
        "height": map.height,
        "resolution_m": map.resolution_m,
        "origin": [map.origin_x_m, map.origin_y_m],
        "occupied_cells": map.occupied_cells(),
        "free_cells": map.free_cells(),
        "hits": map.hits,
    });
    if o.json {
        println!("{summary}");
    } else {
        println!(
            "{}: {} × {} cells at {} m from {} scans ({} occupied, {} free)",
            o.out.display(),
            map.width,
            map.height,
            map.resolution_m,
            scans.len(),
            map.occupied_cells(),
            map.free_cells()
        );
    }
    Ok(())
}

/// `strata record export FILE --carmen OUT`: the recording's `scan`s as ROBOTLASER1 lines with
/// the ground truth as the robot pose, and its `odom` as ODOM lines.
pub fn export_carmen(input: &Path, output: &Path) -> anyhow::Result<(usize, usize)> {
    let log = mcap_log(input, true)?;
    let scans: Vec<carmen::WriteScan<'_>> = log
        .scans
        .iter()
        .map(|s| carmen::WriteScan {
            stamp_s: s.stamp_ns as f64 * 1e-9,
            angle_min_rad: s.angle_min_rad,
            angle_increment_rad: s.angle_increment_rad,
            range_max_m: s.range_max_m,
            ranges_m: &s.ranges_m,
            mount: s.mount,
            pose: s.truth.unwrap_or_default(),
            odom: interpolate(&log.odometry, s.stamp_ns),
        })
        .collect();
    let odometry: Vec<(f64, Pose2D)> = log
        .odometry
        .iter()
        .map(|(t, p)| (*t as f64 * 1e-9, *p))
        .collect();
    let text = carmen::write_log(
        &[(
            "strata_recording",
            input.display().to_string().replace(' ', "_"),
        )],
        &odometry,
        &scans,
    );
    std::fs::write(output, text).with_context(|| format!("cannot write {}", output.display()))?;
    Ok((scans.len(), odometry.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(log: &Path) -> LogArgs {
        LogArgs {
            log: log.to_path_buf(),
            flaser_spacing: Spacing::Auto,
        }
    }

    #[test]
    fn a_log_without_scans_or_with_a_bad_line_is_refused_by_name() {
        let dir = strata_runtime::temp::TempDir::new("localize-bad").unwrap();
        let empty = dir.path().join("empty.log");
        std::fs::write(&empty, "# nothing\nODOM 0 0 0 0 0 0 1 h 1\n").unwrap();
        let e = read_log(&args(&empty), false).unwrap_err().to_string();
        assert!(e.contains("no laser scans"), "{e}");
        let bad = dir.path().join("bad.log");
        std::fs::write(&bad, "ODOM 0 0 0 0 0 0 1 h 1\nFLASER 2 1.0\n").unwrap();
        let e = format!("{:#}", read_log(&args(&bad), false).unwrap_err());
        assert!(e.contains("bad.log") && e.contains("line 2"), "{e}");
        let gz = dir.path().join("broken.log.gz");
        std::fs::write(&gz, [0x1f, 0x8b, 8, 0, 1, 2]).unwrap();
        let e = read_log(&args(&gz), false).unwrap_err().to_string();
        assert!(e.contains("gzip"), "{e}");
    }

    #[test]
    fn a_recording_without_scan_or_odom_is_refused_by_name() {
        let dir = strata_runtime::temp::TempDir::new("localize-mcap").unwrap();
        let path = dir.path().join("odom-only.mcap");
        let mut w = file::RecordWriter::create(&path, file::Compression::None, 1 << 16).unwrap();
        let odom = serde_json::to_vec(&Odometry::default()).unwrap();
        w.write_strata("odom", "strata/Odometry/v1", 1, 1, &odom)
            .unwrap();
        w.finish().unwrap();
        let e = read_log(&args(&path), false).unwrap_err().to_string();
        assert!(e.contains("no `scan` topic"), "{e}");
        let mut w = file::RecordWriter::create(&path, file::Compression::None, 1 << 16).unwrap();
        let scan = serde_json::to_vec(&LaserScan::default()).unwrap();
        w.write_strata("scan", "strata/LaserScan/v1", 1, 1, &scan)
            .unwrap();
        w.finish().unwrap();
        let e = read_log(&args(&path), false).unwrap_err().to_string();
        assert!(e.contains("no `odom` topic"), "{e}");
    }

    #[test]
    fn interpolation_holds_at_the_ends_and_wraps_the_heading() {
        let a = Pose2D {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 3.0,
        };
        let b = Pose2D {
            x_m: 2.0,
            y_m: 0.0,
            theta_rad: -3.0,
        };
        let s = [(10, a), (20, b)];
        assert_eq!(interpolate(&s, 0), a);
        assert_eq!(interpolate(&s, 30), b);
        let m = interpolate(&s, 15);
        assert!((m.x_m - 1.0).abs() < 1e-12);
        // Halfway from 3 to −3 the short way round is ±π.
        assert!(
            (m.theta_rad.abs() - std::f64::consts::PI).abs() < 1e-9,
            "{m:?}"
        );
    }
}
