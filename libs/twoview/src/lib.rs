//! Two-view geometry: which keypoints of two images show the same thing ([`matching`]), and how
//! the camera turned between them ([`essential`]).

pub mod essential;
pub mod matching;

pub use essential::{RelativePose, TwoViewConfig, estimate_relative_pose, yaw_from_rotation};
