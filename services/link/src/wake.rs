//! The carrier's wake-ups as a descriptor the event loop can wait on.

use std::io::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, anyhow};

/// A pipe whose read end wakes the event loop whenever the carrier signals the link (data or an
/// offer arrived from the peer): the link's wake listener is process-local, not a descriptor.
/// If waiting fails, the thread says why in `failed` and asks the service to stop (a closed pipe
/// would otherwise wake the loop forever).
pub fn forward_wakes(
    mut listener: iceoryx2::port::listener::Listener<iceoryx2_link_backend::WakeService>,
    stop: Arc<AtomicBool>,
    failed: Arc<Mutex<Option<String>>>,
) -> Result<i32> {
    let mut fds = [0i32; 2];
    // SAFETY: pipe2 fills the two descriptors it is given.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_NONBLOCK | libc::O_CLOEXEC) } != 0 {
        return Err(anyhow!(
            "cannot create the link's wake pipe: {}",
            std::io::Error::last_os_error()
        ));
    }
    let [read_fd, write_fd] = fds;
    std::thread::Builder::new()
        .name("link-wake".into())
        .spawn(move || {
            // SAFETY: this thread owns the write end from here on.
            let mut pipe =
                unsafe { <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(write_fd) };
            while !stop.load(Ordering::Relaxed) {
                let mut woke = false;
                if let Err(e) = listener.timed_wait(|_| woke = true, Duration::from_millis(200)) {
                    *failed.lock().unwrap_or_else(|p| p.into_inner()) =
                        Some(format!("waiting for the carrier failed: {e:?}"));
                    pixelnav_bus::request_shutdown();
                    break;
                }
                if woke {
                    // A full pipe already holds a wake: nothing is lost by a failed write.
                    let _ = pipe.write(&[1]);
                }
            }
            let _ = &mut listener;
        })
        .context("cannot start the link's wake thread")?;
    Ok(read_fd)
}
