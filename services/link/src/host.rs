//! What a host's link tells the other hosts, twice a second, on the `host` topic: which host it
//! is, its supervisor's services and the link's counts and hops. `pixelnav status` shows the
//! peer's services from it, `pixelnav latency` the hops both ways and the clock offset. The link
//! carries this topic both ways without being told (it is not one of `[link] out` / `in`).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pixelnav_bus::{Bus, BusError, Publisher, Source, Subscriber};
use pixelnav_supervisor::control::{self, Request, Status};
use pixelnav_types::topics;
use serde::{Deserialize, Serialize};

use crate::LinkReport;

/// The largest report a host sends: a supervisor of 30 services and every topic fit in a tenth.
pub const MAX_BYTES: usize = 64 * 1024;
/// How often a link sends its host's report.
pub const PERIOD: Duration = Duration::from_millis(500);

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HostReport {
    /// The computer's name (two domains on one computer share it; the link's domain tells them
    /// apart).
    pub hostname: String,
    /// The host's supervisor as `pixelnav status --json` shows it there; `None` while it did not
    /// answer.
    pub status: Option<Status>,
    pub link: LinkReport,
}

impl HostReport {
    /// Which host this is: computer and domain.
    pub fn id(&self) -> HostId {
        HostId {
            hostname: self.hostname.clone(),
            domain: self.link.domain.clone(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct HostId {
    pub hostname: String,
    pub domain: Option<String>,
}

impl HostId {
    /// This process's host: the computer's name and the bus's domain.
    pub fn here() -> Result<HostId, BusError> {
        Ok(HostId {
            hostname: hostname(),
            domain: pixelnav_bus::domain()?.map(str::to_string),
        })
    }
}

impl HostId {
    /// For tables: `domain@hostname`, or the hostname alone.
    pub fn short(&self) -> String {
        match &self.domain {
            Some(d) => format!("{d}@{}", self.hostname),
            None => self.hostname.clone(),
        }
    }
}

impl std::fmt::Display for HostId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.domain {
            Some(d) => write!(f, "{} (domain {d})", self.hostname),
            None => f.write_str(&self.hostname),
        }
    }
}

/// The computer's name, as the kernel has it.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// This host's report to the others, every [`PERIOD`].
pub struct HostSender {
    publisher: Publisher<(), [u8]>,
    hostname: String,
    /// The supervisor's latest answer (see [`watch_supervisor`]).
    status: Arc<Mutex<Option<Status>>>,
    last: Option<Instant>,
    too_large_told: bool,
}

impl HostSender {
    /// Opens the `host` topic (before the link bridges it: contract limits) and starts asking the
    /// supervisor of the bus's pipeline for its status until `stop`.
    pub fn open(bus: &Bus, stop: Arc<AtomicBool>) -> anyhow::Result<HostSender> {
        Ok(HostSender {
            publisher: bus.slice_publisher(&topics::HOST, MAX_BYTES)?,
            hostname: hostname(),
            status: watch_supervisor(bus.pipeline().as_str().to_string(), stop)?,
            last: None,
            too_large_told: false,
        })
    }

    /// Whether a period has passed since the last report.
    pub fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= PERIOD)
    }

    /// Sends this host's report with what the link saw.
    pub fn send(&mut self, link: LinkReport) -> anyhow::Result<()> {
        self.last = Some(Instant::now());
        let report = HostReport {
            hostname: self.hostname.clone(),
            status: (self.status.lock())
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
            link,
        };
        let json = serde_json::to_vec(&report)?;
        if json.len() <= MAX_BYTES {
            self.publisher.send_copy((), &json)?;
        } else if !self.too_large_told {
            self.too_large_told = true;
            eprintln!(
                "link: this host's report is {} bytes, over the {MAX_BYTES} the host topic holds: the peer will not see it",
                json.len()
            );
        }
        Ok(())
    }
}

