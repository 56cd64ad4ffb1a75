//! `pixelnav service link`: this host's end of a pipeline split across hosts.
//!
//! The topics the pipeline file's `[link]` names cross between this host's iceoryx2 instance and
//! the peer's through iceoryx2's own link (`iceoryx2-link` over a zenoh tunnel), with no transport
//! of ours: samples and their wake-up notifications cross as they are, so a service on either side
//! reads a bridged topic exactly as a local one. Before the link bridges anything, this service
//! opens every topic it carries through the bus (see [`watch`]): the services then exist with the
//! message contract's limits, and the link exports them instead of creating mirrors with iceoryx2's
//! defaults. Both ends export a carried topic; samples flow from the side that publishes.
//!
//! Upstream calls the link a prototype (0.10.0, pinned). What this service adds: counts per topic
//! both ways, the hop of every arrival (publication on the peer to arrival here: the same clock
//! on one computer; across computers only as good as their clock sync, PTP or chrony), the
//! carrier's dropped arrivals counted ([`drops`]), a report at exit.

#[cfg(feature = "zenoh")]
mod delay;
#[cfg(feature = "zenoh")]
mod drops;
pub mod host;
#[cfg(feature = "zenoh")]
mod service;
#[cfg(feature = "zenoh")]
mod wake;
pub mod watch;
#[cfg(feature = "zenoh")]
mod zenoh_config;

pub use host::{HostId, HostReport, HostReports, hop_table};

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

#[derive(clap::Args, Debug)]
pub struct LinkArgs {
    /// The pipeline file whose [link] section this host follows (the supervisor passes its own:
    /// `{pipeline_file}`).
    #[arg(long)]
    pub config: PathBuf,
    /// NAME=VALUE: a variable of the file, as `pixelnav up --set` (endpoints may use variables).
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// Writes the counts and hop latencies per topic here (JSON) at exit.
    #[arg(long)]
    pub report_out: Option<PathBuf>,
}

/// What the link saw of one topic.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TopicReport {
    pub topic: String,
    /// "out": published here for the peer; "in": arrived from the peer.
    pub direction: String,
    pub samples: u64,
    pub frame_gaps: u64,
    pub out_of_order: u64,
    /// Arrivals only: publication on the peer to arrival here.
    pub hop_min_us: Option<f64>,
    pub hop_p50_us: Option<f64>,
    pub hop_p99_us: Option<f64>,
    pub hop_max_us: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinkReport {
    pub pipeline: String,
    pub domain: Option<String>,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Arrivals the carrier dropped because a service's inbox was full; `null`: not counted
    /// (another logger was installed first).
    pub inbox_drops: Option<u64>,
    /// Link cycles whose propagation failed on some bridge.
    pub failed_propagations: u64,
    pub topics: Vec<TopicReport>,
}

impl LinkReport {
    /// A report a link wrote with `--report-out`.
    pub fn load(path: &std::path::Path) -> anyhow::Result<LinkReport> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: {e} (did the link stop cleanly?)", path.display()))?;
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// One line per topic and the carrier's drops, as the link prints them at exit.
    pub fn summary_lines(&self) -> Vec<String> {
        let mut lines: Vec<String> = (self.topics.iter())
            .map(|t| {
                let hop = match (t.hop_p50_us, t.hop_p99_us) {
                    (Some(p50), Some(p99)) => format!(", hop p50 {p50:.0} us p99 {p99:.0} us"),
                    _ => String::new(),
                };
                format!(
                    "{} {} {} samples, {} frame ids skipped{hop}",
                    t.direction, t.topic, t.samples, t.frame_gaps
                )
            })
            .collect();
        let drops = self.inbox_drops.map(|n| n.to_string());
        lines.push(format!(
            "carrier inbox drops {}",
            drops.unwrap_or_else(|| "not counted".into())
        ));
        lines
    }

    /// What the link saw of `topic` in `direction` ("out" or "in").
    pub fn topic(&self, direction: &str, topic: &str) -> Option<&TopicReport> {
        self.topics
            .iter()
            .find(|t| t.direction == direction && t.topic == topic)
    }
}

/// The peer's clock minus this host's, estimated from two links' reports as NTP does from one
/// exchange: the fastest arrival each way is the transport plus or minus the offset, and the
/// transport is taken to be the same both ways. `None` without arrivals both ways. On one
/// computer (one clock) it shows the estimate's own error; across computers, what their clock
/// sync (PTP, chrony) left, which every hop and every cross-host stage latency includes.
pub fn clock_offset_us(here: &LinkReport, peer: &LinkReport) -> Option<f64> {
    let fastest = |r: &LinkReport| {
        (r.topics.iter())
            .filter(|t| t.direction == "in")
            .filter_map(|t| t.hop_min_us)
            .reduce(f64::min)
    };
    // Into here: true + (here - peer); into the peer: true + (peer - here).
    Some((fastest(peer)? - fastest(here)?) / 2.0)
}

/// Runs this host's end of the link until SIGTERM.
pub fn run(a: LinkArgs) -> anyhow::Result<()> {
    #[cfg(feature = "zenoh")]
    return service::run(a);
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = a;
        anyhow::bail!(
            "this pixelnav was built without the link between hosts: build it with \
             `cargo build --release --features link`"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(direction: &str, hop_min_us: f64) -> LinkReport {
        LinkReport {
            pipeline: "p".into(),
            domain: None,
            listen: vec![],
            connect: vec![],
            inbox_drops: Some(0),
            failed_propagations: 0,
            topics: vec![TopicReport {
                topic: "mask".into(),
                direction: direction.into(),
                samples: 10,
                frame_gaps: 0,
                out_of_order: 0,
                hop_min_us: Some(hop_min_us),
                hop_p50_us: Some(hop_min_us * 2.0),
                hop_p99_us: Some(hop_min_us * 3.0),
                hop_max_us: Some(hop_min_us * 4.0),
            }],
        }
    }

    #[test]
    fn the_clock_offset_is_half_the_difference_of_the_fastest_hops() {
        // The peer's clock 300 us ahead of this host's, 500 us of transport each way: stamped by
        // the peer and read here, 500 - 300; stamped here and read by the peer, 500 + 300.
        let here = report("in", 200.0);
        let peer = report("in", 800.0);
        assert_eq!(clock_offset_us(&here, &peer), Some(300.0));
        assert_eq!(clock_offset_us(&peer, &here), Some(-300.0));
        assert_eq!(clock_offset_us(&report("out", 1.0), &peer), None);
    }
}
