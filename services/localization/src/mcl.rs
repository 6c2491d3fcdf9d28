//! Monte Carlo localization (*Probabilistic Robotics*, ch. 8; Nav2's AMCL is the same filter):
//! particles moved by the sampled odometry motion model, weighted by the likelihood field,
//! resampled by the low-variance sampler when the effective sample size falls below half the
//! particles, their number set by KLD-sampling, and random particles injected when the weights
//! fall short of their long-term average (augmented MCL, Table 8.3).
//!
//! Pure: the map's field, the odometry, the scan and the random generator come in; the estimate
//! goes out. No clock: the caller passes stamps where they matter.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use strata_interfaces::msg::Pose2D;

use crate::field::LikelihoodField;
use crate::frames::{compose, wrap};
use crate::kld::{self, Bins};
use crate::motion::{OdometryDelta, OdometryNoise};

/// The filter's parameters, named as Nav2's AMCL names them where they mean the same (the
/// `mcl` table of a localization process's configuration).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MclConfig {
    /// Fewest particles KLD-sampling keeps.
    pub min_particles: usize,
    /// Most particles (and the count a global initialisation spreads).
    pub max_particles: usize,
    /// A fixed particle count, KLD-sampling off (for CPU figures); `None`: KLD-sampling.
    pub fixed_particles: Option<usize>,
    /// KLD-sampling's ε (Nav2 `pf_err`).
    pub pf_err: f64,
    /// KLD-sampling's upper standard normal quantile z₁₋δ (2.33: δ = 0.01). Nav2's `pf_z`
    /// (default 0.99) enters its formula as this same z.
    pub pf_z: f64,
    /// Rotation noise from rotation (the odometry motion model's α₁).
    pub alpha1: f64,
    /// Rotation noise from translation.
    pub alpha2: f64,
    /// Translation noise from translation.
    pub alpha3: f64,
    /// Translation noise from rotation.
    pub alpha4: f64,
    /// Weight of the hit (Gaussian) part of the range model.
    pub z_hit: f64,
    /// Weight of the random (uniform over the range) part.
    pub z_rand: f64,
    /// Standard deviation of the hit part, metres.
    pub sigma_hit: f64,
    /// Beams used per scan, evenly spread.
    pub laser_max_beams: usize,
    /// The likelihood field's distance cap, metres.
    pub laser_likelihood_max_dist: f64,
    /// Translation that triggers a filter update, metres.
    pub update_min_d: f64,
    /// Rotation that triggers a filter update, radians.
    pub update_min_a: f64,
    /// Slow average of the weights (augmented MCL), 0 ≤ α_slow ≪ α_fast.
    pub recovery_alpha_slow: f64,
    /// Fast average of the weights.
    pub recovery_alpha_fast: f64,
    /// KLD histogram bin, metres.
    pub bin_xy_m: f64,
    /// KLD histogram bin, radians.
    pub bin_theta_rad: f64,
}

impl Default for MclConfig {
    fn default() -> Self {
        Self {
            min_particles: 500,
            max_particles: 2000,
            fixed_particles: None,
            pf_err: 0.05,
            pf_z: 2.33,
            alpha1: 0.2,
            alpha2: 0.2,
            alpha3: 0.2,
            alpha4: 0.2,
            z_hit: 0.5,
            z_rand: 0.5,
            sigma_hit: 0.2,
            laser_max_beams: 60,
            laser_likelihood_max_dist: 2.0,
            update_min_d: 0.25,
            update_min_a: 0.2,
            recovery_alpha_slow: 0.001,
            recovery_alpha_fast: 0.1,
            bin_xy_m: 0.5,
            bin_theta_rad: 10f64.to_radians(),
        }
    }
}

