//! The `subgoal` service: wiring. On every frame's features, [`SubgoalStage::select`] with the
//! newest mask, subgoal and odometry, published as the subgoal pixel.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_config::RobotConfig;
use pixelnav_graph::Graph;
use pixelnav_types::{PipelineName, Stage, monotonic_ns, service_state, topics};

use crate::{Features, Frame, SubgoalError, SubgoalStage, load_config};

#[derive(clap::Args, Debug, Clone)]
pub struct SubgoalArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long)]
    pub graph: PathBuf,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
}

pub fn run(args: SubgoalArgs) -> Result<()> {
    let cfg = load_config(&args.method)?;
    let robot = RobotConfig::load(&args.robot)?;
    let graph = Graph::load(&args.graph).map_err(SubgoalError::from)?;
    if !graph.has_features() {
        return Err(SubgoalError::NoNodeFeatures(args.graph.clone()).into());
    }
    let mut stage = SubgoalStage::new(cfg.for_robot(&robot), graph, robot.camera);
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "subgoal")?;
    let features = bus.slice_subscriber(&topics::FEATURES)?;
    let masks = bus.slice_subscriber(&topics::MASK)?;
    let subgoals = bus.subscriber(&topics::SUBGOAL)?;
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let pixels = bus.publisher(&topics::SUBGOAL_PIXEL)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "subgoal", Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let (mut points, mut descriptors) = (Vec::new(), Vec::new());
    let sources: [&dyn Source; 3] = [&features, &masks, &subgoals];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            while let Some(s) = subgoals.receive()? {
                stage.on_subgoal(*s.payload());
            }
            while let Some(o) = odometry.receive()? {
                stage.on_odometry(*o.payload());
            }
            if let Some((m, _)) = masks.latest()? {
                let h = m.user_header();
                stage.on_mask(h.width, h.height, m.payload())?;
            }
            let Some((f, _)) = features.latest()? else {
                heartbeat.beat_if_due(pixels.sent())?;
                return Ok(Flow::Continue);
            };
            let received = monotonic_ns();
            let fh = *f.user_header();
            let dim = fh.descriptor_dim as usize;
            points.clear();
            points.extend(f.payload().iter().map(|p| (p.x as f64, p.y as f64)));
            descriptors.clear();
            descriptors.extend(
                f.payload()
                    .iter()
                    .flat_map(|p| p.descriptor[..dim].iter().copied()),
            );
            let frame = Frame {
                features: Features {
                    points: &points,
                    descriptors: &descriptors,
                    dim,
                },
                width: fh.image_width,
                height: fh.image_height,
                capture_ns: fh.trace.capture_ns,
            };
            let mut out = stage.select(&frame).message;
            out.trace = fh.trace.derive(Stage::Subgoal, received, monotonic_ns());
            pixels.send(out)?;
            heartbeat.beat_if_due(pixels.sent())?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, pixels.sent())?;
    Ok(())
}
