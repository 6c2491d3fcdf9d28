//! Carmen laser logs, the format of the classic 2-D laser data sets (Radish): a reader for the
//! subset a localizer needs, and a writer for Strata's own runs.
//!
//! Lines read (whitespace-separated; `docs/localization.md` has the details):
//!
//! - `FLASER n r1 … rn x y θ odom_x odom_y odom_θ ipc_timestamp hostname logger_timestamp`: a
//!   180° front laser, `n` beams spread over the front half-plane from −90° (see
//!   [`FlaserSpacing`] for how);
//! - `ROBOTLASER1 laser_type start_angle fov resolution max_range accuracy remission_mode n
//!   r1 … rn m v1 … vm laser_x laser_y laser_θ robot_x robot_y robot_θ tv rv forward_safety
//!   side_safety turn_axis ipc_timestamp hostname logger_timestamp`;
//! - `ODOM x y θ tv rv accel ipc_timestamp hostname logger_timestamp`;
//! - `PARAM name value [hostname timestamp]` and `#` comments.
//!
//! Any other line type is skipped and counted by its first word. A malformed line of a type
//! read here is an error naming its line number; a beam count is bounded before anything is
//! allocated for it. Readings at or beyond the laser's maximum are no-returns.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use strata_interfaces::msg::Pose2D;

use crate::frames::{compose, inverse};

/// The most beams a scan line may claim (a 0.25° 360° laser has 1440).
pub const MAX_BEAMS: usize = 4096;

/// The readings real logs give a beam that hit nothing, metres: the SICK LMS's 8191 cm and
/// 32767 mm. Without a `PARAM robot_front_laser_max`, a FLASER's maximum is the smallest of
/// these at or above the log's longest reading.
pub const SATURATION_M: [f64; 2] = [32.767, 81.91];

/// How FLASER's `n` beams spread over the 180° front field of view (the line does not say).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FlaserSpacing {
    /// By the count, as the real logs show (`docs/localization.md`): an odd count (181, 361)
    /// spans −90° to +90° inclusive, an even one (180, 360) starts at −90° with the last beam
    /// one step short of +90°.
    #[default]
    Auto,
    /// First beam at −90°, last at +90°: an increment of 180°/(n − 1).
    Inclusive,
    /// First beam at −90°, an increment of 180°/n (the last at 90° − 180°/n).
    FromStart,
}

impl FlaserSpacing {
    /// The first beam's angle and the increment for `n` beams, radians.
    pub fn angles(self, n: usize) -> (f64, f64) {
        let fov = std::f64::consts::PI;
        let spacing = match self {
            FlaserSpacing::Auto if n % 2 == 1 => FlaserSpacing::Inclusive,
            FlaserSpacing::Auto => FlaserSpacing::FromStart,
            other => other,
        };
        let inc = match spacing {
            FlaserSpacing::Inclusive if n > 1 => fov / (n - 1) as f64,
            FlaserSpacing::FromStart | FlaserSpacing::Auto => fov / n.max(1) as f64,
            FlaserSpacing::Inclusive => 0.0,
        };
        (-fov / 2.0, inc)
    }
}

/// One laser scan of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogScan {
    /// The line it came from, from 1.
    pub line: usize,
    /// Its stamp, seconds (the line's `ipc_timestamp`; see [`CarmenLog::ordered_by_line`]).
    pub stamp_s: f64,
    /// Angle of the first beam in the laser frame, radians.
    pub angle_min_rad: f64,
    /// Angle between beams, radians.
    pub angle_increment_rad: f64,
    /// The laser's maximum: a reading at or beyond it is a no-return, metres.
    pub range_max_m: f64,
    /// Ranges, metres.
    pub ranges_m: Vec<f32>,
    /// The laser's pose on the robot (`base_link → laser`).
    pub mount: Pose2D,
    /// The robot's pose as the log states it (`x y θ`: corrected in a corrected log).
    pub pose: Pose2D,
    /// The odometry's pose at the scan (`odom_x odom_y odom_θ`).
    pub odom: Pose2D,
}

