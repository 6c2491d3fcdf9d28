//! Real-time scheduling for a process with a hard loop (the hopper's 1 kHz): `SCHED_FIFO`, a
//! CPU of its own, memory locked against paging. Each is asked for separately and each may be
//! refused by the machine (no `CAP_SYS_NICE`, an `RLIMIT_MEMLOCK` too small, a CPU that does
//! not exist); a refusal is reported and the process runs on without it.
//!
//! In a process's configuration: `realtime = { fifo_priority = 80, cpu = 1, lock_memory = true }`.

use serde::{Deserialize, Serialize};

/// What a process asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// `SCHED_FIFO` at this priority (1–99); none: the normal scheduler.
    pub fifo_priority: Option<u8>,
    /// Pin the process to this CPU.
    pub cpu: Option<usize>,
    /// Lock all present and future memory (`mlockall`).
    pub lock_memory: bool,
}

impl RealtimeConfig {
    /// Checks the values; `Err` names the key.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(format!("realtime.fifo_priority must be 1 to 99, got {p}"));
            }
        }
        if let Some(cpu) = self.cpu {
            if cpu >= libc::CPU_SETSIZE as usize {
                return Err(format!("realtime.cpu {cpu} is beyond any CPU set"));
            }
        }
        Ok(())
    }

    /// Whether anything is asked for.
    pub fn any(&self) -> bool {
        self.fifo_priority.is_some() || self.cpu.is_some() || self.lock_memory
    }
}

/// What the machine granted: `None` where nothing was asked, `Some(Err(why))` where refused.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct RealtimeReport {
    /// `SCHED_FIFO`.
    pub fifo: Option<Result<(), String>>,
    /// The CPU pinning.
    pub cpu: Option<Result<(), String>>,
    /// The memory lock.
    pub lock_memory: Option<Result<(), String>>,
}

fn os_result(rc: libc::c_int) -> Result<(), String> {
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

/// Applies `config` to the calling thread (call it before starting other threads, which
/// inherit it) and the process's memory; logs what was refused.
pub fn apply(config: &RealtimeConfig) -> RealtimeReport {
    let mut report = RealtimeReport::default();
    if config.lock_memory {
        // SAFETY: mlockall takes flags only.
        report.lock_memory = Some(os_result(unsafe {
            libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE)
        }));
    }
    if let Some(cpu) = config.cpu {
        // SAFETY: the set is a plain bit array, zeroed, then one bit set within CPU_SETSIZE
        // (validated); sched_setaffinity reads it for the calling thread (pid 0).
        report.cpu = Some(unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            os_result(libc::sched_setaffinity(
                0,
                std::mem::size_of::<libc::cpu_set_t>(),
                &set,
            ))
        });
    }
    if let Some(priority) = config.fifo_priority {
        let param = libc::sched_param {
            sched_priority: i32::from(priority),
        };
        // SAFETY: param is a valid sched_param for the calling thread (pid 0).
        report.fifo = Some(os_result(unsafe {
            libc::sched_setscheduler(0, libc::SCHED_FIFO, &param)
        }));
    }
    for (what, result) in [
        ("SCHED_FIFO", &report.fifo),
        ("CPU pinning", &report.cpu),
        ("memory lock", &report.lock_memory),
    ] {
        match result {
            Some(Ok(())) => tracing::info!(what, "real-time setting applied"),
            Some(Err(e)) => {
                tracing::warn!(what, error = %e, "real-time setting refused; running without it")
            }
            None => {}
        }
    }
    report
}

/// Puts the calling thread back on the normal scheduler, free to run on any CPU: for a helper
/// thread of a real-time process that must never hold up its loop.
pub fn demote_current_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a valid sched_param for the calling thread (pid 0); a full CPU set.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for cpu in 0..libc::CPU_SETSIZE as usize {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}
