//! Host settings a low-latency pipeline holds while it runs.
//!
//! A service blocked in a WaitSet is woken by the kernel when a sample arrives; how long that takes
//! depends on how deeply its idle CPU went to sleep. Linux's PM QoS interface
//! (`/dev/cpu_dma_latency`) lets a process cap that wake-up latency for as long as it keeps the
//! file open, as cyclictest and real-time robot setups do. With a cap of 0 an idle CPU polls
//! instead of halting: wake-ups get faster and the CPU draws more power, so it is opt-in.
//!
//! A chain of light stages also wakes faster on one CPU: the next process runs where the sample
//! was written, with no wake-up of another (possibly halted, possibly virtual) CPU in between.
//! [`CpuSet`] pins a process and, inherited, its children.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

/// Why a host setting cannot be held.
#[derive(Debug, thiserror::Error)]
pub enum TuningError {
    #[error("cpu wake-up latency {0} us: must be below 2^31")]
    LatencyTooLarge(u32),
    #[error("cannot open {}: {source}{hint}", device.display())]
    Open {
        device: std::path::PathBuf,
        source: std::io::Error,
        hint: &'static str,
    },
    #[error("cannot write {}: {source}", device.display())]
    Write {
        device: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("cannot read {ONLINE_CPUS}: {0}")]
    OnlineCpus(std::io::Error),
    #[error("cannot parse {0:?} as a CPU list")]
    OnlineList(String),
    #[error("no CPU given")]
    NoCpu,
    #[error("CPU {cpu} is not online (online: {online})")]
    Offline { cpu: usize, online: String },
    #[error("{0:?} is not a CPU list like 1 or 0,2-3")]
    CpuArg(String),
}

/// For callers that still collect errors as text.
impl From<TuningError> for String {
    fn from(e: TuningError) -> String {
        e.to_string()
    }
}

/// The PM QoS device of the CPU wake-up latency.
pub const CPU_LATENCY_DEVICE: &str = "/dev/cpu_dma_latency";

/// Holds a cap on the CPU wake-up latency until dropped (the kernel drops the request when the
/// file is closed, also when the process dies).
#[derive(Debug)]
pub struct CpuWakeupLatency {
    _file: File,
    pub max_us: u32,
}

impl CpuWakeupLatency {
    /// Caps the wake-up latency of every CPU at `max_us` microseconds while the result lives.
    pub fn hold(max_us: u32) -> Result<CpuWakeupLatency, TuningError> {
        Self::hold_at(Path::new(CPU_LATENCY_DEVICE), max_us)
    }

    fn hold_at(device: &Path, max_us: u32) -> Result<CpuWakeupLatency, TuningError> {
        let value = i32::try_from(max_us).map_err(|_| TuningError::LatencyTooLarge(max_us))?;
        let mut file = OpenOptions::new().write(true).open(device).map_err(|source| {
            let hint = match source.kind() {
                std::io::ErrorKind::PermissionDenied => {
                    " (it is root's: run as root, or let the service's user write it, e.g. a udev \
                     rule)"
                }
                std::io::ErrorKind::NotFound => " (this kernel has no PM QoS device)",
                _ => "",
            };
            TuningError::Open {
                device: device.to_path_buf(),
                source,
                hint,
            }
        })?;
        // The device takes the value as a native-endian 32-bit integer.
        file.write_all(&value.to_ne_bytes())
            .map_err(|source| TuningError::Write {
                device: device.to_path_buf(),
                source,
            })?;
        Ok(CpuWakeupLatency {
            _file: file,
            max_us,
        })
    }
}

/// CPUs a process may run on (sched_setaffinity), checked against the CPUs online.
#[derive(Clone, Copy)]
pub struct CpuSet {
    set: libc::cpu_set_t,
}

impl std::fmt::Debug for CpuSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize)
            // SAFETY: reads a bit of an initialised set, index below its size.
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &self.set) })
            .collect();
        write!(f, "CpuSet{cpus:?}")
    }
}

