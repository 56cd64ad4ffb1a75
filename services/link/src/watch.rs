//! The link's own view of every topic it carries: a subscriber per topic, opened through the bus
//! before the link bridges anything, so that each service exists with the message contract's
//! limits (the link's mirrors would otherwise take iceoryx2's defaults). It counts what was
//! published here (out) and what arrived from the peer (in), and times each arrival's hop: from the
//! trace's last stamp (the peer's publication; for odometry, which carries its frame's trace,
//! the frame's) to this host.

use std::fmt::Debug;
use std::rc::Rc;

use iceoryx2::prelude::ZeroCopySend;
use pixelnav_bus::{Bus, BusError, Source};
use pixelnav_latency::LatencyRecorder;
use pixelnav_types::{Trace, topics};

/// Counts and hop latencies of one topic.
#[derive(Default)]
pub struct TopicCounts {
    pub samples: u64,
    /// Samples whose trace arrived in a frame id older than the one before (reordered).
    pub out_of_order: u64,
    /// Frame ids skipped between consecutive samples (a latest-wins producer skips too, so this is
    /// an upper bound on what the link lost).
    pub frame_gaps: u64,
    pub last_frame: Option<u64>,
    /// Arrival here minus the publication stamp of the sample's last stage (in topics only;
    /// clamped at 0: across computers a peer's clock ahead of this one makes hops look negative).
    pub hop: LatencyRecorder,
    /// The smallest hop, signed (what the clock offset is estimated from).
    pub hop_min_ns: i64,
}

impl TopicCounts {
    fn saw(&mut self, trace: &Trace, now_ns: u64, time_hop: bool) {
        self.samples += 1;
        match self.last_frame {
            Some(last) if trace.frame_id < last => self.out_of_order += 1,
            Some(last) if trace.frame_id > last + 1 => self.frame_gaps += trace.frame_id - last - 1,
            _ => {}
        }
        // The newest frame id seen: a late sample does not reopen the gap it left.
        self.last_frame = Some(
            self.last_frame
                .map_or(trace.frame_id, |l| l.max(trace.frame_id)),
        );
        if time_hop && let Some(stamp) = trace.last() {
            let hop = now_ns as i64 - stamp.published_ns as i64;
            self.hop_min_ns = match self.hop.is_empty() {
                true => hop,
                false => self.hop_min_ns.min(hop),
            };
            self.hop.record_ns(hop.max(0) as u64);
        }
    }
}

/// One topic's subscriber, whatever its message type: its wake-up source and the traces of what
/// it queued.
pub struct Watch {
    topic: &'static str,
    source: Rc<dyn Source>,
    next_trace: Box<dyn Fn() -> Result<Option<Trace>, BusError>>,
}

impl Watch {
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    pub fn source(&self) -> &dyn Source {
        self.source.as_ref()
    }

    /// What the link saw of this topic so far; `arrivals`: an in topic (only those are timed).
    pub fn report(&self, counts: &TopicCounts, arrivals: bool) -> crate::TopicReport {
        let us = |ns: u64| ns as f64 / 1e3;
        let timed = arrivals && !counts.hop.is_empty();
        crate::TopicReport {
            topic: self.topic.to_string(),
            direction: if arrivals { "in" } else { "out" }.into(),
            samples: counts.samples,
            frame_gaps: counts.frame_gaps,
            out_of_order: counts.out_of_order,
            hop_min_us: timed.then(|| counts.hop_min_ns as f64 / 1e3),
            hop_p50_us: timed.then(|| us(counts.hop.percentile_ns(50.0))),
            hop_p99_us: timed.then(|| us(counts.hop.percentile_ns(99.0))),
            hop_max_us: timed.then(|| us(counts.hop.percentile_ns(100.0))),
        }
    }

    /// Takes every queued sample into `counts`.
    pub fn drain(
        &self,
        counts: &mut TopicCounts,
        now_ns: u64,
        time_hop: bool,
    ) -> Result<(), BusError> {
        while let Some(trace) = (self.next_trace)()? {
            counts.saw(&trace, now_ns, time_hop);
        }
        Ok(())
    }
}

/// A watch of `topic` through `sub`, whose next trace `next` reads.
fn watching<S: Source + 'static>(
    topic: &'static str,
    sub: S,
    next: impl Fn(&S) -> Result<Option<Trace>, BusError> + 'static,
) -> Watch {
    let sub = Rc::new(sub);
    let reader = sub.clone();
    Watch {
        topic,
        source: sub,
        next_trace: Box::new(move || next(&reader)),
    }
}

