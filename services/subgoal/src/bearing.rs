//! Not in the paper: steer part of the way from the relative yaw toward the bearing of a place
//! on the route ahead. The yaw alone keeps a robot parallel to the taught route however far
//! beside it a detour or a cut corner left it; the bearing points back onto the route.
//! `[subgoal.bearing]`.

use serde::{Deserialize, Serialize};

use crate::nodes::TaughtRoute;
use crate::paper::{Yaw, YawStatus};
use crate::wrap;

/// `[subgoal.bearing]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BearingConfig {
    /// Off: the paper's yaw alone.
    pub enabled: bool,
    /// Steer this fraction of the way from the relative yaw toward the bearing of the place
    /// (from the two-view translation); 0 = the yaw alone.
    pub gain: f64,
    /// The bearing is taken to the path node this many metres ahead of the localized node (0 =
    /// the subgoal image's own place; needs metric teach poses). The subgoal node lies a few
    /// tenths of a metre ahead; from beside the route its place is abeam and its bearing says
    /// little. Steering toward a point farther along the route is pure pursuit: the offset
    /// decays over about this distance.
    pub lookahead_m: f64,
    /// A localizer behind the robot puts that node beside or behind it, where no bearing is
    /// taken: then the nodes at 2x, 3x, ... the lookahead are tried, up to this many in all.
    pub tries: usize,
    /// No bearing pull while a detour is in progress, nor until the robot has driven this far
    /// (odometry, metres) from where the last one was taken (0 = never held off). The obstacle
    /// passed has left the camera's view by then; pulled back toward the route as soon as the
    /// way along alpha is open, the robot clipped the crate's far corner.
    pub after_detour_m: f64,
}

impl Default for BearingConfig {
    fn default() -> Self {
        BearingConfig {
            enabled: false,
            gain: 0.0,
            lookahead_m: 0.0,
            tries: 3,
            after_detour_m: 0.0,
        }
    }
}

impl BearingConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        use pixelnav_config::check;
        check(
            (0.0..=1.0).contains(&self.gain),
            "subgoal.bearing.gain",
            format!(
                "must be in [0, 1] (0 = the yaw, 1 = the bearing), got {}",
                self.gain
            ),
        )?;
        pixelnav_config::check_non_negative(&[
            ("subgoal.bearing.lookahead_m", self.lookahead_m),
            ("subgoal.bearing.after_detour_m", self.after_detour_m),
        ])?;
        check(
            self.lookahead_m == 0.0 || self.tries >= 1,
            "subgoal.bearing.tries",
            "must be at least 1 when lookahead_m is set",
        )
    }

    fn pulls(&self) -> bool {
        self.enabled && self.gain != 0.0
    }
}

/// The heading change the ray is drawn for: the paper's alpha, turned `gain` of the way toward
/// `yaw.bearing` where that is known.
pub fn steering(cfg: &BearingConfig, yaw: &Yaw) -> f64 {
    match yaw.bearing {
        Some(b) if cfg.pulls() => yaw.alpha + cfg.gain * wrap(b - yaw.alpha),
        _ => yaw.alpha,
    }
}

