//! SIGINT/SIGTERM as a flag plus a wake-up: the signal handler writes a byte into a socket that
//! every event loop watches, so a blocked wait returns at once and no signal is lost between a
//! check of the flag and the next wait.

use std::io::Write;
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static WAKE: OnceLock<(UnixStream, UnixStream)> = OnceLock::new();

/// Installs the handlers, once per process.
pub(crate) fn install() {
    WAKE.get_or_init(|| {
        let (read, write) = UnixStream::pair().expect("socketpair for the shutdown wake-up");
        read.set_nonblocking(true)
            .expect("non-blocking shutdown socket");
        write
            .set_nonblocking(true)
            .expect("non-blocking shutdown socket");
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, &REQUESTED).expect("register shutdown flag");
            let writer = write.try_clone().expect("clone shutdown socket");
            signal_hook::low_level::pipe::register(sig, writer).expect("register shutdown wake");
        }
        (read, write)
    });
}

/// Whether SIGINT or SIGTERM arrived (or [`request_shutdown`] was called).
pub fn shutdown_requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Asks every event loop of this process to return, as a signal would.
pub fn request_shutdown() {
    install();
    REQUESTED.store(true, Ordering::SeqCst);
    if let Some((_, write)) = WAKE.get() {
        let _ = (&*write).write(&[1]);
    }
}

/// The fd that becomes readable on shutdown.
pub(crate) fn wake_fd() -> i32 {
    install();
    WAKE.get().expect("installed above").0.as_raw_fd()
}
