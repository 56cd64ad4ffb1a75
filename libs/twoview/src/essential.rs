//! The essential matrix from point matches with known intrinsics: normalised 8-point inside
//! RANSAC (Sampson distance), refined on all inliers, decomposed into (R, t) with the cheirality
//! check (the candidate that puts most triangulated points in front of both cameras wins).
//!
//! Conventions, as OpenCV's findEssentialMat + recoverPose: camera coordinates x right, y down,
//! z forward; `x2 = R x1 + t` maps a point from camera 1 to camera 2; `x2^T E x1 = 0`.
//!
//! The relative yaw: positive when camera 2 is turned to the LEFT of camera 1 (counter-clockwise
//! seen from above, the robot-frame convention, z up). A robot at camera 1 that wants to look
//! like camera 2 turns left by that angle.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use pixelnav_camera::Intrinsics;
use serde::{Deserialize, Serialize};

use crate::five_point::five_point;
use crate::sampling::{Sampler, iterations_needed};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoViewConfig {
    /// Sampson distance threshold for inliers, pixels.
    pub threshold_px: f64,
    /// RANSAC stops when this confident that it found the best model.
    pub confidence: f64,
    pub max_iterations: usize,
    /// Iterations run even when the inlier ratio says fewer would do: MSAC keeps improving the
    /// model among the many that fit at small baselines.
    pub min_iterations: usize,
    /// Fewer inliers than this: no pose.
    pub min_inliers: usize,
    pub seed: u64,
    /// Our addition (false: the classic stop, sized for an eight-match sample whatever model is
    /// best): size the adaptive stop for the sample that found the best model, two matches for a
    /// planar one. Several times faster with many outliers (XFeat's matches); on motion that is
    /// not planar (a hand-held camera) it stops before a general model is found.
    pub stop_by_best_sample: bool,
    /// The general model's solver beside the planar one: `eight_point` (linear, eight matches a
    /// sample) or `five_point` (Nistér's minimal solver, what OpenCV samples: an all-inlier
    /// sample of five comes far more often among many outliers).
    pub general_solver: GeneralSolver,
    /// Our addition (false: the best MSAC score wins, planar or general): a general model wins
    /// over the best planar one only when its score beats the planar one's by GRIC's penalty for
    /// its three extra parameters (Torr 1998: ln(4n) per parameter, in units of the noise
    /// variance, here threshold^2 / 2). At small baselines a general model can fit the matches
    /// as well as the true planar motion with a wrong rotation.
    pub select_by_gric: bool,
    /// The camera's downward tilt, radians: not a method setting but the robot file's
    /// `camera.pitch_deg` (the subgoal stage's `for_robot` sets it). A wheeled robot's motion is
    /// planar in the level camera's frame, not in the tilted camera's: planar hypotheses are
    /// made there. 0: the paper's level camera.
    #[serde(skip)]
    pub camera_pitch_rad: f64,
}

/// How RANSAC hypothesises a general essential matrix from a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GeneralSolver {
    /// The normalised 8-point algorithm on eight matches, projected onto the essential manifold.
    #[default]
    EightPoint,
    /// The minimal five-point solver (`five_point.rs`): up to ten models from five matches.
    /// Its samples stop once enough were drawn for the best model's inlier ratio; the planar
    /// ones go on to `min_iterations` (five-point hypotheses cost about 25 us each).
    FivePoint,
}

impl GeneralSolver {
    fn sample_size(self) -> usize {
        match self {
            GeneralSolver::EightPoint => 8,
            GeneralSolver::FivePoint => 5,
        }
    }
}

