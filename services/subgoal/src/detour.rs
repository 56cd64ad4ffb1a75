//! Not in the paper: when an obstacle blocks the way along alpha, rays to either side are tried
//! for one that stays open; rays keep the robot's width clear of obstacle edges; a detour may
//! keep its side from frame to frame. `[subgoal.detour]`.

use serde::{Deserialize, Serialize};

use crate::floor::FloorView;
use crate::paper::{PaperConfig, PixelChoice, select_pixel_where};

/// `[subgoal.detour]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetourConfig {
    /// Off: the paper's single ray, every sample judged by the mask alone.
    pub enabled: bool,
    /// When the traced segment ends nearer than `min_depth_m` (an obstacle blocks the
    /// direction), rays up to this many degrees to either side are tried, nearest first, and the
    /// first that reaches that far is used (0 = no side rays).
    pub max_deg: f64,
    pub step_deg: f64,
    pub min_depth_m: f64,
    /// While a detour lasts, search its side first (see [`choose_pixel`]).
    pub keep_side: bool,
    /// A detour ray must also stay open this far (metres) beyond where the way along alpha is
    /// blocked: open just as far, it may end at the next obstacle behind the first.
    pub past_m: f64,
    /// A ray sample counts as traversable only if no obstacle edge of the mask lies within this
    /// distance (metres, on the ground, from the base's centre) of it: rays then keep the robot's
    /// width clear of obstacles (0 = the mask pixel alone). Absent: the robot's clearance
    /// (`radius_m + safety_margin_m` of the robot file, the controller's collision radius), filled
    /// in by [`crate::SubgoalConfig::for_robot`].
    pub ray_clearance_m: Option<f64>,
}

impl Default for DetourConfig {
    fn default() -> Self {
        DetourConfig {
            enabled: false,
            max_deg: 0.0,
            step_deg: 5.0,
            min_depth_m: 2.0,
            keep_side: false,
            past_m: 0.0,
            ray_clearance_m: None,
        }
    }
}

impl DetourConfig {
    /// The clearance rays keep (0 while none is set).
    pub fn clearance_m(&self) -> f64 {
        self.ray_clearance_m.unwrap_or(0.0)
    }

    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        pixelnav_config::check_non_negative(&[
            ("subgoal.detour.max_deg", self.max_deg),
            ("subgoal.detour.ray_clearance_m", self.clearance_m()),
            ("subgoal.detour.min_depth_m", self.min_depth_m),
            ("subgoal.detour.past_m", self.past_m),
        ])?;
        pixelnav_config::check_positive(&[("subgoal.detour.step_deg", self.step_deg)])
    }
}

/// The side a detour passes an obstacle on, as seen by the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// The obstacle edges of one mask on the ground, found once for every ray of a search: a ray
/// sample is clear when none lies within `ray_clearance_m` of its ground point.
struct Clearance<'a> {
    view: &'a FloorView<'a>,
    edges: Vec<(f64, f64)>,
    radius2: f64,
}

impl<'a> Clearance<'a> {
    fn of(view: &'a FloorView<'a>, cfg: &DetourConfig) -> Clearance<'a> {
        let r = cfg.clearance_m();
        let on = cfg.enabled && r > 0.0;
        Clearance {
            view,
            edges: if on {
                view.obstacle_edges()
            } else {
                Vec::new()
            },
            radius2: r * r,
        }
    }

    fn clear(&self, p: (f64, f64)) -> bool {
        if self.edges.is_empty() {
            return true;
        }
        match self.view.ground(p) {
            Some(g) => self
                .edges
                .iter()
                .all(|o| (o.0 - g.0).powi(2) + (o.1 - g.1).powi(2) >= self.radius2),
            None => true,
        }
    }

    fn pixel(&self, alpha: f64, paper: &PaperConfig) -> Option<PixelChoice> {
        select_pixel_where(self.view, alpha, paper, |p| self.clear(p))
    }
}

/// One ray with the clearance, its edges found for it alone (a search shares them; for
/// comparison in the benchmark).
pub fn ray_pixel(
    view: &FloorView,
    alpha: f64,
    paper: &PaperConfig,
    cfg: &DetourConfig,
) -> Option<PixelChoice> {
    Clearance::of(view, cfg).pixel(alpha, paper)
}

