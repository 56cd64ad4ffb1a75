//! The `recorder` service: a session on disk, for replay (`pixelnav service camera --replay DIR`)
//! and offline debugging. Layout of a session folder:
//!
//! - `frames/NNNNNN.png`: every `--every`-th camera frame (written atomically, off the event loop;
//!   when the disk falls behind, frames are dropped and counted, never the loop delayed);
//! - `frames.csv`: `frame_id,capture_s,file` (seconds since the first frame, CLOCK_MONOTONIC);
//! - `frames.tum`: the base's odometry at each recorded frame (TUM, camera convention), so
//!   `pixelnav graph build --images DIR/frames --trajectory DIR/frames.tum` teaches from it;
//! - `commands.csv`, `subgoals.csv`, `odometry.csv`: every message of those topics;
//! - `traces.jsonl`: the trace of every message (topic, frame, per-stage stamps);
//! - `session.json`: what was recorded and what was dropped, rewritten atomically as it goes.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use crossbeam_channel::{TrySendError, bounded};
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_files::{AppendLog, write_atomically};
use pixelnav_graph::tum::{PlanarPose, camera_convention_line};
use pixelnav_types::{PipelineName, Stage, Trace, service_state, topics};

#[derive(clap::Args, Debug, Clone)]
pub struct RecorderArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// The session folder; must not hold a session already.
    #[arg(long, required_unless_present = "under", conflicts_with = "under")]
    pub out: Option<PathBuf>,
    /// Record into the first free `DIR/NNNN` (one session per start, for services that restart).
    #[arg(long)]
    pub under: Option<PathBuf>,
    /// Record every n-th frame (commands and traces are always recorded in full).
    #[arg(long, default_value_t = 1)]
    pub every: u64,
    /// Frames waiting for the disk before new ones are dropped.
    #[arg(long, default_value_t = 32)]
    pub queue: usize,
}

fn trace_json(topic: &str, t: &Trace) -> String {
    let stages: Vec<serde_json::Value> = t
        .stamps()
        .iter()
        .map(|s| {
            serde_json::json!({
                "stage": Stage::from_u32(s.stage).map(|s| s.name()).unwrap_or("?"),
                "pid": s.pid,
                "received_ns": s.received_ns,
                "published_ns": s.published_ns,
            })
        })
        .collect();
    serde_json::json!({
        "topic": topic,
        "frame_id": t.frame_id,
        "capture_ns": t.capture_ns,
        "stages": stages,
    })
    .to_string()
}

struct Counts {
    frames_seen: u64,
    frames_recorded: u64,
    frames_dropped: u64,
    commands: u64,
    subgoals: u64,
    odometry: u64,
}

fn write_manifest(dir: &Path, args: &RecorderArgs, c: &Counts, done: bool) -> Result<()> {
    let m = serde_json::json!({
        "format": "pixelnav-session-1",
        "pipeline": args.pipeline,
        "every": args.every,
        "complete": done,
        "frames_seen": c.frames_seen,
        "frames_recorded": c.frames_recorded,
        "frames_dropped": c.frames_dropped,
        "commands": c.commands,
        "subgoals": c.subgoals,
        "odometry": c.odometry,
    });
    write_atomically(
        &dir.join("session.json"),
        serde_json::to_string_pretty(&m)?.as_bytes(),
    )?;
    Ok(())
}

/// The first `NNNN` folder under `root` that does not exist yet.
fn next_session(root: &Path) -> PathBuf {
    (0u32..)
        .map(|i| root.join(format!("{i:04}")))
        .find(|p| !p.exists())
        .expect("a free session number")
}

