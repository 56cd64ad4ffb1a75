//! The latency monitor: it subscribes to every traced topic of a pipeline and turns the traces
//! into numbers. For each stage stamp of a message it records the stage's processing time
//! (published - received) and the hop into it (received - the previous stage's publication, or
//! the capture for the first stage); for commands it records the end-to-end latency, capture to
//! command. Latency is measured from the stamps, never guessed.

pub mod service;
pub mod topics;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use pixelnav_draw::Canvas;
use pixelnav_latency::{LatencyRecorder, LatencySummary};
use pixelnav_types::{Stage, Trace};
use serde::{Deserialize, Serialize};

/// What one topic saw.
#[derive(Default, Clone)]
struct TopicStats {
    count: u64,
    first_ns: u64,
    last_ns: u64,
    last_frame: Option<u64>,
    /// Frames the publisher skipped between two of its messages (gaps in frame ids).
    skipped_frames: u64,
}

#[derive(Default)]
pub struct Monitor {
    topics: BTreeMap<String, TopicStats>,
    /// (stage, "process" | "hop") -> latencies.
    stages: BTreeMap<(String, &'static str), LatencyRecorder>,
    end_to_end: LatencyRecorder,
    restarts: BTreeMap<String, u64>,
    pids: BTreeMap<String, u32>,
    subgoal_status: BTreeMap<String, u64>,
    idle_commands: u64,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    links: Vec<HostLink>,
}

/// What one host's link reported last (a pipeline split across hosts).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HostLink {
    pub host: String,
    pub link: pixelnav_link::LinkReport,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TopicReport {
    pub topic: String,
    pub messages: u64,
    pub rate_hz: f64,
    pub skipped_frames: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageReport {
    pub stage: String,
    /// "process": received -> published inside the stage; "hop": from the previous stage.
    pub kind: String,
    pub latency: LatencySummary,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    pub end_to_end: LatencySummary,
    pub stages: Vec<StageReport>,
    pub topics: Vec<TopicReport>,
    /// Restarts seen per service (a new process id under the same service name).
    pub restarts: BTreeMap<String, u64>,
    /// Subgoal pixels by status.
    pub subgoal_pixels: BTreeMap<String, u64>,
    /// Commands flagged idle (standing still by choice or for want of a subgoal).
    pub idle_commands: u64,
    /// The links between hosts, as each reported last (empty on one host).
    #[serde(default)]
    pub links: Vec<HostLink>,
}

impl Monitor {
    pub fn with_csv(path: &Path) -> std::io::Result<Monitor> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            f,
            "topic,frame_id,stage,received_ns,published_ns,capture_ns"
        )?;
        Ok(Monitor {
            csv: Some(f),
            ..Monitor::default()
        })
    }

    /// Records a message of `topic` with its trace, seen at `now_ns`.
    pub fn observe(&mut self, topic: &str, trace: &Trace, now_ns: u64) {
        let t = self.topics.entry(topic.to_string()).or_default();
        if t.count == 0 {
            t.first_ns = now_ns;
        }
        t.count += 1;
        t.last_ns = now_ns;
        if let Some(prev) = t.last_frame
            && trace.frame_id > prev + 1
        {
            t.skipped_frames += trace.frame_id - prev - 1;
        }
        t.last_frame = Some(trace.frame_id.max(t.last_frame.unwrap_or(0)));
        let mut prev_pub = trace.capture_ns;
        for s in trace.stamps() {
            let name = Stage::from_u32(s.stage)
                .map(Stage::name)
                .unwrap_or("unknown")
                .to_string();
            // Each stamp is seen on every downstream topic: count a stage on its own topic only
            // (and the features stage once, on `features`, not again on `global_descriptor`).
            let own = trace.last().is_some_and(|l| l == s) && topic != "global_descriptor";
            if own && s.stage != Stage::Camera as u32 {
                self.stages
                    .entry((name.clone(), "process"))
                    .or_default()
                    .record_ns(s.published_ns.saturating_sub(s.received_ns));
                self.stages
                    .entry((name.clone(), "hop"))
                    .or_default()
                    .record_ns(s.received_ns.saturating_sub(prev_pub));
            }
            if let Some(f) = self.csv.as_mut().filter(|_| own) {
                let _ = writeln!(
                    f,
                    "{topic},{},{name},{},{},{}",
                    trace.frame_id, s.received_ns, s.published_ns, trace.capture_ns
                );
            }
            prev_pub = s.published_ns;
        }
        if topic == "command"
            && let Some(e) = trace.end_to_end_ns()
        {
            self.end_to_end.record_ns(e);
        }
    }

