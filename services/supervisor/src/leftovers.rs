//! What a killed supervisor leaves behind, and its removal by the next one. kill -9 cannot be
//! caught: the services get their parent-death signal (SIGTERM), but one that is hung (stopped,
//! or stuck in a loop that ignores signals) stays, and dead processes leave their shared memory.
//! So the supervisor keeps the processes it started in a file beside its control socket, and the
//! next `pixelnav up` of the pipeline kills those still alive and removes dead nodes' shared
//! memory before it starts anything.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

/// A process the supervisor started. The start time (clock ticks since boot, from
/// /proc/PID/stat) tells it from a later process that got the same pid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Started {
    pub name: String,
    pub pid: i32,
    pub start_ticks: u64,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
struct Record {
    supervisor_pid: u32,
    processes: Vec<Started>,
}

/// The file of `pipeline`'s processes: beside its control socket.
pub fn record_path(pipeline: &str) -> PathBuf {
    crate::control::socket_path(pipeline).with_extension("pids")
}

/// What /proc/PID/stat says of a process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcStat {
    /// R, S, D, T, Z, X, ...
    pub state: char,
    /// Clock ticks since boot when it started.
    pub start_ticks: u64,
}

impl ProcStat {
    /// None when there is no such process.
    pub fn read(pid: i32) -> Option<ProcStat> {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // The command name (field 2) may hold spaces and parentheses: fields count from its end.
        let fields: Vec<&str> = stat[stat.rfind(')')? + 1..].split_whitespace().collect();
        Some(ProcStat {
            state: fields.first()?.chars().next()?,
            start_ticks: fields.get(19)?.parse().ok()?,
        })
    }
}

/// The start time of a live (not zombie) process.
fn start_ticks(pid: i32) -> Option<u64> {
    ProcStat::read(pid)
        .filter(|s| !matches!(s.state, 'Z' | 'X'))
        .map(|s| s.start_ticks)
}

/// Keeps the record of this supervisor's processes up to date (written atomically on change).
pub struct ProcessRecord {
    path: PathBuf,
    record: Record,
}

impl ProcessRecord {
    pub fn new(pipeline: &str) -> ProcessRecord {
        ProcessRecord {
            path: record_path(pipeline),
            record: Record {
                supervisor_pid: std::process::id(),
                processes: Vec::new(),
            },
        }
    }

    /// The processes now running, as (service name, pid); written when they changed.
    pub fn update(&mut self, running: impl Iterator<Item = (String, i32)>) {
        let mut now: Vec<(String, i32)> = running.collect();
        now.sort_by_key(|(_, pid)| *pid);
        let same = now.len() == self.record.processes.len()
            && now
                .iter()
                .zip(&self.record.processes)
                .all(|((_, pid), s)| *pid == s.pid);
        if same {
            return;
        }
        let previous = std::mem::take(&mut self.record.processes);
        self.record.processes = now
            .into_iter()
            .filter_map(|(name, pid)| {
                let start_ticks = previous
                    .iter()
                    .find(|s| s.pid == pid)
                    .map(|s| s.start_ticks)
                    .or_else(|| start_ticks(pid))?;
                Some(Started {
                    name,
                    pid,
                    start_ticks,
                })
            })
            .collect();
        match serde_json::to_vec(&self.record) {
            Ok(json) => {
                if let Err(e) = pixelnav_files::write_atomically(&self.path, &json) {
                    eprintln!("supervisor: cannot keep the record of its processes: {e}");
                }
            }
            Err(e) => eprintln!("supervisor: cannot encode the record of its processes: {e}"),
        }
    }

    /// A clean stop leaves nothing to clean.
    pub fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// What [`clean`] removed.
#[derive(Debug, Default, PartialEq)]
pub struct Cleaned {
    pub previous_supervisor: Option<u32>,
    /// Processes of the previous supervisor that were still alive, killed.
    pub killed: Vec<Started>,
    /// Dead iceoryx2 nodes whose shared memory was removed.
    pub dead_nodes: usize,
}

impl Cleaned {
    pub fn is_empty(&self) -> bool {
        self.killed.is_empty() && self.dead_nodes == 0
    }
}

/// Before a supervisor of `pipeline` starts (none runs: its socket did not answer): kills what
/// its predecessor's record lists and is still alive, then removes dead nodes' shared memory.
pub fn clean(pipeline: &str) -> Cleaned {
    clean_record(&record_path(pipeline))
}

fn clean_record(path: &Path) -> Cleaned {
    let mut cleaned = Cleaned::default();
    let record: Option<Record> = std::fs::read(path)
        .ok()
        .and_then(|bytes| serde_json::from_slice(&bytes).ok());
    if let Some(record) = record {
        cleaned.previous_supervisor = Some(record.supervisor_pid);
        for p in record.processes {
            if start_ticks(p.pid) != Some(p.start_ticks) {
                continue;
            }
            // The service leads its own process group: its helpers go with it. SIGKILL also
            // ends a stopped process.
            // SAFETY: signals to a process group this pipeline's supervisor created.
            unsafe {
                libc::kill(-p.pid, libc::SIGKILL);
                libc::kill(p.pid, libc::SIGKILL);
            }
            cleaned.killed.push(p);
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while cleaned
            .killed
            .iter()
            .any(|p| start_ticks(p.pid) == Some(p.start_ticks))
            && Instant::now() < deadline
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = std::fs::remove_file(path);
    }
    cleaned.dead_nodes = pixelnav_bus::cleanup_dead_nodes().unwrap_or(0);
    cleaned
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_process_still_alive_is_killed_and_a_reused_pid_is_spared() {
        let dir = pixelnav_files::scratch_dir("leftovers").unwrap();
        let path = dir.join("p.pids");
        let mut hung = std::process::Command::new("sleep")
            .arg("60")
            .spawn()
            .unwrap();
        let mut other = std::process::Command::new("sleep")
            .arg("60")
            .spawn()
            .unwrap();
        let (hung_pid, other_pid) = (hung.id() as i32, other.id() as i32);
        let mut rec = ProcessRecord {
            path: path.clone(),
            record: Record::default(),
        };
        rec.update([("traversability".to_string(), hung_pid)].into_iter());
        // A record of another process's pid with another start time: a reused pid.
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        json["processes"]
            .as_array_mut()
            .unwrap()
            .push(serde_json::json!({"name": "features", "pid": other_pid, "start_ticks": 1}));
        std::fs::write(&path, json.to_string()).unwrap();

        let cleaned = clean_record(&path);
        assert_eq!(cleaned.killed.len(), 1, "{cleaned:?}");
        assert_eq!(cleaned.killed[0].pid, hung_pid);
        assert!(hung.wait().unwrap().code().is_none(), "killed by a signal");
        assert!(
            other.try_wait().unwrap().is_none(),
            "the reused pid is spared"
        );
        assert!(!path.exists(), "the record goes with its processes");
        let _ = other.kill();
        let _ = other.wait();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
