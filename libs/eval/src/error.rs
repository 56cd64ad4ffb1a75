//! What can go wrong in an evaluation, each naming the file or the run it concerns.

use std::path::PathBuf;

/// An error of the graph builder the command passes in (see [`crate::GraphBuilder`]).
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Config(#[from] pixelnav_config::ConfigError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    File(#[from] pixelnav_files::FileError),
    #[error("{option}: unknown {what} {given:?}; {what}s: {known}")]
    Unknown {
        option: &'static str,
        what: &'static str,
        given: String,
        known: String,
    },
    #[error("--suite {0:?}: use paper or short")]
    UnknownSuite(String),
    #[error("teach {world}: {reason}")]
    Teach { world: String, reason: String },
    #[error("build the graph {}: {source}", graph.display())]
    Graph { graph: PathBuf, source: BoxError },
    #[error(transparent)]
    GraphFile(#[from] pixelnav_graph::GraphError),
    #[error("{}: {reason}", path.display())]
    Data { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: {source}", path.display())]
    Toml {
        path: PathBuf,
        source: toml::ser::Error,
    },
    #[error(transparent)]
    Bus(#[from] pixelnav_bus::BusError),
    #[error(transparent)]
    PipelineName(#[from] pixelnav_types::PipelineNameError),
    #[error(transparent)]
    Inference(#[from] pixelnav_inference::InferenceError),
    #[error("{}: {source}", path.display())]
    Picture {
        path: PathBuf,
        source: pixelnav_draw::ImageError,
    },
    #[error("start the supervisor: {0}")]
    Supervisor(std::io::Error),
    #[error("{}: the run ended ({status}) without an episode result; see {}", dir.display(), dir.join("supervisor.log").display())]
    NoEpisode { dir: PathBuf, status: String },
    #[error("interrupted")]
    Interrupted,
}

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> EvalError {
        let path = path.into();
        move |source| EvalError::Io { path, source }
    }
}