/// One `ODOM` line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOdom {
    /// The line it came from, from 1.
    pub line: usize,
    /// Its stamp, seconds.
    pub stamp_s: f64,
    /// The odometry's pose.
    pub pose: Pose2D,
}

/// What a log holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CarmenLog {
    /// Laser scans, in line order.
    pub scans: Vec<LogScan>,
    /// `ODOM` lines, in line order.
    pub odometry: Vec<LogOdom>,
    /// `PARAM` lines: name and value.
    pub params: BTreeMap<String, String>,
    /// Lines of other types, skipped, by type.
    pub skipped: BTreeMap<String, u64>,
    /// The stamps were zero or went backwards: [`LogScan::stamp_s`] is then the line number
    /// times [`LINE_PERIOD_S`], and the log is taken in line order.
    pub ordered_by_line: bool,
}

/// The stand-in stamp step of a log ordered by line, seconds per line.
pub const LINE_PERIOD_S: f64 = 0.01;

/// A malformed line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line} ({kind}): {message}")]
pub struct CarmenError {
    /// Its number, from 1.
    pub line: usize,
    /// Its type.
    pub kind: String,
    /// What is wrong.
    pub message: String,
}

/// How to read the parts a line does not say.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReadOptions {
    /// FLASER's beam spacing.
    pub flaser_spacing: FlaserSpacing,
}

/// Reads a log's text.
pub fn parse(text: &str, options: ReadOptions) -> Result<CarmenLog, CarmenError> {
    let mut log = CarmenLog::default();
    let mut flaser_max = None;
    let mut robot_lasers = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let words: Vec<&str> = raw.split_whitespace().collect();
        let Some(&kind) = words.first() else {
            continue;
        };
        if kind.starts_with('#') {
            continue;
        }
        let mut fields = Fields {
            words: &words[1..],
            at: 0,
            line,
            kind,
        };
        match kind {
            "PARAM" => {
                let name = fields.word("name")?;
                let value = fields.word("value")?;
                if name == "robot_front_laser_max" {
                    flaser_max = Some(
                        value
                            .parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite() && *v > 0.0)
                            .ok_or_else(|| fields.error(format!("bad laser maximum `{value}`")))?,
                    );
                }
                log.params.insert(name.to_string(), value.to_string());
            }
            "ODOM" => {
                let pose = fields.pose("x y θ")?;
                for what in ["tv", "rv", "accel"] {
                    fields.number(what)?;
                }
                let stamp_s = fields.stamp()?;
                log.odometry.push(LogOdom {
                    line,
                    stamp_s,
                    pose,
                });
            }
            "FLASER" => log.scans.push(fields.flaser(options)?),
            "ROBOTLASER1" => {
                robot_lasers.push(log.scans.len());
                log.scans.push(fields.robot_laser()?);
            }
            other => {
                *log.skipped.entry(other.to_string()).or_default() += 1;
            }
        }
    }
    finish(&mut log, flaser_max, &robot_lasers);
    Ok(log)
}

/// What a log's lines leave to the whole: FLASER's maximum range (the `robot_front_laser_max`
/// parameter, or the saturation value its longest reading shows), stamps by line where the
/// log's do not increase, and ROBOTLASER1's odometry from the ODOM lines.
fn finish(log: &mut CarmenLog, flaser_max: Option<f64>, robot_lasers: &[usize]) {
    let longest = log
        .scans
        .iter()
        .flat_map(|s| s.ranges_m.iter())
        .filter(|r| r.is_finite())
        .fold(0.0_f64, |m, r| m.max(f64::from(*r)));
    let flaser_max = flaser_max.unwrap_or_else(|| {
        SATURATION_M
            .into_iter()
            .find(|m| longest <= m + 1e-3)
            .unwrap_or(longest)
            - 1e-3
    });
    for s in log.scans.iter_mut().filter(|s| s.range_max_m.is_nan()) {
        s.range_max_m = flaser_max;
    }
    log.ordered_by_line = !stamps_increase(log);
    if log.ordered_by_line {
        for s in &mut log.scans {
            s.stamp_s = s.line as f64 * LINE_PERIOD_S;
        }
        for o in &mut log.odometry {
            o.stamp_s = o.line as f64 * LINE_PERIOD_S;
        }
    }
    // A ROBOTLASER1 line's robot pose may be corrected; the odometry is on the ODOM lines.
    if !log.odometry.is_empty() {
        for &k in robot_lasers {
            let s = &mut log.scans[k];
            s.odom = odometry_at(&log.odometry, s.stamp_s);
        }
    }
}

