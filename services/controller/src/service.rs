//! The `controller` service: on every traversability mask, plan with the freshest subgoal pixel
//! and publish a velocity command with a deadline.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_config::RobotConfig;
use pixelnav_types::{
    Command, PipelineName, Stage, SubgoalPixel, monotonic_ns, service_state, topics,
};

use crate::{ControllerConfig, PlanInput, Planner};

#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Method parameters (the [controller] section is read).
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
    /// Name reported in heartbeats (so that a second controller can be told apart).
    #[arg(long, default_value = "controller")]
    pub name: String,
}

pub fn load_config(path: &PathBuf) -> Result<ControllerConfig> {
    Ok(pixelnav_config::load_section(path, "controller")?)
}

pub fn run(args: ControllerArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let cfg = load_config(&args.method)?;
    let mut planner = Planner::new(cfg, robot.camera, robot.limits).map_err(anyhow::Error::msg)?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, &args.name)?;
    let masks = bus.slice_subscriber(&topics::MASK)?;
    let subgoals = bus.subscriber(&topics::SUBGOAL_PIXEL)?;
    // Only to learn that the robot was placed by hand; the controller does not wait for it.
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let mut placed = 0u32;
    let commands = bus.publisher(&topics::COMMAND)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, &args.name, Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;

    let timeout_ns = robot.command_timeout().as_nanos() as u64;
    let max_age_ns = (cfg.behaviour.subgoal_max_age_s * 1e9) as u64;
    let mut last_subgoal: Option<SubgoalPixel> = None;
    let (mut v0, mut w0) = (0.0f32, 0.0f32);
    let sources: [&dyn Source; 2] = [&masks, &subgoals];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_wake| -> Result<Flow> {
            while let Some(s) = subgoals.receive()? {
                last_subgoal = Some(*s.payload());
            }
            while let Some(o) = odometry.receive()? {
                if o.payload().placed != placed {
                    placed = o.payload().placed;
                    planner.placed();
                    (v0, w0) = (0.0, 0.0);
                }
            }
            if let Some((mask, _skipped)) = masks.latest()? {
                let received = monotonic_ns();
                let h = *mask.user_header();
                let fresh = last_subgoal.filter(|s| {
                    s.valid
                        && !s.goal_reached
                        && h.trace.capture_ns.saturating_sub(s.trace.capture_ns) <= max_age_ns
                });
                let goal_reached = last_subgoal.is_some_and(|s| s.goal_reached);
                let plan = planner.plan(&PlanInput {
                    mask: mask.payload(),
                    width: h.width as usize,
                    height: h.height as usize,
                    subgoal_px: fresh.map(|s| (s.u, s.v)),
                    v0,
                    w0,
                    seed: h.trace.frame_id,
                });
                let (v, w) = if goal_reached {
                    (0.0, 0.0)
                } else {
                    (plan.v, plan.w)
                };
                let now = monotonic_ns();
                commands.send(Command {
                    trace: h.trace.derive(Stage::Controller, received, now),
                    v,
                    w,
                    issued_ns: now,
                    deadline_ns: now + timeout_ns,
                    idle: plan.idle || goal_reached,
                    goal_reached,
                    _reserved: [0; 6],
                })?;
                (v0, w0) = (v, w);
                planner.advance(robot.control_period_s, v, w);
            }
            heartbeat.beat_if_due(commands.sent())?;
            Ok(Flow::Continue)
        })?;
    // Leave the base stopped: a last zero command, with the pipeline's deadline.
    let now = monotonic_ns();
    commands.send(Command {
        issued_ns: now,
        deadline_ns: now + timeout_ns,
        idle: true,
        ..Command::default()
    })?;
    heartbeat.beat(service_state::STOPPING, commands.sent())?;
    Ok(())
}
