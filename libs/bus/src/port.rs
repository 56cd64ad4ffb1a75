//! Typed publishers and subscribers: an iceoryx2 pub/sub port plus the event port that wakes the
//! other side.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::publish_subscribe::{
    Builder, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use pixelnav_types::Topic;

use crate::{Bus, BusError};

/// An opened pub/sub service of payload `P` and header `H`, which makes ports.
type ServiceOf<P, H> = PortFactory<ipc::Service, P, H>;

/// Room for every process of a pipeline to listen to or notify any topic.
const MAX_EVENT_PORTS: usize = 64;
const OPEN_ATTEMPTS: u32 = 50;
/// Samples one subscriber may hold at once (a [`crate::SampleWindow`] holds one less).
pub(crate) const MAX_BORROWED_SAMPLES: usize = 4;

pub struct Publisher<H: Debug + ZeroCopySend, P: IceoryxSend + Debug + ?Sized + 'static> {
    port: IoxPublisher<ipc::Service, P, H>,
    notifier: Notifier<ipc::Service>,
    service: String,
    sent: crate::SentCount,
}

pub struct Subscriber<H: Debug + ZeroCopySend, P: IceoryxSend + Debug + ?Sized + 'static> {
    port: IoxSubscriber<ipc::Service, P, H>,
    listener: Listener<ipc::Service>,
    service: String,
}

/// Everything a topic's ports share: the same limits on every open, so whoever creates the service
/// fixes what all others expect, and a mismatch is an error instead of a silent downgrade.
fn configure<P: IceoryxSend + Debug + ?Sized + 'static, H: Debug + ZeroCopySend>(
    builder: Builder<P, H, ipc::Service>,
    topic: &Topic<H, P>,
) -> Builder<P, H, ipc::Service> {
    builder
        .max_publishers(topic.max_publishers)
        .max_subscribers(topic.max_subscribers)
        .subscriber_max_buffer_size(topic.buffer)
        .history_size(1)
        .subscriber_max_borrowed_samples(MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(topic.latest_wins)
}

/// Chunks a slice publisher writes once when it is created. A fresh shared-memory chunk costs
/// a page fault per 4 KiB on first touch (a VGA frame: 225 faults; frames 0 and 1 of `bench
/// ipc`'s copying relay took 3-7 ms before this, read off per-frame stamps, not a bench row). The pool hands out the chunk returned
/// last first, so a publisher at a steady rate cycles through a few chunks: these.
const PREFAULTED_CHUNKS: usize = 4;

fn prefault<
    H: Debug + ZeroCopySend + Default,
    T: Debug + ZeroCopySend + Default + Copy + 'static,
>(
    port: &IoxPublisher<ipc::Service, [T], H>,
    len: usize,
) {
    // Loaned and dropped unsent: the chunks go back to the pool, now mapped. A loan that fails
    // only leaves a chunk cold, so it is not an error.
    let loans: Vec<_> = (0..PREFAULTED_CHUNKS)
        .map_while(|_| port.loan_slice_uninit(len).ok())
        .map(|sample| sample.write_from_fn(|_| T::default()))
        .collect();
    drop(loans);
}

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Refuses a publisher whose first chunks alone do not fit in the free shared memory: touching
/// them would end in SIGBUS (a full tmpfs) or in the kernel's OOM killer picking some process of
/// the robot, not in an error.
fn shared_memory_room(service: &str, bytes: usize) -> Result<(), BusError> {
    let path = std::ffi::CString::new(SHM_DIR).expect("no NUL");
    // SAFETY: statvfs fills the struct it is given; an all-zero statvfs is a valid value.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut st) } != 0 {
        return Ok(()); // no /dev/shm to measure: iceoryx2 reports what it finds
    }
    let free = st.f_bavail as u128 * st.f_frsize as u128;
    if bytes as u128 > free {
        let mib = |b: u128| b as f64 / (1 << 20) as f64;
        return Err(BusError::new(
            service,
            format!(
                "needs {:.0} MiB of shared memory ({PREFAULTED_CHUNKS} samples), but {SHM_DIR} has \
                 {:.0} MiB free: use a smaller frame size, or give {SHM_DIR} more room \
                 (mount -o remount,size=... {SHM_DIR}, or a container's --shm-size)",
                mib(bytes as u128),
                mib(free)
            ),
        ));
    }
    Ok(())
}