    /// Why subgoal pixels were (not) valid: what a user looks at when the robot freezes.
    pub fn subgoal_pixel(&mut self, status: u32) {
        let name = pixelnav_types::subgoal_pixel_status::name(status);
        *self.subgoal_status.entry(name.to_string()).or_default() += 1;
    }

    /// A command: counted when idle, its latency observed unless it is the untraced zero
    /// command a controller sends when it stops.
    pub fn command(&mut self, c: &pixelnav_types::Command, now_ns: u64) {
        self.idle_commands += c.idle as u64;
        if c.trace.capture_ns != 0 {
            self.observe("command", &c.trace, now_ns);
        }
    }

    /// Writes the report as JSON to `path` (atomically), if one is given.
    pub fn write_report(&mut self, path: Option<&Path>) -> anyhow::Result<()> {
        if let Some(p) = path {
            let report = serde_json::to_vec_pretty(&self.report())?;
            pixelnav_files::write_atomically(p, &report)?;
        }
        Ok(())
    }

    /// A heartbeat: a new pid for a known service is a restart.
    pub fn heartbeat(&mut self, service: &str, pid: u32) {
        match self.pids.insert(service.to_string(), pid) {
            Some(old) if old != pid => *self.restarts.entry(service.to_string()).or_default() += 1,
            _ => {}
        }
    }

    pub fn report(&mut self) -> Report {
        if let Some(f) = self.csv.as_mut() {
            let _ = f.flush();
        }
        Report {
            end_to_end: self.end_to_end.summary(),
            stages: self
                .stages
                .iter()
                .map(|((s, k), r)| StageReport {
                    stage: s.clone(),
                    kind: k.to_string(),
                    latency: r.summary(),
                })
                .collect(),
            topics: self
                .topics
                .iter()
                .map(|(n, t)| TopicReport {
                    topic: n.clone(),
                    messages: t.count,
                    rate_hz: if t.last_ns > t.first_ns {
                        (t.count - 1) as f64 / ((t.last_ns - t.first_ns) as f64 / 1e9)
                    } else {
                        0.0
                    },
                    skipped_frames: t.skipped_frames,
                })
                .collect(),
            restarts: self.restarts.clone(),
            subgoal_pixels: self.subgoal_status.clone(),
            idle_commands: self.idle_commands,
            links: self.links.clone(),
        }
    }

    /// The latest report of every host's link (see `pixelnav_link::host`).
    pub fn host_reports(&mut self, reports: &pixelnav_link::HostReports) {
        self.links = (reports.latest())
            .map(|r| HostLink {
                host: r.id().short(),
                link: r.link.clone(),
            })
            .collect();
    }

    /// Cumulative distributions of every recorder, for the PNG.
    pub fn curves(&self) -> Vec<(String, Vec<(u64, f64)>)> {
        let mut v: Vec<(String, Vec<(u64, f64)>)> = self
            .stages
            .iter()
            .filter(|((_, k), r)| *k == "process" && !r.is_empty())
            .map(|((s, _), r)| (s.clone(), r.cdf(100)))
            .collect();
        if !self.end_to_end.is_empty() {
            v.push(("end to end".into(), self.end_to_end.cdf(100)));
        }
        v
    }
}

/// The report as the terminal table.
pub fn table(r: &Report) -> String {
    let mut s = format!("{:<26} {}\n", "latency", LatencySummary::header());
    s += &format!(
        "{:<26} {}\n",
        "end to end (capture->cmd)",
        r.end_to_end.row()
    );
    for st in &r.stages {
        s += &format!(
            "{:<26} {}\n",
            format!("{} {}", st.stage, st.kind),
            st.latency.row()
        );
    }
    s += &format!(
        "\n{:<18} {:>9} {:>9} {:>14}\n",
        "topic", "messages", "rate Hz", "frames skipped"
    );
    for t in &r.topics {
        s += &format!(
            "{:<18} {:>9} {:>9.1} {:>14}\n",
            t.topic, t.messages, t.rate_hz, t.skipped_frames
        );
    }
    if !r.subgoal_pixels.is_empty() {
        s += &format!(
            "subgoal pixels: {:?}; idle commands: {}\n",
            r.subgoal_pixels, r.idle_commands
        );
    }
    if !r.restarts.is_empty() {
        s += &format!("restarts: {:?}\n", r.restarts);
    }
    if !r.links.is_empty() {
        let links: Vec<(&str, &pixelnav_link::LinkReport)> = (r.links.iter())
            .map(|l| (l.host.as_str(), &l.link))
            .collect();
        s += "\n";
        s += &pixelnav_link::hop_table(&links);
    }
    s
}

