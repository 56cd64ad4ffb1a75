//! `pixelnav bench ipc`: one-way latency of a camera frame between processes, over iceoryx2 zero-copy
//! shared memory and, as the reference in the same run, over a Unix-domain-socket copy.
//!
//! Latency is measured on one clock (CLOCK_MONOTONIC): the sender stamps the frame right before
//! handing it over, the receiver stamps it right after it is readable. Receivers block (epoll for
//! iceoryx2, a blocking read for the socket); nobody spins.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use crate::bus_tools::receive_until_idle;
use anyhow::{Context, Result, anyhow, bail};
use pixelnav_bus::{Bus, Exit, Flow};
use pixelnav_latency::{LatencyRecorder, LatencySummary};
use pixelnav_types::{FrameHeader, PipelineName, Stage, Topic, Trace, monotonic_ns};
use serde::{Deserialize, Serialize};

#[derive(clap::Args)]
pub struct IpcArgs {
    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
    /// Frames sent back to back in the as-fast-as-possible cases.
    #[arg(long, default_value_t = 3000)]
    frames: u64,
    /// Frames sent in the 30 Hz cases.
    #[arg(long, default_value_t = 450)]
    frames_30hz: u64,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Process boundaries the frame crosses in the relay case.
    #[arg(long, default_value_t = 4)]
    hops: u32,
    /// Also run the 30 Hz iceoryx2 cases with the CPU wake-up latency capped at this many
    /// microseconds (PM QoS, as `[supervisor] cpu_wakeup_latency_us`; needs write access to
    /// /dev/cpu_dma_latency).
    #[arg(long)]
    cpu_wakeup_latency_us: Option<u32>,
    /// Run the benchmark and all its peer processes on these CPUs (e.g. 1, or 0-1), as a
    /// service's `cpus` in the pipeline config does.
    #[arg(long)]
    cpus: Option<String>,
    /// Across the link between hosts instead (needs the `link` feature): a frame and a 1 KiB
    /// message at 30 Hz from one domain to another over iceoryx2's link and zenoh on loopback,
    /// beside the same two in shared memory, in one run.
    #[arg(long)]
    link: bool,
}

#[derive(clap::Args)]
pub struct PeerArgs {
    #[arg(long)]
    role: String,
    #[arg(long, default_value = "")]
    pipeline: String,
    #[arg(long, default_value = "")]
    input: String,
    #[arg(long, default_value = "")]
    output: String,
    #[arg(long)]
    frames: u64,
    #[arg(long)]
    socket: Option<PathBuf>,
    /// Bytes a relay publishes per frame; 0 forwards a copy of the whole frame.
    #[arg(long, default_value_t = 0)]
    out_bytes: usize,
    /// The topic that holds the frame itself: the input names it by reference and this peer
    /// reads it from there (zero-copy forwarding).
    #[arg(long, default_value = "")]
    frame_topic: String,
}

/// What a receiving peer reports on its last stdout line.
#[derive(Serialize, Deserialize, Debug)]
pub(super) struct PeerReport {
    pub(super) received: u64,
    /// Messages whose payload did not start with their frame id, or whose frame (by reference)
    /// was gone or another.
    pub(super) corrupt: u64,
    pub(super) latency: LatencySummary,
}

impl PeerReport {
    /// The peer's last stdout line, which the benchmark reads back.
    fn print(received: u64, corrupt: u64, rec: &LatencyRecorder) -> Result<()> {
        let report = PeerReport {
            received,
            corrupt,
            latency: rec.summary(),
        };
        println!("{}", serde_json::to_string(&report)?);
        Ok(())
    }
}

#[derive(Serialize, Debug)]
pub(super) struct CaseResult {
    pub(super) sent: u64,
    pub(super) received: u64,
    pub(super) corrupt: u64,
    pub(super) latency: LatencySummary,
}

impl CaseResult {
    /// `sent` messages and what the receiving peer reported of them.
    pub(super) fn of(sent: u64, peer: PeerReport) -> CaseResult {
        CaseResult {
            sent,
            received: peer.received,
            corrupt: peer.corrupt,
            latency: peer.latency,
        }
    }
}

