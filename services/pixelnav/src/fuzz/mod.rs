//! `pixelnav fuzz`: random and damaged input for every reader of outside input (files, camera
//! frames, the base's records), as a robot meets them. Each reader runs in a worker process of its
//! own: a panic is caught and its input kept; a crash (an abort, an allocation the machine cannot
//! give) is found again input by input, since every input is made again from its index. Inputs
//! kept as regressions (`tests/fixtures/fuzz/<reader>/`) run first, every time.

mod mutate;
mod targets;

use std::io::{BufRead, BufReader, Write};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::progress::Progress;
use mutate::{Below, input_rng, mutate};
use targets::{TARGETS, Target};

#[derive(clap::Args)]
pub struct FuzzArgs {
    /// Comma-separated readers (default: all): graph, tum, timestamps, camera-info, robot,
    /// world, method, pipeline, mjpeg, yuyv, set-point, can-feedback, trace-line, mcap-images.
    #[arg(long)]
    parsers: Option<String>,
    /// Damaged inputs per reader.
    #[arg(long, default_value_t = 100_000)]
    inputs: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Inputs kept as regressions, one folder per reader.
    #[arg(long, default_value = "tests/fixtures/fuzz")]
    regressions: PathBuf,
    /// Where each finding's input is written (`<reader>/<kind>-<index>.bin`).
    #[arg(long, default_value = ".cache/fuzz")]
    out: PathBuf,
    #[arg(long)]
    json: bool,
    #[arg(long)]
    quiet: bool,
    /// Internal: run one reader's inputs `from..from+inputs` in this process.
    #[arg(long, hide = true)]
    worker: Option<String>,
    #[arg(long, hide = true, default_value_t = 0)]
    from: u64,
}

/// Inputs between two progress lines of a worker (and so the inputs tried one process each to
/// find the one that crashed it).
const PROGRESS_EVERY: u64 = 1000;

/// The environment variable of the crash seam (see [`worker`]).
const ABORT_AT: &str = "PIXELNAV_FUZZ_ABORT_AT";

/// A worker's lines on stdout: progress, then its summary.
#[derive(Serialize, Deserialize)]
enum WorkerLine {
    Done(u64),
    Summary(WorkerSummary),
}

#[derive(Serialize, Deserialize, Default)]
struct WorkerSummary {
    regressions: u64,
    inputs: u64,
    /// Index (`None`: a regression input) and panic message of each input that panicked.
    panics: Vec<(Option<u64>, String)>,
    seconds: f64,
}

/// What one reader's run found.
#[derive(Serialize)]
struct ReaderReport {
    reader: &'static str,
    reads: &'static str,
    regressions: u64,
    inputs: u64,
    panics: Vec<String>,
    crashes: Vec<String>,
    inputs_per_s: f64,
}

pub fn run(a: FuzzArgs) -> Result<()> {
    if let Some(name) = &a.worker {
        return worker(&a, target(name)?);
    }
    let chosen: Vec<&Target> = match &a.parsers {
        None => TARGETS.iter().collect(),
        Some(list) => list.split(',').map(target).collect::<Result<_>>()?,
    };
    let mut reports = Vec::new();
    for t in chosen {
        reports.push(fuzz_reader(&a, t)?);
    }
    let findings: usize = reports
        .iter()
        .map(|r| r.panics.len() + r.crashes.len())
        .sum();
    if a.json {
        println!("{}", serde_json::to_string(&reports)?);
    } else {
        println!(
            "{:<14} {:>11} {:>10} {:>7} {:>7} {:>10}  reads",
            "reader", "regressions", "inputs", "panics", "crashes", "inputs/s"
        );
        for r in &reports {
            println!(
                "{:<14} {:>11} {:>10} {:>7} {:>7} {:>10.0}  {}",
                r.reader,
                r.regressions,
                r.inputs,
                r.panics.len(),
                r.crashes.len(),
                r.inputs_per_s,
                r.reads
            );
            for f in r.panics.iter().chain(&r.crashes) {
                println!("  {f}");
            }
        }
    }
    if findings > 0 {
        bail!(
            "{findings} input(s) broke a reader; each is under {}",
            a.out.display()
        );
    }
    Ok(())
}

fn target(name: &str) -> Result<&'static Target> {
    TARGETS.iter().find(|t| t.name == name).with_context(|| {
        let known: Vec<&str> = TARGETS.iter().map(|t| t.name).collect();
        format!("no reader {name:?}; the readers: {}", known.join(", "))
    })
}

/// Input `index` of reader `t`: a seed, damaged.
fn make_input(t: &Target, seeds: &[Vec<u8>], seed: u64, index: u64) -> Vec<u8> {
    let mut rng = input_rng(seed, t.name, index);
    let mut data = seeds[rng.below(seeds.len())].clone();
    let other = &seeds[rng.below(seeds.len())];
    mutate(&mut data, other, &mut rng);
    if let Some(reseal) = t.reseal
        && rng.below(2) == 0
    {
        reseal(&mut data);
    }
    data
}

