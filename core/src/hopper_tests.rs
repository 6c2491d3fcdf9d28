//! The hopper model and controller against the worked numbers of docs/hopper.md (tolerance
//! 1e-4 m).

use super::*;

const TOL: f64 = 1e-4;

/// Hops from an apex with an ideal leg (set at once at each apex), the controller planning at
/// every lift-off for `targets[i]` (the last target repeats). Returns each apex after the start
/// and the leg setting each touchdown used.
fn hops(
    p: &HopperParams,
    variant: Variant,
    start_apex: f64,
    start_leg: f64,
    targets: &[f64],
    n: usize,
) -> (Vec<f64>, Vec<f64>) {
    let mut body = Body::at_apex(start_apex, start_leg);
    let mut pending = start_leg;
    let mut last_leg = start_leg;
    let (mut apexes, mut legs) = (Vec::new(), Vec::new());
    let mut liftoffs = 0;
    let mut steps = 0u64;
    while apexes.len() < n {
        steps += 1;
        assert!(steps < 100_000_000, "no hop");
        match body.step(p, 0.0, 1e-5) {
            Some(BodyEvent::Touchdown { leg_m, .. }) => {
                legs.push(leg_m);
                last_leg = leg_m;
            }
            Some(BodyEvent::LiftOff {
                speed_minus_mps, ..
            }) => {
                let target = targets[liftoffs.min(targets.len() - 1)];
                liftoffs += 1;
                pending = plan_liftoff(p, variant, speed_minus_mps, target, last_leg).leg_set_m;
            }
            Some(BodyEvent::Apex { height_m }) => {
                apexes.push(height_m);
                body.leg = pending;
            }
            _ => {}
        }
    }
    (apexes, legs)
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:.6}, want {want:.6} (±{tol})"
    );
}

#[test]
fn the_frictionless_closed_form_gives_the_worked_settings_and_the_simulator_settles_on_them() {
    let p = HopperParams {
        damping_nspm: 0.0,
        ..Default::default()
    };
    for (apex, want) in [(0.75, 0.48430), (0.80, 0.47895), (0.90, 0.46806)] {
        let l = frictionless_leg_setting(&p, apex).expect("a root");
        close(&format!("closed form at {apex}"), l, want, TOL);
        let (apexes, legs) = hops(&p, Variant::Bisection, apex, 0.45, &[apex], 12);
        close("settled leg", *legs.last().unwrap(), want, TOL);
        close("settled apex", *apexes.last().unwrap(), apex, TOL);
    }
}

#[test]
fn the_damped_steady_hop_at_080_has_the_worked_numbers() {
    let p = HopperParams::default();
    let (_, legs) = hops(&p, Variant::Bisection, 0.80, 0.45, &[0.80], 4);
    let l_set = *legs.last().unwrap();
    close("l_set", l_set, 0.44826, TOL);
    // One stance from the steady touchdown, event by event.
    let mut body = Body::at_apex(0.80, l_set);
    let (mut v_td, mut bottom, mut v_minus, mut v_plus) = (None, None, None, None);
    while v_plus.is_none() {
        match body.step(&p, 0.0, 1e-5) {
            Some(BodyEvent::Touchdown { speed_mps, .. }) => v_td = Some(speed_mps),
            Some(BodyEvent::Bottom { leg_m }) => bottom = Some(leg_m),
            Some(BodyEvent::LiftOff {
                speed_minus_mps,
                speed_plus_mps,
            }) => {
                v_minus = Some(speed_minus_mps);
                v_plus = Some(speed_plus_mps);
            }
            _ => {}
        }
    }
    close("touchdown speed", v_td.unwrap(), -2.2224, TOL);
    close("bottom leg", bottom.unwrap(), 0.2958, TOL);
    close(
        "lift-off speed before the stop",
        v_minus.unwrap(),
        2.1790,
        TOL,
    );
    close(
        "lift-off speed after the stop",
        v_plus.unwrap(),
        1.9809,
        TOL,
    );
    for (apex, want) in [(0.90, 0.41182), (0.75, 0.46420)] {
        let (_, legs) = hops(&p, Variant::Bisection, apex, 0.45, &[apex], 5);
        close(
            &format!("steady l_set at {apex}"),
            *legs.last().unwrap(),
            want,
            TOL,
        );
    }
}