pub fn run(args: RecorderArgs) -> Result<()> {
    let dir = &match (&args.out, &args.under) {
        (Some(d), _) => d.clone(),
        (None, Some(root)) => next_session(root),
        (None, None) => bail!("give --out DIR or --under DIR"),
    };
    if dir.join("session.json").exists() {
        bail!(
            "{}: already holds a session; record into a new folder",
            dir.display()
        );
    }
    if args.every == 0 {
        bail!("--every must be at least 1");
    }
    std::fs::create_dir_all(dir.join("frames"))
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "recorder")?;
    let frames = bus.slice_subscriber(&topics::FRAME)?;
    let commands = bus.subscriber(&topics::COMMAND)?;
    let subgoals = bus.subscriber(&topics::SUBGOAL)?;
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "recorder", Duration::from_millis(250))?;

    let mut frames_csv = AppendLog::open(&dir.join("frames.csv"), Some("frame_id,capture_s,file"))?;
    let mut frames_tum = AppendLog::open(&dir.join("frames.tum"), None)?;
    let mut commands_csv = AppendLog::open(
        &dir.join("commands.csv"),
        Some("capture_s,frame_id,v,w,idle,goal_reached,end_to_end_ms"),
    )?;
    let mut subgoals_csv = AppendLog::open(
        &dir.join("subgoals.csv"),
        Some("capture_s,frame_id,localized_node,subgoal_node,goal_node,confidence,state"),
    )?;
    let mut odometry_csv =
        AppendLog::open(&dir.join("odometry.csv"), Some("capture_s,x,y,theta,v,w"))?;
    let mut traces = AppendLog::open(&dir.join("traces.jsonl"), None)?;

    // PNG encoding and the disk run on a writer thread; the loop only hands frames over.
    let (tx, rx) = bounded::<(PathBuf, Vec<u8>, u32, u32)>(args.queue.max(1));
    let writer = std::thread::spawn(move || -> Result<u64> {
        let mut written = 0;
        for (path, rgb, w, h) in rx {
            let png = pixelnav_draw::encode_png(&rgb, w, h)?;
            write_atomically(&path, &png)?;
            written += 1;
        }
        Ok(written)
    });

    let mut c = Counts {
        frames_seen: 0,
        frames_recorded: 0,
        frames_dropped: 0,
        commands: 0,
        subgoals: 0,
        odometry: 0,
    };
    write_manifest(dir, &args, &c, false)?;
    heartbeat.beat(service_state::READY, 0)?;
    eprintln!(
        "recorder: recording pipeline {} into {}",
        args.pipeline,
        dir.display()
    );
    let mut t0: Option<u64> = None;
    let mut pose = PlanarPose::default();
    let mut last_manifest = Instant::now();
    let sources: [&dyn Source; 4] = [&frames, &commands, &subgoals, &odometry];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            let rel = |t0: &mut Option<u64>, ns: u64| {
                let base = *t0.get_or_insert(ns);
                (ns as f64 - base as f64) / 1e9
            };
            while let Some(o) = odometry.receive()? {
                let o = *o.payload();
                let t = rel(&mut t0, o.trace.capture_ns);
                pose = PlanarPose {
                    t,
                    x: o.x as f64,
                    y: o.y as f64,
                    theta: o.theta as f64,
                };
                odometry_csv.line(&format!(
                    "{t:.6},{:.5},{:.5},{:.6},{:.4},{:.4}",
                    o.x, o.y, o.theta, o.v, o.w
                ))?;
                c.odometry += 1;
            }
            while let Some(f) = frames.receive()? {
                let h = *f.user_header();
                c.frames_seen += 1;
                traces.line(&trace_json("frame", &h.trace))?;
                if h.trace.frame_id % args.every != 0 {
                    continue;
                }
                let t = rel(&mut t0, h.trace.capture_ns);
                let name = format!("{:06}.png", c.frames_recorded + c.frames_dropped);
                let job = (
                    dir.join("frames").join(&name),
                    f.payload()[..h.payload_len()].to_vec(),
                    h.width,
                    h.height,
                );
                match tx.try_send(job) {
                    Ok(()) => {
                        c.frames_recorded += 1;
                        frames_csv.line(&format!("{},{t:.6},frames/{name}", h.trace.frame_id))?;
                        frames_tum.line(
                            camera_convention_line(&PlanarPose { t, ..pose }, 1.0).trim_end(),
                        )?;
                    }
                    Err(TrySendError::Full(_)) => c.frames_dropped += 1,
                    Err(TrySendError::Disconnected(_)) => bail!("the frame writer stopped"),
                }
            }
            while let Some(m) = commands.receive()? {
                let m = *m.payload();
                let t = rel(&mut t0, m.trace.capture_ns);
                let e2e = m
                    .trace
                    .end_to_end_ns()
                    .map(|n| n as f64 / 1e6)
                    .unwrap_or(f64::NAN);
                commands_csv.line(&format!(
                    "{t:.6},{},{:.4},{:.4},{},{},{e2e:.3}",
                    m.trace.frame_id, m.v, m.w, m.idle, m.goal_reached
                ))?;
                traces.line(&trace_json("command", &m.trace))?;
                c.commands += 1;
            }
            while let Some(s) = subgoals.receive()? {
                let s = *s.payload();
                let t = rel(&mut t0, s.trace.capture_ns);
                subgoals_csv.line(&format!(
                    "{t:.6},{},{},{},{},{:.4},{}",
                    s.trace.frame_id,
                    s.localized_node,
                    s.subgoal_node,
                    s.goal_node,
                    s.confidence,
                    s.state
                ))?;
                traces.line(&trace_json("subgoal", &s.trace))?;
                c.subgoals += 1;
            }
            if last_manifest.elapsed() > Duration::from_secs(2) {
                write_manifest(dir, &args, &c, false)?;
                last_manifest = Instant::now();
            }
            heartbeat.beat_if_due(c.frames_recorded)?;
            Ok(Flow::Continue)
        })?;
    drop(tx);
    let written = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the frame writer panicked"))??;
    for log in [
        &mut frames_csv,
        &mut frames_tum,
        &mut commands_csv,
        &mut subgoals_csv,
        &mut odometry_csv,
        &mut traces,
    ] {
        log.sync()?;
    }
    write_manifest(dir, &args, &c, true)?;
    heartbeat.beat(service_state::STOPPING, c.frames_recorded)?;
    eprintln!(
        "recorder: {written} frames ({} dropped), {} commands, {} subgoals in {}",
        c.frames_dropped,
        c.commands,
        c.subgoals,
        dir.display()
    );
    Ok(())
}
