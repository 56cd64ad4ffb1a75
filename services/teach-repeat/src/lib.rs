//! Blind teach-and-repeat, the baseline that overfits the expert path: the taught trajectory
//! (wheel odometry of the teach run, relative to its start) is followed on the repeat run's own
//! odometry with pure pursuit. It sees nothing, so it drives into whatever was not there when it
//! was taught, and drifts with the odometry.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_config::RobotConfig;
use pixelnav_geometry::{Pose, Route, Vec2, pure_pursuit};
use pixelnav_graph::tum::{self, GroundPlane};
use pixelnav_types::{Command, PipelineName, Stage, monotonic_ns, service_state, topics};

#[derive(clap::Args, Debug, Clone)]
pub struct TeachRepeatArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// The taught trajectory (TUM, camera convention as `pixelnav sim teach` writes odometry.tum).
    #[arg(long)]
    pub path: PathBuf,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Pure-pursuit look-ahead, metres.
    #[arg(long, default_value_t = 0.6)]
    pub lookahead: f64,
    /// Driving speed, m/s.
    #[arg(long, default_value_t = 0.4)]
    pub speed: f64,
}

/// The taught path on the ground, relative to its start.
pub fn load_path(path: &Path) -> Result<Route> {
    let poses = tum::read(path)?;
    let mut pts: Vec<Vec2> = Vec::new();
    for p in poses {
        let [x, y] = GroundPlane::Xz.project(p.position);
        let q = Vec2::new(x, y);
        if pts.last().is_none_or(|l| l.minus(q).norm() > 1e-6) {
            pts.push(q);
        }
    }
    if pts.len() < 2 {
        anyhow::bail!("{}: the taught trajectory does not move", path.display());
    }
    Ok(Route::new(pts, 0.2))
}

pub fn run(args: TeachRepeatArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let route = load_path(&args.path)?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "teach-repeat")?;
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let commands = bus.publisher(&topics::COMMAND)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "teach-repeat", Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let timeout = robot.command_timeout().as_nanos() as u64;
    let sources: [&dyn Source; 1] = [&odometry];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            if let Some((o, _)) = odometry.latest()? {
                let received = monotonic_ns();
                let o = *o.payload();
                let pose = Pose::new(o.x as f64, o.y as f64, o.theta as f64);
                let done = route.project(pose.position()).s >= route.length() - 0.05;
                let (v, w) = if done {
                    (0.0, 0.0)
                } else {
                    pure_pursuit(
                        &route,
                        pose,
                        args.lookahead,
                        args.speed.min(robot.limits.v_max),
                        robot.limits.w_max,
                    )
                };
                let now = monotonic_ns();
                commands.send(Command {
                    trace: o.trace.derive(Stage::Controller, received, now),
                    v: v as f32,
                    w: w as f32,
                    issued_ns: now,
                    deadline_ns: now + timeout,
                    idle: done,
                    goal_reached: done,
                    _reserved: [0; 6],
                })?;
            }
            heartbeat.beat_if_due(commands.sent())?;
            Ok(Flow::Continue)
        })?;
    Ok(())
}
