//! The hopper's record: each apex against the target its flight was planned for, how many hops
//! each step of the profile took to settle, and the control loop's latency and missed
//! deadlines, from the plant's ground truth (`hopper_state`, which the controller never reads)
//! and the controller's `hopper_status`. Like [`crate::record`], it decides nothing.

use serde::{Deserialize, Serialize};
use strata_core::stats::percentile;
use strata_interfaces::catalogue::{HOPPER_STATE, HOPPER_STATUS};
use strata_interfaces::msg::{HopperState, HopperStatus};
use strata_runtime::{Node, Subscriber};

use crate::duty::{Duty, Progress};

/// An apex within this of its target is on target, metres.
pub const ON_TARGET_M: f64 = 1.0e-3;
/// A step must be on target within this many hops.
pub const SETTLE_HOPS: u32 = 5;

/// One apex.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Hop {
    /// When, deployment seconds.
    pub t_s: f64,
    /// The body's height, metres.
    pub apex_m: f64,
    /// The target its flight was planned for (`None`: a flight no controller planned, such as
    /// the first, or one after a controller restart).
    pub target_m: Option<f64>,
    /// Apex minus target, millimetres.
    pub error_mm: Option<f64>,
    /// Deadlines the loop missed since the previous apex (samples sent before the one before
    /// was answered, while commanded).
    pub missed_deadlines: u64,
    /// Times since the previous apex the actuator's watchdog took the leg over because no
    /// command came for its timeout.
    pub watchdog_holds: u64,
    /// The longest the loop was held up since the previous apex, ms: the longest time between
    /// consecutive samples or from a sample to its command applied.
    pub longest_stall_ms: f64,
}

/// How one step of targets went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The target, metres.
    pub target_m: f64,
    /// Its first hop's index in `hops`.
    pub first_hop: usize,
    /// Hops flown at it.
    pub hops: u32,
    /// The hop (1-based within the step) from which every apex of the step was within 1 mm;
    /// `None`: never.
    pub settled_after_hops: Option<u32>,
    /// The largest error from then on, millimetres.
    pub max_error_after_settling_mm: Option<f64>,
}

/// Quantiles of a duration, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    /// Values.
    pub n: usize,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

impl Quantiles {
    /// The quantiles of `values` (NaN for none).
    pub fn of(values: &[f64]) -> Self {
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Quantiles {
            n: sorted.len(),
            p50_us: percentile(&sorted, 50.0),
            p99_us: percentile(&sorted, 99.0),
            max_us: sorted.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// The hopper's summary for `strata up --exit-when-done`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HopperSummary {
    /// Every apex.
    pub hops: Vec<Hop>,
    /// Every step of targets.
    pub steps: Vec<Step>,
    /// Sensor sample to command applied in the plant.
    pub loop_latency: Quantiles,
    /// Between consecutive sensor samples.
    pub sample_period: Quantiles,
    /// Commands applied.
    pub n_commands: u64,
    /// Samples sent before the previous one was answered, while commanded.
    pub n_missed_deadlines: u64,
    /// Times the actuator's watchdog took the leg over (the first hold, before any command,
    /// included).
    pub n_watchdog_holds: u64,
    /// Stances that hit the leg's lower stop.
    pub n_bottomed_out: u64,
}

impl HopperSummary {
    /// Every step settled within [`SETTLE_HOPS`] hops and the leg never bottomed out.
    pub fn success(&self) -> bool {
        !self.steps.is_empty()
            && self.n_bottomed_out == 0
            && self
                .steps
                .iter()
                .all(|s| s.settled_after_hops.is_some_and(|n| n <= SETTLE_HOPS))
    }
}

/// Groups hops into steps of equal target and finds where each settled.
pub fn steps(hops: &[Hop]) -> Vec<Step> {
    let mut steps: Vec<Step> = Vec::new();
    for (i, hop) in hops.iter().enumerate() {
        let Some(target) = hop.target_m else { continue };
        match steps.last_mut() {
            Some(s) if (s.target_m - target).abs() < 1e-9 => s.hops += 1,
            _ => steps.push(Step {
                target_m: target,
                first_hop: i,
                hops: 1,
                settled_after_hops: None,
                max_error_after_settling_mm: None,
            }),
        }
    }
    for s in &mut steps {
        let errors: Vec<f64> = step_errors_mm(hops, s)
            .iter()
            .map(|e| e.abs() * 1e-3)
            .collect();
        // The first hop from which all the rest are on target.
        let settled = (0..errors.len()).find(|&k| errors[k..].iter().all(|e| *e <= ON_TARGET_M));
        if let Some(k) = settled {
            s.settled_after_hops = Some(k as u32 + 1);
            s.max_error_after_settling_mm =
                Some(errors[k..].iter().fold(0.0f64, |a, e| a.max(*e)) * 1e3);
        }
    }
    steps
}

/// The body's height over time: (deployment seconds, metres). Its `Debug` gives the length only.
#[derive(Clone, PartialEq, Default)]
pub struct Trace(pub Vec<(f64, f64)>);

impl std::fmt::Debug for Trace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Trace({} points)", self.0.len())
    }
}

