//! The localization process: `odom` and `scan` in, `pose` (`map → base_link`) out at the
//! odometry's rate, on the static map the planner uses.
//!
//! [`Localizer`] (in `crate::localizer`) is the pure part; [`run`] wires it to iceoryx2.

use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;
use strata_core::grid::OccupancyGrid;
use strata_interfaces::catalogue::{INITIAL_POSE, LOCALIZATION_STATUS, ODOM, POSE, SCAN};
use strata_interfaces::check::Check;
use strata_interfaces::fields::EnumField;
use strata_interfaces::msg::{
    Header, LaserScan, LocalizationMethod, LocalizationState, LocalizationStatus, Odometry, Pose2D,
    PoseEstimate,
};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::{Executor, Flow, ProcessContext, Publisher, Wake};

use crate::ekf::{EkfConfig, EkfLines, MapLines};
use crate::field::LikelihoodField;
use crate::filter::Filter;
use crate::localizer::{Localizer, OdomSample, Resume, ScanOutcome, State, Status, StatusRules};
use crate::mcl::{Mcl, MclConfig, ScanView};

/// The localization method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Monte Carlo localization.
    #[default]
    Mcl,
    /// RoboX's line-based extended Kalman filter.
    EkfLines,
}

/// A straight edge of a polygon world: its two (x, y) ends, metres.
pub type Edge = ((f64, f64), (f64, f64));

/// A polygon world's straight edges, the segments `ekf_lines` matches.
pub type Edges = [Edge];

/// Where the robot starts, as the manifest says it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialPose {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading, radians.
    #[serde(default)]
    pub theta_rad: f64,
    /// Standard deviation of x and y, metres.
    #[serde(default = "default_sigma_xy")]
    pub sigma_xy_m: f64,
    /// Standard deviation of the heading, radians.
    #[serde(default = "default_sigma_theta")]
    pub sigma_theta_rad: f64,
}

fn default_sigma_xy() -> f64 {
    0.1
}

fn default_sigma_theta() -> f64 {
    0.1
}

fn default_resolution() -> f64 {
    0.05
}

fn default_seed() -> u64 {
    1
}

/// A localization process's configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The static map: any world or map file the planner reads (laser-marked obstacles are
    /// not part of it).
    pub map: PathBuf,
    /// The map's cell size when a polygon world is rasterised, metres.
    #[serde(default = "default_resolution")]
    pub resolution_m: f64,
    /// The method.
    #[serde(default)]
    pub method: Method,
    /// Where the robot starts; without it, the particles spread over the free space (global
    /// localization).
    #[serde(default)]
    pub initial_pose: Option<InitialPose>,
    /// The filter's random seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Monte Carlo localization's parameters (Nav2 AMCL's names).
    #[serde(default)]
    pub mcl: MclConfig,
    /// The line-based EKF's parameters.
    #[serde(default)]
    pub ekf_lines: EkfConfig,
}

impl Config {
    /// Checks the values (the map is checked when it is loaded).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return Err("resolution_m must be a positive number".into());
        }
        if let Some(p) = &self.initial_pose {
            let finite = [p.x_m, p.y_m, p.theta_rad].iter().all(|v| v.is_finite());
            let sigmas = [p.sigma_xy_m, p.sigma_theta_rad]
                .iter()
                .all(|v| v.is_finite() && *v >= 0.0);
            if !(finite && sigmas) {
                return Err("initial_pose must hold finite numbers and non-negative sigmas".into());
            }
        }
        self.mcl.validate().map_err(|e| format!("mcl.{e}"))?;
        self.ekf_lines
            .validate()
            .map_err(|e| format!("ekf_lines.{e}"))
    }
}

/// Parses and validates a localization process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(|c: &Config| c.validate())
}

