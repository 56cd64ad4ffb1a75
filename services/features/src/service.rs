//! The `features` service: every frame -> keypoints with descriptors, and a global descriptor.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_types::{
    DESCRIPTOR_SLOT, FeaturePoint, FeaturesHeader, GlobalDescriptorHeader, PipelineName, Stage,
    monotonic_ns, service_state, topics,
};

use crate::{Extractor, FeaturesConfig};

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

pub fn load_config(path: &PathBuf) -> Result<FeaturesConfig> {
    Ok(pixelnav_config::load_section(path, "features")?)
}

pub fn run(args: FeaturesArgs) -> Result<()> {
    let cfg = load_config(&args.method)?;
    let mut extractor = Extractor::new(cfg)?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, &args.name)?;
    let frames = bus.slice_subscriber(&topics::FRAME)?;
    let features = bus.slice_publisher(&topics::FEATURES, 512)?;
    let globals = bus.slice_publisher(&topics::GLOBAL_DESCRIPTOR, 512)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, &args.name, Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let sources: [&dyn Source; 1] = [&frames];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            if let Some((frame, _)) = frames.latest()? {
                let received = monotonic_ns();
                let h = *frame.user_header();
                let f = extractor.extract(frame.payload(), h.width as usize, h.height as usize)?;
                drop(frame);
                let dim = f.dim.min(DESCRIPTOR_SLOT);
                let published = monotonic_ns();
                let trace = h.trace.derive(Stage::Features, received, published);
                features.send_with(f.keypoints.len(), |pts: &mut [FeaturePoint]| {
                    for (i, (p, k)) in pts.iter_mut().zip(&f.keypoints).enumerate() {
                        p.x = k.x;
                        p.y = k.y;
                        p.score = k.score;
                        p.descriptor[..dim].copy_from_slice(&f.descriptor(i)[..dim]);
                    }
                    FeaturesHeader {
                        trace,
                        image_width: f.width,
                        image_height: f.height,
                        descriptor_dim: dim as u32,
                        _reserved: 0,
                    }
                })?;
                globals.send_copy(
                    GlobalDescriptorHeader {
                        trace,
                        dim: f.global.len() as u32,
                        _reserved: 0,
                    },
                    &f.global,
                )?;
            }
            heartbeat.beat_if_due(features.sent())?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, features.sent())?;
    Ok(())
}
