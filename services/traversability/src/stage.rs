//! The traversability stage without its transport: one frame in, one mask out.

use pixelnav_camera::GroundCamera;
use pixelnav_inference::InferenceError;
use pixelnav_types::{FrameHeader, MaskHeader, Stage, mask_source, monotonic_ns};

use crate::{Estimator, TraversabilityConfig};

pub struct TraversabilityStage {
    estimator: Estimator,
}

impl TraversabilityStage {
    /// The stage for frames of `camera` (the robot file's; `None`: a level pinhole camera).
    pub fn new(
        cfg: TraversabilityConfig,
        camera: Option<GroundCamera>,
    ) -> Result<TraversabilityStage, InferenceError> {
        let mut estimator = Estimator::new(cfg)?;
        if let Some(camera) = camera {
            estimator = estimator.with_camera(camera);
        }
        Ok(TraversabilityStage { estimator })
    }

    /// The mask of the RGB8 frame `rgb` described by `header`, received at `received_ns`, with
    /// the header of the `mask` message.
    pub fn on_frame(
        &mut self,
        header: &FrameHeader,
        rgb: &[u8],
        received_ns: u64,
    ) -> Result<(MaskHeader, Vec<u8>), InferenceError> {
        let (width, height) = (header.width, header.height);
        let mask = self.estimator.mask(rgb, width as usize, height as usize)?;
        let mask_header = MaskHeader {
            trace: header
                .trace
                .derive(Stage::Traversability, received_ns, monotonic_ns()),
            width,
            height,
            threshold: self.estimator.threshold(),
            source: mask_source::MODEL,
        };
        Ok((mask_header, mask))
    }
}
