//! The `sim` service: stands in for camera and base. Each step it renders the camera frame,
//! publishes it with its trace exactly as a camera driver would, publishes the ground truth
//! (traversability mask, pose, contacts) and odometry, then executes the freshest command for one
//! control period ([`crate::simulation`]). Without a fresh command the base stops (the watchdog);
//! which command a step gets is [`crate::lockstep`]'s.

use std::path::PathBuf;

use anyhow::{Context, Result};
use pixelnav_bus::Node;
use pixelnav_config::RobotConfig;
use pixelnav_types::monotonic_ns;

use crate::episode::Outcome;
use crate::executed::ExecutedLog;
use crate::lockstep::{CommandWait, Waiting};
use crate::publish::{SimPorts, WaitingStep};
pub use crate::settings::{SimSettings, load_settings, start_pose};
use crate::simulation::Simulation;
use crate::teach::write_atomically;
use crate::world::World;

#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// World file (TOML).
    #[arg(long)]
    pub world: PathBuf,
    /// Name of one of the world's perturbations to add ("none" for none).
    #[arg(long)]
    pub perturbation: Option<String>,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Simulator settings (TOML with [sim] and [episode] tables).
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// Score the run as an evaluation episode, write the result here and exit when it ends.
    #[arg(long)]
    pub episode_out: Option<PathBuf>,
    /// Overrides [sim].seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Record every command the base executes, with its age and validity (CSV).
    #[arg(long)]
    pub executed_out: Option<PathBuf>,
}

pub fn run(args: SimArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let (mut settings, episode_cfg) = load_settings(args.settings.as_ref())?;
    settings.seed = args.seed.unwrap_or(settings.seed);
    let mut world = World::load(&args.world)?;
    let perturbation = args.perturbation.clone().filter(|p| p != "none");
    if let Some(p) = &perturbation {
        world = world.with_perturbation(p).map_err(anyhow::Error::msg)?;
    }
    let k = robot.camera.intrinsics;
    let mut node = Node::open(&args.pipeline, "sim")?;
    let pixels = k.width as usize * k.height as usize;
    let mut ports = SimPorts::open(node.bus(), pixels, settings.truth_as_mask)?;
    node.ready()?;
    let scored = args.episode_out.is_some();
    let cfg = settings.clone();
    let mut sim = Simulation::new(world, perturbation, robot, cfg, episode_cfg, scored)?;
    if scored {
        ports.watch_beliefs(node.bus())?;
    }
    let mut wait = CommandWait::new(&settings, robot.control_period_s, robot.command_timeout());
    let mut executed = args
        .executed_out
        .as_deref()
        .map(|p| ExecutedLog::create(p, robot.command_timeout().as_nanos() as u64))
        .transpose()?;
    let mut frame_id = 0u64;
    let outcome = 'run: loop {
        let headers = sim.render(frame_id);
        ports.publish(&sim, headers, wait.watchdog_stopped())?;
        let (node, ports) = (&mut node, &ports);
        let mut step = WaitingStep {
            node,
            ports,
            sim: &sim,
            headers,
        };
        let commands = &ports.commands;
        let Some(command) = wait.command_for(frame_id, commands, &args.pipeline, &mut step)? else {
            break 'run Outcome::Aborted;
        };
        step.beat()?;
        if let Some(log) = executed.as_mut() {
            log.record(monotonic_ns(), frame_id, command.as_ref())?;
        }
        ports.drain_beliefs(&mut sim)?;
        if let Some(outcome) = sim.step(command) {
            break 'run outcome;
        }
        frame_id += 1;
    };
    if let (Some(result), Some(path)) = (sim.finish(outcome), args.episode_out.as_ref()) {
        let json = serde_json::to_vec_pretty(&result)?;
        write_atomically(path, &json).with_context(|| format!("write {}", path.display()))?;
        eprintln!(
            "sim: episode ended: {:?} after {:.1} s, {} collisions, {} freezes",
            result.outcome,
            result.time_s,
            result.direct_collisions + result.indirect_collisions,
            result.freezes
        );
    }
    node.stopping(ports.frames_sent())?;
    Ok(())
}