impl CarmenLog {
    /// The log as the localizer reads it: each scan with the odometry at it (FLASER's
    /// `odom_*`, or the ODOM lines interpolated for ROBOTLASER1), and with the log's own pose
    /// as the truth when `with_truth` (a corrected log's poses are right).
    pub fn to_log(&self, with_truth: bool) -> crate::offline::Log {
        let ns = |s: f64| (s.max(0.0) * 1e9).round() as u64;
        let mut log = crate::offline::Log::default();
        for s in &self.scans {
            log.odometry.push((ns(s.stamp_s), s.odom));
            log.scans.push(crate::offline::Scan {
                stamp_ns: ns(s.stamp_s),
                angle_min_rad: s.angle_min_rad,
                angle_increment_rad: s.angle_increment_rad,
                range_min_m: 0.0,
                range_max_m: s.range_max_m,
                ranges_m: s.ranges_m.clone(),
                mount: s.mount,
                truth: with_truth.then_some(s.pose),
            });
        }
        log
    }
}

/// The odometry at `stamp_s`, interpolated between the ODOM lines around it (held before the
/// first and after the last).
pub fn odometry_at(odometry: &[LogOdom], stamp_s: f64) -> Pose2D {
    let i = odometry.partition_point(|o| o.stamp_s <= stamp_s);
    if i == 0 {
        return odometry[0].pose;
    }
    if i == odometry.len() {
        return odometry[i - 1].pose;
    }
    let (a, b) = (odometry[i - 1], odometry[i]);
    let span = b.stamp_s - a.stamp_s;
    let t = if span > 0.0 {
        (stamp_s - a.stamp_s) / span
    } else {
        1.0
    };
    strata_core::pose_history::lerp(a.pose, b.pose, t)
}

/// Whether every stamp is positive and the stamps, in line order, never go backwards.
fn stamps_increase(log: &CarmenLog) -> bool {
    let mut all: Vec<(usize, f64)> = log
        .scans
        .iter()
        .map(|s| (s.line, s.stamp_s))
        .chain(log.odometry.iter().map(|o| (o.line, o.stamp_s)))
        .collect();
    all.sort_by_key(|(line, _)| *line);
    all.iter().all(|(_, t)| *t > 0.0) && all.windows(2).all(|w| w[1].1 >= w[0].1)
}

struct Fields<'a> {
    words: &'a [&'a str],
    at: usize,
    line: usize,
    kind: &'a str,
}

impl<'a> Fields<'a> {
    /// A FLASER line after its kind: `n r1…rn x y θ odom_x odom_y odom_θ` and the stamps; its
    /// maximum range is set once the log is read.
    fn flaser(&mut self, options: ReadOptions) -> Result<LogScan, CarmenError> {
        let line = self.line;
        let n = self.count("beam count")?;
        let ranges_m = self.ranges(n)?;
        let pose = self.pose("x y θ")?;
        let odom = self.pose("odom_x odom_y odom_θ")?;
        let stamp_s = self.stamp()?;
        let (angle_min_rad, angle_increment_rad) = options.flaser_spacing.angles(n);
        Ok(LogScan {
            line,
            stamp_s,
            angle_min_rad,
            angle_increment_rad,
            // Set once the longest reading is known.
            range_max_m: f64::NAN,
            ranges_m,
            mount: Pose2D::default(),
            pose,
            odom,
        })
    }

