//! The hopper controller's cycle, one call per sensor sample: the phase estimate, the height
//! controller at every lift-off, the flight leg servo. Pure: the service feeds it samples and
//! publishes what it returns.

use serde::{Deserialize, Serialize};
use strata_core::hopper::{plan_liftoff, HopperParams, LiftOffPlan, Phase, Variant};

use crate::estimator::{PhaseEstimator, Sample, Transition};

/// One step of a height profile: hop at `apex_m` for `hops` hops.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileStep {
    /// Apex height, metres.
    pub apex_m: f64,
    /// Hops at it.
    pub hops: u32,
}

/// Where the targets come from.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    /// The profile.
    Profile,
    /// A target from `hopper_target`: the profile is over.
    Manual(f64),
}

/// What the height controller is asked at a lift-off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    /// The estimated lift-off speed before the stop's impact, m/s.
    pub liftoff_speed_mps: f64,
    /// The apex the next lift-off should reach, metres.
    pub target_m: f64,
    /// The last touchdown's leg length, metres.
    pub previous_leg_m: f64,
}

impl PlanRequest {
    /// Solves it (milliseconds of work: off the 1 kHz loop in the service).
    pub fn solve(&self, params: &HopperParams, variant: Variant) -> LiftOffPlan {
        plan_liftoff(
            params,
            variant,
            self.liftoff_speed_mps,
            self.target_m,
            self.previous_leg_m,
        )
    }
}

/// How plans are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planning {
    /// In [`HopperController::step`] (tests, the in-process benchmark).
    Inline,
    /// By the caller: `step` hands out a [`PlanRequest`] and [`HopperController::apply_plan`]
    /// takes the answer; until it comes the leg stays at full length.
    Deferred,
}

/// What one cycle decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The leg actuator's force; `None` while the phase is unknown (nothing is commanded).
    pub force_n: Option<f64>,
    /// What the sample revealed.
    pub transition: Option<Transition>,
    /// The plan, at a lift-off ([`Planning::Inline`]).
    pub plan: Option<LiftOffPlan>,
    /// The plan to make, at a lift-off ([`Planning::Deferred`]).
    pub plan_request: Option<PlanRequest>,
}

/// The hopper controller.
#[derive(Debug, Clone)]
pub struct HopperController {
    params: HopperParams,
    variant: Variant,
    estimator: PhaseEstimator,
    profile: Vec<ProfileStep>,
    source: Source,
    /// Lift-offs planned under the profile.
    planned: u32,
    /// Apexes flown on a leg the profile planned.
    flown: u32,
    leg_set_m: f64,
    last_touchdown_leg_m: f64,
    /// The target of the setting being flown to touchdown now, and of the flight under way.
    next_target_m: Option<f64>,
    flight_target_m: Option<f64>,
    last_plan: Option<LiftOffPlan>,
    last_liftoff_speed: f64,
    n_liftoffs: u64,
    planning: Planning,
    /// A deferred plan not yet applied.
    plan_pending: bool,
}

impl HopperController {
    /// A controller hopping `profile` (at least one step) with `variant`.
    pub fn new(params: HopperParams, variant: Variant, profile: Vec<ProfileStep>) -> Self {
        Self {
            params,
            variant,
            estimator: PhaseEstimator::new(params),
            profile,
            source: Source::Profile,
            planned: 0,
            flown: 0,
            leg_set_m: 0.5 * (params.leg_set_min_m + params.leg_set_max_m),
            last_touchdown_leg_m: 0.5 * (params.leg_set_min_m + params.leg_set_max_m),
            next_target_m: None,
            flight_target_m: None,
            last_plan: None,
            last_liftoff_speed: 0.0,
            n_liftoffs: 0,
            planning: Planning::Inline,
            plan_pending: false,
        }
    }

    /// The same, with plans made as `planning` says.
    pub fn with_planning(mut self, planning: Planning) -> Self {
        self.planning = planning;
        self
    }

    /// Takes a deferred plan's answer.
    pub fn apply_plan(&mut self, plan: LiftOffPlan) {
        self.estimator.expect_apex(plan.predicted_apex_m);
        self.leg_set_m = plan.leg_set_m;
        self.last_plan = Some(plan);
        self.plan_pending = false;
    }

    /// The profile's total hops.
    pub fn profile_hops(&self) -> u32 {
        self.profile.iter().map(|s| s.hops).sum()
    }

