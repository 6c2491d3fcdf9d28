//! Logging through `tracing`, filtered by `STRATA_LOG` (or `RUST_LOG`), to standard error.
//!
//! iceoryx2 is built with its `tracing` backend, so its messages arrive here too (target
//! `iceoryx2_bb_loggers`); its own level filter is set from the same environment.

use tracing_subscriber::EnvFilter;

/// The filter used when neither `STRATA_LOG` nor `RUST_LOG` is set.
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=warn,zenoh=warn";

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
    let builder = tracing_subscriber::fmt()
        .with_env_filter(env_filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .with_target(false);
    let _ = if plain {
        builder.without_time().try_init()
    } else {
        builder.try_init()
    };
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
}
