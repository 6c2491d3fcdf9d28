//! The one-legged hopper of Harbick & Sukhatme (2001), in one dimension: a body (sprung mass)
//! on an air-spring leg whose lower part (the unsprung mass) carries the foot; and the height
//! controller that sets the leg's length for the next touchdown at every lift-off.
//!
//! The model, its parameters and its worked numbers are in `docs/hopper.md`. Body height is
//! `y = l + d` in stance (`l` the leg length, `d` the hip to body-centre offset). Phases:
//! ascent (lift-off → apex), descent (apex → touchdown), compression (touchdown → bottom),
//! extension (bottom → full leg, lift-off). Stance is passive: `m_s ÿ = k/l − m_s g − b ẏ`
//! with `k = p0·A·l_td` (the air spring's constant is set by the leg length at touchdown). At
//! lift-off the upper-leg stop hits the lower leg: `ẏ⁺ = m_s ẏ⁻/(m_s + m_u)`. In flight the
//! leg servo moves the lower leg: `m_u l̈ = F` (its reaction on the body is ignored).
//!
//! The simulator steps [`Body`]; the hopper controller calls [`plan_liftoff`].

use serde::{Deserialize, Serialize};

/// The hopper's physical parameters and the leg servo's gains (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HopperParams {
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Sprung mass (the body), kg.
    pub body_mass_kg: f64,
    /// Unsprung mass (lower leg and foot), kg.
    pub foot_mass_kg: f64,
    /// Full leg length (the upper-leg stop), m.
    pub leg_max_m: f64,
    /// Hip to body-centre offset, m.
    pub hip_offset_m: f64,
    /// Air spring piston area, m².
    pub piston_area_m2: f64,
    /// Air spring pressure at the reference length, Pa.
    pub pressure_pa: f64,
    /// Stance damping, N·s/m.
    pub damping_nspm: f64,
    /// Flight leg servo stiffness `K_p`, N/m.
    pub servo_kp_npm: f64,
    /// Flight leg servo damping `K_d`, N·s/m.
    pub servo_kd_nspm: f64,
    /// Shortest leg setting the controller may command, m.
    pub leg_set_min_m: f64,
    /// Longest leg setting the controller may command, m.
    pub leg_set_max_m: f64,
}

impl Default for HopperParams {
    fn default() -> Self {
        Self {
            gravity_mps2: 9.81,
            body_mass_kg: 10.0,
            foot_mass_kg: 1.0,
            leg_max_m: 0.5,
            hip_offset_m: 0.1,
            piston_area_m2: 2.0e-3,
            pressure_pa: 1.0e5,
            damping_nspm: 10.0,
            servo_kp_npm: 2.0e4,
            servo_kd_nspm: 500.0,
            leg_set_min_m: 0.30,
            leg_set_max_m: 0.49,
        }
    }
}

/// The mechanical lower stop of the leg, as a fraction of the full length: a stance that
/// compresses the leg this far has bottomed out.
pub const LEG_MIN_FRACTION: f64 = 0.3;

