//! The `recorder` service: a session on disk, for replay (`pixelnav service camera --replay DIR`)
//! and offline debugging. Layout of a session folder:
//!
//! - `frames/NNNNNN.png`: every `--every`-th camera frame (written atomically, off the event loop;
//!   when the disk falls behind, frames are dropped and counted, never the loop delayed);
//! - `frames.csv`: `frame_id,capture_s,file` (seconds since the first frame, CLOCK_MONOTONIC);
//! - `frames.tum`: the base's odometry at each recorded frame (TUM, camera convention), so
//!   `pixelnav graph build --images DIR/frames --trajectory DIR/frames.tum` teaches from it;
//! - `commands.csv`, `subgoals.csv`, `odometry.csv`: every message of those topics;
//! - with `--stage-inputs`, the controller's inputs too: `masks/NNNNNN.png` (8-bit grey, the
//!   values as published: 1 = traversable) with `masks.csv`, and `subgoal_pixels.csv`;
//! - `traces.jsonl`: the trace of every message (topic, frame, per-stage stamps; odometry only
//!   with `--stage-inputs`);
//! - `session.mcap`: every recorded message (masks, subgoal pixels, keypoint matches and MPPI
//!   rollouts always, frames every `--every`-th as in `frames/`) on one timeline, for Foxglove
//!   and ROS 2's bag tools ([`mcap_session`] lists the channels); off with `--no-mcap`;
//! - with `--rerun` (and the `rerun` feature), `session.rrd`: the same timeline for the rerun
//!   viewer, with the mask as a segmentation layer, the matches, the subgoal ray, the path from
//!   odometry with the rollouts and per-stage latency (`--rerun-connect URL` streams it to a
//!   running viewer instead);
//! - `malformed` in `session.json` counts messages skipped because their payload does not fit
//!   their header (shorter than it says, a frame's stride under 3 x its width, an encoding other
//!   than RGB8);
//! - `session.json`: what was recorded and what was dropped, rewritten atomically as it goes.
//!
//! [`session::SessionWriter`] writes a session, [`read::read_session`] reads its messages back in
//! the order they were published, so a stage can be replayed on them (see the controller's
//! regression test).

pub mod args;
pub mod convert;
pub mod mcap_session;
pub mod read;
#[cfg(feature = "rerun")]
pub mod rerun_session;
pub mod service;
pub mod session;
pub mod sink;
pub mod topics;
pub mod traces;

pub use service::{RecorderArgs, run};