#[derive(Serialize, Debug)]
struct Report {
    frame_bytes: usize,
    /// The CPUs every process ran on (`--cpus`), if pinned.
    cpus: Option<Vec<usize>>,
    iceoryx2_max_rate: CaseResult,
    unix_socket_max_rate: CaseResult,
    iceoryx2_30hz: CaseResult,
    unix_socket_30hz: CaseResult,
    relay_hops: u32,
    /// Every relay forwards a copy of the whole frame.
    relay_30hz_end_to_end: CaseResult,
    /// The first hop carries the frame, later hops a 1 KiB derived message, as stages do.
    pipeline_shaped_30hz_end_to_end: CaseResult,
    /// Every hop reads the frame, which nobody copies: relays pass on its frame id and the next
    /// process takes the frame from the camera topic's shared memory.
    relay_by_reference_30hz_end_to_end: CaseResult,
    relay_max_rate_end_to_end: CaseResult,
    /// Unix socket p50 / iceoryx2 p50, as fast as possible.
    ratio_p50_max_rate: f64,
    /// Unix socket p99 / iceoryx2 p99 at 30 Hz.
    ratio_p99_30hz: f64,
    /// The 30 Hz iceoryx2 cases again, with the CPU wake-up latency capped (if asked).
    capped_wakeup_latency: Option<CappedCases>,
}

#[derive(Serialize, Debug)]
struct CappedCases {
    max_us: u32,
    iceoryx2_30hz: CaseResult,
    relay_30hz_end_to_end: CaseResult,
    pipeline_shaped_30hz_end_to_end: CaseResult,
    relay_by_reference_30hz_end_to_end: CaseResult,
}

#[derive(Clone, Copy)]
pub(super) enum Pace {
    Max,
    Hz(f64),
}

/// What a relay forwards in the pipeline-shaped case: about a mask header or a command.
const SHAPED_BYTES: usize = 1024;

/// What a relay passes on after the first hop in the by-reference case: the frame id.
const REFERENCE_BYTES: usize = 8;

/// Frames a by-reference reader keeps; the one named is the newest unless a hop fell behind.
const REFERENCE_WINDOW: usize = 3;

/// What each relay publishes for the frame it received.
#[derive(Clone, Copy)]
enum Forward {
    /// A copy of the whole frame.
    Frame,
    /// A message of this many bytes derived from it (the frame only on the first hop).
    Result(usize),
    /// The frame id; the next process reads the frame where it was first published.
    Reference,
}

fn topic(name: &str) -> Topic<FrameHeader, [u8]> {
    // The camera's own topic keeps the contract's limits (a link opens it so).
    if name == pixelnav_types::topics::FRAME.name {
        return pixelnav_types::topics::FRAME;
    }
    // Benchmark topics are made at run time; a leaked name per topic is fine for one process.
    Topic::new(Box::leak(name.to_string().into_boxed_str()), 8)
}