/// The localizer for `config` on `map` (with its unknown cells marked, for a map_server
/// map), its initial pose set or its belief spread; `edges` are a polygon world's straight
/// edges, the segments `ekf_lines` matches (without them, the grid's faces). The error names
/// what is wrong with the map or the pose.
pub fn localizer(
    config: &Config,
    map: &OccupancyGrid,
    unknown: Option<&[bool]>,
    edges: Option<&Edges>,
) -> Result<Localizer, String> {
    let field = LikelihoodField::with_unknown(map, unknown, config.mcl.laser_likelihood_max_dist)
        .map_err(|e| e.to_string())?;
    let filter: Box<dyn Filter> = match config.method {
        Method::Mcl => Box::new(Mcl::new(config.mcl)?),
        Method::EkfLines => {
            let min = config.ekf_lines.min_length_m;
            let lines = match edges {
                Some(e) => MapLines::from_edges(e.iter().copied(), min),
                None => MapLines::from_grid(map, unknown, min),
            };
            Box::new(EkfLines::new(config.ekf_lines, lines)?)
        }
    };
    let mut localizer = Localizer::with_filter(filter, field, StatusRules::default(), config.seed);
    match config.initial_pose {
        Some(p) => localizer.set_pose(
            Pose2D {
                x_m: p.x_m,
                y_m: p.y_m,
                theta_rad: p.theta_rad,
            },
            p.sigma_xy_m,
            p.sigma_theta_rad,
        )?,
        None => localizer.start_global(),
    }
    Ok(localizer)
}

/// Runs the localization process with its checked `config` on the static `map` (and a polygon
/// world's `edges`, for `ekf_lines`) until SIGTERM.
pub fn run(
    ctx: ProcessContext,
    config: Config,
    map: OccupancyGrid,
    unknown: Option<Vec<bool>>,
    edges: Option<Vec<Edge>>,
) -> anyhow::Result<()> {
    let mount = ctx.robot().laser_mount;
    let mount = Pose2D {
        x_m: mount.x_m,
        y_m: mount.y_m,
        theta_rad: mount.theta_rad,
    };
    let mut localizer = localizer(&config, &map, unknown.as_deref(), edges.as_deref())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // A previous life of this process (killed, crashed) left its correction: carry on from it.
    let resume_path = ctx.state_dir.join(strata_runtime::state::LOCALIZATION_POSE);
    if let Some(r) = read_resume(&resume_path) {
        tracing::info!(
            x_m = r.pose.x_m,
            y_m = r.pose.y_m,
            "carrying on from the last correction"
        );
        localizer.resume(r);
    }
    let node = ctx.node()?;
    let mut tier = Tier {
        pose_pub: node.publisher(POSE)?,
        status_pub: node.publisher(LOCALIZATION_STATUS)?,
        method: config.method,
        mount,
        resume_path,
        state: State::Initializing,
        covered: false,
        poses_set: 0,
        poses_refused: 0,
        localizer,
    };
    let initial_poses = node.subscriber(INITIAL_POSE)?;
    tier.publish_status(&tier.localizer.status(0), 0);
    let odoms = node.subscriber(ODOM)?;
    let scans = node.subscriber(SCAN)?;
    let mut exec = Executor::new(&node, ctx.heartbeat_period())?;
    let in_odom = exec.add_input(&odoms, None);
    let in_scan = exec.add_input(&scans, None);
    let in_initial = exec.add_input(&initial_poses, None);
    exec.tick_every(Duration::from_secs(1));
    tracing::info!(
        width = map.width,
        height = map.height,
        free_cells = tier.localizer.field().free_cells(),
        global = config.initial_pose.is_none(),
        "localization ready"
    );
    exec.run(|wake| {
        match wake {
            Wake::Data(id) if id == in_odom => {
                let _ = odoms.for_each(|msg| match msg.check() {
                    Ok(()) => tier.on_odometry(msg),
                    Err(e) => node.reject(ODOM.name, &e),
                });
            }
            Wake::Data(id) if id == in_scan => {
                if let Some(scan) = scans.latest_checked(&node) {
                    tier.on_scan(&scan);
                }
            }
            Wake::Data(id) if id == in_initial => {
                while let Ok(Some(msg)) = initial_poses.receive() {
                    tier.on_initial_pose(&msg, node.clock().now_ns());
                }
            }
            Wake::Tick { now_ns } => {
                let status = tier.localizer.status(now_ns);
                if status.state != tier.state {
                    tracing::info!(
                        from = tier.state.name(),
                        to = status.state.name(),
                        "localization state"
                    );
                    tier.state = status.state;
                }
                tier.publish_status(&status, now_ns);
            }
            _ => {}
        }
        Flow::Continue
    })?;
    Ok(())
}