impl Default for TwoViewConfig {
    fn default() -> Self {
        TwoViewConfig {
            threshold_px: 1.0,
            confidence: 0.999,
            max_iterations: 2000,
            min_iterations: 300,
            min_inliers: 15,
            seed: 7,
            stop_by_best_sample: false,
            general_solver: GeneralSolver::EightPoint,
            select_by_gric: false,
            camera_pitch_rad: 0.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RelativePose {
    pub essential: Matrix3<f64>,
    pub rotation: Matrix3<f64>,
    /// Unit translation (scale is unobservable).
    pub translation: Vector3<f64>,
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    /// Relative yaw, radians, positive = camera 2 turned left of camera 1.
    pub yaw: f64,
    /// Which model the pose comes from.
    pub model: Model,
}

/// The two-view model a pose was estimated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// The essential matrix (the paper): rotation and the direction of travel.
    Essential,
    /// The rotation alone ([`crate::rotation`]): no translation, no bearing.
    Rotation,
}

impl RelativePose {
    /// The same motion in the frame of a level camera, for cameras tilted down by `pitch_rad`:
    /// a robot turns about the vertical, not about the tilted camera's y axis, so its yaw is read
    /// off the levelled rotation (`P^T R P`, `P^T t`, with `P` the tilt).
    pub fn levelled(&self, pitch_rad: f64) -> RelativePose {
        if pitch_rad == 0.0 {
            return self.clone();
        }
        let p = tilt(pitch_rad);
        let rotation = p.transpose() * self.rotation * p;
        RelativePose {
            essential: p.transpose() * self.essential * p,
            rotation,
            translation: p.transpose() * self.translation,
            yaw: yaw_from_rotation(&rotation),
            ..self.clone()
        }
    }

    /// Where camera 2 stands as seen from camera 1: the angle of its centre from the optical
    /// axis on the ground plane, positive to the left, and whether it lies in front of camera 1.
    pub fn bearing(&self) -> (f64, bool) {
        // x2 = R x1 + t, so camera 2's centre in camera-1 coordinates is -R^T t.
        let c2 = -(self.rotation.transpose() * self.translation);
        ((-c2.x).atan2(c2.z), c2.z > 0.0)
    }
}

/// Yaw of a camera-frame rotation `x2 = R x1`: the turn about the vertical axis, positive to the
/// left (camera 2 counter-clockwise from camera 1 seen from above).
pub fn yaw_from_rotation(r: &Matrix3<f64>) -> f64 {
    // Camera 2 turned left by psi about the up axis (-y) gives R = Rot_y(psi), whose first row is
    // (cos psi, 0, sin psi).
    r[(0, 2)].atan2(r[(0, 0)])
}

/// The camera-frame rotation of a view turned left by `yaw` about the vertical axis, the inverse
/// of [`yaw_from_rotation`].
pub fn rotation_from_yaw(yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

pub(crate) fn normalized(k: &Intrinsics, p: (f64, f64)) -> Vector3<f64> {
    let (x, y) = k.undistort_to_normalized(p.0, p.1);
    Vector3::new(x, y, 1.0)
}

/// Matched pixels as rays on the normalised image plane, and the mean focal length (pixels per
/// normalised unit) that turns pixel thresholds into normalised ones.
pub(crate) fn normalized_pairs(
    k: &Intrinsics,
    p1: &[(f64, f64)],
    p2: &[(f64, f64)],
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, f64) {
    let rays = |p: &[(f64, f64)]| p.iter().map(|p| normalized(k, *p)).collect();
    (rays(p1), rays(p2), (k.fx + k.fy) / 2.0)
}

/// Estimates the relative pose from matched pixels `p1[i] <-> p2[i]` of two images taken with
/// the same camera `k`. `None` when fewer than `min_inliers` support a model.
pub fn estimate_relative_pose(
    k: &Intrinsics,
    p1: &[(f64, f64)],
    p2: &[(f64, f64)],
    cfg: &TwoViewConfig,
) -> Option<RelativePose> {
    assert_eq!(p1.len(), p2.len(), "matched point lists");
    if p1.len() < 8 {
        return None;
    }
    let (x1, x2, f) = normalized_pairs(k, p1, p2);
    relative_pose_of_rays(&x1, &x2, f, cfg)
}

/// [`estimate_relative_pose`] on matches already on the normalised image plane (`f`: the focal
/// length that turns the pixel threshold into normalised units).
pub(crate) fn relative_pose_of_rays(
    x1: &[Vector3<f64>],
    x2: &[Vector3<f64>],
    f: f64,
    cfg: &TwoViewConfig,
) -> Option<RelativePose> {
    let n = x1.len();
    if n < 8 {
        return None;
    }
    // A pixel threshold in normalised coordinates; Sampson distance is squared.
    let thr2 = (cfg.threshold_px / f).powi(2);

    let mut sampler = Sampler::new(cfg.seed);
    // MSAC: models are ranked by the truncated sum of squared errors, not only the inlier count,
    // so that of the many near-equivalent models at small baselines the tightest one wins.
    let mut best: Option<(Matrix3<f64>, f64)> = None;
    // With `select_by_gric`, the best planar model too (scored against its own kind).
    let mut best_planar: Option<(Matrix3<f64>, f64)> = None;
    let mut iterations = cfg.max_iterations;
    let mut it = 0;
    let mut sample = [0usize; 8];
    let (mut general_draws, mut general_needed) = (0usize, usize::MAX);
    while it < iterations {
        it += 1;
        sampler.distinct(n, &mut sample);
        // Odd iterations hypothesise planar motion (yaw and a ground-plane translation, what a
        // wheeled robot does) from two matches; even ones the general 8-point model. Planar
        // hypotheses survive near-planar scenes, where the 8-point system degenerates. With the
        // five-point solver, general samples stop once enough were drawn for the best model's
        // inlier ratio (`general_needed`); the cheap planar ones go on to `min_iterations`.
        let planar = it % 2 == 1 || general_draws >= general_needed;
        if !planar {
            general_draws += 1;
        }
        let hypotheses: Vec<Matrix3<f64>> = if planar {
            planar_hypotheses(
                [
                    &x1[sample[0]],
                    &x2[sample[0]],
                    &x1[sample[1]],
                    &x2[sample[1]],
                ],
                cfg.camera_pitch_rad,
            )
        } else {
            match cfg.general_solver {
                GeneralSolver::EightPoint => {
                    let a: Vec<Vector3<f64>> = sample.iter().map(|i| x1[*i]).collect();
                    let b: Vec<Vector3<f64>> = sample.iter().map(|i| x2[*i]).collect();
                    eight_point(&a, &b).into_iter().collect()
                }
                GeneralSolver::FivePoint => five_point(
                    &std::array::from_fn(|k| x1[sample[k]]),
                    &std::array::from_fn(|k| x2[sample[k]]),
                ),
            }
        };
        for e in hypotheses {
            // The score only grows: stop scoring a model once it cannot beat the best.
            let of =
                |b: &Option<(Matrix3<f64>, f64)>| b.as_ref().map_or(f64::INFINITY, |(_, s)| *s);
            // A planar model is scored against the best planar one when GRIC selects at the end.
            let bound = if planar && cfg.select_by_gric {
                of(&best_planar)
            } else {
                of(&best)
            };
            let mut count = 0;
            let mut score = 0.0;
            for i in 0..n {
                let d = sampson2(&e, &x1[i], &x2[i]);
                if d < thr2 {
                    count += 1;
                    score += d;
                } else {
                    score += thr2;
                }
                if score >= bound {
                    break;
                }
            }
            if planar && cfg.select_by_gric && score < of(&best_planar) {
                best_planar = Some((e, score));
            }
            if score < of(&best) {
                best = Some((e, score));
                // Adaptive number of iterations for the observed inlier ratio: enough to draw,
                // with `confidence`, one all-inlier general sample (eight or five matches), or
                // with `stop_by_best_sample` one of the kind that found this model (2 matches
                // for a planar one), which only every other iteration draws.
                let w = count as f64 / n as f64;
                let general = cfg.general_solver.sample_size() as i32;
                let (sample, draws) = match (cfg.stop_by_best_sample, planar) {
                    (false, _) => (general, 1.0),
                    (true, true) => (2, 2.0),
                    (true, false) => (general, 2.0),
                };
                if let Some(need) = iterations_needed(w, sample, cfg.confidence) {
                    let need = draws * need;
                    iterations = iterations.min((need as usize).max(it).max(cfg.min_iterations));
                }
                if cfg.general_solver == GeneralSolver::FivePoint {
                    general_needed = iterations_needed(w, general, cfg.confidence)
                        .map_or(usize::MAX, |n| n as usize);
                }
            }
        }
    }
    let (mut e, general_score) = best?;
    if let Some((planar_e, planar_score)) = best_planar {
        let penalty = 3.0 * (4.0 * n as f64).ln() * thr2 / 2.0;
        if planar_score <= general_score + penalty {
            e = planar_e;
        }
    }
    // Least squares on the inliers, kept only where it scores better: with near-planar scenes
    // the 8-point system is close to degenerate and its least-squares answer can be far worse
    // than the sample that found the inliers.
    let score = |e: &Matrix3<f64>| {
        (0..n)
            .map(|i| sampson2(e, &x1[i], &x2[i]).min(thr2))
            .sum::<f64>()
    };
    let mut best_score = score(&e);
    for _ in 0..2 {
        let inl: Vec<bool> = (0..n)
            .map(|i| sampson2(&e, &x1[i], &x2[i]) < thr2)
            .collect();
        let a: Vec<Vector3<f64>> = (0..n).filter(|i| inl[*i]).map(|i| x1[i]).collect();
        let b: Vec<Vector3<f64>> = (0..n).filter(|i| inl[*i]).map(|i| x2[i]).collect();
        if a.len() < 8 {
            break;
        }
        match eight_point(&a, &b) {
            Some(refined) if score(&refined) < best_score => {
                best_score = score(&refined);
                e = refined;
            }
            _ => break,
        }
    }
    let mut inliers: Vec<bool> = (0..n)
        .map(|i| sampson2(&e, &x1[i], &x2[i]) < thr2)
        .collect();
    let (r, t, _) = recover_pose(&e, x1, x2, &inliers)?;
    // Non-linear refinement of (R, t) on the Sampson error of the inliers: the 8-point solution
    // minimises an algebraic error, which is biased at small baselines.
    let (r, t) = refine(r, t, x1, x2, &inliers, thr2.sqrt() / 2.0);
    let e = skew(&t) * r;
    inliers = (0..n)
        .map(|i| sampson2(&e, &x1[i], &x2[i]) < thr2)
        .collect();
    let (r, t, front) = recover_pose(&e, x1, x2, &inliers)?;
    // Points behind a camera are not inliers of the chosen pose.
    let inlier_count = front.iter().filter(|v| **v).count();
    if inlier_count < cfg.min_inliers {
        return None;
    }
    Some(RelativePose {
        essential: e,
        yaw: yaw_from_rotation(&r),
        rotation: r,
        translation: t,
        inliers: front,
        inlier_count,
        model: Model::Essential,
    })
}

pub(crate) fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

/// Signed Sampson residual (its square is the Sampson distance).
fn sampson_residual(e: &Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ea = e * a;
    let etb = e.transpose() * b;
    b.dot(&ea)
        / (ea.x * ea.x + ea.y * ea.y + etb.x * etb.x + etb.y * etb.y)
            .max(1e-30)
            .sqrt()
}

/// Levenberg-Marquardt over the five degrees of freedom of (R, unit t), with a Cauchy loss of
/// scale `sigma`: a few wrong matches inside the RANSAC threshold must not pull the rotation (at
/// small baselines rotation and translation trade off easily).
fn refine(
    r0: Matrix3<f64>,
    t0: Vector3<f64>,
    x1: &[Vector3<f64>],
    x2: &[Vector3<f64>],
    inliers: &[bool],
    sigma: f64,
) -> (Matrix3<f64>, Vector3<f64>) {
    let idx: Vec<usize> = (0..x1.len()).filter(|i| inliers[*i]).collect();
    if idx.len() < 8 {
        return (r0, t0);
    }
    // A basis of the tangent plane of the unit sphere at t.
    let tangent = |t: &Vector3<f64>| {
        let helper = if t.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let b1 = t.cross(&helper).normalize();
        (b1, t.cross(&b1))
    };
    let apply = |r: &Matrix3<f64>, t: &Vector3<f64>, d: &SVector<f64, 5>| {
        let rot = nalgebra::Rotation3::new(Vector3::new(d[0], d[1], d[2]));
        let (b1, b2) = tangent(t);
        (rot.matrix() * r, (t + b1 * d[3] + b2 * d[4]).normalize())
    };
    let s2 = sigma * sigma;
    let cost = |r: &Matrix3<f64>, t: &Vector3<f64>| {
        let e = skew(t) * r;
        idx.iter()
            .map(|i| (1.0 + sampson_residual(&e, &x1[*i], &x2[*i]).powi(2) / s2).ln())
            .sum::<f64>()
    };
    let (mut r, mut t) = (r0, t0);
    let mut c = cost(&r, &t);
    let mut lambda = 1e-3;
    for _ in 0..30 {
        let e = skew(&t) * r;
        let res: Vec<f64> = idx
            .iter()
            .map(|i| sampson_residual(&e, &x1[*i], &x2[*i]))
            .collect();
        // Numerical Jacobian (5 columns).
        let h = 1e-7;
        let mut jtj = SMatrix::<f64, 5, 5>::zeros();
        let mut jtr = SVector::<f64, 5>::zeros();
        let mut cols = vec![[0.0f64; 5]; idx.len()];
        for p in 0..5 {
            let mut d = SVector::<f64, 5>::zeros();
            d[p] = h;
            let (rp, tp) = apply(&r, &t, &d);
            let ep = skew(&tp) * rp;
            for (k, i) in idx.iter().enumerate() {
                cols[k][p] = (sampson_residual(&ep, &x1[*i], &x2[*i]) - res[k]) / h;
            }
        }
        // Iteratively reweighted: the Cauchy loss as weighted least squares.
        for (k, row) in cols.iter().enumerate() {
            let w = 1.0 / (1.0 + res[k] * res[k] / s2);
            let j = SVector::<f64, 5>::from_column_slice(row);
            jtj += w * j * j.transpose();
            jtr += w * j * res[k];
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for d in 0..5 {
                a[(d, d)] *= 1.0 + lambda;
            }
            let Some(step) = a.lu().solve(&(-jtr)) else {
                break;
            };
            let (rn, tn) = apply(&r, &t, &step);
            let cn = cost(&rn, &tn);
            if cn < c {
                (r, t, c) = (rn, tn, cn);
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (r, t)
}

/// The tilt of a camera pitched down by `pitch_rad`: `x_camera = P x_level`.
fn tilt(pitch_rad: f64) -> Matrix3<f64> {
    let (s, c) = pitch_rad.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// [`planar_two_point`] for a camera tilted down by `pitch_rad`: the rays (a1, b1, a2, b2) are
/// turned into the level camera's frame, where the robot's motion is planar, and each essential
/// matrix back into the camera's (`b^T E a = 0` for `E = P E_level P^T`).
fn planar_hypotheses(rays: [&Vector3<f64>; 4], pitch_rad: f64) -> Vec<Matrix3<f64>> {
    let [a1, b1, a2, b2] = rays;
    if pitch_rad == 0.0 {
        return planar_two_point(a1, b1, a2, b2);
    }
    let p = tilt(pitch_rad);
    let level = |v: &Vector3<f64>| p.transpose() * v;
    planar_two_point(&level(a1), &level(b1), &level(a2), &level(b2))
        .into_iter()
        .map(|e| p * e * p.transpose())
        .collect()
}

/// Essential matrices of planar motion (rotation about the camera's vertical axis, translation in
/// the horizontal plane) through two correspondences: for each yaw, each match constrains the
/// translation direction to a line; the yaws where the two lines agree are the solutions.
fn planar_two_point(
    a1: &Vector3<f64>,
    b1: &Vector3<f64>,
    a2: &Vector3<f64>,
    b2: &Vector3<f64>,
) -> Vec<Matrix3<f64>> {
    // t . (R a x b) = 0 for t = (tx, 0, tz): t is perpendicular to n = (R a x b) in the xz plane.
    let normal = |th: f64, a: &Vector3<f64>, b: &Vector3<f64>| (rotation_from_yaw(th) * a).cross(b);
    let g = |th: f64| {
        let (n1, n2) = (normal(th, a1, b1), normal(th, a2, b2));
        n1.x * n2.z - n1.z * n2.x
    };
    const LIMIT: f64 = 1.2;
    const STEPS: usize = 240;
    let mut out = Vec::new();
    let mut prev = (-LIMIT, g(-LIMIT));
    for i in 1..=STEPS {
        let th = -LIMIT + 2.0 * LIMIT * i as f64 / STEPS as f64;
        let v = g(th);
        if prev.1 == 0.0 || prev.1.signum() != v.signum() {
            let (mut lo, mut hi, mut glo) = (prev.0, th, prev.1);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                let gm = g(mid);
                if gm.signum() == glo.signum() {
                    lo = mid;
                    glo = gm;
                } else {
                    hi = mid;
                }
            }
            let th = 0.5 * (lo + hi);
            let n1 = normal(th, a1, b1);
            let t = Vector3::new(-n1.z, 0.0, n1.x);
            if t.norm() > 1e-12 {
                out.push(skew(&t.normalize()) * rotation_from_yaw(th));
            }
        }
        prev = (th, v);
    }
    out
}

/// Squared Sampson distance of a correspondence to the epipolar constraint.
pub(crate) fn sampson2(e: &Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ea = e * a;
    let etb = e.transpose() * b;
    let num = b.dot(&ea);
    num * num / (ea.x * ea.x + ea.y * ea.y + etb.x * etb.x + etb.y * etb.y).max(1e-30)
}

/// Hartley normalisation: centroid to the origin, mean distance sqrt(2).
fn normalizer(pts: &[Vector3<f64>]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let (cx, cy) = pts.iter().fold((0.0, 0.0), |(x, y), p| (x + p.x, y + p.y));
    let (cx, cy) = (cx / n, cy / n);
    let mean = pts
        .iter()
        .map(|p| ((p.x - cx).powi(2) + (p.y - cy).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let s = if mean > 1e-12 {
        std::f64::consts::SQRT_2 / mean
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
}

/// The normalised 8-point algorithm (least squares for more than 8 points), projected onto the
/// essential manifold (two equal singular values, one zero).
fn eight_point(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Matrix3<f64>> {
    let ta = normalizer(a);
    let tb = normalizer(b);
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (p, q) in a.iter().zip(b) {
        let p = ta * p;
        let q = tb * q;
        let row = SVector::<f64, 9>::from_column_slice(&[
            q.x * p.x,
            q.x * p.y,
            q.x,
            q.y * p.x,
            q.y * p.y,
            q.y,
            p.x,
            p.y,
            1.0,
        ]);
        ata += row * row.transpose();
    }
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let v = eig.eigenvectors.column(imin);
    let en = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    let e = tb.transpose() * en * ta;
    let svd = e.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let s = (svd.singular_values[0] + svd.singular_values[1]) / 2.0;
    if s < 1e-12 {
        return None;
    }
    let e = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt;
    Some(e / e.norm())
}

/// Depth of a point triangulated from two normalised rays (midpoint method), in camera 1 and 2.
fn depths(r: &Matrix3<f64>, t: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> (f64, f64) {
    // Solve s1 * (R a) - s2 * b = -t in least squares.
    let ra = r * a;
    let m11 = ra.dot(&ra);
    let m12 = -ra.dot(b);
    let m22 = b.dot(b);
    let r1 = -ra.dot(t);
    let r2 = b.dot(t);
    let det = m11 * m22 - m12 * m12;
    if det.abs() < 1e-15 {
        return (-1.0, -1.0);
    }
    let s1 = (r1 * m22 - m12 * r2) / det;
    let s2 = (m11 * r2 - m12 * r1) / det;
    (s1 * a.z, s2 * b.z)
}

/// The (R, t) of the four decompositions of E that puts most inliers in front of both cameras,
/// and which inliers that is.
fn recover_pose(
    e: &Matrix3<f64>,
    x1: &[Vector3<f64>],
    x2: &[Vector3<f64>],
    inliers: &[bool],
) -> Option<(Matrix3<f64>, Vector3<f64>, Vec<bool>)> {
    let svd = e.svd(true, true);
    let (mut u, mut vt) = (svd.u?, svd.v_t?);
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let t = u.column(2).into_owned();
    let candidates = [
        (u * w * vt, t),
        (u * w * vt, -t),
        (u * w.transpose() * vt, t),
        (u * w.transpose() * vt, -t),
    ];
    // (R, t, points in front, their count)
    type Candidate = (Matrix3<f64>, Vector3<f64>, Vec<bool>, usize);
    let mut best: Option<Candidate> = None;
    for (r, t) in candidates {
        let front: Vec<bool> = (0..x1.len())
            .map(|i| {
                inliers[i] && {
                    let (d1, d2) = depths(&r, &t, &x1[i], &x2[i]);
                    d1 > 0.0 && d2 > 0.0
                }
            })
            .collect();
        let c = front.iter().filter(|v| **v).count();
        if best.as_ref().is_none_or(|b| c > b.3) {
            best = Some((r, t, front, c));
        }
    }
    best.map(|(r, t, f, _)| (r, t, f))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The camera and the matched pixels in image 1 and image 2.
    pub(crate) type Scene = (Intrinsics, Vec<(f64, f64)>, Vec<(f64, f64)>);

    /// Points in front of camera 1, seen from a camera 2 that moved forward (0.5 m) and right
    /// (0.2 m) and turned left by `yaw` (counter-clockwise from above).
    fn scene(yaw: f64, noise_px: f64, outliers: usize) -> Scene {
        scene_with(yaw, Vector3::new(0.2, 0.0, 0.5), noise_px, outliers)
    }

    /// 200 points 3-11 m in front of camera 1, seen from a camera 2 whose centre is `c2` in
    /// camera-1 coordinates, turned left by `yaw`; `outliers` of them matched to random pixels.
    pub(crate) fn scene_with(yaw: f64, c2: Vector3<f64>, noise_px: f64, outliers: usize) -> Scene {
        // Turning left about the up axis (-y) by yaw: camera 2's axes in camera 1 are Rot_y(-yaw).
        scene_moved(rotation_from_yaw(-yaw), c2, noise_px, outliers)
    }

    /// As [`scene_with`], camera 2's axes in camera 1 given as `q`.
    fn scene_moved(q: Matrix3<f64>, c2: Vector3<f64>, noise_px: f64, outliers: usize) -> Scene {
        let k = Intrinsics::from_hfov(320, 240, 90.0);
        let r = q.transpose();
        let mut s = 12345u64;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 100_000) as f64 / 100_000.0
        };
        let (mut p1, mut p2) = (Vec::new(), Vec::new());
        while p1.len() < 200 {
            let x = Vector3::new(rnd() * 8.0 - 4.0, rnd() * 3.0 - 1.5, 3.0 + rnd() * 8.0);
            let y = r * (x - c2);
            if y.z <= 0.5 {
                continue;
            }
            let proj = |v: Vector3<f64>| (k.fx * v.x / v.z + k.cx, k.fy * v.y / v.z + k.cy);
            let (a, b) = (proj(x), proj(y));
            let inside = |p: (f64, f64)| p.0 >= 0.0 && p.1 >= 0.0 && p.0 < 320.0 && p.1 < 240.0;
            if !inside(a) || !inside(b) {
                continue;
            }
            p1.push((
                a.0 + noise_px * (rnd() - 0.5),
                a.1 + noise_px * (rnd() - 0.5),
            ));
            p2.push((
                b.0 + noise_px * (rnd() - 0.5),
                b.1 + noise_px * (rnd() - 0.5),
            ));
        }
        for p in p2.iter_mut().take(outliers) {
            *p = (rnd() * 320.0, rnd() * 240.0);
        }
        (k, p1, p2)
    }

    #[test]
    fn the_five_point_solver_finds_a_hand_held_motion_among_sixty_percent_outliers() {
        // Camera 2 rose 0.25 m as well as moving: no planar hypothesis explains it, and at 40 %
        // inliers an all-inlier eight-match sample comes once in about 1500 draws. With GRIC's
        // model selection too: the planar models that fit part of the matches must not win.
        for (yaw_deg, select_by_gric) in [-28.0f64, -6.0, 12.0, 25.0]
            .into_iter()
            .flat_map(|y| [(y, false), (y, true)])
        {
            let cfg = TwoViewConfig {
                general_solver: GeneralSolver::FivePoint,
                select_by_gric,
                ..TwoViewConfig::default()
            };
            let yaw = yaw_deg.to_radians();
            let (k, p1, p2) = scene_with(yaw, Vector3::new(0.6, -0.25, 0.4), 0.5, 120);
            let pose = estimate_relative_pose(&k, &p1, &p2, &cfg).expect("a pose");
            assert!(
                (pose.yaw - yaw).abs().to_degrees() < 1.0,
                "yaw {yaw_deg}, GRIC {select_by_gric}: estimated {:.2}",
                pose.yaw.to_degrees()
            );
            // 80 true inliers (the eight-point default keeps 29-70 of them here and misses the
            // yaw by 2.5-6 degrees).
            assert!(pose.inlier_count >= 75, "{} inliers", pose.inlier_count);
        }
    }

    #[test]
    fn planar_hypotheses_of_a_tilted_camera_hold_its_true_motion() {
        // A camera 5 deg down on a robot that turns 10 deg and drives 0.4 m: with the tilt, one
        // planar hypothesis through two exact matches is the true essential matrix; made in the
        // tilted camera's own frame, none is.
        let pitch = 5f64.to_radians();
        let p = tilt(pitch);
        let q = p * rotation_from_yaw(-10f64.to_radians()) * p.transpose();
        let c2 = p * Vector3::new(0.1, 0.0, 0.4);
        let (k, p1, p2) = scene_moved(q, c2, 0.0, 0);
        let (x1, x2, _) = normalized_pairs(&k, &p1[..2], &p2[..2]);
        let truth = skew(&(-(q.transpose() * c2)).normalize()) * q.transpose();
        let closest = |hypotheses: Vec<Matrix3<f64>>| {
            hypotheses
                .iter()
                .map(|e| {
                    let e = e / e.norm() * truth.norm();
                    (e - truth).norm().min((e + truth).norm()) / truth.norm()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let rays = [&x1[0], &x2[0], &x1[1], &x2[1]];
        assert!(closest(planar_hypotheses(rays, pitch)) < 1e-6);
        assert!(closest(planar_hypotheses(rays, 0.0)) > 1e-3);
    }

    #[test]
    fn gric_keeps_the_yaw_of_a_camera_tilted_down_on_a_robot_turning_on_the_floor() {
        // A camera pitched down 5 or 10 deg on a robot that turns and drives 0.3-0.6 m: the
        // planar hypotheses (rotation about the camera's own vertical) are only near the motion.
        for pitch_deg in [5.0f64, 10.0] {
            let (s, c) = pitch_deg.to_radians().sin_cos();
            let tilt = Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
            for (yaw_deg, ahead) in [(-15.0f64, 0.3), (-4.0, 0.6), (8.0, 0.4), (18.0, 0.5)] {
                let yaw = yaw_deg.to_radians();
                let q = tilt * rotation_from_yaw(-yaw) * tilt.transpose();
                let c2 = tilt * Vector3::new(0.1, 0.0, ahead);
                let (k, p1, p2) = scene_moved(q, c2, 0.5, 20);
                for select_by_gric in [false, true] {
                    let cfg = TwoViewConfig {
                        general_solver: GeneralSolver::FivePoint,
                        select_by_gric,
                        ..TwoViewConfig::default()
                    };
                    let pose = estimate_relative_pose(&k, &p1, &p2, &cfg).expect("a pose");
                    let got = pose.levelled(pitch_deg.to_radians()).yaw;
                    assert!(
                        (got - yaw).abs().to_degrees() < 0.5,
                        "pitch {pitch_deg}, yaw {yaw_deg}, GRIC {select_by_gric}: {:.2}",
                        got.to_degrees()
                    );
                }
            }
        }
    }

    #[test]
    fn a_tilted_camera_turning_about_the_vertical_gives_the_robots_yaw_once_levelled() {
        let (yaw, pitch) = (0.3_f64, 8f64.to_radians());
        let (s, c) = pitch.sin_cos();
        let tilt = Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
        // The robot turns by `yaw` and drives ahead; the tilted camera sees P R P^T, P t.
        let level = RelativePose {
            essential: Matrix3::zeros(),
            rotation: rotation_from_yaw(yaw),
            translation: Vector3::new(0.0, 0.0, -1.0),
            inliers: vec![],
            inlier_count: 0,
            yaw,
            model: Model::Essential,
        };
        let seen = RelativePose {
            rotation: tilt * level.rotation * tilt.transpose(),
            translation: tilt * level.translation,
            yaw: yaw_from_rotation(&(tilt * level.rotation * tilt.transpose())),
            ..level.clone()
        };
        assert!(
            (seen.yaw - yaw).abs() > 1e-4,
            "the tilted camera's own yaw is off"
        );
        let back = seen.levelled(pitch);
        assert!((back.yaw - yaw).abs() < 1e-12, "{}", back.yaw);
        assert!((back.translation - level.translation).norm() < 1e-12);
        assert_eq!(seen.levelled(0.0), seen);
    }

    #[test]
    fn recovers_yaw_sign_and_magnitude_with_noise_and_outliers() {
        // Both stops: the scene's motion is planar, so the early one must find it too.
        for (yaw_deg, stop_by_best_sample) in [-25.0f64, -8.0, 0.0, 5.0, 20.0]
            .into_iter()
            .flat_map(|y| [(y, false), (y, true)])
        {
            let (k, p1, p2) = scene(yaw_deg.to_radians(), 0.5, 40);
            let cfg = TwoViewConfig {
                stop_by_best_sample,
                ..TwoViewConfig::default()
            };
            let pose = estimate_relative_pose(&k, &p1, &p2, &cfg).unwrap();
            let err = (pose.yaw.to_degrees() - yaw_deg).abs();
            assert!(
                err < 1.0,
                "yaw {yaw_deg}, stop by best sample {stop_by_best_sample}: estimated {:.2}",
                pose.yaw.to_degrees()
            );
            assert!(
                pose.inlier_count >= 140 && pose.inlier_count <= 165,
                "{}",
                pose.inlier_count
            );
            // The translation points forward-right (camera 1 -> 2, in camera 2's frame it is -R c2).
            assert!(pose.translation.norm() > 0.99);
            let (bearing, ahead) = pose.bearing();
            let truth = (-0.2f64).atan2(0.5);
            assert!(
                ahead && (bearing - truth).abs() < 4f64.to_radians(),
                "yaw {yaw_deg}: bearing {:.1} deg, true {:.1}",
                bearing.to_degrees(),
                truth.to_degrees()
            );
        }
    }

    #[test]
    fn too_few_matches_give_no_pose() {
        let (k, p1, p2) = scene(0.1, 0.5, 0);
        assert!(
            estimate_relative_pose(&k, &p1[..7], &p2[..7], &TwoViewConfig::default()).is_none()
        );
    }
}
