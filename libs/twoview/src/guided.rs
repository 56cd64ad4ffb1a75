//! Not in the paper: guided matching. Once a first pose is known, every keypoint is matched
//! again among the keypoints of the other image that its geometry allows (within a band of the
//! epipolar line, or near where the rotation carries it). Lowe's ratio then compares a keypoint's
//! best candidate with the second best of that small set, not of the whole image, so repeated
//! texture elsewhere (a wall of equal windows, a tiled floor) no longer discards a good match; on
//! wide baselines, where few matches survive the unguided test, this is where the inliers come
//! from.

use nalgebra::Vector3;
use pixelnav_camera::Intrinsics;
use serde::{Deserialize, Serialize};

use crate::essential::{Model, RelativePose, normalized};
use crate::matching::{Match, MatchConfig, mutual_best};

/// `[subgoal.guided]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidedConfig {
    /// Off: the matches of the unguided test alone (the paper).
    pub enabled: bool,
    /// A candidate lies within this many pixels of where the pose puts it (Sampson distance for
    /// the essential matrix, transfer error for a rotation).
    pub threshold_px: f64,
    /// Lowe's ratio among the candidates (1 disables it).
    pub ratio: f32,
    /// Least cosine similarity of a match.
    pub min_similarity: f32,
}

impl Default for GuidedConfig {
    fn default() -> Self {
        GuidedConfig {
            enabled: false,
            threshold_px: 3.0,
            ratio: 0.95,
            min_similarity: 0.5,
        }
    }
}

impl GuidedConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        pixelnav_config::check_positive(&[("subgoal.guided.threshold_px", self.threshold_px)])?;
        pixelnav_config::check(
            self.ratio > 0.0 && self.ratio <= 1.0,
            "subgoal.guided.ratio",
            format!("must be in (0, 1], got {}", self.ratio),
        )?;
        pixelnav_config::check(
            (-1.0..=1.0).contains(&self.min_similarity),
            "subgoal.guided.min_similarity",
            format!("must be in [-1, 1], got {}", self.min_similarity),
        )
    }
}

/// Mutual best matches between keypoints `pa` (descriptors `da`, image 1) and `pb` (`db`, image
/// 2) among the pairs that `pose` allows within `threshold_px`.
pub fn guided_matches(
    k: &Intrinsics,
    pose: &RelativePose,
    (pa, da): (&[(f64, f64)], &[f32]),
    (pb, db): (&[(f64, f64)], &[f32]),
    dim: usize,
    cfg: &GuidedConfig,
) -> Vec<Match> {
    let (na, nb) = (pa.len(), pb.len());
    if na == 0 || nb == 0 || da.len() != na * dim || db.len() != nb * dim {
        return Vec::new();
    }
    let f = (k.fx + k.fy) / 2.0;
    let thr2 = (cfg.threshold_px / f).powi(2);
    let xb: Vec<Vector3<f64>> = pb.iter().map(|p| normalized(k, *p)).collect();
    // Per keypoint of image 1 what the gate needs: its epipolar line in image 2, or where the
    // rotation carries it; per keypoint of image 2, the line in image 1 (Sampson's denominator).
    let gate: Box<dyn Fn(usize, usize) -> bool> = match pose.model {
        Model::Essential => {
            let e = pose.essential;
            let lines: Vec<Vector3<f64>> = pa.iter().map(|p| e * normalized(k, *p)).collect();
            let back: Vec<Vector3<f64>> = xb.iter().map(|b| e.transpose() * b).collect();
            Box::new(move |i, j| {
                let (l, m) = (&lines[i], &back[j]);
                let num = xb[j].dot(l);
                num * num < thr2 * (l.x * l.x + l.y * l.y + m.x * m.x + m.y * m.y)
            })
        }
        Model::Rotation => {
            let to: Vec<Option<(f64, f64)>> = pa
                .iter()
                .map(|p| {
                    let q = pose.rotation * normalized(k, *p);
                    (q.z > 1e-9).then(|| (q.x / q.z, q.y / q.z))
                })
                .collect();
            Box::new(move |i, j| {
                to[i].is_some_and(|(x, y)| (x - xb[j].x).powi(2) + (y - xb[j].y).powi(2) < thr2)
            })
        }
    };
    let near = MatchConfig {
        ratio: cfg.ratio,
        min_similarity: cfg.min_similarity,
    };
    mutual_best(da, db, dim, &near, gate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::essential::tests::scene_with;
    use crate::{TwoViewConfig, estimate_relative_pose};

    /// Unit descriptors in `dim` dimensions, keypoint `i` of both images alike, every keypoint
    /// also much like its neighbour `i ^ 1` (repeated texture).
    fn repeated_texture(n: usize, dim: usize) -> (Vec<f32>, Vec<f32>) {
        let mut s = 99u64;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 10_000) as f32 / 10_000.0 - 0.5
        };
        let base: Vec<Vec<f32>> = (0..n / 2)
            .map(|_| (0..dim).map(|_| rnd()).collect())
            .collect();
        let mut make = |i: usize| {
            let v: Vec<f32> = base[i / 2].iter().map(|x| x + 0.08 * rnd()).collect();
            let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.into_iter().map(|x| x / norm).collect::<Vec<f32>>()
        };
        let a: Vec<f32> = (0..n).flat_map(&mut make).collect();
        let b: Vec<f32> = (0..n).flat_map(&mut make).collect();
        (a, b)
    }

    #[test]
    fn geometry_rescues_matches_that_repeated_texture_hides() {
        let yaw = 0.25_f64;
        let (k, p1, p2) = scene_with(yaw, Vector3::new(0.3, 0.0, 0.5), 0.5, 0);
        let dim = 32;
        let (da, db) = repeated_texture(p1.len(), dim);
        let unguided = crate::matching::mutual_nearest(
            &da,
            &db,
            dim,
            &crate::matching::MatchConfig::default(),
        );
        let pose = estimate_relative_pose(&k, &p1, &p2, &TwoViewConfig::default()).unwrap();
        let cfg = GuidedConfig {
            enabled: true,
            ..Default::default()
        };
        let guided = guided_matches(&k, &pose, (&p1, &da), (&p2, &db), dim, &cfg);
        let right = |m: &[Match]| m.iter().filter(|m| m.a == m.b).count();
        assert!(
            right(&guided) >= 2 * right(&unguided).max(20),
            "guided {} right of {}, unguided {} of {}",
            right(&guided),
            guided.len(),
            right(&unguided),
            unguided.len()
        );
        assert!(right(&guided) * 10 >= guided.len() * 9, "mostly right");
    }
}
