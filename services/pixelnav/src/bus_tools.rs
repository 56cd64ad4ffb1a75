//! `pixelnav bus ...`: look at a pipeline's shared-memory topics and exercise them with checkable
//! traffic (the integration tests drive these from separate processes).

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use clap::Subcommand;
use pixelnav_bus::{Bus, EventLoop, Exit, Flow, Received, Source, Subscriber};
use pixelnav_types::{FrameHeader, PipelineName, Trace, monotonic_ns, topics};
use serde::Serialize;

use crate::frame_pattern;

#[derive(Subcommand)]
pub enum BusCommand {
    /// Publish frames whose bytes can be verified (a function of the frame id).
    PublishTest {
        #[arg(long, default_value = "default")]
        pipeline: String,
        #[arg(long, default_value_t = 1000)]
        count: u64,
        #[arg(long, default_value_t = 100.0)]
        rate: f64,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 480)]
        height: u32,
        #[arg(long, default_value_t = 0)]
        camera_id: u32,
    },
    /// Receive frames, verify every byte, print one line per frame and a JSON summary.
    ReceiveTest {
        #[arg(long, default_value = "default")]
        pipeline: String,
        /// Stop after this many frames.
        #[arg(long, default_value_t = u64::MAX)]
        count: u64,
        /// Stop after this long without a frame.
        #[arg(long, default_value_t = 5.0)]
        idle_timeout_s: f64,
    },
    /// Open a topic with a given message type; fails with the bus's error if the type is wrong.
    Probe {
        #[arg(long, default_value = "default")]
        pipeline: String,
        #[arg(long)]
        topic: String,
        /// Message type to open it with: frame | mask | command | subgoal.
        #[arg(long = "type")]
        type_: String,
    },
    /// Print one line per message of a topic: `TOPIC FRAME_ID RECEIVED_NS PID ...` (mask,
    /// command, sim_truth), for watching a pipeline from outside.
    Watch {
        #[arg(long, default_value = "default")]
        pipeline: String,
        /// mask | command | sim_truth
        #[arg(long)]
        topic: String,
        /// Stop after this many seconds.
        #[arg(long, default_value_t = 60.0)]
        duration_s: f64,
    },
    /// List the iceoryx2 services that exist for a pipeline.
    Services {
        #[arg(long, default_value = "default")]
        pipeline: String,
    },
    /// Remove shared-memory resources left by crashed processes.
    Cleanup,
}

#[derive(Serialize)]
struct PublishSummary {
    sent: u64,
    /// Longest time between two consecutive sends: a blocked publisher shows here.
    max_send_gap_ms: f64,
}

#[derive(Serialize)]
struct ReceiveSummary {
    received: u64,
    corrupt: u64,
    /// Frames skipped by the latest-wins policy (gaps in the frame ids).
    skipped: u64,
    camera_ids: Vec<u32>,
    first_id: Option<u64>,
    last_id: Option<u64>,
}

pub fn run(cmd: BusCommand) -> Result<()> {
    match cmd {
        BusCommand::PublishTest {
            pipeline,
            count,
            rate,
            width,
            height,
            camera_id,
        } => publish_test(&pipeline, count, rate, width, height, camera_id),
        BusCommand::ReceiveTest {
            pipeline,
            count,
            idle_timeout_s,
        } => receive_test(&pipeline, count, idle_timeout_s),
        BusCommand::Probe {
            pipeline,
            topic,
            type_,
        } => probe(&pipeline, &topic, &type_),
        BusCommand::Watch {
            pipeline,
            topic,
            duration_s,
        } => watch(&pipeline, &topic, duration_s),
        BusCommand::Services { pipeline } => {
            for s in pixelnav_bus::pipeline_services(&PipelineName::new(&pipeline)?)? {
                println!("{s}");
            }
            Ok(())
        }
        BusCommand::Cleanup => {
            let n = pixelnav_bus::cleanup_dead_nodes()?;
            println!("removed the resources of {n} dead node(s)");
            Ok(())
        }
    }
}

