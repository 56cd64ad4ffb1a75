//! The files a run's pipeline reads, written into its folder: the method file (an ablation's
//! changes over the chosen method file), the simulator settings and the pipeline itself.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pixelnav_supervisor::config::PipelineConfig;
use serde::Serialize;

use crate::{EvalError, Method, Scenario};

/// Where the evaluation's shipped files are: `config/` of the repository.
#[derive(Debug, Clone)]
pub struct ConfigDir(pub PathBuf);

impl ConfigDir {
    pub fn world(&self, space: &str) -> PathBuf {
        self.0.join("worlds").join(format!("{space}.toml"))
    }
    pub fn sim_settings(&self) -> PathBuf {
        self.0.join("sim.toml")
    }
    pub fn eval_pipeline(&self) -> PathBuf {
        self.0.join("pipeline-eval.toml")
    }
}

impl Default for ConfigDir {
    fn default() -> Self {
        ConfigDir("config".into())
    }
}

/// The method file of a run: `base` is the method file chosen for the evaluation (absolute, so
/// the run's folder can live anywhere); an ablation adds the keys its file in config/methods/
/// names. Its own `base` (../method.toml) is replaced: an ablation of a variant (`--method
/// config/method-tight-gaps.toml`) changes that variant.
pub fn method_table(
    method: Method,
    chosen: &Path,
    config: &ConfigDir,
) -> Result<toml::Table, EvalError> {
    let mut table = match method.ablation_file(&config.0) {
        Some(file) => pixelnav_config::load::<toml::Table>(&file)?,
        None => toml::Table::new(),
    };
    table.insert("base".into(), absolute(chosen).display().to_string().into());
    Ok(table)
}

/// The variables of config/pipeline-eval.toml for one run.
#[derive(Debug, Clone)]
pub struct PipelineInputs {
    pub world: PathBuf,
    pub scenario: Scenario,
    pub robot: PathBuf,
    pub method: PathBuf,
    pub graph: PathBuf,
    pub teach_odometry: PathBuf,
    pub sim_settings: PathBuf,
    pub episode_out: PathBuf,
    pub executed_out: PathBuf,
    pub latency_out: PathBuf,
}

