//! The phase estimator: where the hopper is in its cycle, from its sensors only.
//!
//! - Stance (the contact switch closed): a Kalman filter on leg length and rate, driven by the
//!   accelerometer (the foot is still, so the body's acceleration is the leg's) and corrected
//!   by the potentiometer. Compression turns into extension when the rate turns positive.
//! - Lift-off (the switch opens): the lift-off is placed between the last two samples where the
//!   filtered leg reaches full length; its speed is the filter's, carried to that instant.
//! - Flight: the apex is due `λ v⁻ / g` after lift-off. In free fall the accelerometer reads
//!   its own bias only, so every flight measures the bias the next stance subtracts.
//! - After a start the phase is unknown until a touchdown has been seen (flight cannot tell
//!   rising from falling); the controller commands nothing until then.

use strata_core::hopper::{HopperParams, Phase};

/// One sensor sample as the estimator reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// When it was taken, seconds.
    pub t_s: f64,
    /// Potentiometer, metres.
    pub leg_m: f64,
    /// Accelerometer (specific force, up), m/s².
    pub accel_mps2: f64,
    /// Contact switch.
    pub contact: bool,
}

/// What a sample revealed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transition {
    /// The foot landed, the leg at `leg_m` just before.
    Touchdown {
        /// Leg length at touchdown, metres.
        leg_m: f64,
    },
    /// The stance's lowest point was passed.
    Bottom,
    /// The foot left the ground.
    LiftOff {
        /// Body speed just before the stop's impact, m/s.
        speed_minus_mps: f64,
        /// When, seconds.
        t_s: f64,
    },
    /// The apex is due.
    Apex,
}

/// Accelerometer noise the filter assumes, m/s² per sample.
const ACCEL_SIGMA: f64 = 0.05;
/// Potentiometer noise the filter assumes, metres.
const POT_SIGMA: f64 = 1.0e-5;
/// Flight samples needed before a bias measurement counts.
const MIN_BIAS_SAMPLES: u32 = 50;
/// Samples after lift-off and before touchdown left out of the bias measurement, seconds.
const BIAS_GUARD_S: f64 = 0.005;

/// Leg length and rate with their covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kalman {
    x: [f64; 2],
    p: [[f64; 2]; 2],
}

impl Kalman {
    fn new(leg: f64, rate: f64, rate_sigma: f64) -> Self {
        Self {
            x: [leg, rate],
            p: [[POT_SIGMA * POT_SIGMA, 0.0], [0.0, rate_sigma * rate_sigma]],
        }
    }

    fn predict(&mut self, u: f64, dt: f64) {
        let [l, v] = self.x;
        self.x = [l + v * dt + 0.5 * u * dt * dt, v + u * dt];
        let p = self.p;
        // F P Fᵀ with F = [[1, dt], [0, 1]], plus the acceleration noise through G = [dt²/2, dt].
        let p00 = p[0][0] + dt * (p[1][0] + p[0][1]) + dt * dt * p[1][1];
        let p01 = p[0][1] + dt * p[1][1];
        let p11 = p[1][1];
        let q = ACCEL_SIGMA * ACCEL_SIGMA;
        let (g0, g1) = (0.5 * dt * dt, dt);
        self.p = [
            [p00 + g0 * g0 * q, p01 + g0 * g1 * q],
            [p01 + g0 * g1 * q, p11 + g1 * g1 * q],
        ];
    }

    fn update(&mut self, z: f64) {
        let s = self.p[0][0] + POT_SIGMA * POT_SIGMA;
        let k = [self.p[0][0] / s, self.p[1][0] / s];
        let innovation = z - self.x[0];
        self.x[0] += k[0] * innovation;
        self.x[1] += k[1] * innovation;
        let p = self.p;
        self.p = [
            [(1.0 - k[0]) * p[0][0], (1.0 - k[0]) * p[0][1]],
            [p[1][0] - k[1] * p[0][0], p[1][1] - k[1] * p[0][1]],
        ];
    }
}

/// The estimator.
#[derive(Debug, Clone)]
pub struct PhaseEstimator {
    params: HopperParams,
    phase: Option<Phase>,
    seen_flight: bool,
    prev: Option<Sample>,
    kalman: Kalman,
    bias_mps2: f64,
    bias_sum: f64,
    bias_count: u32,
    liftoff_t_s: f64,
    apex_t_s: f64,
    predicted_apex_m: Option<f64>,
    leg_rate: f64,
}

impl PhaseEstimator {
    /// An estimator that knows nothing yet.
    pub fn new(params: HopperParams) -> Self {
        Self {
            params,
            phase: None,
            seen_flight: false,
            prev: None,
            kalman: Kalman::new(params.leg_max_m, 0.0, 10.0),
            bias_mps2: 0.0,
            bias_sum: 0.0,
            bias_count: 0,
            liftoff_t_s: 0.0,
            apex_t_s: f64::INFINITY,
            predicted_apex_m: None,
            leg_rate: 0.0,
        }
    }

    /// The phase; `None` until a touchdown has been seen.
    pub fn phase(&self) -> Option<Phase> {
        self.phase
    }