pub fn run(args: IpcArgs) -> Result<()> {
    if args.link {
        return super::link::run(args.json, args.width, args.height, args.frames_30hz);
    }
    if args.hops == 0 {
        bail!("--hops must be at least 1");
    }
    let cpus = args
        .cpus
        .as_deref()
        .map(pin_to)
        .transpose()
        .map_err(|e| anyhow!("--cpus: {e}"))?;
    let len = args.width as usize * args.height as usize * 3;
    let progress = |what: &str| {
        if !args.json {
            eprintln!("bench ipc: {what} ...");
        }
    };
    progress("iceoryx2, as fast as possible");
    let iox_max = iceoryx2_case(&args, 1, Forward::Frame, args.frames, Pace::Max)?;
    progress("unix socket, as fast as possible");
    let uds_max = uds_case(&args, args.frames, Pace::Max)?;
    let (iox_30, relay_30, shaped_30, by_reference_30) = cases_30hz(&args, &progress, "")?;
    progress("unix socket, 30 Hz");
    let uds_30 = uds_case(&args, args.frames_30hz, Pace::Hz(30.0))?;
    progress(&format!(
        "iceoryx2, {} hops, frame copied at each hop, max rate",
        args.hops
    ));
    let relay_max = iceoryx2_case(&args, args.hops, Forward::Frame, args.frames, Pace::Max)?;
    let capped = match args.cpu_wakeup_latency_us {
        Some(us) => {
            let _held = pixelnav_host_tuning::CpuWakeupLatency::hold(us)
                .map_err(|e| anyhow!("--cpu-wakeup-latency-us: {e}"))?;
            let (a, b, c, d) = cases_30hz(&args, &progress, &format!(", wake-up <= {us} us"))?;
            Some(CappedCases {
                max_us: us,
                iceoryx2_30hz: a,
                relay_30hz_end_to_end: b,
                pipeline_shaped_30hz_end_to_end: c,
                relay_by_reference_30hz_end_to_end: d,
            })
        }
        None => None,
    };

    let report = Report {
        frame_bytes: len,
        cpus,
        ratio_p50_max_rate: uds_max.latency.p50_us / iox_max.latency.p50_us.max(1e-3),
        ratio_p99_30hz: uds_30.latency.p99_us / iox_30.latency.p99_us.max(1e-3),
        iceoryx2_max_rate: iox_max,
        unix_socket_max_rate: uds_max,
        iceoryx2_30hz: iox_30,
        unix_socket_30hz: uds_30,
        relay_hops: args.hops,
        relay_30hz_end_to_end: relay_30,
        pipeline_shaped_30hz_end_to_end: shaped_30,
        relay_by_reference_30hz_end_to_end: by_reference_30,
        relay_max_rate_end_to_end: relay_max,
        capped_wakeup_latency: capped,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report, args.width, args.height);
    }
    Ok(())
}

/// Pins this process, and so the peers it spawns, to the CPUs of `list` ("1", "0-1").
fn pin_to(list: &str) -> Result<Vec<usize>> {
    let cpus = pixelnav_host_tuning::parse_cpus_arg(list)?;
    pixelnav_host_tuning::CpuSet::new(&cpus)?.apply_to_current_process()?;
    Ok(cpus)
}

/// The iceoryx2 cases at 30 Hz: one hop, the frame relayed through every hop (copied; by
/// reference), and the frame then 1 KiB (the pipeline's shape).
fn cases_30hz(
    args: &IpcArgs,
    progress: &dyn Fn(&str),
    note: &str,
) -> Result<(CaseResult, CaseResult, CaseResult, CaseResult)> {
    let hz = Pace::Hz(30.0);
    let n = args.frames_30hz;
    progress(&format!("iceoryx2, 30 Hz{note}"));
    let one = iceoryx2_case(args, 1, Forward::Frame, n, hz)?;
    let hops = args.hops;
    progress(&format!(
        "iceoryx2, {hops} hops, frame copied at each hop, 30 Hz{note}"
    ));
    let relay = iceoryx2_case(args, hops, Forward::Frame, n, hz)?;
    progress(&format!(
        "iceoryx2, {hops} hops, frame then 1 KiB, 30 Hz{note}"
    ));
    let shaped = iceoryx2_case(args, hops, Forward::Result(SHAPED_BYTES), n, hz)?;
    progress(&format!(
        "iceoryx2, {hops} hops, frame by reference, 30 Hz{note}"
    ));
    let by_reference = iceoryx2_case(args, hops, Forward::Reference, n, hz)?;
    Ok((one, relay, shaped, by_reference))
}

