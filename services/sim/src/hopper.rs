//! The hopper plant (`plant = "hopper"`): [`strata_core::hopper::Body`] stepped at its own
//! physics rate (100 kHz by default), its sensors sampled at every tick (1 kHz), its leg
//! actuator driven by `hopper_cmd`, and the actuator's watchdog. Pure: the caller supplies the
//! time and takes what it publishes through a [`HopperSink`].
//!
//! The sensors, with the values `deploy/hopper.toml` uses and why:
//! - leg potentiometer: a conductive-plastic linear potentiometer read by a 16-bit converter
//!   over 0.6 m (9.2 µm steps), with 5 µm of noise;
//! - accelerometer: a MEMS part of the consumer class (about 150 µg/√Hz, 500 Hz bandwidth:
//!   0.035 m/s² of noise per sample), a bias of 0.2 m/s² (20 mg, what is left after the
//!   factory trim) that wanders by 0.002 m/s² per √s;
//! - contact switch: ideal (no bounce), read with the other sensors.
//!
//! The actuator's watchdog: with no command for `command_timeout_ms`, the actuator's own
//! loop holds the leg at `safe_leg_m` in flight (the same servo law, at the physics rate). A
//! held leg is a fixed setting, and a hopper with a fixed setting settles on a steady hop: the
//! plant stays safe without a controller.

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;
use strata_core::hopper::{phase_message, Body, BodyEvent, HopperParams};
use strata_interfaces::msg::{HopperCommand, HopperSensors, HopperState};
use strata_interfaces::{EnumField, Flag};

/// The leg potentiometer.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Potentiometer {
    /// The converter's range, metres.
    pub range_m: f64,
    /// The converter's bits.
    pub bits: u32,
    /// Noise per reading, metres (standard deviation).
    pub noise_m: f64,
}

impl Default for Potentiometer {
    fn default() -> Self {
        Self {
            range_m: 0.6,
            bits: 16,
            noise_m: 5e-6,
        }
    }
}

/// The body's accelerometer.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Accelerometer {
    /// The bias at the start, m/s².
    pub bias_mps2: f64,
    /// How far the bias wanders, m/s² per √s (a random walk).
    pub bias_walk_mps2: f64,
    /// Noise per reading, m/s² (standard deviation).
    pub noise_mps2: f64,
}

impl Default for Accelerometer {
    fn default() -> Self {
        Self {
            bias_mps2: 0.2,
            bias_walk_mps2: 0.002,
            noise_mps2: 0.035,
        }
    }
}

/// `[process.config.hopper]` of a sim process with `plant = "hopper"`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HopperConfig {
    /// The hopper's parameters.
    pub params: HopperParams,
    /// Physics rate, Hz (deployment time).
    pub physics_hz: f64,
    /// Sensor rate, Hz: the plant samples and publishes its sensors once per tick.
    pub sensor_hz: f64,
    /// The start: at rest at this apex height, metres.
    pub start_apex_m: f64,
    /// The leg length at the start, metres.
    pub start_leg_m: f64,
    /// With no command for this long the actuator's watchdog holds the leg, ms.
    pub command_timeout_ms: u64,
    /// The leg length the watchdog holds, metres.
    pub safe_leg_m: f64,
    /// The actuator's force limit, newtons.
    pub max_force_n: f64,
    /// The leg potentiometer.
    pub potentiometer: Potentiometer,
    /// The accelerometer.
    pub accelerometer: Accelerometer,
}

impl Default for HopperConfig {
    fn default() -> Self {
        Self {
            params: HopperParams::default(),
            physics_hz: 100_000.0,
            sensor_hz: 1000.0,
            start_apex_m: 0.80,
            start_leg_m: 0.45,
            command_timeout_ms: 20,
            safe_leg_m: 0.45,
            max_force_n: 2000.0,
            potentiometer: Potentiometer::default(),
            accelerometer: Accelerometer::default(),
        }
    }
}