    /// The profile step the next lift-off plans for (the last one once all are planned).
    pub fn profile_step(&self) -> usize {
        let mut left = self.planned;
        for (i, s) in self.profile.iter().enumerate() {
            if left < s.hops {
                return i;
            }
            left -= s.hops;
        }
        self.profile.len().saturating_sub(1)
    }

    /// The apex height the next lift-off plans for.
    pub fn target_m(&self) -> f64 {
        match self.source {
            Source::Manual(t) => t,
            Source::Profile => self
                .profile
                .get(self.profile_step())
                .map_or(self.params.apex_after_liftoff(0.0), |s| s.apex_m),
        }
    }

    /// Whether every hop of the profile has been flown (never, once a target came from
    /// `hopper_target`).
    pub fn profile_done(&self) -> bool {
        self.source == Source::Profile && self.flown >= self.profile_hops()
    }

    /// Carries on a profile a previous life of this controller had flown `flown` hops of.
    pub fn resume(&mut self, flown: u32) {
        self.planned = flown.min(self.profile_hops());
        self.flown = self.planned;
    }

    /// Lift-offs planned and apexes flown under the profile.
    pub fn profile_progress(&self) -> (u32, u32) {
        (self.planned, self.flown)
    }

    /// Hop at `apex_m` from the next lift-off on; the profile is over.
    pub fn set_target(&mut self, apex_m: f64) {
        self.source = Source::Manual(apex_m);
    }

    /// The estimator.
    pub fn estimator(&self) -> &PhaseEstimator {
        &self.estimator
    }

    /// The leg setting for the coming touchdown, metres.
    pub fn leg_set_m(&self) -> f64 {
        self.leg_set_m
    }

    /// The target the flight under way was planned for.
    pub fn flight_target_m(&self) -> Option<f64> {
        self.flight_target_m
    }

    /// The last lift-off's plan.
    pub fn last_plan(&self) -> Option<LiftOffPlan> {
        self.last_plan
    }

    /// The last lift-off speed, estimated.
    pub fn last_liftoff_speed(&self) -> f64 {
        self.last_liftoff_speed
    }

    /// Lift-offs seen.
    pub fn n_liftoffs(&self) -> u64 {
        self.n_liftoffs
    }

    /// One cycle.
    pub fn step(&mut self, sample: Sample) -> Output {
        let transition = self.estimator.update(sample);
        let mut plan = None;
        let mut plan_request = None;
        match transition {
            Some(Transition::Touchdown { leg_m }) => self.last_touchdown_leg_m = leg_m,
            Some(Transition::LiftOff {
                speed_minus_mps, ..
            }) => {
                let target = self.target_m();
                let request = PlanRequest {
                    liftoff_speed_mps: speed_minus_mps,
                    target_m: target,
                    previous_leg_m: self.last_touchdown_leg_m,
                };
                // The flight now starting was planned at the previous lift-off.
                self.flight_target_m = self.next_target_m.replace(target);
                if self.source == Source::Profile && self.planned < self.profile_hops() {
                    self.planned += 1;
                }
                self.last_liftoff_speed = speed_minus_mps;
                self.n_liftoffs += 1;
                match self.planning {
                    Planning::Inline => {
                        let p = request.solve(&self.params, self.variant);
                        self.apply_plan(p);
                        plan = Some(p);
                    }
                    Planning::Deferred => {
                        self.plan_pending = true;
                        plan_request = Some(request);
                    }
                }
            }
            Some(Transition::Apex) => {
                if self.source == Source::Profile
                    && self.flight_target_m.is_some()
                    && self.flown < self.planned
                {
                    self.flown += 1;
                }
            }
            Some(Transition::Bottom) | None => {}
        }
        let p = &self.params;
        let (leg, rate) = (self.estimator.leg_m(), self.estimator.leg_rate());
        let force_n = self.estimator.phase().map(|phase| match phase {
            // Held at full length to the apex, then to the setting until touchdown.
            Phase::Ascent => p.servo_force(p.leg_max_m, leg, rate),
            Phase::Descent if self.plan_pending => p.servo_force(p.leg_max_m, leg, rate),
            Phase::Descent => p.servo_force(self.leg_set_m, leg, rate),
            // Stance is passive: the air spring alone.
            Phase::Compression | Phase::Extension => 0.0,
        });
        Output {
            force_n,
            transition,
            plan,
            plan_request,
        }
    }
}
