//! Fault injection, for `strata chaos` only. A process listens on the `fault` topic only when
//! its deployment was started by `strata chaos`, which alone sets [`ENV_CHAOS`]; a normal
//! deployment never opens the topic, so no message can crash it.
//!
//! The work loop carries out crashes (a panic, an abort) and stalls (the loop stops for a
//! while, as a long computation or a page fault storm would); sensor faults go to the service
//! as [`crate::Wake::Fault`].

use std::time::Duration;

use strata_interfaces::catalogue::FAULT;
use strata_interfaces::msg::FaultKind;
use strata_interfaces::Name;

use crate::node::{Node, PortError, Subscriber};

/// Set to `1` by `strata chaos` for the deployment it starts (and inherited by its processes).
pub const ENV_CHAOS: &str = "STRATA_CHAOS";

/// Whether this process runs under `strata chaos`.
pub fn chaos_enabled() -> bool {
    std::env::var(ENV_CHAOS).is_ok_and(|v| v == "1")
}

/// A fault the service carries out itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    /// What.
    pub kind: FaultKind,
    /// For how long, deployment milliseconds.
    pub duration_ms: u32,
    /// How much (a pose jump in millimetres).
    pub magnitude: u32,
    /// Randomness the fault may use.
    pub seed: u64,
}

/// The fault topic's subscriber, under chaos only.
pub(crate) fn listen(
    node: &Node,
) -> Result<Option<Subscriber<strata_interfaces::msg::Fault>>, PortError> {
    if !chaos_enabled() {
        return Ok(None);
    }
    tracing::warn!("started by strata chaos: listening for injected faults");
    node.subscriber(FAULT).map(Some)
}

/// The faults meant for `process` among those received; others' and unreadable ones are
/// dropped.
pub(crate) fn take_mine(
    sub: &Subscriber<strata_interfaces::msg::Fault>,
    process: Name,
) -> Vec<InjectedFault> {
    let mut mine = Vec::new();
    while let Ok(Some(f)) = sub.receive() {
        if f.process != process {
            continue;
        }
        match f.kind.get() {
            Ok(kind) => mine.push(InjectedFault {
                kind,
                duration_ms: f.duration_ms,
                magnitude: f.magnitude,
                seed: f.seed,
            }),
            Err(e) => tracing::warn!(error = %e, "unreadable fault ignored"),
        }
    }
    mine
}

/// Carries out a crash or a stall; returns the fault when it is the service's to carry out.
pub(crate) fn carry_out(fault: InjectedFault) -> Option<InjectedFault> {
    match fault.kind {
        FaultKind::None => None,
        FaultKind::Panic => panic!("strata chaos: injected panic"),
        FaultKind::Abort => {
            tracing::error!("strata chaos: injected abort");
            std::process::abort()
        }
        FaultKind::Stall => {
            let stall = Duration::from_millis(u64::from(fault.duration_ms));
            tracing::warn!(stall_ms = fault.duration_ms, "strata chaos: injected stall");
            crate::clock::pause(stall);
            None
        }
        _ => Some(fault),
    }
}
