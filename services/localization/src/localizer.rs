//! The localizer: the filter between the odometry and the map. It keeps the `map → odom`
//! correction, composes it with every odometry sample into the map pose, updates the filter on
//! scans (with the odometry interpolated to the scan's stamp), notices an odometry reset (a
//! restarted motion control or driver counts from zero again) and says how sure it is.
//!
//! Pure: samples and stamps in, poses and status out.

use std::collections::VecDeque;

use rand::rngs::StdRng;
use rand::SeedableRng;
use strata_interfaces::msg::Pose2D;

use crate::field::LikelihoodField;
use crate::filter::Filter;
use crate::frames::{compose, correction};
use crate::mcl::{Beams, Estimate, Mcl, MclConfig, ScanView};
use crate::motion::OdometryDelta;
use crate::search::{self, Candidate, Lattice, Region};

/// How sure the localizer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Not localized yet (started, or given a new initial pose).
    Initializing,
    /// The estimate is one tight cluster and the scans fit the map there.
    Localized,
    /// It was localized, but the scans fit worse or no update came for a while.
    Degraded,
    /// The scans no longer fit: the pose is not to be trusted.
    Lost,
}

impl State {
    /// The state's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            State::Initializing => "initializing",
            State::Localized => "localized",
            State::Degraded => "degraded",
            State::Lost => "lost",
        }
    }
}

/// When the localizer calls itself localized, degraded or lost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusRules {
    /// A beam fits the map when its endpoint lies this near a wall, metres.
    pub match_distance_m: f64,
    /// Localized needs at least this share of the beams fitting…
    pub localized_match: f64,
    /// …the best cluster holding this share of the weight…
    pub localized_cluster: f64,
    /// …and its position standard deviation (√((σx² + σy²)/2)) at most this, metres.
    pub localized_sigma_m: f64,
    /// Below this share of fitting beams for `lost_updates` updates in a row: lost.
    pub lost_match: f64,
    /// Consecutive poor updates before lost.
    pub lost_updates: u32,
    /// No filter update for this long: degraded, nanoseconds of deployment time.
    pub stale_ns: u64,
    /// Lost: the particles spread over the free space within this distance of the last good
    /// pose first, metres (a robot carried off or slipping is most likely near it)…
    pub relocalize_radius_m: f64,
    /// …with this many particles (or `max_particles` if more)…
    pub relocalize_particles: usize,
    /// …for this long, then over the whole free space, deployment nanoseconds…
    pub relocalize_near_ns: u64,
    /// …spread again this often while still lost.
    pub relocalize_global_ns: u64,
    /// A search (global localization, or relocalizing) settles only after this many updates
    /// in a row that would call it localized…
    pub confirm_updates: u32,
    /// …with at least this share of the beams fitting.
    pub confirm_match: f64,
    /// Below this share of fitting beams a localized filter has dropped sharply: it must
    /// confirm its way back (as a search does), within `degraded_lost_updates` updates, or it
    /// is lost.
    pub degraded_match: f64,
    /// Updates after a sharp drop, not yet confirmed back, before the filter counts as lost.
    pub degraded_lost_updates: u32,
    /// With recovery on, a localized filter has also dropped when its match falls this far
    /// below its running mean (a kidnapping to a place that fits the old pose half-way, as a
    /// parallel aisle turned round does), and a standing robot's scan is weighed when it does.
    pub drop_match: f64,
    /// A search's answer is refused when a place distinct from it, found by correlative scan
    /// matching over the searched region, has at least this much larger a share of beams that
    /// fit and saw no wall on their way ([`crate::search::consistent_share`]; a look-alike aisle
    /// fits most of them, but some of its beams pass through a shelf).
    pub verify_margin: f64,
    /// A beam counts as having seen through a wall when the wall lies more than this short of
    /// its end, metres.
    pub see_through_m: f64,
    /// A search's spread has this share of its particles seeded round the best places of the
    /// region ([`crate::search::candidates`]); the rest stay uniform.
    pub seed_share: f64,
}

impl Default for StatusRules {
    fn default() -> Self {
        Self {
            match_distance_m: 0.1,
            localized_match: 0.5,
            localized_cluster: 0.6,
            localized_sigma_m: 0.25,
            lost_match: 0.25,
            lost_updates: 3,
            stale_ns: 2_000_000_000,
            relocalize_radius_m: 4.0,
            relocalize_particles: 5000,
            relocalize_near_ns: 5_000_000_000,
            relocalize_global_ns: 20_000_000_000,
            confirm_updates: 5,
            confirm_match: 0.7,
            degraded_match: 0.4,
            degraded_lost_updates: 10,
            drop_match: 0.2,
            verify_margin: 0.05,
            see_through_m: 0.2,
            seed_share: 0.5,
        }
    }
}

/// One odometry sample (`odom → base_link`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomSample {
    /// Its stamp, deployment nanoseconds.
    pub stamp_ns: u64,
    /// The publisher's sequence number.
    pub seq: u64,
    /// The pose in the odom frame.
    pub pose: Pose2D,
    /// Distance travelled since the odometry started, metres.
    pub distance_m: f64,
}

