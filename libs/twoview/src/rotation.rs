//! Not in the paper: the rotation-only model `x2 ~ R x1` (an infinite homography), for views
//! taken from (nearly) the same place. There the translation is unobservable, the essential
//! matrix is degenerate and its rotation is fitted to noise; the rotation alone is well posed.
//! A robot turning on the spot, or a subgoal image taken where the robot stands, is that case.
//!
//! [`estimate_motion`] fits both models and keeps the one with the lower GRIC (Torr, "Geometric
//! motion segmentation and model selection", 1998): the robust sum of residuals plus a penalty
//! for the model's dimension and parameters, so that the essential matrix wins only where the
//! parallax it explains is worth its two extra degrees of freedom.

use nalgebra::{Matrix3, Vector3};
use pixelnav_camera::Intrinsics;
use serde::{Deserialize, Serialize};

use crate::essential::{
    Model, RelativePose, TwoViewConfig, estimate_relative_pose, normalized_pairs,
    relative_pose_of_rays, sampson2, yaw_from_rotation,
};
use crate::sampling::{Sampler, iterations_needed};

/// `[subgoal.rotation_only]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotationOnlyConfig {
    /// Off: the essential matrix alone (the paper).
    pub enabled: bool,
    /// Transfer error (pixels, image 1 rotated into image 2) below which a match is an inlier.
    pub threshold_px: f64,
    /// The matches' noise (pixels, one image) that GRIC weighs both models' residuals by.
    pub sigma_px: f64,
    pub max_iterations: usize,
}

impl Default for RotationOnlyConfig {
    fn default() -> Self {
        RotationOnlyConfig {
            enabled: false,
            threshold_px: 2.0,
            sigma_px: 1.0,
            max_iterations: 500,
        }
    }
}

impl RotationOnlyConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        pixelnav_config::check_positive(&[
            ("subgoal.rotation_only.threshold_px", self.threshold_px),
            ("subgoal.rotation_only.sigma_px", self.sigma_px),
        ])?;
        pixelnav_config::check(
            self.max_iterations > 0,
            "subgoal.rotation_only.max_iterations",
            "must be at least 1",
        )
    }
}

/// The rotation that best maps the bearings `a` onto `b` in least squares (Kabsch).
fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Matrix3<f64>> {
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += q.normalize() * p.normalize().transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    // Two bearings determine a rotation only when they are not parallel.
    if svd.singular_values[1] < 1e-9 {
        return None;
    }
    let d = (u * vt).determinant().signum();
    Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt)
}

/// Squared transfer error (normalised units) of `a` rotated by `r` against `b`.
fn transfer2(r: &Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let p = r * a;
    if p.z <= 1e-9 {
        return f64::INFINITY;
    }
    (p.x / p.z - b.x).powi(2) + (p.y / p.z - b.y).powi(2)
}

/// A rotation fitted to all matches: the matrix, which matches are inliers, and how many.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationFit {
    pub rotation: Matrix3<f64>,
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
}

/// The rotation-only model by RANSAC (two-match Kabsch samples, MSAC scoring), refined by
/// least squares on its inliers. `None` with fewer than `min_inliers` of `two_view`.
pub fn estimate_rotation(
    k: &Intrinsics,
    p1: &[(f64, f64)],
    p2: &[(f64, f64)],
    two_view: &TwoViewConfig,
    cfg: &RotationOnlyConfig,
) -> Option<RotationFit> {
    assert_eq!(p1.len(), p2.len(), "matched point lists");
    let (x1, x2, f) = normalized_pairs(k, p1, p2);
    rotation_of_rays(&x1, &x2, f, two_view, cfg)
}

/// [`estimate_rotation`] on matches already on the normalised image plane.
fn rotation_of_rays(
    x1: &[Vector3<f64>],
    x2: &[Vector3<f64>],
    f: f64,
    two_view: &TwoViewConfig,
    cfg: &RotationOnlyConfig,
) -> Option<RotationFit> {
    let n = x1.len();
    if n < 2 {
        return None;
    }
    let thr2 = (cfg.threshold_px / f).powi(2);
    let score = |r: &Matrix3<f64>| {
        (0..n)
            .map(|i| transfer2(r, &x1[i], &x2[i]).min(thr2))
            .sum::<f64>()
    };
    let mut sampler = Sampler::new(two_view.seed);
    let mut sample = [0usize; 2];
    let mut best: Option<(Matrix3<f64>, f64)> = None;
    let mut iterations = cfg.max_iterations;
    let mut it = 0;
    while it < iterations {
        it += 1;
        sampler.distinct(n, &mut sample);
        let Some(r) = kabsch(
            &[x1[sample[0]], x1[sample[1]]],
            &[x2[sample[0]], x2[sample[1]]],
        ) else {
            continue;
        };
        let s = score(&r);
        if best.as_ref().is_none_or(|(_, b)| s < *b) {
            let count = (0..n)
                .filter(|i| transfer2(&r, &x1[*i], &x2[*i]) < thr2)
                .count();
            best = Some((r, s));
            if let Some(need) = iterations_needed(count as f64 / n as f64, 2, two_view.confidence) {
                iterations = iterations.min((need as usize).max(it));
            }
        }
    }
    let (mut r, mut best_score) = best?;
    let inliers_of = |r: &Matrix3<f64>| -> Vec<bool> {
        (0..n)
            .map(|i| transfer2(r, &x1[i], &x2[i]) < thr2)
            .collect()
    };
    for _ in 0..3 {
        let inl = inliers_of(&r);
        let a: Vec<Vector3<f64>> = (0..n).filter(|i| inl[*i]).map(|i| x1[i]).collect();
        let b: Vec<Vector3<f64>> = (0..n).filter(|i| inl[*i]).map(|i| x2[i]).collect();
        match kabsch(&a, &b) {
            Some(refined) if score(&refined) < best_score => {
                best_score = score(&refined);
                r = refined;
            }
            _ => break,
        }
    }
    let inliers = inliers_of(&r);
    let inlier_count = inliers.iter().filter(|v| **v).count();
    (inlier_count >= two_view.min_inliers).then_some(RotationFit {
        rotation: r,
        inliers,
        inlier_count,
    })
}

