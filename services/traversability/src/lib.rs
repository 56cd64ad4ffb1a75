//! Traversability estimation: T_t = tau(O_t), a binary mask of safe ground.
//!
//! Any SegFormer-compatible ONNX model works: input `pixel_values` (1, 3, H, W) normalised with
//! a mean and standard deviation (ImageNet's by default, as Hugging Face's SegformerImageProcessor),
//! output `logits` (1, C, h, w), usually at 1/4 resolution. The probability of "traversable" is the
//! softmax mass of the classes configured as traversable (class 1 for PixelNav's own model; floor,
//! road, sidewalk, path, rug, grass, ... for an ADE20K SegFormer), upsampled bilinearly to the
//! frame and cut at the threshold (the paper: 0.95).

pub mod estimator;
pub mod labels;
pub mod learn;
pub mod learned;
pub mod service;
pub mod stage;

use std::path::{Path, PathBuf};

use pixelnav_inference::{InferenceConfig, InferenceError, Model, TensorSpec};
use serde::{Deserialize, Serialize};

pub use estimator::Estimator;
pub use stage::TraversabilityStage;

/// Which estimate the traversability stage publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The paper's segmentation network (`model`).
    #[default]
    Network,
    /// Not in the paper: the head learned from the teach run (`learned_model`, see `learned`).
    Learned,
    /// Not in the paper: `fused_weight * learned + (1 - fused_weight) * network`, cut at
    /// `fused_threshold`.
    Fused,
}

/// ADE20K (150 classes, 0-based) classes one can drive on: floor 3, road 6, grass 9, sidewalk 11,
/// earth 13, rug 28, field 29, sand 46, path 52, runway 54, dirt track 91.
pub const ADE20K_TRAVERSABLE: [usize; 11] = [3, 6, 9, 11, 13, 28, 29, 46, 52, 54, 91];

/// The `[traversability]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraversabilityConfig {
    pub model: PathBuf,
    /// Probability threshold of the binary mask (the paper's 0.95).
    pub threshold: f32,
    /// Output classes that count as traversable.
    pub traversable_classes: Vec<usize>,
    pub mean: [f32; 3],
    pub std: [f32; 3],
    /// Model input size when the model accepts any size; [0, 0] = the frame's size.
    pub input_size: [usize; 2],
    /// Not in the paper (0 = off): islands of non-traversable pixels (4-connected, touching
    /// neither side nor the top of the image) smaller than this many pixels of the mask become
    /// traversable. A learned mask flags dark floor boards as such specks, and an obstacle speck in front of the robot
    /// bends or stops the controller's path as a real obstacle would. An obstacle that small in
    /// the image is seen once the robot is nearer and its island grows (at 320x240 and 100 px:
    /// an object 10 cm across from about 1.2 m).
    pub min_obstacle_px: usize,
    /// Not in the paper: with a tilted camera (the robot file's `pitch_deg`), the network sees
    /// the image a level camera with the same lens at the same place would take, and its mask is
    /// mapped back (`pixelnav_camera::level`). A network trained on level images, as the
    /// shipped one, otherwise misses the far floor.
    pub level_camera: bool,
    pub inference: InferenceConfig,
    pub mode: Mode,
    /// The learned head (`pixelnav traversability learn`), for modes `learned` and `fused`; unset,
    /// the service takes the one `graph build` stored beside its `--graph`.
    pub learned_model: Option<PathBuf>,
    /// The dense extractor the head reads; it must be the one the head was learned with.
    pub features_model: PathBuf,
    /// Share of the learned probability in mode `fused`, and the fused mask's threshold.
    pub fused_weight: f32,
    pub fused_threshold: f32,
    /// How `pixelnav traversability learn` labels and fits.
    pub learn: learn::LearnOptions,
}

impl Mode {
    /// The name in method files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Network => "network",
            Mode::Learned => "learned",
            Mode::Fused => "fused",
        }
    }
}

impl TraversabilityConfig {
    /// The learned head this configuration uses with the taught `graph`: `learned_model`, else
    /// the one `graph build` stored beside the graph; none in mode `network`.
    pub fn head_for(&self, graph: Option<&Path>) -> Option<PathBuf> {
        if self.mode == Mode::Network {
            return None;
        }
        self.learned_model
            .clone()
            .or_else(|| graph.map(learned::beside_graph))
    }
}

impl Default for TraversabilityConfig {
    fn default() -> Self {
        TraversabilityConfig {
            model: PathBuf::from("models/traversability-tiny.onnx"),
            threshold: 0.95,
            traversable_classes: vec![1],
            mean: [0.485, 0.456, 0.406],
            std: [0.229, 0.224, 0.225],
            input_size: [0, 0],
            min_obstacle_px: 0,
            level_camera: true,
            inference: InferenceConfig::default(),
            mode: Mode::Network,
            learned_model: None,
            features_model: PathBuf::from("models/xfeat-240x320.onnx"),
            fused_weight: 0.3,
            fused_threshold: 0.5,
            learn: learn::LearnOptions::default(),
        }
    }
}