/// Opening races with another process creating the same service; those states pass in
/// milliseconds, so retry them and report everything else at once.
fn open_with_retry<T, F>(service: &str, mut open: F) -> Result<T, BusError>
where
    F: FnMut() -> Result<T, PublishSubscribeOpenOrCreateError>,
{
    let mut attempt = 0;
    loop {
        match open() {
            Ok(v) => return Ok(v),
            Err(e) if attempt < OPEN_ATTEMPTS && is_transient(&e) => {
                attempt += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => return Err(BusError::new(service, describe_open_error(&e))),
        }
    }
}

fn is_transient(e: &PublishSubscribeOpenOrCreateError) -> bool {
    use PublishSubscribeOpenError as O;
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError as C;
    matches!(
        e,
        PublishSubscribeOpenOrCreateError::SystemInFlux
            | PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                O::HangsInCreation | O::DoesNotExist | O::IsMarkedForDestruction
            )
            | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                C::AlreadyExists | C::IsBeingCreatedByAnotherInstance | C::HangsInCreation
            )
    )
}

fn describe_open_error(e: &PublishSubscribeOpenOrCreateError) -> String {
    use PublishSubscribeOpenError as O;
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(O::IncompatibleTypes) => {
            "exists with a different message type (header or payload differ in name, size or \
             alignment): the processes were built from different versions of the message contract"
                .to_string()
        }
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::IncompatibleOverflowBehavior
            | O::DoesNotSupportRequestedAmountOfNodes,
        ) => format!(
            "exists with incompatible limits ({e:?}): it was created by a process with another \
             topic definition"
        ),
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            O::ExceedsMaxNumberOfNodes,
        ) => "has no room for another process (max nodes reached)".to_string(),
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            O::InsufficientPermissions,
        ) => {
            "insufficient permissions: shared memory of iceoryx2 is owner-only; run every process \
             of a pipeline as the same user"
                .to_string()
        }
        other => format!("cannot open or create: {other:?}"),
    }
}

fn event_service(bus: &Bus, service: &str) -> Result<EventFactory<ipc::Service>, BusError> {
    let name = service_name(service)?;
    let mut attempt = 0;
    loop {
        match bus
            .node()
            .service_builder(&name)
            .event()
            .max_notifiers(MAX_EVENT_PORTS)
            .max_listeners(MAX_EVENT_PORTS)
            .open_or_create()
        {
            Ok(f) => return Ok(f),
            Err(_) if attempt < OPEN_ATTEMPTS => {
                attempt += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                return Err(BusError::new(
                    service,
                    format!("cannot open its event service: {e:?}"),
                ));
            }
        }
    }
}

fn service_name(service: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(service)
        .map_err(|e| BusError::new(service, format!("invalid service name: {e:?}")))
}

