//! Host settings a low-latency pipeline holds while it runs.
//!
//! A service blocked in a WaitSet is woken by the kernel when a sample arrives; how long that takes
//! depends on how deeply its idle CPU went to sleep. Linux's PM QoS interface
//! (`/dev/cpu_dma_latency`) lets a process cap that wake-up latency for as long as it keeps the
//! file open, as cyclictest and real-time robot setups do. With a cap of 0 an idle CPU polls
//! instead of halting: wake-ups get faster and the CPU draws more power, so it is opt-in.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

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
    pub fn hold(max_us: u32) -> Result<CpuWakeupLatency, String> {
        Self::hold_at(Path::new(CPU_LATENCY_DEVICE), max_us)
    }

    fn hold_at(device: &Path, max_us: u32) -> Result<CpuWakeupLatency, String> {
        let value = i32::try_from(max_us)
            .map_err(|_| format!("cpu wake-up latency {max_us} us: must be below 2^31"))?;
        let mut file = OpenOptions::new().write(true).open(device).map_err(|e| {
            let hint = match e.kind() {
                std::io::ErrorKind::PermissionDenied => {
                    " (it is root's: run as root, or let the service's user write it, e.g. a udev \
                     rule)"
                }
                std::io::ErrorKind::NotFound => " (this kernel has no PM QoS device)",
                _ => "",
            };
            format!("cannot open {}: {e}{hint}", device.display())
        })?;
        // The device takes the value as a native-endian 32-bit integer.
        file.write_all(&value.to_ne_bytes())
            .map_err(|e| format!("cannot write {}: {e}", device.display()))?;
        Ok(CpuWakeupLatency {
            _file: file,
            max_us,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_the_value_and_names_the_device_when_it_cannot() {
        let dir = std::env::temp_dir().join(format!("pixelnav-host-tuning-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fake = dir.join("cpu_dma_latency");
        std::fs::write(&fake, b"").unwrap();
        let held = CpuWakeupLatency::hold_at(&fake, 20).unwrap();
        assert_eq!(held.max_us, 20);
        assert_eq!(std::fs::read(&fake).unwrap(), 20i32.to_ne_bytes());
        drop(held);

        let missing = dir.join("missing");
        let err = CpuWakeupLatency::hold_at(&missing, 0).unwrap_err();
        assert!(
            err.contains("missing") && err.contains("no PM QoS device"),
            "{err}"
        );
        assert!(CpuWakeupLatency::hold_at(&fake, u32::MAX).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
