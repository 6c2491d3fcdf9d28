//! Logging through `tracing`, filtered by `STRATA_LOG` (or `RUST_LOG`), to standard error.
//!
//! iceoryx2 is built with its `tracing` backend, so its messages arrive here too (target
//! `iceoryx2_bb_loggers`); its own level filter is set from the same environment.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::sync::Mutex;

use strata_interfaces::msg::{LogLevel, LogLine};
use strata_interfaces::{EnumField, Name, Text};
use tracing_subscriber::filter::LevelFilter;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// Log lines this process could not write to standard error (a closed pipe, a full disk).
static STDERR_FAILURES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// How many writes to standard error failed so far: each was dropped, and counted here, since
/// logging must never stop the robot.
pub fn stderr_failures() -> u64 {
    STDERR_FAILURES.load(std::sync::atomic::Ordering::Relaxed)
}

/// Standard error that drops and counts a failed write instead of reporting it.
struct CountingStderr;

impl std::io::Write for CountingStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if std::io::stderr().lock().write_all(buf).is_err() {
            STDERR_FAILURES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let _ = std::io::stderr().flush();
        Ok(())
    }
}

/// The filter used when neither `STRATA_LOG` nor `RUST_LOG` is set.
///
/// iceoryx2 logs at error only: its warnings are mostly the expected cleanup of a restarted
/// process's dead node, several kilobytes each (`IOX2_LOG_LEVEL=warn` with
/// `STRATA_LOG=info,iceoryx2_bb_loggers=warn` shows them).
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=error,zenoh=warn";

/// Installs the process's tracing subscriber. Safe to call more than once (later calls do
/// nothing). Log lines carry no timestamps when `STRATA_LOG_PLAIN` is set (the supervisor adds
/// its own prefix).
pub fn init() {
    let filter = std::env::var("STRATA_LOG")
        .or_else(|_| std::env::var("RUST_LOG"))
        .unwrap_or_else(|_| DEFAULT_FILTER.to_string());
    let env_filter = EnvFilter::try_new(&filter).unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let plain = std::env::var_os("STRATA_LOG_PLAIN").is_some();
    let ansi = !plain && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt::layer()
        .with_ansi(ansi)
        .with_writer(|| CountingStderr)
        .with_target(false);
    let fmt = if plain {
        fmt.without_time().boxed()
    } else {
        fmt.boxed()
    };
    // Warn and above always reach the `log` topic, whatever STRATA_LOG says of standard error.
    let _ = tracing_subscriber::registry()
        .with(fmt.with_filter(env_filter))
        .with(LogTap.with_filter(LevelFilter::WARN))
        .try_init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// How many lines wait at most for the process's loop to publish them; older ones are dropped.
pub const LOG_QUEUE: usize = 64;

/// A warn-or-above line, waiting to be published on `log`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TappedLine {
    /// True for errors, false for warnings.
    pub error: bool,
    /// The module that logged it.
    pub target: String,
    /// The message and its fields as `key=value`.
    pub message: String,
    /// Lines dropped before this one because the queue was full.
    pub n_dropped_before: u32,
}

struct Tap {
    lines: VecDeque<TappedLine>,
}

static TAP: Mutex<Tap> = Mutex::new(Tap {
    lines: VecDeque::new(),
});

/// The tracing layer that keeps warn-and-above lines for the `log` topic: a bounded queue,
/// oldest dropped and counted, so logging never waits on anything. The process's loop (the
/// runtime's `Executor`, the supervisor) drains it with [`take_lines`].
pub struct LogTap;

impl<S: tracing::Subscriber> Layer<S> for LogTap {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let mut fields = Fields(String::new(), String::new());
        event.record(&mut fields);
        let message = if fields.1.is_empty() {
            fields.0
        } else {
            format!("{}{}", fields.0, fields.1)
        };
        let line = TappedLine {
            error: *event.metadata().level() == tracing::Level::ERROR,
            target: event.metadata().target().to_string(),
            message,
            n_dropped_before: 0,
        };
        push(line);
    }
}

fn push(line: TappedLine) {
    let Ok(mut tap) = TAP.lock() else { return };
    if tap.lines.len() >= LOG_QUEUE {
        // The oldest goes; the next one in line carries the count of what went before it.
        if let Some(gone) = tap.lines.pop_front() {
            if let Some(next) = tap.lines.front_mut() {
                next.n_dropped_before = next
                    .n_dropped_before
                    .saturating_add(gone.n_dropped_before)
                    .saturating_add(1);
            }
        }
    }
    tap.lines.push_back(line);
}

/// Takes at most `max` waiting lines, oldest first.
pub fn take_lines(max: usize) -> Vec<TappedLine> {
    let Ok(mut tap) = TAP.lock() else {
        return Vec::new();
    };
    let n = tap.lines.len().min(max);
    tap.lines.drain(..n).collect()
}

/// Publishes a few of the waiting lines (at most 16 a call) on `log` as `process`'s.
pub fn publish_lines(log: &crate::node::Publisher<LogLine>, process: Name) {
    for line in take_lines(16) {
        let level = if line.error {
            LogLevel::Error
        } else {
            LogLevel::Warn
        };
        let msg = LogLine {
            level: EnumField::new(level),
            n_dropped_before: line.n_dropped_before,
            process,
            target: Name::truncated(&line.target),
            message: Text::truncated(&line.message),
            ..Default::default()
        };
        // A failed send is counted on the node; logging it would loop.
        let _ = log.publish(msg);
    }
}

/// The message field first, then the others as ` key=value`.
struct Fields(String, String);

impl tracing::field::Visit for Fields {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.1, " {}={value:?}", field.name());
        }
    }
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0.push_str(value);
        } else {
            let _ = write!(self.1, " {}={value}", field.name());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tap_keeps_warnings_bounded_and_counts_what_it_dropped() {
        let subscriber = tracing_subscriber::registry().with(LogTap.with_filter(LevelFilter::WARN));
        tracing::subscriber::with_default(subscriber, || {
            let _ = take_lines(usize::MAX);
            tracing::info!("not kept");
            tracing::warn!(pid = 7, process = "sim", "killing process");
            let lines = take_lines(10);
            assert_eq!(lines.len(), 1, "{lines:?}");
            assert_eq!(lines[0].message, "killing process pid=7 process=sim");
            assert!(!lines[0].error);
            for k in 0..LOG_QUEUE + 5 {
                tracing::error!(k, "overflow");
            }
            let lines = take_lines(usize::MAX);
            assert_eq!(lines.len(), LOG_QUEUE);
            assert!(lines.iter().all(|l| l.error));
            assert_eq!(
                lines[0].n_dropped_before, 5,
                "the first kept line says how many went"
            );
            assert_eq!(lines[0].message, "overflow k=5");
        });
    }
}