fn publish_test(
    pipeline: &str,
    count: u64,
    rate: f64,
    width: u32,
    height: u32,
    camera_id: u32,
) -> Result<()> {
    if !rate.is_finite() || rate <= 0.0 {
        bail!("--rate must be positive, got {rate}");
    }
    let bus = Bus::open(&PipelineName::new(pipeline)?, "bus-publish-test")?;
    let len = width as usize * height as usize * 3;
    let publisher = bus.slice_publisher(&topics::FRAME, len)?;
    println!("ready");
    std::io::stdout().flush()?;
    let start = Instant::now();
    let mut last = Instant::now();
    let mut max_gap = Duration::ZERO;
    for id in 0..count {
        if pixelnav_bus::shutdown_requested() {
            break;
        }
        let due = start + Duration::from_secs_f64(id as f64 / rate);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        publisher.send_with(len, |buf| {
            frame_pattern::fill(id ^ ((camera_id as u64) << 40), buf);
            FrameHeader::rgb8(Trace::new(id, monotonic_ns()), camera_id, width, height)
        })?;
        max_gap = max_gap.max(last.elapsed());
        last = Instant::now();
    }
    let summary = PublishSummary {
        sent: publisher.sent(),
        max_send_gap_ms: max_gap.as_secs_f64() * 1e3,
    };
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// Calls `on_frame` for every frame `sub` receives until it returns [`Flow::Stop`], no frame has
/// come for `idle` (checked every `tick`), or a signal stops the process ([`Exit::Shutdown`]).
pub fn receive_until_idle(
    sub: &Subscriber<FrameHeader, [u8]>,
    (idle, tick): (Duration, Duration),
    mut on_frame: impl FnMut(Received<FrameHeader, [u8]>) -> Result<Flow>,
) -> Result<Exit> {
    let mut last_seen = Instant::now();
    let sources: [&dyn Source; 1] = [sub];
    EventLoop::new()
        .tick(tick)
        .run(&sources, |wake| -> Result<Flow> {
            if wake.tick && last_seen.elapsed() > idle {
                return Ok(Flow::Stop);
            }
            while let Some(sample) = sub.receive()? {
                last_seen = Instant::now();
                if on_frame(sample)? == Flow::Stop {
                    return Ok(Flow::Stop);
                }
            }
            Ok(Flow::Continue)
        })
}

fn receive_test(pipeline: &str, count: u64, idle_timeout_s: f64) -> Result<()> {
    let bus = Bus::open(&PipelineName::new(pipeline)?, "bus-receive-test")?;
    let sub = bus.slice_subscriber(&topics::FRAME)?;
    println!("ready");
    std::io::stdout().flush()?;
    let mut s = ReceiveSummary {
        received: 0,
        corrupt: 0,
        skipped: 0,
        camera_ids: Vec::new(),
        first_id: None,
        last_id: None,
    };
    let idle = Duration::from_secs_f64(idle_timeout_s);
    let mut out = std::io::stdout().lock();
    let exit = receive_until_idle(&sub, (idle, Duration::from_millis(100)), |sample| {
        let h = *sample.user_header();
        let id = h.trace.frame_id;
        let payload = sample.payload();
        let ok = payload.len() == h.payload_len()
            && frame_pattern::check(id ^ ((h.camera_id as u64) << 40), payload);
        if !ok {
            s.corrupt += 1;
        }
        if let Some(prev) = s.last_id
            && id > prev + 1
        {
            s.skipped += id - prev - 1;
        }
        s.first_id.get_or_insert(id);
        s.last_id = Some(id);
        if !s.camera_ids.contains(&h.camera_id) {
            s.camera_ids.push(h.camera_id);
        }
        s.received += 1;
        writeln!(
            out,
            "frame {id} camera {} {}",
            h.camera_id,
            if ok { "ok" } else { "corrupt" }
        )?;
        out.flush()?;
        Ok(if s.received >= count {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    writeln!(out, "{}", serde_json::to_string(&s)?)?;
    if exit == Exit::Shutdown {
        eprintln!("receive-test: stopped by signal");
    }
    Ok(())
}

fn probe(pipeline: &str, topic: &str, type_: &str) -> Result<()> {
    use pixelnav_types::{Command, Subgoal, Topic};
    let bus = Bus::open(&PipelineName::new(pipeline)?, "bus-probe")?;
    let name: &'static str = Box::leak(topic.to_string().into_boxed_str());
    match type_ {
        "frame" => drop(bus.slice_subscriber(&Topic::<FrameHeader, [u8]>::new(name, 4))?),
        "mask" => {
            drop(bus.slice_subscriber(&Topic::<pixelnav_types::MaskHeader, [u8]>::new(name, 2))?)
        }
        "command" => drop(bus.subscriber(&Topic::<(), Command>::new(name, 4))?),
        "subgoal" => drop(bus.subscriber(&Topic::<(), Subgoal>::new(name, 4))?),
        other => bail!("unknown --type {other:?}: use frame, mask, command or subgoal"),
    }
    println!("opened '{}' as {type_}", bus.pipeline().service_name(topic));
    Ok(())
}

fn watch(pipeline: &str, topic: &str, duration_s: f64) -> Result<()> {
    let bus = Bus::open(&PipelineName::new(pipeline)?, "bus-watch")?;
    let start = Instant::now();
    let limit = Duration::from_secs_f64(duration_s);
    let mut out = std::io::stdout().lock();
    macro_rules! watch_loop {
        ($sub:expr, $line:expr) => {{
            let sub = $sub;
            println!("ready");
            std::io::stdout().flush()?;
            let sources: [&dyn Source; 1] = [&sub];
            EventLoop::new().tick(Duration::from_millis(100)).run(
                &sources,
                |_| -> Result<Flow> {
                    while let Some(s) = sub.receive()? {
                        let line = $line(&s);
                        writeln!(out, "{topic} {line}")?;
                        out.flush()?;
                    }
                    Ok(if start.elapsed() > limit {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    })
                },
            )?;
        }};
    }
    match topic {
        "mask" => watch_loop!(
            bus.slice_subscriber(&topics::MASK)?,
            |s: &pixelnav_bus::Received<pixelnav_types::MaskHeader, [u8]>| {
                let h = s.user_header();
                let pid = h.trace.last().map(|l| l.pid).unwrap_or(0);
                format!("{} {} {pid}", h.trace.frame_id, monotonic_ns())
            }
        ),
        "command" => watch_loop!(
            bus.subscriber(&topics::COMMAND)?,
            |s: &pixelnav_bus::Received<(), pixelnav_types::Command>| {
                let c = s.payload();
                let pid = c.trace.last().map(|l| l.pid).unwrap_or(0);
                format!(
                    "{} {} {pid} v={} w={} idle={}",
                    c.trace.frame_id,
                    monotonic_ns(),
                    c.v,
                    c.w,
                    c.idle
                )
            }
        ),
        "sim_truth" => watch_loop!(
            bus.subscriber(&topics::SIM_TRUTH)?,
            |s: &pixelnav_bus::Received<(), pixelnav_types::SimTruth>| {
                let t = s.payload();
                format!(
                    "{} {} 0 v={} w={} watchdog={}",
                    t.trace.frame_id,
                    monotonic_ns(),
                    t.v,
                    t.w,
                    t.watchdog_stopped
                )
            }
        ),
        other => bail!("--topic {other:?}: use mask, command or sim_truth"),
    }
    Ok(())
}