impl Bus {
    /// The pub/sub service of a topic of fixed-size messages, opened (or created) with the
    /// topic's limits, and its full name.
    fn fixed_service<P: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<(), P>,
    ) -> Result<(String, ServiceOf<P, ()>), BusError> {
        let service = self.service_name(topic.name);
        let name = service_name(&service)?;
        let factory = open_with_retry(&service, || {
            configure(
                self.node().service_builder(&name).publish_subscribe::<P>(),
                topic,
            )
            .open_or_create()
        })?;
        Ok((service, factory))
    }

    /// The pub/sub service of a header-plus-slice topic, opened (or created) with the topic's
    /// limits, and its full name.
    fn slice_service<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<H, [T]>,
    ) -> Result<(String, ServiceOf<[T], H>), BusError> {
        let service = self.service_name(topic.name);
        let name = service_name(&service)?;
        let factory = open_with_retry(&service, || {
            configure(
                self.node()
                    .service_builder(&name)
                    .publish_subscribe::<[T]>()
                    .user_header::<H>(),
                topic,
            )
            .open_or_create()
        })?;
        Ok((service, factory))
    }

    /// A publisher of fixed-size messages.
    pub fn publisher<P: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<(), P>,
    ) -> Result<Publisher<(), P>, BusError> {
        let (service, factory) = self.fixed_service(topic)?;
        let port = factory
            .publisher_builder()
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create publisher: {e:?}")))?;
        Publisher::with_port(self, topic.name, service, port)
    }

    /// A publisher of a header plus a runtime-sized slice. `initial_len` sizes the shared
    /// memory; longer slices grow it (power of two), costing a fraction of a millisecond once.
    pub fn slice_publisher<
        H: Debug + ZeroCopySend + Default,
        T: Debug + ZeroCopySend + Copy + Default + 'static,
    >(
        &self,
        topic: &Topic<H, [T]>,
        initial_len: usize,
    ) -> Result<Publisher<H, [T]>, BusError> {
        let (service, factory) = self.slice_service(topic)?;
        shared_memory_room(
            &service,
            PREFAULTED_CHUNKS * initial_len.max(1) * std::mem::size_of::<T>(),
        )?;
        let port = factory
            .publisher_builder()
            .initial_max_slice_len(initial_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(PREFAULTED_CHUNKS)
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create publisher: {e:?}")))?;
        prefault(&port, initial_len);
        Publisher::with_port(self, topic.name, service, port)
    }

    /// A subscriber of fixed-size messages. The listener is created before the subscriber so
    /// that no notification between the two is missed.
    pub fn subscriber<P: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<(), P>,
    ) -> Result<Subscriber<(), P>, BusError> {
        let (service, factory) = self.fixed_service(topic)?;
        let listener = listener(self, &service)?;
        let port = factory
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create subscriber: {e:?}")))?;
        Ok(Subscriber {
            port,
            listener,
            service,
        })
    }

    pub fn slice_subscriber<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<H, [T]>,
    ) -> Result<Subscriber<H, [T]>, BusError> {
        let service = self.service_name(topic.name);
        let listener = listener(self, &service)?;
        let port = self.slice_subscriber_port(topic)?;
        Ok(Subscriber {
            port,
            listener,
            service,
        })
    }

    /// The pub/sub half of a slice subscriber, for readers that never wait on the topic.
    pub(crate) fn slice_subscriber_port<
        H: Debug + ZeroCopySend,
        T: Debug + ZeroCopySend + 'static,
    >(
        &self,
        topic: &Topic<H, [T]>,
    ) -> Result<IoxSubscriber<ipc::Service, [T], H>, BusError> {
        let (service, factory) = self.slice_service(topic)?;
        factory
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create subscriber: {e:?}")))
    }
}

/// Wakes a topic's subscribers without sending anything: for a process that puts samples into a
/// topic by a way of its own (the link between hosts, whose ingested samples and bridged
/// notifications can arrive in either order).
pub struct Waker {
    notifier: Notifier<ipc::Service>,
    service: String,
}

impl Waker {
    pub fn wake(&self) -> Result<(), BusError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| BusError::new(&self.service, format!("cannot notify: {e:?}")))
    }
}

impl Bus {
    /// A [`Waker`] of `topic`'s subscribers.
    pub fn waker(&self, topic: &str) -> Result<Waker, BusError> {
        let service = self.service_name(topic);
        let notifier = event_service(self, &service)?
            .notifier_builder()
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create notifier: {e:?}")))?;
        Ok(Waker { notifier, service })
    }
}

fn listener(bus: &Bus, service: &str) -> Result<Listener<ipc::Service>, BusError> {
    event_service(bus, service)?
        .listener_builder()
        .create()
        .map_err(|e| BusError::new(service, format!("cannot create listener: {e:?}")))
}

impl<H: Debug + ZeroCopySend, P: IceoryxSend + Debug + ?Sized + 'static> Publisher<H, P> {
    fn with_port(
        bus: &Bus,
        topic: &'static str,
        service: String,
        port: IoxPublisher<ipc::Service, P, H>,
    ) -> Result<Publisher<H, P>, BusError> {
        let notifier = event_service(bus, &service)?
            .notifier_builder()
            .create()
            .map_err(|e| BusError::new(&service, format!("cannot create notifier: {e:?}")))?;
        Ok(Publisher {
            port,
            notifier,
            service,
            sent: bus.count_sent(topic),
        })
    }

    pub fn service(&self) -> &str {
        &self.service
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.sent.get()
    }

    fn after_send(&self) -> Result<(), BusError> {
        self.sent.set(self.sent.get() + 1);
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| BusError::new(&self.service, format!("cannot notify: {e:?}")))
    }
}

