//! The `traversability` service: Frame -> Mask.

use std::path::PathBuf;

use anyhow::Result;
use pixelnav_bus::{Flow, Node, Publisher, Source, Subscriber, Task, Wake};
use pixelnav_types::{FrameHeader, MaskHeader, monotonic_ns, topics};

use crate::{TraversabilityConfig, TraversabilityStage};

#[derive(clap::Args, Debug, Clone)]
pub struct TraversabilityArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
    /// Name in heartbeats (a replacement during a swap runs under another name).
    #[arg(long, default_value = "traversability")]
    pub name: String,
    /// Overrides [traversability].model (to swap in another model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The taught graph: modes `learned` and `fused` use the head stored beside it when
    /// [traversability].learned_model is not set.
    #[arg(long)]
    pub graph: Option<PathBuf>,
    /// The robot file: its camera's tilt gives the network its level view
    /// ([traversability].level_camera). Without it the frames count as a level camera's.
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

struct Wiring<'a> {
    frames: &'a Subscriber<FrameHeader, [u8]>,
    masks: Publisher<MaskHeader, [u8]>,
    stage: TraversabilityStage,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, _: Wake) -> Result<Flow> {
        if let Some((frame, _)) = self.frames.latest()? {
            let received = monotonic_ns();
            let (header, mask) =
                self.stage
                    .on_frame(frame.user_header(), frame.payload(), received)?;
            drop(frame);
            self.masks.send_copy(header, &mask)?;
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.masks.sent()
    }
}

pub fn run(args: TraversabilityArgs) -> Result<()> {
    let mut cfg = pixelnav_config::load_validated::<TraversabilityConfig>(&args.method)?;
    if let Some(m) = &args.model {
        cfg.model = m.clone();
    }
    cfg.learned_model = cfg.head_for(args.graph.as_deref());
    let camera = match &args.robot {
        Some(robot) => Some(pixelnav_config::RobotConfig::load(robot)?.camera),
        None => None,
    };
    let stage = TraversabilityStage::new(cfg, camera)?;
    let node = Node::open(&args.pipeline, &args.name)?;
    let frames = node.bus().slice_subscriber(&topics::FRAME)?;
    let mut wiring = Wiring {
        frames: &frames,
        masks: node.bus().slice_publisher(&topics::MASK, 320 * 240)?,
        stage,
    };
    let sources: [&dyn Source; 1] = [&frames];
    node.serve(&sources, &mut wiring)
}
