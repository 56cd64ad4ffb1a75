//! Topic names and their delivery rules. A topic is a contract, not an address: any process that
//! publishes the right type under the right name serves it.

use std::marker::PhantomData;

use crate::messages::*;

/// A named, typed channel: `H` is the user header (`()` for fixed messages), `P` the payload
/// (`[u8]`, `[FeaturePoint]`, ... for slices, or the message struct itself).
pub struct Topic<H, P: ?Sized> {
    pub name: &'static str,
    /// Camera-rate data: a slow consumer gets the newest sample and never blocks the producer.
    pub latest_wins: bool,
    /// Samples each subscriber may hold queued before the oldest is overwritten.
    pub buffer: usize,
    pub max_subscribers: usize,
    pub max_publishers: usize,
    _header: PhantomData<H>,
    _payload: PhantomData<P>,
}

impl<H, P: ?Sized> Topic<H, P> {
    pub const fn new(name: &'static str, buffer: usize) -> Topic<H, P> {
        Topic {
            name,
            latest_wins: true,
            buffer,
            max_subscribers: 8,
            // Two for make-before-break swaps, two more for a ground-truth source beside a model.
            max_publishers: 4,
            _header: PhantomData,
            _payload: PhantomData,
        }
    }
}

pub const FRAME: Topic<FrameHeader, [u8]> = Topic::new("frame", 4);
pub const MASK: Topic<MaskHeader, [u8]> = Topic::new("mask", 2);
/// The simulator's ground-truth traversability, for training, evaluation and the upper-bound run.
pub const MASK_TRUTH: Topic<MaskHeader, [u8]> = Topic::new("mask_truth", 2);
pub const FEATURES: Topic<FeaturesHeader, [FeaturePoint]> = Topic::new("features", 2);
pub const GLOBAL_DESCRIPTOR: Topic<GlobalDescriptorHeader, [f32]> =
    Topic::new("global_descriptor", 2);
pub const SUBGOAL: Topic<(), Subgoal> = Topic::new("subgoal", 4);
pub const SUBGOAL_PIXEL: Topic<(), SubgoalPixel> = Topic::new("subgoal_pixel", 4);
pub const COMMAND: Topic<(), Command> = Topic::new("command", 4);
/// For viewers and recordings: the matches behind each subgoal pixel, the rollouts behind each
/// command. No stage reads them.
pub const MATCHES: Topic<MatchesHeader, [KeypointMatch]> = Topic::new("matches", 2);
pub const ROLLOUTS: Topic<RolloutsHeader, [RolloutPoint]> = Topic::new("rollouts", 2);
pub const HEARTBEAT: Topic<(), Heartbeat> = Topic {
    max_publishers: 32,
    ..Topic::new("heartbeat", 64)
};
/// What each host's link tells the other hosts (JSON of `pixelnav_link::HostReport`: the host,
/// its supervisor's services, the link's counts and hops), twice a second. Every link carries it
/// both ways, unasked.
pub const HOST: Topic<(), [u8]> = Topic::new("host", 8);
pub const ODOMETRY: Topic<(), Odometry> = Topic::new("odometry", 4);
pub const SIM_TRUTH: Topic<(), SimTruth> = Topic::new("sim_truth", 16);

/// Every topic that carries the pipeline's data (all but the heartbeats, which belong to one host's
/// supervisor): what a link between hosts may carry.
pub const DATA_TOPICS: [&str; 12] = [
    FRAME.name,
    MASK.name,
    MASK_TRUTH.name,
    FEATURES.name,
    GLOBAL_DESCRIPTOR.name,
    SUBGOAL.name,
    SUBGOAL_PIXEL.name,
    COMMAND.name,
    MATCHES.name,
    ROLLOUTS.name,
    ODOMETRY.name,
    SIM_TRUTH.name,
];

/// Whether `name` is 1 to `max_len` characters of A-Z a-z 0-9 _ - (a name that goes into file and
/// service names as it is).
pub fn is_plain_name(name: &str, max_len: usize) -> bool {
    !name.is_empty()
        && name.len() <= max_len
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// The name that keeps two pipelines on one host apart: every service name starts with it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct PipelineName(String);

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PipelineNameError(pub String);

impl std::fmt::Display for PipelineNameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "pipeline name {:?} is invalid: use 1 to 32 characters of A-Z a-z 0-9 _ -",
            self.0
        )
    }
}

impl std::error::Error for PipelineNameError {}

impl PipelineName {
    pub fn new(name: &str) -> Result<PipelineName, PipelineNameError> {
        if is_plain_name(name, 32) {
            Ok(PipelineName(name.to_string()))
        } else {
            Err(PipelineNameError(name.to_string()))
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 service name of `topic` in this pipeline.
    pub fn service_name(&self, topic: &str) -> String {
        format!("pixelnav/{}/{}", self.0, topic)
    }
}

impl std::fmt::Display for PipelineName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pipeline_names_are_validated_and_namespace_services() {
        let p = PipelineName::new("robot-1").unwrap();
        assert_eq!(p.service_name("frame"), "pixelnav/robot-1/frame");
        assert!(PipelineName::new("").is_err());
        assert!(PipelineName::new("a/b").is_err());
        assert!(PipelineName::new(&"x".repeat(33)).is_err());
    }
}
