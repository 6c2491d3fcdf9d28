//! Threads: the one place a Strata process starts one. The wiring calls [`spawn`] (a
//! service's Zenoh side, the supervisor's output readers, the recorder's writer, a solve that
//! must not stall a loop); algorithms, which link no runtime, cannot. Every thread is named,
//! so a stack dump or `top -H` says what it is.

use std::thread::JoinHandle;

/// Starts `f` on a new thread named `name`; an error if the OS refuses one.
#[allow(
    clippy::disallowed_methods,
    reason = "the one place a Strata process starts a thread"
)]
pub fn spawn<F, T>(name: impl Into<String>, f: F) -> std::io::Result<JoinHandle<T>>
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    std::thread::Builder::new().name(name.into()).spawn(f)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_thread_runs_under_its_name() {
        let handle = super::spawn("strata-test-worker", || {
            std::thread::current().name().map(str::to_string)
        })
        .unwrap();
        assert_eq!(
            handle.join().unwrap().as_deref(),
            Some("strata-test-worker")
        );
    }
}