impl pixelnav_config::Section for TraversabilityConfig {
    const NAME: &'static str = "traversability";

    /// Values the segmenter cannot work with, named by their key in `[traversability]`.
    fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        use pixelnav_config::{check, check_fraction};
        check_fraction(&[
            ("traversability.threshold", self.threshold.into()),
            ("traversability.fused_weight", self.fused_weight.into()),
            (
                "traversability.fused_threshold",
                self.fused_threshold.into(),
            ),
            ("traversability.learn.gate_keep", self.learn.gate_keep),
            (
                "traversability.learn.labels.min_cover",
                self.learn.labels.min_cover,
            ),
        ])?;
        let l = &self.learn;
        check(
            l.labels.horizon_m > 0.0 && l.labels.max_turn_deg > 0.0 && l.labels.skip_m >= 0.0,
            "traversability.learn.labels",
            "horizon_m and max_turn_deg must be positive, skip_m not negative",
        )?;
        check(
            l.max_cells >= 50 && l.prototypes >= 1 && l.steps >= 1,
            "traversability.learn",
            "max_cells must be at least 50, prototypes and steps at least 1",
        )?;
        check(
            !self.traversable_classes.is_empty(),
            "traversability.traversable_classes",
            "must name at least one class",
        )?;
        check(
            self.std.iter().all(|s| s.is_finite() && *s > 0.0),
            "traversability.std",
            format!("must be positive, got {:?}", self.std),
        )?;
        check(
            (self.input_size[0] == 0) == (self.input_size[1] == 0),
            "traversability.input_size",
            format!(
                "must be [0, 0] (the frame's size) or both positive, got {:?}",
                self.input_size
            ),
        )
    }
}

pub struct Segmenter {
    cfg: TraversabilityConfig,
    model: Model,
    /// Fixed model input (width, height), if the model has one.
    fixed: Option<(usize, usize)>,
    input: Vec<f32>,
}

impl Segmenter {
    pub fn new(cfg: TraversabilityConfig) -> Result<Segmenter, InferenceError> {
        if !(cfg.threshold > 0.0 && cfg.threshold < 1.0) {
            return Err(InferenceError::new(
                &cfg.model,
                format!(
                    "traversability.threshold {} must be in (0, 1)",
                    cfg.threshold
                ),
            ));
        }
        if cfg.traversable_classes.is_empty() {
            return Err(InferenceError::new(
                &cfg.model,
                "traversability.traversable_classes is empty",
            ));
        }
        let model = Model::load(
            &cfg.model,
            &cfg.inference,
            &[TensorSpec {
                name: Some("pixel_values"),
                rank: 4,
            }],
            &[TensorSpec {
                name: Some("logits"),
                rank: 4,
            }],
        )?;
        let fixed = match model.input_shapes[0].as_slice() {
            [_, 3, h, w] if *h > 0 && *w > 0 => Some((*w as usize, *h as usize)),
            [_, 3, _, _] => None,
            other => {
                return Err(InferenceError::new(
                    &cfg.model,
                    format!("input pixel_values must be (N, 3, H, W), found {other:?}"),
                ));
            }
        };
        Ok(Segmenter {
            cfg,
            model,
            fixed,
            input: Vec::new(),
        })
    }

    pub fn config(&self) -> &TraversabilityConfig {
        &self.cfg
    }