impl HopperParams {
    /// Checks the parameters; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        crate::config::positive(&[
            ("gravity_mps2", self.gravity_mps2),
            ("body_mass_kg", self.body_mass_kg),
            ("foot_mass_kg", self.foot_mass_kg),
            ("leg_max_m", self.leg_max_m),
            ("piston_area_m2", self.piston_area_m2),
            ("pressure_pa", self.pressure_pa),
            ("servo_kp_npm", self.servo_kp_npm),
            ("servo_kd_nspm", self.servo_kd_nspm),
        ])?;
        crate::config::non_negative(&[
            ("hip_offset_m", self.hip_offset_m),
            ("damping_nspm", self.damping_nspm),
        ])?;
        let lo = self.leg_max_m * LEG_MIN_FRACTION;
        if !(self.leg_set_min_m > lo
            && self.leg_set_min_m < self.leg_set_max_m
            && self.leg_set_max_m < self.leg_max_m)
        {
            return Err(format!(
                "leg_set_min_m {} and leg_set_max_m {} must satisfy {lo:.3} < min < max < leg_max_m {}",
                self.leg_set_min_m, self.leg_set_max_m, self.leg_max_m
            ));
        }
        Ok(())
    }

    /// `m_s / (m_s + m_u)`: the share of the lift-off speed the body keeps.
    pub fn lambda(&self) -> f64 {
        self.body_mass_kg / (self.body_mass_kg + self.foot_mass_kg)
    }

    /// Body height at lift-off, `l_max + d`.
    pub fn liftoff_height_m(&self) -> f64 {
        self.leg_max_m + self.hip_offset_m
    }

    /// The air spring's constant for a touchdown at leg length `l_td`: `p0·A·l_td`, N·m.
    pub fn spring_k(&self, l_td: f64) -> f64 {
        self.pressure_pa * self.piston_area_m2 * l_td
    }

    /// Body acceleration in stance at leg length `l` and speed `v` with spring constant `k`.
    pub fn stance_accel(&self, k: f64, l: f64, v: f64) -> f64 {
        (k / l - self.body_mass_kg * self.gravity_mps2 - self.damping_nspm * v) / self.body_mass_kg
    }

    /// The apex reached after a lift-off at speed `v_minus` (before the stop's impact).
    pub fn apex_after_liftoff(&self, v_minus: f64) -> f64 {
        let v_plus = self.lambda() * v_minus.max(0.0);
        self.liftoff_height_m() + v_plus * v_plus / (2.0 * self.gravity_mps2)
    }

    /// Body speed at touchdown with leg `l_td` after an apex at `apex_m` (negative, down).
    pub fn touchdown_speed(&self, apex_m: f64, l_td: f64) -> f64 {
        -(2.0 * self.gravity_mps2 * (apex_m - l_td - self.hip_offset_m))
            .max(0.0)
            .sqrt()
    }

    /// The lift-off speed (before the stop's impact) that reaches `apex_m`.
    pub fn liftoff_speed_for(&self, apex_m: f64) -> f64 {
        let rise = (apex_m - self.liftoff_height_m()).max(0.0);
        (2.0 * self.gravity_mps2 * rise).sqrt() / self.lambda()
    }

    /// The flight leg servo's force: `K_p (l_set − l) − K_d l̇`.
    pub fn servo_force(&self, l_set: f64, l: f64, l_dot: f64) -> f64 {
        self.servo_kp_npm * (l_set - l) - self.servo_kd_nspm * l_dot
    }

    /// The poles of the flight leg servo on the unsprung mass, s⁻¹ (slow, fast).
    pub fn servo_poles(&self) -> (f64, f64) {
        let a = self.servo_kd_nspm / self.foot_mass_kg;
        let b = self.servo_kp_npm / self.foot_mass_kg;
        let disc = (a * a - 4.0 * b).max(0.0).sqrt();
        ((-a + disc) / 2.0, (-a - disc) / 2.0)
    }
}

/// Where the hopper is in its cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Lift-off to apex.
    Ascent,
    /// Apex to touchdown.
    Descent,
    /// Touchdown to the bottom of the stance.
    Compression,
    /// Bottom to lift-off.
    Extension,
}

/// The message's phase for the model's.
pub fn phase_message(phase: Phase) -> strata_interfaces::msg::HopperPhase {
    use strata_interfaces::msg::HopperPhase;
    match phase {
        Phase::Ascent => HopperPhase::Ascent,
        Phase::Descent => HopperPhase::Descent,
        Phase::Compression => HopperPhase::Compression,
        Phase::Extension => HopperPhase::Extension,
    }
}

impl Phase {
    /// Whether the foot is on the ground.
    pub fn stance(self) -> bool {
        matches!(self, Phase::Compression | Phase::Extension)
    }
}

/// Something that happened during a [`Body::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BodyEvent {
    /// The foot hit the ground.
    Touchdown {
        /// Leg length, m.
        leg_m: f64,
        /// Body speed, m/s.
        speed_mps: f64,
    },
    /// The stance's lowest point.
    Bottom {
        /// Leg length, m.
        leg_m: f64,
    },
    /// The leg reached full length: the foot left the ground.
    LiftOff {
        /// Body speed just before the stop's impact, m/s.
        speed_minus_mps: f64,
        /// Body speed after it, m/s.
        speed_plus_mps: f64,
    },
    /// The top of the flight.
    Apex {
        /// Body height, m.
        height_m: f64,
    },
}

/// The hopper's state: body height and speed, leg length and rate, phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Body height, m.
    pub y: f64,
    /// Body speed, m/s (up positive).
    pub vy: f64,
    /// Leg length, m.
    pub leg: f64,
    /// Leg length rate, m/s.
    pub leg_rate: f64,
    /// Phase.
    pub phase: Phase,
    /// The air spring's constant of this stance, N·m.
    pub spring_k: f64,
    /// Whether the leg hit its lower stop in this stance.
    pub bottomed_out: bool,
}

