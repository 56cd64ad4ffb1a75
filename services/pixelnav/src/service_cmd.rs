//! `pixelnav service <name> ...`: runs one pipeline service in this process. The supervisor starts
//! each service this way, one process per service.

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum ServiceCommand {
    /// Camera and base of a simulated robot.
    Sim(pixelnav_sim::service::SimArgs),
    /// A real camera (V4L2) or a replay of recorded frames -> frame.
    Camera(pixelnav_camera_driver::service::CameraArgs),
    /// Frame -> traversability mask.
    Traversability(pixelnav_traversability::service::TraversabilityArgs),
    /// Frame -> keypoints, descriptors, global descriptor.
    Features(pixelnav_features::service::FeaturesArgs),
    /// Global descriptor -> graph node, path, subgoal node.
    Localizer(pixelnav_localizer::service::LocalizerArgs),
    /// Features + mask + subgoal node -> subgoal pixel.
    Subgoal(pixelnav_subgoal::service::SubgoalArgs),
    /// Mask + subgoal pixel -> velocity command (MPPI).
    Controller(pixelnav_controller::service::ControllerArgs),
    /// The blind baseline: odometry -> command along the taught trajectory.
    TeachRepeat(pixelnav_teach_repeat::TeachRepeatArgs),
    /// Command -> motors: UDP/serial velocity sink or AgileX over SocketCAN, with the watchdog.
    Base(pixelnav_base::service::BaseArgs),
    /// Frames, commands, subgoals, odometry and traces to a session folder.
    Recorder(pixelnav_recorder::RecorderArgs),
    /// Latency, rates, drops and restarts from the traces of every topic.
    Monitor(pixelnav_monitor::service::MonitorArgs),
    /// This host's end of a pipeline split across hosts: the topics of the file's [link] over
    /// zenoh (needs the `link` feature).
    Link(pixelnav_link::LinkArgs),
}

pub fn run(cmd: ServiceCommand) -> Result<()> {
    match cmd {
        ServiceCommand::Sim(a) => pixelnav_sim::service::run(a),
        ServiceCommand::Camera(a) => pixelnav_camera_driver::service::run(a),
        ServiceCommand::Traversability(a) => pixelnav_traversability::service::run(a),
        ServiceCommand::Features(a) => pixelnav_features::service::run(a),
        ServiceCommand::Localizer(a) => pixelnav_localizer::service::run(a),
        ServiceCommand::Subgoal(a) => pixelnav_subgoal::service::run(a),
        ServiceCommand::Controller(a) => pixelnav_controller::service::run(a),
        ServiceCommand::TeachRepeat(a) => pixelnav_teach_repeat::run(a),
        ServiceCommand::Base(a) => pixelnav_base::service::run(a),
        ServiceCommand::Recorder(a) => pixelnav_recorder::run(a),
        ServiceCommand::Monitor(a) => pixelnav_monitor::service::run(a),
        ServiceCommand::Link(a) => pixelnav_link::run(a),
    }
}
