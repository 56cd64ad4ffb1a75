//! Subgoal pixel selection (paper section 3.4).
//!
//! 1. alpha: the relative yaw from the current frame to the subgoal image, from mutual-nearest
//!    matches and the essential matrix ([`relative_yaw`]); positive = turn left.
//! 2. A ray leaves the bottom centre of the image at angle alpha from the vertical (tilted left for
//!    a left turn) and is traced through the traversability mask to the mask's upper border; the
//!    subgoal pixel is the point at `fraction` (about 2/3) of that segment, away from the
//!    "dangerous" mask edge ([`select_pixel`]).
//! 3. If the ray crosses no traversable pixel, the mask pixel nearest to the ray is taken.

pub mod service;

use pixelnav_camera::Intrinsics;
use pixelnav_graph::{Graph, node_ahead};
use pixelnav_twoview::matching::{MatchConfig, mutual_nearest};
use pixelnav_twoview::{TwoViewConfig, estimate_relative_pose};
use serde::{Deserialize, Serialize};

/// The `[subgoal]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubgoalConfig {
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
    /// Not in the paper (0 = off): when the traced segment ends nearer than
    /// `detour_min_depth_m` (an obstacle blocks the direction), rays up to this many degrees to
    /// either side are tried, nearest first, and the first that reaches that far is used.
    pub detour_deg: f64,
    /// Not in the paper (0 = off): a ray sample counts as traversable only if no obstacle edge of
    /// the mask lies within this distance (metres, on the ground) of it: rays then keep the
    /// robot's width clear of obstacles.
    pub ray_clearance_m: f64,
    pub detour_step_deg: f64,
    pub detour_min_depth_m: f64,
    /// Not in the paper: while a detour lasts, search its side first (see [`choose_pixel`]).
    pub detour_keep_side: bool,
    /// A detour ray must also stay open this far (metres) beyond where the way along alpha is
    /// blocked: open just as far, it may end at the next obstacle behind the first.
    pub detour_past_m: f64,
    /// Not in the paper (0 = the paper's yaw alone): steer this fraction of the way from the
    /// relative yaw toward the bearing of the place the subgoal image was taken (from the
    /// two-view translation). The yaw alone keeps a robot parallel to the taught route however
    /// far beside it a detour or a cut corner left it; the bearing points back onto the route.
    pub bearing_gain: f64,
    /// Not in the paper (0 = the subgoal image's own place): the bearing is taken to the path
    /// node this many metres ahead of the localized node instead (needs metric teach poses).
    /// The subgoal node lies a few tenths of a metre ahead; from beside the route its place is
    /// abeam and its bearing says little. Steering toward a point farther along the route is
    /// pure pursuit: the offset decays over about this distance.
    pub bearing_lookahead_m: f64,
    /// A localizer behind the robot puts that node beside or behind it, where no bearing is
    /// taken: then the nodes at 2x, 3x, ... the lookahead are tried, up to this many in all.
    pub bearing_tries: usize,
    /// Not in the paper (0 = off): no bearing pull while a detour is in progress, nor until the
    /// robot has driven this far (odometry, metres) from where the last one was taken. The
    /// obstacle passed has left the camera's view by then; pulled back toward the route as soon
    /// as the way along alpha is open, the robot clipped the crate's far corner.
    pub bearing_after_detour_m: f64,
    /// Not in the paper (0 = off): when the subgoal image cannot be matched, try this many nodes
    /// on the path back toward the robot (they overlap more with the current view).
    pub fallback_nodes: usize,
    /// Not in the paper (0 = off): when no yaw can be estimated, the last one, if at most this
    /// old (seconds of capture time), still places the pixel on the current mask, turned by the
    /// heading change the odometry reports since. The status reports the failure all the same.
    /// (A robot turning to pass an obstacle often faces a wall the subgoal image does not show.)
    pub hold_alpha_s: f64,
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

impl Default for SubgoalConfig {
    fn default() -> Self {
        SubgoalConfig {
            matching: MatchConfig::default(),
            two_view: TwoViewConfig::default(),
            min_matches: 20,
            fraction: 2.0 / 3.0,
            ray: RayMode::Image,
            max_alpha_deg: 60.0,
            segment: SegmentMode::Full,
            detour_deg: 0.0,
            ray_clearance_m: 0.0,
            detour_step_deg: 5.0,
            detour_min_depth_m: 2.0,
            detour_keep_side: false,
            detour_past_m: 0.0,
            bearing_gain: 0.0,
            bearing_lookahead_m: 0.0,
            bearing_tries: 3,
            bearing_after_detour_m: 0.0,
            fallback_nodes: 0,
            hold_alpha_s: 0.0,
        }
    }
}