    /// A ROBOTLASER1 line after its kind: the laser's own start angle, field of view and
    /// resolution, its ranges and remissions, the laser's and the robot's poses; its odometry
    /// is the robot pose until the ODOM lines give one.
    fn robot_laser(&mut self) -> Result<LogScan, CarmenError> {
        let line = self.line;
        self.number("laser_type")?;
        let start = self.number("start_angle")?;
        let fov = self.number("field_of_view")?;
        let resolution = self.number("angular_resolution")?;
        let max_range = self.number("maximum_range")?;
        self.number("accuracy")?;
        self.number("remission_mode")?;
        let n = self.count("beam count")?;
        let ranges_m = self.ranges(n)?;
        let m = self.count("remission count")?;
        for _ in 0..m {
            self.number("remission")?;
        }
        let laser = self.pose("laser_x laser_y laser_θ")?;
        let robot = self.pose("robot_x robot_y robot_θ")?;
        for what in ["tv", "rv", "forward_safety", "side_safety", "turn_axis"] {
            self.number(what)?;
        }
        let stamp_s = self.stamp()?;
        if !(max_range > 0.0 && fov >= 0.0 && resolution >= 0.0) {
            return Err(self.error(
                "the maximum range must be positive, the field of view and resolution not negative"
                    .into(),
            ));
        }
        if n > 1 && (resolution * (n - 1) as f64 - fov).abs() > resolution.max(1e-6) {
            return Err(self.error(format!(
                "{n} beams at {resolution} rad do not span the field of view of {fov} rad"
            )));
        }
        Ok(LogScan {
            line,
            stamp_s,
            angle_min_rad: start,
            angle_increment_rad: resolution,
            range_max_m: max_range,
            ranges_m,
            mount: compose(inverse(robot), laser),
            pose: robot,
            // From the ODOM lines when the log has them (`finish`).
            odom: robot,
        })
    }

    fn error(&self, message: String) -> CarmenError {
        CarmenError {
            line: self.line,
            kind: self.kind.to_string(),
            message,
        }
    }

    fn word(&mut self, what: &str) -> Result<&'a str, CarmenError> {
        let w = self.words.get(self.at).copied().ok_or_else(|| {
            self.error(format!(
                "truncated: {what} missing after {} fields",
                self.at
            ))
        })?;
        self.at += 1;
        Ok(w)
    }

    fn number(&mut self, what: &str) -> Result<f64, CarmenError> {
        let w = self.word(what)?;
        match w.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.error(format!("{what} `{w}` is not a finite number"))),
        }
    }

    fn count(&mut self, what: &str) -> Result<usize, CarmenError> {
        let w = self.word(what)?;
        let n: usize = w
            .parse()
            .map_err(|_| self.error(format!("{what} `{w}` is not a count")))?;
        if n > MAX_BEAMS {
            return Err(self.error(format!("{what} {n} is more than {MAX_BEAMS}")));
        }
        // Each value needs a field: a count beyond the line's length is a wrong count.
        if n > self.words.len() - self.at {
            return Err(self.error(format!(
                "{what} {n} but only {} fields follow",
                self.words.len() - self.at
            )));
        }
        Ok(n)
    }

    fn ranges(&mut self, n: usize) -> Result<Vec<f32>, CarmenError> {
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let w = self.word("range")?;
            match w.parse::<f32>() {
                Ok(v) => out.push(v),
                Err(_) => return Err(self.error(format!("range {} `{w}` is not a number", k + 1))),
            }
        }
        Ok(out)
    }

    fn pose(&mut self, what: &str) -> Result<Pose2D, CarmenError> {
        let x_m = self.number(what)?;
        let y_m = self.number(what)?;
        let theta_rad = self.number(what)?;
        Ok(Pose2D {
            x_m,
            y_m,
            theta_rad,
        })
    }

    /// `ipc_timestamp hostname logger_timestamp`: the first is the stamp.
    fn stamp(&mut self) -> Result<f64, CarmenError> {
        let t = self.number("ipc_timestamp")?;
        self.word("hostname")?;
        self.number("logger_timestamp")?;
        if self.at != self.words.len() {
            return Err(self.error(format!(
                "{} fields more than the line type has (a wrong count?)",
                self.words.len() - self.at
            )));
        }
        Ok(t)
    }
}

