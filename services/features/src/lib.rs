//! Local features and the global descriptor, from one dense model run per frame.
//!
//! The ONNX model maps an RGB image to a keypoint score map and a dense descriptor map (ALIKED's
//! or DISK's convolutional part). Everything after that runs here: non-maximum suppression,
//! threshold and top-k, sub-pixel refinement by soft-argmax (as ALIKED's DKD), bilinear sampling
//! of descriptors, and GeM pooling of the descriptor map into a global descriptor for place
//! recognition. Doing NMS and top-k here is cheaper than inside the graph.

pub mod detect;
pub mod global;
pub mod service;
pub mod stage;

use std::path::PathBuf;

use pixelnav_inference::{InferenceConfig, InferenceError, Model, TensorSpec};
use serde::{Deserialize, Serialize};

pub use detect::{DescriptorMap, Keypoint};
pub use stage::{FeaturesOutput, FeaturesStage};

/// The `[features]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeaturesConfig {
    /// ONNX model: input `image` (1, 3, H, W) RGB in 0..1; outputs `scores` (1, 1, H, W) and
    /// `descriptors` (1, D, H/s, W/s), normalised per pixel or not (the extractor L2-normalises
    /// each pixel it reads).
    pub model: PathBuf,
    pub nms_radius: usize,
    /// Score threshold; if fewer keypoints pass, the best below it are taken up to `min_keypoints`.
    pub threshold: f32,
    pub max_keypoints: usize,
    pub min_keypoints: usize,
    /// Pixels at the border where no keypoint is taken.
    pub border: usize,
    pub global: global::GlobalConfig,
    pub inference: InferenceConfig,
}

impl Default for FeaturesConfig {
    fn default() -> Self {
        FeaturesConfig {
            model: PathBuf::from("models/aliked-n16-240x320.onnx"),
            nms_radius: 2,
            threshold: 0.2,
            max_keypoints: 512,
            min_keypoints: 64,
            border: 4,
            global: global::GlobalConfig::default(),
            inference: InferenceConfig::default(),
        }
    }
}

impl pixelnav_config::Section for FeaturesConfig {
    const NAME: &'static str = "features";

    /// Values the extractor cannot work with, named by their key in `[features]`.
    fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        use pixelnav_config::{check, check_fraction, check_positive};
        check_fraction(&[("features.threshold", self.threshold.into())])?;
        check(
            self.max_keypoints >= 1,
            "features.max_keypoints",
            "must be at least 1",
        )?;
        check(
            self.min_keypoints <= self.max_keypoints,
            "features.min_keypoints",
            format!(
                "must not exceed max_keypoints ({}), got {}",
                self.max_keypoints, self.min_keypoints
            ),
        )?;
        check_positive(&[("features.global.p", self.global.p.into())])?;
        check(
            self.global.std.iter().all(|s| s.is_finite() && *s > 0.0),
            "features.global.std",
            format!("must be positive, got {:?}", self.global.std),
        )
    }
}

/// Keypoints, their descriptors and the global descriptor of one image.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameFeatures {
    pub width: u32,
    pub height: u32,
    /// Image pixels per pixel of the model's input, where the keypoints were found (their
    /// precision is in those pixels).
    pub keypoint_scale: f32,
    pub keypoints: Vec<Keypoint>,
    /// `keypoints.len() * dim`, each row L2-normalised.
    pub descriptors: Vec<f32>,
    pub dim: usize,
    /// L2-normalised.
    pub global: Vec<f32>,
}

impl FrameFeatures {
    pub fn descriptor(&self, i: usize) -> &[f32] {
        &self.descriptors[i * self.dim..(i + 1) * self.dim]
    }
}

pub struct Extractor {
    cfg: FeaturesConfig,
    model: Model,
    /// The separate global-descriptor model and its input size, if configured.
    global_model: Option<(Model, usize, usize)>,
    /// Model input size.
    pub width: usize,
    pub height: usize,
    /// Score-map pixels per descriptor cell (1: descriptors at every pixel; XFeat's 8).
    desc_stride: usize,
    /// See [`Extractor::fingerprint`].
    fingerprint: u32,
    input: Vec<f32>,
    /// GeM's pixel list, reused from frame to frame.
    gem: global::GemSamples,
}