impl Body {
    /// At the apex `height_m`, the leg at `leg_m`, still.
    pub fn at_apex(height_m: f64, leg_m: f64) -> Body {
        Body {
            y: height_m,
            vy: 0.0,
            leg: leg_m,
            leg_rate: 0.0,
            phase: Phase::Descent,
            spring_k: 0.0,
            bottomed_out: false,
        }
    }

    /// Height of the foot above the ground, m (0 in stance).
    pub fn foot_height(&self, p: &HopperParams) -> f64 {
        if self.phase.stance() {
            0.0
        } else {
            self.y - p.hip_offset_m - self.leg
        }
    }

    /// What an accelerometer on the body measures: its specific force, m/s² (0 in free fall).
    pub fn specific_force(&self, p: &HopperParams) -> f64 {
        if self.phase.stance() {
            p.stance_accel(self.spring_k, self.leg, self.vy) + p.gravity_mps2
        } else {
            0.0
        }
    }

    /// Advances `dt` seconds with the leg servo's force `force_n` (ignored in stance, which is
    /// passive). At most one event per step: keep `dt` small (10 µs).
    pub fn step(&mut self, p: &HopperParams, force_n: f64, dt: f64) -> Option<BodyEvent> {
        if self.phase.stance() {
            self.stance_step(p, dt)
        } else {
            self.flight_step(p, force_n, dt)
        }
    }

    fn flight_step(&mut self, p: &HopperParams, force_n: f64, dt: f64) -> Option<BodyEvent> {
        let g = p.gravity_mps2;
        let (y0, v0) = (self.y, self.vy);
        // The lower leg under the servo (semi-implicit Euler; exact enough at 10 µs).
        self.leg_rate += force_n / p.foot_mass_kg * dt;
        self.leg += self.leg_rate * dt;
        let leg_min = p.leg_max_m * LEG_MIN_FRACTION;
        if self.leg >= p.leg_max_m {
            self.leg = p.leg_max_m;
            self.leg_rate = self.leg_rate.min(0.0);
        } else if self.leg <= leg_min {
            self.leg = leg_min;
            self.leg_rate = self.leg_rate.max(0.0);
        }
        let foot = |t: f64| y0 + v0 * t - 0.5 * g * t * t - p.hip_offset_m - self.leg;
        if v0 <= 0.0 && foot(dt) <= 0.0 {
            // Touchdown inside the step: when exactly (the leg taken as still over 10 µs).
            let c = y0 - p.hip_offset_m - self.leg;
            let t = if c <= 0.0 {
                0.0
            } else {
                // 0.5 g t² − v0 t − c = 0, the positive root.
                (v0 + (v0 * v0 + 2.0 * g * c).sqrt()) / g
            }
            .clamp(0.0, dt);
            self.vy = v0 - g * t;
            self.y = p.hip_offset_m + self.leg;
            self.leg_rate = 0.0;
            self.spring_k = p.spring_k(self.leg);
            self.phase = Phase::Compression;
            self.bottomed_out = false;
            let event = BodyEvent::Touchdown {
                leg_m: self.leg,
                speed_mps: self.vy,
            };
            self.stance_step(p, dt - t);
            return Some(event);
        }
        self.y = y0 + v0 * dt - 0.5 * g * dt * dt;
        self.vy = v0 - g * dt;
        if self.phase == Phase::Ascent && self.vy <= 0.0 {
            self.phase = Phase::Descent;
            return Some(BodyEvent::Apex {
                height_m: y0 + v0 * v0 / (2.0 * g),
            });
        }
        None
    }

