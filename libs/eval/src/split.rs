//! A run's pipeline as two hosts on this computer (`pixelnav demo --split`): the robot (simulator,
//! controller and the observers) and the perception host (traversability, features, localizer,
//! subgoal), each a domain of its own under its own supervisor, joined by `pixelnav service link`
//! over zenoh on loopback. The same split as config/split-robot.toml and
//! config/split-perception.toml.

use std::path::{Path, PathBuf};

use pixelnav_supervisor::config::{LinkSettings, PipelineConfig, RestartPolicy, ServiceDef};

use crate::EvalError;

/// The services that run on the perception host; every other one stays on the robot.
pub const PERCEPTION: [&str; 4] = ["traversability", "features", "localizer", "subgoal"];
/// What the robot sends and what it gets back.
pub const ROBOT_OUT: [&str; 2] = ["frame", "odometry"];
pub const ROBOT_IN: [&str; 3] = ["mask", "subgoal", "subgoal_pixel"];

/// The two halves of a run's pipeline and where each half's link reports.
pub struct Split {
    pub robot: PipelineConfig,
    pub perception: PipelineConfig,
    pub robot_report: PathBuf,
    pub perception_report: PathBuf,
}

/// A free TCP port on loopback for the robot's link to listen on.
fn free_port() -> Result<u16, EvalError> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")
        .map_err(EvalError::io(Path::new("127.0.0.1:0")))?;
    let port = l
        .local_addr()
        .map_err(EvalError::io(Path::new("127.0.0.1:0")))?
        .port();
    Ok(port)
}

fn link_service(config: &Path, report: &Path, template: &ServiceDef) -> ServiceDef {
    ServiceDef {
        name: "link".into(),
        stage: None,
        command: template.command.clone(),
        args: vec![
            "service".into(),
            "link".into(),
            "--config".into(),
            config.display().to_string(),
            "--report-out".into(),
            report.display().to_string(),
        ],
        env: Default::default(),
        restart: RestartPolicy::OnFailure,
        critical: true,
        on_exit: Default::default(),
        cpus: vec![],
        ..template.clone()
    }
}

/// Splits `cfg` (a run's whole pipeline) into the robot's and the perception host's halves, whose
/// files will be `robot_file` and `perception_file` in `dir`.
pub fn split(
    cfg: &PipelineConfig,
    dir: &Path,
    robot_file: &Path,
    perception_file: &Path,
) -> Result<Split, EvalError> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let pid = std::process::id();
    let strings = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let Some(template) = cfg.services.iter().find(|s| s.name == "sim") else {
        return Err(EvalError::Data {
            path: dir.to_path_buf(),
            reason: "the run's pipeline has no sim service to split around".into(),
        });
    };
    let robot_report = dir.join("link-robot.json");
    let perception_report = dir.join("link-perception.json");

    let mut robot = cfg.clone();
    robot
        .services
        .retain(|s| !PERCEPTION.contains(&s.name.as_str()));
    robot.supervisor.domain = Some(format!("robot-{pid}"));
    robot.link = Some(LinkSettings {
        out: strings(&ROBOT_OUT),
        inbound: strings(&ROBOT_IN),
        listen: vec![endpoint.clone()],
        connect: vec![],
        discovery_period_ms: 100,
        inject_delay_ms: 0.0,
    });
    let mut link = link_service(robot_file, &robot_report, template);
    link.liveness_timeout_s = 5.0;
    robot.services.insert(0, link);

    let mut perception = cfg.clone();
    perception
        .services
        .retain(|s| PERCEPTION.contains(&s.name.as_str()));
    perception.supervisor.domain = Some(format!("percep-{pid}"));
    perception.link = Some(LinkSettings {
        out: strings(&ROBOT_IN),
        inbound: strings(&ROBOT_OUT),
        listen: vec![],
        connect: vec![endpoint],
        discovery_period_ms: 100,
        inject_delay_ms: 0.0,
    });
    let mut link = link_service(perception_file, &perception_report, template);
    link.liveness_timeout_s = 5.0;
    perception.services.insert(0, link);
    Ok(Split {
        robot,
        perception,
        robot_report,
        perception_report,
    })
}
