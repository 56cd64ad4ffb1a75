//! A slow network, on purpose: `[link] inject_delay_ms` holds every frame this host receives from
//! the peer that long before the link may ingest it, as a congested or long network path would.
//! For tests of what a robot does when its inputs arrive late (the controller's
//! `max_input_age_ms`); 0, the default, passes frames through untouched.
//!
//! It wraps the carrier (zenoh's, here), so discovery, counting and the link itself are as in a
//! real run: only the time at which bytes become available changes.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use iceoryx2_bb_elementary::generation::Generation;
use iceoryx2_link_backend::service_description::ServiceDescriptor;
use iceoryx2_link_backend::{Reactive, WakeHandle};
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame, Offer};

pub struct Delayed<C> {
    inner: C,
    delay: Duration,
}

impl<C> Delayed<C> {
    pub fn new(inner: C, delay: Duration) -> Delayed<C> {
        Delayed { inner, delay }
    }
}

impl<C: Carrier> Carrier for Delayed<C> {
    type AnnouncementError = C::AnnouncementError;
    type ListError = C::ListError;
    type ChannelError = C::ChannelError;
    type Channel = DelayedChannel<C::Channel>;

    fn announce(&mut self, announcement: Announcement) -> Result<(), Self::AnnouncementError> {
        self.inner.announce(announcement)
    }

    fn generation(&self) -> Generation {
        self.inner.generation()
    }

    fn offers(&self, callback: &mut dyn FnMut(Offer)) -> Result<(), Self::ListError> {
        self.inner.offers(callback)
    }

    fn open_channel(
        &mut self,
        descriptor: &ServiceDescriptor,
    ) -> Result<Self::Channel, Self::ChannelError> {
        Ok(DelayedChannel {
            inner: self.inner.open_channel(descriptor)?,
            delay: self.delay,
            held: VecDeque::new(),
        })
    }
}

impl<C: Reactive> Reactive for Delayed<C> {
    fn attach(&mut self, wake: WakeHandle) {
        self.inner.attach(wake)
    }
}

pub struct DelayedChannel<C> {
    inner: C,
    delay: Duration,
    /// Frames received and when, oldest first, until they are due.
    held: VecDeque<(Instant, Vec<u8>)>,
}

impl<C: Channel> Channel for DelayedChannel<C> {
    type Error = C::Error;

    fn send(&mut self, frame: Frame<'_>) -> Result<(), Self::Error> {
        self.inner.send(frame)
    }

    fn receive<R>(&mut self, on_frame: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, Self::Error> {
        if self.delay.is_zero() {
            return self.inner.receive(on_frame);
        }
        while let Some(bytes) = self.inner.receive(<[u8]>::to_vec)? {
            self.held.push_back((Instant::now(), bytes));
        }
        // Nothing wakes the link when a held frame falls due: the link's loop ticks while a
        // delay is set (see the service).
        match self.held.front() {
            Some((at, _)) if at.elapsed() >= self.delay => {
                let (_, bytes) = self.held.pop_front().expect("front exists");
                Ok(Some(on_frame(&bytes)))
            }
            _ => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A channel that has the frames it was given to hand out.
    struct Queue(VecDeque<Vec<u8>>);

    impl Channel for Queue {
        type Error = std::convert::Infallible;
        fn send(&mut self, frame: Frame<'_>) -> Result<(), Self::Error> {
            self.0.push_back(frame.to_bytes());
            Ok(())
        }
        fn receive<R>(&mut self, f: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, Self::Error> {
            Ok(self.0.pop_front().map(|b| f(&b)))
        }
    }

    fn channel(delay_ms: u64) -> DelayedChannel<Queue> {
        DelayedChannel {
            inner: Queue(VecDeque::new()),
            delay: Duration::from_millis(delay_ms),
            held: VecDeque::new(),
        }
    }

    fn send(c: &mut DelayedChannel<Queue>, byte: u8) {
        let frame = Frame {
            header: &[byte],
            payload: &[],
        };
        c.send(frame).unwrap();
    }

    #[test]
    fn frames_come_out_in_order_only_once_they_are_due() {
        let mut c = channel(200);
        send(&mut c, 1);
        send(&mut c, 2);
        assert_eq!(c.receive(|b| b.to_vec()).unwrap(), None, "held");
        std::thread::sleep(Duration::from_millis(250));
        send(&mut c, 3);
        assert_eq!(c.receive(|b| b.to_vec()).unwrap(), Some(vec![1]));
        assert_eq!(c.receive(|b| b.to_vec()).unwrap(), Some(vec![2]));
        assert_eq!(c.receive(|b| b.to_vec()).unwrap(), None, "3 is not due");
    }

    #[test]
    fn no_delay_passes_frames_straight_through() {
        let mut c = channel(0);
        send(&mut c, 7);
        assert_eq!(c.receive(|b| b.to_vec()).unwrap(), Some(vec![7]));
    }
}
