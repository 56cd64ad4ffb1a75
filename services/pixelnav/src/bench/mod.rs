//! `pixelnav bench ...`: each benchmark prints percentiles and its ratio against a reference
//! measured in the same invocation.

mod graph;
mod ipc;
mod link;
mod mppi;
mod perception;
mod record;

use std::path::PathBuf;

use clap::Subcommand;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// One-way latency of a VGA RGB frame between processes: iceoryx2 against a Unix socket copy.
    Ipc(ipc::IpcArgs),
    /// Time per control step of the MPPI controller against pytorch-mppi on the same problem.
    Mppi(mppi::MppiArgs),
    /// Per-frame cost of each perception stage on CPU, against Python onnxruntime on the same models.
    Perception(perception::PerceptionArgs),
    /// CPU cost of recording: the demo with the recorder (per MCAP compression) against the
    /// demo without it, in one invocation.
    Record(record::RecordArgs),
    /// Building a 100k-node graph and localizing against it.
    Graph(graph::GraphBenchArgs),
    /// A peer process of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(ipc::PeerArgs),
}

pub fn run(c: BenchCommand) -> anyhow::Result<()> {
    match c {
        BenchCommand::Ipc(a) => ipc::run(a),
        BenchCommand::IpcPeer(a) => ipc::peer(a),
        BenchCommand::Mppi(a) => mppi::run(a),
        BenchCommand::Graph(a) => graph::run(a),
        BenchCommand::Perception(a) => perception::run(a),
        BenchCommand::Record(a) => record::run(a),
    }
}

/// What the benchmarks that run the method on the simulator read, and their Python reference.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchInputs {
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
    #[arg(long, default_value = "config/worlds/space1.toml")]
    pub world: PathBuf,
    /// Python for the reference (torch + pytorch-mppi, onnxruntime); default:
    /// $PIXELNAV_TORCH_PYTHON or .venv-torch/bin/python (for onnxruntime alone also
    /// .venv-compare/bin/python).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Skip the Python reference.
    #[arg(long)]
    pub no_reference: bool,
}

/// The reference's Python environments: where each lives and the script that sets it up.
const TORCH_VENV: (&str, &str) = (
    ".venv-torch/bin/python",
    "scripts/setup-torch-env.sh (a large download)",
);
const COMPARE_VENV: (&str, &str) = (
    ".venv-compare/bin/python",
    "scripts/setup-compare-env.sh (small)",
);

impl BenchInputs {
    /// The reference's Python, which must have `packages`: --python, $PIXELNAV_TORCH_PYTHON, or
    /// the first of `venvs` that exists (each with the script that sets it up).
    fn python_from(&self, packages: &str, venvs: &[(&str, &str)]) -> anyhow::Result<PathBuf> {
        let chosen = self
            .python
            .clone()
            .or_else(|| std::env::var_os("PIXELNAV_TORCH_PYTHON").map(PathBuf::from));
        if let Some(p) = chosen {
            anyhow::ensure!(
                p.exists(),
                "{}: no such Python (for {packages})",
                p.display()
            );
            return Ok(p);
        }
        if let Some((p, _)) = venvs.iter().find(|(p, _)| std::path::Path::new(p).exists()) {
            return Ok(PathBuf::from(p));
        }
        let setups: Vec<String> = venvs
            .iter()
            .map(|(p, setup)| format!("`bash {setup}` ({p})"))
            .collect();
        anyhow::bail!(
            "no Python with {packages}: run {}, pass --python, or pass --no-reference",
            setups.join(" or ")
        )
    }

    /// A Python with torch and pytorch-mppi (the large environment).
    pub fn python(&self, packages: &str) -> anyhow::Result<PathBuf> {
        self.python_from(packages, &[TORCH_VENV])
    }

    /// A Python with onnxruntime: the torch environment or the small comparison one.
    pub fn python_with_onnxruntime(&self) -> anyhow::Result<PathBuf> {
        self.python_from("onnxruntime", &[TORCH_VENV, COMPARE_VENV])
    }
}
