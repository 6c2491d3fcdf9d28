//! Potential field (Khatib; Siegwart & Nourbakhsh 2004; docs/local-avoidance.md). Pure.

/// Field gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldGains {
    /// Attraction gain.
    pub k_att: f64,
    /// Repulsion gain.
    pub k_rep: f64,
    /// Influence distance of obstacles, metres.
    pub rho0_m: f64,
}

/// The force (−∇U) and potential U at `q`, with the closest obstacle point taken from
/// `obstacles`.
pub fn field(
    q: (f64, f64),
    goal: (f64, f64),
    obstacles: &[(f64, f64)],
    g: FieldGains,
) -> ((f64, f64), f64) {
    let mut force = (-g.k_att * (q.0 - goal.0), -g.k_att * (q.1 - goal.1));
    let mut u = 0.5 * g.k_att * ((q.0 - goal.0).powi(2) + (q.1 - goal.1).powi(2));
    let closest = obstacles
        .iter()
        .map(|&o| (o, (q.0 - o.0).hypot(q.1 - o.1)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((o, rho)) = closest {
        if rho < g.rho0_m && rho > 1e-9 {
            let k = 1.0 / rho - 1.0 / g.rho0_m;
            u += 0.5 * g.k_rep * k * k;
            let scale = g.k_rep * k / (rho * rho) / rho;
            force.0 += scale * (q.0 - o.0);
            force.1 += scale * (q.1 - o.1);
        }
    }
    (force, u)
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: FieldGains = FieldGains {
        k_att: 1.0,
        k_rep: 1.0,
        rho0_m: 2.0,
    };

    #[test]
    fn case_e1_forces_and_potentials() {
        let ((fx, fy), u) = field((1.0, 1.0), (5.0, 1.0), &[(2.0, 2.0)], G);
        assert!(
            (fx - 3.926777).abs() < 1e-6
                && (fy + 0.073223).abs() < 1e-6
                && (u - 8.021447).abs() < 1e-6
        );
        let ((fx, fy), u) = field((3.0, 1.0), (5.0, 1.0), &[(2.0, 2.0)], G);
        assert!(
            (fx - 2.073223).abs() < 1e-6
                && (fy + 0.073223).abs() < 1e-6
                && (u - 2.021447).abs() < 1e-6
        );
    }

    #[test]
    fn case_e2_local_minimum() {
        // Goal (4, 0) behind the obstacle (2, 0): descending from the left stops at x = 1.363025.
        let mut x = 0.0f64;
        for _ in 0..200_000 {
            let ((fx, _), _) = field((x, 0.0), (4.0, 0.0), &[(2.0, 0.0)], G);
            x += 1e-3 * fx;
        }
        assert!((x - 1.363025).abs() < 1e-5, "{x}");
        let ((fx, _), _) = field((1.363025, 0.0), (4.0, 0.0), &[(2.0, 0.0)], G);
        assert!(fx.abs() < 1e-4, "F = 0 there: {fx}");
    }
}
