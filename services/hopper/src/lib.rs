//! `strata-hopper`: the hopper controller process (`service = "hopper_control"`) for the
//! simulator's hopper plant (or a real one with the same sensors).
//!
//! Once per sensor sample (1 kHz): the phase from the sensors only ([`estimator`]), the flight
//! leg servo `F = K_p (l_set − l) − K_d l̇`, and at every lift-off the leg setting for the next
//! touchdown ([`strata_core::hopper::plan_liftoff`]) for the apex height the profile or
//! `hopper_target` asks for ([`controller`]). It declares the deployment's job done (`job_done`)
//! when the profile has been hopped.

#![warn(missing_docs)]

pub mod controller;
pub mod estimator;
pub mod service;

use serde::Deserialize;
use strata_core::hopper::{HopperParams, Variant};
use strata_runtime::config::FileError;
use strata_runtime::manifest::ProcessSpec;
use strata_runtime::realtime::RealtimeConfig;

pub use controller::{HopperController, ProfileStep};

/// The lowest and highest apex a target may ask for, metres above the lift-off height.
pub const TARGET_MARGIN_M: (f64, f64) = (0.02, 1.0);

/// `[process.config]` of a hopper_control process.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The hopper's model (the same as the plant's).
    pub params: HopperParams,
    /// How the leg setting is solved for.
    pub variant: Variant,
    /// The apex heights to hop, in order; the last one is held after the profile ends.
    pub profile: Vec<ProfileStep>,
    /// Real-time scheduling for the loop.
    pub realtime: RealtimeConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            params: HopperParams::default(),
            variant: Variant::Bisection,
            profile: vec![ProfileStep {
                apex_m: 0.80,
                hops: 10,
            }],
            realtime: RealtimeConfig::default(),
        }
    }
}

impl Config {
    /// Checks the configuration; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.params.validate().map_err(|m| format!("params.{m}"))?;
        self.realtime.validate()?;
        if self.profile.is_empty() {
            return Err("profile must have at least one step".into());
        }
        for (i, step) in self.profile.iter().enumerate() {
            check_target(&self.params, step.apex_m).map_err(|m| format!("profile[{i}]: {m}"))?;
            if step.hops == 0 || step.hops > 100_000 {
                return Err(format!("profile[{i}].hops must be 1 to 100000"));
            }
        }
        Ok(())
    }
}

/// Whether the hopper can aim at `apex_m`.
pub fn check_target(params: &HopperParams, apex_m: f64) -> Result<(), String> {
    let lo = params.liftoff_height_m() + TARGET_MARGIN_M.0;
    let hi = params.liftoff_height_m() + TARGET_MARGIN_M.1;
    if apex_m.is_finite() && (lo..=hi).contains(&apex_m) {
        Ok(())
    } else {
        Err(format!(
            "apex_m {apex_m} is outside {lo:.2}..{hi:.2} m (from just above the lift-off height to 1 m over it)"
        ))
    }
}

/// Parses and validates a hopper_control process's configuration.
pub fn check_config(spec: &ProcessSpec) -> Result<Config, FileError> {
    spec.parse_checked(Config::validate)
}

#[cfg(test)]
mod tests;