impl pixelnav_config::Section for SubgoalConfig {
    const NAME: &'static str = "subgoal";

    /// Values the selection cannot work with, named by their key in `[subgoal]`.
    fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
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
        )?;
        check(
            (0.0..=1.0).contains(&self.bearing_gain),
            "subgoal.bearing_gain",
            format!(
                "must be in [0, 1] (0 = the yaw, 1 = the bearing), got {}",
                self.bearing_gain
            ),
        )?;
        for (field, v) in [
            ("subgoal.bearing_lookahead_m", self.bearing_lookahead_m),
            (
                "subgoal.bearing_after_detour_m",
                self.bearing_after_detour_m,
            ),
            ("subgoal.detour_deg", self.detour_deg),
            ("subgoal.ray_clearance_m", self.ray_clearance_m),
            ("subgoal.detour_min_depth_m", self.detour_min_depth_m),
            ("subgoal.detour_past_m", self.detour_past_m),
            ("subgoal.hold_alpha_s", self.hold_alpha_s),
        ] {
            check(
                v.is_finite() && v >= 0.0,
                field,
                format!("must be >= 0 (0 = off), got {v}"),
            )?;
        }
        check(
            self.detour_step_deg.is_finite() && self.detour_step_deg > 0.0,
            "subgoal.detour_step_deg",
            format!("must be positive, got {}", self.detour_step_deg),
        )?;
        check(
            self.bearing_lookahead_m == 0.0 || self.bearing_tries >= 1,
            "subgoal.bearing_tries",
            "must be at least 1 when bearing_lookahead_m is set",
        )?;
        Ok(())
    }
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

impl Yaw {
    /// The heading change the ray is drawn for: the paper's alpha, turned `bearing_gain` of the
    /// way toward the bearing of the subgoal's place where that is known.
    pub fn steering(&self, cfg: &SubgoalConfig) -> f64 {
        match self.bearing {
            Some(b) if cfg.bearing_gain != 0.0 => {
                let d = (b - self.alpha).sin().atan2((b - self.alpha).cos());
                self.alpha + cfg.bearing_gain * d
            }
            _ => self.alpha,
        }
    }
}

/// The place whose bearing pulls `yaw` (from `yaw_node`), as (node, bearing): none without a
/// good yaw, with `bearing_gain` 0 or while `allowed` is false (held off after a detour: then
/// not the yaw node's own place either); with a lookahead, the first of `ahead()` whose
/// `bearing_of` is known; without, the yaw node's own place.
pub fn bearing_pull(
    cfg: &SubgoalConfig,
    yaw: &Yaw,
    yaw_node: u32,
    allowed: bool,
    ahead: impl FnOnce() -> Vec<u32>,
    mut bearing_of: impl FnMut(u32) -> Option<f64>,
) -> Option<(u32, f64)> {
    if yaw.status != YawStatus::Ok || cfg.bearing_gain == 0.0 || !allowed {
        return None;
    }
    if cfg.bearing_lookahead_m > 0.0 {
        ahead()
            .into_iter()
            .find_map(|n| bearing_of(n).map(|b| (n, b)))
    } else {
        yaw.bearing.map(|b| (yaw_node, b))
    }
}

/// The nodes whose place the bearing may be taken to, in order: those of `path` (localized
/// node to goal) first at least `metres`, 2 x `metres`, ... (`tries` of them) along it, beyond
/// `yaw_node` (the node the yaw came from; a bearing no farther says nothing new).
pub fn bearing_nodes(
    graph: &Graph,
    path: &[u32],
    yaw_node: u32,
    metres: f64,
    tries: usize,
) -> Vec<u32> {
    let at = |n: u32| path.iter().position(|p| *p == n);
    let mut out: Vec<u32> = Vec::new();
    for k in 1..=tries {
        if let Some(a) = node_ahead(graph, path, metres * k as f64)
            && at(a) > at(yaw_node)
            && !out.contains(&a)
        {
            out.push(a);
        }
    }
    out
}

