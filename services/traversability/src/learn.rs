//! Learning the head of [`crate::learned`] from labelled cells: positives are the driven
//! footprint ([`crate::labels`]), negatives the image above the horizon. Cells below the horizon
//! that were never driven over are left out (unknown); the anomaly gate decides about them.
//!
//! A prior ([`Learner::prior`]) is fitted the same way on rendered frames with their true masks:
//! cells mostly floor against cells mostly not, with no gate and no horizon (see `learned`).

use pixelnav_camera::GroundCamera;
use pixelnav_geometry::pose::Pose;
use pixelnav_inference::InferenceError;
use serde::{Deserialize, Serialize};

use crate::labels::above_horizon_cells;
use crate::learned::{
    CellFeatures, DenseFeatures, ExtractorStamp, LabelSource, LearnedModel, TrainingSummary,
    cell_row, cell_stride, dot, sigmoid,
};

/// The `[traversability.learn]` settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnOptions {
    pub labels: crate::labels::FootprintLabels,
    /// Cells must lie this many pixels above the horizon to count as negatives.
    pub horizon_margin_px: f64,
    /// At most this many cells of each class are fitted (a uniform sample of all).
    pub max_cells: usize,
    /// Prototypes of driven ground for the anomaly gate.
    pub prototypes: usize,
    /// The gate keeps this fraction of the driven cells: their (1 - keep) quantile of similarity
    /// to the nearest prototype is let through (at 95 %).
    pub gate_keep: f64,
    /// Full-batch gradient steps of the regression, and its L2 weight.
    pub steps: usize,
    pub l2: f32,
    /// Probability threshold stored in the model.
    pub threshold: f32,
    /// Also learn from every frame mirrored left to right: the descriptors are not invariant to
    /// the orientation of floor patterns (planks, tiles), which a route sees from few angles.
    pub mirror: bool,
    /// A prior (`learn --dataset`) uses the cell's height in the image, and the cell's colour
    /// (off by default: renders' colours are not a building's).
    pub prior_row: bool,
    pub prior_colour: bool,
}

impl LearnOptions {
    /// Where negatives end, as a fraction of the image height from the top.
    pub fn horizon_fraction(&self, camera: &GroundCamera) -> f64 {
        (camera.horizon_row() - self.horizon_margin_px) / camera.intrinsics.height as f64
    }
}

impl Default for LearnOptions {
    fn default() -> Self {
        LearnOptions {
            labels: Default::default(),
            horizon_margin_px: 4.0,
            max_cells: 20_000,
            prototypes: 16,
            gate_keep: 0.98,
            steps: 300,
            l2: 1e-4,
            threshold: 0.5,
            mirror: true,
            prior_row: true,
            prior_colour: false,
        }
    }
}

/// Collects labelled cells frame by frame, then fits. Each kept row is a cell's features
/// followed by its height in the image ([`cell_row`]).
pub struct Learner {
    opts: LearnOptions,
    labels: LabelSource,
    stride: usize,
    dims: usize,
    positives: Reservoir,
    negatives: Reservoir,
    pub frames: usize,
    pub runs: usize,
    /// The camera's horizon (see [`LearnedModel`]), from the first frame [`Learner::add_labelled`]
    /// saw; 0 without one.
    pub horizon_fraction: f64,
}

impl Learner {
    /// A learner of a teach run's head (footprint labels).
    pub fn new(opts: LearnOptions, dims: usize) -> Learner {
        Learner::with_labels(opts, dims, LabelSource::Footprint)
    }

    /// A learner of a prior, from frames with true masks ([`Learner::add_truth`]).
    pub fn prior(opts: LearnOptions, dims: usize) -> Learner {
        Learner::with_labels(opts, dims, LabelSource::TruthMasks)
    }

    fn with_labels(opts: LearnOptions, dims: usize, labels: LabelSource) -> Learner {
        Learner {
            opts,
            labels,
            stride: cell_stride(dims),
            dims,
            positives: Reservoir::new(opts.max_cells, 1),
            negatives: Reservoir::new(opts.max_cells, 2),
            frames: 0,
            runs: 0,
            horizon_fraction: 0.0,
        }
    }

