//! systemd's notification protocol (sd_notify), without libsystemd: datagrams like `READY=1` to
//! the socket in `$NOTIFY_SOCKET`. With `Type=notify` systemd considers the pipeline started only
//! once every service runs, and with `WatchdogSec=` it restarts a supervisor that stops pinging.
//! Outside systemd (no `$NOTIFY_SOCKET`) every call does nothing.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::{Duration, Instant};

pub struct Notifier {
    socket: Option<(UnixDatagram, SocketAddr)>,
    /// Half of `$WATCHDOG_USEC`, systemd's advice for the ping period.
    watchdog_every: Option<Duration>,
    last_ping: Instant,
    ready_sent: bool,
}

impl Notifier {
    pub fn from_env() -> Notifier {
        let socket = std::env::var("NOTIFY_SOCKET").ok().and_then(|path| {
            // '@' is an abstract socket name.
            let addr = match path.strip_prefix('@') {
                Some(abs) => SocketAddr::from_abstract_name(abs.as_bytes()).ok()?,
                None => SocketAddr::from_pathname(&path).ok()?,
            };
            Some((UnixDatagram::unbound().ok()?, addr))
        });
        // WATCHDOG_PID, when set, must be ours (the variable may be inherited by children).
        let for_us = std::env::var("WATCHDOG_PID")
            .map(|p| p.parse::<u32>().ok() == Some(std::process::id()))
            .unwrap_or(true);
        let watchdog_every = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|u| u.parse::<u64>().ok())
            .filter(|_| for_us)
            .map(|us| Duration::from_micros(us / 2));
        Notifier {
            socket,
            watchdog_every,
            last_ping: Instant::now(),
            ready_sent: false,
        }
    }

    fn send(&self, message: &str) {
        if let Some((sock, addr)) = &self.socket {
            // Best effort, as sd_notify: systemd may not listen (yet) and that is not our failure.
            let _ = sock.send_to_addr(message.as_bytes(), addr);
        }
    }

    /// Once: every service is running.
    pub fn ready(&mut self, status: &str) {
        if !self.ready_sent {
            self.ready_sent = true;
            self.send(&format!("READY=1\nSTATUS={status}"));
        }
    }

    /// From the supervisor's loop: pings the watchdog when due. A supervisor that hangs stops
    /// pinging and systemd restarts it (and with it, through KillMode, every service).
    pub fn alive(&mut self) {
        if let Some(every) = self.watchdog_every
            && self.last_ping.elapsed() >= every
        {
            self.last_ping = Instant::now();
            self.send("WATCHDOG=1");
        }
    }

    pub fn stopping(&self, status: &str) {
        self.send(&format!("STOPPING=1\nSTATUS={status}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ready_watchdog_and_stopping_reach_the_notify_socket() {
        let dir = pixelnav_files::scratch_dir("notify").unwrap();
        let path = dir.join("notify.sock");
        let _ = std::fs::remove_file(&path);
        let systemd = UnixDatagram::bind(&path).unwrap();
        systemd
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut n = Notifier {
            socket: Some((
                UnixDatagram::unbound().unwrap(),
                SocketAddr::from_pathname(&path).unwrap(),
            )),
            watchdog_every: Some(Duration::ZERO),
            last_ping: Instant::now(),
            ready_sent: false,
        };
        let recv = || {
            let mut buf = [0u8; 256];
            let len = systemd.recv(&mut buf).unwrap();
            String::from_utf8_lossy(&buf[..len]).into_owned()
        };
        n.ready("7 services running");
        n.ready("again");
        n.alive();
        n.stopping("down");
        assert_eq!(recv(), "READY=1\nSTATUS=7 services running");
        assert_eq!(recv(), "WATCHDOG=1", "READY is sent once");
        assert_eq!(recv(), "STOPPING=1\nSTATUS=down");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn outside_systemd_nothing_happens() {
        let mut n = Notifier {
            socket: None,
            watchdog_every: None,
            last_ping: Instant::now(),
            ready_sent: false,
        };
        n.ready("x");
        n.alive();
        n.stopping("y");
    }
}
