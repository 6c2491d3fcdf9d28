//! systemd's notify protocol (`sd_notify(3)`), for a supervisor run as a `Type=notify` unit:
//! `READY=1` once every process is ready, `WATCHDOG=1` while the loop runs, `STOPPING=1` at
//! the end, `STATUS=…` on the way. Without `NOTIFY_SOCKET` (not under systemd) nothing is sent.
//!
//! The protocol: one datagram per message, to the Unix socket named by `NOTIFY_SOCKET`, a path
//! or, starting with `@`, an abstract name. `WATCHDOG_USEC` (with `WATCHDOG_PID`, when it names
//! us) asks for a keep-alive within that many microseconds.

use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// Where to notify, when there is somewhere.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    addr: SocketAddr,
    watchdog: Option<Duration>,
}

/// `NOTIFY_SOCKET` or the watchdog's variables could not be used.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct NotifyError(String);

impl Notifier {
    /// The notifier the environment asks for: `Ok(None)` without `NOTIFY_SOCKET`.
    pub fn from_env() -> Result<Option<Self>, NotifyError> {
        let Some(path) = std::env::var_os("NOTIFY_SOCKET").filter(|p| !p.is_empty()) else {
            return Ok(None);
        };
        let path = path.to_string_lossy().into_owned();
        let watchdog = watchdog_from(
            std::env::var("WATCHDOG_USEC").ok().as_deref(),
            std::env::var("WATCHDOG_PID").ok().as_deref(),
            std::process::id(),
        )?;
        Self::new(&path, watchdog).map(Some)
    }

    /// A notifier for socket `path` (`@name`: abstract), with a watchdog period if any.
    pub fn new(path: &str, watchdog: Option<Duration>) -> Result<Self, NotifyError> {
        let addr = if let Some(name) = path.strip_prefix('@') {
            use std::os::linux::net::SocketAddrExt;
            SocketAddr::from_abstract_name(name.as_bytes())
        } else {
            SocketAddr::from_pathname(path)
        }
        .map_err(|e| NotifyError(format!("NOTIFY_SOCKET `{path}`: {e}")))?;
        let socket = UnixDatagram::unbound()
            .map_err(|e| NotifyError(format!("cannot open a notify socket: {e}")))?;
        Ok(Self {
            socket,
            addr,
            watchdog,
        })
    }

    /// The watchdog period systemd asked for.
    pub fn watchdog(&self) -> Option<Duration> {
        self.watchdog
    }

    /// Sends one message (`KEY=value` lines). A failure is returned, not fatal: systemd's
    /// absence must not stop the robot.
    pub fn send(&self, message: &str) -> std::io::Result<()> {
        self.socket
            .send_to_addr(message.as_bytes(), &self.addr)
            .map(|_| ())
    }
}

/// The watchdog period from `WATCHDOG_USEC` and `WATCHDOG_PID` (which must name `own_pid`, or
/// the request is another process's).
fn watchdog_from(
    usec: Option<&str>,
    pid: Option<&str>,
    own_pid: u32,
) -> Result<Option<Duration>, NotifyError> {
    let Some(usec) = usec.filter(|u| !u.is_empty()) else {
        return Ok(None);
    };
    if let Some(pid) = pid.filter(|p| !p.is_empty()) {
        let pid: u32 = pid
            .parse()
            .map_err(|_| NotifyError(format!("WATCHDOG_PID `{pid}` is not a process id")))?;
        if pid != own_pid {
            return Ok(None);
        }
    }
    let usec: u64 =
        usec.parse().ok().filter(|&u| u > 0).ok_or_else(|| {
            NotifyError(format!("WATCHDOG_USEC `{usec}` is not a positive number"))
        })?;
    Ok(Some(Duration::from_micros(usec)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_reach_a_path_socket_as_datagrams() {
        let dir = std::env::temp_dir().join(format!("strata-notify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notify.sock");
        let _ = std::fs::remove_file(&path);
        let server = UnixDatagram::bind(&path).unwrap();
        server
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let n = Notifier::new(path.to_str().unwrap(), None).unwrap();
        n.send("READY=1\nSTATUS=all 5 processes ready").unwrap();
        n.send("WATCHDOG=1").unwrap();
        let mut buf = [0u8; 256];
        let len = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"READY=1\nSTATUS=all 5 processes ready");
        let len = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"WATCHDOG=1");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_abstract_socket_is_named_with_an_at_sign() {
        use std::os::linux::net::SocketAddrExt;
        let name = format!("strata-notify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let server = UnixDatagram::bind_addr(&addr).unwrap();
        server
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let n = Notifier::new(&format!("@{name}"), None).unwrap();
        n.send("READY=1").unwrap();
        let mut buf = [0u8; 64];
        let len = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"READY=1");
    }

    #[test]
    fn the_watchdog_period_is_ours_only_when_the_pid_matches() {
        assert_eq!(
            watchdog_from(Some("2000000"), None, 7).unwrap(),
            Some(Duration::from_secs(2))
        );
        assert_eq!(
            watchdog_from(Some("2000000"), Some("7"), 7).unwrap(),
            Some(Duration::from_secs(2))
        );
        assert_eq!(watchdog_from(Some("2000000"), Some("8"), 7).unwrap(), None);
        assert_eq!(watchdog_from(None, None, 7).unwrap(), None);
        let bad = watchdog_from(Some("soon"), None, 7).unwrap_err();
        assert!(bad.to_string().contains("WATCHDOG_USEC `soon`"), "{bad}");
        assert!(watchdog_from(Some("0"), None, 7).is_err());
    }
}