impl MclConfig {
    /// The odometry motion model's noise.
    pub fn noise(&self) -> OdometryNoise {
        OdometryNoise {
            alpha1: self.alpha1,
            alpha2: self.alpha2,
            alpha3: self.alpha3,
            alpha4: self.alpha4,
        }
    }

    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.min_particles == 0 || self.min_particles > self.max_particles {
            return Err("min_particles must be at least 1 and at most max_particles".into());
        }
        if self.max_particles > 1_000_000 {
            return Err("max_particles must be at most 1000000".into());
        }
        if self
            .fixed_particles
            .is_some_and(|n| n == 0 || n > 1_000_000)
        {
            return Err("fixed_particles must be 1 to 1000000".into());
        }
        if self.laser_max_beams < 2 {
            return Err("laser_max_beams must be at least 2".into());
        }
        let positive = [
            ("pf_err", self.pf_err),
            ("pf_z", self.pf_z),
            ("sigma_hit", self.sigma_hit),
            ("laser_likelihood_max_dist", self.laser_likelihood_max_dist),
            ("bin_xy_m", self.bin_xy_m),
            ("bin_theta_rad", self.bin_theta_rad),
        ];
        require_positive(&positive)?;
        let non_negative = [
            ("alpha1", self.alpha1),
            ("alpha2", self.alpha2),
            ("alpha3", self.alpha3),
            ("alpha4", self.alpha4),
            ("z_hit", self.z_hit),
            ("z_rand", self.z_rand),
            ("update_min_d", self.update_min_d),
            ("update_min_a", self.update_min_a),
            ("recovery_alpha_slow", self.recovery_alpha_slow),
            ("recovery_alpha_fast", self.recovery_alpha_fast),
        ];
        require_non_negative(&non_negative)?;
        if self.z_hit + self.z_rand <= 0.0 {
            return Err("z_hit + z_rand must be positive".into());
        }
        if self.recovery_alpha_slow > 1.0 || self.recovery_alpha_fast > 1.0 {
            return Err("recovery_alpha_slow and recovery_alpha_fast must be at most 1".into());
        }
        Ok(())
    }
}

/// One hypothesis: a pose and its normalised weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// The pose, map frame.
    pub pose: Pose2D,
    /// Its weight; the set's weights sum to 1.
    pub weight: f64,
}

/// A laser scan as the filter reads it.
#[derive(Debug, Clone, Copy)]
pub struct ScanView<'a> {
    /// Ranges, metres, beam by beam.
    pub ranges_m: &'a [f32],
    /// Angle of the first beam in the sensor frame, radians.
    pub angle_min_rad: f64,
    /// Angle between beams, radians.
    pub angle_increment_rad: f64,
    /// Shortest valid range, metres.
    pub range_min_m: f64,
    /// Longest range: a reading at or beyond it is a no-return.
    pub range_max_m: f64,
    /// The sensor's pose on the robot (`base_link → laser`).
    pub mount: Pose2D,
}

/// The beams one update used, in the robot frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Beams {
    /// Endpoints (x, y) in `base_link`, metres.
    pub endpoints: Vec<(f64, f64)>,
    /// Beams skipped as NaN or infinite.
    pub non_finite: usize,
    /// Beams skipped as no-returns (at or beyond the maximum) or shorter than the minimum.
    pub no_return: usize,
    /// Of those, the beams ending within [`TOUCH_M`] of the minimum range (a laser reports
    /// something against it at its minimum): no part of the map, since the laser sits inside
    /// the robot's footprint.
    pub short: usize,
    /// The scan's maximum range, metres (the random part's support).
    pub range_max_m: f64,
    /// Where the beams start: the laser's position in `base_link`, metres.
    pub origin: (f64, f64),
}

impl Beams {
    /// Up to `max_beams` beams of `scan`, evenly spread over it.
    pub fn select(scan: &ScanView<'_>, max_beams: usize) -> Self {
        let n = scan.ranges_m.len();
        let mut out = Beams {
            range_max_m: scan.range_max_m,
            origin: (scan.mount.x_m, scan.mount.y_m),
            ..Beams::default()
        };
        if n == 0 {
            return out;
        }
        let step = if n <= max_beams {
            1.0
        } else {
            (n - 1) as f64 / (max_beams - 1) as f64
        };
        let mut last = usize::MAX;
        let mut k = 0.0_f64;
        while (k.round() as usize) < n {
            let i = k.round() as usize;
            k += step;
            if i == last {
                continue;
            }
            last = i;
            let r = f64::from(scan.ranges_m[i]);
            if !r.is_finite() {
                out.non_finite += 1;
                continue;
            }
            if r >= scan.range_max_m || r < scan.range_min_m + TOUCH_M {
                out.no_return += 1;
                out.short += usize::from(r < scan.range_min_m + TOUCH_M);
                continue;
            }
            let a = scan.angle_min_rad + i as f64 * scan.angle_increment_rad;
            let p = compose(
                scan.mount,
                Pose2D {
                    x_m: r * a.cos(),
                    y_m: r * a.sin(),
                    theta_rad: 0.0,
                },
            );
            out.endpoints.push((p.x_m, p.y_m));
        }
        out
    }
}