impl Extractor {
    pub fn new(cfg: FeaturesConfig) -> Result<Extractor, InferenceError> {
        let model = load_dense_model(&cfg.model, &cfg.inference)?;
        let shape = model.input_shapes[0].clone();
        let (height, width) = match shape.as_slice() {
            [_, 3, h, w] if *h > 0 && *w > 0 => (*h as usize, *w as usize),
            other => {
                return Err(InferenceError::new(
                    &cfg.model,
                    format!(
                        "input `image` must be (1, 3, H, W) with fixed H and W, found {other:?}"
                    ),
                ));
            }
        };
        let desc_stride = descriptor_stride(&model.output_shapes, (height, width))
            .map_err(|why| InferenceError::new(&cfg.model, why))?;
        let global_model = match &cfg.global.model {
            None => None,
            Some(path) => {
                let m = Model::load(
                    path,
                    &cfg.inference,
                    &[TensorSpec {
                        name: Some("image"),
                        rank: 4,
                    }],
                    &[TensorSpec {
                        name: Some("descriptors"),
                        rank: 4,
                    }],
                )?;
                let (gh, gw) = match m.input_shapes[0].as_slice() {
                    [_, 3, h, w] if *h > 0 && *w > 0 => (*h as usize, *w as usize),
                    other => {
                        return Err(InferenceError::new(
                            path,
                            format!(
                                "input `image` must be (1, 3, H, W) with fixed H and W, found {other:?}"
                            ),
                        ));
                    }
                };
                Some((m, gw, gh))
            }
        };
        let fingerprint = fingerprint(&cfg)?;
        Ok(Extractor {
            fingerprint,
            cfg,
            model,
            global_model,
            width,
            height,
            desc_stride,
            input: Vec::new(),
            gem: Default::default(),
        })
    }

    pub fn config(&self) -> &FeaturesConfig {
        &self.cfg
    }

    /// Never 0. Two extractors with the same fingerprint make comparable descriptors: the same
    /// model file contents (the global model's too) and the same global pooling.
    pub fn fingerprint(&self) -> u32 {
        self.fingerprint
    }

    /// The model file name and pooling settings, for people reading a graph's header.
    pub fn describe(&self) -> String {
        let g = &self.cfg.global;
        let name = |p: &std::path::Path| {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| p.display().to_string())
        };
        let global = match &g.model {
            Some(m) => name(m),
            None => "GeM of the local map".into(),
        };
        format!(
            "{} (global: {global}, p {}, grid {}x{}, stride {})",
            name(&self.cfg.model),
            g.p,
            g.grid[0],
            g.grid[1],
            g.stride
        )
    }

    /// Features of an RGB8 image of any size; keypoints come back in that image's pixels.
    pub fn extract(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<FrameFeatures, InferenceError> {
        assert_eq!(rgb.len(), width * height * 3, "RGB8 buffer size");
        let (mw, mh) = (self.width, self.height);
        let gem = &mut self.gem;
        let separate_global = match self.global_model.as_mut() {
            None => None,
            Some((m, gw, gh)) => {
                let g = &self.cfg.global;
                resize_to_chw(rgb, width, height, *gw, *gh, &mut self.input);
                for c in 0..3 {
                    let plane = &mut self.input[c * *gw * *gh..(c + 1) * *gw * *gh];
                    plane
                        .iter_mut()
                        .for_each(|v| *v = (*v - g.mean[c]) / g.std[c]);
                }
                Some(m.run(&[1, 3, *gh as i64, *gw as i64], &self.input, |out| {
                    let (s, d) = out[0];
                    let map = DescriptorMap {
                        data: d,
                        dim: s[1] as usize,
                        w: s[3] as usize,
                        h: s[2] as usize,
                        stride: 1,
                    };
                    global::gem(map, g, false, gem)
                })?)
            }
        };
        resize_to_chw(rgb, width, height, mw, mh, &mut self.input);
        let cfg = &self.cfg;
        let (sx, sy) = (width as f32 / mw as f32, height as f32 / mh as f32);
        let desc_stride = self.desc_stride;
        self.model
            .run(&[1, 3, mh as i64, mw as i64], &self.input, |out| {
                let (scores_shape, scores) = out[0];
                let (desc_shape, desc) = out[1];
                let (h, w) = (scores_shape[2] as usize, scores_shape[3] as usize);
                let map = DescriptorMap {
                    data: desc,
                    dim: desc_shape[1] as usize,
                    w: desc_shape[3] as usize,
                    h: desc_shape[2] as usize,
                    stride: desc_stride,
                };
                let dim = map.dim;
                let mut kps = detect::detect(scores, w, h, cfg);
                let descriptors = detect::sample_descriptors(map, &kps);
                let global =
                    separate_global.unwrap_or_else(|| global::gem(map, &cfg.global, true, gem));
                for k in &mut kps {
                    // Pixel centres map onto pixel centres.
                    k.x = (k.x + 0.5) * sx - 0.5;
                    k.y = (k.y + 0.5) * sy - 0.5;
                }
                FrameFeatures {
                    width: width as u32,
                    height: height as u32,
                    keypoint_scale: (sx + sy) / 2.0,
                    keypoints: kps,
                    descriptors,
                    dim,
                    global,
                }
            })
    }
}