/// This host's supervisor's status, asked for on a thread of its own every [`PERIOD`] (a slow
/// answer must not hold up the link's loop); `None` while it does not answer.
fn watch_supervisor(
    pipeline: String,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<Arc<Mutex<Option<Status>>>> {
    let latest = Arc::new(Mutex::new(None));
    let out = latest.clone();
    std::thread::Builder::new()
        .name("link-status".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let status = control::request(&pipeline, &Request::Status, Duration::from_secs(1))
                    .ok()
                    .and_then(|v| serde_json::from_value::<Status>(v).ok());
                *out.lock().unwrap_or_else(|p| p.into_inner()) = status;
                std::thread::sleep(PERIOD);
            }
        })
        .map_err(|e| anyhow::anyhow!("cannot start the link's status thread: {e}"))?;
    Ok(latest)
}

/// The latest report of every host heard on the `host` topic.
pub struct HostReports {
    subscriber: Subscriber<(), [u8]>,
    latest: BTreeMap<HostId, HostReport>,
    /// Reports that did not parse (a peer running another pixelnav): counted, not shown.
    pub unreadable: u64,
}

impl HostReports {
    pub fn open(bus: &Bus) -> Result<HostReports, BusError> {
        Ok(HostReports {
            subscriber: bus.slice_subscriber(&topics::HOST)?,
            latest: BTreeMap::new(),
            unreadable: 0,
        })
    }

    /// What wakes a reader of the reports.
    pub fn source(&self) -> &dyn Source {
        &self.subscriber
    }

    /// Takes in every report that arrived since the last call; whether any did.
    pub fn poll(&mut self) -> Result<bool, BusError> {
        let mut news = false;
        while let Some(s) = self.subscriber.receive()? {
            news = true;
            match serde_json::from_slice::<HostReport>(s.payload()) {
                Ok(r) => {
                    self.latest.insert(r.id(), r);
                }
                Err(_) => self.unreadable += 1,
            }
        }
        Ok(news)
    }

    /// The latest report of each host, in host order.
    pub fn latest(&self) -> impl Iterator<Item = &HostReport> {
        self.latest.values()
    }

