//! What the benchmarks that measure a running deployment share on their command line.

use std::path::PathBuf;

/// `--manifest` and `--seconds` of `bench motion`, `bench record` and `bench isolation`.
#[derive(Debug, Clone, clap::Args)]
pub struct MeasuredDeployment {
    /// The deployment to measure (each bench says which processes it needs).
    #[arg(long, default_value = "deploy/robot.toml")]
    pub manifest: PathBuf,
    /// Measuring time (per run, or per state for `bench isolation`), wall seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
}
