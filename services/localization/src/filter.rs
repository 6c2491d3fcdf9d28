//! The one trait both localization methods implement: Monte Carlo localization ([`Mcl`]) and
//! the line-based extended Kalman filter ([`crate::ekf::EkfLines`]). The [`crate::localizer::Localizer`]
//! around them does the rest the same way for both: the `map → odom` correction, the status,
//! and the searches (global localization, relocalization) by correlative scan matching, whose
//! best places seed either filter.
//!
//! Pure: the map's field, the odometry, the scan and the random generator come in; the
//! estimate goes out.

use rand::rngs::StdRng;
use strata_interfaces::msg::Pose2D;

use crate::field::LikelihoodField;
use crate::mcl::{Beams, Estimate, Mcl, Particle, ScanView, UpdateReport};
use crate::motion::OdometryDelta;
use crate::search::Candidate;

/// A localization filter: predict with odometry, update with a scan, estimate.
pub trait Filter: std::fmt::Debug + Send {
    /// The belief round `pose`, with these standard deviations.
    fn init_pose(&mut self, pose: Pose2D, sigma_xy_m: f64, sigma_theta_rad: f64, rng: &mut StdRng);
    /// No knowledge: the robot may be anywhere in the free space (a Gaussian filter waits for
    /// [`Filter::seed`]).
    fn init_global(&mut self, field: &LikelihoodField, rng: &mut StdRng);
    /// The robot is within `radius_m` of `pose` (`count`: particles, for a particle filter;
    /// a Gaussian filter waits for [`Filter::seed`]).
    fn init_near(
        &mut self,
        pose: Pose2D,
        radius_m: f64,
        count: usize,
        field: &LikelihoodField,
        rng: &mut StdRng,
    );
    /// A search's best places, best first: `share` of a particle filter's particles are drawn
    /// round them; a Gaussian filter takes the best as its mean.
    fn seed(
        &mut self,
        found: &[Candidate],
        share: f64,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        rng: &mut StdRng,
    );
    /// Whether it holds a belief to update.
    fn ready(&self) -> bool;
    /// Whether the motion since the last update asks for one (`update_min_d`/`_a`).
    fn moved_enough(&self, delta: &OdometryDelta) -> bool;
    /// Beams per scan the map-match checks use, evenly spread.
    fn max_beams(&self) -> usize;
    /// Whether the filter may start a search by itself when lost (recovery on).
    fn recovers(&self) -> bool;
    /// Moves the belief by the odometry motion `delta`.
    fn predict(&mut self, delta: &OdometryDelta, rng: &mut StdRng);
    /// Widens the belief a little (a searching filter whose robot stands).
    fn roughen(&mut self, sigma_xy_m: f64, sigma_theta_rad: f64, rng: &mut StdRng);
    /// Searching (a global localization or a lost robot) or settled.
    fn set_searching(&mut self, searching: bool);
    /// One measurement update with a scan: `beams` the evenly spread subset, `scan` the whole.
    fn update(
        &mut self,
        field: &LikelihoodField,
        beams: &Beams,
        scan: &ScanView<'_>,
        rng: &mut StdRng,
    ) -> UpdateReport;
    /// The estimate, if it holds a belief.
    fn estimate(&self) -> Option<Estimate>;
    /// Particles held, or map features matched at the last update.
    fn size(&self) -> usize;
    /// The effective sample size (1 for a Gaussian).
    fn n_eff(&self) -> f64;
    /// The particles (none for a Gaussian filter).
    fn particles(&self) -> &[Particle] {
        &[]
    }
}

impl Filter for Mcl {
    fn init_pose(&mut self, pose: Pose2D, sigma_xy_m: f64, sigma_theta_rad: f64, rng: &mut StdRng) {
        Mcl::init_pose(self, pose, sigma_xy_m, sigma_theta_rad, rng);
    }

    fn init_global(&mut self, field: &LikelihoodField, rng: &mut StdRng) {
        Mcl::init_global(self, field, rng);
    }

    fn init_near(
        &mut self,
        pose: Pose2D,
        radius_m: f64,
        count: usize,
        field: &LikelihoodField,
        rng: &mut StdRng,
    ) {
        Mcl::init_near(self, pose, radius_m, count, field, rng);
    }

    fn seed(
        &mut self,
        found: &[Candidate],
        share: f64,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        rng: &mut StdRng,
    ) {
        Mcl::seed(self, found, share, sigma_xy_m, sigma_theta_rad, rng);
    }

    fn ready(&self) -> bool {
        !Mcl::particles(self).is_empty()
    }

    fn moved_enough(&self, delta: &OdometryDelta) -> bool {
        Mcl::moved_enough(self, delta)
    }

    fn max_beams(&self) -> usize {
        self.config().laser_max_beams
    }

    fn recovers(&self) -> bool {
        let c = self.config();
        c.recovery_alpha_slow > 0.0 || c.recovery_alpha_fast > 0.0
    }

    fn predict(&mut self, delta: &OdometryDelta, rng: &mut StdRng) {
        Mcl::predict(self, delta, rng);
    }

    fn roughen(&mut self, sigma_xy_m: f64, sigma_theta_rad: f64, rng: &mut StdRng) {
        Mcl::roughen(self, sigma_xy_m, sigma_theta_rad, rng);
    }

    fn set_searching(&mut self, searching: bool) {
        Mcl::set_searching(self, searching);
    }

    fn update(
        &mut self,
        field: &LikelihoodField,
        beams: &Beams,
        _scan: &ScanView<'_>,
        rng: &mut StdRng,
    ) -> UpdateReport {
        Mcl::update(self, field, beams, rng)
    }

    fn estimate(&self) -> Option<Estimate> {
        Mcl::estimate(self)
    }

    fn size(&self) -> usize {
        Mcl::particles(self).len()
    }

    fn n_eff(&self) -> f64 {
        Mcl::n_eff(self)
    }

    fn particles(&self) -> &[Particle] {
        Mcl::particles(self)
    }
}