impl Beams {
    /// Whether the laser is covered: most beams end short of its minimum range (something
    /// stands against it: a person walking into the robot, a hand) and hardly any is left to
    /// weigh. Such a scan says nothing about where the robot is, so it must not count as
    /// evidence that it is elsewhere.
    pub fn covered(&self) -> bool {
        let selected = self.endpoints.len() + self.non_finite + self.no_return;
        selected > 0
            && 2 * self.short > selected
            && self.endpoints.len() < (selected / 10).max(COVERED_MIN_ENDPOINTS)
    }
}

/// Beams ending within this of the laser's minimum range touch it, metres.
pub const TOUCH_M: f64 = 0.05;

/// A scan keeping fewer endpoints than this (or a tenth of its beams) is too little to weigh
/// when the rest of its beams are covered.
const COVERED_MIN_ENDPOINTS: usize = 3;

/// The filter's estimate: the most probable cluster of particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The weighted mean pose of the best cluster.
    pub pose: Pose2D,
    /// Its covariance over (x, y, θ), row-major.
    pub covariance: [f64; 9],
    /// The best cluster's share of the weight, 0–1.
    pub cluster_weight: f64,
    /// Clusters the particles form.
    pub clusters: usize,
    /// Particles held.
    pub particles: usize,
    /// Effective sample size of the current weights.
    pub n_eff: f64,
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateReport {
    /// Beams weighed.
    pub beams: usize,
    /// Beams skipped as NaN or infinite.
    pub non_finite: usize,
    /// Effective sample size after weighing.
    pub n_eff: f64,
    /// Whether the set was resampled.
    pub resampled: bool,
    /// Particles after the update.
    pub particles: usize,
    /// Random particles injected (augmented MCL).
    pub injected: usize,
    /// The average per-beam likelihood (geometric mean over the beams, mean over particles).
    pub w_avg: f64,
}

/// Each named value a positive number; the error names the first that is not.
pub(crate) fn require_positive(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((k, v)) => Err(format!("{k} must be a positive number, got {v}")),
        None => Ok(()),
    }
}

/// Each named value a non-negative number; the error names the first that is not.
pub(crate) fn require_non_negative(values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((k, v)) => Err(format!("{k} must be a non-negative number, got {v}")),
        None => Ok(()),
    }
}

/// Monte Carlo localization on one map.
#[derive(Debug, Clone)]
pub struct Mcl {
    config: MclConfig,
    particles: Vec<Particle>,
    scratch: Vec<Particle>,
    log_w: Vec<f64>,
    w_slow: f64,
    w_fast: f64,
    /// ln(z_hit·N(d; 0, σ²) + z_rand/z_max) by distance, 1 mm steps, for the last z_max.
    table: Vec<f64>,
    table_range_max: f64,
    /// The σ_hit the table was made with.
    table_sigma: f64,
    /// While searching, the likelihood is no sharper than this σ_hit, metres.
    search_sigma_hit: Option<f64>,
}

/// The likelihood's σ_hit while searching (a global localization or a lost robot), at least:
/// a field as sharp as the simulator's 1 cm laser warrants (0.05 m) leaves a particle drawn
/// 0.2 m or 5° off the truth with no more support than one across the room, so a search of a
/// few thousand particles would rarely find it. Nav2's default σ_hit.
pub const SEARCH_SIGMA_HIT_M: f64 = 0.2;

const TABLE_STEP_M: f64 = 0.001;

/// A set is resampled, whatever its effective sample size, once augmented MCL would replace
/// this share of it by random particles: a kidnapped robot's particles can all be equally
/// wrong, which leaves the effective sample size high.
pub const RECOVERY_RESAMPLE_SHARE: f64 = 0.1;

