//! The `subgoal` service: wiring. On every frame's features, [`SubgoalStage::select`] with the
//! newest mask, subgoal and odometry, published as the subgoal pixel.

use std::path::PathBuf;

use anyhow::Result;
use pixelnav_bus::{Flow, Node, Publisher, Source, Subscriber, Task, Wake};
use pixelnav_config::RobotConfig;
use pixelnav_graph::{Graph, file::GraphMeta};
use pixelnav_types::{
    FeaturePoint, FeaturesHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, Stage,
    Subgoal, SubgoalPixel, monotonic_ns, topics,
};

use crate::{FeatureBuffers, SubgoalError, SubgoalStage, load_config};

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

struct Wiring<'a> {
    features: &'a Subscriber<FeaturesHeader, [FeaturePoint]>,
    masks: &'a Subscriber<MaskHeader, [u8]>,
    subgoals: &'a Subscriber<(), Subgoal>,
    odometry: Subscriber<(), Odometry>,
    pixels: Publisher<(), SubgoalPixel>,
    /// For viewers: the matches behind each pixel.
    matches: Publisher<MatchesHeader, [KeypointMatch]>,
    stage: SubgoalStage<Graph>,
    buffers: FeatureBuffers,
    /// Descriptor length and extractor the graph was built with.
    graph: GraphMeta,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, _: Wake) -> Result<Flow> {
        while let Some(s) = self.subgoals.receive()? {
            self.stage.on_subgoal(*s.payload());
        }
        while let Some(o) = self.odometry.receive()? {
            self.stage.on_odometry(*o.payload());
        }
        if let Some((m, _)) = self.masks.latest()? {
            let h = m.user_header();
            self.stage.on_mask(h.width, h.height, m.payload())?;
        }
        let Some((f, _)) = self.features.latest()? else {
            return Ok(Flow::Continue);
        };
        let received = monotonic_ns();
        let fh = *f.user_header();
        self.graph
            .check_extractor(fh.extractor)
            .map_err(SubgoalError::from)?;
        if fh.descriptor_dim as usize != self.graph.descriptor_dim {
            return Err(SubgoalError::DescriptorDimensions {
                got: fh.descriptor_dim as usize,
                graph: self.graph.descriptor_dim,
            }
            .into());
        }
        let frame = self.buffers.frame(&fh, f.payload());
        let mut out = self.stage.select(&frame).message;
        out.trace = fh.trace.derive(Stage::Subgoal, received, monotonic_ns());
        self.pixels.send(out)?;
        if let Some((header, matches)) = self.stage.matches(&out) {
            self.matches.send_copy(header, matches)?;
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.pixels.sent()
    }
}

pub fn run(args: SubgoalArgs) -> Result<()> {
    let cfg = load_config(&args.method)?;
    let robot = RobotConfig::load(&args.robot)?;
    let graph = Graph::load(&args.graph).map_err(SubgoalError::from)?;
    if !graph.has_features() {
        return Err(SubgoalError::NoNodeFeatures(args.graph.clone()).into());
    }
    let meta = graph.meta.clone();
    let stage = SubgoalStage::new(cfg.for_robot(&robot), graph, robot.camera);
    let node = Node::open(&args.pipeline, "subgoal")?;
    let bus = node.bus();
    let (features, masks) = (
        bus.slice_subscriber(&topics::FEATURES)?,
        bus.slice_subscriber(&topics::MASK)?,
    );
    let subgoals = bus.subscriber(&topics::SUBGOAL)?;
    let mut wiring = Wiring {
        features: &features,
        masks: &masks,
        subgoals: &subgoals,
        odometry: bus.subscriber(&topics::ODOMETRY)?,
        pixels: bus.publisher(&topics::SUBGOAL_PIXEL)?,
        matches: bus.slice_publisher(&topics::MATCHES, 1024)?,
        stage,
        buffers: FeatureBuffers::default(),
        graph: meta,
    };
    let sources: [&dyn Source; 3] = [&features, &masks, &subgoals];
    node.serve(&sources, &mut wiring)
}
