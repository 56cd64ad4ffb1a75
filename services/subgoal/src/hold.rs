//! Not in the paper: when no yaw can be estimated, the last steering angle, if recent, still
//! places the pixel on the current mask, turned by the heading change the odometry reports
//! since. The status reports the failure all the same. (A robot turning to pass an obstacle
//! often faces a wall the subgoal image does not show.) `[subgoal.hold]`.

use serde::{Deserialize, Serialize};

use crate::wrap;

/// `[subgoal.hold]`. Off by default (the paper).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoldConfig {
    /// Off: no pixel without a yaw, as in the paper.
    pub enabled: bool,
    /// How old (seconds of capture time) the last angle may be.
    pub max_age_s: f64,
}

impl HoldConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        pixelnav_config::check(
            self.max_age_s.is_finite() && self.max_age_s >= 0.0,
            "subgoal.hold.max_age_s",
            format!("must be >= 0, got {}", self.max_age_s),
        )
    }
}

/// The last good steering angle: (angle, capture time, odometry heading then).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AlphaHold {
    last: Option<(f64, u64, Option<f64>)>,
}

impl AlphaHold {
    /// A good angle, measured on the frame captured at `capture_ns` with the odometry at
    /// `heading`.
    pub fn remember(&mut self, angle: f64, capture_ns: u64, heading: Option<f64>) {
        self.last = Some((angle, capture_ns, heading));
    }

    /// The angle to steer by on a frame without a yaw: the last one, if at most `max_age_s`
    /// older than `capture_ns`, less the turn made since (held as it was without odometry then
    /// or now).
    pub fn recall(&self, cfg: &HoldConfig, capture_ns: u64, heading: Option<f64>) -> Option<f64> {
        if !cfg.enabled {
            return None;
        }
        let max_age_ns = (cfg.max_age_s * 1e9) as u64;
        self.last
            .filter(|(_, t, _)| capture_ns.saturating_sub(*t) <= max_age_ns)
            .map(|(a, _, then)| {
                let turned = match (heading, then) {
                    (Some(now), Some(then)) => now - then,
                    _ => 0.0,
                };
                a - wrap(turned)
            })
    }

    /// Forgets the angle (the robot was placed elsewhere).
    pub fn reset(&mut self) {
        self.last = None;
    }
}
