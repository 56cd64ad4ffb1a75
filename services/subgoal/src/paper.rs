//! The paper's subgoal pixel selection (section 3.4), and nothing else.
//!
//! Given the observation O_t, the subgoal image V^sg_t and the traversable mask T_t:
//!
//! | step of section 3.4 | written as | function |
//! |---|---|---|
//! | keypoints of O_t and V^sg_t matched (SuperGlue in the paper; mutual nearest neighbours of unit descriptors here) | M = {(x_i, x'_i)} | [`two_view`] |
//! | essential matrix by RANSAC, same camera K | x'^T K^-T E K^-1 x = 0 | [`two_view`] (`pixelnav_twoview`) |
//! | rotation from E, its yaw component | E = [t]x R,  alpha_t = yaw(R) | [`relative_yaw`] |
//! | a ray through T_t at angle alpha_t from the bottom centre | r(s) = (c_x, H) + s (-sin alpha_t, -cos alpha_t) | [`select_pixel`] |
//! | its segment in T_t up to the mask's upper border | [s_0, s_1] = {s : r(s) in T_t} | [`select_pixel`] |
//! | the pixel at about 2/3 of the segment | p^sg_t = r(s_0 + 2/3 (s_1 - s_0)) | [`select_pixel`] |
//! | no crossing: the mask pixel closest to the ray | p^sg_t = argmin_{p in T_t} dist(p, r) | [`select_pixel`] (`nearest_to_ray`) |
//!
//! alpha_t is positive for a turn to the left. The section gives no numbers beyond "about 2/3";
//! the count of matches below which no yaw is reported, the clamp of alpha and the two
//! alternatives of [`RayMode`] and [`SegmentMode`] are this implementation's (the defaults are
//! the paper's reading). Everything the project adds on top lives in its own module
//! (`fallback`, `bearing`, `hold`, `detour`), switched on in its own `[subgoal.*]` table.

use pixelnav_camera::Intrinsics;
use pixelnav_twoview::matching::{Match, MatchConfig, mutual_nearest};
use pixelnav_twoview::{RelativePose, TwoViewConfig, estimate_relative_pose};
use serde::{Deserialize, Serialize};

use crate::floor::FloorView;

/// The paper's keys of `[subgoal]` (its top level).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PaperConfig {
    pub matching: MatchConfig,
    pub two_view: TwoViewConfig,
    /// Fewer mutual matches than this: no yaw (reported, not guessed).
    pub min_matches: usize,
    /// Where on the traced segment the subgoal pixel lies (the paper: about 2/3).
    pub fraction: f64,
    /// `image`: a straight image ray from the bottom centre at angle alpha from the vertical (the
    /// paper's heuristic); `ground`: the image of the ground ray at heading alpha, a vertical line
    /// at u = cx - fx tan(alpha).
    pub ray: RayMode,
    /// Turns larger than this are clamped (the ray would leave the image sideways).
    pub max_alpha_deg: f64,
    /// Which part of the ray is "the segment": `full` runs from the first traversable pixel to
    /// the upper border of the mask along the whole ray (past obstacles standing on the floor);
    /// `first` stops at the first non-traversable pixel.
    pub segment: SegmentMode,
}

impl Default for PaperConfig {
    fn default() -> Self {
        PaperConfig {
            matching: MatchConfig::default(),
            two_view: TwoViewConfig::default(),
            min_matches: 20,
            fraction: 2.0 / 3.0,
            ray: RayMode::Image,
            max_alpha_deg: 60.0,
            segment: SegmentMode::Full,
        }
    }
}

