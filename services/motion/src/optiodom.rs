//! Reads a recorded UMBmark test in the OptiOdom format (the public OptiOdom data set; Strata's
//! reference sets are read from `$STRATA_REFERENCE_DATA/odometry/optiodom`, never committed).
//!
//! A folder `<id>/` holds `<id>_metadata.csv` (gear ratio, encoder resolution, nominal wheelbase
//! and diameters, number of runs — first half clockwise — and the square's side) and
//! `<id>_run-XX.csv` with rows `t, x_gt, y_gt, theta_gt, ticks_right, ticks_left`, the ticks being
//! increments since the previous row.

use std::collections::HashMap;
use std::path::Path;

use strata_core::FileError;
use strata_interfaces::msg::Pose2D;

use crate::odometry::{integrate, Integration};
use crate::umbmark::{Nominal, Runs};

fn err(file: &Path, line: Option<usize>, message: impl Into<String>) -> FileError {
    FileError::at(file, line, message)
}

/// One recorded test.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The test's identifier (folder name).
    pub id: String,
    /// Nominal parameters.
    pub nominal: Nominal,
    /// Gear ratio × encoder pulses per motor revolution = counts per wheel revolution.
    pub ticks_per_rev: f64,
    /// Each run's samples: ground-truth pose and the tick increments (left, right).
    pub runs: Vec<Vec<Sample>>,
}

/// One row of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Ground-truth pose.
    pub truth: Pose2D,
    /// Left wheel ticks since the previous row.
    pub d_ticks_left: f64,
    /// Right wheel ticks since the previous row.
    pub d_ticks_right: f64,
}

fn read(path: &Path) -> Result<String, FileError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(path, None, format!("cannot read: {e}")))?;
    Ok(text.trim_start_matches('\u{feff}').to_string())
}

fn number(path: &Path, line: usize, field: &str, what: &str) -> Result<f64, FileError> {
    let v: f64 = field.trim().parse().map_err(|_| {
        err(
            path,
            Some(line),
            format!("{what}: `{field}` is not a number"),
        )
    })?;
    if !v.is_finite() {
        return Err(err(path, Some(line), format!("{what} is not finite")));
    }
    Ok(v)
}

/// Reads the test in `folder`.
pub fn load(folder: &Path) -> Result<Recording, FileError> {
    let id = folder
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| err(folder, None, "not a folder name"))?
        .to_string();
    let meta_path = folder.join(format!("{id}_metadata.csv"));
    let meta_text = read(&meta_path)?;
    let mut meta: HashMap<String, (usize, Vec<String>)> = HashMap::new();
    for (i, line) in meta_text.lines().enumerate() {
        let mut fields = line.trim_end_matches('\r').split(',');
        let Some(key) = fields.next() else { continue };
        let values = fields
            .filter(|f| !f.trim().is_empty())
            .map(|f| f.trim().to_string())
            .collect();
        meta.insert(key.trim().to_string(), (i + 1, values));
    }
    let get = |key: &str, index: usize| -> Result<f64, FileError> {
        let (line, values) = meta
            .get(key)
            .ok_or_else(|| err(&meta_path, None, format!("missing `{key}`")))?;
        let v = values.get(index).ok_or_else(|| {
            err(
                &meta_path,
                Some(*line),
                format!("`{key}` needs {} values", index + 1),
            )
        })?;
        number(&meta_path, *line, v, key)
    };
    let ngear = get("ngear", 0)?;
    let enc_res = get("encRes", 0)?;
    let wheelbase = get("Li", 0)?;
    let (d_left, d_right) = (get("Di", 0)?, get("Di", 1)?);
    let n_runs = get("N", 0)?;
    let side = get("L", 0)?;
    for (what, v) in [
        ("ngear", ngear),
        ("encRes", enc_res),
        ("Li", wheelbase),
        ("Di", d_left),
        ("Di", d_right),
        ("L", side),
    ] {
        if v <= 0.0 {
            return Err(err(
                &meta_path,
                meta.get(what).map(|m| m.0),
                format!("`{what}` must be positive"),
            ));
        }
    }
    if n_runs < 2.0 || n_runs.fract() != 0.0 || !(n_runs as usize).is_multiple_of(2) {
        return Err(err(
            &meta_path,
            meta.get("N").map(|m| m.0),
            "`N` must be an even number of runs (half clockwise, half counter-clockwise)",
        ));
    }
    let mut runs = Vec::new();
    for k in 1..=n_runs as usize {
        let path = folder.join(format!("{id}_run-{k:02}.csv"));
        let text = read(&path)?;
        let mut samples = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim_end_matches('\r');
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() < 6 {
                return Err(err(
                    &path,
                    Some(i + 1),
                    format!(
                        "expected 6 fields (t, x, y, theta, ticks_right, ticks_left), found {}",
                        fields.len()
                    ),
                ));
            }
            let f = |j: usize, what: &str| number(&path, i + 1, fields[j], what);
            samples.push(Sample {
                truth: Pose2D {
                    x_m: f(1, "x")?,
                    y_m: f(2, "y")?,
                    theta_rad: f(3, "theta")?,
                },
                d_ticks_right: f(4, "ticks_right")?,
                d_ticks_left: f(5, "ticks_left")?,
            });
        }
        if samples.len() < 2 {
            return Err(err(&path, None, "a run needs at least two rows"));
        }
        runs.push(samples);
    }
    Ok(Recording {
        id,
        nominal: Nominal {
            side_m: side,
            wheelbase_m: wheelbase,
            left_diameter_m: d_left,
            right_diameter_m: d_right,
        },
        ticks_per_rev: ngear * enc_res,
        runs,
    })
}

impl Recording {
    /// End errors (ground truth − dead reckoning) of every run with the nominal parameters.
    pub fn end_errors(&self, integration: Integration) -> Runs {
        let per_tick = std::f64::consts::PI / self.ticks_per_rev;
        let n = &self.nominal;
        let errors: Vec<(f64, f64)> = self
            .runs
            .iter()
            .map(|run| {
                // Odometry starts at the origin of the ground-truth frame, heading +x.
                let mut pose = Pose2D::default();
                for s in &run[1..] {
                    pose = integrate(
                        pose,
                        n.left_diameter_m * per_tick * s.d_ticks_left,
                        n.right_diameter_m * per_tick * s.d_ticks_right,
                        n.wheelbase_m,
                        integration,
                    );
                }
                let end = run[run.len() - 1].truth;
                (end.x_m - pose.x_m, end.y_m - pose.y_m)
            })
            .collect();
        let half = errors.len() / 2;
        Runs {
            cw: errors[..half].to_vec(),
            ccw: errors[half..].to_vec(),
        }
    }
}