/// The signed apex errors of a step's hops, in order, millimetres.
pub fn step_errors_mm(hops: &[Hop], step: &Step) -> Vec<f64> {
    hops[step.first_hop..]
        .iter()
        .filter(|h| h.target_m.is_some_and(|t| (t - step.target_m).abs() < 1e-9))
        .take(step.hops as usize)
        .map(|h| (h.apex_m - step.target_m) * 1e3)
        .collect()
}

/// The record's bookkeeping, pure: fed the plant's ground truth and the target of the flight
/// under way (the supervisor's [`HopperRecord`] from the topics, `strata bench hopper` from its
/// in-process loop).
#[derive(Debug, Clone, Default)]
pub struct HopperLog {
    flight_target_m: Option<f64>,
    n_apexes: u64,
    n_commands: u64,
    latencies_us: Vec<f64>,
    periods_us: Vec<f64>,
    hops: Vec<Hop>,
    last: Option<HopperState>,
    holding: bool,
    n_holds: u64,
    /// The plant's missed deadlines at the previous apex.
    missed_at_apex: u64,
    /// The watchdog's holds at the previous apex.
    holds_at_apex: u64,
    /// The longest stall since the previous apex, ns.
    stall_since_apex_ns: u64,
    /// Body height every 2 ms, for the plot.
    trace: Trace,
    last_trace_ns: u64,
}

impl HopperLog {
    /// The target the flight under way was planned for (`None`: planned by nobody).
    pub fn set_flight_target(&mut self, target_m: Option<f64>) {
        self.flight_target_m = target_m;
    }

    /// One ground-truth sample.
    pub fn on_state(&mut self, s: &HopperState) {
        if s.n_commands > self.n_commands {
            self.n_commands = s.n_commands;
            self.latencies_us.push(s.last_latency_ns as f64 * 1e-3);
            self.stall_since_apex_ns = self.stall_since_apex_ns.max(s.last_latency_ns);
        }
        if let Some(prev) = &self.last {
            // Consecutive samples only (none lost in the queue).
            if s.header.seq == prev.header.seq + 1 {
                let period_ns = s.header.stamp_ns.saturating_sub(prev.header.stamp_ns);
                self.periods_us.push(period_ns as f64 * 1e-3);
                self.stall_since_apex_ns = self.stall_since_apex_ns.max(period_ns);
            }
        }
        if s.n_apexes > self.n_apexes {
            self.n_apexes = s.n_apexes;
            let target = self.flight_target_m;
            self.hops.push(Hop {
                t_s: s.last_apex_ns as f64 * 1e-9,
                apex_m: s.last_apex_m,
                target_m: target,
                error_mm: target.map(|t| (s.last_apex_m - t) * 1e3),
                missed_deadlines: s.n_missed_deadlines.saturating_sub(self.missed_at_apex),
                watchdog_holds: self.n_holds - self.holds_at_apex,
                longest_stall_ms: self.stall_since_apex_ns as f64 * 1e-6,
            });
            self.missed_at_apex = s.n_missed_deadlines;
            self.holds_at_apex = self.n_holds;
            self.stall_since_apex_ns = 0;
        }
        let holding = s.actuator_holding.get().unwrap_or(false);
        if holding && !self.holding {
            self.n_holds += 1;
        }
        self.holding = holding;
        if s.header.stamp_ns >= self.last_trace_ns + 2_000_000 {
            self.last_trace_ns = s.header.stamp_ns;
            self.trace
                .0
                .push((s.header.stamp_ns as f64 * 1e-9, s.height_m));
        }
        self.last = Some(*s);
    }

    /// The body's height over time.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The summary so far.
    pub fn summary(&self) -> HopperSummary {
        let last = self.last.unwrap_or_default();
        HopperSummary {
            steps: steps(&self.hops),
            hops: self.hops.clone(),
            loop_latency: Quantiles::of(&self.latencies_us),
            sample_period: Quantiles::of(&self.periods_us),
            n_commands: last.n_commands,
            n_missed_deadlines: last.n_missed_deadlines,
            n_watchdog_holds: self.n_holds,
            n_bottomed_out: last.n_bottomed_out,
        }
    }
}

/// What the hopper's record hands in at the end of a deployment.
#[derive(Debug, Clone)]
pub struct HopperReport {
    /// Apexes against targets, latency, missed deadlines.
    pub summary: HopperSummary,
    /// The body's height over time, for the plot.
    pub trace: Trace,
}