/// What a scan did to the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScanOutcome {
    /// No odometry yet, or no particles: nothing to do.
    NotReady,
    /// The robot moved too little since the last update (and the filter is settled).
    Skipped,
    /// The laser was covered ([`Beams::covered`]): the filter followed the odometry only.
    Covered,
    /// The filter updated.
    Updated {
        /// Beams weighed.
        beams: usize,
        /// Whether it resampled.
        resampled: bool,
        /// Random particles injected.
        injected: usize,
    },
}

/// The localizer's status, for `localization_status` and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// The state.
    pub state: State,
    /// Particles held.
    pub particles: usize,
    /// Effective sample size.
    pub n_eff: f64,
    /// Share of the last update's beams that fit the map at the estimate.
    pub match_score: f64,
    /// Deployment time since the last filter update, seconds (∞ before the first).
    pub correction_age_s: f64,
    /// The `map → odom` correction.
    pub correction: Pose2D,
    /// Odometry resets noticed.
    pub odom_resets: u64,
    /// Odometry samples ignored as not finite.
    pub bad_odometry: u64,
    /// Scan beams ignored as not finite.
    pub bad_ranges: u64,
    /// Times the particles were spread again because the robot was lost.
    pub relocalizations: u64,
    /// Scans that found the laser covered ([`Beams::covered`]).
    pub covered_scans: u64,
    /// Whether the last scan found it covered.
    pub covered: bool,
}

/// Where a lost localizer looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Search {
    /// Round the last good pose, since this deployment time.
    Near(u64),
    /// Over the whole free space, since this deployment time.
    Global(u64),
}

/// What a localizer leaves for the next life of its process: enough to carry on without a
/// jump when the odometry ran on meanwhile, and the map pose when it did not.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Resume {
    /// The `map → odom` correction.
    pub correction: Pose2D,
    /// The odometry's distance travelled when it was written, metres.
    pub odom_distance_m: f64,
    /// The map pose then.
    pub pose: Pose2D,
    /// The estimate's position standard deviation then, metres.
    pub sigma_xy_m: f64,
    /// Its heading standard deviation, radians.
    pub sigma_theta_rad: f64,
}

/// Odometry kept for interpolating to scan stamps.
const HISTORY: usize = 512;

/// The roughening of a searching filter (initializing or lost) whose robot stands, per
/// update: 2 cm and 1°, a tenth of the likelihood field's default σ_hit (0.2 m), so the cloud
/// can climb towards the best fit without blurring it.
const ROUGHEN_XY_M: f64 = 0.02;
/// Its heading part, radians.
const ROUGHEN_THETA_RAD: f64 = 0.0175;

/// The spread of particles seeded round a search's candidates: about a lattice step (0.1 m,
/// 5°), within the broadened search likelihood's reach.
const SEED_SIGMA_XY_M: f64 = 0.1;
/// Its heading part, radians.
const SEED_SIGMA_THETA_RAD: f64 = 0.08;
/// Of two places a scan cannot tell apart, a search takes the one nearer the prior (the last
/// good pose carried on by the odometry since) when it is nearer by more than this, metres
/// (a heading difference counted at [`HEADING_WEIGHT_M_PER_RAD`]).
pub const TIE_NEARER_M: f64 = 1.0;
/// How a heading difference counts in that nearness, metres per radian.
const HEADING_WEIGHT_M_PER_RAD: f64 = 1.0;
/// How far apart two poses are for [`TIE_NEARER_M`], metres: the distance plus the heading
/// difference at [`HEADING_WEIGHT_M_PER_RAD`] (a half turn weighs as much as π metres: a
/// corridor's mirror image at the same place faces the other way).
fn apart(a: Pose2D, b: Pose2D) -> f64 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
        + HEADING_WEIGHT_M_PER_RAD
            * strata_core::pose_history::wrap_angle(a.theta_rad - b.theta_rad).abs()
}
/// Scans beyond a confirmation that a lost localizer whose laser was covered waits for the
/// odometry's belief to fit again before it searches.
const COVER_GRACE: u32 = 5;
/// A laser covered this long leaves the localizer lost (the robot holds), deployment
/// nanoseconds.
const COVER_LOST_NS: u64 = 5_000_000_000;

/// The localizer on one map.
#[derive(Debug)]
pub struct Localizer {
    filter: Box<dyn Filter>,
    field: LikelihoodField,
    rules: StatusRules,
    rng: StdRng,
    correction: Pose2D,
    odom_ref: Option<Pose2D>,
    history: VecDeque<OdomSample>,
    last: Option<OdomSample>,
    state: State,
    estimate: Option<Estimate>,
    match_score: f64,
    poor_updates: u32,
    last_update_ns: Option<u64>,
    /// A previous life's state, applied at the first odometry sample.
    resume: Option<Resume>,
    odom_resets: u64,
    bad_odometry: u64,
    bad_ranges: u64,
    /// The estimate at the last localized update.
    last_good: Option<Pose2D>,
    /// The `map → odom` correction then: composed with the odometry since, where the robot
    /// should be now if nothing carried it off ([`Localizer::prior`]).
    good_correction: Option<Pose2D>,
    /// Scans that found the laser covered.
    covered_scans: u64,
    /// Since when the laser has been covered, deployment nanoseconds (`None`: the last scan
    /// was not covered).
    covered_since_ns: Option<u64>,
    /// Scans a lost localizer still waits, after its laser was covered, for the odometry's
    /// belief to fit again before it searches.
    search_grace: u32,
    /// Where it looks while lost.
    search: Option<Search>,
    relocalizations: u64,
    /// Whether the particles come from a search (global or relocalizing) that has not
    /// settled yet, and its clear updates in a row.
    confirming: bool,
    confirmed: u32,
    /// Updates since a sharp drop, not yet confirmed back.
    degraded_updates: u32,
    /// The running mean of the match while localized (`None` before, and after a drop).
    match_mean: Option<f64>,
    /// A spread waiting for the next scan to seed it round that scan's best places.
    pending_seed: Option<Region>,
    lattice: Lattice,
}

