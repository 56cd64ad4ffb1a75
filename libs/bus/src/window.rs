//! Forwarding by reference: a stage that passes a frame on publishes a small message naming it
//! (its trace's frame id), and the next stage takes the frame itself from the frame topic's
//! shared memory, where its publisher wrote it once. Nothing copies the frame on the way; every
//! stage reads the same bytes.

use std::collections::VecDeque;
use std::fmt::Debug;

use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use pixelnav_types::Topic;

use crate::port::MAX_BORROWED_SAMPLES;
use crate::{Bus, BusError, Received};

/// The newest samples of a slice topic, held in shared memory so that a message referring to
/// one of them can be joined with it. It never waits on the topic (it has no listener, so the
/// publisher wakes nobody for it); it takes in what arrived whenever it is asked.
pub struct SampleWindow<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static> {
    port: IoxSubscriber<ipc::Service, [T], H>,
    held: VecDeque<Received<H, [T]>>,
    capacity: usize,
    key: fn(&H) -> u64,
    service: String,
}

impl Bus {
    /// A window of the last `capacity` samples of `topic`, found by `key` of their header. Each
    /// held sample is one the publisher cannot reuse, and taking in the next one borrows one
    /// more before the oldest goes, so a window holds at most one less than a subscriber may.
    pub fn slice_window<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static>(
        &self,
        topic: &Topic<H, [T]>,
        capacity: usize,
        key: fn(&H) -> u64,
    ) -> Result<SampleWindow<H, T>, BusError> {
        let service = self.service_name(topic.name);
        let most = MAX_BORROWED_SAMPLES - 1;
        if capacity == 0 || capacity > most {
            return Err(BusError::new(
                &service,
                format!("a sample window holds 1 to {most} samples, not {capacity}"),
            ));
        }
        Ok(SampleWindow {
            port: self.slice_subscriber_port(topic)?,
            held: VecDeque::with_capacity(capacity),
            capacity,
            key,
            service,
        })
    }
}

impl<H: Debug + ZeroCopySend, T: Debug + ZeroCopySend + 'static> SampleWindow<H, T> {
    /// The held sample whose header's key is `key`, after taking in what arrived. `None` when it
    /// never came or the publisher has run more than the window's capacity ahead of the caller.
    pub fn find(&mut self, key: u64) -> Result<Option<&Received<H, [T]>>, BusError> {
        self.take_in()?;
        let key_of = self.key;
        Ok(self
            .held
            .iter()
            .rev()
            .find(|s| key_of(s.user_header()) == key))
    }

    fn take_in(&mut self) -> Result<(), BusError> {
        while let Some(sample) = self
            .port
            .receive()
            .map_err(|e| BusError::new(&self.service, format!("cannot receive: {e:?}")))?
        {
            if self.held.len() == self.capacity {
                self.held.pop_front();
            }
            self.held.push_back(sample);
        }
        Ok(())
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

#[cfg(test)]
mod tests {
    use pixelnav_types::{FrameHeader, PipelineName, Trace};

    use super::*;

    const FRAMES: Topic<FrameHeader, [u8]> = Topic::new("window_test", 8);

    fn bus(tag: &str) -> Bus {
        let name = PipelineName::new(&format!("wt-{tag}-{}", std::process::id())).unwrap();
        Bus::open(&name, &format!("window-test-{tag}")).unwrap()
    }

    fn frame_id(h: &FrameHeader) -> u64 {
        h.trace.frame_id
    }

    #[test]
    fn finds_the_named_frame_among_the_newest_and_forgets_older_ones() {
        let bus = bus("find");
        let publisher = bus.slice_publisher(&FRAMES, 64).unwrap();
        let mut window = bus.slice_window(&FRAMES, 2, frame_id).unwrap();
        for id in 0..5u64 {
            publisher
                .send_with(64, |buf| {
                    buf[..8].copy_from_slice(&id.to_le_bytes());
                    FrameHeader::rgb8(Trace::new(id, 0), 0, 4, 4)
                })
                .unwrap();
        }
        for id in [4u64, 3] {
            let frame = window.find(id).unwrap().expect("one of the two newest");
            assert_eq!(frame.user_header().trace.frame_id, id);
            assert_eq!(frame.payload()[..8], id.to_le_bytes());
        }
        assert!(window.find(2).unwrap().is_none(), "older than the window");
        assert!(window.find(9).unwrap().is_none(), "never sent");
    }

    #[test]
    fn a_window_larger_than_a_subscriber_may_borrow_is_refused_by_name() {
        let bus = bus("size");
        for capacity in [0, MAX_BORROWED_SAMPLES] {
            let err = bus
                .slice_window(&FRAMES, capacity, frame_id)
                .err()
                .expect("refused");
            let text = err.to_string();
            assert!(text.contains("window_test"), "{text}");
            assert!(text.contains(&format!("not {capacity}")), "{text}");
        }
    }
}