impl PaperConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        use pixelnav_config::check;
        check(
            (0.0..=1.0).contains(&self.fraction),
            "subgoal.fraction",
            format!(
                "must be in [0, 1] (a point of the segment), got {}",
                self.fraction
            ),
        )?;
        check(
            self.max_alpha_deg > 0.0 && self.max_alpha_deg < 90.0,
            "subgoal.max_alpha_deg",
            format!("must be in (0, 90) degrees, got {}", self.max_alpha_deg),
        )
    }

    /// Enough mutual matches to estimate a pose from (never fewer than the 8 of the solver).
    fn enough_matches(&self, n: usize) -> bool {
        n >= self.min_matches.max(8)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentMode {
    Full,
    First,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RayMode {
    Image,
    Ground,
}

/// Keypoints (x, y) and unit descriptors (n x dim) of one image.
#[derive(Debug, Clone, Copy)]
pub struct Features<'a> {
    pub points: &'a [(f64, f64)],
    pub descriptors: &'a [f32],
    pub dim: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YawStatus {
    Ok,
    TooFewMatches,
    TooFewInliers,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Yaw {
    /// Radians, positive = the subgoal view is turned left of the current one.
    pub alpha: f64,
    /// Radians, positive = left: where the subgoal image was taken, seen from here; `None`
    /// without a pose or when that place lies behind the camera.
    pub bearing: Option<f64>,
    pub matches: usize,
    pub inliers: usize,
    pub status: YawStatus,
}

/// The matches between two images and the pose from them.
pub struct TwoView {
    /// Mutual nearest neighbours (`a` indexes the current image, `b` the subgoal image).
    pub matches: Vec<Match>,
    /// `None` with too few matches (not tried) or when RANSAC found no pose.
    pub pose: Option<RelativePose>,
}

/// Matches between the current image and the subgoal image (same camera `k`) and, with enough
/// of them, the relative pose from the essential matrix.
pub fn two_view(
    k: &Intrinsics,
    current: &Features,
    subgoal: &Features,
    cfg: &PaperConfig,
) -> TwoView {
    let matches = match_keypoints(current, subgoal, cfg);
    pose_from_matches(k, current, subgoal, matches, cfg, &estimate_relative_pose)
}

/// Mutual nearest neighbours of the two images' descriptors (`a` indexes the current image).
pub fn match_keypoints(current: &Features, subgoal: &Features, cfg: &PaperConfig) -> Vec<Match> {
    mutual_nearest(
        current.descriptors,
        subgoal.descriptors,
        current.dim,
        &cfg.matching,
    )
}

/// A relative-pose estimator: the camera, matched pixels of image 1 and 2, RANSAC's settings.
pub type Estimator<'a> =
    &'a dyn Fn(&Intrinsics, &[(f64, f64)], &[(f64, f64)], &TwoViewConfig) -> Option<RelativePose>;

/// `matches` and, with enough of them, the pose `estimate` finds from them.
pub fn pose_from_matches(
    k: &Intrinsics,
    current: &Features,
    subgoal: &Features,
    matches: Vec<Match>,
    cfg: &PaperConfig,
    estimate: Estimator,
) -> TwoView {
    if !cfg.enough_matches(matches.len()) {
        return TwoView {
            matches,
            pose: None,
        };
    }
    let p1: Vec<(f64, f64)> = matches.iter().map(|m| current.points[m.a]).collect();
    let p2: Vec<(f64, f64)> = matches.iter().map(|m| subgoal.points[m.b]).collect();
    let pose = estimate(k, &p1, &p2, &cfg.two_view);
    TwoView { matches, pose }
}

/// alpha between the current image and the subgoal image (same camera `k`).
pub fn relative_yaw(
    k: &Intrinsics,
    current: &Features,
    subgoal: &Features,
    cfg: &PaperConfig,
) -> Yaw {
    yaw_of(&two_view(k, current, subgoal, cfg), cfg)
}

/// alpha from the matches and pose of [`two_view`].
pub fn yaw_of(tv: &TwoView, cfg: &PaperConfig) -> Yaw {
    let matches = tv.matches.len();
    match &tv.pose {
        Some(pose) => Yaw {
            alpha: pose.yaw,
            bearing: Some(pose.bearing()).filter(|b| b.1).map(|b| b.0),
            matches,
            inliers: pose.inlier_count,
            status: YawStatus::Ok,
        },
        None => Yaw {
            alpha: 0.0,
            bearing: None,
            matches,
            inliers: 0,
            status: if cfg.enough_matches(matches) {
                YawStatus::TooFewInliers
            } else {
                YawStatus::TooFewMatches
            },
        },
    }
}

/// The chosen pixel and how it was found (for pictures).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelChoice {
    pub u: f64,
    pub v: f64,
    /// Where the ray starts and the direction it runs (unit, pixels).
    pub origin: (f64, f64),
    pub direction: (f64, f64),
    /// The traversable segment along the ray (start, end), if the ray crossed the mask.
    pub segment: Option<((f64, f64), (f64, f64))>,
    /// Where the ray's first traversable run ends: how far the way is actually open (with
    /// `segment = full` the segment runs on past obstacles to floor seen beyond them).
    pub open_end: Option<(f64, f64)>,
}

/// The subgoal pixel for heading change `alpha` in the mask of `view`. `None` if the mask has
/// no traversable pixel.
pub fn select_pixel(view: &FloorView, alpha: f64, cfg: &PaperConfig) -> Option<PixelChoice> {
    select_pixel_where(view, alpha, cfg, |_| true)
}

/// [`select_pixel`] where a sample of the ray counts as traversable only if `clear` also holds
/// for it (an extension's test, see `detour`; the paper has none). The mask pixel nearest to a
/// ray that crosses none is the paper's, without `clear`.
pub fn select_pixel_where(
    view: &FloorView,
    alpha: f64,
    cfg: &PaperConfig,
    clear: impl Fn((f64, f64)) -> bool,
) -> Option<PixelChoice> {
    let FloorView {
        mask,
        width: w,
        height: h,
        ..
    } = *view;
    let k = view.k();
    assert_eq!(mask.len(), w * h, "mask size");
    let a = alpha.clamp(
        -cfg.max_alpha_deg.to_radians(),
        cfg.max_alpha_deg.to_radians(),
    );
    let (origin, direction) = match cfg.ray {
        RayMode::Image => ((k.cx, h as f64 - 0.5), (-a.sin(), -a.cos())),
        RayMode::Ground => ((k.cx - k.fx * a.tan(), h as f64 - 0.5), (0.0, -1.0)),
    };
    let px = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < w
            && (y as usize) < h
            && mask[y as usize * w + x as usize] != 0
    };
    let at = |p: (f64, f64)| px(p.0.floor() as i64, p.1.floor() as i64) && clear(p);
    // March in half-pixel steps from the first traversable pixel to the upper border: the last
    // traversable pixel of the ray (`full`) or of its first traversable run (`first`).
    let step = 0.5;
    let pt = |t: f64| (origin.0 + direction.0 * t, origin.1 + direction.1 * t);
    let mut on = Vec::new();
    let mut start = None;
    let mut end = None;
    let mut open_end = None;
    let mut t = 0.0;
    loop {
        let p = pt(t);
        if p.0 < 0.0 || p.1 < 0.0 || p.0 >= w as f64 || p.1 >= h as f64 {
            break;
        }
        let inside = at(p);
        on.push(inside);
        if inside {
            start.get_or_insert(t);
            end = Some(t);
        } else if start.is_some() {
            open_end.get_or_insert(end.unwrap_or(t));
            if cfg.segment == SegmentMode::First {
                break;
            }
        }
        t += step;
    }
    if let (Some(s), Some(e)) = (start, end) {
        let mut f = s + cfg.fraction * (e - s);
        // The subgoal pixel belongs to the mask: off it (inside an obstacle), take the nearest
        // traversable sample of the ray.
        let idx = |t: f64| (t / step).round() as usize;
        if !on.get(idx(f)).copied().unwrap_or(false) {
            let i0 = idx(f) as i64;
            if let Some(k) = (1..on.len() as i64).find_map(|d| {
                [i0 - d, i0 + d]
                    .into_iter()
                    .find(|i| *i >= 0 && (*i as usize) < on.len() && on[*i as usize])
            }) {
                f = k as f64 * step;
            }
        }
        let (u, v) = pt(f);
        return Some(PixelChoice {
            u,
            v,
            origin,
            direction,
            segment: Some((pt(s), pt(e))),
            open_end: Some(pt(open_end.unwrap_or(e))),
        });
    }
    nearest_to_ray(mask, w, h, origin, direction).map(|(u, v)| PixelChoice {
        u,
        v,
        origin,
        direction,
        segment: None,
        open_end: None,
    })
}

/// No crossing: the centre of the traversable pixel nearest to the ray (a half-line from
/// `origin`).
fn nearest_to_ray(
    mask: &[u8],
    w: usize,
    h: usize,
    origin: (f64, f64),
    direction: (f64, f64),
) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64, f64)> = None;
    for y in 0..h {
        for x in 0..w {
            if mask[y * w + x] == 0 {
                continue;
            }
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let (dx, dy) = (px - origin.0, py - origin.1);
            let along = (dx * direction.0 + dy * direction.1).max(0.0);
            let (qx, qy) = (
                origin.0 + direction.0 * along,
                origin.1 + direction.1 * along,
            );
            let d2 = (px - qx).powi(2) + (py - qy).powi(2);
            if best.is_none_or(|b| d2 < b.2) {
                best = Some((px, py, d2));
            }
        }
    }
    best.map(|(u, v, _)| (u, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{k, mask, view};

    #[test]
    fn straight_ahead_takes_two_thirds_of_the_vertical_run() {
        // Traversable rows 10..30 (the bottom 20 rows).
        let (w, h) = (40, 30);
        let m = mask(w, h, |_, y| y >= 10);
        let c = select_pixel(&view(&m, w, h, &k()), 0.0, &PaperConfig::default()).unwrap();
        let ((_, y0), (_, y1)) = c.segment.unwrap();
        assert!(
            (y0 - 29.5).abs() < 0.6 && (y1 - 10.0).abs() < 0.6,
            "{y0} {y1}"
        );
        assert!((c.u - 20.0).abs() < 1e-9);
        assert!((c.v - (y0 + (y1 - y0) * 2.0 / 3.0)).abs() < 1e-9);
    }

    #[test]
    fn the_full_segment_reaches_past_an_obstacle_on_the_floor() {
        // Floor from row 10 down, with a box (not traversable) on rows 18..22 across the ray.
        let (w, h) = (40, 30);
        let m = mask(w, h, |_, y| y >= 10 && !(18..22).contains(&y));
        let full = select_pixel(&view(&m, w, h, &k()), 0.0, &PaperConfig::default()).unwrap();
        let ((_, y0), (_, y1)) = full.segment.unwrap();
        assert!(
            (y1 - 10.0).abs() < 0.6,
            "the segment ends at the mask's upper border: {y1}"
        );
        assert!(y0 > 29.0);
        assert_eq!(
            m[(full.v as usize) * w + full.u as usize],
            1,
            "the pixel is on the mask"
        );
        let first = select_pixel(
            &view(&m, w, h, &k()),
            0.0,
            &PaperConfig {
                segment: SegmentMode::First,
                ..PaperConfig::default()
            },
        )
        .unwrap();
        assert!(
            first.segment.unwrap().1.1 >= 21.5,
            "first run stops at the box"
        );
    }

    #[test]
    fn a_left_turn_tilts_the_ray_left_and_a_blocked_ray_takes_the_nearest_mask_pixel() {
        let (w, h) = (40, 30);
        let cfg = PaperConfig::default();
        let m = mask(w, h, |_, y| y >= 10);
        let c = select_pixel(&view(&m, w, h, &k()), 0.4, &cfg).unwrap();
        assert!(c.u < 20.0, "left turn, pixel left of centre: {}", c.u);
        // Only a patch on the right is traversable; the ray (straight up) misses it.
        let m = mask(w, h, |x, y| (20..25).contains(&y) && (30..35).contains(&x));
        let c = select_pixel(&view(&m, w, h, &k()), 0.0, &cfg).unwrap();
        assert!(c.segment.is_none());
        assert_eq!(c.u, 30.5, "the patch column nearest the vertical ray");
        assert!((20.0..25.0).contains(&c.v));
        let empty = vec![0u8; w * h];
        assert!(select_pixel(&view(&empty, w, h, &k()), 0.0, &cfg).is_none());
    }
}