/// Torr's GRIC of a model with residuals `e2` (squared, in units of the noise variance), data
/// of dimension r = 4 (two image points), a model manifold of dimension `d` and `k` parameters.
fn gric(e2: impl Iterator<Item = f64>, n: usize, d: f64, k: f64) -> f64 {
    const R: f64 = 4.0;
    let cap = 2.0 * (R - d);
    e2.map(|e| e.min(cap)).sum::<f64>() + R.ln() * d * n as f64 + (R * n as f64).ln() * k
}

/// The relative pose of the better model: the essential matrix (the paper) or, with
/// `rotation.enabled`, the rotation alone where GRIC prefers it (a rotation-only pose has no
/// translation, hence no bearing).
pub fn estimate_motion(
    k: &Intrinsics,
    p1: &[(f64, f64)],
    p2: &[(f64, f64)],
    two_view: &TwoViewConfig,
    rotation: &RotationOnlyConfig,
) -> Option<RelativePose> {
    if !rotation.enabled {
        return estimate_relative_pose(k, p1, p2, two_view);
    }
    assert_eq!(p1.len(), p2.len(), "matched point lists");
    let (x1, x2, f) = normalized_pairs(k, p1, p2);
    let essential = relative_pose_of_rays(&x1, &x2, f, two_view);
    let Some(rot) = rotation_of_rays(&x1, &x2, f, two_view, rotation) else {
        return essential;
    };
    let as_pose = |rot: RotationFit| RelativePose {
        essential: Matrix3::zeros(),
        yaw: yaw_from_rotation(&rot.rotation),
        rotation: rot.rotation,
        translation: Vector3::zeros(),
        inliers: rot.inliers,
        inlier_count: rot.inlier_count,
        model: Model::Rotation,
    };
    let Some(e) = essential else {
        return Some(as_pose(rot));
    };
    let var = (rotation.sigma_px / f).powi(2);
    let n = x1.len();
    // The Sampson distance approximates the distance to the model in the four-dimensional space
    // of a match; the transfer error puts all of it in image 2, about twice that (squared).
    let gric_e = gric(
        (0..n).map(|i| sampson2(&e.essential, &x1[i], &x2[i]) / var),
        n,
        3.0,
        5.0,
    );
    let gric_r = gric(
        (0..n).map(|i| transfer2(&rot.rotation, &x1[i], &x2[i]) / (2.0 * var)),
        n,
        2.0,
        3.0,
    );
    Some(if gric_r < gric_e { as_pose(rot) } else { e })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::essential::tests::scene_with;

    fn cfg() -> RotationOnlyConfig {
        RotationOnlyConfig {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn a_pure_rotation_is_recovered_and_chosen_over_the_essential_matrix() {
        let yaw = 0.3_f64;
        let (k, p1, p2) = scene_with(yaw, Vector3::zeros(), 0.5, 20);
        let tv = TwoViewConfig::default();
        let fit = estimate_rotation(&k, &p1, &p2, &tv, &cfg()).expect("a rotation");
        assert!((yaw_from_rotation(&fit.rotation) - yaw).abs() < 0.3_f64.to_radians());
        let pose = estimate_motion(&k, &p1, &p2, &tv, &cfg()).expect("a pose");
        assert_eq!(pose.model, Model::Rotation);
        assert!((pose.yaw - yaw).abs() < 0.3_f64.to_radians());
        assert!(!pose.bearing().1, "no translation, no place to head for");
        // Switched off, the essential matrix answers as before.
        let off = RotationOnlyConfig::default();
        let essential = estimate_motion(&k, &p1, &p2, &tv, &off).expect("a pose");
        assert_eq!(essential.model, Model::Essential);
    }

    #[test]
    fn parallax_keeps_the_essential_matrix() {
        // A metre to the left and forward among points 3-11 m away: the rotation cannot explain
        // the parallax.
        let yaw = -0.2_f64;
        let (k, p1, p2) = scene_with(yaw, Vector3::new(-0.8, 0.0, 0.6), 0.5, 20);
        let tv = TwoViewConfig::default();
        let pose = estimate_motion(&k, &p1, &p2, &tv, &cfg()).expect("a pose");
        assert_eq!(pose.model, Model::Essential);
        assert!((pose.yaw - yaw).abs() < 1.0_f64.to_radians());
    }

    #[test]
    fn bad_settings_name_their_key() {
        let bad = RotationOnlyConfig {
            sigma_px: 0.0,
            ..cfg()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.starts_with("subgoal.rotation_only.sigma_px:"), "{e}");
    }
}