    /// Labels taught frame `i` of a run (`poses` in metres, the robot `width_m` wide, seen by
    /// `camera` at the frame's size) and adds its `cells`, and with `mirror` the frame mirrored
    /// left to right. Returns the positive and negative labels, per cell.
    #[allow(clippy::too_many_arguments)]
    pub fn add_labelled(
        &mut self,
        features: &mut DenseFeatures,
        cells: &CellFeatures,
        (rgb, w, h): (&[u8], usize, usize),
        camera: &GroundCamera,
        poses: &[Pose],
        i: usize,
        width_m: f64,
    ) -> Result<(Vec<u8>, Vec<u8>), InferenceError> {
        let grid = (cells.cols, cells.rows);
        let o = self.opts;
        let positive = o.labels.cells(camera, poses, i, width_m, grid);
        let negative = above_horizon_cells(camera, grid, o.horizon_margin_px);
        if self.frames == 0 {
            self.horizon_fraction = o.horizon_fraction(camera);
        }
        self.add_with_mirror(features, cells, (rgb, w, h), positive, negative)
    }

    /// Adds a frame with its true mask (`truth`, 1 = traversable, at the frame's size): cells at
    /// least `labels.min_cover` traversable are positives, those at most `1 - min_cover`
    /// negatives. Returns the labels, per cell.
    pub fn add_truth(
        &mut self,
        features: &mut DenseFeatures,
        cells: &CellFeatures,
        (rgb, w, h): (&[u8], usize, usize),
        truth: &[u8],
    ) -> Result<(Vec<u8>, Vec<u8>), InferenceError> {
        let cover = cell_cover(truth, w, h, (cells.cols, cells.rows));
        let c = self.opts.labels.min_cover;
        let positive = cover.iter().map(|f| (*f >= c) as u8).collect();
        let negative = cover.iter().map(|f| (*f <= 1.0 - c) as u8).collect();
        self.add_with_mirror(features, cells, (rgb, w, h), positive, negative)
    }

    fn add_with_mirror(
        &mut self,
        features: &mut DenseFeatures,
        cells: &CellFeatures,
        (rgb, w, h): (&[u8], usize, usize),
        positive: Vec<u8>,
        negative: Vec<u8>,
    ) -> Result<(Vec<u8>, Vec<u8>), InferenceError> {
        let cols = cells.cols;
        self.add(cells, &positive, &negative);
        if self.opts.mirror {
            let flipped = features.cells(&mirrored(rgb, w, 3), w, h)?;
            self.add(
                &flipped,
                &mirrored(&positive, cols, 1),
                &mirrored(&negative, cols, 1),
            );
        }
        self.frames += 1;
        Ok((positive, negative))
    }

    /// One frame's cells with its labels (1 = positive / negative, per cell). The caller counts
    /// `frames` (a mirrored copy is no new frame).
    pub fn add(&mut self, cells: &CellFeatures, positive: &[u8], negative: &[u8]) {
        assert_eq!(cells.stride, self.stride, "cell feature size");
        let mut row = Vec::with_capacity(self.stride + 1);
        for k in 0..cells.len() {
            let to = if positive[k] != 0 {
                &mut self.positives
            } else if negative[k] != 0 {
                &mut self.negatives
            } else {
                continue;
            };
            row.clear();
            row.extend_from_slice(cells.cell(k));
            row.push(cell_row(k / cells.cols, cells.rows));
            to.offer(&row);
        }
    }

    /// Which of the kept row's values the regression uses: for a teach run's head the cell's
    /// features, for a prior the descriptors with the colour and the row as configured.
    fn used_features(&self) -> Vec<bool> {
        let (d, o) = (self.dims, &self.opts);
        (0..=self.stride)
            .map(|i| match self.labels {
                LabelSource::Footprint => i < self.stride,
                LabelSource::TruthMasks if i < 2 * d => true,
                LabelSource::TruthMasks if i < self.stride => o.prior_colour,
                LabelSource::TruthMasks => o.prior_row,
            })
            .collect()
    }