impl PipelineInputs {
    fn vars(&self, pipeline: &str) -> BTreeMap<String, String> {
        let path = |p: &Path| absolute(p).display().to_string();
        [
            ("pipeline", pipeline.to_string()),
            ("world", path(&self.world)),
            ("perturbation", self.scenario.name().to_string()),
            ("robot", path(&self.robot)),
            ("method", path(&self.method)),
            ("graph", path(&self.graph)),
            ("teach_odometry", path(&self.teach_odometry)),
            ("sim_settings", path(&self.sim_settings)),
            ("episode_out", path(&self.episode_out)),
            ("executed_out", path(&self.executed_out)),
            ("latency_out", path(&self.latency_out)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// `template` read by the supervisor's own loader with this run's variables, keeping the
/// services `method` runs; written out it needs no variables.
pub fn pipeline_config(
    template: &Path,
    pipeline: &str,
    method: Method,
    inputs: &PipelineInputs,
) -> Result<PipelineConfig, EvalError> {
    let mut cfg = PipelineConfig::load(template, &inputs.vars(pipeline))?;
    cfg.services.retain(|s| method.runs_service(&s.name));
    cfg.vars.clear();
    Ok(cfg)
}

pub fn write_toml(path: &Path, value: &impl Serialize) -> Result<(), EvalError> {
    let text = toml::to_string(value).map_err(|source| EvalError::Toml {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(path, text).map_err(EvalError::io(path))
}

/// The path from the root, where it exists; as given otherwise.
pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo() -> PathBuf {
        absolute(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
    }

    fn inputs(root: &Path) -> PipelineInputs {
        PipelineInputs {
            world: root.join("config/worlds/space1.toml"),
            scenario: Scenario::Perturbation1,
            robot: root.join("config/robot.toml"),
            method: "/runs/r/method.toml".into(),
            graph: "/runs/graph.pnvg".into(),
            teach_odometry: "/runs/teach/odometry.tum".into(),
            sim_settings: "/runs/r/sim.toml".into(),
            episode_out: "/runs/r/episode.json".into(),
            executed_out: "/runs/r/executed.csv".into(),
            latency_out: "/runs/r/latency.json".into(),
        }
    }

    #[test]
    fn each_method_gets_its_services_with_the_runs_files() {
        let root = repo();
        let config = ConfigDir(root.join("config"));
        let inputs = inputs(&root);
        let names = |m: Method| {
            let cfg = pipeline_config(&config.eval_pipeline(), "eval-7", m, &inputs).unwrap();
            assert_eq!(cfg.pipeline, "eval-7");
            assert!(cfg.vars.is_empty());
            cfg
        };
        let pixelnav = names(Method::PixelNav);
        let order: Vec<&str> = pixelnav.services.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(order, crate::method::PIXELNAV_SERVICES);
        let sim = &pixelnav.services[0];
        assert_eq!(sim.stage(), "camera");
        assert_eq!(
            sim.on_exit,
            pixelnav_supervisor::config::OnExit::StopPipeline
        );
        assert_eq!(
            sim.restart,
            pixelnav_supervisor::config::RestartPolicy::Never
        );
        let world = root.join("config/worlds/space1.toml").display().to_string();
        assert_eq!(
            sim.args,
            [
                "service",
                "sim",
                "--pipeline",
                "eval-7",
                "--world",
                &world,
                "--perturbation",
                "perturbation-1",
                "--robot",
                &root.join("config/robot.toml").display().to_string(),
                "--settings",
                "/runs/r/sim.toml",
                "--episode-out",
                "/runs/r/episode.json",
                "--executed-out",
                "/runs/r/executed.csv"
            ]
        );
        let localizer = &pixelnav.services[4];
        assert_eq!(
            localizer.args[4..],
            [
                "--graph",
                "/runs/graph.pnvg",
                "--method",
                "/runs/r/method.toml"
            ]
        );
        assert_eq!(localizer.liveness_timeout_s, 30.0);
        let monitor = &pixelnav.services[1];
        assert!(!monitor.critical);
        assert_eq!(monitor.liveness_timeout_s, 0.0);
        let blind = names(Method::Blind);
        let teach = &blind.services[2];
        assert_eq!(teach.name, "teach-repeat");
        assert_eq!(teach.args[4..6], ["--path", "/runs/teach/odometry.tum"]);
        assert_eq!(names(Method::GtTraversability).services.len(), 6);
        // Written out and read back by the supervisor's loader: the same pipeline.
        let dir = pixelnav_files::scratch_dir("eval-pipe").unwrap();
        let file = dir.join("pipeline.toml");
        write_toml(&file, &pixelnav).unwrap();
        let back = PipelineConfig::load(&file, &BTreeMap::new()).unwrap();
        assert_eq!(back, pixelnav);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_runs_method_file_is_the_chosen_file_and_the_ablations_changes() {
        let root = repo();
        let config = ConfigDir(root.join("config"));
        let chosen = root.join("config/method-tight-gaps.toml");
        let plain = method_table(Method::PixelNav, &chosen, &config).unwrap();
        assert_eq!(plain.len(), 1);
        assert_eq!(
            plain["base"].as_str(),
            Some(chosen.display().to_string().as_str())
        );
        let ablated = method_table(Method::NoObstacleCost, &chosen, &config).unwrap();
        let dir = pixelnav_files::scratch_dir("eval-meth").unwrap();
        let file = dir.join("method.toml");
        write_toml(&file, &ablated).unwrap();
        let resolved = pixelnav_config::load_table(&file).unwrap();
        let cost = &resolved["controller"]["cost"];
        assert_eq!(cost["obstacles"]["enabled"].as_bool(), Some(false));
        assert_eq!(cost["collision"]["enabled"].as_bool(), Some(false));
        // The variant's own change survives.
        let detour = &resolved["subgoal"]["detour"];
        assert_eq!(detour["ray_clearance_m"].as_float(), Some(0.35));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
