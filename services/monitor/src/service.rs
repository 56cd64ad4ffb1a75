//! The `monitor` service and `pixelnav latency`: subscribe, accumulate, report.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, Source};
use pixelnav_types::{PipelineName, monotonic_ns, topics};

use crate::{Monitor, plot, table};

#[derive(clap::Args, Debug, Clone)]
pub struct MonitorArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// Write the JSON report here (every few seconds and at the end).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write every stage stamp as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Draw the latency distributions into this PNG at the end.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Redraw the table in the terminal every second.
    #[arg(long)]
    pub live: bool,
    /// Stop after this many seconds (0 = until Ctrl-C or SIGTERM).
    #[arg(long, default_value_t = 0.0)]
    pub duration_s: f64,
    /// Print the final report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: MonitorArgs) -> Result<()> {
    let bus = Bus::open(&PipelineName::new(&a.pipeline)?, "monitor")?;
    let frames = bus.slice_subscriber(&topics::FRAME)?;
    let masks = bus.slice_subscriber(&topics::MASK)?;
    let features = bus.slice_subscriber(&topics::FEATURES)?;
    let globals = bus.slice_subscriber(&topics::GLOBAL_DESCRIPTOR)?;
    let subgoals = bus.subscriber(&topics::SUBGOAL)?;
    let pixels = bus.subscriber(&topics::SUBGOAL_PIXEL)?;
    let commands = bus.subscriber(&topics::COMMAND)?;
    let heartbeats = bus.subscriber(&topics::HEARTBEAT)?;
    let mut beat =
        pixelnav_bus::HeartbeatPublisher::new(&bus, "monitor", Duration::from_millis(250))?;
    beat.beat(pixelnav_types::service_state::READY, 0)?;
    let mut m = match &a.csv {
        Some(p) => Monitor::with_csv(p)?,
        None => Monitor::default(),
    };
    let started = Instant::now();
    let mut last_write = Instant::now();
    let write = |m: &mut Monitor| -> Result<()> {
        if let Some(p) = &a.out {
            pixelnav_files::write_atomically(p, &serde_json::to_vec_pretty(&m.report())?)?;
        }
        Ok(())
    };
    let sources: [&dyn Source; 8] = [
        &frames,
        &masks,
        &features,
        &globals,
        &subgoals,
        &pixels,
        &commands,
        &heartbeats,
    ];
    EventLoop::new()
        .tick(Duration::from_millis(200))
        .run(&sources, |_| -> Result<Flow> {
            let now = monotonic_ns();
            while let Some(s) = frames.receive()? {
                m.observe("frame", &s.user_header().trace, now);
            }
            while let Some(s) = masks.receive()? {
                m.observe("mask", &s.user_header().trace, now);
            }
            while let Some(s) = features.receive()? {
                m.observe("features", &s.user_header().trace, now);
            }
            while let Some(s) = globals.receive()? {
                m.observe("global_descriptor", &s.user_header().trace, now);
            }
            while let Some(s) = subgoals.receive()? {
                m.observe("subgoal", &s.payload().trace, now);
            }
            while let Some(s) = pixels.receive()? {
                m.observe("subgoal_pixel", &s.payload().trace, now);
                m.subgoal_pixel(s.payload().status);
            }
            while let Some(s) = commands.receive()? {
                let c = s.payload();
                m.command(c.idle);
                if c.trace.capture_ns != 0 {
                    m.observe("command", &c.trace, now);
                }
            }
            while let Some(s) = heartbeats.receive()? {
                let h = s.payload();
                m.heartbeat(h.service_name(), h.pid);
            }
            beat.beat_if_due(0)?;
            if last_write.elapsed() >= Duration::from_secs(1) {
                last_write = Instant::now();
                if a.live {
                    // Clear the screen and redraw.
                    print!("\x1b[2J\x1b[H{}", table(&m.report()));
                }
                write(&mut m)?;
            }
            let over = a.duration_s > 0.0 && started.elapsed().as_secs_f64() >= a.duration_s;
            Ok(if over { Flow::Stop } else { Flow::Continue })
        })?;
    write(&mut m)?;
    let r = m.report();
    if let Some(p) = &a.plot {
        plot(&m.curves(), p)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else if !a.live || a.duration_s > 0.0 {
        print!("{}", table(&r));
    }
    Ok(())
}
