//! The deployment clock: monotonic time since the deployment started, scaled.
//!
//! Every process of a deployment shares the same epoch (a `CLOCK_MONOTONIC` reading taken by the
//! supervisor) and the same time scale, so stamps from different processes are comparable and a
//! test can run a deployment several times faster than real time. This is the only module that
//! reads the OS clock; algorithms get `now` as an argument.

use std::time::Duration;

/// Nanoseconds of `CLOCK_MONOTONIC`, the same in every process on the machine.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Nanoseconds of `CLOCK_REALTIME` since the Unix epoch: wall-clock time, for records that
/// other tools read (a recording's `log_time`). Never for durations: it can jump.
pub fn wall_unix_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; both clocks used here always exist on Linux.
    #[allow(
        clippy::disallowed_methods,
        reason = "the one place that reads the OS clock"
    )]
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    assert_eq!(
        rc, 0,
        "CLOCK_MONOTONIC and CLOCK_REALTIME are always available"
    );
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A periodic timer with nanosecond resolution on `CLOCK_MONOTONIC` (a Linux timerfd), to
/// attach to a WaitSet. Its own `attach_interval` rounds every wait up to a whole millisecond,
/// which stretches a 1 ms period to about 1.15 ms; the timer keeps an exact grid.
#[derive(Debug)]
pub struct PeriodicTimer {
    fd: iceoryx2_bb_posix::file_descriptor::FileDescriptor,
}

impl PeriodicTimer {
    /// A timer firing every `period` (wall time) from now.
    pub fn new(period: Duration) -> std::io::Result<Self> {
        if period.is_zero() {
            return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput));
        }
        // SAFETY: plain syscalls on a descriptor we own; `spec` is a valid itimerspec.
        unsafe {
            let fd = libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            );
            if fd < 0 {
                return Err(std::io::Error::last_os_error());
            }
            let ts = libc::timespec {
                tv_sec: period.as_secs() as libc::time_t,
                tv_nsec: period.subsec_nanos() as libc::c_long,
            };
            let spec = libc::itimerspec {
                it_interval: ts,
                it_value: ts,
            };
            if libc::timerfd_settime(fd, 0, &spec, std::ptr::null_mut()) != 0 {
                let e = std::io::Error::last_os_error();
                libc::close(fd);
                return Err(e);
            }
            // Owned: closed when the timer is dropped.
            Ok(Self {
                fd: iceoryx2_bb_posix::file_descriptor::FileDescriptor::new_unchecked(fd),
            })
        }
    }

    /// The periods that ended since the last call (0: none), consumed.
    pub fn take_expirations(&self) -> u64 {
        let mut n = 0u64;
        // SAFETY: reads 8 bytes into `n` from our non-blocking timerfd.
        let rc = unsafe {
            libc::read(
                self.fd.native_handle(),
                (&mut n as *mut u64).cast(),
                std::mem::size_of::<u64>(),
            )
        };
        if rc == 8 {
            n
        } else {
            0
        }
    }
}

impl iceoryx2_bb_posix::file_descriptor::FileDescriptorBased for PeriodicTimer {
    fn file_descriptor(&self) -> &iceoryx2_bb_posix::file_descriptor::FileDescriptor {
        &self.fd
    }
}

impl iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing for PeriodicTimer {}

/// A time scale was not a finite number in (0, 1000].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("time scale {0} must be a finite number greater than 0 and at most 1000")]
pub struct InvalidTimeScale(pub f64);

/// Monotonic deployment time with a time scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    epoch_monotonic_ns: u64,
    time_scale: f64,
}

impl Clock {
    /// A clock whose zero is now.
    pub fn start(time_scale: f64) -> Result<Self, InvalidTimeScale> {
        Self::with_epoch(monotonic_ns(), time_scale)
    }

    /// A clock whose zero is the monotonic reading `epoch_monotonic_ns`.
    pub fn with_epoch(epoch_monotonic_ns: u64, time_scale: f64) -> Result<Self, InvalidTimeScale> {
        if !(time_scale.is_finite() && time_scale > 0.0 && time_scale <= 1000.0) {
            return Err(InvalidTimeScale(time_scale));
        }
        Ok(Self {
            epoch_monotonic_ns,
            time_scale,
        })
    }

    /// The monotonic reading at deployment time zero.
    pub fn epoch_monotonic_ns(&self) -> u64 {
        self.epoch_monotonic_ns
    }

    /// Deployment seconds per wall second.
    pub fn time_scale(&self) -> f64 {
        self.time_scale
    }

    /// Deployment time now, nanoseconds.
    pub fn now_ns(&self) -> u64 {
        self.deployment_ns_at(monotonic_ns())
    }

    /// Deployment time at the monotonic reading `monotonic_ns` (0 before the epoch).
    pub fn deployment_ns_at(&self, monotonic_ns: u64) -> u64 {
        let wall = monotonic_ns.saturating_sub(self.epoch_monotonic_ns);
        (wall as f64 * self.time_scale) as u64
    }