/// Runs the worker for `t` until it has tried every input, finding each crashing input again by
/// running the inputs after its last report one process each.
fn fuzz_reader(a: &FuzzArgs, t: &'static Target) -> Result<ReaderReport> {
    let seeds = (t.seeds)();
    let mut progress = Progress::new(&format!("fuzz {}", t.name), !a.quiet && !a.json);
    let (mut total, mut regressions, mut seconds) = (0u64, 0u64, 0.0f64);
    let (mut panics, mut crashes) = (Vec::new(), Vec::new());
    let mut from = 0u64;
    while from < a.inputs {
        let (summary, done) = spawn_worker(a, t, from, a.inputs - from, |done| {
            progress.update(done as f64 / a.inputs as f64, &format!("{done} inputs"))
        })?;
        match summary {
            Some(s) => {
                total += s.inputs;
                seconds += s.seconds;
                if from == 0 {
                    regressions = s.regressions;
                }
                panics.extend(s.panics.into_iter().map(|(i, m)| match i {
                    Some(i) => format!("input {i}: panic: {m}"),
                    None => format!("a kept regression input: panic: {m}"),
                }));
                from = a.inputs;
            }
            None => {
                // The worker died after `done`: find which of the next inputs kill a process.
                let end = (done + PROGRESS_EVERY).min(a.inputs);
                let mut culprit = None;
                for i in done..end {
                    if spawn_worker(a, t, i, 1, |_| {})?.0.is_none() {
                        culprit = Some(i);
                        break;
                    }
                }
                let Some(i) = culprit else {
                    bail!(
                        "the {} worker died after input {done}, but no input of {done}..{end} kills it alone",
                        t.name
                    );
                };
                let file = keep(a, t, "crash", i, &make_input(t, &seeds, a.seed, i))?;
                crashes.push(format!(
                    "input {i}: the process died; kept: {}",
                    file.display()
                ));
                total += i + 1 - from;
                from = i + 1;
            }
        }
    }
    progress.finish(&format!("{total} inputs"));
    Ok(ReaderReport {
        reader: t.name,
        reads: t.reads,
        regressions,
        inputs: total,
        panics,
        crashes,
        inputs_per_s: total as f64 / seconds.max(1e-9),
    })
}

/// One worker process over inputs `from..from+count`; `None` when it died before its summary,
/// with the inputs it had reported done.
fn spawn_worker(
    a: &FuzzArgs,
    t: &Target,
    from: u64,
    count: u64,
    mut on_progress: impl FnMut(u64),
) -> Result<(Option<WorkerSummary>, u64)> {
    let mut child = Command::new(std::env::current_exe()?)
        .args(["fuzz", "--worker", t.name, "--json"])
        .args(["--from", &from.to_string(), "--inputs", &count.to_string()])
        .args(["--seed", &a.seed.to_string()])
        .arg("--regressions")
        .arg(&a.regressions)
        .arg("--out")
        .arg(&a.out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("start a fuzz worker")?;
    let mut done = from;
    let mut summary = None;
    for line in BufReader::new(child.stdout.take().expect("piped")).lines() {
        match serde_json::from_str::<WorkerLine>(&line?) {
            Ok(WorkerLine::Done(n)) => {
                done = n;
                on_progress(n);
            }
            Ok(WorkerLine::Summary(s)) => summary = Some(s),
            Err(_) => {}
        }
    }
    let status = child.wait()?;
    if !status.success() && summary.is_some() {
        bail!("the {} worker failed after its summary: {status}", t.name);
    }
    Ok((summary, done))
}

/// The worker: the kept regressions, then inputs `from..from+inputs`, each under `catch_unwind`.
fn worker(a: &FuzzArgs, t: &Target) -> Result<()> {
    // Panics are counted, not printed: the report says what and where each was.
    std::panic::set_hook(Box::new(|info| {
        LAST_PANIC.with(|p| *p.borrow_mut() = Some(info.to_string()));
    }));
    let seeds = (t.seeds)();
    let mut s = WorkerSummary::default();
    let started = Instant::now();
    let mut out = std::io::stdout().lock();
    let try_one = |input: &[u8]| -> Option<String> {
        catch_unwind(AssertUnwindSafe(|| (t.parse)(input)))
            .err()
            .map(|_| {
                LAST_PANIC
                    .with(|p| p.borrow_mut().take())
                    .unwrap_or_default()
            })
    };
    if a.from == 0 {
        for file in regression_inputs(&a.regressions.join(t.name))? {
            let input = std::fs::read(&file).with_context(|| format!("{}", file.display()))?;
            s.regressions += 1;
            if let Some(m) = try_one(&input) {
                s.panics.push((None, format!("{}: {m}", file.display())));
            }
        }
    }
    // A fault seam for the test of the crash path: the worker dies at this input as a reader
    // that aborts would.
    let abort_at: Option<u64> = std::env::var(ABORT_AT).ok().and_then(|v| v.parse().ok());
    for i in a.from..a.from + a.inputs {
        if abort_at == Some(i) {
            std::process::abort();
        }
        let input = make_input(t, &seeds, a.seed, i);
        if let Some(m) = try_one(&input) {
            let kept = keep(a, t, "panic", i, &input)?;
            s.panics
                .push((Some(i), format!("{m} (kept: {})", kept.display())));
        }
        s.inputs += 1;
        if (i + 1) % PROGRESS_EVERY == 0 {
            writeln!(out, "{}", serde_json::to_string(&WorkerLine::Done(i + 1))?)?;
            out.flush()?;
        }
    }
    s.seconds = started.elapsed().as_secs_f64();
    writeln!(out, "{}", serde_json::to_string(&WorkerLine::Summary(s))?)?;
    Ok(())
}

fn regression_inputs(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.exists() {
        return Ok(Vec::new());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    files.sort();
    Ok(files)
}

/// Writes a finding's input where the report says.
fn keep(a: &FuzzArgs, t: &Target, kind: &str, index: u64, input: &[u8]) -> Result<PathBuf> {
    let file = a.out.join(t.name).join(format!("{kind}-{index}.bin"));
    pixelnav_files::write_atomically(&file, input)?;
    Ok(file)
}

thread_local! {
    /// The message and place of the last panic, left by the panic hook.
    static LAST_PANIC: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}
