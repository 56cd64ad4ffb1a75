//! `pixelnav bench ipc --link`: one-way latency from one domain to another over the link between
//! hosts (iceoryx2's link over zenoh on loopback, each side's `pixelnav service link` under its own
//! supervisor), beside the same messages in shared memory within one domain, in one run. Both on
//! one clock (CLOCK_MONOTONIC): the sender stamps right before sending, the receiver right after
//! the sample is readable.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use pixelnav_bus::Bus;
use pixelnav_latency::LatencySummary;
use pixelnav_types::{FrameHeader, PipelineName, Trace, monotonic_ns, topics};
use serde::Serialize;

use super::ipc::{CaseResult, Pace, Peer, pace_wait};

/// The small message: about a mask header or a command.
const SMALL_BYTES: usize = 1024;
/// Time for the two links to find each other and bridge the topic (discovery every 100 ms,
/// zenoh's connect retried within a second) before the first message is sent.
const SETTLE: Duration = Duration::from_secs(3);

#[derive(Serialize, Debug)]
struct LinkReport {
    frame_bytes: usize,
    small_bytes: usize,
    rate_hz: f64,
    shared_memory_frame: CaseResult,
    link_frame: CaseResult,
    shared_memory_small: CaseResult,
    link_small: CaseResult,
    /// Link p50 / shared-memory p50.
    ratio_p50_frame: f64,
    ratio_p50_small: f64,
}

/// Two "hosts" on this computer: a supervisor per domain running only the link, the sender's
/// side exporting the camera topic, the receiver's importing it. Stopped when dropped.
struct Hosts {
    supervisors: Vec<Child>,
}

