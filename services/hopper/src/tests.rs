//! The estimator and controller on the model itself, sampled at 1 kHz with ideal sensors.

use strata_core::hopper::{Body, BodyEvent, HopperParams, Phase};

use crate::controller::HopperController;
use crate::estimator::{PhaseEstimator, Sample, Transition};
use crate::ProfileStep;

fn sample(body: &Body, p: &HopperParams, t_s: f64) -> Sample {
    Sample {
        t_s,
        leg_m: body.leg,
        accel_mps2: body.specific_force(p),
        contact: body.phase.stance(),
    }
}

#[test]
fn the_phase_is_unknown_until_a_touchdown_and_the_liftoff_speed_is_estimated_within_2_mm_s() {
    let p = HopperParams::default();
    let mut body = Body::at_apex(0.80, 0.44826);
    let mut est = PhaseEstimator::new(p);
    let (mut true_speed, mut estimated) = (None, None);
    let mut t = 0.0;
    while estimated.is_none() {
        for _ in 0..100 {
            if let Some(BodyEvent::LiftOff {
                speed_minus_mps, ..
            }) = body.step(&p, 0.0, 1e-5)
            {
                true_speed = Some(speed_minus_mps);
            }
        }
        t += 1e-3;
        let before = est.phase();
        match est.update(sample(&body, &p, t)) {
            Some(Transition::LiftOff {
                speed_minus_mps, ..
            }) => estimated = Some(speed_minus_mps),
            Some(Transition::Touchdown { .. }) => assert_eq!(before, None),
            _ => {}
        }
        if !body.phase.stance() && true_speed.is_none() {
            assert_eq!(est.phase(), None, "flight before any touchdown is unknown");
        }
        assert!(t < 2.0, "no lift-off estimated");
    }
    let (truth, est_v) = (true_speed.unwrap(), estimated.unwrap());
    assert!(
        (truth - est_v).abs() < 2e-3,
        "true {truth}, estimated {est_v}"
    );
    assert_eq!(est.phase(), Some(Phase::Ascent));
}

#[test]
fn the_controller_commands_nothing_before_it_knows_the_phase_and_declares_the_profile_done() {
    let p = HopperParams::default();
    let profile = vec![ProfileStep {
        apex_m: 0.85,
        hops: 3,
    }];
    let mut c = HopperController::new(p, Default::default(), profile);
    let mut body = Body::at_apex(0.80, 0.45);
    let mut t = 0.0;
    let mut force = 0.0;
    let mut commanded = false;
    while !c.profile_done() {
        for _ in 0..100 {
            body.step(&p, force, 1e-5);
        }
        t += 1e-3;
        let out = c.step(sample(&body, &p, t));
        match out.force_n {
            Some(f) => {
                force = f;
                commanded = true;
            }
            None => assert!(!commanded, "a command, then none"),
        }
        assert!(t < 10.0, "the profile never ended");
    }
    assert_eq!(c.profile_progress(), (3, 3));
}
