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
#[cfg(feature = "service")]
pub mod service;

use strata_core::hopper::HopperParams;

pub use controller::{HopperController, ProfileStep};
#[cfg(feature = "service")]
pub use service::{check_config, Config};

/// The lowest and highest apex a target may ask for, metres above the lift-off height.
pub const TARGET_MARGIN_M: (f64, f64) = (0.02, 1.0);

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

#[cfg(test)]
mod tests;