/// One robot laser scan to write.
#[derive(Debug, Clone, Copy)]
pub struct WriteScan<'a> {
    /// Stamp, seconds.
    pub stamp_s: f64,
    /// First beam's angle, radians.
    pub angle_min_rad: f64,
    /// Angle between beams, radians.
    pub angle_increment_rad: f64,
    /// The laser's maximum, metres.
    pub range_max_m: f64,
    /// Ranges, metres (a non-finite reading is written as the maximum: a no-return).
    pub ranges_m: &'a [f32],
    /// The laser's pose on the robot.
    pub mount: Pose2D,
    /// The robot's pose (the ground truth, for a corrected log).
    pub pose: Pose2D,
    /// The odometry's pose.
    pub odom: Pose2D,
}

/// Writes a log: a comment, `PARAM`s, then `ODOM` and `ROBOTLASER1` lines in stamp order.
/// ROBOTLASER1 states its own angles, so a laser of any field of view writes faithfully. Like
/// the corrected Radish logs, a scan's robot pose is the true pose (`pose`); the odometry goes
/// on the `ODOM` lines, from which the reader interpolates it at each scan.
pub fn write_log(
    params: &[(&str, String)],
    odometry: &[(f64, Pose2D)],
    scans: &[WriteScan<'_>],
) -> String {
    let mut out = String::from("# Carmen log written by Strata\n");
    for (name, value) in params {
        let _ = writeln!(out, "PARAM {name} {value} strata 0");
    }
    let (mut i, mut j) = (0, 0);
    while i < odometry.len() || j < scans.len() {
        let odom_first =
            j >= scans.len() || (i < odometry.len() && odometry[i].0 <= scans[j].stamp_s);
        if odom_first {
            let (t, p) = odometry[i];
            let _ = writeln!(
                out,
                "ODOM {:.6} {:.6} {:.6} 0 0 0 {t:.6} strata {t:.6}",
                p.x_m, p.y_m, p.theta_rad
            );
            i += 1;
        } else {
            write_scan(&mut out, &scans[j]);
            j += 1;
        }
    }
    out
}

fn write_scan(out: &mut String, s: &WriteScan<'_>) {
    let n = s.ranges_m.len();
    let fov = s.angle_increment_rad * n.saturating_sub(1) as f64;
    let _ = write!(
        out,
        "ROBOTLASER1 0 {:.6} {fov:.6} {:.6} {:.3} 0.01 0 {n}",
        s.angle_min_rad, s.angle_increment_rad, s.range_max_m
    );
    for r in s.ranges_m {
        let r = if r.is_finite() {
            f64::from(*r)
        } else {
            s.range_max_m
        };
        let _ = write!(out, " {r:.3}");
    }
    let laser = compose(s.pose, s.mount);
    let _ = writeln!(
        out,
        " 0 {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} 0 0 0 0 0 {t:.6} strata {t:.6}",
        laser.x_m,
        laser.y_m,
        laser.theta_rad,
        s.pose.x_m,
        s.pose.y_m,
        s.pose.theta_rad,
        t = s.stamp_s
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLASER3: &str = "FLASER 3 1.0 2.0 81.91 0.5 0.25 0.1 0.4 0.2 0.1 10.5 host 10.6";

    #[test]
    fn a_flaser_line_gives_ranges_poses_and_its_spacing_by_count() {
        let log = parse(FLASER3, ReadOptions::default()).unwrap();
        let s = &log.scans[0];
        assert_eq!(s.ranges_m, vec![1.0, 2.0, 81.91]);
        assert_eq!((s.pose.x_m, s.pose.y_m, s.pose.theta_rad), (0.5, 0.25, 0.1));
        assert_eq!((s.odom.x_m, s.odom.y_m), (0.4, 0.2));
        assert_eq!(s.stamp_s, 10.5);
        // Three beams over 180°: −90°, 0°, +90°.
        assert_eq!(s.angle_min_rad, -std::f64::consts::FRAC_PI_2);
        assert_eq!(s.angle_increment_rad, std::f64::consts::FRAC_PI_2);
        // The longest reading is 81.91: that is the maximum, and 81.91 a no-return.
        assert!(f64::from(s.ranges_m[2]) >= s.range_max_m);
        assert!(f64::from(s.ranges_m[1]) < s.range_max_m);
        assert!(!log.ordered_by_line);
        let from_start = parse(
            FLASER3,
            ReadOptions {
                flaser_spacing: FlaserSpacing::FromStart,
            },
        )
        .unwrap();
        assert_eq!(
            from_start.scans[0].angle_increment_rad,
            std::f64::consts::PI / 3.0
        );
        // 181 beams: 1° apart to +90°; 360: 0.5° apart to +89.5°.
        let deg = |n: usize| FlaserSpacing::Auto.angles(n).1.to_degrees();
        assert!((deg(181) - 1.0).abs() < 1e-12 && (deg(360) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_laser_maximum_comes_from_param_or_the_saturation_readings() {
        // Örebro's saturation: 32.767 m.
        let log = parse(
            "FLASER 2 32.767 3.0 0 0 0 0 0 0 1 h 1",
            ReadOptions::default(),
        )
        .unwrap();
        assert!((log.scans[0].range_max_m - 32.766).abs() < 1e-9);
        let with_param =
            "PARAM robot_front_laser_max 80.99 nohost 0\nFLASER 2 81.91 3.0 0 0 0 0 0 0 1 h 1";
        let log = parse(with_param, ReadOptions::default()).unwrap();
        assert_eq!(log.scans[0].range_max_m, 80.99);
        assert_eq!(log.params["robot_front_laser_max"], "80.99");
    }

    #[test]
    fn other_line_types_are_skipped_and_counted() {
        let text = format!(
            "# comment\nNEFF 60\nNEFF 59.7\nSYNC x\n\n{FLASER3}\nODOM 1 2 0.5 0 0 0 11 h 11\n"
        );
        let log = parse(&text, ReadOptions::default()).unwrap();
        assert_eq!(log.skipped["NEFF"], 2);
        assert_eq!(log.skipped["SYNC"], 1);
        assert_eq!(log.scans.len(), 1);
        assert_eq!(log.odometry.len(), 1);
        assert_eq!(log.odometry[0].line, 7);
    }

    #[test]
    fn zero_or_backward_stamps_order_the_log_by_line() {
        let text = "FLASER 1 1.0 0 0 0 0 0 0 0 h 0\nODOM 1 0 0 0 0 0 6.9 h 6.9\nODOM 2 0 0 0 0 0 1.9 h 1.9";
        let log = parse(text, ReadOptions::default()).unwrap();
        assert!(log.ordered_by_line);
        assert_eq!(log.scans[0].stamp_s, LINE_PERIOD_S);
        assert_eq!(log.odometry[1].stamp_s, 3.0 * LINE_PERIOD_S);
    }

    #[test]
    fn malformed_lines_are_errors_naming_the_line() {
        let cases = [
            // truncated
            ("FLASER 3 1.0 2.0 3.0 0.5 0.25", "truncated"),
            // a wrong count: fewer ranges than claimed
            (
                "FLASER 30 1.0 2.0 3.0 0 0 0 0 0 0 1 h 1",
                "only 12 fields follow",
            ),
            // a wrong count: more fields than the type has
            (
                "FLASER 2 1.0 2.0 0 0 0 0 0 0 1 h 1 extra",
                "1 fields more than",
            ),
            // garbage
            (
                "FLASER 2 1.0 abc 0 0 0 0 0 0 1 h 1",
                "`abc` is not a number",
            ),
            ("FLASER x", "is not a count"),
            ("ODOM 1 2 NaN 0 0 0 1 h 1", "not a finite number"),
            // a huge beam count, refused before anything is allocated
            ("FLASER 99999999999 1", "more than 4096"),
            ("PARAM robot_front_laser_max -1 h 0", "bad laser maximum"),
        ];
        for (line, expected) in cases {
            let text = format!("# a log\n{line}\n");
            let e = parse(&text, ReadOptions::default()).unwrap_err();
            assert_eq!(e.line, 2, "{line}");
            assert!(e.to_string().contains(expected), "{line}: {e}");
        }
    }

    #[test]
    fn robotlaser1_states_its_angles_and_mount_and_takes_odometry_from_odom_lines() {
        // Laser 0.2 m ahead of the robot at (1, 2, 0); 3 beams from −0.5 rad, 0.5 rad apart.
        let text = "ODOM 0 0 0 0 0 0 1 h 1\n\
                    ROBOTLASER1 0 -0.5 1.0 0.5 20 0.01 0 3 1 2 3 0 1.2 2 0 1 2 0 0 0 0 0 0 1.5 h 1.5\n\
                    ODOM 1 0 0 0 0 0 2 h 2\n";
        let log = parse(text, ReadOptions::default()).unwrap();
        let s = &log.scans[0];
        assert_eq!(
            (s.angle_min_rad, s.angle_increment_rad, s.range_max_m),
            (-0.5, 0.5, 20.0)
        );
        assert!((s.mount.x_m - 0.2).abs() < 1e-12 && s.mount.y_m.abs() < 1e-12);
        assert_eq!((s.pose.x_m, s.pose.y_m), (1.0, 2.0));
        // Halfway between the ODOM lines.
        assert!((s.odom.x_m - 0.5).abs() < 1e-12);
        let bad =
            "ROBOTLASER1 0 -0.5 1.0 0.1 20 0.01 0 3 1 2 3 0 1.2 2 0 1 2 0 0 0 0 0 0 1.5 h 1.5";
        let e = parse(bad, ReadOptions::default()).unwrap_err();
        assert!(e.message.contains("do not span"), "{e}");
    }

    #[test]
    fn what_strata_writes_it_reads_back() {
        let ranges = [1.0_f32, f32::NAN, 2.5];
        let pose = Pose2D {
            x_m: 1.0,
            y_m: -2.0,
            theta_rad: 0.3,
        };
        let scan = WriteScan {
            stamp_s: 0.15,
            angle_min_rad: -2.0,
            angle_increment_rad: 0.01,
            range_max_m: 10.0,
            ranges_m: &ranges,
            mount: Pose2D {
                x_m: 0.1,
                ..Pose2D::default()
            },
            pose,
            odom: Pose2D::default(),
        };
        let odom = [
            (0.1, Pose2D::default()),
            (
                0.2,
                Pose2D {
                    x_m: 0.2,
                    ..Pose2D::default()
                },
            ),
        ];
        let text = write_log(&[("robot_id", "r1".into())], &odom, &[scan]);
        let log = parse(&text, ReadOptions::default()).unwrap();
        assert!(!log.ordered_by_line);
        assert_eq!(log.params["robot_id"], "r1");
        assert_eq!(log.odometry.len(), 2);
        let s = &log.scans[0];
        assert_eq!(s.ranges_m, vec![1.0, 10.0, 2.5]);
        assert!((s.angle_min_rad + 2.0).abs() < 1e-9);
        assert!((s.angle_increment_rad - 0.01).abs() < 1e-9);
        assert!((s.mount.x_m - 0.1).abs() < 1e-5);
        assert!((s.pose.theta_rad - 0.3).abs() < 1e-6);
        assert!((s.odom.x_m - 0.1).abs() < 1e-6);
        let l = log.to_log(true);
        assert_eq!(l.scans[0].stamp_ns, 150_000_000);
        assert_eq!(l.scans[0].truth, Some(s.pose));
    }
}
