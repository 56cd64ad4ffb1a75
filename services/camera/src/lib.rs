//! Camera sources for a real robot. Every source yields RGB8 frames with a capture time on
//! CLOCK_MONOTONIC; the camera service resizes them to the robot's processing resolution and
//! publishes them exactly as the simulator does, so the rest of the pipeline cannot tell.

pub mod decode;
pub mod replay;
pub mod service;
pub mod source;
pub mod v4l2;