    fn stance_step(&mut self, p: &HopperParams, dt: f64) -> Option<BodyEvent> {
        if dt <= 0.0 {
            return None;
        }
        let k = self.spring_k;
        let d = p.hip_offset_m;
        let (y0, v0) = (self.y, self.vy);
        let f = |y: f64, v: f64| p.stance_accel(k, (y - d).max(1e-6), v);
        let (k1y, k1v) = (v0, f(y0, v0));
        let (k2y, k2v) = (
            v0 + 0.5 * dt * k1v,
            f(y0 + 0.5 * dt * k1y, v0 + 0.5 * dt * k1v),
        );
        let (k3y, k3v) = (
            v0 + 0.5 * dt * k2v,
            f(y0 + 0.5 * dt * k2y, v0 + 0.5 * dt * k2v),
        );
        let (k4y, k4v) = (v0 + dt * k3v, f(y0 + dt * k3y, v0 + dt * k3v));
        let y1 = y0 + dt / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        let v1 = v0 + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        let leg_min = p.leg_max_m * LEG_MIN_FRACTION;
        if y1 - d <= leg_min {
            // The leg's lower stop: the body stops on it (an inelastic hit).
            self.y = leg_min + d;
            self.vy = 0.0;
            self.leg = leg_min;
            self.leg_rate = 0.0;
            self.bottomed_out = true;
            self.phase = Phase::Extension;
            return Some(BodyEvent::Bottom { leg_m: leg_min });
        }
        let l_max = p.leg_max_m;
        if self.phase == Phase::Extension && y1 - d >= l_max {
            // Lift-off inside the step: interpolate the speed at l = l_max.
            let frac = ((l_max + d - y0) / (y1 - y0)).clamp(0.0, 1.0);
            let v_minus = v0 + frac * (v1 - v0);
            let v_plus = p.lambda() * v_minus;
            let rest = dt * (1.0 - frac);
            self.phase = Phase::Ascent;
            self.leg = l_max;
            self.leg_rate = 0.0;
            self.y = l_max + d + v_plus * rest - 0.5 * p.gravity_mps2 * rest * rest;
            self.vy = v_plus - p.gravity_mps2 * rest;
            return Some(BodyEvent::LiftOff {
                speed_minus_mps: v_minus,
                speed_plus_mps: v_plus,
            });
        }
        self.y = y1;
        self.vy = v1;
        self.leg = y1 - d;
        self.leg_rate = v1;
        if self.phase == Phase::Compression && v1 >= 0.0 {
            self.phase = Phase::Extension;
            return Some(BodyEvent::Bottom { leg_m: self.leg });
        }
        None
    }
}

/// The steady leg setting of the frictionless hopper (`b = 0`) hopping at `apex_m`: the root of
/// `p0 A l ln(l_max/l) = m_s g (H − y_lo)(1/λ² − 1)` on the leg settings, by bisection. `None`
/// if there is none there.
pub fn frictionless_leg_setting(p: &HopperParams, apex_m: f64) -> Option<f64> {
    let lambda = p.lambda();
    let rhs = p.body_mass_kg
        * p.gravity_mps2
        * (apex_m - p.liftoff_height_m())
        * (1.0 / (lambda * lambda) - 1.0);
    // The spring's work p0 A l ln(l_max/l) falls as l nears l_max; search the upper branch.
    let f = |l: f64| p.spring_k(l) * (p.leg_max_m / l).ln() - rhs;
    bisect(f, p.leg_max_m / std::f64::consts::E, p.leg_max_m, 1e-12)
}

/// The backward stance pass's answer for one candidate setting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Backward {
    /// The leg length at touchdown that ends in the wanted lift-off.
    Leg(f64),
    /// The leg would pass full length before the touchdown speed: more than enough spring.
    ExceedsMax,
    /// The spring cannot beat gravity and damping on the way (`k/l ≤ m_s g + b v`).
    SpringTooWeak,
}

/// Steps of the backward pass.
pub const BACKWARD_STEPS: usize = 4000;

/// Integrates the stance backward in time with the body speed as the variable,
/// `dl/dv = m_s v / (k/l − m_s g − b v)`, from lift-off (`v = v_lo⁻`, `l = l_max`) through the
/// bottom (`v = 0`) to the touchdown speed `v_td`: the touchdown leg length that ends in that
/// lift-off, for the spring constant `k` (RK4 in `v`).
pub fn backward_stance(p: &HopperParams, v_liftoff: f64, v_touchdown: f64, k: f64) -> Backward {
    let ms = p.body_mass_kg;
    let weight = ms * p.gravity_mps2;
    let slope = |v: f64, l: f64| -> Option<f64> {
        let den = k / l - weight - p.damping_nspm * v;
        (den > 0.0 && l > 0.0).then(|| ms * v / den)
    };
    let h = (v_touchdown - v_liftoff) / BACKWARD_STEPS as f64;
    let mut l = p.leg_max_m;
    let mut v = v_liftoff;
    for _ in 0..BACKWARD_STEPS {
        let step = (|| {
            let k1 = slope(v, l)?;
            let k2 = slope(v + 0.5 * h, l + 0.5 * h * k1)?;
            let k3 = slope(v + 0.5 * h, l + 0.5 * h * k2)?;
            let k4 = slope(v + h, l + h * k3)?;
            Some(h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        })();
        let Some(dl) = step else {
            return Backward::SpringTooWeak;
        };
        l += dl;
        v += h;
        if l > p.leg_max_m + 1e-12 && v < 0.0 {
            return Backward::ExceedsMax;
        }
    }
    Backward::Leg(l)
}

/// How the controller finds the leg setting at lift-off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Solve `l = Back(l)` by bisection: the touchdown height and the spring constant follow
    /// the setting being chosen (ours; settles in one hop).
    #[default]
    Bisection,
    /// The paper's: one backward pass with the previous cycle's touchdown leg for the touchdown
    /// height and spring constant (ripples, and diverges at low apexes).
    Paper,
}

