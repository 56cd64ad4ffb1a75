//! The supervisor's control socket: one JSON request per connection, one JSON answer.
//! `pixelnav status`, `pixelnav down` and `pixelnav swap` speak it.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Request {
    Status,
    Down,
    /// Replace the service of `stage` by this command (make-before-break).
    Swap {
        stage: String,
        command: String,
        args: Vec<String>,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServiceStatus {
    pub name: String,
    pub stage: String,
    pub state: String,
    pub pid: Option<i32>,
    pub restarts: usize,
    pub uptime_s: f64,
    pub last_exit: Option<String>,
    pub command: String,
    pub args: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Status {
    pub pipeline: String,
    pub supervisor_pid: u32,
    pub services: Vec<ServiceStatus>,
}

/// Where the socket of a pipeline lives: $XDG_RUNTIME_DIR or /tmp, per user and domain.
pub fn socket_path(pipeline: &str) -> PathBuf {
    let base = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp"));
    // SAFETY: getuid has no failure mode.
    let uid = unsafe { libc::getuid() };
    // Two domains may run the same pipeline name on one computer.
    // An invalid domain never gets here: the supervisor and the tools refuse it first.
    let folder = match pixelnav_bus::domain() {
        Ok(Some(d)) => format!("pixelnav-{uid}-{d}"),
        _ => format!("pixelnav-{uid}"),
    };
    base.join(folder).join(format!("{pipeline}.sock"))
}

/// Sends one request to the supervisor of `pipeline` and returns its JSON answer.
pub fn request(
    pipeline: &str,
    req: &Request,
    timeout: Duration,
) -> anyhow::Result<serde_json::Value> {
    pixelnav_bus::domain()?;
    let path = socket_path(pipeline);
    let mut s = UnixStream::connect(&path).map_err(|e| {
        anyhow::anyhow!(
            "no supervisor for pipeline '{pipeline}' ({}: {e}); start it with `pixelnav up`",
            path.display()
        )
    })?;
    s.set_read_timeout(Some(timeout))?;
    writeln!(s, "{}", serde_json::to_string(req)?)?;
    let mut line = String::new();
    BufReader::new(&s).read_line(&mut line)?;
    if line.is_empty() {
        anyhow::bail!("the supervisor closed the connection without an answer");
    }
    Ok(serde_json::from_str(&line)?)
}
