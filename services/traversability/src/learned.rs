//! Traversability learned from the teach run (not in the paper, which fine-tunes SegFormer on
//! EgoWalk): a small head over the dense descriptor map of a network pre-trained on real
//! photographs (XFeat by default, any model with the features stage's `image` -> `scores`,
//! `descriptors` interface). Per descriptor cell the head gives
//!
//! ```text
//! p = sigmoid(w . [d, rgb] + w_row * row + b) * sigmoid((max_k d . m_k - s_min) / S_RAMP)
//! ```
//!
//! with d the cell's unit descriptor (and, beside it, the unit mean descriptor of its 3 x 3
//! neighbourhood, for context), rgb its mean colour, (w, b) a logistic regression of driven ground
//! against the image above the horizon, and m_k prototypes of driven ground: a cell unlike
//! everything the robot drove over is not traversable, however the regression scores it (Wild
//! Visual Navigation's anomaly idea). Cells above the camera's horizon are never ground (p = 0).
//! The cell map is upsampled to the frame and cut at `threshold`.
//!
//! A *prior* is the same head learned from rendered frames with their true masks instead of a
//! teach run (`pixelnav traversability learn --dataset`): for a robot that has not been taught
//! yet. It has no prototypes (no gate: the renders' floors are not the building's), no horizon
//! (a photo's pitch is unknown) and uses `row`, the cell's height in the image (0 at the top, 1
//! at the bottom), in place of the colour: where a floor lies in a frame transfers from renders
//! to photographs, the renders' colours do not.

use std::path::{Path, PathBuf};

use pixelnav_inference::{InferenceConfig, InferenceError, Model};
use serde::{Deserialize, Serialize};

/// The version of the learned-model file this code reads and writes.
pub const FORMAT: u32 = 1;

/// Width of the anomaly gate's ramp in cosine similarity.
pub const S_RAMP: f32 = 0.01;

/// Colour channels appended to each cell's descriptor.
pub const COLOUR: usize = 3;

/// Values per cell for `dims`-dimensional descriptors: descriptor, context, colour.
pub fn cell_stride(dims: usize) -> usize {
    2 * dims + COLOUR
}

/// Where `graph build` stores the head learned from a graph's taught runs: beside the graph,
/// `NAME.traversability.json` for `NAME.pnvg`.
pub fn beside_graph(graph: &Path) -> PathBuf {
    graph.with_extension("traversability.json")
}

/// Which extractor, at which resolution, made the features a head was learned on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractorStamp {
    /// The ONNX file's name (where it was, for the message when it is not found).
    pub model: String,
    /// SHA-256 of the ONNX file, hex.
    pub sha256: String,
    /// Model input (width, height).
    pub input: [usize; 2],
    /// Descriptor cells (columns, rows).
    pub grid: [usize; 2],
    /// Descriptor dimensions.
    pub dims: usize,
}

/// What a head's labels came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LabelSource {
    /// Taught runs: the driven footprint against the image above the horizon.
    #[default]
    Footprint,
    /// Rendered frames with their true masks (a prior).
    TruthMasks,
}

/// What went into learning a head, for the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TrainingSummary {
    #[serde(default)]
    pub labels: LabelSource,
    /// Runs, or datasets for a prior.
    pub runs: usize,
    pub frames: usize,
    /// Cells labelled driven ground / above the horizon (a prior: floor / not floor), before
    /// subsampling.
    pub positive_cells: usize,
    pub negative_cells: usize,
    /// Cells the regression was fitted on (each class subsampled to the same cap).
    pub fitted_positive: usize,
    pub fitted_negative: usize,
    /// Wall-clock seconds: feature extraction, and everything else.
    pub features_s: f64,
    pub fit_s: f64,
    /// Training accuracy of the regression per class, and the fraction of positives the anomaly
    /// gate keeps.
    pub positive_accuracy: f64,
    pub negative_accuracy: f64,
    pub gate_keeps: f64,
}

/// A learned head: the file `pixelnav traversability learn` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnedModel {
    pub format: u32,
    pub extractor: ExtractorStamp,
    /// Regression weights over [descriptor, context, colour], then the bias.
    pub weights: Vec<f32>,
    /// Regression weight of the cell's height in the image (0 = top row, 1 = bottom); 0 in heads
    /// learned from a teach run (files written before it existed have none).
    #[serde(default)]
    pub row_weight: f32,
    /// Unit descriptors of driven ground; none: no anomaly gate (a prior).
    pub prototypes: Vec<Vec<f32>>,
    /// The anomaly gate's cosine similarity (`s_min`).
    pub min_similarity: f32,
    /// Probability threshold of the mask.
    pub threshold: f32,
    /// The camera's horizon as a fraction of the image height from the top: cells wholly above
    /// it are not ground.
    pub horizon_fraction: f64,
    pub training: TrainingSummary,
}

