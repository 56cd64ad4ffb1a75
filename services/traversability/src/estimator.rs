//! The mask the stage publishes, by `[traversability] mode`: the paper's network, the head learned
//! from the teach run, or both fused.

use std::path::Path;

use pixelnav_camera::GroundCamera;
use pixelnav_camera::level::LevelView;
use pixelnav_inference::InferenceError;

use crate::learned::{DenseFeatures, LearnedModel};
use crate::{Mode, Segmenter, TraversabilityConfig, binary_mask};

/// The learned head with the extractor it reads.
pub struct LearnedSegmenter {
    pub features: DenseFeatures,
    pub model: LearnedModel,
}

impl LearnedSegmenter {
    /// Loads the head and its extractor; refuses a head learned with another extractor.
    pub fn new(cfg: &TraversabilityConfig, model_path: &Path) -> Result<Self, InferenceError> {
        let model = LearnedModel::load(model_path)?;
        let features = DenseFeatures::new(&cfg.features_model, &cfg.inference)?;
        features.check(&model, model_path)?;
        Ok(LearnedSegmenter { features, model })
    }

    /// Probability of traversable for every pixel of an RGB8 frame.
    pub fn probability(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<Vec<f32>, InferenceError> {
        let cells = self.features.cells(rgb, w, h)?;
        Ok(self.model.probability_map(&cells, w, h))
    }
}

pub struct Estimator {
    mode: Mode,
    network: Option<Segmenter>,
    learned: Option<LearnedSegmenter>,
    cfg: TraversabilityConfig,
    /// The camera whose images come in, where it needs a level view (`level_camera`); `None`:
    /// the network sees the frames as they are.
    camera: Option<GroundCamera>,
    /// The level view for the last frame size, and its RGB buffer.
    level: Option<LevelView>,
    level_rgb: Vec<u8>,
}

impl Estimator {
    pub fn new(cfg: TraversabilityConfig) -> Result<Estimator, InferenceError> {
        let network = match cfg.mode {
            Mode::Network | Mode::Fused => Some(Segmenter::new(cfg.clone())?),
            Mode::Learned => None,
        };
        let learned = match (cfg.mode, &cfg.learned_model) {
            (Mode::Network, _) => None,
            (_, Some(path)) => Some(LearnedSegmenter::new(&cfg, path)?),
            (mode, None) => {
                return Err(InferenceError::new(
                    &cfg.features_model,
                    format!(
                        "traversability.learned_model: mode {} needs a learned head (`pixelnav \
                         traversability learn` writes one, `pixelnav graph build` one beside the graph)",
                        mode.name()
                    ),
                ));
            }
        };
        Ok(Estimator {
            mode: cfg.mode,
            network,
            learned,
            cfg,
            camera: None,
            level: None,
            level_rgb: Vec::new(),
        })
    }

    /// The camera the frames come from (the robot file's, at any resolution): with
    /// `level_camera` on and a tilted camera, the network sees the level view.
    pub fn with_camera(mut self, camera: GroundCamera) -> Estimator {
        // A level camera (the paper's) needs no view: no table lookup per frame.
        self.camera = Some(camera).filter(|c| self.cfg.level_camera && LevelView::needed(c));
        // The tables for the calibration's resolution now, not on the first frame (tens of ms).
        self.level = self.camera.as_ref().and_then(LevelView::new);
        self
    }

    /// The level view for frames of `w` x `h` (tables rebuilt when the size changes).
    fn refresh_level(&mut self, w: usize, h: usize) {
        let Some(camera) = &self.camera else {
            return;
        };
        if self.level.as_ref().map(LevelView::image_size) != Some((w, h)) {
            self.level = LevelView::at_resolution(camera, w as u32, h as u32);
        }
    }

    /// The image the network sees for an RGB8 frame: its level view where there is one, else
    /// the frame itself (for looking at, `pixelnav inspect traversability --level-out`).
    pub fn network_input(&mut self, rgb: &[u8], w: usize, h: usize) -> Vec<u8> {
        self.refresh_level(w, h);
        let Some(view) = &self.level else {
            return rgb.to_vec();
        };
        let mut out = Vec::new();
        view.level_rgb(rgb, &mut out);
        out
    }

    /// The network's probability per pixel, through the level view where there is one.
    fn network_probability(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<Option<Vec<f32>>, InferenceError> {
        self.refresh_level(w, h);
        let Some(network) = self.network.as_mut() else {
            return Ok(None);
        };
        let Some(view) = &self.level else {
            return network.probability(rgb, w, h).map(Some);
        };
        view.level_rgb(rgb, &mut self.level_rgb);
        let level = network.probability(&self.level_rgb, w, h)?;
        Ok(Some(view.back(&level)))
    }

    /// The threshold the mask is cut at.
    pub fn threshold(&self) -> f32 {
        match (self.mode, &self.learned) {
            (Mode::Learned, Some(l)) => l.model.threshold,
            (Mode::Fused, _) => self.cfg.fused_threshold,
            _ => self.cfg.threshold,
        }
    }

    /// Probability of traversable for every pixel.
    pub fn probability(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<Vec<f32>, InferenceError> {
        let network = self.network_probability(rgb, w, h)?;
        let learned = match self.learned.as_mut() {
            Some(l) => Some(l.probability(rgb, w, h)?),
            None => None,
        };
        Ok(match (network, learned) {
            (Some(n), Some(l)) => {
                let a = self.cfg.fused_weight;
                n.iter()
                    .zip(&l)
                    .map(|(n, l)| a * l + (1.0 - a) * n)
                    .collect()
            }
            (Some(p), None) | (None, Some(p)) => p,
            (None, None) => unreachable!("every mode loads a model"),
        })
    }

    /// The binary mask (1 = traversable), small obstacle islands filled as configured.
    pub fn mask(&mut self, rgb: &[u8], w: usize, h: usize) -> Result<Vec<u8>, InferenceError> {
        let p = self.probability(rgb, w, h)?;
        Ok(binary_mask(
            &p,
            self.threshold(),
            w,
            h,
            self.cfg.min_obstacle_px,
        ))
    }
}