fn print_table(r: &Report, w: u32, h: u32) {
    println!(
        "one-way latency of a {w}x{h} RGB frame ({} bytes), blocking receivers",
        r.frame_bytes
    );
    if let Some(cpus) = &r.cpus {
        println!("every process pinned to CPUs {cpus:?}");
    }
    println!("{:<34} {} {:>9}", "case", LatencySummary::header(), "lost");
    let row = |name: &str, c: &CaseResult| {
        println!(
            "{name:<34} {} {:>9}",
            c.latency.row(),
            c.sent.saturating_sub(c.received)
        );
    };
    let hops = r.relay_hops;
    let mut rows: Vec<(String, &CaseResult)> = vec![
        ("iceoryx2, as fast as possible".into(), &r.iceoryx2_max_rate),
        (
            "unix socket, as fast as possible".into(),
            &r.unix_socket_max_rate,
        ),
        ("iceoryx2, 30 Hz".into(), &r.iceoryx2_30hz),
        ("unix socket, 30 Hz".into(), &r.unix_socket_30hz),
        (
            format!("iceoryx2, {hops} hops e2e, 30 Hz"),
            &r.relay_30hz_end_to_end,
        ),
        (
            format!("iceoryx2, {hops} hops e2e, 30 Hz, 1 KiB"),
            &r.pipeline_shaped_30hz_end_to_end,
        ),
        (
            format!("iceoryx2, {hops} hops e2e, 30 Hz, by ref"),
            &r.relay_by_reference_30hz_end_to_end,
        ),
        (
            format!("iceoryx2, {hops} hops e2e, max rate"),
            &r.relay_max_rate_end_to_end,
        ),
    ];
    if let Some(c) = &r.capped_wakeup_latency {
        let capped = format!("  wake-up <= {} us:", c.max_us);
        rows.extend([
            (format!("{capped} 30 Hz"), &c.iceoryx2_30hz),
            (
                format!("{capped} {hops} hops, 30 Hz"),
                &c.relay_30hz_end_to_end,
            ),
            (
                format!("{capped} {hops} hops, 1 KiB"),
                &c.pipeline_shaped_30hz_end_to_end,
            ),
            (
                format!("{capped} {hops} hops, by ref"),
                &c.relay_by_reference_30hz_end_to_end,
            ),
        ]);
    }
    for (name, case) in &rows {
        row(name, case);
    }
    println!(
        "unix socket / iceoryx2: p50 as fast as possible {:.1}x, p99 at 30 Hz {:.1}x",
        r.ratio_p50_max_rate, r.ratio_p99_30hz
    );
}

/// A spawned peer whose stdout we read line by line.
pub(super) struct Peer {
    child: Child,
    out: BufReader<ChildStdout>,
}

impl Peer {
    /// A peer in this process's domain.
    fn spawn(args: &[String]) -> Result<Peer> {
        Peer::spawn_in(pixelnav_bus::domain()?, args)
    }

