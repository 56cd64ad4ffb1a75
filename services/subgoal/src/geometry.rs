//! Not in the paper: two additions to its two-view step ([`crate::paper::two_view`]), each in
//! its own table with `enabled`:
//! - `[subgoal.rotation_only]`: the rotation alone as a second model beside the essential
//!   matrix, kept where GRIC prefers it (views from nearly one place: a robot turning on the
//!   spot, a subgoal image taken where it stands), and the pose when the essential matrix finds
//!   none;
//! - `[subgoal.guided]`: with a first pose, every keypoint matched again among the keypoints
//!   the pose allows, and the pose estimated again from those matches where it finds more
//!   inliers (wide baselines, repeated texture).
//!
//! Both off, this is the paper's step.

use pixelnav_camera::Intrinsics;
use pixelnav_twoview::guided::guided_matches;
use pixelnav_twoview::{TwoViewConfig, estimate_motion};

use crate::SubgoalConfig;
use crate::paper::{
    Features, TwoView, match_keypoints, pose_from_matches, two_view as paper_two_view,
};

/// Matches and pose between the current image and the subgoal image with the method's
/// additions: what the subgoal stage and `pixelnav inspect match` run.
pub fn two_view(
    k: &Intrinsics,
    current: &Features,
    subgoal: &Features,
    cfg: &SubgoalConfig,
) -> TwoView {
    if !cfg.rotation_only.enabled && !cfg.guided.enabled {
        return paper_two_view(k, current, subgoal, &cfg.paper);
    }
    let estimate = |k: &Intrinsics, p1: &[(f64, f64)], p2: &[(f64, f64)], tv: &TwoViewConfig| {
        estimate_motion(k, p1, p2, tv, &cfg.rotation_only)
    };
    let matches = match_keypoints(current, subgoal, &cfg.paper);
    let first = pose_from_matches(k, current, subgoal, matches, &cfg.paper, &estimate);
    let Some(pose) = first.pose.as_ref().filter(|_| cfg.guided.enabled) else {
        return first;
    };
    let matches = guided_matches(
        k,
        pose,
        (current.points, current.descriptors),
        (subgoal.points, subgoal.descriptors),
        current.dim,
        &cfg.guided,
    );
    let again = pose_from_matches(k, current, subgoal, matches, &cfg.paper, &estimate);
    let inliers = |tv: &TwoView| tv.pose.as_ref().map_or(0, |p| p.inlier_count);
    if inliers(&again) > inliers(&first) {
        again
    } else {
        first
    }
}