    /// Probability of traversable for every pixel of an RGB8 frame (`w * h`).
    pub fn probability(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<Vec<f32>, InferenceError> {
        assert_eq!(rgb.len(), w * h * 3, "RGB8 buffer size");
        let (iw, ih) = self.fixed.unwrap_or(match self.cfg.input_size {
            [0, 0] => (w, h),
            [a, b] => (a, b),
        });
        resize_normalized(
            rgb,
            w,
            h,
            iw,
            ih,
            &self.cfg.mean,
            &self.cfg.std,
            &mut self.input,
        );
        let path = self.cfg.model.clone();
        let classes = self.cfg.traversable_classes.clone();
        self.model
            .run(&[1, 3, ih as i64, iw as i64], &self.input, |out| {
                let (shape, logits) = out[0];
                let (c, lh, lw) = (shape[1] as usize, shape[2] as usize, shape[3] as usize);
                if let Some(bad) = classes.iter().find(|k| **k >= c) {
                    return Err(InferenceError::new(
                        &path,
                        format!("traversable class {bad} but the model has {c} classes"),
                    ));
                }
                // Softmax mass of the traversable classes at the logits' resolution.
                let plane = lh * lw;
                let mut low = vec![0f32; plane];
                for (i, p) in low.iter_mut().enumerate() {
                    let max = (0..c)
                        .map(|k| logits[k * plane + i])
                        .fold(f32::MIN, f32::max);
                    let mut total = 0.0;
                    let mut trav = 0.0;
                    for k in 0..c {
                        let e = (logits[k * plane + i] - max).exp();
                        total += e;
                        if classes.contains(&k) {
                            trav += e;
                        }
                    }
                    *p = trav / total;
                }
                Ok(upsample(&low, lw, lh, w, h))
            })?
    }

    /// The binary mask (1 = traversable).
    pub fn mask(&mut self, rgb: &[u8], w: usize, h: usize) -> Result<Vec<u8>, InferenceError> {
        let p = self.probability(rgb, w, h)?;
        Ok(binary_mask(
            &p,
            self.cfg.threshold,
            w,
            h,
            self.cfg.min_obstacle_px,
        ))
    }
}

/// Probabilities cut at `threshold`, obstacle islands under `min_obstacle_px` filled.
pub fn binary_mask(
    p: &[f32],
    threshold: f32,
    w: usize,
    h: usize,
    min_obstacle_px: usize,
) -> Vec<u8> {
    let mut mask: Vec<u8> = p.iter().map(|p| (*p >= threshold) as u8).collect();
    fill_small_islands(&mut mask, w, h, min_obstacle_px);
    mask
}

/// Makes traversable every 4-connected island of non-traversable pixels that touches neither
/// side nor the top of the image and has fewer than `min_px` pixels. Returns how many pixels it
/// changed.
pub fn fill_small_islands(mask: &mut [u8], w: usize, h: usize, min_px: usize) -> usize {
    assert_eq!(mask.len(), w * h, "mask size");
    if min_px == 0 {
        return 0;
    }
    let mut seen = vec![false; w * h];
    let mut island = Vec::new();
    let mut stack = Vec::new();
    let mut filled = 0;
    for start in 0..w * h {
        if mask[start] != 0 || seen[start] {
            continue;
        }
        island.clear();
        let mut border = false;
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            island.push(i);
            let (x, y) = (i % w, i / w);
            // The bottom row is the floor at the robot's feet: a speck there is no larger
            // beyond it. Left, right and top, the image cuts off what may go on.
            border |= x == 0 || y == 0 || x + 1 == w;
            let mut visit = |j: usize| {
                if mask[j] == 0 && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        if !border && island.len() < min_px {
            for &i in &island {
                mask[i] = 1;
            }
            filled += island.len();
        }
    }
    filled
}

/// Bilinear upsampling with pixel centres aligned (align_corners = false).
pub fn upsample(src: &[f32], sw: usize, sh: usize, w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0f32; w * h];
    let (fx, fy) = (sw as f32 / w as f32, sh as f32 / h as f32);
    for y in 0..h {
        let sy = ((y as f32 + 0.5) * fy - 0.5).clamp(0.0, (sh - 1) as f32);
        let (y0, ty) = (sy.floor() as usize, sy.fract());
        let y1 = (y0 + 1).min(sh - 1);
        for x in 0..w {
            let sx = ((x as f32 + 0.5) * fx - 0.5).clamp(0.0, (sw - 1) as f32);
            let (x0, tx) = (sx.floor() as usize, sx.fract());
            let x1 = (x0 + 1).min(sw - 1);
            let top = src[y0 * sw + x0] * (1.0 - tx) + src[y0 * sw + x1] * tx;
            let bot = src[y1 * sw + x0] * (1.0 - tx) + src[y1 * sw + x1] * tx;
            out[y * w + x] = top * (1.0 - ty) + bot * ty;
        }
    }
    out
}

/// RGB8 -> normalised planar f32 at (ow, oh), bilinear.
#[allow(clippy::too_many_arguments)]
fn resize_normalized(
    rgb: &[u8],
    w: usize,
    h: usize,
    ow: usize,
    oh: usize,
    mean: &[f32; 3],
    std: &[f32; 3],
    out: &mut Vec<f32>,
) {
    pixelnav_geometry::resample::bilinear_planar(rgb, (w, h), (ow, oh), out, |c, v| {
        (v / 255.0 - mean[c]) / std[c]
    });
}

/// Intersection over union of two binary masks (non-zero = positive).
pub fn iou(a: &[u8], b: &[u8]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (*x != 0, *y != 0);
        inter += (x && y) as usize;
        union += (x || y) as usize;
    }
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// Per image column, how the nearest obstacle of a predicted mask compares with the truth: the
/// error that moves a robot. IoU hides it: a thin false band across the floor costs little IoU
/// yet is a wall for the controller (the shipped network once drew one at every floor-texture
/// edge, and the robot froze in front of each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NearestObstacleErrors {
    pub columns: usize,
    /// Columns where the prediction puts the nearest obstacle lower in the image (nearer) than
    /// the truth by more than the tolerance: a phantom obstacle.
    pub phantom: usize,
    /// Columns where it is higher (farther): an obstacle missed, or seen too late.
    pub missed: usize,
}