/// Keypoints (x, y) and unit descriptors (n x dim) of one image.
pub struct Features<'a> {
    pub points: &'a [(f64, f64)],
    pub descriptors: &'a [f32],
    pub dim: usize,
}

/// alpha between the current image and the subgoal image (same camera `k`).
pub fn relative_yaw(
    k: &Intrinsics,
    current: &Features,
    subgoal: &Features,
    cfg: &SubgoalConfig,
) -> Yaw {
    let m = mutual_nearest(
        current.descriptors,
        subgoal.descriptors,
        current.dim,
        &cfg.matching,
    );
    if m.len() < cfg.min_matches.max(8) {
        return Yaw {
            alpha: 0.0,
            bearing: None,
            matches: m.len(),
            inliers: 0,
            status: YawStatus::TooFewMatches,
        };
    }
    let p1: Vec<(f64, f64)> = m.iter().map(|m| current.points[m.a]).collect();
    let p2: Vec<(f64, f64)> = m.iter().map(|m| subgoal.points[m.b]).collect();
    match estimate_relative_pose(k, &p1, &p2, &cfg.two_view) {
        Some(pose) => Yaw {
            alpha: pose.yaw,
            bearing: Some(pose.bearing()).filter(|b| b.1).map(|b| b.0),
            matches: m.len(),
            inliers: pose.inlier_count,
            status: YawStatus::Ok,
        },
        None => Yaw {
            alpha: 0.0,
            bearing: None,
            matches: m.len(),
            inliers: 0,
            status: YawStatus::TooFewInliers,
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

/// The side a detour passes an obstacle on, as seen by the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// The subgoal pixel for heading change `alpha` in a `w x h` mask (1 = traversable), with the
/// camera `k` at the mask's resolution, `camera_height_m` above the floor. `None` if the mask has
/// no traversable pixel.
pub fn select_pixel(
    mask: &[u8],
    w: usize,
    h: usize,
    k: &Intrinsics,
    camera_height_m: f64,
    alpha: f64,
    cfg: &SubgoalConfig,
) -> Option<PixelChoice> {
    let view = FloorView {
        mask,
        width: w,
        height: h,
        k,
        camera_height_m,
    };
    pixel_along(&view, &clearance_edges(&view, cfg), alpha, cfg)
}

/// With a clearance, a ray sample counts only if no obstacle edge of the mask is nearer than
/// ray_clearance_m to its ground point: the robot's width stays clear (0: the pixel itself, as
/// in the paper). The edges of one mask serve every ray of a detour search.
fn clearance_edges(view: &FloorView, cfg: &SubgoalConfig) -> Vec<(f64, f64)> {
    if cfg.ray_clearance_m > 0.0 {
        obstacle_edges(
            view.mask,
            view.width,
            view.height,
            view.k,
            view.camera_height_m,
        )
    } else {
        Vec::new()
    }
}

/// [`select_pixel`] with the mask's obstacle edges already found.
fn pixel_along(
    view: &FloorView,
    obstacles: &[(f64, f64)],
    alpha: f64,
    cfg: &SubgoalConfig,
) -> Option<PixelChoice> {
    let FloorView {
        mask,
        width: w,
        height: h,
        k,
        camera_height_m,
    } = *view;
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
    let clear2 = cfg.ray_clearance_m * cfg.ray_clearance_m;
    let at = |p: (f64, f64)| -> bool {
        let (x, y) = (p.0.floor() as i64, p.1.floor() as i64);
        if !px(x, y) {
            return false;
        }
        if obstacles.is_empty() {
            return true;
        }
        match ground(k, camera_height_m, p) {
            Some(g) => obstacles
                .iter()
                .all(|o| (o.0 - g.0).powi(2) + (o.1 - g.1).powi(2) >= clear2),
            None => true,
        }
    };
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
    // No crossing: the traversable pixel nearest to the ray (a half-line from the origin).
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
    best.map(|(u, v, _)| PixelChoice {
        u,
        v,
        origin,
        direction,
        segment: None,
        open_end: None,
    })
}

/// The ground point (forward, left) of an ideal-camera pixel below the horizon.
fn ground(k: &Intrinsics, h: f64, p: (f64, f64)) -> Option<(f64, f64)> {
    let dv = p.1 - k.cy;
    if dv <= 1e-9 {
        return None;
    }
    let x = k.fy * h / dv;
    Some((x, -(p.0 - k.cx) * x / k.fx))
}

/// Ground points of the obstacle edges of a mask: non-traversable pixels next to traversable
/// ones, away from the image border (where the image ends, not the floor).
fn obstacle_edges(
    mask: &[u8],
    w: usize,
    h: usize,
    k: &Intrinsics,
    camera_height_m: f64,
) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            if mask[y * w + x] != 0 {
                continue;
            }
            let near =
                mask[y * w + x - 1] != 0 || mask[y * w + x + 1] != 0 || mask[(y + 1) * w + x] != 0;
            if near && let Some(g) = ground(k, camera_height_m, (x as f64 + 0.5, y as f64 + 1.0)) {
                out.push(g);
            }
        }
    }
    out
}

