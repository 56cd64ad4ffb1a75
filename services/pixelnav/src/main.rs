//! `pixelnav`: the umbrella command. Every service of the pipeline runs as `pixelnav service <name>`
//! in a process of its own; the other subcommands are tools around them.

mod bench;
mod bus_tools;
mod eval_cmd;
mod frame_pattern;
mod fuzz;
mod graph_cmd;
mod inspect_cmd;
mod pipeline_cmd;
mod pipeline_inputs;
mod progress;
mod record_cmd;
mod service_cmd;
mod sim_cmd;
mod traversability_cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "pixelnav",
    version,
    about = "Vision-only navigation on a topological graph of images"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Benchmarks that print percentiles and ratios against a reference measured in the same run.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Inspect and exercise the shared-memory bus of a pipeline.
    #[command(subcommand)]
    Bus(bus_tools::BusCommand),
    /// The main job: the full pipeline as processes on the simulator (Space 1, a target obstacle),
    /// then the metrics, the latency table and the trajectory picture. Sets itself up.
    Demo {
        #[arg(long, default_value = pixelnav_eval::DEMO_OUT)]
        out: std::path::PathBuf,
        #[arg(long)]
        quiet: bool,
        /// The method file of every stage (another extractor, the paper's cost alone, ...); the
        /// taught graph is rebuilt when its extractor differs.
        #[arg(long, default_value = "config/method.toml")]
        method: std::path::PathBuf,
        #[command(flatten)]
        record: eval_cmd::RecordFlags,
        /// Run the pipeline as two hosts on this computer (robot: simulator and controller;
        /// perception: traversability, features, localizer, subgoal), each a domain of its own,
        /// joined by the link over zenoh on loopback (needs the `link` feature).
        #[arg(long)]
        split: bool,
    },
    /// Fetch and verify what runs need and a robot may lack: the pinned ONNX Runtime library
    /// (from PyPI, checksummed) and the shipped models. Run it where there is a network, then
    /// copy the cache folder to the robot.
    Setup,
    /// The paper's evaluation protocol in simulation: tables of ADC, AIC, TDCR, AF, GRR.
    Eval(eval_cmd::EvalArgs),
    /// Random and damaged input for every reader of outside input (graph, TUM, calibration,
    /// robot, world, method and pipeline files, camera frames, the base's records): a panic or a
    /// crash is a finding, its input kept.
    Fuzz(fuzz::FuzzArgs),
    /// Run one stage on image files and look at what it does.
    #[command(subcommand)]
    Inspect(inspect_cmd::InspectCommand),
    /// Start the pipeline under the supervisor (foreground; Ctrl-C stops it cleanly).
    Up(pixelnav_supervisor::SupervisorArgs),
    /// State of every service of a running pipeline.
    Status(pipeline_cmd::StatusArgs),
    /// Stop a running pipeline.
    Down(pipeline_cmd::DownArgs),
    /// Replace the service of a stage while the pipeline runs (make-before-break).
    Swap(pipeline_cmd::SwapArgs),
    /// Recorded sessions: convert a folder session to MCAP.
    #[command(subcommand)]
    Record(record_cmd::RecordCommand),
    /// Per-stage and end-to-end latency of a running pipeline (live table, JSON, CSV, PNG).
    Latency(pixelnav_monitor::service::MonitorArgs),
    /// Run one pipeline service in this process (the supervisor starts services this way).
    #[command(subcommand)]
    Service(service_cmd::ServiceCommand),
    /// The topological graph: build from taught runs, inspect, plot.
    #[command(subcommand)]
    Graph(graph_cmd::GraphCommand),
    /// The simulator: render views, teach routes, benchmark rendering.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
    /// Traversability learned from taught runs: learn the head, score masks on a dataset.
    #[command(subcommand)]
    Traversability(traversability_cmd::TraversabilityCommand),
}

fn setup() -> anyhow::Result<()> {
    let lib = pixelnav_inference::runtime::ensure(None)?;
    println!("ONNX Runtime: {}", lib.display());
    let root = pixelnav_inference::runtime::repo_root().unwrap_or_else(|| ".".into());
    let models = root.join("models");
    let mut n = 0;
    for entry in std::fs::read_dir(&models)
        .map_err(|e| anyhow::anyhow!("{}: cannot list models: {e}", models.display()))?
    {
        let p = entry?.path();
        if p.extension().is_some_and(|e| e == "onnx") {
            n += 1;
            println!("model: {}", p.display());
        }
    }
    anyhow::ensure!(n > 0, "{}: no .onnx models", models.display());
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    // Every command that touches a pipeline is in the caller's domain: a bad name stops all.
    if let Err(e) = pixelnav_bus::check_domain_env() {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let result = match cli.command {
        Command::Bench(c) => bench::run(c),
        Command::Bus(c) => bus_tools::run(c),
        Command::Sim(c) => sim_cmd::run(c),
        Command::Traversability(c) => traversability_cmd::run(c),
        Command::Service(c) => service_cmd::run(c),
        Command::Graph(c) => graph_cmd::run(c),
        Command::Up(a) => pipeline_cmd::up(a),
        Command::Inspect(c) => inspect_cmd::run(c),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Fuzz(a) => fuzz::run(a),
        Command::Setup => setup(),
        Command::Demo {
            out,
            quiet,
            method,
            record,
            split,
        } => eval_cmd::demo(&out, &method, quiet, &record, split),
        Command::Latency(a) => pixelnav_monitor::service::run(a),
        Command::Record(c) => record_cmd::run(c),
        Command::Status(a) => pipeline_cmd::status(a),
        Command::Down(a) => pipeline_cmd::down(a),
        Command::Swap(a) => pipeline_cmd::swap(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every service line of the shipped pipeline files is a command this binary accepts: a typo
    /// in a flag would otherwise show only on the robot.
    #[test]
    fn the_shipped_pipeline_files_start_valid_commands() {
        let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        for file in [
            "config/pipeline.toml",
            "config/robot-pipeline.toml",
            "config/split-robot.toml",
            "config/split-perception.toml",
        ] {
            let cfg = pixelnav_supervisor::config::PipelineConfig::load(
                &root.join(file),
                &Default::default(),
            )
            .unwrap_or_else(|e| panic!("{e}"));
            assert!(!cfg.services.is_empty());
            for s in &cfg.services {
                assert_eq!(s.command, "pixelnav", "{file}: {}", s.name);
                let argv = std::iter::once("pixelnav".to_string()).chain(s.args.iter().cloned());
                if let Err(e) = Cli::try_parse_from(argv) {
                    panic!("{file}: service {}: {e}", s.name);
                }
            }
        }
    }
}