/// The controller's decision at a lift-off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LiftOffPlan {
    /// The leg setting to command at the apex, m.
    pub leg_set_m: f64,
    /// The apex this lift-off reaches, predicted from the measured lift-off speed, m.
    pub predicted_apex_m: f64,
    /// The touchdown speed predicted with the chosen setting, m/s.
    pub touchdown_speed_mps: f64,
    /// Whether the setting hit a bound of the allowed range.
    pub saturated: bool,
}

/// The height controller at lift-off: from the measured lift-off speed (before the stop's
/// impact), the leg setting for the next touchdown so that the lift-off after it reaches
/// `target_m`. `previous_leg_m` is the last touchdown's leg (the paper's variant uses it).
pub fn plan_liftoff(
    p: &HopperParams,
    variant: Variant,
    measured_liftoff_speed: f64,
    target_m: f64,
    previous_leg_m: f64,
) -> LiftOffPlan {
    let apex = p.apex_after_liftoff(measured_liftoff_speed);
    let v_want = p.liftoff_speed_for(target_m);
    let (lo, hi) = (p.leg_set_min_m, p.leg_set_max_m);
    // Back(l) − l. Both failures of the pass happen below the root (a setting so short that
    // the fall overfills the spring, or a spring too soft to lift): signed as Back(l) > l, so
    // they are answers for the bisection, not errors.
    let residual = |l: f64| -> f64 {
        match backward_stance(p, v_want, p.touchdown_speed(apex, l), p.spring_k(l)) {
            Backward::Leg(back) => back - l,
            Backward::ExceedsMax | Backward::SpringTooWeak => p.leg_max_m,
        }
    };
    let leg = match variant {
        Variant::Bisection => {
            let (r_lo, r_hi) = (residual(lo), residual(hi));
            if r_lo > 0.0 && r_hi > 0.0 {
                // Back(l) > l everywhere: the root lies above the range.
                hi
            } else if r_lo < 0.0 && r_hi < 0.0 {
                lo
            } else {
                bisect(residual, lo, hi, 1e-9).unwrap_or(hi)
            }
        }
        Variant::Paper => {
            let prev = previous_leg_m.clamp(lo, hi);
            let v_td = p.touchdown_speed(apex, prev);
            match backward_stance(p, v_want, v_td, p.spring_k(prev)) {
                Backward::Leg(l) => l,
                Backward::ExceedsMax => hi,
                Backward::SpringTooWeak => lo,
            }
        }
    };
    let leg_set = leg.clamp(lo, hi);
    LiftOffPlan {
        leg_set_m: leg_set,
        predicted_apex_m: apex,
        touchdown_speed_mps: p.touchdown_speed(apex, leg_set),
        saturated: leg <= lo + 1e-9 || leg >= hi - 1e-9,
    }
}

/// A root of `f` in `[lo, hi]` by bisection, if `f` changes sign there.
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64, tol: f64) -> Option<f64> {
    let mut f_lo = f(lo);
    let f_hi = f(hi);
    if f_lo == 0.0 {
        return Some(lo);
    }
    if f_hi == 0.0 {
        return Some(hi);
    }
    if f_lo.signum() == f_hi.signum() {
        return None;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let f_mid = f(mid);
        if f_mid == 0.0 || hi - lo < tol {
            return Some(mid);
        }
        if f_mid.signum() == f_lo.signum() {
            lo = mid;
            f_lo = f_mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
#[path = "hopper_tests.rs"]
mod tests;