/// The localizer between the process's topics: what it publishes and what it has said.
struct Tier {
    localizer: Localizer,
    pose_pub: Publisher<PoseEstimate>,
    status_pub: Publisher<LocalizationStatus>,
    method: Method,
    /// The laser's mount on the robot.
    mount: Pose2D,
    /// Where the correction is kept for the next life.
    resume_path: PathBuf,
    /// The state last logged and published.
    state: State,
    /// Whether the laser was last seen covered.
    covered: bool,
    poses_set: u32,
    poses_refused: u32,
}

impl Tier {
    fn publish_status(&self, status: &Status, now_ns: u64) {
        let mut msg = status_message(status, self.method, now_ns);
        msg.poses_set = self.poses_set;
        msg.poses_refused = self.poses_refused;
        if let Err(e) = self.status_pub.publish(msg) {
            tracing::warn!(error = %e, "localization status not published");
        }
    }

    /// Odometry in: the last correction composed with it, out as `pose`.
    fn on_odometry(&mut self, msg: &Odometry) {
        let sample = OdomSample {
            stamp_ns: msg.header.stamp_ns,
            seq: msg.header.seq,
            pose: msg.pose,
            distance_m: msg.distance_m,
        };
        let Some(pose) = self.localizer.odometry(sample) else {
            return;
        };
        let out = PoseEstimate {
            header: Header {
                stamp_ns: msg.header.stamp_ns.max(1),
                seq: 0,
            },
            pose,
            covariance: covariance(&self.localizer),
        };
        if let Err(e) = self.pose_pub.publish(out) {
            tracing::warn!(error = %e, "pose not published");
        }
    }

    /// A scan in: the filter's update, the correction kept, and the state when it changes.
    fn on_scan(&mut self, scan: &LaserScan) {
        let Ok(ranges) = scan.ranges_m.as_slice() else {
            return;
        };
        let view = ScanView {
            ranges_m: ranges,
            angle_min_rad: f64::from(scan.angle_min_rad),
            angle_increment_rad: f64::from(scan.angle_increment_rad),
            range_min_m: f64::from(scan.range_min_m),
            range_max_m: f64::from(scan.range_max_m),
            mount: self.mount,
        };
        let outcome = self.localizer.scan(scan.header.stamp_ns, &view);
        // The correction for the next life, at every update.
        if let (ScanOutcome::Updated { .. }, Some(r)) = (outcome, self.localizer.to_resume()) {
            keep(&self.resume_path, &r);
        }
        let status = self.localizer.status(scan.header.stamp_ns);
        if status.covered != self.covered {
            self.covered = status.covered;
            tracing::info!(
                covered = self.covered,
                covered_scans = status.covered_scans,
                "laser covered: following the odometry"
            );
        }
        if status.state != self.state {
            tracing::info!(
                from = self.state.name(),
                to = status.state.name(),
                match_score = status.match_score,
                particles = status.particles,
                "localization state"
            );
            self.state = status.state;
            self.publish_status(&status, scan.header.stamp_ns);
        }
        if let ScanOutcome::Updated { injected, .. } = outcome {
            if injected > 0 {
                tracing::debug!(injected, "random particles injected");
            }
        }
    }

