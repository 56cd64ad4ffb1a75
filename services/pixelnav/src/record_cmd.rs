//! `pixelnav record ...`: recorded sessions (the recorder service writes them).

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use crate::progress::Progress;

#[derive(Subcommand)]
pub enum RecordCommand {
    /// Write a folder session's `session.mcap` (sessions recorded before the recorder wrote MCAP,
    /// or with --no-mcap), with the channels the recorder writes today, or its `session.rrd`
    /// for the rerun viewer (a pixelnav built with --features rerun).
    Convert(ConvertArgs),
}

#[derive(clap::Args)]
pub struct ConvertArgs {
    /// The session folder (with session.json).
    dir: PathBuf,
    /// The format to write: mcap or rrd.
    #[arg(long, default_value = "mcap")]
    to: String,
    /// With --to rrd: the taught graph to draw, with the localizer's belief on it.
    #[arg(long)]
    graph: Option<PathBuf>,
    /// How the MCAP file's chunks are compressed: zstd, lz4 or none.
    #[arg(long, default_value = "lz4")]
    compression: pixelnav_mcap::Compression,
    #[arg(long)]
    quiet: bool,
}

pub fn run(c: RecordCommand) -> Result<()> {
    match c {
        RecordCommand::Convert(a) => convert(a),
    }
}

fn convert(a: ConvertArgs) -> Result<()> {
    use pixelnav_recorder::convert::{ConvertTo, convert_session};
    let to = match a.to.as_str() {
        "mcap" => ConvertTo::Mcap(pixelnav_mcap::WriterOptions {
            compression: a.compression,
            ..Default::default()
        }),
        "rrd" => {
            crate::eval_cmd::require_rerun("--to rrd")?;
            ConvertTo::Rrd(a.graph.as_deref())
        }
        other => anyhow::bail!("--to {other:?}: the formats are mcap and rrd"),
    };
    if a.graph.is_some() && !matches!(to, ConvertTo::Rrd(_)) {
        anyhow::bail!("--graph is drawn in rerun recordings only: give it with --to rrd");
    }
    let mut bar = Progress::new("convert", !a.quiet);
    let c = convert_session(&a.dir, to, &mut |done, all| {
        bar.update(
            done as f64 / all.max(1) as f64,
            &format!("{done}/{all} frames"),
        )
    })?;
    bar.finish("");
    println!(
        "{}: {} frames, {} masks, {} subgoal pixels, {} subgoals, {} commands, {} odometry",
        a.dir.join(to.file()).display(),
        c.frames,
        c.masks,
        c.subgoal_pixels,
        c.subgoals,
        c.commands,
        c.odometry
    );
    Ok(())
}