/// The paper's pixel along alpha, plus the detour search when the way along alpha is blocked.
/// Returns the choice and the angle it was made for (alpha itself when disabled).
///
/// A detour starts when the segment along alpha ends near (an obstacle hides the floor beyond
/// it); a low mark on the floor, or a false one in a learned mask, leaves floor in sight beyond
/// and starts none. A side ray must be open (its first traversable run,
/// [`PixelChoice::open_end`]) that far: a ray through a gap too narrow for the robot often sees
/// floor beyond the gap, and taking it steers the robot into the gap. `keep` is the side of the
/// previous detour: with `keep_side` its rays are all tried before the other side's, so the
/// robot does not swing from one side of an obstacle to the other as its view changes.
pub fn choose_pixel(
    view: &FloorView,
    alpha: f64,
    keep: Option<Side>,
    paper: &PaperConfig,
    cfg: &DetourConfig,
) -> Option<(PixelChoice, f64)> {
    let clearance = Clearance::of(view, cfg);
    let first = clearance.pixel(alpha, paper)?;
    let depth = |end: Option<(f64, f64)>| end.map(|e| view.row_depth(e.1)).unwrap_or(0.0);
    let seen = |c: &PixelChoice| depth(c.segment.map(|(_, e)| e));
    let reach = |c: &PixelChoice| depth(c.open_end);
    if !cfg.enabled || cfg.max_deg <= 0.0 || seen(&first) >= cfg.min_depth_m {
        return Some((first, alpha));
    }
    let needed = cfg.min_depth_m.max(seen(&first) + cfg.past_m.max(0.0));
    let step = cfg.step_deg.max(0.5).to_radians();
    let steps = (cfg.max_deg.to_radians() / step + 1e-9).floor() as usize;
    let ray = |i: usize, side: Side| match side {
        Side::Left => alpha + i as f64 * step,
        Side::Right => alpha - i as f64 * step,
    };
    // Nearest first, left before right at equal angles; the kept side entirely first.
    let order: Vec<(usize, Side)> = match keep.filter(|_| cfg.keep_side) {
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
        if let Some(c) = clearance.pixel(a, paper) {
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
    use crate::testing::{k, mask, view};

    fn on(max_deg: f64, min_depth_m: f64) -> DetourConfig {
        DetourConfig {
            enabled: true,
            max_deg,
            min_depth_m,
            ..DetourConfig::default()
        }
    }

    #[test]
    fn a_blocked_direction_detours_to_the_nearest_open_ray() {
        // Floor everywhere below the horizon row 15, except a box in the centre columns 18..22
        // from row 15 to row 25: straight ahead is blocked close by.
        let (w, h) = (40, 30);
        let m = mask(w, h, |x, y| y >= 15 && !((18..22).contains(&x) && y < 25));
        let paper = PaperConfig::default();
        let k = k();
        let v = view(&m, w, h, &k);
        let (c, a) = choose_pixel(&v, 0.0, None, &paper, &on(40.0, 1.5)).unwrap();
        assert!(a.abs() > 0.1, "took a side ray: {a}");
        assert!(
            c.u < 18.0 || c.u > 22.0,
            "the pixel is beside the box: {c:?}"
        );
        let off = DetourConfig {
            enabled: false,
            ..on(40.0, 1.5)
        };
        let (c, straight) = choose_pixel(&v, 0.0, None, &paper, &off).unwrap();
        assert_eq!(straight, 0.0, "disabled, the paper's ray is kept");
        assert_eq!(Some(c), crate::select_pixel(&v, 0.0, &paper));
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
        let paper = PaperConfig::default();
        let cfg = DetourConfig {
            keep_side: true,
            ..on(60.0, 1.2)
        };
        let (c, a) = choose_pixel(&view(&m, w, h, &k()), 0.0, None, &paper, &cfg).unwrap();
        assert!(a < 0.0, "over the low wall is no way through: {a}");
        assert!(c.u > 23.0, "{c:?}");
        assert_eq!(detour_side(0.0, a), Some(Side::Right));
        // A mark across the floor with floor seen beyond it starts no detour.
        let mark = mask(w, h, |_, y| y >= 15 && !(20..24).contains(&y));
        let (_, straight) =
            choose_pixel(&view(&mark, w, h, &k()), 0.0, None, &paper, &cfg).unwrap();
        assert_eq!(straight, 0.0);
        // Open on both sides: the kept side wins even where the other is as near.
        let m = mask(w, h, |x, y| y >= 15 && !((18..22).contains(&x) && y < 25));
        let k = k();
        let v = view(&m, w, h, &k);
        let near = choose_pixel(&v, 0.0, None, &paper, &cfg).unwrap().1;
        let kept = choose_pixel(&v, 0.0, Some(Side::Right), &paper, &cfg)
            .unwrap()
            .1;
        assert!(near > 0.0 && kept < 0.0, "near {near}, kept {kept}");
        let free = DetourConfig {
            keep_side: false,
            ..cfg
        };
        let (_, unkept) = choose_pixel(&v, 0.0, Some(Side::Right), &paper, &free).unwrap();
        assert_eq!(unkept, near, "without keep_side the side is not kept");
    }

    #[test]
    fn a_clearance_keeps_the_ray_off_obstacle_edges_and_is_off_when_disabled() {
        // A box beside the vertical ray, 2 columns to its right: the mask alone leaves the ray
        // open up to the border, a clearance stops it where the box begins.
        let (w, h) = (40, 30);
        let m = mask(w, h, |x, y| {
            y >= 10 && !((22..30).contains(&x) && (14..20).contains(&y))
        });
        let paper = PaperConfig::default();
        let k = k();
        let v = view(&m, w, h, &k);
        let clear = DetourConfig {
            ray_clearance_m: Some(0.3),
            ..on(0.0, 0.0)
        };
        let kept_clear = ray_pixel(&v, 0.0, &paper, &clear).unwrap();
        let mask_only = crate::select_pixel(&v, 0.0, &paper).unwrap();
        assert!(
            kept_clear.open_end.unwrap().1 > mask_only.open_end.unwrap().1 + 1.0,
            "{kept_clear:?} vs {mask_only:?}"
        );
        let off = DetourConfig {
            enabled: false,
            ..clear
        };
        assert_eq!(ray_pixel(&v, 0.0, &paper, &off), Some(mask_only));
    }
}
