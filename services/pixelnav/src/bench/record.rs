//! `pixelnav bench record`: what recording costs. The demo runs once without the recorder (the
//! reference) and once per compression with it, in one invocation; every service says its CPU
//! time at stop (`NAME: cpu S s` in the supervisor's log), and the recorder's share of all the
//! pipeline's processes' CPU time is the figure (the budget: 5 %). The supervisor and
//! this command's own process are not pipeline processes and are not counted.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::json;

#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    /// Comma-separated MCAP chunk compressions to measure (zstd, lz4, none).
    #[arg(long, default_value = "lz4")]
    compression: String,
    /// The demo's folder (its taught space is reused between runs).
    #[arg(long, default_value = ".cache/bench-record")]
    out: PathBuf,
    /// Also one run writing `session.rrd` beside the MCAP file (the first compression), for
    /// the rerun recording's cost (a pixelnav built with `--features rerun`).
    #[arg(long)]
    rerun: bool,
    /// Also write the report (JSON) to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// One demo run's CPU seconds per service, frames sent and what the recording left.
struct RunCost {
    label: String,
    cpu_s: BTreeMap<String, f64>,
    frames: u64,
    mcap_bytes: Option<u64>,
    rrd_bytes: Option<u64>,
    sim_time_s: f64,
}

impl RunCost {
    fn total(&self) -> f64 {
        self.cpu_s.values().sum()
    }

    fn recorder(&self) -> f64 {
        self.cpu_s.get("recorder").copied().unwrap_or(0.0)
    }
}

/// `NAME: cpu S s` and `sim: sent frame N, ...` lines of a supervisor log.
fn costs_from_log(log: &str) -> (BTreeMap<String, f64>, u64) {
    let mut cpu = BTreeMap::new();
    let mut frames = 0;
    for line in log.lines() {
        if let Some((name, rest)) = line.split_once(": cpu ")
            && let Some(s) = rest.strip_suffix(" s").and_then(|s| s.parse::<f64>().ok())
        {
            let name = name.rsplit(' ').next().unwrap_or(name);
            *cpu.entry(name.to_string()).or_insert(0.0) += s;
        }
        if let Some((_, rest)) = line.split_once("sim: sent frame ") {
            frames = rest
                .split(',')
                .next()
                .and_then(|n| n.trim().parse().ok())
                .unwrap_or(0);
        }
    }
    (cpu, frames)
}

fn run_demo(out: &Path, compression: Option<&str>, rerun: bool) -> Result<RunCost> {
    let rrd = if rerun { " + rrd" } else { "" };
    let label = compression.map_or("no recorder".to_string(), |c| format!("recorder, {c}{rrd}"));
    let record = compression.map(|c| {
        let mut args = vec!["--mcap-compression".to_string(), c.to_string()];
        if rerun {
            args.push("--rerun".into());
        }
        pixelnav_eval::RecordTo {
            dir: out.join(format!("rec-{c}{}", if rerun { "-rrd" } else { "" })),
            args,
            per_run: false,
        }
    });
    if let Some(r) = &record {
        let _ = std::fs::remove_dir_all(&r.dir);
    }
    let (d, mut terminal) = crate::eval_cmd::demo_run(
        out,
        std::path::Path::new("config/method.toml"),
        true,
        record,
        false,
        "bench record",
    )?;
    terminal.finish_bar();
    let log_path = out.join("run/supervisor.log");
    let log = std::fs::read_to_string(&log_path)
        .with_context(|| format!("{}: cannot read", log_path.display()))?;
    let (cpu_s, frames) = costs_from_log(&log);
    anyhow::ensure!(
        cpu_s.contains_key("sim") && frames > 0,
        "{}: no service said its CPU time (is the binary older than `bench record`?)",
        log_path.display()
    );
    let bytes = |file: &str| {
        d.session
            .as_ref()
            .and_then(|s| std::fs::metadata(s.join(file)).ok())
            .map(|m| m.len())
    };
    Ok(RunCost {
        label,
        cpu_s,
        frames,
        mcap_bytes: bytes(pixelnav_recorder::mcap_session::FILE),
        rrd_bytes: bytes(pixelnav_recorder::sink::RRD_FILE),
        sim_time_s: d.result.time_s,
    })
}

pub fn run(a: RecordArgs) -> Result<()> {
    let compressions: Vec<&str> = a.compression.split(',').map(str::trim).collect();
    for c in &compressions {
        c.parse::<pixelnav_mcap::Compression>()
            .map_err(|e| anyhow::anyhow!("--compression: {e}"))?;
    }
    if a.rerun {
        crate::eval_cmd::require_rerun("--rerun")?;
    }
    let reference = run_demo(&a.out, None, false)?;
    let mut runs = vec![];
    for c in &compressions {
        runs.push(run_demo(&a.out, Some(c), false)?);
    }
    if a.rerun {
        runs.push(run_demo(&a.out, compressions.first().copied(), true)?);
    }
    let per_frame = |r: &RunCost| r.total() / r.frames as f64 * 1e3;
    let row = |r: &RunCost| {
        json!({
            "run": r.label,
            "frames": r.frames,
            "sim_time_s": r.sim_time_s,
            "cpu_s": r.cpu_s,
            "pipeline_cpu_s": r.total(),
            "pipeline_cpu_ms_per_frame": per_frame(r),
            "recorder_cpu_s": r.recorder(),
            "recorder_share": r.recorder() / r.total(),
            "recorder_cpu_ms_per_frame": r.recorder() / r.frames as f64 * 1e3,
            "ratio_to_reference_per_frame": per_frame(r) / per_frame(&reference),
            "mcap_bytes": r.mcap_bytes,
            "rrd_bytes": r.rrd_bytes,
        })
    };
    let report = json!({
        "bench": "record",
        "budget_share": 0.05,
        "reference": row(&reference),
        "runs": runs.iter().map(row).collect::<Vec<_>>(),
    });
    if let Some(path) = &a.report {
        let text = serde_json::to_string_pretty(&report)?;
        pixelnav_files::write_atomically(path, text.as_bytes())?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "{:<26} {:>7} {:>12} {:>12} {:>13} {:>9} {:>9} {:>10} {:>8}",
        "run",
        "frames",
        "pipeline s",
        "ms/frame",
        "x reference",
        "recorder",
        "share",
        "MCAP MB",
        "RRD MB"
    );
    for r in std::iter::once(&reference).chain(&runs) {
        println!(
            "{:<26} {:>7} {:>12.1} {:>12.1} {:>13.3} {:>8.2}s {:>8.2}% {:>10} {:>8}",
            r.label,
            r.frames,
            r.total(),
            per_frame(r),
            per_frame(r) / per_frame(&reference),
            r.recorder(),
            100.0 * r.recorder() / r.total(),
            megabytes(r.mcap_bytes),
            megabytes(r.rrd_bytes),
        );
    }
    Ok(())
}

fn megabytes(bytes: Option<u64>) -> String {
    bytes.map_or("-".into(), |b| format!("{:.1}", b as f64 / 1e6))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_and_frames_are_read_off_the_supervisors_log() {
        let log = "[sim] sim: sent frame 613, odometry 613\n[sim] sim: cpu 12.500 s\n\
                   [recorder] recorder: cpu 1.250 s\n[monitor] noise: cpu x s\n";
        let (cpu, frames) = costs_from_log(log);
        assert_eq!(frames, 613);
        assert_eq!(cpu.len(), 2);
        assert_eq!(cpu["sim"], 12.5);
        assert_eq!(cpu["recorder"], 1.25);
    }
}