    /// Leg length (filtered in stance, the potentiometer in flight), metres.
    pub fn leg_m(&self) -> f64 {
        match (self.phase, self.prev) {
            (Some(p), _) if p.stance() => self.kalman.x[0],
            (_, Some(s)) => s.leg_m,
            _ => self.params.leg_max_m,
        }
    }

    /// Leg rate, m/s.
    pub fn leg_rate(&self) -> f64 {
        match self.phase {
            Some(p) if p.stance() => self.kalman.x[1],
            _ => self.leg_rate,
        }
    }

    /// The accelerometer's bias as last measured in flight, m/s².
    pub fn bias_mps2(&self) -> f64 {
        self.bias_mps2
    }

    /// Tells the estimator the apex the last lift-off reaches (the controller's prediction), so
    /// that the filter starts the next stance from the expected touchdown speed.
    pub fn expect_apex(&mut self, apex_m: f64) {
        self.predicted_apex_m = Some(apex_m);
    }

    /// Reads one sample; returns what it revealed, if anything.
    pub fn update(&mut self, s: Sample) -> Option<Transition> {
        let prev = self.prev.replace(s);
        let Some(prev) = prev else {
            self.seen_flight = !s.contact;
            return None;
        };
        let dt = (s.t_s - prev.t_s).max(1e-6);
        if !s.contact {
            self.leg_rate = 0.5 * self.leg_rate + 0.5 * (s.leg_m - prev.leg_m) / dt;
        }
        let g = self.params.gravity_mps2;
        match self.phase {
            None => {
                if !s.contact {
                    self.seen_flight = true;
                    None
                } else if self.seen_flight {
                    Some(self.touchdown(prev, s))
                } else {
                    None
                }
            }
            Some(Phase::Ascent) | Some(Phase::Descent) => {
                if s.contact {
                    return Some(self.touchdown(prev, s));
                }
                if s.t_s - self.liftoff_t_s > BIAS_GUARD_S {
                    self.bias_sum += s.accel_mps2;
                    self.bias_count += 1;
                }
                if self.phase == Some(Phase::Ascent) && s.t_s >= self.apex_t_s {
                    self.phase = Some(Phase::Descent);
                    return Some(Transition::Apex);
                }
                None
            }
            Some(Phase::Compression) | Some(Phase::Extension) => {
                let u_prev = prev.accel_mps2 - self.bias_mps2 - g;
                if !s.contact {
                    // Lift-off between the two samples: carry the last stance estimate to the
                    // instant the leg reaches full length.
                    let [l, v] = self.kalman.x;
                    let gap = (self.params.leg_max_m - l).max(0.0);
                    let tau = if v > 1e-6 {
                        let disc = v * v + 2.0 * u_prev * gap;
                        if u_prev.abs() > 1e-9 && disc >= 0.0 {
                            (-v + disc.sqrt()) / u_prev
                        } else {
                            gap / v
                        }
                    } else {
                        0.0
                    }
                    .clamp(0.0, dt);
                    let speed = (v + u_prev * tau).max(0.0);
                    let t_lo = prev.t_s + tau;
                    self.liftoff_t_s = t_lo;
                    self.apex_t_s = t_lo + self.params.lambda() * speed / g;
                    self.phase = Some(Phase::Ascent);
                    self.bias_sum = 0.0;
                    self.bias_count = 0;
                    self.leg_rate = 0.0;
                    return Some(Transition::LiftOff {
                        speed_minus_mps: speed,
                        t_s: t_lo,
                    });
                }
                let u = 0.5 * (prev.accel_mps2 + s.accel_mps2) - self.bias_mps2 - g;
                self.kalman.predict(u, dt);
                self.kalman.update(s.leg_m);
                if self.phase == Some(Phase::Compression) && self.kalman.x[1] >= 0.0 {
                    self.phase = Some(Phase::Extension);
                    return Some(Transition::Bottom);
                }
                None
            }
        }
    }

    fn touchdown(&mut self, prev: Sample, s: Sample) -> Transition {
        if self.phase.is_some() && self.bias_count >= MIN_BIAS_SAMPLES {
            // The last guard's worth of samples before the touchdown are already in; they are
            // free fall too (the switch closes at the impact).
            self.bias_mps2 = self.bias_sum / f64::from(self.bias_count);
        }
        let leg_td = prev.leg_m;
        let (rate, sigma) = match self.predicted_apex_m.take() {
            Some(apex) => (self.params.touchdown_speed(apex, leg_td), 0.05),
            None => (0.0, 10.0),
        };
        // From the touchdown (between the samples, taken at the previous one) to this sample.
        self.kalman = Kalman::new(leg_td, rate, sigma);
        let dt = (s.t_s - prev.t_s).max(1e-6);
        let u = s.accel_mps2 - self.bias_mps2 - self.params.gravity_mps2;
        self.kalman.predict(u, dt);
        self.kalman.update(s.leg_m);
        self.phase = Some(Phase::Compression);
        Transition::Touchdown { leg_m: leg_td }
    }
}
