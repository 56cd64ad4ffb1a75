//! The `features` service: every frame -> keypoints with descriptors, and a global descriptor.

use std::path::PathBuf;

use anyhow::Result;
use pixelnav_bus::{Flow, Node, Publisher, Source, Subscriber, Task, Wake};
use pixelnav_types::{
    FeaturePoint, FeaturesHeader, FrameHeader, GlobalDescriptorHeader, monotonic_ns, topics,
};

use crate::{FeaturesConfig, FeaturesStage};

#[derive(clap::Args, Debug, Clone)]
pub struct FeaturesArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// Method parameters (the [features] section is read).
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
    #[arg(long, default_value = "features")]
    pub name: String,
}

struct Wiring<'a> {
    frames: &'a Subscriber<FrameHeader, [u8]>,
    features: Publisher<FeaturesHeader, [FeaturePoint]>,
    globals: Publisher<GlobalDescriptorHeader, [f32]>,
    stage: FeaturesStage,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, _: Wake) -> Result<Flow> {
        if let Some((frame, _)) = self.frames.latest()? {
            let received = monotonic_ns();
            let out = self
                .stage
                .on_frame(frame.user_header(), frame.payload(), received)?;
            drop(frame);
            self.features
                .send_with(out.features.keypoints.len(), |pts| out.fill_features(pts))?;
            self.globals
                .send_copy(out.global_header(), &out.features.global)?;
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.features.sent()
    }
}

pub fn run(args: FeaturesArgs) -> Result<()> {
    let stage = FeaturesStage::new(pixelnav_config::load_validated::<FeaturesConfig>(
        &args.method,
    )?)?;
    let node = Node::open(&args.pipeline, &args.name)?;
    let frames = node.bus().slice_subscriber(&topics::FRAME)?;
    let mut wiring = Wiring {
        frames: &frames,
        features: node.bus().slice_publisher(&topics::FEATURES, 512)?,
        globals: node
            .bus()
            .slice_publisher(&topics::GLOBAL_DESCRIPTOR, 512)?,
        stage,
    };
    let sources: [&dyn Source; 1] = [&frames];
    node.serve(&sources, &mut wiring)
}