impl Hosts {
    fn start(dir: &Path, pipeline: &str, domains: [&str; 2], endpoint: &str) -> Result<Hosts> {
        std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
        let exe = pixelnav_supervisor::child::own_executable();
        // Held from the first start on: a failure starting the second stops the first.
        let mut hosts = Hosts {
            supervisors: Vec::new(),
        };
        for (i, domain) in domains.iter().enumerate() {
            let file = dir.join(format!("{pipeline}-{domain}.toml"));
            let link = match i {
                0 => format!("out = [\"frame\"]\nlisten = [\"{endpoint}\"]"),
                _ => format!("in = [\"frame\"]\nconnect = [\"{endpoint}\"]"),
            };
            let text = format!(
                "pipeline = \"{pipeline}\"\n[supervisor]\ndomain = \"{domain}\"\n[link]\n{link}\n\
                 [[service]]\nname = \"link\"\ncommand = {exe:?}\n\
                 args = [\"service\", \"link\", \"--config\", {file:?}]\n",
                exe = exe.display().to_string(),
                file = file.display().to_string(),
            );
            pixelnav_files::write_atomically(&file, text.as_bytes())?;
            let log = dir.join(format!("{pipeline}-{domain}.log"));
            let out = std::fs::File::create(&log)?;
            let child = Command::new(&exe)
                .args(["up", "--config"])
                .arg(&file)
                .env_remove(pixelnav_bus::DOMAIN_ENV)
                .stdout(out.try_clone()?)
                .stderr(out)
                .stdin(Stdio::null())
                .spawn()
                .context("cannot start a supervisor for the link")?;
            hosts.supervisors.push(child);
        }
        Ok(hosts)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for c in &self.supervisors {
            // SAFETY: a signal to our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
        }
        for c in &mut self.supervisors {
            let _ = c.wait();
        }
    }
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// `frames` messages of `len` bytes on the camera topic of `pipeline`, at 30 Hz, from this
/// process to a sink in `sink_domain`; `settle` is waited before the sink starts.
fn case(
    pipeline: &str,
    sink_domain: Option<&str>,
    len: usize,
    frames: u64,
    settle: Duration,
    (width, height): (u32, u32),
) -> Result<CaseResult> {
    let name = PipelineName::new(pipeline)?;
    let bus = Bus::open(&name, "bench-source")?;
    let publisher = bus.slice_publisher(&topics::FRAME, len)?;
    std::thread::sleep(settle);
    // The sink after the settling: it reports after a few idle seconds.
    let mut sink = Peer::spawn_in(
        sink_domain,
        &[
            "--role".into(),
            "sink".into(),
            "--pipeline".into(),
            pipeline.into(),
            "--input".into(),
            topics::FRAME.name.into(),
            "--frames".into(),
            frames.to_string(),
        ],
    )?;
    sink.expect_ready()?;
    std::thread::sleep(Duration::from_millis(200));
    let start = Instant::now();
    for id in 0..frames {
        pace_wait(Pace::Hz(30.0), start, id);
        publisher.send_with(len, |buf| {
            buf[..8].copy_from_slice(&id.to_le_bytes());
            let mut h = FrameHeader::rgb8(Trace::new(id, 0), 0, width, height);
            h.trace.capture_ns = monotonic_ns();
            h
        })?;
    }
    Ok(CaseResult::of(frames, sink.report()?))
}

pub fn run(json: bool, width: u32, height: u32, frames: u64) -> Result<()> {
    if !cfg!(feature = "link") {
        bail!(
            "--link: this pixelnav was built without the link between hosts; build it with `cargo build --release --features link`"
        );
    }
    let pid = std::process::id() % 1_000_000;
    let (here, there) = (format!("ipca-{pid}"), format!("ipcb-{pid}"));
    // The sender and the shared-memory reference live in the sending host's domain.
    pixelnav_bus::set_domain(Some(&here))?;
    let dir: PathBuf = std::env::temp_dir().join(format!("pixelnav-bench-link-{pid}"));
    let frame = width as usize * height as usize * 3;
    let progress = |what: &str| {
        if !json {
            eprintln!("bench ipc --link: {what} ...");
        }
    };
    let size = (width, height);
    let mut results = Vec::new();
    for (tag, len) in [("frame", frame), ("small", SMALL_BYTES)] {
        progress(&format!("{len} bytes, shared memory, 30 Hz"));
        let local = case(
            &format!("bl-shm-{tag}-{pid}"),
            Some(&here),
            len,
            frames,
            Duration::from_millis(200),
            size,
        )?;
        progress(&format!("{len} bytes, over the link, 30 Hz"));
        let pipeline = format!("bl-link-{tag}-{pid}");
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        let hosts = Hosts::start(&dir, &pipeline, [&here, &there], &endpoint)?;
        let linked = case(&pipeline, Some(&there), len, frames, SETTLE, size);
        drop(hosts);
        let linked = linked
            .with_context(|| format!("over the link (supervisor logs in {})", dir.display()))?;
        results.push((local, linked));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let [(shm_frame, link_frame), (shm_small, link_small)]: [(CaseResult, CaseResult); 2] = results
        .try_into()
        .map_err(|_| anyhow::anyhow!("two sizes"))?;
    let ratio = |a: &LatencySummary, b: &LatencySummary| a.p50_us / b.p50_us.max(1e-3);
    let report = LinkReport {
        frame_bytes: frame,
        small_bytes: SMALL_BYTES,
        rate_hz: 30.0,
        ratio_p50_frame: ratio(&link_frame.latency, &shm_frame.latency),
        ratio_p50_small: ratio(&link_small.latency, &shm_small.latency),
        shared_memory_frame: shm_frame,
        link_frame,
        shared_memory_small: shm_small,
        link_small,
    };
    if json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "one-way latency at 30 Hz, {width}x{height} RGB frame ({frame} bytes) and a {SMALL_BYTES}-byte message; link: zenoh over TCP on loopback between two domains"
    );
    println!("{:<34} {} {:>9}", "case", LatencySummary::header(), "lost");
    for (name, c) in [
        ("frame, shared memory", &report.shared_memory_frame),
        ("frame, link", &report.link_frame),
        ("1 KiB, shared memory", &report.shared_memory_small),
        ("1 KiB, link", &report.link_small),
    ] {
        println!(
            "{name:<34} {} {:>9}",
            c.latency.row(),
            c.sent.saturating_sub(c.received)
        );
    }
    println!(
        "link / shared memory, p50: frame {:.0}x, 1 KiB {:.0}x",
        report.ratio_p50_frame, report.ratio_p50_small
    );
    Ok(())
}