/// A PNG of the latency distributions: cumulative fraction over latency (log scale).
pub fn plot(
    curves: &[(String, Vec<(u64, f64)>)],
    out: &Path,
) -> Result<(), pixelnav_draw::ImageError> {
    let (w, h, m) = (900u32, 500u32, 60.0f64);
    let mut c = Canvas::new(w, h, pixelnav_draw::WHITE);
    let latencies = || curves.iter().flat_map(|(_, p)| p.iter().map(|x| x.0));
    let max_ns = latencies().max().unwrap_or(1000).max(1000) as f64;
    let min_ns = latencies().min().unwrap_or(1).max(1) as f64;
    let (lo, hi) = (
        min_ns.log10().floor(),
        max_ns.log10().ceil().max(min_ns.log10().floor() + 1.0),
    );
    let x = |ns: f64| m + (ns.max(1.0).log10() - lo) / (hi - lo) * (w as f64 - 2.0 * m);
    let y = |f: f64| h as f64 - m - f * (h as f64 - 2.0 * m);
    c.line(m, y(0.0), w as f64 - m, y(0.0), pixelnav_draw::BLACK, 1);
    c.line(m, y(0.0), m, y(1.0), pixelnav_draw::BLACK, 1);
    let mut d = lo;
    while d <= hi {
        let xx = x(10f64.powf(d));
        c.line(xx, y(0.0), xx, y(1.0), [225, 225, 225], 1);
        let label = match d as i32 {
            3 => "1us".to_string(),
            4 => "10us".into(),
            5 => "100us".into(),
            6 => "1ms".into(),
            7 => "10ms".into(),
            8 => "100ms".into(),
            9 => "1s".into(),
            e => format!("1e{e}ns"),
        };
        c.text(
            xx as i64 - 10,
            y(0.0) as i64 + 6,
            &label,
            pixelnav_draw::BLACK,
            1,
        );
        d += 1.0;
    }
    c.text(
        8,
        8,
        "latency distributions (cumulative fraction; x: latency, log scale)",
        pixelnav_draw::BLACK,
        2,
    );
    let colours = [
        pixelnav_draw::BLUE,
        pixelnav_draw::RED,
        pixelnav_draw::GREEN,
        pixelnav_draw::ORANGE,
        pixelnav_draw::MAGENTA,
        pixelnav_draw::CYAN,
        pixelnav_draw::GREY,
        pixelnav_draw::BLACK,
    ];
    for (i, (name, pts)) in curves.iter().enumerate() {
        let col = colours[i % colours.len()];
        let p: Vec<(f64, f64)> = pts.iter().map(|(ns, f)| (x(*ns as f64), y(*f))).collect();
        c.polyline(&p, col, 2);
        c.label(
            w as i64 - 230,
            40 + 14 * i as i64,
            name,
            col,
            pixelnav_draw::WHITE,
            1,
        );
    }
    c.save_png(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_and_end_to_end_latencies_come_from_the_stamps() {
        let mut m = Monitor::default();
        let mut t = Trace::new(1, 1_000);
        t.push(Stage::Camera, 1_000, 1_100);
        t.push(Stage::Traversability, 1_300, 2_300);
        m.observe("mask", &t, 2_400);
        t.push(Stage::Controller, 2_500, 2_800);
        m.observe("command", &t, 2_900);
        let r = m.report();
        let get = |s: &str, k: &str| {
            r.stages
                .iter()
                .find(|x| x.stage == s && x.kind == k)
                .unwrap()
                .latency
        };
        assert!((get("traversability", "process").p50_us - 1.0).abs() < 0.01);
        assert!((get("traversability", "hop").p50_us - 0.2).abs() < 0.01);
        assert!((get("controller", "hop").p50_us - 0.2).abs() < 0.01);
        assert!((r.end_to_end.p50_us - 1.8).abs() < 0.01);
        let stop = pixelnav_types::Command {
            idle: true,
            ..Default::default()
        };
        m.command(&stop, 3_000);
        let r = m.report();
        assert_eq!(r.idle_commands, 1, "the stop command is counted as idle");
        assert_eq!(r.end_to_end.count, 1, "but has no latency");
        m.heartbeat("x", 1);
        m.heartbeat("x", 1);
        m.heartbeat("x", 2);
        assert_eq!(m.report().restarts["x"], 1);
    }
}
