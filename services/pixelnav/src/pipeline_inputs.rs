//! What `pixelnav up` checks before it starts any service: the files the pipeline's services
//! read (the graph, the method file and its models, the ONNX Runtime library), so that a
//! missing one is one line saying what to run first instead of a service restarting until the
//! pipeline safe-stops.

use std::path::{Path, PathBuf};

use clap::Parser;
use pixelnav_supervisor::config::PipelineConfig;

use crate::service_cmd::ServiceCommand;
use pixelnav_config::load_validated;
use pixelnav_features::FeaturesConfig;
use pixelnav_traversability::TraversabilityConfig;

/// A service's command line, parsed as the service will parse it.
#[derive(Parser)]
#[command(name = "pixelnav")]
struct ServiceLine {
    #[command(subcommand)]
    top: Top,
}

#[derive(clap::Subcommand)]
enum Top {
    #[command(subcommand)]
    Service(ServiceCommand),
}

/// A file a service needs that is not there, and what makes it.
#[derive(Debug, thiserror::Error)]
pub enum MissingInput {
    #[error(
        "{}: service {service} needs the graph {}, which does not exist: run `pixelnav demo` first (it teaches Space 1 and leaves its graph there), or --set graph=PATH to one from `pixelnav graph build`",
        config.display(), path.display()
    )]
    Graph {
        config: PathBuf,
        service: String,
        path: PathBuf,
    },
    #[error(
        "{}: service {service} needs {what} {}, which does not exist: {remedy}",
        config.display(), path.display()
    )]
    File {
        config: PathBuf,
        service: String,
        what: &'static str,
        path: PathBuf,
        remedy: &'static str,
    },
    #[error("{}: service {service}: {reason}", config.display())]
    Method {
        config: PathBuf,
        service: String,
        reason: String,
    },
}

/// The first input missing for a service of `cfg` (read from `config`): graphs first (the demo
/// makes the default one and sets up everything else on the way), then the rest in start order.
pub fn check(config: &Path, cfg: &PipelineConfig) -> Result<(), MissingInput> {
    let services: Vec<(Service, ServiceCommand)> = cfg
        .services
        .iter()
        .filter(|s| s.command == "pixelnav")
        .filter_map(|s| {
            let argv = std::iter::once("pixelnav".to_string()).chain(s.args.iter().cloned());
            // Anything else is the supervisor's to report when the service starts.
            match ServiceLine::try_parse_from(argv).ok()?.top {
                Top::Service(command) => Some((
                    Service {
                        config,
                        name: &s.name,
                    },
                    command,
                )),
            }
        })
        .collect();
    for (at, command) in &services {
        at.check_graph(command)?;
    }
    for (at, command) in &services {
        at.check_files(command)?;
    }
    Ok(())
}

struct Service<'a> {
    config: &'a Path,
    name: &'a str,
}

const METHOD_FILE: &str = "the method file";
const RESTORE_CONFIG: &str = "restore it from the repository (git checkout -- config/)";
const MODEL: &str = "the model";
const MAKE_MODEL: &str = "restore it (git checkout -- models/) or make it as models/README.md says";
const LEARNED: &str = "the learned traversability head";
const LEARN: &str = "rebuild the graph with `pixelnav graph build` (it learns one) or run `pixelnav traversability learn`";
const RUNTIME: &str = "the ONNX Runtime library";
const SETUP: &str = "run `pixelnav setup` first";

impl Service<'_> {
    fn check_graph(&self, service: &ServiceCommand) -> Result<(), MissingInput> {
        match service {
            ServiceCommand::Localizer(a) => self.graph(&a.graph),
            ServiceCommand::Subgoal(a) => self.graph(&a.graph),
            _ => Ok(()),
        }
    }

    fn check_files(&self, service: &ServiceCommand) -> Result<(), MissingInput> {
        match service {
            ServiceCommand::Localizer(a) => self.file(METHOD_FILE, &a.method, RESTORE_CONFIG),
            ServiceCommand::Subgoal(a) => self.file(METHOD_FILE, &a.method, RESTORE_CONFIG),
            ServiceCommand::Features(a) => {
                self.file(METHOD_FILE, &a.method, RESTORE_CONFIG)?;
                let cfg =
                    load_validated::<FeaturesConfig>(&a.method).map_err(|e| self.method(e))?;
                self.file(MODEL, &cfg.model, MAKE_MODEL)?;
                if let Some(global) = &cfg.global.model {
                    self.file(MODEL, global, MAKE_MODEL)?;
                }
                self.runtime(cfg.inference.library.as_deref())
            }
            ServiceCommand::Traversability(a) => {
                self.file(METHOD_FILE, &a.method, RESTORE_CONFIG)?;
                let cfg = load_validated::<TraversabilityConfig>(&a.method)
                    .map_err(|e| self.method(e))?;
                if cfg.mode != pixelnav_traversability::Mode::Learned {
                    self.file(MODEL, a.model.as_ref().unwrap_or(&cfg.model), MAKE_MODEL)?;
                }
                if cfg.mode != pixelnav_traversability::Mode::Network {
                    self.file(MODEL, &cfg.features_model, MAKE_MODEL)?;
                    match cfg.head_for(a.graph.as_deref()) {
                        Some(h) => self.file(LEARNED, &h, LEARN)?,
                        None => {
                            return Err(self.method(
                                "traversability.learned_model: modes learned and fused need a \
                                 learned head, or --graph with one stored beside it",
                            ));
                        }
                    }
                }
                self.runtime(cfg.inference.library.as_deref())
            }
            _ => Ok(()),
        }
    }

    fn graph(&self, path: &Path) -> Result<(), MissingInput> {
        if path.is_file() {
            return Ok(());
        }
        Err(MissingInput::Graph {
            config: self.config.to_path_buf(),
            service: self.name.to_string(),
            path: path.to_path_buf(),
        })
    }

    fn file(
        &self,
        what: &'static str,
        path: &Path,
        remedy: &'static str,
    ) -> Result<(), MissingInput> {
        if path.is_file() {
            return Ok(());
        }
        Err(MissingInput::File {
            config: self.config.to_path_buf(),
            service: self.name.to_string(),
            what,
            path: path.to_path_buf(),
            remedy,
        })
    }

    fn runtime(&self, library: Option<&Path>) -> Result<(), MissingInput> {
        self.file(
            RUNTIME,
            &pixelnav_inference::runtime::locate(library),
            SETUP,
        )
    }

    fn method(&self, e: impl std::fmt::Display) -> MissingInput {
        MissingInput::Method {
            config: self.config.to_path_buf(),
            service: self.name.to_string(),
            reason: e.to_string(),
        }
    }
}