impl NearestObstacleErrors {
    pub fn add(&mut self, o: NearestObstacleErrors) {
        self.columns += o.columns;
        self.phantom += o.phantom;
        self.missed += o.missed;
    }

    pub fn phantom_rate(&self) -> f64 {
        self.phantom as f64 / self.columns.max(1) as f64
    }

    pub fn missed_rate(&self) -> f64 {
        self.missed as f64 / self.columns.max(1) as f64
    }
}

/// Compares, per column, the lowest non-traversable row (scanning up from the bottom) of
/// `predicted` and `truth` (both `width * height`, non-zero = traversable), with a tolerance in
/// rows.
pub fn nearest_obstacle_errors(
    predicted: &[u8],
    truth: &[u8],
    width: usize,
    height: usize,
    tolerance_rows: usize,
) -> NearestObstacleErrors {
    // The row of the nearest obstacle; -1 when the floor reaches the top of the image.
    let nearest = |m: &[u8], x: usize| -> isize {
        (0..height)
            .rev()
            .find(|&y| m[y * width + x] == 0)
            .map_or(-1, |y| y as isize)
    };
    let tol = tolerance_rows as isize;
    let mut e = NearestObstacleErrors {
        columns: width,
        ..Default::default()
    };
    for x in 0..width {
        let (p, t) = (nearest(predicted, x), nearest(truth, x));
        e.phantom += (p > t + tol) as usize;
        e.missed += (p < t - tol) as usize;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_enclosed_islands_are_filled_and_border_or_large_ones_kept() {
        let (w, h) = (12, 8);
        let mut mask = vec![1u8; w * h];
        let mut set = |x: usize, y: usize| mask[y * w + x] = 0;
        // A 2-pixel speck, a 9-pixel block, a 2-pixel speck on the left border and one on the
        // bottom border.
        set(2, 2);
        set(3, 2);
        for y in 3..6 {
            for x in 6..9 {
                set(x, y);
            }
        }
        set(0, 6);
        set(1, 6);
        set(4, 7);
        set(5, 7);
        let mut filtered = mask.clone();
        assert_eq!(fill_small_islands(&mut filtered, w, h, 5), 4);
        assert_eq!(filtered[2 * w + 2], 1, "the speck is floor now");
        assert_eq!(filtered[7 * w + 4], 1, "the speck at the robot's feet too");
        assert_eq!(filtered[4 * w + 7], 0, "the block stays an obstacle");
        assert_eq!(
            filtered[6 * w],
            0,
            "what the side cuts off may go on beyond the image"
        );
        let mut all = mask.clone();
        assert_eq!(fill_small_islands(&mut all, w, h, 10), 13);
        let mut off = mask.clone();
        assert_eq!(fill_small_islands(&mut off, w, h, 0), 0);
        assert_eq!(off, mask);
    }

    #[test]
    fn upsampling_keeps_constants_and_iou_counts() {
        let up = upsample(&[0.5; 4], 2, 2, 8, 8);
        assert!(up.iter().all(|v| (*v - 0.5).abs() < 1e-6));
        assert_eq!(iou(&[1, 1, 0, 0], &[1, 0, 1, 0]), 1.0 / 3.0);
    }

    #[test]
    fn a_false_band_across_the_floor_is_a_phantom_in_every_column_it_crosses() {
        // 4 columns, 10 rows: obstacle above row 3 in the truth (rows 0..=2).
        let (w, h) = (4, 10);
        let truth: Vec<u8> = (0..w * h).map(|i| (i / w >= 3) as u8).collect();
        let mut pred = truth.clone();
        // A false band at row 7 in columns 0 and 1; column 3 misses the obstacle's lowest row.
        pred[7 * w] = 0;
        pred[7 * w + 1] = 0;
        pred[2 * w + 3] = 1;
        let e = nearest_obstacle_errors(&pred, &truth, w, h, 0);
        assert_eq!((e.columns, e.phantom, e.missed), (4, 2, 1));
        // Within a tolerance of one row the phantom band still counts, the one-row miss not.
        let e = nearest_obstacle_errors(&pred, &truth, w, h, 1);
        assert_eq!((e.phantom, e.missed), (2, 0));
        assert_eq!(nearest_obstacle_errors(&truth, &truth, w, h, 0).phantom, 0);
    }
}
