//! SIGINT and SIGTERM end a process cleanly: a flag that every loop checks.
//!
//! iceoryx2's own signal handling is disabled on every node and WaitSet, so these signals reach
//! the runtime (and tokio, in processes that use it). A signal interrupts the WaitSet's wait,
//! so the loop sees the flag at once.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Installs the handlers (once) and returns whether termination was requested so far.
pub fn install() -> std::io::Result<()> {
    if FLAG.get().is_some() {
        return Ok(());
    }
    let flag = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&flag))?;
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&flag))?;
    let _ = FLAG.set(flag);
    Ok(())
}

/// Whether SIGINT or SIGTERM arrived since [`install`].
pub fn termination_requested() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::SeqCst))
}

/// Marks termination as requested (for tests and for a process that decides to stop).
pub fn request_termination() {
    if let Some(f) = FLAG.get() {
        f.store(true, Ordering::SeqCst);
    }
}
