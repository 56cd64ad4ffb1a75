//! Not in the paper: `[subgoal.rotation_prior]`. The rotation last found to a node, turned by
//! the heading change the odometry reports since, predicts where each keypoint lies in the node's
//! image; when the unguided matches of a frame give no pose (too few survive Lowe's test on a
//! wide baseline or on repeated texture), they are matched again near the predicted positions
//! and the pose is estimated from those matches as from any others.

use nalgebra::Matrix3;
use pixelnav_twoview::rotation_from_yaw;
use serde::{Deserialize, Serialize};

/// `[subgoal.rotation_prior]`. Off by default (the paper).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotationPriorConfig {
    pub enabled: bool,
    /// A candidate lies this close (pixels of the extractor) to where the predicted rotation puts
    /// it: wide, for the parallax of the way driven since.
    pub threshold_px: f64,
    /// How old (seconds of capture time) the remembered rotation may be.
    pub max_age_s: f64,
}

impl Default for RotationPriorConfig {
    fn default() -> Self {
        RotationPriorConfig {
            enabled: false,
            threshold_px: 24.0,
            max_age_s: 2.0,
        }
    }
}

impl RotationPriorConfig {
    pub fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        pixelnav_config::check_positive(&[
            ("subgoal.rotation_prior.threshold_px", self.threshold_px),
            ("subgoal.rotation_prior.max_age_s", self.max_age_s),
        ])
    }
}

/// The last rotation found to each of a few nodes: (node, rotation, odometry heading, capture).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RotationMemory {
    last: Vec<(u32, Matrix3<f64>, f64, u64)>,
}

/// Nodes remembered at once: the subgoal, its fallbacks and the bearing's nodes.
const NODES: usize = 8;

impl RotationMemory {
    /// `rotation` (`x_node = R x_frame`) found to `node` on the frame captured at `capture_ns`
    /// with the odometry at `heading` (nothing is remembered without odometry).
    pub fn remember(&mut self, node: u32, rotation: Matrix3<f64>, heading: Option<f64>, at: u64) {
        let Some(heading) = heading else { return };
        self.last.retain(|(n, ..)| *n != node);
        if self.last.len() == NODES {
            self.last.remove(0);
        }
        self.last.push((node, rotation, heading, at));
    }

    /// The rotation to `node` predicted for a frame captured at `at` with the odometry at
    /// `heading`: the remembered one, if recent, with the turn since taken out (a camera turned
    /// left by d sees every direction d further right: `R_old Rot_y(-d)`).
    pub fn predict(
        &self,
        cfg: &RotationPriorConfig,
        node: u32,
        heading: Option<f64>,
        at: u64,
    ) -> Option<Matrix3<f64>> {
        if !cfg.enabled {
            return None;
        }
        let heading = heading?;
        let max_age_ns = (cfg.max_age_s * 1e9) as u64;
        self.last
            .iter()
            .find(|(n, _, _, t)| *n == node && at.saturating_sub(*t) <= max_age_ns)
            .map(|(_, r, then, _)| r * rotation_from_yaw(-crate::wrap(heading - then)))
    }

    /// Forgets everything (the robot was placed elsewhere).
    pub fn reset(&mut self) {
        self.last.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_twoview::yaw_from_rotation;

    #[test]
    fn a_turn_since_is_taken_out_of_the_remembered_rotation() {
        let cfg = RotationPriorConfig {
            enabled: true,
            ..Default::default()
        };
        let mut m = RotationMemory::default();
        // The node's view was 0.3 rad to the left; the robot has turned 0.2 rad left since.
        m.remember(4, rotation_from_yaw(0.3), Some(1.0), 0);
        let r = m.predict(&cfg, 4, Some(1.2), 500_000_000).unwrap();
        assert!((yaw_from_rotation(&r) - 0.1).abs() < 1e-9);
        // Too old, another node, no odometry, or off: no prediction.
        assert!(m.predict(&cfg, 4, Some(1.2), 3_000_000_000).is_none());
        assert!(m.predict(&cfg, 5, Some(1.2), 0).is_none());
        assert!(m.predict(&cfg, 4, None, 0).is_none());
        let off = RotationPriorConfig::default();
        assert!(m.predict(&off, 4, Some(1.2), 0).is_none());
        m.reset();
        assert!(m.predict(&cfg, 4, Some(1.2), 0).is_none());
    }
}
