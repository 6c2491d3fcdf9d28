//! The process's work loop: one WaitSet that wakes on samples, fixed-rate ticks and missed input
//! deadlines, and publishes the process's heartbeat from inside the loop.
//!
//! Because the heartbeat is sent by the same loop that does the work, a process that hangs
//! (an endless callback, SIGSTOP) stops beating and the supervisor sees it.

use std::time::Duration;

use iceoryx2::prelude::*;
use strata_interfaces::catalogue::{HEARTBEAT, LOG};
use strata_interfaces::msg::{Heartbeat, LogLine, ProcessState};
use strata_interfaces::{EnumField, Name};

use crate::clock::monotonic_ns;
pub use crate::fault::InjectedFault;
use crate::node::{Input, Ipc, Node, PortError, Publisher};
use crate::signals;

/// Identifies an input added to an [`Executor`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct InputId(pub usize);

/// Why the loop woke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The fixed-rate tick; `now_ns` is deployment time.
    Tick {
        /// Deployment time of the wake-up.
        now_ns: u64,
    },
    /// New data on an input (its notifications are already drained; receive the samples).
    Data(InputId),
    /// An input's deadline passed with no data: the input is stale.
    Stale(InputId),
    /// `strata chaos` asks this process to misbehave in a way only the service can (a sensor
    /// fault). Crashes and stalls the loop carries out itself; see [`crate::fault`].
    Fault(InjectedFault),
}

/// What the handler wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep running.
    Continue,
    /// Leave the loop.
    Stop,
}

/// Why [`Executor::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopExit {
    /// SIGINT or SIGTERM.
    Terminated,
    /// The handler returned [`Flow::Stop`].
    Stopped,
}

/// The loop failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LoopError {
    /// Opening the heartbeat publisher failed.
    #[error(transparent)]
    Port(#[from] PortError),
    /// The WaitSet could not be created, attached to, or waited on.
    #[error("waitset: {0}")]
    WaitSet(String),
}

/// Counters a loop keeps; reported in heartbeats.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Handler calls.
    pub n_iterations: u64,
    /// Ticks that started late (more than half a period) or ran longer than a period.
    pub n_overruns: u64,
    /// Missed input deadlines.
    pub n_stale_inputs: u64,
}

struct InputSlot<'a> {
    input: &'a dyn Input,
    deadline: Option<Duration>,
    stale: bool,
}

/// One process's loop.
pub struct Executor<'a> {
    node: &'a Node,
    tick: Option<Duration>,
    heartbeat_period: Duration,
    inputs: Vec<InputSlot<'a>>,
    heartbeat: Publisher<Heartbeat>,
    log: Publisher<LogLine>,
    process: Name,
    stats: LoopStats,
}

impl<'a> Executor<'a> {
    /// A loop for `node` that beats every `heartbeat_period` (wall time, as the supervisor's
    /// hang deadline).
    pub fn new(node: &'a Node, heartbeat_period: Duration) -> Result<Self, LoopError> {
        let heartbeat = node.publisher(HEARTBEAT)?;
        let log = node.publisher(LOG)?;
        let process = Name::new(node.name()).unwrap_or_default();
        Ok(Self {
            node,
            tick: None,
            heartbeat_period,
            inputs: Vec::new(),
            heartbeat,
            log,
            process,
            stats: LoopStats::default(),
        })
    }

    /// Wakes the handler with [`Wake::Tick`] every `period` (deployment time).
    pub fn tick_every(&mut self, period: Duration) -> &mut Self {
        self.tick = Some(period);
        self
    }

    /// Wakes the handler with [`Wake::Data`] when `input` has data, and with [`Wake::Stale`]
    /// when nothing arrived for `deadline` (deployment time), if given.
    pub fn add_input(&mut self, input: &'a dyn Input, deadline: Option<Duration>) -> InputId {
        self.inputs.push(InputSlot {
            input,
            deadline,
            stale: false,
        });
        InputId(self.inputs.len() - 1)
    }

    /// The loop's counters so far.
    pub fn stats(&self) -> LoopStats {
        self.stats
    }

    fn beat(&self, state: ProcessState) {
        crate::telemetry::publish_lines(&self.log, self.process);
        let msg = Heartbeat {
            process: self.process,
            state: EnumField::new(state),
            pid: std::process::id(),
            n_iterations: self.stats.n_iterations,
            n_overruns: self.stats.n_overruns,
            n_stale_inputs: self.stats.n_stale_inputs,
            n_send_errors: self.node.n_send_errors(),
            n_rejected: self.node.n_rejected(),
            ..Default::default()
        };
        if let Err(e) = self.heartbeat.publish(msg) {
            tracing::debug!(error = %e, "heartbeat not sent");
        }
    }

    fn state(&self) -> ProcessState {
        if self.inputs.iter().any(|s| s.stale) {
            ProcessState::Degraded
        } else {
            ProcessState::Ready
        }
    }

    /// What a wake says before the handler sees it: an input's notifications drained and its
    /// staleness, a late tick counted as an overrun.
    fn account(&mut self, wake: Wake, last_tick_ns: &mut Option<u64>, tick_wall: Option<Duration>) {
        match wake {
            Wake::Data(InputId(i)) => {
                self.inputs[i].input.drain_notifications();
                self.inputs[i].stale = false;
            }
            Wake::Stale(InputId(i)) => {
                self.stats.n_stale_inputs += 1;
                if !self.inputs[i].stale {
                    tracing::warn!(topic = self.inputs[i].input.topic_name(), "input stale");
                }
                self.inputs[i].stale = true;
            }
            Wake::Tick { .. } => {
                let now = monotonic_ns();
                if let (Some(last), Some(period)) = (*last_tick_ns, tick_wall) {
                    let gap = now.saturating_sub(last);
                    if gap as f64 > period.as_nanos() as f64 * 1.5 {
                        self.stats.n_overruns += 1;
                    }
                }
                *last_tick_ns = Some(now);
            }
            Wake::Fault(_) => {}
        }
    }