impl LearnedModel {
    /// Reads a model file, checking what the head needs.
    pub fn load(path: &Path) -> Result<LearnedModel, InferenceError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InferenceError::new(path, format!("cannot read: {e}")))?;
        let m: LearnedModel = serde_json::from_str(&text).map_err(|e| {
            InferenceError::new(path, format!("not a learned traversability model: {e}"))
        })?;
        let bad = |why: String| Err(InferenceError::new(path, why));
        if m.format != FORMAT {
            return bad(format!(
                "format {} but this PixelNav reads format {FORMAT}: relearn it with `pixelnav traversability learn`",
                m.format
            ));
        }
        let d = m.extractor.dims;
        if m.weights.len() != cell_stride(d) + 1 {
            return bad(format!(
                "weights: {} values for {d}-dimensional descriptors (expected {})",
                m.weights.len(),
                cell_stride(d) + 1
            ));
        }
        if !(m.horizon_fraction.is_finite() && m.horizon_fraction <= 1.0) {
            return bad(format!(
                "horizon_fraction {} must be at most 1",
                m.horizon_fraction
            ));
        }
        if m.prototypes.iter().any(|p| p.len() != d) {
            return bad(format!("prototypes: must be {d}-dimensional vectors"));
        }
        if !(m.threshold > 0.0 && m.threshold < 1.0) {
            return bad(format!("threshold {} must be in (0, 1)", m.threshold));
        }
        if m.weights
            .iter()
            .chain(m.prototypes.iter().flatten())
            .any(|v| !v.is_finite())
            || !m.min_similarity.is_finite()
            || !m.row_weight.is_finite()
        {
            return bad("non-finite weights".into());
        }
        Ok(m)
    }

    pub fn save(&self, path: &Path) -> Result<(), InferenceError> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| InferenceError::new(path, format!("cannot encode: {e}")))?;
        pixelnav_files::write_atomically(path, text.as_bytes())
            .map_err(|e| InferenceError::new(path, e.to_string()))
    }

    /// Traversable probability per cell.
    pub fn cell_probabilities(&self, cells: &CellFeatures) -> Vec<f32> {
        (0..cells.len())
            .map(|k| {
                let r = k / cells.cols;
                if (r + 1) as f64 <= self.horizon_fraction * cells.rows as f64 {
                    return 0.0;
                }
                self.probability_of(cells.cell(k), cell_row(r, cells.rows))
            })
            .collect()
    }

    /// The head's probability for one cell's features at height `row` (see [`cell_row`]).
    pub fn probability_of(&self, f: &[f32], row: f32) -> f32 {
        let logit =
            dot(&self.weights[..f.len()], f) + self.row_weight * row + self.weights[f.len()];
        if self.prototypes.is_empty() {
            return sigmoid(logit);
        }
        let d = &f[..self.extractor.dims];
        let s = self
            .prototypes
            .iter()
            .map(|p| dot(p, d))
            .fold(f32::MIN, f32::max);
        sigmoid(logit) * sigmoid((s - self.min_similarity) / S_RAMP)
    }
}

impl LearnedModel {
    /// Traversable probability per pixel of a `w x h` frame: the cells' upsampled.
    pub fn probability_map(&self, cells: &CellFeatures, w: usize, h: usize) -> Vec<f32> {
        crate::upsample(
            &self.cell_probabilities(cells),
            cells.cols,
            cells.rows,
            w,
            h,
        )
    }
}

/// The height of cell row `r` of `rows` in the image: its centre, 0 at the top, 1 at the bottom.
pub fn cell_row(r: usize, rows: usize) -> f32 {
    (r as f32 + 0.5) / rows as f32
}

pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Per-cell features of one frame: the unit descriptor, the unit mean descriptor of its 3 x 3
/// neighbourhood, and the mean colour (0..1 minus 0.5).
#[derive(Debug, Clone, Default)]
pub struct CellFeatures {
    pub cols: usize,
    pub rows: usize,
    /// Values per cell ([`cell_stride`]).
    pub stride: usize,
    pub data: Vec<f32>,
}

impl CellFeatures {
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn cell(&self, k: usize) -> &[f32] {
        &self.data[k * self.stride..(k + 1) * self.stride]
    }
}

/// The pre-trained dense extractor the head reads.
pub struct DenseFeatures {
    model: Model,
    path: PathBuf,
    stamp: ExtractorStamp,
    input: Vec<f32>,
}

