//! The `recorder` service: every message of the recorded topics into a session folder.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Result, bail};
use pixelnav_bus::{EventLoop, Flow, Node, Task, Wake};

use crate::session::{SessionOptions, SessionWriter, next_session};
use crate::sink::{RerunTo, SinkOptions};
use crate::topics::{TopicError, Topics};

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
    /// Also record every mask and subgoal pixel (the controller's inputs), so that the
    /// controller's stage can be replayed from the session.
    #[arg(long)]
    pub stage_inputs: bool,
    /// No `session.mcap` (the folder only).
    #[arg(long)]
    pub no_mcap: bool,
    /// How the MCAP file's chunks are compressed: zstd, lz4 or none.
    #[arg(long, default_value = "lz4")]
    pub mcap_compression: pixelnav_mcap::Compression,
    /// An MCAP chunk is written once it holds this many KiB (or a second has passed): what a
    /// kill can lose at most.
    #[arg(long, default_value_t = 1024)]
    pub mcap_chunk_kib: u64,
    /// Also `session.rrd` in the session folder, for the rerun viewer (needs a pixelnav built
    /// with `--features rerun`).
    #[arg(long)]
    pub rerun: bool,
    /// Stream the session live to a rerun viewer at this gRPC address
    /// (`rerun+http://127.0.0.1:9876/proxy`, what `rerun` listens on by default).
    #[arg(long, value_name = "URL")]
    pub rerun_connect: Option<String>,
    /// The taught graph, drawn in the rerun recordings with the localizer's belief on it.
    #[arg(long, value_name = "FILE")]
    pub graph: Option<PathBuf>,
}

struct Wiring<'a> {
    t: &'a Topics,
    session: SessionWriter,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    /// A write that fails stops the recording, not the recorder: a recorder that exits would be
    /// restarted into the same full disk, or take the pipeline down with it.
    fn process(&mut self, _: Wake) -> Result<Flow> {
        match self.t.record(&mut self.session) {
            Err(TopicError::Record(e)) => self.session.stop_recording(e),
            other => other?,
        }
        if let Err(e) = self.session.tick() {
            self.session.stop_recording(e);
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.session.frames_recorded()
    }

    fn stop(&mut self) -> Result<()> {
        eprintln!("recorder: {}", self.session.finish()?);
        Ok(())
    }
}

pub fn run(args: RecorderArgs) -> Result<()> {
    let dir = match (&args.out, &args.under) {
        (Some(d), _) => d.clone(),
        (None, Some(root)) => next_session(root),
        (None, None) => bail!("give --out DIR or --under DIR"),
    };
    let options = SessionOptions {
        pipeline: args.pipeline.clone(),
        every: args.every,
        queue: args.queue,
        stage_inputs: args.stage_inputs,
        sinks: SinkOptions {
            mcap: (!args.no_mcap).then_some(pixelnav_mcap::WriterOptions {
                compression: args.mcap_compression,
                chunk_bytes: args.mcap_chunk_kib.max(1) * 1024,
            }),
            rerun: args
                .rerun
                .then_some(RerunTo::File)
                .into_iter()
                .chain(args.rerun_connect.clone().map(RerunTo::Viewer))
                .collect(),
            graph: args.graph.clone(),
        },
    };
    let (inputs, viewer) = (options.records_stage_inputs(), !options.sinks.is_empty());
    let session = SessionWriter::create(&dir, options)?;
    let node = Node::open(&args.pipeline, "recorder")?;
    let t = Topics::open(node.bus(), inputs, viewer)?;
    let sources = t.sources();
    eprintln!(
        "recorder: recording pipeline {} into {}",
        args.pipeline,
        dir.display()
    );
    let mut wiring = Wiring { t: &t, session };
    node.run(
        EventLoop::new().tick(Duration::from_millis(250)),
        &sources,
        &mut wiring,
    )?;
    Ok(())
}