impl HopperConfig {
    /// Checks the configuration; `Err` names the key (under `hopper.`).
    pub fn validate(&self) -> Result<(), String> {
        self.params
            .validate()
            .map_err(|m| format!("hopper.params.{m}"))?;
        let p = &self.params;
        if !(self.physics_hz.is_finite() && (10_000.0..=1_000_000.0).contains(&self.physics_hz)) {
            return Err("hopper.physics_hz must be between 10000 and 1000000".into());
        }
        if !(self.sensor_hz.is_finite()
            && self.sensor_hz >= 100.0
            && self.sensor_hz * 10.0 <= self.physics_hz)
        {
            return Err(
                "hopper.sensor_hz must be at least 100 and at most a tenth of physics_hz".into(),
            );
        }
        let leg_range = p.leg_set_min_m..=p.leg_set_max_m;
        if !leg_range.contains(&self.start_leg_m) || !leg_range.contains(&self.safe_leg_m) {
            return Err(format!(
                "hopper.start_leg_m and hopper.safe_leg_m must be within the leg settings {}..{}",
                p.leg_set_min_m, p.leg_set_max_m
            ));
        }
        if !(self.start_apex_m.is_finite()
            && self.start_apex_m > self.start_leg_m + p.hip_offset_m
            && self.start_apex_m < 5.0)
        {
            return Err(
                "hopper.start_apex_m must put the foot above the ground, and below 5 m".into(),
            );
        }
        if self.command_timeout_ms == 0 || self.command_timeout_ms > 10_000 {
            return Err("hopper.command_timeout_ms must be between 1 and 10000".into());
        }
        if !(self.max_force_n.is_finite() && self.max_force_n > 0.0) {
            return Err("hopper.max_force_n must be positive".into());
        }
        let pot = &self.potentiometer;
        if !(pot.range_m > p.leg_max_m
            && pot.range_m.is_finite()
            && (8..=24).contains(&pot.bits)
            && pot.noise_m.is_finite()
            && pot.noise_m >= 0.0)
        {
            return Err(
                "hopper.potentiometer: range_m above leg_max_m, bits 8 to 24, noise_m not negative"
                    .into(),
            );
        }
        let acc = &self.accelerometer;
        if ![acc.bias_mps2, acc.bias_walk_mps2, acc.noise_mps2]
            .iter()
            .all(|v| v.is_finite() && v.abs() < 100.0)
            || acc.bias_walk_mps2 < 0.0
            || acc.noise_mps2 < 0.0
        {
            return Err("hopper.accelerometer: finite values, walk and noise not negative".into());
        }
        Ok(())
    }
}

/// Where the hopper plant's output goes.
pub trait HopperSink {
    /// One sensor sample.
    fn sensors(&mut self, msg: HopperSensors);
    /// The ground truth at that sample.
    fn state(&mut self, msg: HopperState);
    /// Something worth a log line.
    fn event(&mut self, event: HopperEvent);
}

/// What the hopper plant reports besides its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HopperEvent {
    /// The watchdog took the leg over: no fresh command.
    WatchdogHolding,
    /// A command arrived again.
    WatchdogReleased,
    /// A stance hit the leg's lower stop.
    BottomedOut,
}

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HopperCommandError {
    /// It answers a sample the plant never took.
    #[error("hopper_cmd answers sensor sample {0}, which was never taken")]
    FutureSample(u64),
    /// Its force is not a number.
    #[error("hopper_cmd leg_force_n {0} is not finite")]
    NotFinite(f64),
}

/// The hopper plant.
#[derive(Debug, Clone)]
pub struct HopperPlant {
    config: HopperConfig,
    body: Body,
    now_ns: u64,
    step_ns: u64,
    /// The next sensor sample's number.
    seq: u64,
    rng: StdRng,
    bias_mps2: f64,
    force_n: f64,
    last_command_ns: Option<u64>,
    holding: bool,
    /// The newest sample a command answered.
    answered: Option<u64>,
    n_commands: u64,
    n_missed: u64,
    last_latency_ns: u64,
    n_apexes: u64,
    last_apex: (f64, u64),
    n_bottomed_out: u64,
}

impl HopperPlant {
    /// A plant at rest at the configured apex at deployment time `now_ns`, its watchdog
    /// holding the leg until a first command arrives.
    pub fn new(config: &HopperConfig, seed: u64, now_ns: u64) -> Self {
        let step_ns = (1e9 / config.physics_hz).round().max(1.0) as u64;
        Self {
            config: *config,
            body: Body::at_apex(config.start_apex_m, config.start_leg_m),
            now_ns,
            step_ns,
            seq: 0,
            rng: StdRng::seed_from_u64(seed),
            bias_mps2: config.accelerometer.bias_mps2,
            force_n: 0.0,
            last_command_ns: None,
            holding: true,
            answered: None,
            n_commands: 0,
            n_missed: 0,
            last_latency_ns: 0,
            n_apexes: 0,
            last_apex: (0.0, 0),
            n_bottomed_out: 0,
        }
    }

    /// The sensor period, ns (deployment time).
    pub fn sample_period_ns(&self) -> u64 {
        (1e9 / self.config.sensor_hz).round() as u64
    }

