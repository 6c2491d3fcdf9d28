//! UMBmark odometry calibration (Borenstein & Feng 1996; Maddahi et al.; docs/odometry.md). Pure.
//!
//! From the end-pose errors (ground truth − odometry) of n clockwise and n counter-clockwise
//! runs around a square of side L, it estimates the wheelbase error (type A, α) and the
//! wheel-diameter ratio (type B, β → E_d) and gives corrected parameters that keep the mean
//! wheel diameter.

/// Which wheelbase enters E_d = (R + b/2)/(R − b/2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdWheelbase {
    /// The nominal wheelbase (Borenstein & Feng; docs/odometry.md case U1).
    #[default]
    Nominal,
    /// The corrected wheelbase E_b·b (the OptiOdom published answers).
    Corrected,
}

/// The robot's parameters before calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// Square side, metres.
    pub side_m: f64,
    /// Wheelbase used by odometry, metres.
    pub wheelbase_m: f64,
    /// Left wheel diameter used by odometry, metres.
    pub left_diameter_m: f64,
    /// Right wheel diameter used by odometry, metres.
    pub right_diameter_m: f64,
}

/// End errors (x, y) of each run, metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Runs {
    /// Clockwise runs.
    pub cw: Vec<(f64, f64)>,
    /// Counter-clockwise runs.
    pub ccw: Vec<(f64, f64)>,
}

/// The result of one UMBmark evaluation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Calibration {
    /// Wheelbase error angle per 90° turn, rad (positive: under-rotation).
    pub alpha_rad: f64,
    /// Heading error per leg from unequal wheels, rad.
    pub beta_rad: f64,
    /// Radius of the curved legs, metres.
    pub radius_m: f64,
    /// Wheelbase correction factor.
    pub e_b: f64,
    /// Wheel diameter ratio D_R / D_L.
    pub e_d: f64,
    /// Corrected wheelbase, metres.
    pub b_m: f64,
    /// Corrected right wheel diameter, metres.
    pub d_right_m: f64,
    /// Corrected left wheel diameter, metres.
    pub d_left_m: f64,
    /// Centre of gravity of the clockwise errors, metres.
    pub cg_cw_m: (f64, f64),
    /// Centre of gravity of the counter-clockwise errors, metres.
    pub cg_ccw_m: (f64, f64),
    /// E_max,syst = max(|cg_cw|, |cg_ccw|), metres.
    pub e_max_syst_m: f64,
    /// Mean radial error of the clockwise runs, metres.
    pub mean_radial_cw_m: f64,
    /// Mean radial error of the counter-clockwise runs, metres.
    pub mean_radial_ccw_m: f64,
    /// Which wheelbase entered E_d.
    pub ed_wheelbase: EdWheelbase,
}

/// The runs cannot be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UmbmarkError {
    /// No runs in one direction.
    #[error("no {0} runs")]
    NoRuns(&'static str),
    /// A number is not finite or a parameter not positive.
    #[error("{0}")]
    Invalid(String),
}

fn centroid(errors: &[(f64, f64)]) -> (f64, f64) {
    let n = errors.len() as f64;
    let (sx, sy) = errors
        .iter()
        .fold((0.0, 0.0), |(ax, ay), &(x, y)| (ax + x, ay + y));
    (sx / n, sy / n)
}

fn mean_radial(errors: &[(f64, f64)]) -> f64 {
    errors.iter().map(|&(x, y)| x.hypot(y)).sum::<f64>() / errors.len() as f64
}