    /// Runs until the handler stops or SIGINT/SIGTERM arrives. The first heartbeat (state
    /// `ready`) goes out before the first wait: the ports are open by then.
    pub fn run(&mut self, mut handler: impl FnMut(Wake) -> Flow) -> Result<LoopExit, LoopError> {
        let ws_err = |e: &dyn std::fmt::Debug| LoopError::WaitSet(format!("{e:?}"));
        let clock = *self.node.clock();
        let tick_wall = self.tick.map(|t| clock.to_wall(t));
        // Ticks come from a timerfd on an exact grid (the WaitSet's own interval rounds each
        // wait up to a millisecond); from the WaitSet's interval if no timer can be made.
        let timer = tick_wall.and_then(precise_timer);
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| ws_err(&e))?;
        let heartbeat_guard = waitset
            .attach_interval(self.heartbeat_period)
            .map_err(|e| ws_err(&e))?;
        let timer_guard = match &timer {
            Some(t) => Some(waitset.attach_notification(t).map_err(|e| ws_err(&e))?),
            None => None,
        };
        let interval_guard = match (tick_wall, &timer) {
            (Some(period), None) => Some(waitset.attach_interval(period).map_err(|e| ws_err(&e))?),
            _ => None,
        };
        // Only under `strata chaos`: the fault topic, for this process's faults.
        let faults = crate::fault::listen(self.node).map_err(|e| ws_err(&e))?;
        let fault_guard = match &faults {
            Some(sub) => Some(
                waitset
                    .attach_notification(sub.listener())
                    .map_err(|e| ws_err(&e))?,
            ),
            None => None,
        };
        let mut input_guards = Vec::with_capacity(self.inputs.len());
        for slot in &self.inputs {
            let guard = match slot.deadline {
                Some(d) => waitset.attach_deadline(slot.input.listener(), clock.to_wall(d)),
                None => waitset.attach_notification(slot.input.listener()),
            }
            .map_err(|e| ws_err(&e))?;
            input_guards.push(guard);
        }

        self.beat(ProcessState::Ready);
        let mut last_tick_ns: Option<u64> = None;
        let mut stop = false;
        while !stop && !signals::termination_requested() {
            let mut wakes: Vec<Wake> = Vec::with_capacity(4);
            let mut beat_due = false;
            let mut fault_due = false;
            let result = waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&heartbeat_guard) {
                        beat_due = true;
                    }
                    if fault_guard.as_ref().is_some_and(|g| id.has_event_from(g)) {
                        fault_due = true;
                    }
                    let timer_fired = timer_guard.as_ref().is_some_and(|g| id.has_event_from(g));
                    if timer_fired {
                        // Consumed, or the WaitSet reports the timer again at once.
                        if let Some(t) = &timer {
                            t.take_expirations();
                        }
                    }
                    if timer_fired
                        || interval_guard
                            .as_ref()
                            .is_some_and(|g| id.has_event_from(g))
                    {
                        wakes.push(Wake::Tick {
                            now_ns: clock.now_ns(),
                        });
                    }
                    for (i, g) in input_guards.iter().enumerate() {
                        if id.has_event_from(g) {
                            wakes.push(Wake::Data(InputId(i)));
                        } else if id.has_missed_deadline(g) {
                            wakes.push(Wake::Stale(InputId(i)));
                        }
                    }
                    CallbackProgression::Continue
                },
                Duration::from_millis(200),
            );
            match result {
                Ok(_) => {}
                Err(e) => return Err(ws_err(&e)),
            }
            if let (true, Some(sub)) = (fault_due, &faults) {
                sub.drain_notifications();
                for fault in crate::fault::take_mine(sub, self.process) {
                    // Crashes and stalls happen here; the rest is the service's.
                    if let Some(fault) = crate::fault::carry_out(fault) {
                        wakes.push(Wake::Fault(fault));
                    }
                }
            }
            stop = self.dispatch(&wakes, &mut handler, &mut last_tick_ns, tick_wall);
            if beat_due {
                self.beat(self.state());
            }
        }
        self.beat(ProcessState::Stopping);
        Ok(if stop {
            LoopExit::Stopped
        } else {
            LoopExit::Terminated
        })
    }

    /// Hands `wakes` to `handler` in order, counting iterations and a tick's overrun of its
    /// period; whether the handler asked to stop (the wakes after that one are dropped).
    fn dispatch(
        &mut self,
        wakes: &[Wake],
        handler: &mut impl FnMut(Wake) -> Flow,
        last_tick_ns: &mut Option<u64>,
        tick_wall: Option<Duration>,
    ) -> bool {
        for &wake in wakes {
            self.account(wake, last_tick_ns, tick_wall);
            let started = monotonic_ns();
            self.stats.n_iterations += 1;
            let flow = handler(wake);
            if let (Wake::Tick { .. }, Some(period)) = (wake, tick_wall) {
                if monotonic_ns().saturating_sub(started) > period.as_nanos() as u64 {
                    self.stats.n_overruns += 1;
                }
            }
            if flow == Flow::Stop {
                return true;
            }
        }
        false
    }
}

/// Ticks from a timerfd on an exact grid (the WaitSet's own interval rounds each wait up to a
/// millisecond); `None`, said once, if the OS gives no timer.
fn precise_timer(period: Duration) -> Option<crate::clock::PeriodicTimer> {
    match crate::clock::PeriodicTimer::new(period) {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::warn!(error = %e, "no precise timer; ticking on the WaitSet's interval");
            None
        }
    }
}