    /// A peer in `domain` (None: the computer's one instance).
    pub(super) fn spawn_in(domain: Option<&str>, args: &[String]) -> Result<Peer> {
        let exe = pixelnav_supervisor::child::own_executable();
        let mut cmd = Command::new(exe);
        match domain {
            Some(d) => cmd.env(pixelnav_bus::DOMAIN_ENV, d),
            None => cmd.env_remove(pixelnav_bus::DOMAIN_ENV),
        };
        let mut child = cmd
            .args(["bench", "ipc-peer"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("cannot spawn a benchmark peer")?;
        let out = BufReader::new(child.stdout.take().expect("piped stdout"));
        Ok(Peer { child, out })
    }

    fn line(&mut self) -> Result<String> {
        let mut s = String::new();
        if self.out.read_line(&mut s)? == 0 {
            bail!("benchmark peer exited early: {:?}", self.child.wait()?);
        }
        Ok(s.trim().to_string())
    }

    pub(super) fn expect_ready(&mut self) -> Result<()> {
        let l = self.line()?;
        if l != "ready" {
            bail!("benchmark peer said {l:?} instead of ready");
        }
        Ok(())
    }

    pub(super) fn report(mut self) -> Result<PeerReport> {
        let l = self.line()?;
        let _ = self.child.wait();
        serde_json::from_str(&l).with_context(|| format!("bad peer report {l:?}"))
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub(super) fn pace_wait(pace: Pace, start: Instant, i: u64) {
    if let Pace::Hz(hz) = pace {
        let due = start + Duration::from_secs_f64(i as f64 / hz);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
}

fn iceoryx2_case(
    args: &IpcArgs,
    hops: u32,
    forward: Forward,
    frames: u64,
    pace: Pace,
) -> Result<CaseResult> {
    let (out_bytes, by_reference) = match forward {
        Forward::Frame => (0, false),
        Forward::Result(n) => (n, false),
        Forward::Reference => (REFERENCE_BYTES, true),
    };
    let pipeline = PipelineName::new(&format!(
        "bench-{}-{hops}-{out_bytes}-{by_reference}",
        std::process::id()
    ))?;
    // After the first hop a by-reference reader finds the frame on the first hop's topic.
    let frame_topic = |hop: u32| {
        if by_reference && hop > 0 {
            "hop0".to_string()
        } else {
            String::new()
        }
    };
    let bus = Bus::open(&pipeline, "bench-source")?;
    let len = args.width as usize * args.height as usize * 3;
    let publisher = bus.slice_publisher(&topic("hop0"), len)?;
    let frames_s = frames.to_string();
    let mut relays = Vec::new();
    for i in 1..hops {
        let mut p = Peer::spawn(&[
            "--role".into(),
            "relay".into(),
            "--pipeline".into(),
            pipeline.to_string(),
            "--input".into(),
            format!("hop{}", i - 1),
            "--output".into(),
            format!("hop{i}"),
            "--frames".into(),
            frames_s.clone(),
            "--out-bytes".into(),
            out_bytes.to_string(),
            "--frame-topic".into(),
            frame_topic(i - 1),
        ])?;
        p.expect_ready()?;
        relays.push(p);
    }
    let mut sink = Peer::spawn(&[
        "--role".into(),
        "sink".into(),
        "--pipeline".into(),
        pipeline.to_string(),
        "--input".into(),
        format!("hop{}", hops - 1),
        "--frames".into(),
        frames_s,
        "--frame-topic".into(),
        frame_topic(hops - 1),
    ])?;
    sink.expect_ready()?;
    std::thread::sleep(Duration::from_millis(200));

    let start = Instant::now();
    for id in 0..frames {
        pace_wait(pace, start, id);
        publisher.send_with(len, |buf| {
            buf[..8].copy_from_slice(&id.to_le_bytes());
            let mut h = FrameHeader::rgb8(Trace::new(id, 0), 0, args.width, args.height);
            h.trace.capture_ns = monotonic_ns();
            h
        })?;
    }
    let report = sink.report()?;
    drop(relays);
    Ok(CaseResult::of(frames, report))
}

fn uds_case(args: &IpcArgs, frames: u64, pace: Pace) -> Result<CaseResult> {
    let path = std::env::temp_dir().join(format!("pixelnav-bench-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).with_context(|| format!("bind {}", path.display()))?;
    let mut sink = Peer::spawn(&[
        "--role".into(),
        "uds-sink".into(),
        "--frames".into(),
        frames.to_string(),
        "--socket".into(),
        path.display().to_string(),
    ])?;
    let (mut stream, _) = listener.accept()?;
    let _ = std::fs::remove_file(&path);
    sink.expect_ready()?;
    let len = args.width as usize * args.height as usize * 3;
    let mut payload = vec![0u8; len];
    crate::frame_pattern::fill(0, &mut payload);
    let start = Instant::now();
    for id in 0..frames {
        pace_wait(pace, start, id);
        payload[..8].copy_from_slice(&id.to_le_bytes());
        let mut head = [0u8; 24];
        head[0..8].copy_from_slice(&id.to_le_bytes());
        head[16..24].copy_from_slice(&(len as u64).to_le_bytes());
        head[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
        stream.write_all(&head)?;
        stream.write_all(&payload)?;
    }
    drop(stream);
    Ok(CaseResult::of(frames, sink.report()?))
}

pub fn peer(args: PeerArgs) -> Result<()> {
    match args.role.as_str() {
        "sink" | "relay" => iceoryx2_peer(&args),
        "uds-sink" => uds_peer(&args),
        other => Err(anyhow!("unknown peer role {other:?}")),
    }
}

/// How long a receiving peer waits for the next frame before it reports what it has.
const IDLE_TIMEOUT: Duration = Duration::from_secs(3);

fn iceoryx2_peer(args: &PeerArgs) -> Result<()> {
    let pipeline = PipelineName::new(&args.pipeline)?;
    let bus = Bus::open(&pipeline, &format!("bench-{}", args.role))?;
    let input = bus.slice_subscriber(&topic(&args.input))?;
    let output = if args.role == "relay" {
        Some(bus.slice_publisher(&topic(&args.output), 640 * 480 * 3)?)
    } else {
        None
    };
    let mut frames = if args.frame_topic.is_empty() {
        None
    } else {
        let key = |h: &FrameHeader| h.trace.frame_id;
        Some(bus.slice_window(&topic(&args.frame_topic), REFERENCE_WINDOW, key)?)
    };
    println!("ready");
    std::io::stdout().flush()?;

    let mut rec = LatencyRecorder::new();
    let mut received = 0u64;
    let mut corrupt = 0u64;
    let last_id = args.frames.saturating_sub(1);
    // Waking rarely to check the idle time keeps the peer's own wake-ups out of the figures.
    let tick = Duration::from_millis(250);
    let exit = receive_until_idle(&input, (IDLE_TIMEOUT, tick), |sample| {
        let header = *sample.user_header();
        let payload = sample.payload();
        let frame_id = header.trace.frame_id;
        let mut intact = leading_id(payload) == frame_id;
        if let Some(window) = frames.as_mut() {
            // The frame the message names, read where its first publisher wrote it.
            intact &= window
                .find(frame_id)?
                .is_some_and(|frame| leading_id(frame.payload()) == frame_id);
        }
        let now = monotonic_ns();
        if !intact {
            corrupt += 1;
        }
        received += 1;
        match &output {
            Some(out) => {
                let mut h = header;
                h.trace.push(Stage::Relay, now, monotonic_ns());
                let n = if args.out_bytes == 0 {
                    payload.len()
                } else {
                    args.out_bytes.min(payload.len())
                };
                out.send_copy(h, &payload[..n])?;
            }
            None => rec.record_ns(now.saturating_sub(header.trace.capture_ns)),
        }
        Ok(if frame_id >= last_id {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    if exit == Exit::Shutdown {
        return Ok(());
    }
    // Relays linger so that the next hop can drain what they sent.
    if output.is_some() {
        std::thread::sleep(Duration::from_millis(500));
    }
    PeerReport::print(received, corrupt, &rec)
}

/// The frame id a benchmark payload starts with (0 for a payload too short to hold one).
fn leading_id(payload: &[u8]) -> u64 {
    payload
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u64::from_le_bytes)
}

fn uds_peer(args: &PeerArgs) -> Result<()> {
    let path = args.socket.as_ref().context("--socket is required")?;
    let mut stream = UnixStream::connect(path)?;
    println!("ready");
    std::io::stdout().flush()?;
    let mut rec = LatencyRecorder::new();
    let mut received = 0;
    let mut corrupt = 0;
    let mut payload = Vec::new();
    loop {
        let mut head = [0u8; 24];
        if stream.read_exact(&mut head).is_err() {
            break;
        }
        let id = u64::from_le_bytes(head[0..8].try_into()?);
        let stamp = u64::from_le_bytes(head[8..16].try_into()?);
        let len = u64::from_le_bytes(head[16..24].try_into()?) as usize;
        payload.resize(len, 0);
        stream.read_exact(&mut payload)?;
        rec.record_ns(monotonic_ns().saturating_sub(stamp));
        if leading_id(&payload) != id {
            corrupt += 1;
        }
        received += 1;
    }
    PeerReport::print(received, corrupt, &rec)
}