    /// The wall-clock duration that lasts `deployment` in deployment time.
    pub fn to_wall(&self, deployment: Duration) -> Duration {
        deployment.div_f64(self.time_scale)
    }

    /// The deployment duration that lasts `wall` in wall time.
    pub fn to_deployment(&self, wall: Duration) -> Duration {
        wall.mul_f64(self.time_scale)
    }

    /// Sleeps for `deployment` in deployment time. Only for tools and tests; processes wait in
    /// their WaitSet instead.
    pub fn sleep(&self, deployment: Duration) {
        pause(self.to_wall(deployment));
    }
}

/// A replay clock went backwards: a step at `requested_ns` came after one at `now_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("replay time {requested_ns} ns is before the clock's {now_ns} ns")]
pub struct ReplayClockWentBack {
    /// The clock's time.
    pub now_ns: u64,
    /// The refused time.
    pub requested_ns: u64,
}

/// Replay time for lock-step replays (`strata replay --step`): it stands still until the
/// replayer advances it, and never goes backwards, so a process that takes its `now` from it
/// computes the same thing from the same inputs however fast or slow the machine is.
///
/// The replayer advances its own to each step's recorded time and sends that time with the
/// step; a lock-step process advances its copy to the time it was sent and refuses a step that
/// would take it back.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayClock {
    now_ns: Option<u64>,
}

impl ReplayClock {
    /// A clock that has not been advanced yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Replay time now, ns (None before the first step).
    pub fn now_ns(&self) -> Option<u64> {
        self.now_ns
    }

    /// Moves the clock to `t_ns` (the same time again is allowed: a step sent twice).
    pub fn advance_to(&mut self, t_ns: u64) -> Result<u64, ReplayClockWentBack> {
        match self.now_ns {
            Some(now) if t_ns < now => Err(ReplayClockWentBack {
                now_ns: now,
                requested_ns: t_ns,
            }),
            _ => {
                self.now_ns = Some(t_ns);
                Ok(t_ns)
            }
        }
    }
}

/// A wall-clock stopwatch, for timeouts in tools and tests.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    start_ns: u64,
}

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Self {
        Self {
            start_ns: monotonic_ns(),
        }
    }
    /// Wall time since start.
    pub fn elapsed(&self) -> Duration {
        Duration::from_nanos(monotonic_ns().saturating_sub(self.start_ns))
    }
}

/// Calls `condition` every few milliseconds until it returns `Some`, or `None` after `timeout`
/// (wall time).
pub fn wait_until<T>(timeout: Duration, mut condition: impl FnMut() -> Option<T>) -> Option<T> {
    let watch = Stopwatch::start();
    loop {
        if let Some(v) = condition() {
            return Some(v);
        }
        if watch.elapsed() >= timeout {
            return None;
        }
        pause(Duration::from_millis(5));
    }
}

/// Pauses the calling thread for `wall` of wall time: for tools' polling loops, grace periods
/// and retries. A process's work loop never pauses; it waits in its WaitSet.
pub fn pause(wall: Duration) {
    #[allow(clippy::disallowed_methods, reason = "the one place that sleeps")]
    std::thread::sleep(wall);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_is_applied_from_the_epoch() {
        let clock = Clock::with_epoch(1_000, 4.0).unwrap();
        assert_eq!(clock.deployment_ns_at(500), 0, "before the epoch reads 0");
        assert_eq!(clock.deployment_ns_at(1_000), 0);
        assert_eq!(clock.deployment_ns_at(1_250), 1_000);
        assert_eq!(
            clock.to_wall(Duration::from_millis(100)),
            Duration::from_millis(25)
        );
        assert_eq!(
            clock.to_deployment(Duration::from_millis(25)),
            Duration::from_millis(100)
        );
    }

    #[test]
    fn bad_scales_are_refused() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e6] {
            assert!(Clock::start(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn clock_is_monotonic() {
        let clock = Clock::start(10.0).unwrap();
        let mut last = clock.now_ns();
        for _ in 0..1000 {
            let now = clock.now_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn the_replay_clock_moves_only_forward_when_advanced() {
        let mut clock = ReplayClock::new();
        assert_eq!(clock.now_ns(), None);
        assert_eq!(clock.advance_to(50_000_000), Ok(50_000_000));
        assert_eq!(
            clock.advance_to(50_000_000),
            Ok(50_000_000),
            "a step sent twice"
        );
        assert_eq!(clock.now_ns(), Some(50_000_000));
        assert_eq!(
            clock.advance_to(49_999_999),
            Err(ReplayClockWentBack {
                now_ns: 50_000_000,
                requested_ns: 49_999_999
            })
        );
        assert_eq!(clock.now_ns(), Some(50_000_000), "a refused step leaves it");
        assert_eq!(clock.advance_to(100_000_000), Ok(100_000_000));
    }

    #[test]
    fn wait_until_times_out() {
        assert_eq!(wait_until(Duration::from_millis(20), || None::<()>), None);
        assert_eq!(wait_until(Duration::from_millis(20), || Some(3)), Some(3));
    }
}
