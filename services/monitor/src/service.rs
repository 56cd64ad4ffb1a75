//! The `monitor` service and `pixelnav latency`: subscribe, accumulate, report.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;
use pixelnav_bus::{EventLoop, Flow, Node, Task, Wake};
use pixelnav_types::monotonic_ns;

use crate::topics::Topics;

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

struct Wiring<'a> {
    t: &'a Topics,
    /// The host reports of a split pipeline's links: read on the loop's tick, nothing waits on
    /// them.
    hosts: pixelnav_link::HostReports,
    monitor: Monitor,
    args: &'a MonitorArgs,
    started: Instant,
    last_write: Instant,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, _: Wake) -> Result<Flow> {
        let m = &mut self.monitor;
        self.t.observe(m, monotonic_ns())?;
        if self.hosts.poll()? {
            m.host_reports(&self.hosts);
        }
        if self.last_write.elapsed() >= Duration::from_secs(1) {
            self.last_write = Instant::now();
            if self.args.live {
                // Clear the screen and redraw.
                print!("\x1b[2J\x1b[H{}", table(&m.report()));
            }
            m.write_report(self.args.out.as_deref())?;
        }
        let d = self.args.duration_s;
        let over = d > 0.0 && self.started.elapsed().as_secs_f64() >= d;
        Ok(if over { Flow::Stop } else { Flow::Continue })
    }

    /// The monitor publishes nothing but its heartbeat.
    fn published(&self) -> u64 {
        0
    }
}

pub fn run(a: MonitorArgs) -> Result<()> {
    let node = Node::open(&a.pipeline, "monitor")?;
    let t = Topics::open(node.bus())?;
    let monitor = match &a.csv {
        Some(p) => Monitor::with_csv(p)?,
        None => Monitor::default(),
    };
    let (started, last_write) = (Instant::now(), Instant::now());
    let mut w = Wiring {
        t: &t,
        hosts: pixelnav_link::HostReports::open(node.bus())?,
        monitor,
        args: &a,
        started,
        last_write,
    };
    let sources = t.sources();
    node.run(
        EventLoop::new().tick(Duration::from_millis(200)),
        &sources,
        &mut w,
    )?;
    let m = &mut w.monitor;
    m.write_report(a.out.as_deref())?;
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
