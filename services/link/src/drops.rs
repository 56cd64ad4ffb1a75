//! What the carrier drops, counted. Zenoh's publishers here block instead of dropping (see
//! [`crate::zenoh_config`]); the carrier's inbox of a service (64 samples, fixed upstream) drops an
//! arrival when it is full and says so only as an iceoryx2 warning. This logger counts those
//! warnings and passes the link's other warnings and every error on to stderr. Not counted here:
//! the carried topics are latest-wins, so a link that falls behind (a blocked send of a frame
//! holds up everything else of its loop) loses the oldest samples at its own subscriber, as any
//! slow reader does; the sent / arrived counts of the two ends' reports show those.

use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2_log::{Log, LogLevel};

static INBOX_DROPS: AtomicU64 = AtomicU64::new(0);

/// Arrivals the carrier dropped because an inbox was full, since the process started.
pub fn inbox_drops() -> u64 {
    INBOX_DROPS.load(Ordering::Relaxed)
}

struct LinkLogger;

/// Parts of iceoryx2 whose warnings concern the link (the bus's own failed opens, which it retries
/// and reports itself, stay quiet as in every other service).
const LINK_ORIGINS: [&str; 6] = ["Link", "Bridge", "Tunnel", "Carrier", "Relay", "Zenoh"];

impl Log for LinkLogger {
    fn log(
        &self,
        level: LogLevel,
        origin: std::fmt::Arguments,
        formatted_message: std::fmt::Arguments,
    ) {
        let origin = origin.to_string();
        if origin.contains("Inbox::push") {
            INBOX_DROPS.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let is_error = level as u8 >= LogLevel::Error as u8;
        if is_error || LINK_ORIGINS.iter().any(|o| origin.contains(o)) {
            eprintln!("link: iceoryx2 {level:?} {origin}: {formatted_message}");
        }
    }
}

/// Installs the counting logger; call before anything of iceoryx2 logs. Returns false when a
/// logger was installed already (then drops are not counted, and the caller says so).
pub fn install() -> bool {
    static LOGGER: LinkLogger = LinkLogger;
    iceoryx2_log::set_logger(&LOGGER)
}

/// Whether iceoryx2 passes warnings to the logger (an `IOX2_LOG_LEVEL` above warn filters them
/// before, and then drops are not counted).
pub fn warnings_heard() -> bool {
    iceoryx2_log::get_log_level() <= LogLevel::Warn as u8
}

/// Lets the carrier's warnings through to the logger (the bus sets iceoryx2 to errors only);
/// `IOX2_LOG_LEVEL` still overrides it.
pub fn hear_warnings() {
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        iceoryx2_log::set_log_level(LogLevel::Warn);
    }
}