impl Mcl {
    /// A filter with no particles yet; initialise it with [`Mcl::init_pose`] or
    /// [`Mcl::init_global`].
    pub fn new(config: MclConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Self {
            config,
            particles: Vec::new(),
            scratch: Vec::new(),
            log_w: Vec::new(),
            w_slow: 0.0,
            w_fast: 0.0,
            table: Vec::new(),
            table_range_max: f64::NAN,
            table_sigma: f64::NAN,
            search_sigma_hit: None,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &MclConfig {
        &self.config
    }

    /// The particles.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// The count an initialisation draws: the fixed count, or the most KLD-sampling allows.
    fn initial_count(&self) -> usize {
        self.config
            .fixed_particles
            .unwrap_or(self.config.max_particles)
    }

    /// Particles drawn around `pose` with standard deviations `sigma_xy_m` and
    /// `sigma_theta_rad` (an initial pose, or the last good one when relocalizing).
    pub fn init_pose(
        &mut self,
        pose: Pose2D,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        rng: &mut impl Rng,
    ) {
        let n = self.initial_count();
        let g = |s: f64| Normal::new(0.0, s.max(0.0)).ok();
        let (gx, gt) = (g(sigma_xy_m), g(sigma_theta_rad));
        let draw = |d: &Option<Normal<f64>>, rng: &mut _| d.map_or(0.0, |d| d.sample(rng));
        self.particles.clear();
        for _ in 0..n {
            let p = Pose2D {
                x_m: pose.x_m + draw(&gx, rng),
                y_m: pose.y_m + draw(&gx, rng),
                theta_rad: wrap(pose.theta_rad + draw(&gt, rng)),
            };
            self.particles.push(Particle {
                pose: p,
                weight: 1.0 / n as f64,
            });
        }
        self.w_slow = 0.0;
        self.w_fast = 0.0;
    }

    /// Exactly the given particles, equally weighted (tests and replays).
    pub fn init_particles(&mut self, poses: &[Pose2D]) {
        let n = poses.len().max(1) as f64;
        self.particles = poses
            .iter()
            .map(|&pose| Particle {
                pose,
                weight: 1.0 / n,
            })
            .collect();
    }

    /// Particles spread uniformly over the map's free space (global localization).
    pub fn init_global(&mut self, field: &LikelihoodField, rng: &mut impl Rng) {
        let n = self.initial_count();
        self.particles.clear();
        for _ in 0..n {
            let pose = random_free_pose(field, rng);
            self.particles.push(Particle {
                pose,
                weight: 1.0 / n as f64,
            });
        }
        self.w_slow = 0.0;
        self.w_fast = 0.0;
    }

    /// `n` particles (at least `max_particles`) spread uniformly over the free space within
    /// `radius_m` of `pose`, heading uniform: relocalizing round the last good pose, where a
    /// robot that was carried off or slipped most likely is. Falls back to the whole free
    /// space for a particle when no free place lies within the radius (50 draws each). KLD
    /// brings the count down again at the first resampling.
    pub fn init_near(
        &mut self,
        pose: Pose2D,
        radius_m: f64,
        n: usize,
        field: &LikelihoodField,
        rng: &mut impl Rng,
    ) {
        let n = n.max(self.initial_count());
        let r = radius_m.max(field.resolution_m());
        self.particles.clear();
        for _ in 0..n {
            let near = (0..50).find_map(|_| {
                // Uniform over the disc: the radius goes with the root of a uniform draw.
                let d = r * rng.random::<f64>().sqrt();
                let a = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let (x, y) = (pose.x_m + d * a.cos(), pose.y_m + d * a.sin());
                field.is_free(x, y).then_some((x, y))
            });
            let pose = match near {
                Some((x_m, y_m)) => Pose2D {
                    x_m,
                    y_m,
                    theta_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                },
                None => random_free_pose(field, rng),
            };
            self.particles.push(Particle {
                pose,
                weight: 1.0 / n as f64,
            });
        }
        self.w_slow = 0.0;
        self.w_fast = 0.0;
    }

    /// `share` of the particles (the first ones) replaced by draws round `candidates`, in
    /// equal parts, with standard deviations `sigma_xy_m` and `sigma_theta_rad`: a search's
    /// spread seeded where the scan fits best ([`crate::search::candidates`]); the rest stay
    /// where they were drawn, so a place the lattice missed can still win. Nothing changes
    /// without candidates.
    pub fn seed(
        &mut self,
        candidates: &[crate::search::Candidate],
        share: f64,
        sigma_xy_m: f64,
        sigma_theta_rad: f64,
        rng: &mut impl Rng,
    ) {
        if candidates.is_empty() || self.particles.is_empty() {
            return;
        }
        let n = self.particles.len();
        let seeded = ((share.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
        let (Ok(gx), Ok(gt)) = (
            Normal::new(0.0, sigma_xy_m.max(0.0)),
            Normal::new(0.0, sigma_theta_rad.max(0.0)),
        ) else {
            return;
        };
        for (i, p) in self.particles.iter_mut().take(seeded).enumerate() {
            let c = candidates[i % candidates.len()].pose;
            p.pose = Pose2D {
                x_m: c.x_m + gx.sample(rng),
                y_m: c.y_m + gx.sample(rng),
                theta_rad: wrap(c.theta_rad + gt.sample(rng)),
            };
            p.weight = 1.0 / n as f64;
        }
    }

    /// Whether the motion since the last update asks for one (`update_min_d`/`_a`).
    pub fn moved_enough(&self, delta: &OdometryDelta) -> bool {
        delta.trans >= self.config.update_min_d || delta.turn().abs() >= self.config.update_min_a
    }

    /// Roughening (Gordon, Salmond & Smith 1993): every particle jittered by zero-mean normal
    /// noise of `sigma_xy_m` and `sigma_theta_rad`. A standing robot's odometry adds no noise,
    /// so without it a filter that is still searching (initializing or lost) collapses onto
    /// the best of its first draws and can never refine it.
    pub fn roughen(&mut self, sigma_xy_m: f64, sigma_theta_rad: f64, rng: &mut impl Rng) {
        let (Ok(gx), Ok(gt)) = (
            Normal::new(0.0, sigma_xy_m.max(0.0)),
            Normal::new(0.0, sigma_theta_rad.max(0.0)),
        ) else {
            return;
        };
        for p in &mut self.particles {
            p.pose.x_m += gx.sample(rng);
            p.pose.y_m += gx.sample(rng);
            p.pose.theta_rad = wrap(p.pose.theta_rad + gt.sample(rng));
        }
    }

    /// Moves every particle by the odometry motion `delta`, with sampled noise.
    pub fn predict(&mut self, delta: &OdometryDelta, rng: &mut impl Rng) {
        let noise = self.config.noise();
        for p in &mut self.particles {
            p.pose = noise.sample(p.pose, delta, rng);
        }
    }

    /// Searching (true) broadens the likelihood to at least [`SEARCH_SIGMA_HIT_M`]; settled
    /// (false) it is the configured σ_hit again.
    pub fn set_searching(&mut self, searching: bool) {
        self.search_sigma_hit = searching.then_some(SEARCH_SIGMA_HIT_M);
    }

    fn sigma_hit(&self) -> f64 {
        match self.search_sigma_hit {
            Some(s) => self.config.sigma_hit.max(s),
            None => self.config.sigma_hit,
        }
    }

    fn ensure_table(&mut self, field: &LikelihoodField, range_max_m: f64) {
        let sigma = self.sigma_hit();
        if self.table_range_max == range_max_m
            && self.table_sigma == sigma
            && !self.table.is_empty()
        {
            return;
        }
        let c = &self.config;
        let n = (field.max_distance_m() / TABLE_STEP_M).ceil() as usize + 2;
        let norm = 1.0 / ((std::f64::consts::TAU).sqrt() * sigma);
        let uniform = if range_max_m > 0.0 {
            c.z_rand / range_max_m
        } else {
            0.0
        };
        self.table = (0..n)
            .map(|i| {
                let d = i as f64 * TABLE_STEP_M;
                let hit = c.z_hit * norm * (-0.5 * (d / sigma).powi(2)).exp();
                (hit + uniform).max(1e-300).ln()
            })
            .collect();
        self.table_range_max = range_max_m;
        self.table_sigma = sigma;
    }

    /// ln p(scan | pose) under the likelihood field: the sum over the beams of
    /// ln(z_hit·N(d; 0, σ_hit²) + z_rand/z_max), d the endpoint's distance to the nearest wall.
    pub fn log_likelihood(&mut self, field: &LikelihoodField, beams: &Beams, pose: Pose2D) -> f64 {
        self.ensure_table(field, beams.range_max_m);
        log_likelihood(&self.table, field, beams, pose)
    }

    /// One measurement update: weigh, then resample (with KLD-sampling and augmented MCL's
    /// random particles) if the effective sample size fell below half the particles.
    pub fn update(
        &mut self,
        field: &LikelihoodField,
        beams: &Beams,
        rng: &mut impl Rng,
    ) -> UpdateReport {
        let mut report = UpdateReport {
            beams: beams.endpoints.len(),
            non_finite: beams.non_finite,
            particles: self.particles.len(),
            ..UpdateReport::default()
        };
        if self.particles.is_empty() || beams.endpoints.is_empty() {
            report.n_eff = self.n_eff();
            return report;
        }
        self.ensure_table(field, beams.range_max_m);
        self.log_w.clear();
        let n_beams = beams.endpoints.len() as f64;
        let mut max = f64::NEG_INFINITY;
        let mut w_avg = 0.0;
        for p in &self.particles {
            let l = log_likelihood(&self.table, field, beams, p.pose);
            w_avg += (l / n_beams).exp();
            let lw = p.weight.max(1e-300).ln() + l;
            max = max.max(lw);
            self.log_w.push(lw);
        }
        w_avg /= self.particles.len() as f64;
        let mut sum = 0.0;
        for (p, lw) in self.particles.iter_mut().zip(&self.log_w) {
            p.weight = (lw - max).exp();
            sum += p.weight;
        }
        for p in &mut self.particles {
            p.weight /= sum;
        }
        report.w_avg = w_avg;
        if self.w_slow == 0.0 {
            self.w_slow = w_avg;
        } else {
            self.w_slow += self.config.recovery_alpha_slow * (w_avg - self.w_slow);
        }
        if self.w_fast == 0.0 {
            self.w_fast = w_avg;
        } else {
            self.w_fast += self.config.recovery_alpha_fast * (w_avg - self.w_fast);
        }
        report.n_eff = self.n_eff();
        if report.n_eff < 0.5 * self.particles.len() as f64
            || self.random_share() >= RECOVERY_RESAMPLE_SHARE
        {
            report.injected = self.resample(field, rng);
            report.resampled = true;
        }
        report.particles = self.particles.len();
        report
    }

    /// Forces a resampling (relocalization after a kidnap); returns the random particles
    /// injected.
    pub fn resample(&mut self, field: &LikelihoodField, rng: &mut impl Rng) -> usize {
        let n = self.resample_count(rng);
        let p_random = self.random_share();
        // Low-variance sampler (Table 4.4).
        self.scratch.clear();
        let step = 1.0 / n as f64;
        let r = rng.random::<f64>() * step;
        let mut c = self.particles[0].weight;
        let mut i = 0;
        let mut injected = 0;
        for m in 0..n {
            let u = r + m as f64 * step;
            while u > c && i + 1 < self.particles.len() {
                i += 1;
                c += self.particles[i].weight;
            }
            let pose = if p_random > 0.0 && rng.random::<f64>() < p_random {
                injected += 1;
                random_free_pose(field, rng)
            } else {
                self.particles[i].pose
            };
            self.scratch.push(Particle { pose, weight: step });
        }
        std::mem::swap(&mut self.particles, &mut self.scratch);
        injected
    }

    /// Augmented MCL's share of random particles, `max(0, 1 − w_fast/w_slow)`.
    pub fn random_share(&self) -> f64 {
        if self.w_slow > 0.0 {
            (1.0 - self.w_fast / self.w_slow).max(0.0)
        } else {
            0.0
        }
    }

    /// The number of particles the next set holds: fixed, or by KLD-sampling — draws from the
    /// current weights until the count reaches the bound for the bins they occupy.
    fn resample_count(&self, rng: &mut impl Rng) -> usize {
        let c = &self.config;
        if let Some(n) = c.fixed_particles {
            return n;
        }
        let mut cumulative = Vec::with_capacity(self.particles.len());
        let mut acc = 0.0;
        for p in &self.particles {
            acc += p.weight;
            cumulative.push(acc);
        }
        let mut bins = Bins::new(c.bin_xy_m, c.bin_theta_rad);
        let mut m = 0;
        let mut limit = c.min_particles;
        while m < c.max_particles && (m < limit || m < c.min_particles) {
            let u = rng.random::<f64>() * acc;
            let i = cumulative
                .partition_point(|&x| x < u)
                .min(self.particles.len() - 1);
            if bins.insert(self.particles[i].pose) {
                let k = bins.occupied();
                limit = (kld::bound(k, c.pf_err, c.pf_z).ceil() as usize)
                    .clamp(c.min_particles, c.max_particles);
            }
            m += 1;
        }
        m.clamp(c.min_particles, c.max_particles)
    }

    /// Effective sample size, 1/Σw².
    pub fn n_eff(&self) -> f64 {
        let s: f64 = self.particles.iter().map(|p| p.weight * p.weight).sum();
        if s > 0.0 {
            1.0 / s
        } else {
            0.0
        }
    }

    /// The estimate: the weighted mean and covariance of the heaviest cluster of particles
    /// (particles in touching KLD bins form a cluster, as AMCL clusters them).
    pub fn estimate(&self) -> Option<Estimate> {
        if self.particles.is_empty() {
            return None;
        }
        let c = &self.config;
        let bins = Bins::new(c.bin_xy_m, c.bin_theta_rad);
        let theta_bins = bins.theta_bins();
        let mut cells: std::collections::HashMap<(i64, i64, i64), usize> =
            std::collections::HashMap::new();
        let keys: Vec<_> = self.particles.iter().map(|p| bins.key(p.pose)).collect();
        for k in &keys {
            cells.entry(*k).or_insert(usize::MAX);
        }
        // Label connected bins (26-neighbourhood, the heading wrapping round).
        let mut n_clusters = 0;
        let all: Vec<_> = cells.keys().copied().collect();
        for start in all {
            if cells[&start] != usize::MAX {
                continue;
            }
            let label = n_clusters;
            n_clusters += 1;
            let mut stack = vec![start];
            cells.insert(start, label);
            while let Some((x, y, t)) = stack.pop() {
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dt in -1..=1 {
                            let k = (x + dx, y + dy, (t + dt).rem_euclid(theta_bins));
                            if let Some(l) = cells.get_mut(&k) {
                                if *l == usize::MAX {
                                    *l = label;
                                    stack.push(k);
                                }
                            }
                        }
                    }
                }
            }
        }
        let mut weight = vec![0.0; n_clusters];
        for (p, k) in self.particles.iter().zip(&keys) {
            weight[cells[k]] += p.weight;
        }
        let best = (0..n_clusters)
            .max_by(|&a, &b| weight[a].total_cmp(&weight[b]))
            .unwrap_or(0);
        let members = || {
            self.particles
                .iter()
                .zip(&keys)
                .filter(|(_, k)| cells[k] == best)
                .map(|(p, _)| p)
        };
        let w = weight[best].max(1e-300);
        let (mut x, mut y, mut s, mut co) = (0.0, 0.0, 0.0, 0.0);
        for p in members() {
            x += p.weight * p.pose.x_m;
            y += p.weight * p.pose.y_m;
            s += p.weight * p.pose.theta_rad.sin();
            co += p.weight * p.pose.theta_rad.cos();
        }
        let mean = Pose2D {
            x_m: x / w,
            y_m: y / w,
            theta_rad: s.atan2(co),
        };
        let mut cov = [0.0; 9];
        for p in members() {
            let d = [
                p.pose.x_m - mean.x_m,
                p.pose.y_m - mean.y_m,
                wrap(p.pose.theta_rad - mean.theta_rad),
            ];
            for i in 0..3 {
                for j in 0..3 {
                    cov[i * 3 + j] += p.weight * d[i] * d[j] / w;
                }
            }
        }
        Some(Estimate {
            pose: mean,
            covariance: cov,
            cluster_weight: weight[best],
            clusters: n_clusters,
            particles: self.particles.len(),
            n_eff: self.n_eff(),
        })
    }

    /// The slow and fast weight averages (augmented MCL).
    pub fn weight_averages(&self) -> (f64, f64) {
        (self.w_slow, self.w_fast)
    }
}

fn log_likelihood(table: &[f64], field: &LikelihoodField, beams: &Beams, pose: Pose2D) -> f64 {
    let (s, c) = pose.theta_rad.sin_cos();
    let last = table.len() - 1;
    let mut l = 0.0;
    for &(bx, by) in &beams.endpoints {
        let d = field.distance(pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by);
        l += table[((d / TABLE_STEP_M).round() as usize).min(last)];
    }
    l
}

/// A pose drawn uniformly over the map's free cells, heading uniform.
pub fn random_free_pose(field: &LikelihoodField, rng: &mut impl Rng) -> Pose2D {
    let k = rng.random_range(0..field.free_cells());
    let (cx, cy) = field.free_cell_centre(k);
    let h = 0.5 * field.resolution_m();
    Pose2D {
        x_m: cx + rng.random_range(-h..h),
        y_m: cy + rng.random_range(-h..h),
        theta_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    }
}