/// Ground depth of the image row `v` for a camera `h` metres above the floor (infinite at and
/// above the horizon).
fn row_depth(k: &Intrinsics, h: f64, v: f64) -> f64 {
    if v <= k.cy {
        f64::INFINITY
    } else {
        k.fy * h / (v - k.cy)
    }
}

/// A traversability mask (1 = traversable) and the camera it was seen with, at its resolution.
#[derive(Debug, Clone, Copy)]
pub struct FloorView<'a> {
    pub mask: &'a [u8],
    pub width: usize,
    pub height: usize,
    pub k: &'a Intrinsics,
    pub camera_height_m: f64,
}

/// [`select_pixel`], plus the detour search when the way along alpha is blocked. Returns the
/// choice and the angle it was made for.
///
/// A detour starts when the segment along alpha ends near (an obstacle hides the floor beyond
/// it); a low mark on the floor, or a false one in a learned mask, leaves floor in sight beyond
/// and starts none. A side ray must be open (its first traversable run,
/// [`PixelChoice::open_end`]) that far: a ray through a gap too narrow for the robot often sees
/// floor beyond the gap, and taking it steers the robot into the gap. `keep` is the side of the
/// previous detour: with
/// `detour_keep_side` its rays are all tried before the other side's, so the robot does not
/// swing from one side of an obstacle to the other as its view changes.
pub fn choose_pixel(
    view: &FloorView,
    alpha: f64,
    keep: Option<Side>,
    cfg: &SubgoalConfig,
) -> Option<(PixelChoice, f64)> {
    let (k, camera_height_m) = (view.k, view.camera_height_m);
    let edges = clearance_edges(view, cfg);
    let first = pixel_along(view, &edges, alpha, cfg)?;
    let depth = |end: Option<(f64, f64)>| {
        end.map(|e| row_depth(k, camera_height_m, e.1))
            .unwrap_or(0.0)
    };
    let seen = |c: &PixelChoice| depth(c.segment.map(|(_, e)| e));
    let reach = |c: &PixelChoice| depth(c.open_end);
    if cfg.detour_deg <= 0.0 || seen(&first) >= cfg.detour_min_depth_m {
        return Some((first, alpha));
    }
    let needed = cfg
        .detour_min_depth_m
        .max(seen(&first) + cfg.detour_past_m.max(0.0));
    let step = cfg.detour_step_deg.max(0.5).to_radians();
    let steps = (cfg.detour_deg.to_radians() / step + 1e-9).floor() as usize;
    let ray = |i: usize, side: Side| match side {
        Side::Left => alpha + i as f64 * step,
        Side::Right => alpha - i as f64 * step,
    };
    // Nearest first, left before right at equal angles; the kept side entirely first.
    let order: Vec<(usize, Side)> = match keep.filter(|_| cfg.detour_keep_side) {
        Some(s) => {
            let other = if s == Side::Left {
                Side::Right
            } else {
                Side::Left
            };
            (1..=steps)
                .map(|i| (i, s))
                .chain((1..=steps).map(|i| (i, other)))
                .collect()
        }
        None => (1..=steps)
            .flat_map(|i| [(i, Side::Left), (i, Side::Right)])
            .collect(),
    };
    let mut best = (first, alpha);
    for (i, side) in order {
        let a = ray(i, side);
        if let Some(c) = pixel_along(view, &edges, a, cfg) {
            if reach(&c) >= needed {
                return Some((c, a));
            }
            if reach(&c) > reach(&best.0) {
                best = (c, a);
            }
        }
    }
    Some(best)
}

/// Whether the bearing may pull now: holds it off during a detour and for
/// `bearing_after_detour_m` of driving after (see [`SubgoalConfig::bearing_after_detour_m`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BearingHold {
    detouring: bool,
    /// Odometry position (x, y) where the last detour ray was chosen.
    last_detour_at: Option<(f64, f64)>,
}

