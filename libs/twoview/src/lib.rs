//! Two-view geometry: which keypoints of two images show the same thing ([`matching`], and
//! [`guided`] once a first pose is known), and how the camera turned between them
//! ([`essential`], the paper's model, its general hypotheses from the five-point solver, and
//! [`rotation`], the rotation alone where the views share a place).

pub mod essential;
mod five_point;
pub mod guided;
pub mod matching;
pub mod rotation;
mod sampling;

pub use essential::{
    GeneralSolver, Model, RelativePose, TwoViewConfig, estimate_relative_pose, rotation_from_yaw,
    yaw_from_rotation,
};
pub use rotation::{RotationOnlyConfig, estimate_motion};
