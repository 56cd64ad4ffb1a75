//! Learning the head of [`crate::learned`] from labelled cells: positives are the driven
//! footprint ([`crate::labels`]), negatives the image above the horizon. Cells below the horizon
//! that were never driven over are left out (unknown); the anomaly gate decides about them.

use pixelnav_camera::GroundCamera;
use pixelnav_geometry::pose::Pose;
use pixelnav_inference::InferenceError;
use serde::{Deserialize, Serialize};

use crate::labels::above_horizon_cells;
use crate::learned::{
    CellFeatures, DenseFeatures, ExtractorStamp, LearnedModel, TrainingSummary, cell_stride, dot,
    sigmoid,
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
        }
    }
}

/// Collects labelled cells frame by frame, then fits.
pub struct Learner {
    opts: LearnOptions,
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
    pub fn new(opts: LearnOptions, dims: usize) -> Learner {
        Learner {
            opts,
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
        self.add(cells, &positive, &negative);
        if o.mirror {
            let flipped = features.cells(&mirrored(rgb, w, 3), w, h)?;
            self.add(
                &flipped,
                &mirrored(&positive, grid.0, 1),
                &mirrored(&negative, grid.0, 1),
            );
        }
        if self.frames == 0 {
            self.horizon_fraction = o.horizon_fraction(camera);
        }
        self.frames += 1;
        Ok((positive, negative))
    }

    /// One frame's cells with its labels (1 = positive / negative, per cell). The caller counts
    /// `frames` (a mirrored copy is no new frame).
    pub fn add(&mut self, cells: &CellFeatures, positive: &[u8], negative: &[u8]) {
        assert_eq!(cells.stride, self.stride, "cell feature size");
        for k in 0..cells.len() {
            if positive[k] != 0 {
                self.positives.offer(cells.cell(k));
            } else if negative[k] != 0 {
                self.negatives.offer(cells.cell(k));
            }
        }
    }

    pub fn fit(self, extractor: ExtractorStamp, features_s: f64) -> Result<LearnedModel, String> {
        let started = std::time::Instant::now();
        let (p, n) = (&self.positives, &self.negatives);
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
        let weights = fit_logistic(&p.data, &n.data, self.stride, o.steps, o.l2);
        let descriptors: Vec<&[f32]> = p
            .data
            .chunks(self.stride)
            .map(|c| &c[..self.dims])
            .collect();
        let prototypes = spherical_kmeans(&descriptors, o.prototypes.max(1), 15);
        let mut sims: Vec<f32> = descriptors
            .iter()
            .map(|d| nearest_similarity(&prototypes, d))
            .collect();
        sims.sort_by(f32::total_cmp);
        let q = ((1.0 - o.gate_keep) * sims.len() as f64) as usize;
        // The gate halves at s_min: three ramps below the quantile, where it keeps 95 %.
        let min_similarity = sims[q.min(sims.len() - 1)] - 3.0 * crate::learned::S_RAMP;
        let mut model = LearnedModel {
            format: crate::learned::FORMAT,
            extractor,
            weights,
            prototypes,
            min_similarity,
            threshold: o.threshold,
            horizon_fraction: self.horizon_fraction,
            training: TrainingSummary::default(),
        };
        let accuracy = |data: &[f32], want: bool| {
            let cells = CellFeatures {
                cols: data.len() / self.stride,
                rows: 1,
                stride: self.stride,
                data: data.to_vec(),
            };
            let probs = model.cell_probabilities(&cells);
            probs
                .iter()
                .filter(|q| (**q >= o.threshold) == want)
                .count() as f64
                / probs.len() as f64
        };
        let (pa, na) = (accuracy(&p.data, true), accuracy(&n.data, false));
        model.training = TrainingSummary {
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
            gate_keeps: sims.iter().filter(|s| **s >= min_similarity).count() as f64
                / sims.len() as f64,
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

/// Class-balanced logistic regression by full-batch gradient descent with Adam; returns the
/// weights then the bias.
fn fit_logistic(pos: &[f32], neg: &[f32], stride: usize, steps: usize, l2: f32) -> Vec<f32> {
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