/// The place whose bearing pulls `yaw` (from `yaw_node`), as (node, bearing): none without a
/// good yaw, when off or while `allowed` is false (held off after a detour: then not the yaw
/// node's own place either); with a lookahead, the first of `ahead()` whose `bearing_of` is
/// known; without, the yaw node's own place.
pub fn bearing_pull(
    cfg: &BearingConfig,
    yaw: &Yaw,
    yaw_node: u32,
    allowed: bool,
    ahead: impl FnOnce() -> Vec<u32>,
    mut bearing_of: impl FnMut(u32) -> Option<f64>,
) -> Option<(u32, f64)> {
    if yaw.status != YawStatus::Ok || !cfg.pulls() || !allowed {
        return None;
    }
    if cfg.lookahead_m > 0.0 {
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
    route: &impl TaughtRoute,
    path: &[u32],
    yaw_node: u32,
    metres: f64,
    tries: usize,
) -> Vec<u32> {
    let at = |n: u32| path.iter().position(|p| *p == n);
    let mut out: Vec<u32> = Vec::new();
    for k in 1..=tries {
        if let Some(a) = route.node_ahead(path, metres * k as f64)
            && at(a) > at(yaw_node)
            && !out.contains(&a)
        {
            out.push(a);
        }
    }
    out
}

/// Whether the bearing may pull now: holds it off during a detour and for `after_detour_m` of
/// driving after.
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
    pub fn allows(&self, cfg: &BearingConfig, now: Option<(f64, f64)>) -> bool {
        if cfg.after_detour_m == 0.0 {
            return true;
        }
        if self.detouring {
            return false;
        }
        match (self.last_detour_at, now) {
            (Some(a), Some(b)) => (a.0 - b.0).hypot(a.1 - b.1) >= cfg.after_detour_m,
            _ => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_graph::Graph;

    fn on(gain: f64, lookahead_m: f64, after_detour_m: f64) -> BearingConfig {
        BearingConfig {
            enabled: true,
            gain,
            lookahead_m,
            after_detour_m,
            ..BearingConfig::default()
        }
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
    fn the_bearing_pulls_toward_the_first_place_ahead_or_nowhere_while_held_off() {
        let yaw = Yaw {
            alpha: 0.1,
            bearing: Some(0.6),
            matches: 50,
            inliers: 40,
            status: YawStatus::Ok,
        };
        let ahead = || vec![10, 16, 22];
        let known = |n: u32| (n != 10).then_some(n as f64 / 100.0);
        assert_eq!(
            bearing_pull(&on(0.7, 1.5, 0.0), &yaw, 6, true, ahead, known),
            Some((16, 0.16)),
            "node 10 did not match"
        );
        assert_eq!(
            bearing_pull(&on(0.7, 1.5, 0.0), &yaw, 6, false, ahead, known),
            None,
            "held off: not the yaw node's own place either"
        );
        assert_eq!(
            bearing_pull(&on(0.7, 1.5, 0.0), &yaw, 6, true, ahead, |_| None),
            None
        );
        assert_eq!(
            bearing_pull(&on(0.7, 0.0, 0.0), &yaw, 6, true, ahead, known),
            Some((6, 0.6)),
            "no lookahead: the yaw node's own place"
        );
        let off = BearingConfig {
            enabled: false,
            ..on(0.7, 0.0, 0.0)
        };
        assert_eq!(bearing_pull(&off, &yaw, 6, true, ahead, known), None, "off");
        let failed = Yaw {
            status: YawStatus::TooFewInliers,
            ..yaw
        };
        assert_eq!(
            bearing_pull(&on(0.7, 0.0, 0.0), &failed, 6, true, ahead, known),
            None
        );
    }

    #[test]
    fn the_bearing_waits_out_a_detour_and_the_distance_after_it() {
        let cfg = on(0.7, 0.0, 1.0);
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
        let never = on(0.7, 0.0, 0.0);
        hold.record(true, Some((2.0, 0.0)));
        assert!(hold.allows(&never, Some((2.0, 0.0))), "0 = never held off");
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
        let cfg = |g| on(g, 0.0, 0.0);
        assert_eq!(steering(&cfg(0.0), &yaw), 0.1, "the paper: the yaw alone");
        assert!((steering(&cfg(0.5), &yaw) - 0.3).abs() < 1e-12);
        assert!((steering(&cfg(1.0), &yaw) - 0.5).abs() < 1e-12);
        let off = BearingConfig {
            enabled: false,
            ..cfg(1.0)
        };
        assert_eq!(steering(&off, &yaw), 0.1, "off: the yaw alone");
        let behind = Yaw {
            bearing: None,
            ..yaw
        };
        assert_eq!(
            steering(&cfg(0.5), &behind),
            0.1,
            "no bearing, no correction"
        );
    }
}