impl DenseFeatures {
    pub fn new(path: &Path, inference: &InferenceConfig) -> Result<DenseFeatures, InferenceError> {
        let model = pixelnav_features::load_dense_model(path, inference)?;
        let fixed = |v: &[i64]| v.iter().all(|d| *d > 0);
        let (input, desc) = (&model.input_shapes[0], &model.output_shapes[1]);
        let (ih, iw, dims, rows, cols) = match (input.as_slice(), desc.as_slice()) {
            ([_, 3, h, w], [_, d, r, c]) if fixed(&input[1..]) && fixed(&desc[1..]) => (
                *h as usize,
                *w as usize,
                *d as usize,
                *r as usize,
                *c as usize,
            ),
            _ => {
                return Err(InferenceError::new(
                    path,
                    format!(
                        "needs input `image` (1, 3, H, W) and output `descriptors` (1, D, h, w), \
                         all fixed, found {input:?} and {desc:?}"
                    ),
                ));
            }
        };
        let bytes = std::fs::read(path)
            .map_err(|e| InferenceError::new(path, format!("cannot read: {e}")))?;
        let stamp = ExtractorStamp {
            model: path.display().to_string(),
            sha256: sha256_hex(&bytes),
            input: [iw, ih],
            grid: [cols, rows],
            dims,
        };
        Ok(DenseFeatures {
            model,
            path: path.to_path_buf(),
            stamp,
            input: Vec::new(),
        })
    }

    pub fn stamp(&self) -> &ExtractorStamp {
        &self.stamp
    }

    /// Refuses a head learned on another extractor or resolution.
    pub fn check(&self, model: &LearnedModel, model_path: &Path) -> Result<(), InferenceError> {
        let (a, b) = (&model.extractor, &self.stamp);
        if a.sha256 != b.sha256 || a.input != b.input || a.grid != b.grid || a.dims != b.dims {
            return Err(InferenceError::new(
                model_path,
                format!(
                    "learned with the extractor {} (sha256 {}, input {}x{}, {} dims) but \
                     [traversability].features_model is {} (sha256 {}, input {}x{}, {} dims): \
                     relearn it with this extractor or point features_model at that one",
                    a.model,
                    &a.sha256[..a.sha256.len().min(12)],
                    a.input[0],
                    a.input[1],
                    a.dims,
                    self.path.display(),
                    &b.sha256[..12],
                    b.input[0],
                    b.input[1],
                    b.dims
                ),
            ));
        }
        Ok(())
    }

    /// The cell features of an RGB8 frame of any size (resized to the model's input).
    pub fn cells(
        &mut self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<CellFeatures, InferenceError> {
        assert_eq!(rgb.len(), w * h * 3, "RGB8 buffer size");
        let [iw, ih] = self.stamp.input;
        let [cols, rows] = self.stamp.grid;
        let dims = self.stamp.dims;
        pixelnav_geometry::resample::bilinear_planar(
            rgb,
            (w, h),
            (iw, ih),
            &mut self.input,
            |_, v| v / 255.0,
        );
        let image = &self.input;
        let stride = cell_stride(dims);
        let mut data = vec![0f32; cols * rows * stride];
        self.model
            .run(&[1, 3, ih as i64, iw as i64], image, |out| {
                let (_, desc) = out[1];
                let plane = rows * cols;
                for k in 0..plane {
                    let cell = &mut data[k * stride..(k + 1) * stride];
                    for (c, v) in cell[..dims].iter_mut().enumerate() {
                        *v = desc[c * plane + k];
                    }
                    let n = dot(&cell[..dims], &cell[..dims]).sqrt().max(1e-12);
                    cell[..dims].iter_mut().for_each(|v| *v /= n);
                }
            })?;
        // Context: the mean of the 3 x 3 neighbourhood's unit descriptors, made unit.
        for r in 0..rows {
            for c in 0..cols {
                let k = r * cols + c;
                let mut sum = vec![0f32; dims];
                for nr in r.saturating_sub(1)..(r + 2).min(rows) {
                    for nc in c.saturating_sub(1)..(c + 2).min(cols) {
                        let j = (nr * cols + nc) * stride;
                        sum.iter_mut()
                            .zip(&data[j..j + dims])
                            .for_each(|(s, v)| *s += v);
                    }
                }
                let n = dot(&sum, &sum).sqrt().max(1e-12);
                let ctx = &mut data[k * stride + dims..k * stride + 2 * dims];
                ctx.iter_mut().zip(&sum).for_each(|(o, s)| *o = s / n);
            }
        }
        // Mean colour per cell, from the resized input.
        let (cw, ch) = (iw / cols, ih / rows);
        for r in 0..rows {
            for c in 0..cols {
                let cell =
                    &mut data[(r * cols + c) * stride + 2 * dims..(r * cols + c + 1) * stride];
                for (ch_i, v) in cell.iter_mut().enumerate() {
                    let plane = &image[ch_i * iw * ih..(ch_i + 1) * iw * ih];
                    let mut s = 0.0;
                    for y in r * ch..(r + 1) * ch {
                        s += plane[y * iw + c * cw..y * iw + (c + 1) * cw]
                            .iter()
                            .sum::<f32>();
                    }
                    *v = s / (cw * ch) as f32 - 0.5;
                }
            }
        }
        Ok(CellFeatures {
            cols,
            rows,
            stride,
            data,
        })
    }
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