    /// The body.
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// Physics time, ns.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// Steps the physics up to `now_ns` (whole physics steps) under the command in force.
    pub fn advance_to(&mut self, now_ns: u64, sink: &mut dyn HopperSink) {
        let timeout_ns = self.config.command_timeout_ms * 1_000_000;
        let dt = self.step_ns as f64 * 1e-9;
        let p = self.config.params;
        while self.now_ns + self.step_ns <= now_ns {
            let stale = self
                .last_command_ns
                .is_none_or(|t| self.now_ns.saturating_sub(t) > timeout_ns);
            if stale && !self.holding {
                self.holding = true;
                sink.event(HopperEvent::WatchdogHolding);
            }
            let force = if self.holding {
                p.servo_force(self.config.safe_leg_m, self.body.leg, self.body.leg_rate)
            } else {
                self.force_n
            }
            .clamp(-self.config.max_force_n, self.config.max_force_n);
            let event = self.body.step(&p, force, dt);
            self.now_ns += self.step_ns;
            match event {
                Some(BodyEvent::Apex { height_m }) => {
                    self.n_apexes += 1;
                    self.last_apex = (height_m, self.now_ns);
                }
                Some(BodyEvent::Bottom { .. }) if self.body.bottomed_out => {
                    self.n_bottomed_out += 1;
                    sink.event(HopperEvent::BottomedOut);
                }
                _ => {}
            }
        }
    }

    /// Takes a sensor sample now and publishes it with the ground truth. A sample that goes
    /// out before the previous one was answered is a missed deadline (while commanded).
    pub fn sample(&mut self, sink: &mut dyn HopperSink) {
        if self.seq > 0 && !self.holding && self.answered.is_none_or(|a| a + 1 < self.seq) {
            self.n_missed += 1;
        }
        let period_s = self.sample_period_ns() as f64 * 1e-9;
        let acc = self.config.accelerometer;
        self.bias_mps2 += gaussian(&mut self.rng, acc.bias_walk_mps2 * period_s.sqrt());
        let pot = self.config.potentiometer;
        let lsb = pot.range_m / f64::from(1u32 << pot.bits.min(31));
        let raw = self.body.leg + gaussian(&mut self.rng, pot.noise_m);
        let leg_reading = ((raw / lsb).round() * lsb).clamp(0.0, pot.range_m);
        let p = self.config.params;
        let accel =
            self.body.specific_force(&p) + self.bias_mps2 + gaussian(&mut self.rng, acc.noise_mps2);
        let header = strata_interfaces::msg::Header {
            stamp_ns: self.now_ns,
            seq: self.seq,
        };
        self.seq += 1;
        sink.sensors(HopperSensors {
            header,
            leg_length_m: leg_reading,
            accel_mps2: accel,
            contact: Flag::new(self.body.phase.stance()),
            actuator_holding: Flag::new(self.holding),
            ..Default::default()
        });
        sink.state(HopperState {
            header,
            height_m: self.body.y,
            speed_mps: self.body.vy,
            leg_length_m: self.body.leg,
            last_apex_m: self.last_apex.0,
            last_apex_ns: self.last_apex.1,
            n_apexes: self.n_apexes,
            n_commands: self.n_commands,
            n_missed_deadlines: self.n_missed,
            last_latency_ns: self.last_latency_ns,
            n_bottomed_out: self.n_bottomed_out,
            phase: EnumField::new(phase_message(self.body.phase)),
            actuator_holding: Flag::new(self.holding),
            ..Default::default()
        });
    }

    /// Applies a command arriving at `now_ns` (call [`Self::advance_to`] first); its latency is
    /// `now_ns` less the stamp of the sample it answers.
    pub fn command(
        &mut self,
        cmd: &HopperCommand,
        now_ns: u64,
        sink: &mut dyn HopperSink,
    ) -> Result<(), HopperCommandError> {
        if cmd.sensor_seq >= self.seq {
            return Err(HopperCommandError::FutureSample(cmd.sensor_seq));
        }
        if !cmd.leg_force_n.is_finite() {
            return Err(HopperCommandError::NotFinite(cmd.leg_force_n));
        }
        self.force_n = cmd.leg_force_n;
        self.last_command_ns = Some(self.now_ns);
        self.answered = Some(
            self.answered
                .map_or(cmd.sensor_seq, |a| a.max(cmd.sensor_seq)),
        );
        self.n_commands += 1;
        self.last_latency_ns = now_ns.saturating_sub(cmd.sensor_stamp_ns);
        if self.holding {
            self.holding = false;
            sink.event(HopperEvent::WatchdogReleased);
        }
        Ok(())
    }
}

fn gaussian(rng: &mut StdRng, sigma: f64) -> f64 {
    if sigma > 0.0 {
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}