/// Loads a dense feature model: input `image` (1, 3, H, W), outputs `scores` and `descriptors`.
pub fn load_dense_model(
    path: &std::path::Path,
    inference: &pixelnav_inference::InferenceConfig,
) -> Result<Model, InferenceError> {
    Model::load(
        path,
        inference,
        &[TensorSpec {
            name: Some("image"),
            rank: 4,
        }],
        &[
            TensorSpec {
                name: Some("scores"),
                rank: 4,
            },
            TensorSpec {
                name: Some("descriptors"),
                rank: 4,
            },
        ],
    )
}

/// SHA-256 over the model files' bytes and the global pooling settings, cut to 32 bits: what
/// [`Extractor::fingerprint`] states, without loading the models.
pub fn fingerprint(cfg: &FeaturesConfig) -> Result<u32, InferenceError> {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for path in std::iter::once(&cfg.model).chain(&cfg.global.model) {
        let bytes = std::fs::read(path)
            .map_err(|e| InferenceError::new(path, format!("cannot read: {e}")))?;
        h.update(Sha256::digest(&bytes));
    }
    let g = &cfg.global;
    h.update(g.p.to_le_bytes());
    for v in [g.grid[0], g.grid[1], g.stride] {
        h.update((v as u64).to_le_bytes());
    }
    if g.model.is_some() {
        for v in g.mean.iter().chain(&g.std) {
            h.update(v.to_le_bytes());
        }
    }
    let d = h.finalize();
    Ok(u32::from_le_bytes([d[0], d[1], d[2], d[3]]).max(1))
}

/// How many score pixels one descriptor cell spans, from the declared output shapes `scores`
/// (1, 1, H, W) and `descriptors` (1, D, H/s, W/s); dynamic dimensions count as the image's.
fn descriptor_stride(outputs: &[Vec<i64>], (h, w): (usize, usize)) -> Result<usize, String> {
    let side = |v: i64, image: usize| if v > 0 { v as usize } else { image };
    let (sh, sw) = match outputs[0].as_slice() {
        [_, 1, sh, sw] => (side(*sh, h), side(*sw, w)),
        other => {
            return Err(format!(
                "output `scores` must be (1, 1, H, W), found {other:?}"
            ));
        }
    };
    let (dh, dw) = match outputs[1].as_slice() {
        [_, d, dh, dw] if *d != 0 => (side(*dh, sh), side(*dw, sw)),
        other => {
            return Err(format!(
                "output `descriptors` must be (1, D, h, w), found {other:?}"
            ));
        }
    };
    let s = sw / dw.max(1);
    if s == 0 || dw * s != sw || dh * s != sh {
        return Err(format!(
            "output `descriptors` is {dh}x{dw}, which does not divide `scores` {sh}x{sw} \
             by one whole stride"
        ));
    }
    Ok(s)
}

/// Bilinear resize of RGB8 to a planar f32 tensor (C, H, W) in 0..1.
pub fn resize_to_chw(rgb: &[u8], w: usize, h: usize, ow: usize, oh: usize, out: &mut Vec<f32>) {
    pixelnav_geometry::resample::bilinear_planar(rgb, (w, h), (ow, oh), out, |_, v| v / 255.0);
}