/// Evaluates the runs against the nominal parameters.
pub fn calibrate(
    nominal: &Nominal,
    runs: &Runs,
    ed_wheelbase: EdWheelbase,
) -> Result<Calibration, UmbmarkError> {
    if runs.cw.is_empty() {
        return Err(UmbmarkError::NoRuns("clockwise"));
    }
    if runs.ccw.is_empty() {
        return Err(UmbmarkError::NoRuns("counter-clockwise"));
    }
    let params = [
        nominal.side_m,
        nominal.wheelbase_m,
        nominal.left_diameter_m,
        nominal.right_diameter_m,
    ];
    if !params.iter().all(|v| v.is_finite() && *v > 0.0) {
        return Err(UmbmarkError::Invalid(
            "side, wheelbase and diameters must be positive numbers".into(),
        ));
    }
    if !runs
        .cw
        .iter()
        .chain(&runs.ccw)
        .all(|(x, y)| x.is_finite() && y.is_finite())
    {
        return Err(UmbmarkError::Invalid(
            "an end error is not a finite number".into(),
        ));
    }
    let l = nominal.side_m;
    let cg_cw = centroid(&runs.cw);
    let cg_ccw = centroid(&runs.ccw);
    let alpha = (cg_cw.0 + cg_ccw.0) / (-4.0 * l);
    let beta = (cg_cw.0 - cg_ccw.0) / (-4.0 * l);
    let e_b = std::f64::consts::FRAC_PI_2 / (std::f64::consts::FRAC_PI_2 - alpha);
    let b_new = e_b * nominal.wheelbase_m;
    let (radius, e_d) = if beta.abs() < 1e-15 {
        (f64::INFINITY, 1.0)
    } else {
        let radius = (l / 2.0) / (beta / 2.0).sin();
        let b = match ed_wheelbase {
            EdWheelbase::Nominal => nominal.wheelbase_m,
            EdWheelbase::Corrected => b_new,
        };
        (radius, (radius + b / 2.0) / (radius - b / 2.0))
    };
    let d_mean = (nominal.left_diameter_m + nominal.right_diameter_m) / 2.0;
    // The ratio found is relative to the diameters odometry used: apply it on top of them.
    let ratio_before = nominal.right_diameter_m / nominal.left_diameter_m;
    let ratio = ratio_before * e_d;
    Ok(Calibration {
        alpha_rad: alpha,
        beta_rad: beta,
        radius_m: radius,
        e_b,
        e_d,
        b_m: b_new,
        d_right_m: 2.0 * d_mean / (1.0 + 1.0 / ratio),
        d_left_m: 2.0 * d_mean / (1.0 + ratio),
        cg_cw_m: cg_cw,
        cg_ccw_m: cg_ccw,
        e_max_syst_m: cg_cw.0.hypot(cg_cw.1).max(cg_ccw.0.hypot(cg_ccw.1)),
        mean_radial_cw_m: mean_radial(&runs.cw),
        mean_radial_ccw_m: mean_radial(&runs.ccw),
        ed_wheelbase,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u1() -> (Nominal, Runs) {
        (
            Nominal {
                side_m: 4.0,
                wheelbase_m: 0.5,
                left_diameter_m: 0.1,
                right_diameter_m: 0.1,
            },
            Runs {
                cw: vec![(-0.250, -0.210)],
                ccw: vec![(-0.050, 0.170)],
            },
        )
    }

    #[track_caller]
    fn close(got: f64, want: f64, tol: f64) {
        assert!((got - want).abs() <= tol, "got {got}, want {want}");
    }

    #[test]
    fn case_u1_given_centroids() {
        let (nominal, runs) = u1();
        let c = calibrate(&nominal, &runs, EdWheelbase::Nominal).unwrap();
        close(c.alpha_rad, 0.018750, 1e-9);
        close(c.beta_rad, 0.012500, 1e-9);
        close(c.radius_m, 320.0021, 1e-4);
        close(c.e_d, 1.0015637, 1e-7);
        close(c.e_b, 1.0120808, 1e-7);
        close(c.b_m, 0.5060404, 1e-7);
        close(c.d_left_m, 0.0999219, 1e-7);
        close(c.d_right_m, 0.1000781, 1e-7);
        close(c.e_max_syst_m, 0.326497, 1e-6);
        // The OptiOdom variant puts the corrected wheelbase into E_d.
        let v = calibrate(&nominal, &runs, EdWheelbase::Corrected).unwrap();
        close(v.e_d, 1.0015826, 1e-7);
    }

    #[test]
    fn case_u2_simulated_robot() {
        let nominal = Nominal {
            side_m: 4.0,
            wheelbase_m: 0.5,
            left_diameter_m: 0.1,
            right_diameter_m: 0.1,
        };
        let runs = Runs {
            cw: vec![(-0.296743, -0.342096)],
            ccw: vec![(0.066689, -0.063534)],
        };
        let c = calibrate(&nominal, &runs, EdWheelbase::Nominal).unwrap();
        close(c.alpha_rad.to_degrees(), 0.823821, 1e-4 * 0.823821);
        close(c.beta_rad.to_degrees(), 1.301445, 1e-4 * 1.301445);
        close(c.e_d, 1.0028433, 1e-4);
        close(c.e_b, 1.0092381, 1e-4);
        close(c.e_max_syst_m, 0.452865, 1e-5);
    }

    #[test]
    fn missing_or_bad_runs_are_errors() {
        let (nominal, mut runs) = u1();
        runs.ccw.clear();
        assert_eq!(
            calibrate(&nominal, &runs, EdWheelbase::Nominal),
            Err(UmbmarkError::NoRuns("counter-clockwise"))
        );
        let (nominal, mut runs) = u1();
        runs.cw[0].0 = f64::NAN;
        assert!(calibrate(&nominal, &runs, EdWheelbase::Nominal).is_err());
    }
}