impl Localizer {
    /// A localizer on `field` with no particles yet: give it [`Localizer::set_pose`] or
    /// [`Localizer::start_global`].
    pub fn new(
        config: MclConfig,
        field: LikelihoodField,
        rules: StatusRules,
        seed: u64,
    ) -> Result<Self, String> {
        Ok(Self::with_filter(
            Box::new(Mcl::new(config)?),
            field,
            rules,
            seed,
        ))
    }

    /// A localizer driving `filter` (either method) on `field`, with no belief yet.
    pub fn with_filter(
        filter: Box<dyn Filter>,
        field: LikelihoodField,
        rules: StatusRules,
        seed: u64,
    ) -> Self {
        Self {
            filter,
            field,
            rules,
            rng: StdRng::seed_from_u64(seed),
            correction: Pose2D::default(),
            odom_ref: None,
            history: VecDeque::with_capacity(HISTORY),
            last: None,
            state: State::Initializing,
            estimate: None,
            match_score: 0.0,
            poor_updates: 0,
            last_update_ns: None,
            resume: None,
            odom_resets: 0,
            bad_odometry: 0,
            bad_ranges: 0,
            last_good: None,
            good_correction: None,
            covered_scans: 0,
            covered_since_ns: None,
            search_grace: 0,
            search: None,
            relocalizations: 0,
            confirming: false,
            confirmed: 0,
            degraded_updates: 0,
            match_mean: None,
            pending_seed: None,
            lattice: Lattice::default(),
        }
    }

    /// The map's field.
    pub fn field(&self) -> &LikelihoodField {
        &self.field
    }

    /// Checks an initial pose: on the map and in a free cell; the error names the nearest
    /// free cell.
    pub fn check_pose(&self, pose: Pose2D) -> Result<(), String> {
        if !(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.theta_rad.is_finite()) {
            return Err("the initial pose must hold finite numbers".into());
        }
        if self.field.is_free(pose.x_m, pose.y_m) {
            return Ok(());
        }
        let (x, y) = self.field.nearest_free(pose.x_m, pose.y_m);
        let (x0, y0, x1, y1) = self.field.bounds();
        let where_ = if pose.x_m < x0 || pose.y_m < y0 || pose.x_m >= x1 || pose.y_m >= y1 {
            "off the map"
        } else {
            "inside an obstacle"
        };
        Err(format!(
            "the initial pose ({:.2}, {:.2}) is {where_}; the nearest free cell is at ({x:.2}, {y:.2})",
            pose.x_m, pose.y_m
        ))
    }

    /// Particles around `pose` (refused off the map or in an obstacle); the state starts again
    /// at `initializing`.
    pub fn set_pose(
        &mut self,
        pose: Pose2D,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
    ) -> Result<(), String> {
        self.check_pose(pose)?;
        // A pose given now outranks what a previous life kept.
        self.resume = None;
        self.filter
            .init_pose(pose, sigma_xy_m, sigma_theta_rad, &mut self.rng);
        self.restart(pose);
        Ok(())
    }

    /// Carries on from a previous life of the process: at the first odometry sample, the pose
    /// is the old correction composed with it (the same odometry ran on: its distance did not
    /// shrink) or the old map pose (the odometry restarted too), and the particles are drawn
    /// around it. The state is `initializing` until the scans confirm it.
    pub fn resume(&mut self, resume: Resume) {
        self.resume = Some(resume);
        self.state = State::Initializing;
    }

    /// What the next life needs to carry on ([`Localizer::resume`]); `None` before an estimate.
    pub fn to_resume(&self) -> Option<Resume> {
        let (e, last) = (self.estimate.as_ref()?, self.last?);
        Some(Resume {
            correction: self.correction,
            odom_distance_m: last.distance_m,
            pose: compose(self.correction, last.pose),
            sigma_xy_m: (0.5 * (e.covariance[0] + e.covariance[4])).max(0.0).sqrt(),
            sigma_theta_rad: e.covariance[8].max(0.0).sqrt(),
        })
    }

    /// Particles over the whole free space (global localization).
    pub fn start_global(&mut self) {
        self.filter.init_global(&self.field, &mut self.rng);
        self.pending_seed = Some(Region::Everywhere);
        self.search = None;
        self.confirming = true;
        self.confirmed = 0;
        self.filter.set_searching(true);
        self.state = State::Initializing;
        self.estimate = None;
        self.odom_ref = self.last.map(|s| s.pose);
        self.poor_updates = 0;
    }