    pub fn fit(self, extractor: ExtractorStamp, features_s: f64) -> Result<LearnedModel, String> {
        let started = std::time::Instant::now();
        let (p, n) = (&self.positives, &self.negatives);
        let prior = self.labels == LabelSource::TruthMasks;
        if prior && (p.kept() < 50 || n.kept() < 50) {
            return Err(format!(
                "only {} traversable and {} non-traversable cells in {} frames: the prior needs \
                 frames whose masks show both",
                p.kept(),
                n.kept(),
                self.frames
            ));
        }
        if p.kept() < 50 {
            return Err(format!(
                "only {} driven-ground cells in {} frames: the trajectory must move the robot \
                 forward in view of the camera (check the robot file's camera and the trajectory's \
                 ground plane)",
                p.kept(),
                self.frames
            ));
        }
        if n.kept() < 50 {
            return Err(format!(
                "only {} cells above the horizon in {} frames: the camera looks down too far \
                 for negatives (pitch or horizon_margin_px)",
                n.kept(),
                self.frames
            ));
        }
        let o = &self.opts;
        let row_len = self.stride + 1;
        let mut w = fit_logistic(&p.data, &n.data, &self.used_features(), o.steps, o.l2);
        // [features, row, bias] -> the model's [features, bias] and its row weight.
        let row_weight = w.remove(self.stride);
        // The anomaly gate: prototypes of driven ground, and the similarity where it halves. A
        // prior has none (no gate).
        let (prototypes, min_similarity, gate_keeps) = if prior {
            (Vec::new(), 0.0, 1.0)
        } else {
            let descriptors: Vec<&[f32]> =
                p.data.chunks(row_len).map(|c| &c[..self.dims]).collect();
            let prototypes = spherical_kmeans(&descriptors, o.prototypes.max(1), 15);
            let mut sims: Vec<f32> = descriptors
                .iter()
                .map(|d| nearest_similarity(&prototypes, d))
                .collect();
            sims.sort_by(f32::total_cmp);
            let q = ((1.0 - o.gate_keep) * sims.len() as f64) as usize;
            // The gate halves at s_min: three ramps below the quantile, where it keeps 95 %.
            let min_similarity = sims[q.min(sims.len() - 1)] - 3.0 * crate::learned::S_RAMP;
            let keeps =
                sims.iter().filter(|s| **s >= min_similarity).count() as f64 / sims.len() as f64;
            (prototypes, min_similarity, keeps)
        };
        let mut model = LearnedModel {
            format: crate::learned::FORMAT,
            extractor,
            weights: w,
            row_weight,
            prototypes,
            min_similarity,
            threshold: o.threshold,
            horizon_fraction: if prior { 0.0 } else { self.horizon_fraction },
            training: TrainingSummary::default(),
        };
        // Training accuracy per class: the share of rows the head puts on the right side.
        let accuracy = |data: &[f32], floor: bool| {
            let rows = data.chunks(row_len);
            let n = rows.len().max(1) as f64;
            rows.filter(|r| {
                (model.probability_of(&r[..self.stride], r[self.stride]) >= o.threshold) == floor
            })
            .count() as f64
                / n
        };
        let (pa, na) = (accuracy(&p.data, true), accuracy(&n.data, false));
        model.training = TrainingSummary {
            labels: self.labels,
            runs: self.runs,
            frames: self.frames,
            positive_cells: p.seen,
            negative_cells: n.seen,
            fitted_positive: p.kept(),
            fitted_negative: n.kept(),
            features_s,
            fit_s: started.elapsed().as_secs_f64(),
            positive_accuracy: pa,
            negative_accuracy: na,
            gate_keeps,
        };
        Ok(model)
    }
}