    /// Waits up to `timeout` for a report from a host other than `here`; the reports of every
    /// other host heard by then.
    pub fn others(
        &mut self,
        here: &HostId,
        timeout: Duration,
    ) -> Result<Vec<HostReport>, BusError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.poll()?;
            let others: Vec<HostReport> = (self.latest.iter())
                .filter(|(id, _)| *id != here)
                .map(|(_, r)| r.clone())
                .collect();
            if !others.is_empty() || Instant::now() >= deadline {
                return Ok(others);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// The hops of every carried topic both ways, from the reports of two or more hosts' links
/// (each link times what arrives at it), with the clock offset between the first two. Reports
/// of a running pipeline are snapshots taken at different moments: "not arrived" then includes
/// what was in flight.
pub fn hop_table(reports: &[(&str, &LinkReport)]) -> String {
    let mut out = String::from(
        "link hops (publication on one host to arrival on the other, on the arriving host's clock):\n",
    );
    out += &format!(
        "  {:<15} {:<30} {:>8} {:>9} {:>11} {:>11} {:>11}\n",
        "topic", "from -> to", "sent", "arrived", "not arrived", "hop p50", "hop p99"
    );
    let us = |v: Option<f64>| v.map(pixelnav_latency::fmt_us).unwrap_or("-".into());
    for (to_name, to) in reports {
        for got in to.topics.iter().filter(|t| t.direction == "in") {
            // The host that sent it: the other report that has it going out.
            let from = (reports.iter())
                .filter(|(n, _)| n != to_name)
                .find_map(|(n, r)| r.topic("out", &got.topic).map(|t| (*n, t.samples)));
            let (from_name, sent) = match from {
                Some((n, s)) => (n, s.to_string()),
                None => ("peer", "-".into()),
            };
            let lost = from
                .map(|(_, s)| s.saturating_sub(got.samples).to_string())
                .unwrap_or("-".into());
            out += &format!(
                "  {:<15} {:<30} {:>8} {:>9} {:>11} {:>11} {:>11}\n",
                got.topic,
                format!("{from_name} -> {to_name}"),
                sent,
                got.samples,
                lost,
                us(got.hop_p50_us),
                us(got.hop_p99_us)
            );
        }
    }
    let drops: Vec<String> = (reports.iter())
        .map(|(n, r)| {
            let d = r.inbox_drops.map(|n| n.to_string());
            format!("{n} {}", d.unwrap_or_else(|| "not counted".into()))
        })
        .collect();
    out += &format!("  carrier inbox drops: {}\n", drops.join(", "));
    if let [(a_name, a), (b_name, b), ..] = reports
        && let Some(offset) = crate::clock_offset_us(a, b)
    {
        out += &format!(
            "  clock offset {b_name} - {a_name}, from the fastest hop each way: {offset:+.0} us (on one computer: the estimate's own error)\n"
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TopicReport;

    fn topic(name: &str, direction: &str, samples: u64, hop_us: Option<f64>) -> TopicReport {
        TopicReport {
            topic: name.into(),
            direction: direction.into(),
            samples,
            frame_gaps: 0,
            out_of_order: 0,
            hop_min_us: hop_us,
            hop_p50_us: hop_us.map(|h| h * 2.0),
            hop_p99_us: hop_us.map(|h| h * 3.0),
            hop_max_us: hop_us.map(|h| h * 4.0),
        }
    }

    /// A link that sent 10 of `out` and received 9 of `inbound`, the fastest in `hop_us`.
    fn link(domain: &str, out: &str, inbound: &str, hop_us: f64) -> LinkReport {
        LinkReport {
            pipeline: "p".into(),
            domain: Some(domain.into()),
            listen: vec![],
            connect: vec![],
            inbox_drops: Some(0),
            failed_propagations: 0,
            topics: vec![
                topic(out, "out", 10, None),
                topic(inbound, "in", 9, Some(hop_us)),
            ],
        }
    }

    fn row(table: &str, topic: &str) -> Vec<String> {
        let line = (table.lines())
            .find(|l| l.trim_start().starts_with(topic))
            .unwrap_or_else(|| panic!("no {topic} row in\n{table}"));
        line.split_whitespace().map(str::to_string).collect()
    }

    #[test]
    fn each_arrival_is_paired_with_its_sender_and_the_offset_comes_from_both_ways() {
        let robot = link("robot", "frame", "mask", 1000.0);
        let perception = link("perception", "mask", "frame", 3000.0);
        let t = hop_table(&[("robot", &robot), ("perception", &perception)]);
        // topic, from, ->, to, sent, arrived, not arrived, p50, p99
        assert_eq!(
            row(&t, "mask")[1..7],
            ["perception", "->", "robot", "10", "9", "1"]
        );
        assert_eq!(
            row(&t, "frame")[1..7],
            ["robot", "->", "perception", "10", "9", "1"]
        );
        assert_eq!(row(&t, "mask")[7], pixelnav_latency::fmt_us(2000.0));
        // Into the robot 1 ms, into perception 3 ms: perception's clock is 1 ms ahead.
        assert!(t.contains("clock offset perception - robot"), "{t}");
        assert!(t.contains("+1000 us"), "{t}");
    }

    #[test]
    fn a_lone_report_shows_its_arrivals_from_an_unknown_sender() {
        let robot = link("robot", "frame", "mask", 1000.0);
        let t = hop_table(&[("robot", &robot)]);
        assert_eq!(
            row(&t, "mask")[1..7],
            ["peer", "->", "robot", "-", "9", "-"]
        );
        assert!(!t.contains("clock offset"), "{t}");
    }
}
