//! The periodic "I am alive" every service sends, which the supervisor's liveness check reads.

use std::time::Duration;

use pixelnav_types::{Heartbeat, monotonic_ns, service_state, topics};

use crate::{Bus, BusError, Publisher};

pub struct HeartbeatPublisher {
    publisher: Publisher<(), Heartbeat>,
    service: String,
    period_ns: u64,
    last_ns: u64,
    seq: u64,
}

impl HeartbeatPublisher {
    pub fn new(bus: &Bus, service: &str, period: Duration) -> Result<HeartbeatPublisher, BusError> {
        Ok(HeartbeatPublisher {
            publisher: bus.publisher(&topics::HEARTBEAT)?,
            service: service.to_string(),
            period_ns: period.as_nanos() as u64,
            last_ns: 0,
            seq: 0,
        })
    }

    /// The service the heartbeats are of.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Sends a heartbeat with `state` now.
    pub fn beat(&mut self, state: u32, published: u64) -> Result<(), BusError> {
        let now = monotonic_ns();
        self.seq += 1;
        self.last_ns = now;
        self.publisher.send(Heartbeat::new(
            &self.service,
            state,
            self.seq,
            now,
            published,
        ))
    }

    /// Sends a READY heartbeat if a period has passed since the last one.
    pub fn beat_if_due(&mut self, published: u64) -> Result<(), BusError> {
        if monotonic_ns().saturating_sub(self.last_ns) >= self.period_ns {
            self.beat(service_state::READY, published)?;
        }
        Ok(())
    }
}