/// Where Linux lists the CPUs online, e.g. "0-1" or "0,2-5".
const ONLINE_CPUS: &str = "/sys/devices/system/cpu/online";

impl CpuSet {
    /// The set of `cpus`; an empty list, or a CPU that is not online, is an error naming it.
    pub fn new(cpus: &[usize]) -> Result<CpuSet, TuningError> {
        let text = std::fs::read_to_string(ONLINE_CPUS).map_err(TuningError::OnlineCpus)?;
        Self::within(cpus, text.trim())
    }

    fn within(cpus: &[usize], online: &str) -> Result<CpuSet, TuningError> {
        if cpus.is_empty() {
            return Err(TuningError::NoCpu);
        }
        let up = parse_cpu_list(online).ok_or_else(|| TuningError::OnlineList(online.into()))?;
        // SAFETY: an all-zero cpu_set_t is the empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &cpu in cpus {
            if !up.contains(&cpu) {
                return Err(TuningError::Offline {
                    cpu,
                    online: online.into(),
                });
            }
            // SAFETY: cpu is an online CPU, below CPU_SETSIZE.
            unsafe { libc::CPU_SET(cpu, &mut set) };
        }
        Ok(CpuSet { set })
    }

    /// Pins the calling process (threads created later and children inherit it). Only a
    /// system call: safe between fork and exec.
    pub fn apply_to_current_process(&self) -> std::io::Result<()> {
        // SAFETY: pid 0 is the caller; the set is initialised and its size is passed.
        let rc = unsafe {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.set)
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// "0-1,4" -> [0, 1, 4]; `None` for anything else.
fn parse_cpu_list(text: &str) -> Option<Vec<usize>> {
    let mut cpus = Vec::new();
    for part in text.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().ok()?..=b.parse().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    Some(cpus)
}

/// "1" or "0,2-3" as given on a command line, for `CpuSet::new`.
pub fn parse_cpus_arg(text: &str) -> Result<Vec<usize>, TuningError> {
    parse_cpu_list(text.trim())
        .filter(|c| !c.is_empty())
        .ok_or_else(|| TuningError::CpuArg(text.into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_set_takes_online_cpus_only_and_pins_a_child_process() {
        assert_eq!(parse_cpu_list("0-2,5"), Some(vec![0, 1, 2, 5]));
        assert!(parse_cpus_arg("x").is_err());
        let err = CpuSet::within(&[3], "0-1").unwrap_err().to_string();
        assert!(err.contains("CPU 3") && err.contains("0-1"), "{err}");
        assert!(CpuSet::within(&[], "0-1").is_err());

        // A real child, pinned between fork and exec as the supervisor does.
        let set = CpuSet::new(&[0]).unwrap();
        let mut cmd = std::process::Command::new("sleep");
        cmd.arg("5");
        // SAFETY: apply_to_current_process is one system call.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || set.apply_to_current_process());
        }
        let mut child = cmd.spawn().unwrap();
        let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
        let _ = child.kill();
        let _ = child.wait();
        let allowed = status
            .lines()
            .find(|l| l.starts_with("Cpus_allowed_list:"))
            .unwrap();
        assert_eq!(allowed.split_whitespace().nth(1), Some("0"), "{allowed}");
    }

    #[test]
    fn writes_the_value_and_names_the_device_when_it_cannot() {
        let dir = pixelnav_files::scratch_dir("host-tuning").unwrap();
        let fake = dir.join("cpu_dma_latency");
        std::fs::write(&fake, b"").unwrap();
        let held = CpuWakeupLatency::hold_at(&fake, 20).unwrap();
        assert_eq!(held.max_us, 20);
        assert_eq!(std::fs::read(&fake).unwrap(), 20i32.to_ne_bytes());
        drop(held);

        let missing = dir.join("missing");
        let err = CpuWakeupLatency::hold_at(&missing, 0)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("missing") && err.contains("no PM QoS device"),
            "{err}"
        );
        assert!(CpuWakeupLatency::hold_at(&fake, u32::MAX).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