/// The record as a duty of the supervisor's loop: it never ends a deployment (the controller
/// declares the job done).
impl Duty for HopperRecord {
    type Report = HopperReport;

    fn poll(&mut self, _now_s: f64) -> Progress {
        self.take_arrived();
        Progress::Going
    }

    fn on_job_done(&mut self, _now_s: f64) {
        // What the plant published up to now belongs in the record.
        self.take_arrived();
    }

    fn into_report(self) -> HopperReport {
        HopperReport {
            summary: self.log.summary(),
            trace: self.log.trace().clone(),
        }
    }
}

/// The record, fed from the supervisor's loop.
pub struct HopperRecord {
    state: Subscriber<HopperState>,
    status: Subscriber<HopperStatus>,
    log: HopperLog,
}

impl HopperRecord {
    /// Subscribes to the plant's ground truth and the controller's status.
    pub fn new(node: &Node) -> anyhow::Result<Self> {
        Ok(Self {
            state: node.subscriber(HOPPER_STATE)?,
            status: node.subscriber(HOPPER_STATUS)?,
            log: HopperLog::default(),
        })
    }

    /// Takes what arrived.
    pub fn take_arrived(&mut self) {
        while let Ok(Some(s)) = self.status.receive() {
            self.log
                .set_flight_target((s.flight_target_m > 0.0).then_some(s.flight_target_m));
        }
        while let Ok(Some(s)) = self.state.receive() {
            self.log.on_state(&s);
        }
    }

    /// What it has recorded.
    pub fn log(&self) -> &HopperLog {
        &self.log
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::fields::Flag;

    fn hop(apex_m: f64, target: f64) -> Hop {
        Hop {
            t_s: 0.0,
            apex_m,
            target_m: Some(target),
            error_mm: Some((apex_m - target) * 1e3),
            ..Default::default()
        }
    }

    #[test]
    fn a_step_settles_at_the_first_hop_after_which_all_are_on_target() {
        let mut hops = vec![Hop {
            t_s: 0.0,
            apex_m: 0.79,
            ..Default::default()
        }];
        hops.extend([hop(0.798, 0.8), hop(0.8, 0.8), hop(0.8003, 0.8)]);
        hops.extend([
            hop(0.85, 0.9),
            hop(0.9, 0.9),
            hop(0.8985, 0.9),
            hop(0.9, 0.9),
        ]);
        let steps = steps(&hops);
        assert_eq!(steps.len(), 2);
        assert_eq!((steps[0].first_hop, steps[0].hops), (1, 3));
        assert_eq!(steps[0].settled_after_hops, Some(2));
        assert!((steps[0].max_error_after_settling_mm.unwrap() - 0.3).abs() < 1e-6);
        // 0.8985 is off by 1.5 mm: settled only from the fourth hop.
        assert_eq!(steps[1].settled_after_hops, Some(4));
        let never = super::steps(&[hop(0.8, 0.8), hop(0.81, 0.8)]);
        assert_eq!(never[0].settled_after_hops, None);
    }

    #[test]
    fn each_hop_carries_the_loops_missed_deadlines_holds_and_longest_stall_since_the_last() {
        let mut log = HopperLog::default();
        let mut state = HopperState::default();
        log.set_flight_target(Some(0.8));
        let mut feed = |seq: u64, stamp_us: u64, apexes: u64, missed: u64, holding: bool| {
            state.header.seq = seq;
            state.header.stamp_ns = stamp_us * 1_000;
            state.n_apexes = apexes;
            state.n_missed_deadlines = missed;
            state.n_commands = seq;
            state.last_latency_ns = 80_000;
            state.last_apex_m = 0.8;
            state.actuator_holding = Flag::new(holding);
            log.on_state(&state);
        };
        // 1 ms samples; before the first apex a 25 ms gap, 2 missed deadlines and a hold.
        feed(0, 0, 0, 0, false);
        feed(1, 1_000, 0, 0, false);
        feed(2, 26_000, 0, 2, true);
        feed(3, 27_000, 1, 2, false);
        // A clean second hop.
        feed(4, 28_000, 1, 2, false);
        feed(5, 29_000, 2, 2, false);
        let hops = log.summary().hops;
        assert_eq!((hops[0].missed_deadlines, hops[0].watchdog_holds), (2, 1));
        assert!((hops[0].longest_stall_ms - 25.0).abs() < 1e-9);
        assert_eq!((hops[1].missed_deadlines, hops[1].watchdog_holds), (0, 0));
        assert!((hops[1].longest_stall_ms - 1.0).abs() < 1e-9);
        assert_eq!(log.summary().n_watchdog_holds, 1);
    }
}