#[test]
fn the_bisection_settles_a_step_in_one_hop_and_saturates_going_down() {
    let p = HopperParams::default();
    // Start at 0.80 with the leg at 0.45: the first lift-off plans for 0.80, the next three for
    // 0.90, the rest for 0.75. Apex k follows the touchdown on leg k.
    let targets = [0.80, 0.90, 0.90, 0.90, 0.75];
    let (apexes, legs) = hops(&p, Variant::Bisection, 0.80, 0.45, &targets, 10);
    let want_apex = [
        0.79803, 0.80000, 0.90000, 0.90000, 0.90000, 0.81194, 0.75661, 0.75000, 0.75000,
    ];
    for (i, (got, want)) in apexes.iter().zip(want_apex).enumerate() {
        close(&format!("apex {i}"), *got, want, TOL);
    }
    close("transition l_set up", legs[2], 0.33493, TOL);
    close("steady l_set at 0.90", legs[3], 0.41182, TOL);
    close("saturated l_set", legs[5], 0.49, 1e-12);
    close("saturated l_set again", legs[6], 0.49, 1e-12);
    close("l_set landing at 0.75", legs[7], 0.46762, TOL);
    close("steady l_set at 0.75", legs[8], 0.46420, TOL);
}

#[test]
fn the_papers_variant_ripples_with_period_two() {
    let p = HopperParams::default();
    let (apexes, _) = hops(&p, Variant::Paper, 0.80, 0.45, &[0.80], 4);
    for (i, (got, want)) in apexes
        .iter()
        .zip([0.79803, 0.80136, 0.79847, 0.80142])
        .enumerate()
    {
        close(&format!("paper apex {i}"), *got, want, TOL);
    }
    // It keeps rippling where the bisection has settled.
    let (apexes, _) = hops(&p, Variant::Paper, 0.80, 0.45, &[0.80], 12);
    let ripple = apexes[8..]
        .iter()
        .map(|a| (a - 0.80).abs())
        .fold(0.0, f64::max);
    assert!(ripple > 1e-3, "the paper's variant settled: {ripple}");
}

#[test]
fn the_papers_variant_diverges_at_075() {
    let p = HopperParams::default();
    // From the steady hop, the paper's ripple grows by about 40 % every two hops.
    let (apexes, _) = hops(&p, Variant::Paper, 0.75, 0.4642, &[0.75], 30);
    let error = |a: &[f64]| a.iter().map(|a| (a - 0.75).abs()).fold(0.0, f64::max);
    let (early, late) = (error(&apexes[..4]), error(&apexes[26..]));
    assert!(
        late > 5e-4 && late > 50.0 * early,
        "early {early}, late {late}: {apexes:?}"
    );
    let (apexes, _) = hops(&p, Variant::Bisection, 0.75, 0.4642, &[0.75], 30);
    assert!(
        apexes[2..].iter().all(|a| (a - 0.75).abs() < TOL),
        "{apexes:?}"
    );
}

#[test]
fn the_flight_servo_has_the_worked_poles_and_residuals() {
    let p = HopperParams::default();
    let (slow, fast) = p.servo_poles();
    close("slow pole", slow, -43.85, 0.01);
    close("fast pole", fast, -456.16, 0.01);
    // High in the air, so the 0.1 s of the step response is all flight.
    let mut body = Body::at_apex(100.0, 0.5);
    let mut residual_after = |steps: usize| {
        for _ in 0..steps {
            let f = p.servo_force(0.44826, body.leg, body.leg_rate);
            assert_eq!(body.step(&p, f, 1e-5), None);
        }
        body.leg - 0.44826
    };
    close("residual at 50 ms", residual_after(5000), 0.0064, 0.0001);
    close("residual at 100 ms", residual_after(5000), 0.00071, 0.00002);
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let p = HopperParams {
        body_mass_kg: f64::NAN,
        ..Default::default()
    };
    assert!(p.validate().unwrap_err().contains("body_mass_kg"));
    let p = HopperParams {
        leg_set_max_m: 0.6,
        ..Default::default()
    };
    assert!(p.validate().unwrap_err().contains("leg_set_max_m"));
    assert!(HopperParams::default().validate().is_ok());
}
