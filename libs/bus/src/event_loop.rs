//! Blocking waits on several topics, a periodic tick and the shutdown signal at once.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use crate::port::Subscriber;
use crate::{BusError, shutdown};

/// Anything whose arrival wakes an [`EventLoop`].
pub trait Source {
    fn listener(&self) -> &Listener<ipc::Service>;
}

impl<H: Debug + ZeroCopySend, P: IceoryxSend + Debug + ?Sized + 'static> Source
    for Subscriber<H, P>
{
    fn listener(&self) -> &Listener<ipc::Service> {
        Subscriber::listener(self)
    }
}

/// A plain file descriptor (a pipe, a socket) watched beside the topics.
#[derive(Debug)]
struct FdSource(FileDescriptor);

impl FileDescriptorBased for FdSource {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for FdSource {}

/// Why the callback is called.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Wake {
    /// Bit i set: source i has new notifications. All bits are set on the first call, so that
    /// samples that arrived before the loop started are drained.
    pub data: u64,
    /// The periodic tick fired.
    pub tick: bool,
    /// Bit i set: source i stayed silent longer than the deadline.
    pub missed_deadline: u64,
    /// One of the extra file descriptors is readable.
    pub fd: bool,
}

impl Wake {
    pub fn has_data(&self, source: usize) -> bool {
        self.data & (1 << source) != 0
    }

    pub fn missed(&self, source: usize) -> bool {
        self.missed_deadline & (1 << source) != 0
    }
}

/// What the callback wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// How a loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// SIGINT or SIGTERM.
    Shutdown,
    /// The callback returned [`Flow::Stop`].
    Stopped,
}

/// An epoll-backed wait over topics (iceoryx2 WaitSet), a tick, and the process's shutdown
/// signal. A loop never spins: it sleeps until something happens.
pub struct EventLoop {
    sources: Vec<(usize, Option<Duration>)>,
    tick: Option<Duration>,
    fds: Vec<i32>,
}

impl Default for EventLoop {
    fn default() -> Self {
        EventLoop::new()
    }
}

impl EventLoop {
    pub fn new() -> EventLoop {
        EventLoop {
            sources: Vec::new(),
            tick: None,
            fds: Vec::new(),
        }
    }

    /// Calls the callback with [`Wake::tick`] set every `period`.
    pub fn tick(mut self, period: Duration) -> EventLoop {
        self.tick = Some(period);
        self
    }

    /// Reports source `index` as missed when it stays silent for `deadline`.
    pub fn deadline(mut self, index: usize, deadline: Duration) -> EventLoop {
        self.sources.push((index, Some(deadline)));
        self
    }

    /// Also wakes when `fd` becomes readable; the loop drains it.
    pub fn fd(mut self, fd: i32) -> EventLoop {
        self.fds.push(fd);
        self
    }