fn nearest_similarity(prototypes: &[Vec<f32>], d: &[f32]) -> f32 {
    prototypes
        .iter()
        .map(|p| dot(p, d))
        .fold(f32::MIN, f32::max)
}

/// Class-balanced logistic regression by full-batch gradient descent with Adam over the rows'
/// values marked in `used` (the others keep weight 0); returns the weights then the bias.
fn fit_logistic(pos: &[f32], neg: &[f32], used: &[bool], steps: usize, l2: f32) -> Vec<f32> {
    let stride = used.len();
    let mut w = vec![0f32; stride + 1];
    let (mut m, mut v) = (vec![0f32; stride + 1], vec![0f32; stride + 1]);
    let (b1, b2, lr) = (0.9f32, 0.999f32, 0.05f32);
    let mut grad = vec![0f32; stride + 1];
    for t in 1..=steps {
        grad.iter_mut().for_each(|g| *g = 0.0);
        for (data, label) in [(pos, 1.0f32), (neg, 0.0f32)] {
            let count = (data.len() / stride).max(1) as f32;
            // Each class weighs half, however many cells it has.
            let scale = 0.5 / count;
            for x in data.chunks(stride) {
                let e = (sigmoid(dot(&w[..stride], x) + w[stride]) - label) * scale;
                for (g, xi) in grad[..stride].iter_mut().zip(x) {
                    *g += e * xi;
                }
                grad[stride] += e;
            }
        }
        for i in 0..=stride {
            if i < stride && !used[i] {
                continue;
            }
            let g = grad[i] + if i < stride { l2 * w[i] } else { 0.0 };
            m[i] = b1 * m[i] + (1.0 - b1) * g;
            v[i] = b2 * v[i] + (1.0 - b2) * g * g;
            let mh = m[i] / (1.0 - b1.powi(t as i32));
            let vh = v[i] / (1.0 - b2.powi(t as i32));
            w[i] -= lr * mh / (vh.sqrt() + 1e-8);
        }
    }
    w
}

/// k-means on the unit sphere (cosine similarity), seeded with evenly spaced samples.
fn spherical_kmeans(points: &[&[f32]], k: usize, iterations: usize) -> Vec<Vec<f32>> {
    let k = k.min(points.len());
    let dims = points[0].len();
    let mut centres: Vec<Vec<f32>> = (0..k)
        .map(|i| points[i * points.len() / k].to_vec())
        .collect();
    let mut assign = vec![0usize; points.len()];
    for _ in 0..iterations {
        for (a, p) in assign.iter_mut().zip(points) {
            *a = (0..k)
                .max_by(|x, y| dot(&centres[*x], p).total_cmp(&dot(&centres[*y], p)))
                .unwrap_or(0);
        }
        let mut sums = vec![vec![0f32; dims]; k];
        for (a, p) in assign.iter().zip(points) {
            sums[*a].iter_mut().zip(*p).for_each(|(s, v)| *s += v);
        }
        for (c, s) in centres.iter_mut().zip(sums) {
            let n = dot(&s, &s).sqrt();
            // An empty cluster keeps its centre.
            if n > 1e-9 {
                *c = s.into_iter().map(|v| v / n).collect();
            }
        }
    }
    centres
}

/// The share of each cell of a `grid` (columns, rows) over a `w x h` mask that is set.
pub fn cell_cover(mask: &[u8], w: usize, h: usize, (cols, rows): (usize, usize)) -> Vec<f64> {
    let (mut on, mut all) = (vec![0usize; cols * rows], vec![0usize; cols * rows]);
    for (k, m) in mask.iter().enumerate() {
        let cell = (k / w) * rows / h * cols + (k % w) * cols / w;
        all[cell] += 1;
        on[cell] += (*m != 0) as usize;
    }
    on.iter()
        .zip(&all)
        .map(|(o, a)| *o as f64 / (*a).max(1) as f64)
        .collect()
}