impl BearingHold {
    /// Records this frame's choice: a detour ray (`detouring`) or not, at odometry position `at`.
    pub fn record(&mut self, detouring: bool, at: Option<(f64, f64)>) {
        self.detouring = detouring;
        if detouring && at.is_some() {
            self.last_detour_at = at;
        }
    }

    /// Whether the bearing may pull with the robot at `now`. Without odometry only the detour
    /// in progress holds it off.
    pub fn allows(&self, cfg: &SubgoalConfig, now: Option<(f64, f64)>) -> bool {
        if cfg.bearing_after_detour_m == 0.0 {
            return true;
        }
        if self.detouring {
            return false;
        }
        match (self.last_detour_at, now) {
            (Some(a), Some(b)) => (a.0 - b.0).hypot(a.1 - b.1) >= cfg.bearing_after_detour_m,
            _ => true,
        }
    }
}

/// The side of `alpha` a detour ray at `chosen` lies on (`None`: no detour).
pub fn detour_side(alpha: f64, chosen: f64) -> Option<Side> {
    match chosen - alpha {
        d if d > 1e-9 => Some(Side::Left),
        d if d < -1e-9 => Some(Side::Right),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        Intrinsics::from_hfov(40, 30, 90.0)
    }

    /// A `w x h` mask, 1 where `traversable(x, y)`.
    fn mask(w: usize, h: usize, traversable: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        (0..w * h)
            .map(|i| traversable(i % w, i / w) as u8)
            .collect()
    }

    fn view<'a>(mask: &'a [u8], width: usize, height: usize, k: &'a Intrinsics) -> FloorView<'a> {
        FloorView {
            mask,
            width,
            height,
            k,
            camera_height_m: 0.5,
        }
    }

    #[test]
    fn straight_ahead_takes_two_thirds_of_the_vertical_run() {
        // Traversable rows 10..30 (the bottom 20 rows).
        let (w, h) = (40, 30);
        let m = mask(w, h, |_, y| y >= 10);
        let c = select_pixel(&m, w, h, &k(), 0.5, 0.0, &SubgoalConfig::default()).unwrap();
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
        let full = select_pixel(&m, w, h, &k(), 0.5, 0.0, &SubgoalConfig::default()).unwrap();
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
            &m,
            w,
            h,
            &k(),
            0.5,
            0.0,
            &SubgoalConfig {
                segment: SegmentMode::First,
                ..SubgoalConfig::default()
            },
        )
        .unwrap();
        assert!(
            first.segment.unwrap().1.1 >= 21.5,
            "first run stops at the box"
        );
    }

    #[test]
    fn a_blocked_direction_detours_to_the_nearest_open_ray() {
        // Floor everywhere below the horizon row 15, except a box in the centre columns 18..22
        // from row 15 to row 25: straight ahead is blocked close by.
        let (w, h) = (40, 30);
        let m = mask(w, h, |x, y| y >= 15 && !((18..22).contains(&x) && y < 25));
        let cfg = SubgoalConfig {
            detour_deg: 40.0,
            detour_min_depth_m: 1.5,
            ..SubgoalConfig::default()
        };
        let (c, a) = choose_pixel(&view(&m, w, h, &k()), 0.0, None, &cfg).unwrap();
        assert!(a.abs() > 0.1, "took a side ray: {a}");
        assert!(
            c.u < 18.0 || c.u > 22.0,
            "the pixel is beside the box: {c:?}"
        );
        let (_, straight) =
            choose_pixel(&view(&m, w, h, &k()), 0.0, None, &SubgoalConfig::default()).unwrap();
        assert_eq!(straight, 0.0, "without detour the paper's ray is kept");
    }

    #[test]
    fn a_detour_judges_a_ray_by_its_open_run_and_keeps_its_side() {
        // Floor below row 15; a tall box (hiding the floor behind it) in columns 17..23 up to
        // row 25 straight ahead, and left of it a low wall across rows 20..24 with floor seen
        // beyond; the right is open.
        let (w, h) = (40, 30);
        let m = mask(w, h, |x, y| {
            let tall = (17..23).contains(&x) && y < 25;
            let low = (20..24).contains(&y) && x < 17;
            y >= 15 && !(tall || low)
        });
        let cfg = SubgoalConfig {
            detour_deg: 60.0,
            detour_min_depth_m: 1.2,
            detour_keep_side: true,
            ..SubgoalConfig::default()
        };
        let (c, a) = choose_pixel(&view(&m, w, h, &k()), 0.0, None, &cfg).unwrap();
        assert!(a < 0.0, "over the low wall is no way through: {a}");
        assert!(c.u > 23.0, "{c:?}");
        assert_eq!(detour_side(0.0, a), Some(Side::Right));
        // A mark across the floor with floor seen beyond it starts no detour.
        let mark = mask(w, h, |_, y| y >= 15 && !(20..24).contains(&y));
        let (_, straight) = choose_pixel(&view(&mark, w, h, &k()), 0.0, None, &cfg).unwrap();
        assert_eq!(straight, 0.0);
        // Open on both sides: the kept side wins even where the other is as near.
        let m = mask(w, h, |x, y| y >= 15 && !((18..22).contains(&x) && y < 25));
        let near = choose_pixel(&view(&m, w, h, &k()), 0.0, None, &cfg)
            .unwrap()
            .1;
        let kept = choose_pixel(&view(&m, w, h, &k()), 0.0, Some(Side::Right), &cfg)
            .unwrap()
            .1;
        assert!(near > 0.0 && kept < 0.0, "near {near}, kept {kept}");
        let free = SubgoalConfig {
            detour_keep_side: false,
            ..cfg
        };
        let (_, unkept) =
            choose_pixel(&view(&m, w, h, &k()), 0.0, Some(Side::Right), &free).unwrap();
        assert_eq!(
            unkept, near,
            "without detour_keep_side the side is not kept"
        );
    }

    #[test]
    fn bearing_nodes_lie_at_multiples_of_the_lookahead_beyond_the_yaw_node() {
        use pixelnav_graph::{BuildParams, file::RunInput};
        let run = RunInput::of_poses("line", (0..20).map(|i| [0.25 * i as f64, 0.0]).collect());
        let g = Graph::build(vec![run], BuildParams::default(), None, "").unwrap();
        // Every node on the path (the planner may hop; this test is about metres).
        let path: Vec<u32> = (4..20).collect();
        // 1.5 m at 0.25 m per node: six nodes on, then twelve.
        assert_eq!(bearing_nodes(&g, &path, 6, 1.5, 2), vec![10, 16]);
        // The yaw came from a node past the first: only the second is left.
        assert_eq!(bearing_nodes(&g, &path, 12, 1.5, 2), vec![16]);
        assert_eq!(bearing_nodes(&g, &path, 16, 1.5, 2), Vec::<u32>::new());
        // Near the goal the goal itself, once.
        assert_eq!(bearing_nodes(&g, &[17, 18, 19], 18, 1.5, 3), vec![19]);
    }

    #[test]
    fn validation_names_the_key_and_the_shipped_values_pass() {
        use pixelnav_config::Section;
        assert_eq!(SubgoalConfig::default().validate(), Ok(()));
        let shipped =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/method.toml");
        assert!(crate::service::load_config(&shipped).is_ok());
        let tight = shipped.with_file_name("method-tight-gaps.toml");
        assert!(crate::service::load_config(&tight).is_ok());
        let bad = |f: fn(&mut SubgoalConfig)| {
            let mut c = SubgoalConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(bad(|c| c.bearing_gain = 1.5).starts_with("subgoal.bearing_gain:"));
        assert!(bad(|c| c.bearing_lookahead_m = -1.0).starts_with("subgoal.bearing_lookahead_m:"));
        assert!(bad(|c| c.fraction = f64::NAN).starts_with("subgoal.fraction:"));
        assert!(bad(|c| c.max_alpha_deg = 90.0).starts_with("subgoal.max_alpha_deg:"));
        assert!(
            bad(|c| {
                c.bearing_lookahead_m = 1.5;
                c.bearing_tries = 0;
            })
            .starts_with("subgoal.bearing_tries:")
        );
    }

    #[test]
    fn the_bearing_pulls_toward_the_first_place_ahead_or_nowhere_while_held_off() {
        let yaw = Yaw {
            alpha: 0.1,
            bearing: Some(0.6),
            matches: 50,
            inliers: 40,
            status: YawStatus::Ok,
        };
        let cfg = |lookahead: f64| SubgoalConfig {
            bearing_gain: 0.7,
            bearing_lookahead_m: lookahead,
            ..SubgoalConfig::default()
        };
        let ahead = || vec![10, 16, 22];
        let known = |n: u32| (n != 10).then_some(n as f64 / 100.0);
        assert_eq!(
            bearing_pull(&cfg(1.5), &yaw, 6, true, ahead, known),
            Some((16, 0.16)),
            "node 10 did not match"
        );
        assert_eq!(
            bearing_pull(&cfg(1.5), &yaw, 6, false, ahead, known),
            None,
            "held off: not the yaw node's own place either"
        );
        assert_eq!(
            bearing_pull(&cfg(1.5), &yaw, 6, true, ahead, |_| None),
            None
        );
        assert_eq!(
            bearing_pull(&cfg(0.0), &yaw, 6, true, ahead, known),
            Some((6, 0.6)),
            "no lookahead: the yaw node's own place"
        );
        let failed = Yaw {
            status: YawStatus::TooFewInliers,
            ..yaw
        };
        assert_eq!(
            bearing_pull(&cfg(0.0), &failed, 6, true, ahead, known),
            None
        );
    }

    #[test]
    fn the_bearing_waits_out_a_detour_and_the_distance_after_it() {
        let cfg = SubgoalConfig {
            bearing_after_detour_m: 1.0,
            ..SubgoalConfig::default()
        };
        let mut hold = BearingHold::default();
        assert!(hold.allows(&cfg, Some((0.0, 0.0))), "no detour yet");
        hold.record(true, Some((0.0, 0.0)));
        assert!(!hold.allows(&cfg, Some((0.5, 0.0))), "detour in progress");
        hold.record(true, Some((0.5, 0.0)));
        hold.record(false, Some((0.6, 0.0)));
        assert!(
            !hold.allows(&cfg, Some((1.4, 0.0))),
            "0.9 m past the last detour ray"
        );
        assert!(hold.allows(&cfg, Some((1.5, 0.0))), "1 m past it");
        let off = SubgoalConfig::default();
        hold.record(true, Some((2.0, 0.0)));
        assert!(hold.allows(&off, Some((2.0, 0.0))), "0 = never held off");
        let mut blind = BearingHold::default();
        blind.record(true, None);
        assert!(
            !blind.allows(&cfg, None),
            "without odometry: during the detour"
        );
        blind.record(false, None);
        assert!(blind.allows(&cfg, None), "and no longer");
    }

    #[test]
    fn steering_turns_from_the_yaw_toward_the_bearing_by_the_gain() {
        let yaw = Yaw {
            alpha: 0.1,
            bearing: Some(0.5),
            matches: 100,
            inliers: 80,
            status: YawStatus::Ok,
        };
        let cfg = |g| SubgoalConfig {
            bearing_gain: g,
            ..SubgoalConfig::default()
        };
        assert_eq!(yaw.steering(&cfg(0.0)), 0.1, "the paper: the yaw alone");
        assert!((yaw.steering(&cfg(0.5)) - 0.3).abs() < 1e-12);
        assert!((yaw.steering(&cfg(1.0)) - 0.5).abs() < 1e-12);
        let behind = Yaw {
            bearing: None,
            ..yaw
        };
        assert_eq!(behind.steering(&cfg(0.5)), 0.1, "no bearing, no correction");
    }

    #[test]
    fn a_left_turn_tilts_the_ray_left_and_a_blocked_ray_takes_the_nearest_mask_pixel() {
        let (w, h) = (40, 30);
        let m = mask(w, h, |_, y| y >= 10);
        let c = select_pixel(&m, w, h, &k(), 0.5, 0.4, &SubgoalConfig::default()).unwrap();
        assert!(c.u < 20.0, "left turn, pixel left of centre: {}", c.u);
        // Only a patch on the right is traversable; the ray (straight up) misses it.
        let m = mask(w, h, |x, y| (20..25).contains(&y) && (30..35).contains(&x));
        let c = select_pixel(&m, w, h, &k(), 0.5, 0.0, &SubgoalConfig::default()).unwrap();
        assert!(c.segment.is_none());
        assert_eq!(c.u, 30.5, "the patch column nearest the vertical ray");
        assert!((20.0..25.0).contains(&c.v));
        assert!(
            select_pixel(
                &vec![0u8; w * h],
                w,
                h,
                &k(),
                0.5,
                0.0,
                &SubgoalConfig::default()
            )
            .is_none()
        );
    }
}