fn slice<H: Debug + ZeroCopySend + 'static, T: Debug + ZeroCopySend + 'static>(
    bus: &Bus,
    topic: &topics::Topic<H, [T]>,
    trace: fn(&H) -> &Trace,
) -> Result<Watch, BusError> {
    let sub = bus.slice_subscriber(topic)?;
    Ok(watching(topic.name, sub, move |s| {
        Ok(s.receive()?.map(|x| *trace(x.user_header())))
    }))
}

fn fixed<P: Debug + ZeroCopySend + 'static>(
    bus: &Bus,
    topic: &topics::Topic<(), P>,
    trace: fn(&P) -> &Trace,
) -> Result<Watch, BusError> {
    let sub = bus.subscriber(topic)?;
    Ok(watching(topic.name, sub, move |s| {
        Ok(s.receive()?.map(|x| *trace(x.payload())))
    }))
}

/// Opens the topic named `name` (one of [`topics::DATA_TOPICS`]) with its contract's limits.
pub fn open(bus: &Bus, name: &str) -> Result<Watch, BusError> {
    match name {
        "frame" => slice(bus, &topics::FRAME, |h| &h.trace),
        "mask" => slice(bus, &topics::MASK, |h| &h.trace),
        "mask_truth" => slice(bus, &topics::MASK_TRUTH, |h| &h.trace),
        "features" => slice(bus, &topics::FEATURES, |h| &h.trace),
        "global_descriptor" => slice(bus, &topics::GLOBAL_DESCRIPTOR, |h| &h.trace),
        "matches" => slice(bus, &topics::MATCHES, |h| &h.trace),
        "rollouts" => slice(bus, &topics::ROLLOUTS, |h| &h.trace),
        "subgoal" => fixed(bus, &topics::SUBGOAL, |p| &p.trace),
        "subgoal_pixel" => fixed(bus, &topics::SUBGOAL_PIXEL, |p| &p.trace),
        "command" => fixed(bus, &topics::COMMAND, |p| &p.trace),
        "odometry" => fixed(bus, &topics::ODOMETRY, |p| &p.trace),
        "sim_truth" => fixed(bus, &topics::SIM_TRUTH, |p| &p.trace),
        other => Err(BusError::new(
            other,
            "not a topic a link carries".to_string(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gaps_reordering_and_hops_of_arrivals() {
        let trace = |frame: u64, published_ns: u64| {
            let mut t = Trace::new(frame, 0);
            t.push(pixelnav_types::Stage::Camera, 0, published_ns);
            t
        };
        let mut c = TopicCounts::default();
        c.saw(&trace(1, 100), 1_100, true);
        c.saw(&trace(2, 200), 2_200, true);
        c.saw(&trace(5, 300), 3_300, true); // 3 and 4 skipped
        c.saw(&trace(4, 400), 4_400, true); // reordered
        c.saw(&trace(6, 500), 5_500, true); // after the late 4: no new gap
        assert_eq!(c.samples, 5);
        assert_eq!(c.frame_gaps, 2);
        assert_eq!(c.out_of_order, 1);
        assert_eq!(c.hop_min_ns, 1_000);
        assert_eq!(c.hop.len(), 5);
        assert!((c.hop.percentile_ns(100.0) as i64 - 5_000).abs() <= 50);
        // A peer clock ahead of this one: a negative hop, kept signed for the minimum.
        c.saw(&trace(7, 9_000), 6_000, true);
        assert_eq!(c.hop_min_ns, -3_000);
        let mut out = TopicCounts::default();
        out.saw(&trace(1, 100), 1_100, false);
        assert!(out.hop.is_empty(), "samples sent from here have no hop");
    }

    #[test]
    fn every_topic_a_link_may_carry_can_be_watched() {
        let domain = format!("watch-{}", std::process::id() % 100_000);
        pixelnav_bus::set_domain(Some(&domain)).unwrap();
        let pipeline = pixelnav_types::PipelineName::new("watch-test").unwrap();
        let bus = Bus::open(&pipeline, "watch-test").unwrap();
        for name in topics::DATA_TOPICS {
            let w = open(&bus, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(w.topic(), name);
        }
        assert!(open(&bus, "heartbeat").is_err());
        let root = pixelnav_bus::iceoryx2_config().unwrap().global.root_path();
        drop(bus);
        let _ = std::fs::remove_dir_all(root.to_string());
    }
}
