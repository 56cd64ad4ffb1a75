//! The `traversability` service: Frame -> Mask.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_types::{
    MaskHeader, PipelineName, Stage, mask_source, monotonic_ns, service_state, topics,
};

use crate::{Segmenter, TraversabilityConfig};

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
}

pub fn load_config(path: &PathBuf) -> Result<TraversabilityConfig> {
    Ok(pixelnav_config::load_section(path, "traversability")?)
}

pub fn run(args: TraversabilityArgs) -> Result<()> {
    let mut cfg = load_config(&args.method)?;
    if let Some(m) = &args.model {
        cfg.model = m.clone();
    }
    let threshold = cfg.threshold;
    let mut seg = Segmenter::new(cfg)?;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, &args.name)?;
    let frames = bus.slice_subscriber(&topics::FRAME)?;
    let masks = bus.slice_publisher(&topics::MASK, 320 * 240)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, &args.name, Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let sources: [&dyn Source; 1] = [&frames];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            if let Some((frame, _)) = frames.latest()? {
                let received = monotonic_ns();
                let h = *frame.user_header();
                let mask = seg.mask(frame.payload(), h.width as usize, h.height as usize)?;
                drop(frame);
                masks.send_copy(
                    MaskHeader {
                        trace: h
                            .trace
                            .derive(Stage::Traversability, received, monotonic_ns()),
                        width: h.width,
                        height: h.height,
                        threshold,
                        source: mask_source::MODEL,
                    },
                    &mask,
                )?;
            }
            heartbeat.beat_if_due(masks.sent())?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, masks.sent())?;
    Ok(())
}
