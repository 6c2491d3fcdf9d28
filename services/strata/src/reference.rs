//! Reference data written by others (Moving AI's published maps, the OptiOdom runs, Carmen laser
//! logs) is never part of the repository: commands that check Strata against it find it through
//! one environment variable, [`VAR`], naming a folder laid out as `movingai/`,
//! `odometry/optiodom/` and `carmen/`.

use std::path::PathBuf;

/// The variable naming the reference data folder.
pub const VAR: &str = "STRATA_REFERENCE_DATA";

/// `$STRATA_REFERENCE_DATA/<sub>`, when the variable is set and that folder exists.
pub fn dir(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os(VAR)?;
    let dir = PathBuf::from(root).join(sub);
    dir.is_dir().then_some(dir)
}