    fn restart(&mut self, pose: Pose2D) {
        self.state = State::Initializing;
        self.search = None;
        self.pending_seed = None;
        self.confirming = false;
        self.filter.set_searching(false);
        self.poor_updates = 0;
        self.estimate = self.filter.estimate();
        // The pose holds from now: the odometry so far maps onto it.
        if let Some(s) = self.last {
            self.correction = correction(pose, s.pose);
            self.odom_ref = Some(s.pose);
        } else {
            self.correction = pose;
        }
        // A pose given now is the prior a later search starts from, not one from before it.
        self.good_correction = Some(self.correction);
        self.last_good = Some(pose);
    }

    /// One odometry sample: the map pose it gives (`None` while the localizer has no estimate
    /// or the sample is not finite).
    pub fn odometry(&mut self, s: OdomSample) -> Option<Pose2D> {
        let finite = s.pose.x_m.is_finite()
            && s.pose.y_m.is_finite()
            && s.pose.theta_rad.is_finite()
            && s.distance_m.is_finite();
        if !finite {
            self.bad_odometry += 1;
            return None;
        }
        if let Some(r) = self.resume.take() {
            // The same odometry ran on: the pose is exact up to the filter's own spread. It
            // restarted too: the robot may have moved since the pose was kept, so the
            // particles spread wider.
            let (pose, sigma_xy, sigma_theta) = if s.distance_m + 1e-9 >= r.odom_distance_m {
                (compose(r.correction, s.pose), 0.05, 0.05)
            } else {
                (r.pose, 0.3, 0.2)
            };
            self.filter.init_pose(
                pose,
                r.sigma_xy_m.max(sigma_xy),
                r.sigma_theta_rad.max(sigma_theta),
                &mut self.rng,
            );
            self.last = Some(s);
            self.restart(pose);
            self.history.clear();
            self.history.push_back(s);
            return Some(compose(self.correction, s.pose));
        }
        if let Some(last) = self.last {
            // A restarted odometry counts from zero again: a new sequence or a shorter
            // distance. The map pose holds across it.
            if s.seq < last.seq || s.distance_m + 1e-9 < last.distance_m {
                self.odom_resets += 1;
                if let Some(r) = self.odom_ref {
                    let d = OdometryDelta::between(r, last.pose);
                    self.filter.predict(&d, &mut self.rng);
                }
                let map = compose(self.correction, last.pose);
                self.correction = correction(map, s.pose);
                self.odom_ref = Some(s.pose);
                self.history.clear();
            } else if s.stamp_ns < last.stamp_ns {
                // Out of order: not kept for interpolation.
                self.last = Some(last);
                return self
                    .has_estimate()
                    .then(|| compose(self.correction, s.pose));
            }
        } else if self.odom_ref.is_none() {
            self.odom_ref = Some(s.pose);
            if self.estimate.is_some() {
                // A pose set before any odometry came: the first sample maps onto it.
                self.correction = correction(self.correction, s.pose);
            }
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(s);
        self.last = Some(s);
        self.has_estimate()
            .then(|| compose(self.correction, s.pose))
    }

    fn has_estimate(&self) -> bool {
        self.estimate.is_some()
    }

    /// The odometry pose at `stamp_ns`, interpolated between the samples around it.
    pub fn odom_at(&self, stamp_ns: u64) -> Option<Pose2D> {
        let h = &self.history;
        let last = h.back()?;
        if stamp_ns >= last.stamp_ns {
            return Some(last.pose);
        }
        let i = h.partition_point(|s| s.stamp_ns <= stamp_ns);
        if i == 0 {
            return Some(h[0].pose);
        }
        let (a, b) = (h[i - 1], h[i]);
        let span = (b.stamp_ns - a.stamp_ns) as f64;
        let t = if span > 0.0 {
            (stamp_ns - a.stamp_ns) as f64 / span
        } else {
            1.0
        };
        Some(strata_core::pose_history::lerp(a.pose, b.pose, t))
    }

    /// The map pose at `stamp_ns` (a scan's), from the odometry then and the current correction.
    pub fn pose_at(&self, stamp_ns: u64) -> Option<Pose2D> {
        let o = self.odom_at(stamp_ns)?;
        self.has_estimate().then(|| compose(self.correction, o))
    }

    /// One scan stamped `stamp_ns`: a filter update when the robot moved enough since the
    /// last one, or always while initializing, degraded or lost (a standing robot must still
    /// find itself).
    pub fn scan(&mut self, stamp_ns: u64, scan: &ScanView<'_>) -> ScanOutcome {
        let Some(odom) = self.odom_at(stamp_ns) else {
            return ScanOutcome::NotReady;
        };
        // A Gaussian filter that lost its belief waits for the search's seed.
        if !self.filter.ready() && self.pending_seed.is_none() {
            return ScanOutcome::NotReady;
        }
        let reference = self.odom_ref.unwrap_or(odom);
        let delta = OdometryDelta::between(reference, odom);
        let settled = self.state == State::Localized;
        // A standing robot's filter updates at half the staleness bound, so that its status
        // never reads stale (degraded) while all is well.
        let recent = self
            .last_update_ns
            .is_some_and(|t| stamp_ns.saturating_sub(t) < self.rules.stale_ns / 2);
        let beams = Beams::select(scan, self.filter.max_beams());
        if beams.covered() {
            self.hold_on_odometry(stamp_ns, &delta, odom);
            return ScanOutcome::Covered;
        }
        self.covered_since_ns = None;
        // A settled filter skips updates while the robot stands, but still checks that the
        // scan fits where it believes the robot is (as well as `localized` asks): a robot
        // carried off standing still is noticed at the next scan, not once the correction
        // grows stale.
        if settled && !self.filter.moved_enough(&delta) && recent {
            let share = self.match_share(&beams, compose(self.correction, odom));
            if share >= self.rules.localized_match && !self.fell(share) {
                return ScanOutcome::Skipped;
            }
        }
        self.bad_ranges += beams.non_finite as u64;
        self.filter.predict(&delta, &mut self.rng);
        let searching = matches!(self.state, State::Initializing | State::Lost);
        if searching && !self.filter.moved_enough(&delta) {
            self.filter
                .roughen(ROUGHEN_XY_M, ROUGHEN_THETA_RAD, &mut self.rng);
        }
        self.odom_ref = Some(odom);
        if let Some(region) = self.pending_seed.take() {
            let found = search::candidates(&self.field, &beams.endpoints, region, &self.lattice);
            self.seed(&found);
            if !self.filter.ready() {
                // Nothing found (no beams): the next scan searches again.
                self.pending_seed = Some(region);
                return ScanOutcome::NotReady;
            }
        }
        let report = self.filter.update(&self.field, &beams, scan, &mut self.rng);
        self.last_update_ns = Some(stamp_ns);
        let Some(estimate) = self.filter.estimate() else {
            return ScanOutcome::NotReady;
        };
        self.correction = correction(estimate.pose, odom);
        self.estimate = Some(estimate);
        self.match_score = self.match_share(&beams, estimate.pose);
        self.assess(&estimate, &beams);
        self.search_if_lost(stamp_ns);
        if let Some(held) = self.held_correction() {
            self.correction = held;
        }
        ScanOutcome::Updated {
            beams: report.beams,
            resampled: report.resampled,
            injected: report.injected,
        }
    }

    /// A covered laser: the filter follows the odometry (a robot a person walked into stands
    /// where it stood, and its odometry is exact while it stands) and the state is
    /// `degraded`, `lost` once covered for [`COVER_LOST_NS`] (so that the robot holds); no
    /// search spreads the particles while nothing can be seen. Once the laser sees again, the
    /// odometry's belief must confirm (and be verified) as a search's answer would; a lost
    /// localizer gives it [`COVER_GRACE`] scans beyond a confirmation before it searches.
    fn hold_on_odometry(&mut self, stamp_ns: u64, delta: &OdometryDelta, odom: Pose2D) {
        let r = self.rules;
        self.covered_scans += 1;
        let since = *self.covered_since_ns.get_or_insert(stamp_ns);
        self.filter.predict(delta, &mut self.rng);
        self.odom_ref = Some(odom);
        self.search_grace = r.confirm_updates + COVER_GRACE;
        if self.state == State::Localized {
            self.confirming = true;
            self.confirmed = 0;
            self.match_mean = None;
        }
        self.state = match self.state {
            State::Initializing => State::Initializing,
            State::Lost => State::Lost,
            _ if stamp_ns.saturating_sub(since) >= COVER_LOST_NS => State::Lost,
            _ => State::Degraded,
        };
    }

    /// Where the robot should be now if nothing carried it off: the correction of the last
    /// localized update composed with the odometry since (before any: `None`).
    fn prior(&self) -> Option<Pose2D> {
        match (self.good_correction, self.last) {
            (Some(c), Some(s)) => Some(compose(c, s.pose)),
            _ => self.last_good,
        }
    }

    /// The correction `pose` keeps while the filter's belief is unsettled (lost, or a search
    /// or a sharp drop not yet confirmed and verified) and lies more than [`TIE_NEARER_M`]
    /// from the prior: the last good one, so that the published pose is the last good pose
    /// carried on by the odometry (dead reckoning) until the filter's new place is confirmed,
    /// not the best cluster of particles spread to search or injected by augmented MCL, which
    /// can jump to any place the scan fits (a symmetric corridor's mirror image). `None` (the
    /// filter's own correction) otherwise, small corrections included, and when there is no
    /// good pose to hold (a global localization from the start).
    fn held_correction(&self) -> Option<Pose2D> {
        let unsettled = self.state == State::Lost || self.confirming;
        let (good, prior, estimate) = (self.good_correction?, self.prior()?, self.estimate?);
        (unsettled && apart(estimate.pose, prior) > TIE_NEARER_M).then_some(good)
    }

    /// Localized: the pose is remembered as the last good one. Lost (and recovery on): the
    /// particles spread round the last good pose, then over the whole free space (again every
    /// `relocalize_global_ns` while still lost); the state stays `lost` until the scans fit.
    fn search_if_lost(&mut self, now_ns: u64) {
        let r = self.rules;
        match self.state {
            State::Localized => {
                self.last_good = self.estimate.map(|e| e.pose);
                self.good_correction = Some(self.correction);
                self.search = None;
                self.search_grace = 0;
                return;
            }
            State::Lost if self.search_grace > 0 && self.search.is_none() => {
                self.search_grace -= 1;
                return;
            }
            State::Lost if self.recovers() => {}
            State::Lost | State::Initializing | State::Degraded => return,
        }
        let next = match (self.search, self.prior()) {
            (None, Some(good)) => {
                self.filter.init_near(
                    good,
                    r.relocalize_radius_m,
                    r.relocalize_particles,
                    &self.field,
                    &mut self.rng,
                );
                self.pending_seed = Some(Region::Near {
                    centre: good,
                    radius_m: r.relocalize_radius_m,
                });
                Search::Near(now_ns)
            }
            (Some(Search::Near(t)), _) if now_ns.saturating_sub(t) >= r.relocalize_near_ns => {
                self.filter.init_global(&self.field, &mut self.rng);
                self.pending_seed = Some(Region::Everywhere);
                Search::Global(now_ns)
            }
            (Some(Search::Global(t)), _) if now_ns.saturating_sub(t) >= r.relocalize_global_ns => {
                self.filter.init_global(&self.field, &mut self.rng);
                self.pending_seed = Some(Region::Everywhere);
                Search::Global(now_ns)
            }
            (None, None) => {
                self.filter.init_global(&self.field, &mut self.rng);
                self.pending_seed = Some(Region::Everywhere);
                Search::Global(now_ns)
            }
            (Some(search), _) => {
                self.search = Some(search);
                return;
            }
        };
        self.search = Some(next);
        self.relocalizations += 1;
        self.confirming = true;
        self.confirmed = 0;
        self.filter.set_searching(true);
    }

    /// Whether the filter may spread its particles again by itself: not with AMCL's recovery
    /// off (`recovery_alpha_slow` and `_fast` both 0), as the sparse real logs need (there a
    /// search on a building-sized map takes the estimate away from a filter that would have
    /// come back by itself: Örebro 18.5 m RMSE against 0.137 m).
    fn recovers(&self) -> bool {
        self.filter.recovers()
    }

    fn match_share(&self, beams: &Beams, pose: Pose2D) -> f64 {
        if beams.endpoints.is_empty() {
            return 0.0;
        }
        let (s, c) = pose.theta_rad.sin_cos();
        let fit = beams
            .endpoints
            .iter()
            .filter(|&&(bx, by)| {
                self.field
                    .distance(pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by)
                    <= self.rules.match_distance_m
            })
            .count();
        fit as f64 / beams.endpoints.len() as f64
    }

    /// Seeds `seed_share` of the particles round `found` (a search's best places).
    fn seed(&mut self, found: &[Candidate]) {
        self.filter.seed(
            found,
            self.rules.seed_share,
            SEED_SIGMA_XY_M,
            SEED_SIGMA_THETA_RAD,
            &mut self.rng,
        );
    }

    /// The region a search's answer is checked over: round the last good pose while the
    /// search (or a sharp drop) is still near it, else the whole free space.
    fn searched_region(&self) -> Region {
        match (self.search, self.prior()) {
            (Some(Search::Near(_)) | None, Some(centre)) => Region::Near {
                centre,
                radius_m: self.rules.relocalize_radius_m,
            },
            _ => Region::Everywhere,
        }
    }

    /// Whether a search's answer `pose` holds against the best places of the searched region
    /// for `beams`: none distinct from it has `verify_margin` more of its beams consistent
    /// with the map, and none about as consistent (within the margin) lies nearer the prior
    /// ([`Localizer::prior`]) by more than [`TIE_NEARER_M`]. When one does, the
    /// particles are drawn round it (the most consistent, else the nearest; a relocalization)
    /// and the search goes on there.
    fn verify(&mut self, pose: Pose2D, beams: &Beams) -> bool {
        let found = search::candidates(
            &self.field,
            &beams.endpoints,
            self.searched_region(),
            &self.lattice,
        );
        let consistent = |p: Pose2D| {
            search::consistent_share(
                &self.field,
                beams,
                p,
                self.rules.match_distance_m,
                self.rules.see_through_m,
            )
        };
        let here = consistent(pose);
        let others: Vec<(f64, Pose2D)> = found
            .iter()
            .filter(|c| search::distinct(c.pose, pose, &self.lattice))
            .map(|c| (consistent(c.pose), c.pose))
            .collect();
        let margin = self.rules.verify_margin;
        let best = others
            .iter()
            .copied()
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .filter(|&(share, _)| share >= here + margin);
        // Of places the scan cannot tell apart (a symmetric corridor and its mirror image),
        // a search takes the one nearest the prior: a robot lost standing, or carried off, is
        // most likely still near where the odometry says it went.
        let nearer = self.prior().and_then(|good| {
            let from_good = |p: Pose2D| apart(p, good);
            others
                .iter()
                .copied()
                .filter(|&(share, _)| share > here - margin)
                .min_by(|a, b| from_good(a.1).total_cmp(&from_good(b.1)))
                .filter(|&(_, p)| from_good(p) + TIE_NEARER_M < from_good(pose))
        });
        match best.or(nearer) {
            Some((_, better)) => {
                self.filter
                    .init_pose(better, SEED_SIGMA_XY_M, SEED_SIGMA_THETA_RAD, &mut self.rng);
                self.relocalizations += 1;
                false
            }
            None => true,
        }
    }

    /// Whether the match `share` of a localized filter fell `drop_match` below its running
    /// mean (recovery on only).
    fn fell(&self, share: f64) -> bool {
        self.recovers()
            && self
                .match_mean
                .is_some_and(|m| share < m - self.rules.drop_match)
    }

    fn assess(&mut self, e: &Estimate, beams: &Beams) {
        let no_beams = beams.endpoints.is_empty();
        let r = self.rules;
        let sigma = (0.5 * (e.covariance[0] + e.covariance[4])).max(0.0).sqrt();
        let mut good = !no_beams
            && self.match_score >= r.localized_match
            && e.cluster_weight >= r.localized_cluster
            && sigma <= r.localized_sigma_m;
        // A drop from localized (a kidnapping, a slip) must be confirmed away too: the filter
        // may settle on a look-alike place nearby without ever being lost. With recovery on,
        // any drop; with it off (sparse real logs, whose match hovers), only a sharp one.
        let dropped = self.match_score < r.degraded_match
            || (!good && self.recovers())
            || self.fell(self.match_score);
        if self.state == State::Localized && dropped {
            self.confirming = true;
            self.confirmed = 0;
            self.match_mean = None;
        }
        // A search (global, or a lost robot's) settles on one hypothesis only after it fit
        // clearly, several updates in a row: one lucky update must not make a look-alike place
        // the robot's pose.
        if self.confirming {
            let clear = good && self.match_score >= r.confirm_match;
            self.confirmed = if clear { self.confirmed + 1 } else { 0 };
            good = self.confirmed >= r.confirm_updates;
            if good && !self.verify(e.pose, beams) {
                good = false;
                self.confirmed = 0;
            }
            if good {
                self.confirming = false;
                self.filter.set_searching(false);
            }
        }
        let poor = no_beams || self.match_score < r.lost_match;
        self.poor_updates = if poor { self.poor_updates + 1 } else { 0 };
        // Dropped sharply and not back within a second: the filter did not recover by itself
        // (a kidnapping to a place that fits a little everywhere); lost, so that it searches.
        // Counted from the sharp drop until the filter confirms its way back, whatever the
        // match does meanwhile (hovering about the threshold must not keep it degraded).
        let unconfirmed = !good && self.confirming && self.state != State::Initializing;
        self.degraded_updates = if unconfirmed {
            self.degraded_updates + 1
        } else {
            0
        };
        if self.recovers() && self.degraded_updates >= r.degraded_lost_updates {
            self.poor_updates = self.poor_updates.max(r.lost_updates);
        }
        self.state = match (self.state, good) {
            (_, true) => State::Localized,
            // Nothing usable at all, whatever the state: lost.
            (_, false) if no_beams && self.poor_updates >= r.lost_updates => State::Lost,
            (State::Initializing, false) => State::Initializing,
            (_, false) if self.poor_updates >= r.lost_updates => State::Lost,
            (State::Lost, false) => State::Lost,
            (_, false) => State::Degraded,
        };
        if self.state == State::Localized {
            let m = self.match_score;
            self.match_mean = Some(self.match_mean.map_or(m, |mean| 0.8 * mean + 0.2 * m));
        }
    }

    /// The status at deployment time `now_ns` (a localized filter with no update for a while
    /// reads as degraded).
    pub fn status(&self, now_ns: u64) -> Status {
        let age_ns = self.last_update_ns.map(|t| now_ns.saturating_sub(t));
        let mut state = self.state;
        if state == State::Localized && age_ns.is_some_and(|a| a > self.rules.stale_ns) {
            state = State::Degraded;
        }
        Status {
            state,
            particles: self.filter.size(),
            n_eff: self.filter.n_eff(),
            match_score: self.match_score,
            correction_age_s: age_ns.map_or(f64::INFINITY, |a| a as f64 * 1e-9),
            correction: self.correction,
            odom_resets: self.odom_resets,
            bad_odometry: self.bad_odometry,
            bad_ranges: self.bad_ranges,
            relocalizations: self.relocalizations,
            covered_scans: self.covered_scans,
            covered: self.covered_since_ns.is_some(),
        }
    }

    /// The filter's latest estimate.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimate.as_ref()
    }