impl<P: Debug + ZeroCopySend + Copy + 'static> Publisher<(), P> {
    pub fn send(&self, value: P) -> Result<(), BusError> {
        let sample = self
            .port
            .loan_uninit()
            .map_err(|e| BusError::new(&self.service, format!("cannot loan a sample: {e:?}")))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| BusError::new(&self.service, format!("cannot send: {e:?}")))?;
        self.after_send()
    }
}

impl<H: Debug + ZeroCopySend + Default, T: Debug + ZeroCopySend + Copy + Default + 'static>
    Publisher<H, [T]>
{
    /// Loans `len` elements in shared memory, lets `fill` write the payload in place and return
    /// the header, and sends. The payload starts as `T::default()`; `fill` runs just before the
    /// send, so a time stamp it puts in the header is a send stamp.
    pub fn send_with(&self, len: usize, fill: impl FnOnce(&mut [T]) -> H) -> Result<(), BusError> {
        let sample = self.port.loan_slice_uninit(len).map_err(|e| {
            BusError::new(&self.service, format!("cannot loan {len} elements: {e:?}"))
        })?;
        let mut sample = sample.write_from_fn(|_| T::default());
        let header = fill(sample.payload_mut());
        *sample.user_header_mut() = header;
        sample
            .send()
            .map_err(|e| BusError::new(&self.service, format!("cannot send: {e:?}")))?;
        self.after_send()
    }

    /// Copies `data` into shared memory and sends it.
    pub fn send_copy(&self, header: H, data: &[T]) -> Result<(), BusError> {
        let mut sample = self.port.loan_slice_uninit(data.len()).map_err(|e| {
            BusError::new(
                &self.service,
                format!("cannot loan {} elements: {e:?}", data.len()),
            )
        })?;
        *sample.user_header_mut() = header;
        sample
            .write_from_slice(data)
            .send()
            .map_err(|e| BusError::new(&self.service, format!("cannot send: {e:?}")))?;
        self.after_send()
    }
}

/// A received message, borrowed from shared memory until dropped.
pub type Received<H, P> = Sample<ipc::Service, P, H>;

/// The newest message and how many older ones were skipped to get it.
pub type Latest<H, P> = (Received<H, P>, usize);

impl<H: Debug + ZeroCopySend, P: IceoryxSend + Debug + ?Sized + 'static> Subscriber<H, P> {
    pub fn service(&self) -> &str {
        &self.service
    }

    pub(crate) fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// Drains a queue, keeping the newest element and counting the rest.
fn drain_latest<S>(
    mut next: impl FnMut() -> Result<Option<S>, BusError>,
) -> Result<Option<(S, usize)>, BusError> {
    let mut newest = None;
    let mut skipped = 0;
    while let Some(s) = next()? {
        if newest.replace(s).is_some() {
            skipped += 1;
        }
    }
    Ok(newest.map(|s| (s, skipped)))
}

impl<P: Debug + ZeroCopySend + 'static> Subscriber<(), P> {
    /// The next queued message, oldest first.
    pub fn receive(&self) -> Result<Option<Received<(), P>>, BusError> {
        self.port
            .receive()
            .map_err(|e| BusError::new(&self.service, format!("cannot receive: {e:?}")))
    }

    /// The newest queued message, dropping older ones, and how many were dropped.
    pub fn latest(&self) -> Result<Option<Latest<(), P>>, BusError> {
        drain_latest(|| self.receive())
    }
}

impl<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static> Subscriber<H, [T]> {
    /// The next queued message, oldest first.
    pub fn receive(&self) -> Result<Option<Received<H, [T]>>, BusError> {
        self.port
            .receive()
            .map_err(|e| BusError::new(&self.service, format!("cannot receive: {e:?}")))
    }

    /// The newest queued message, dropping older ones, and how many were dropped.
    pub fn latest(&self) -> Result<Option<Latest<H, [T]>>, BusError> {
        drain_latest(|| self.receive())
    }
}