/// A row-major `cols`-wide grid (of pixels or cells, `channels` values each) mirrored left to
/// right.
pub fn mirrored<T: Copy>(grid: &[T], cols: usize, channels: usize) -> Vec<T> {
    let row = cols * channels;
    let mut out = Vec::with_capacity(grid.len());
    for r in grid.chunks(row) {
        for c in (0..cols).rev() {
            out.extend_from_slice(&r[c * channels..(c + 1) * channels]);
        }
    }
    out
}

/// A uniform sample of at most `cap` rows of a stream (Algorithm R), deterministic per seed.
struct Reservoir {
    cap: usize,
    seen: usize,
    data: Vec<f32>,
    stride: usize,
    state: u64,
}

impl Reservoir {
    fn new(cap: usize, seed: u64) -> Reservoir {
        Reservoir {
            cap: cap.max(1),
            seen: 0,
            data: Vec::new(),
            stride: 0,
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        }
    }

    fn kept(&self) -> usize {
        self.data.len().checked_div(self.stride).unwrap_or(0)
    }

    fn offer(&mut self, row: &[f32]) {
        self.stride = row.len();
        self.seen += 1;
        if self.kept() < self.cap {
            self.data.extend_from_slice(row);
            return;
        }
        // SplitMix64.
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let j = ((z ^ (z >> 31)) % self.seen as u64) as usize;
        if j < self.cap {
            self.data[j * self.stride..(j + 1) * self.stride].copy_from_slice(row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cells of two kinds: "floor" descriptors near one direction, "wall" near another.
    fn cells(n: usize, floor: bool, dims: usize) -> CellFeatures {
        let stride = cell_stride(dims);
        let mut data = Vec::new();
        for i in 0..n {
            let mut d = vec![0.01 * ((i % 7) as f32 - 3.0); dims];
            d[if floor { 0 } else { 1 }] = 1.0;
            d[2 + i % 3] += 0.2;
            let norm = dot(&d, &d).sqrt();
            d.iter_mut().for_each(|v| *v /= norm);
            data.extend(&d);
            data.extend(&d);
            data.extend([0.0; crate::learned::COLOUR]);
        }
        CellFeatures {
            cols: n,
            rows: 1,
            stride,
            data,
        }
    }

    fn stamp(dims: usize) -> ExtractorStamp {
        ExtractorStamp {
            model: "m.onnx".into(),
            sha256: "00".repeat(32),
            input: [8, 8],
            grid: [1, 1],
            dims,
        }
    }

    #[test]
    fn the_head_separates_driven_ground_from_the_sky_and_gates_the_unseen() {
        let dims = 8;
        let mut l = Learner::new(LearnOptions::default(), dims);
        let (floor, wall) = (cells(200, true, dims), cells(200, false, dims));
        l.add(&floor, &[1; 200], &[0; 200]);
        l.add(&wall, &[0; 200], &[1; 200]);
        l.frames = 2;
        let m = l.fit(stamp(dims), 0.0).unwrap();
        assert!(m.training.positive_accuracy > 0.95, "{:?}", m.training);
        assert!(m.training.negative_accuracy > 0.95, "{:?}", m.training);
        let p = m.cell_probabilities(&floor);
        assert!(p.iter().filter(|p| **p >= 0.5).count() > 180);
        // A kind of cell seen in neither class (a crate's side below the horizon) is not floor:
        // the regression alone may score it anywhere, the gate says unseen.
        let mut odd = cells(10, true, dims);
        for k in 0..10 {
            let c = &mut odd.data[k * cell_stride(dims)..k * cell_stride(dims) + 2 * dims];
            c.iter_mut().for_each(|v| *v = 0.0);
            c[dims - 1] = 1.0;
            c[2 * dims - 1] = 1.0;
        }
        assert!(m.cell_probabilities(&odd).iter().all(|p| *p < 0.5));
    }

    /// Cells with one and the same descriptor: floor in the bottom half of the image, not floor
    /// in the top half. Only the row can tell them apart.
    fn ambiguous_frame(dims: usize) -> (CellFeatures, Vec<u8>, Vec<u8>) {
        let (cols, rows) = (10, 20);
        let one = cells(1, true, dims);
        let data = (0..cols * rows).flat_map(|_| one.data.clone()).collect();
        let bottom: Vec<u8> = (0..cols * rows)
            .map(|k| (k / cols >= rows / 2) as u8)
            .collect();
        let top = bottom.iter().map(|b| 1 - b).collect();
        let c = CellFeatures {
            cols,
            rows,
            stride: one.stride,
            data,
        };
        (c, bottom, top)
    }

    #[test]
    fn a_prior_uses_the_row_and_has_no_gate() {
        let dims = 8;
        let (frame, floor, not_floor) = ambiguous_frame(dims);
        let fit = |prior_row| {
            let o = LearnOptions {
                prior_row,
                ..Default::default()
            };
            let mut l = Learner::prior(o, dims);
            l.add(&frame, &floor, &not_floor);
            l.frames = 1;
            l.fit(stamp(dims), 0.0).unwrap()
        };
        let m = fit(true);
        assert!(m.prototypes.is_empty() && m.horizon_fraction == 0.0);
        assert_eq!(m.training.labels, LabelSource::TruthMasks);
        assert!(m.row_weight > 0.0, "{}", m.row_weight);
        let t = &m.training;
        assert!(
            t.positive_accuracy > 0.9 && t.negative_accuracy > 0.9,
            "{t:?}"
        );
        let p = m.cell_probabilities(&frame);
        assert!(p[5] < 0.5 && p[195] >= 0.5, "{} {}", p[5], p[195]);
        // Without the row the two halves cannot be told apart.
        let t = fit(false).training;
        assert!(t.positive_accuracy.min(t.negative_accuracy) < 0.6, "{t:?}");
        // A head without prototypes reads back (a prior), one without row_weight too (older files).
        let path = std::env::temp_dir().join(format!("pixelnav-prior-{}.json", std::process::id()));
        m.save(&path).unwrap();
        assert_eq!(LearnedModel::load(&path).unwrap(), m);
        let old = std::fs::read_to_string(&path)
            .unwrap()
            .replace(&format!("\"row_weight\": {},", m.row_weight), "");
        std::fs::write(&path, old).unwrap();
        let read = LearnedModel::load(&path);
        std::fs::remove_file(&path).unwrap();
        assert_eq!(read.unwrap().row_weight, 0.0);
    }

    #[test]
    fn cell_cover_is_the_share_of_each_cell_set() {
        // 4 x 2 pixels, 2 x 1 cells: the left cell half set, the right one fully.
        let mask = [1, 0, 1, 1, 0, 1, 1, 1];
        assert_eq!(cell_cover(&mask, 4, 2, (2, 1)), vec![0.5, 1.0]);
    }

    #[test]
    fn too_few_labels_are_refused_with_the_reason() {
        let dims = 8;
        let mut l = Learner::new(LearnOptions::default(), dims);
        l.add(&cells(10, true, dims), &[1; 10], &[0; 10]);
        let e = l.fit(stamp(dims), 0.0).unwrap_err();
        assert!(e.contains("driven-ground cells"), "{e}");
    }

    #[test]
    fn mirroring_reverses_each_row_and_keeps_channels_together() {
        let rgb = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12];
        assert_eq!(
            mirrored(&rgb, 2, 3),
            [4, 5, 6, 1, 2, 3, 10, 11, 12, 7, 8, 9]
        );
        assert_eq!(mirrored(&mirrored(&rgb, 2, 3), 2, 3), rgb);
    }

    #[test]
    fn the_reservoir_keeps_a_bounded_uniform_sample() {
        let mut r = Reservoir::new(100, 3);
        for i in 0..10_000 {
            r.offer(&[i as f32]);
        }
        assert_eq!(r.kept(), 100);
        let mean = r.data.iter().sum::<f32>() / 100.0;
        assert!((3000.0..7000.0).contains(&mean), "{mean}");
    }
}