    /// An initial pose: taken (the particles start again around it) or refused, counted and
    /// said either way.
    fn on_initial_pose(&mut self, msg: &PoseEstimate, now_ns: u64) {
        let taken = msg.check().map_err(|e| e.to_string()).and_then(|()| {
            self.localizer
                .set_pose(msg.pose, msg.sigma_xy_m(), msg.sigma_theta_rad())
        });
        match taken {
            Ok(()) => {
                self.poses_set += 1;
                tracing::info!(
                    x_m = msg.pose.x_m,
                    y_m = msg.pose.y_m,
                    theta_rad = msg.pose.theta_rad,
                    "initial pose taken"
                );
            }
            Err(e) => {
                self.poses_refused += 1;
                tracing::warn!(error = %e, "initial pose refused");
            }
        }
        let status = self.localizer.status(now_ns);
        self.state = status.state;
        self.publish_status(&status, now_ns);
    }
}

/// Keeps the correction for the next life of the process.
fn keep(path: &std::path::Path, resume: &Resume) {
    let written = serde_json::to_vec(resume)
        .map_err(std::io::Error::other)
        .and_then(|bytes| strata_runtime::state::write_replace(path, &bytes));
    if let Err(e) = written {
        tracing::warn!(path = %path.display(), error = %e, "correction not kept");
    }
}

/// The correction a previous life kept, if any; an unreadable file is set aside and named.
fn read_resume(path: &std::path::Path) -> Option<Resume> {
    let bytes = std::fs::read(path).ok()?;
    match serde_json::from_slice::<Resume>(&bytes) {
        Ok(r)
            if [r.pose.x_m, r.pose.y_m, r.correction.x_m, r.correction.y_m]
                .iter()
                .all(|v| v.is_finite()) =>
        {
            Some(r)
        }
        _ => {
            let aside = strata_runtime::state::set_aside(path);
            tracing::warn!(path = %path.display(), aside = ?aside, "unreadable correction set aside");
            None
        }
    }
}

/// The filter's covariance, made exactly symmetric with non-negative variances (summing the
/// particles leaves rounding).
fn covariance(localizer: &Localizer) -> [f64; 9] {
    let Some(e) = localizer.estimate() else {
        return [0.0; 9];
    };
    let c = e.covariance;
    let mut out = [0.0; 9];
    for r in 0..3 {
        for k in 0..3 {
            out[r * 3 + k] = if r == k {
                c[r * 3 + k].max(0.0)
            } else {
                0.5 * (c[r * 3 + k] + c[k * 3 + r])
            };
        }
    }
    if out.iter().all(|v| v.is_finite()) {
        out
    } else {
        [0.0; 9]
    }
}

/// The status as the `localization_status` message.
pub fn status_message(status: &Status, method: Method, now_ns: u64) -> LocalizationStatus {
    let state = match status.state {
        State::Initializing => LocalizationState::Initializing,
        State::Localized => LocalizationState::Localized,
        State::Degraded => LocalizationState::Degraded,
        State::Lost => LocalizationState::Lost,
    };
    let (method, particles, features) = match method {
        Method::Mcl => (LocalizationMethod::Mcl, status.particles, 0),
        Method::EkfLines => (LocalizationMethod::EkfLines, 0, status.particles),
    };
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    LocalizationStatus {
        header: Header {
            stamp_ns: now_ns,
            seq: 0,
        },
        state: EnumField::new(state),
        method: EnumField::new(method),
        particles: u32::try_from(particles).unwrap_or(u32::MAX),
        matched_features: u32::try_from(features).unwrap_or(u32::MAX),
        poses_set: 0,
        poses_refused: 0,
        n_eff: finite(status.n_eff),
        match_score: finite(status.match_score),
        correction_age_s: if status.correction_age_s.is_finite() {
            status.correction_age_s
        } else {
            -1.0
        },
        map_to_odom: status.correction,
        odom_resets: status.odom_resets,
        bad_odometry: status.bad_odometry,
        bad_ranges: status.bad_ranges,
    }
}
