//! `pixelnav`: the umbrella command. Every service of the pipeline runs as `pixelnav service <name>`
//! in a process of its own; the other subcommands are tools around them.

mod bench_graph;
mod bench_ipc;
mod bench_mppi;
mod bench_perception;
mod bus_tools;
mod eval_cmd;
mod frame_pattern;
mod graph_cmd;
mod inspect_cmd;
mod pipeline_cmd;
mod progress;
mod service_cmd;
mod sim_cmd;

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
    Bench(BenchCommand),
    /// Inspect and exercise the shared-memory bus of a pipeline.
    #[command(subcommand)]
    Bus(bus_tools::BusCommand),
    /// The main job: the full pipeline as processes on the simulator (Space 1, a target obstacle),
    /// then the metrics, the latency table and the trajectory picture. Sets itself up.
    Demo {
        #[arg(long, default_value = ".cache/demo")]
        out: std::path::PathBuf,
        #[arg(long)]
        quiet: bool,
    },
    /// The paper's evaluation protocol in simulation: tables of ADC, AIC, TDCR, AF, GRR.
    Eval(eval_cmd::EvalArgs),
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
}

#[derive(Subcommand)]
enum BenchCommand {
    /// One-way latency of a VGA RGB frame between processes: iceoryx2 against a Unix socket copy.
    Ipc(bench_ipc::IpcArgs),
    /// Time per control step of the MPPI controller against pytorch-mppi on the same problem.
    Mppi(bench_mppi::MppiArgs),
    /// Per-frame cost of each perception stage on CPU, against Python onnxruntime on the same models.
    Perception(bench_perception::PerceptionArgs),
    /// Building a 100k-node graph and localizing against it.
    Graph(bench_graph::GraphBenchArgs),
    /// A peer process of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(bench_ipc::PeerArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(BenchCommand::Ipc(a)) => bench_ipc::run(a),
        Command::Bench(BenchCommand::IpcPeer(a)) => bench_ipc::peer(a),
        Command::Bench(BenchCommand::Mppi(a)) => bench_mppi::run(a),
        Command::Bench(BenchCommand::Graph(a)) => bench_graph::run(a),
        Command::Bench(BenchCommand::Perception(a)) => bench_perception::run(a),
        Command::Bus(c) => bus_tools::run(c),
        Command::Sim(c) => sim_cmd::run(c),
        Command::Service(c) => service_cmd::run(c),
        Command::Graph(c) => graph_cmd::run(c),
        Command::Up(a) => pipeline_cmd::up(a),
        Command::Inspect(c) => inspect_cmd::run(c),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Demo { out, quiet } => eval_cmd::demo(&out, quiet),
        Command::Latency(a) => pixelnav_monitor::service::run(a),
        Command::Status(a) => pipeline_cmd::status(a),
        Command::Down(a) => pipeline_cmd::down(a),
        Command::Swap(a) => pipeline_cmd::swap(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
