//! The recorder's flags, and the session they ask for.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::session::{SessionOptions, next_session};
use crate::sink::{RerunTo, SinkOptions};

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

impl RecorderArgs {
    /// The session folder: `--out`, or the first free one under `--under`.
    pub fn session_dir(&self) -> Result<PathBuf> {
        Ok(match (&self.out, &self.under) {
            (Some(d), _) => d.clone(),
            (None, Some(root)) => next_session(root),
            (None, None) => bail!("give --out DIR or --under DIR"),
        })
    }

    /// What to record and where the timelines go.
    pub fn options(&self) -> SessionOptions {
        SessionOptions {
            pipeline: self.pipeline.clone(),
            every: self.every,
            queue: self.queue,
            stage_inputs: self.stage_inputs,
            sinks: SinkOptions {
                mcap: (!self.no_mcap).then_some(pixelnav_mcap::WriterOptions {
                    compression: self.mcap_compression,
                    chunk_bytes: self.mcap_chunk_kib.max(1) * 1024,
                }),
                rerun: self
                    .rerun
                    .then_some(RerunTo::File)
                    .into_iter()
                    .chain(self.rerun_connect.clone().map(RerunTo::Viewer))
                    .collect(),
                graph: self.graph.clone(),
            },
        }
    }
}
