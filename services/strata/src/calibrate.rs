//! `strata calibrate umbmark`: UMBmark odometry calibration from recorded runs.

use std::path::PathBuf;

use anyhow::Context;
use strata_motion::odometry::Integration;
use strata_motion::optiodom;
use strata_motion::umbmark::{self, EdWheelbase};

/// Dead-reckoning rule, as a command-line value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IntegrationArg {
    /// Exact circular arcs.
    ExactArc,
    /// Midpoint heading (OptiOdom's published answers).
    Midpoint,
}

/// Which wheelbase enters E_d, as a command-line value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EdWheelbaseArg {
    /// The nominal wheelbase (Borenstein & Feng).
    Nominal,
    /// The corrected wheelbase (OptiOdom's published answers).
    Corrected,
}

/// Options of `strata calibrate umbmark`.
#[derive(Debug, Clone, clap::Args)]
pub struct UmbmarkOptions {
    /// A recorded bidirectional square test in the OptiOdom format (a folder).
    #[arg(long, required_unless_present = "sim", conflicts_with = "sim")]
    pub data: Option<PathBuf>,
    /// Drive the test in simulation with this manifest's sim and motion processes.
    #[arg(long)]
    pub sim: Option<PathBuf>,
    /// Square side, metres (--sim).
    #[arg(long, default_value_t = 4.0)]
    pub side_m: f64,
    /// Runs per direction (--sim).
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Calibration passes at most; a later pass runs only when the target is missed (--sim).
    #[arg(long, default_value_t = 2)]
    pub passes: usize,
    /// Improvement in both directions that ends the iteration, percent (--sim).
    #[arg(long, default_value_t = 90.0)]
    pub target_pct: f64,
    /// Deployment time scale of the runs (--sim).
    #[arg(long, default_value_t = 5.0)]
    pub time_scale: f64,
    /// Calibration file to write (--sim); motion control loads it via `calibration_file`.
    #[arg(long, default_value = "calibration.toml")]
    pub output: PathBuf,
    /// Plot of the end points before and after (--sim), PNG.
    #[arg(long, default_value = "umbmark.png")]
    pub plot: PathBuf,
    /// Dead reckoning rule for the recorded ticks.
    #[arg(long, value_enum, default_value = "midpoint")]
    pub integration: IntegrationArg,
    /// Wheelbase used in E_d.
    #[arg(long, value_enum, default_value = "corrected")]
    pub ed_wheelbase: EdWheelbaseArg,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `strata calibrate umbmark`.
pub fn umbmark(options: &UmbmarkOptions) -> anyhow::Result<()> {
    match (&options.data, &options.sim) {
        (Some(data), _) => umbmark_data(options, data),
        (None, Some(manifest)) => {
            crate::calibrate_sim::umbmark_sim(&crate::calibrate_sim::SimOptions {
                manifest: manifest.clone(),
                side_m: options.side_m,
                runs: options.runs,
                passes: options.passes,
                target_pct: options.target_pct,
                time_scale: options.time_scale,
                output: options.output.clone(),
                plot: options.plot.clone(),
                json: options.json,
            })
        }
        (None, None) => anyhow::bail!("give --data <folder> or --sim <manifest>"),
    }
}

fn umbmark_data(options: &UmbmarkOptions, data: &std::path::Path) -> anyhow::Result<()> {
    let recording = optiodom::load(data)?;
    let integration = match options.integration {
        IntegrationArg::ExactArc => Integration::ExactArc,
        IntegrationArg::Midpoint => Integration::Midpoint,
    };
    let ed = match options.ed_wheelbase {
        EdWheelbaseArg::Nominal => EdWheelbase::Nominal,
        EdWheelbaseArg::Corrected => EdWheelbase::Corrected,
    };
    let runs = recording.end_errors(integration);
    let c = umbmark::calibrate(&recording.nominal, &runs, ed)
        .with_context(|| format!("UMBmark on {}", data.display()))?;
    let convention = serde_json::json!({
        "integration": match integration { Integration::ExactArc => "exact_arc", Integration::Midpoint => "midpoint" },
        "ed_wheelbase": match ed { EdWheelbase::Nominal => "nominal", EdWheelbase::Corrected => "corrected" },
    });
    if options.json {
        println!(
            "{}",
            serde_json::json!({
                "dataset": recording.id,
                "alpha_rad": c.alpha_rad,
                "beta_rad": c.beta_rad,
                "e_b": c.e_b,
                "e_d": c.e_d,
                "b_m": c.b_m,
                "d_right_m": c.d_right_m,
                "d_left_m": c.d_left_m,
                "e_max_syst_m": c.e_max_syst_m,
                "runs_cw": runs.cw.len(),
                "runs_ccw": runs.ccw.len(),
                "convention": convention,
            })
        );
        return Ok(());
    }
    let n = &recording.nominal;
    println!(
        "UMBmark on {} ({} CW + {} CCW runs, square {} m)",
        recording.id,
        runs.cw.len(),
        runs.ccw.len(),
        n.side_m
    );
    println!(
        "convention: {} dead reckoning, E_d with the {} wheelbase",
        convention["integration"].as_str().unwrap_or_default(),
        convention["ed_wheelbase"].as_str().unwrap_or_default()
    );
    println!(
        "  alpha  = {:+.6} rad ({:+.4}°)",
        c.alpha_rad,
        c.alpha_rad.to_degrees()
    );
    println!(
        "  beta   = {:+.6} rad ({:+.4}°)",
        c.beta_rad,
        c.beta_rad.to_degrees()
    );
    println!("  E_b    = {:.7}", c.e_b);
    println!("  E_d    = {:.7}", c.e_d);
    println!("  b      = {:.6} m (nominal {:.6})", c.b_m, n.wheelbase_m);
    println!(
        "  D_R    = {:.6} m (nominal {:.6})",
        c.d_right_m, n.right_diameter_m
    );
    println!(
        "  D_L    = {:.6} m (nominal {:.6})",
        c.d_left_m, n.left_diameter_m
    );
    println!("  E_max,syst before calibration = {:.6} m", c.e_max_syst_m);
    Ok(())
}
