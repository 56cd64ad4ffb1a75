//! The `localizer` service: global descriptors in (at most `rate_hz`), subgoals out.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Result, bail};
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_graph::Graph;
use pixelnav_types::{
    PipelineName, Stage, Subgoal, localization_state, monotonic_ns, service_state, topics,
};

use crate::{Localizer, LocalizerConfig, State};

#[derive(clap::Args, Debug, Clone)]
pub struct LocalizerArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// The topological graph (from `pixelnav graph build`).
    #[arg(long)]
    pub graph: PathBuf,
    /// Goal node id; default: the last node of the first run.
    #[arg(long)]
    pub goal: Option<usize>,
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
}

pub fn load_config(path: &PathBuf) -> Result<LocalizerConfig> {
    Ok(pixelnav_config::load_section(path, "localizer")?)
}

/// The default goal: the last node of the first taught run.
pub fn default_goal(g: &Graph) -> usize {
    g.nodes.iter().rposition(|n| n.run == 0).unwrap_or(0)
}

pub fn run(args: LocalizerArgs) -> Result<()> {
    let cfg = load_config(&args.method)?;
    let graph = Graph::load(&args.graph)?;
    let goal = args.goal.unwrap_or_else(|| default_goal(&graph));
    let mut loc = Localizer::new(&graph, cfg, goal).map_err(anyhow::Error::msg)?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "localizer")?;
    let globals = bus.slice_subscriber(&topics::GLOBAL_DESCRIPTOR)?;
    let subgoals = bus.publisher(&topics::SUBGOAL)?;
    // Odometry gates far jumps (`jump_reach_m`) and moves the belief (`odometry_sigma_m`);
    // without it neither happens.
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let mut last_odometry: Option<pixelnav_types::Odometry> = None;
    // Frames captured before the robot was last placed by hand show the old place.
    let mut placed_at_ns = 0u64;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "localizer", Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let period_ns = (1e9 / cfg.rate_hz.max(1e-3)) as u64;
    let mut last_capture: Option<u64> = None;
    let sources: [&dyn Source; 1] = [&globals];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            while let Some(o) = odometry.receive()? {
                let o = *o.payload();
                if let Some(prev) = last_odometry {
                    if o.placed != prev.placed {
                        loc.placed();
                        placed_at_ns = o.trace.capture_ns;
                    } else {
                        let (dx, dy) = ((o.x - prev.x) as f64, (o.y - prev.y) as f64);
                        let forward = dx * (prev.theta as f64).cos() + dy * (prev.theta as f64).sin();
                        loc.drove(dx.hypot(dy).copysign(forward));
                    }
                }
                last_odometry = Some(o);
            }
            if let Some((g, _)) = globals.latest()? {
                let h = *g.user_header();
                let due = h.trace.capture_ns >= placed_at_ns
                    && last_capture.is_none_or(|t| h.trace.capture_ns.saturating_sub(t) >= period_ns);
                if due {
                    if h.dim as usize != graph.meta.global_dim {
                        bail!(
                            "global descriptors have {} dimensions, the graph {} was built with {}: \
                             use the same [features] configuration for both",
                            h.dim,
                            args.graph.display(),
                            graph.meta.global_dim
                        );
                    }
                    let received = monotonic_ns();
                    let est = loc.update(g.payload());
                    last_capture = Some(h.trace.capture_ns);
                    let state = match est.state {
                        State::Tracking => localization_state::TRACKING,
                        State::Lost => localization_state::LOST,
                        State::GoalReached => localization_state::GOAL_REACHED,
                    };
                    subgoals.send(Subgoal {
                        trace: h.trace.derive(Stage::Localizer, received, monotonic_ns()),
                        localized_node: est.node as u32,
                        subgoal_node: est.subgoal.map(|s| s as u32).unwrap_or(u32::MAX),
                        goal_node: goal as u32,
                        path_nodes: est.path_nodes.min(u32::MAX as usize) as u32,
                        confidence: est.confidence as f32,
                        state,
                        goal_reached: est.state == State::GoalReached,
                        _reserved: [0; 7],
                    })?;
                }
            }
            heartbeat.beat_if_due(subgoals.sent())?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, subgoals.sent())?;
    Ok(())
}
