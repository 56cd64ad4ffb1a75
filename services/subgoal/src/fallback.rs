//! Not in the paper: when the subgoal image cannot be matched, nodes on the path back toward
//! the robot are tried (they overlap more with the current view). `[subgoal.fallback]`.

use pixelnav_types::Subgoal;
use serde::{Deserialize, Serialize};

use crate::nodes::TaughtRoute;
use crate::paper::{Yaw, YawStatus};

/// `[subgoal.fallback]`. Off by default (the paper).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallbackConfig {
    /// Off: the subgoal node alone, as in the paper.
    pub enabled: bool,
    /// How many nodes back toward the robot to try.
    pub nodes: usize,
}

/// The nodes to try after the subgoal node, in order (none when off): up to `nodes` of the path
/// from the subgoal node back toward the localized node.
pub fn fallbacks(cfg: &FallbackConfig, route: &impl TaughtRoute, subgoal: &Subgoal) -> Vec<u32> {
    if !cfg.enabled || cfg.nodes == 0 {
        return Vec::new();
    }
    route
        .path(subgoal.localized_node, subgoal.subgoal_node)
        .map(|path| path.iter().rev().skip(1).take(cfg.nodes).copied().collect())
        .unwrap_or_default()
}

/// The subgoal node's yaw if good, else the first good one of `fallbacks`, else the subgoal
/// node's failure: (node, yaw).
pub fn first_matched(
    subgoal_node: u32,
    fallbacks: &[u32],
    mut yaw_to: impl FnMut(u32) -> Yaw,
) -> (u32, Yaw) {
    let first = (subgoal_node, yaw_to(subgoal_node));
    if first.1.status == YawStatus::Ok {
        return first;
    }
    fallbacks
        .iter()
        .map(|&n| (n, yaw_to(n)))
        .find(|(_, y)| y.status == YawStatus::Ok)
        .unwrap_or(first)
}