    /// Runs until the callback says stop, an error occurs or shutdown is requested. At most 64
    /// sources.
    pub fn run<E: From<BusError>>(
        &self,
        sources: &[&dyn Source],
        mut on_wake: impl FnMut(Wake) -> Result<Flow, E>,
    ) -> Result<Exit, E> {
        assert!(
            sources.len() <= 64,
            "an event loop watches at most 64 sources"
        );
        let err = |what: String| E::from(BusError::new("event-loop", what));
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("cannot create waitset: {e:?}")))?;

        let shutdown_fd = FdSource(
            FileDescriptor::non_owning_new(shutdown::wake_fd())
                .ok_or_else(|| err("invalid shutdown descriptor".into()))?,
        );
        let extra: Vec<FdSource> = self
            .fds
            .iter()
            .map(|fd| FileDescriptor::non_owning_new(*fd).map(FdSource))
            .collect::<Option<_>>()
            .ok_or_else(|| err("invalid file descriptor".into()))?;

        let _shutdown_guard = waitset
            .attach_notification(&shutdown_fd)
            .map_err(|e| err(format!("cannot watch the shutdown signal: {e:?}")))?;
        let mut guards = Vec::with_capacity(sources.len());
        for (i, s) in sources.iter().enumerate() {
            let deadline = self
                .sources
                .iter()
                .find(|(idx, _)| *idx == i)
                .and_then(|(_, d)| *d);
            let guard = match deadline {
                Some(d) => waitset.attach_deadline(s.listener(), d),
                None => waitset.attach_notification(s.listener()),
            }
            .map_err(|e| err(format!("cannot watch source {i}: {e:?}")))?;
            guards.push(guard);
        }
        let fd_guards = extra
            .iter()
            .map(|f| waitset.attach_notification(f))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| err(format!("cannot watch a file descriptor: {e:?}")))?;
        let tick_guard = match self.tick {
            Some(p) => Some(
                waitset
                    .attach_interval(p)
                    .map_err(|e| err(format!("cannot attach the tick: {e:?}")))?,
            ),
            None => None,
        };

        let all = if sources.len() == 64 {
            u64::MAX
        } else {
            (1u64 << sources.len()) - 1
        };
        let mut wake = Wake {
            data: all,
            ..Wake::default()
        };
        loop {
            if shutdown::shutdown_requested() {
                return Ok(Exit::Shutdown);
            }
            if wake != Wake::default() {
                for (i, s) in sources.iter().enumerate() {
                    if wake.has_data(i) {
                        // Clear the notifications before reading: a sample arriving after this
                        // leaves a fresh notification, so nothing is missed.
                        s.listener()
                            .try_wait(|_| {})
                            .map_err(|e| err(format!("cannot read notifications: {e:?}")))?;
                    }
                }
                if wake.fd {
                    for fd in &self.fds {
                        drain_fd(*fd);
                    }
                }
                if on_wake(wake)? == Flow::Stop {
                    return Ok(Exit::Stopped);
                }
            }
            wake = Wake::default();
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        for (i, g) in guards.iter().enumerate() {
                            if id.has_event_from(g) {
                                wake.data |= 1 << i;
                            }
                            if id.has_missed_deadline(g) {
                                wake.missed_deadline |= 1 << i;
                            }
                        }
                        if fd_guards.iter().any(|g| id.has_event_from(g)) {
                            wake.fd = true;
                        }
                        if let Some(t) = &tick_guard
                            && id.has_event_from(t)
                        {
                            wake.tick = true;
                        }
                        CallbackProgression::Continue
                    },
                    Duration::MAX,
                )
                .map_err(|e| err(format!("wait failed: {e:?}")))?;
        }
    }
}

fn drain_fd(fd: i32) {
    let mut buf = [0u8; 256];
    loop {
        // SAFETY: reading into a stack buffer of the given length from a non-blocking fd.
        let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n <= 0 {
            break;
        }
    }
}

/// How [`wait_until`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitResult {
    Ready,
    TimedOut,
    Shutdown,
}

/// Blocks until `ready()` returns true (checked at start and whenever a source wakes), the
/// timeout passes, or shutdown is requested.
pub fn wait_until<E: From<BusError>>(
    sources: &[&dyn Source],
    timeout: Duration,
    mut ready: impl FnMut() -> Result<bool, E>,
) -> Result<WaitResult, E> {
    let start = std::time::Instant::now();
    let mut result = WaitResult::TimedOut;
    let tick = timeout
        .min(Duration::from_millis(20))
        .max(Duration::from_millis(1));
    let exit = EventLoop::new()
        .tick(tick)
        .run(sources, |_| -> Result<Flow, E> {
            if ready()? {
                result = WaitResult::Ready;
                return Ok(Flow::Stop);
            }
            if start.elapsed() >= timeout {
                result = WaitResult::TimedOut;
                return Ok(Flow::Stop);
            }
            Ok(Flow::Continue)
        })?;
    Ok(match exit {
        Exit::Shutdown => WaitResult::Shutdown,
        Exit::Stopped => result,
    })
}
