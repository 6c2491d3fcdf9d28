//! Small plane-geometry helpers the behaviors share. Pure.

use std::f64::consts::{PI, TAU};

/// `a` wrapped to [−π, π).
pub(crate) fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Euclidean distance.
pub(crate) fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}
