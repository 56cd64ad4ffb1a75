//! The features stage without its transport: one frame in, keypoints with descriptors and a
//! global descriptor out, with the frame's trace carried on.

use pixelnav_inference::InferenceError;
use pixelnav_types::{
    DESCRIPTOR_SLOT, FeaturePoint, FeaturesHeader, FrameHeader, GlobalDescriptorHeader, Stage,
    Trace, monotonic_ns,
};

use crate::{Extractor, FeaturesConfig, FrameFeatures};

pub struct FeaturesStage {
    extractor: Extractor,
}

/// What the stage publishes for one frame: the `features` and `global_descriptor` messages.
pub struct FeaturesOutput {
    pub trace: Trace,
    /// [`Extractor::fingerprint`].
    pub extractor: u32,
    pub features: FrameFeatures,
    /// Descriptor length sent, at most [`DESCRIPTOR_SLOT`].
    pub dim: usize,
}

impl FeaturesStage {
    pub fn new(cfg: FeaturesConfig) -> Result<FeaturesStage, InferenceError> {
        Ok(FeaturesStage {
            extractor: Extractor::new(cfg)?,
        })
    }

    /// Features of the RGB8 frame `rgb` described by `header`, received at `received_ns`.
    pub fn on_frame(
        &mut self,
        header: &FrameHeader,
        rgb: &[u8],
        received_ns: u64,
    ) -> Result<FeaturesOutput, InferenceError> {
        let features =
            self.extractor
                .extract(rgb, header.width as usize, header.height as usize)?;
        let dim = features.dim.min(DESCRIPTOR_SLOT);
        let trace = header
            .trace
            .derive(Stage::Features, received_ns, monotonic_ns());
        Ok(FeaturesOutput {
            trace,
            extractor: self.extractor.fingerprint(),
            features,
            dim,
        })
    }
}

impl FeaturesOutput {
    /// Writes the keypoints into the `features` payload; returns its header.
    pub fn fill_features(&self, points: &mut [FeaturePoint]) -> FeaturesHeader {
        let f = &self.features;
        for (i, (p, k)) in points.iter_mut().zip(&f.keypoints).enumerate() {
            p.x = k.x;
            p.y = k.y;
            p.score = k.score;
            p.descriptor[..self.dim].copy_from_slice(&f.descriptor(i)[..self.dim]);
        }
        FeaturesHeader {
            trace: self.trace,
            image_width: f.width,
            image_height: f.height,
            descriptor_dim: self.dim as u32,
            extractor: self.extractor,
            keypoint_scale: f.keypoint_scale,
        }
    }

    pub fn global_header(&self) -> GlobalDescriptorHeader {
        GlobalDescriptorHeader {
            trace: self.trace,
            dim: self.features.global.len() as u32,
            extractor: self.extractor,
        }
    }
}