    /// The filter's particles.
    pub fn particles(&self) -> &[crate::mcl::Particle] {
        self.filter.particles()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_core::grid::OccupancyGrid;
    use strata_interfaces::msg::Point2D;

    /// A 4 × 3 m room of 0.1 m cells, walls one cell thick, a 1 m block in its middle.
    fn localizer() -> Localizer {
        let (w, h) = (40, 30);
        let blocked = (0..w * h)
            .map(|i| {
                let (c, r) = (i % w, i / w);
                c == 0
                    || r == 0
                    || c == w - 1
                    || r == h - 1
                    || ((15..25).contains(&c) && (10..20).contains(&r))
            })
            .collect();
        let grid = OccupancyGrid {
            origin: Point2D { x_m: 0.0, y_m: 0.0 },
            width: w,
            height: h,
            resolution_m: 0.1,
            blocked,
        };
        let field = LikelihoodField::new(&grid, 2.0).unwrap();
        Localizer::new(MclConfig::default(), field, StatusRules::default(), 1).unwrap()
    }

    fn pose(x: f64, y: f64, t: f64) -> Pose2D {
        Pose2D {
            x_m: x,
            y_m: y,
            theta_rad: t,
        }
    }

    fn sample(stamp_s: f64, seq: u64, p: Pose2D, distance_m: f64) -> OdomSample {
        OdomSample {
            stamp_ns: (stamp_s * 1e9) as u64,
            seq,
            pose: p,
            distance_m,
        }
    }

    #[test]
    fn an_initial_pose_off_the_map_or_in_an_obstacle_is_refused_with_the_nearest_free_cell() {
        let mut l = localizer();
        let e = l.set_pose(pose(2.0, 1.1, 0.0), 0.1, 0.1).unwrap_err();
        // The block spans x 1.5–2.5, y 1.0–2.0: from (2.0, 1.1) the nearest free cell is the
        // one below it, centred at (1.95, 0.95) or (2.05, 0.95).
        assert!(e.contains("inside an obstacle"), "{e}");
        assert!(
            e.contains("nearest free cell is at (1.95, 0.95)") || e.contains("(2.05, 0.95)"),
            "{e}"
        );
        let e = l.set_pose(pose(9.0, 1.02, 0.0), 0.1, 0.1).unwrap_err();
        assert!(
            e.contains("off the map") && e.contains("(3.85, 1.05)"),
            "{e}"
        );
        assert!(l.set_pose(pose(f64::NAN, 1.0, 0.0), 0.1, 0.1).is_err());
        assert!(l.set_pose(pose(0.5, 0.5, 0.0), 0.1, 0.1).is_ok());
    }

    #[test]
    fn the_map_pose_follows_the_odometry_under_the_correction_and_holds_across_a_reset() {
        let mut l = localizer();
        l.set_pose(pose(1.0, 1.0, 0.0), 0.0, 0.0).unwrap();
        // Odometry starts at its own origin: the first sample maps onto the initial pose.
        let p = l
            .odometry(sample(0.0, 0, pose(0.0, 0.0, 0.0), 0.0))
            .unwrap();
        assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 1.0).abs() < 1e-12);
        let p = l
            .odometry(sample(1.0, 1, pose(0.5, 0.0, 0.0), 0.5))
            .unwrap();
        assert!((p.x_m - 1.5).abs() < 1e-12);
        // Half-way between the two samples: odometry (0.25, 0), map (1.25, 1).
        let mid = l.pose_at(500_000_000).unwrap();
        assert!((mid.x_m - 1.25).abs() < 1e-12 && (mid.y_m - 1.0).abs() < 1e-12);
        // A restarted motion control counts from zero: the map pose stays at (1.5, 1), and
        // later motion adds to it.
        let p = l
            .odometry(sample(1.1, 0, pose(0.0, 0.0, 0.0), 0.0))
            .unwrap();
        assert!(
            (p.x_m - 1.5).abs() < 1e-12 && (p.y_m - 1.0).abs() < 1e-12,
            "{p:?}"
        );
        let p = l
            .odometry(sample(1.2, 1, pose(0.2, 0.0, 0.0), 0.2))
            .unwrap();
        assert!((p.x_m - 1.7).abs() < 1e-12, "{p:?}");
        let s = l.status(1_200_000_000);
        assert_eq!((s.odom_resets, s.state), (1, State::Initializing));
        // Not finite: ignored and counted.
        assert!(l
            .odometry(sample(1.3, 2, pose(f64::NAN, 0.0, 0.0), 0.3))
            .is_none());
        assert_eq!(l.status(0).bad_odometry, 1);
    }

    #[test]
    fn a_restarted_localizer_carries_on_from_the_odometry_or_from_its_last_pose() {
        let mut l = localizer();
        l.set_pose(pose(1.0, 1.0, 0.0), 0.0, 0.0).unwrap();
        l.odometry(sample(0.0, 0, pose(0.0, 0.0, 0.0), 0.0));
        l.odometry(sample(1.0, 1, pose(0.5, 0.0, 0.0), 0.5));
        let saved = l.to_resume().unwrap();
        assert!((saved.pose.x_m - 1.5).abs() < 1e-12);
        // The same odometry ran on to (0.8, 0): the new life puts the robot at (1.8, 1).
        let mut next = localizer();
        next.resume(saved);
        let p = next
            .odometry(sample(2.0, 5, pose(0.8, 0.0, 0.0), 0.8))
            .unwrap();
        assert!(
            (p.x_m - 1.8).abs() < 1e-12 && (p.y_m - 1.0).abs() < 1e-12,
            "{p:?}"
        );
        assert_eq!(next.status(0).state, State::Initializing);
        // The odometry restarted as well: the last map pose holds.
        let mut other = localizer();
        other.resume(saved);
        let p = other
            .odometry(sample(2.0, 0, pose(0.0, 0.0, 0.0), 0.0))
            .unwrap();
        assert!((p.x_m - 1.5).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn a_localizer_that_gets_only_bad_ranges_goes_lost() {
        let mut l = localizer();
        l.set_pose(pose(0.5, 0.5, 0.0), 0.05, 0.05).unwrap();
        l.odometry(sample(0.0, 0, pose(0.0, 0.0, 0.0), 0.0));
        let ranges = vec![f32::NAN; 90];
        let view = ScanView {
            ranges_m: &ranges,
            angle_min_rad: -std::f64::consts::PI,
            angle_increment_rad: std::f64::consts::TAU / 90.0,
            range_min_m: 0.05,
            range_max_m: 8.0,
            mount: Pose2D::default(),
        };
        for k in 0..4 {
            l.scan(k * 100_000_000, &view);
        }
        let s = l.status(400_000_000);
        assert_eq!(s.state, State::Lost);
        assert_eq!(s.bad_ranges, 4 * 60);
    }
}
