//! Payload types. Slice-carrying topics have a `*Header` (the iceoryx2 user header) and a slice
//! payload; the others are fixed-size.

use iceoryx2::prelude::ZeroCopySend;

use crate::trace::Trace;

/// Pixel layouts a frame may carry.
pub mod encoding {
    /// 3 bytes per pixel, R G B, rows `stride` bytes apart.
    pub const RGB8: u32 = 1;
}

/// Largest frame the contract promises to carry (1280x720 RGB8); bigger ones work, the slice grows.
pub const MAX_FRAME_BYTES: usize = 1280 * 720 * 3;

/// A camera image. Payload: `[u8]` of `stride * height` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.FrameHeader.v1")]
pub struct FrameHeader {
    pub trace: Trace,
    pub camera_id: u32,
    pub width: u32,
    pub height: u32,
    /// Bytes between the starts of two rows.
    pub stride: u32,
    pub encoding: u32,
    pub _reserved: u32,
}

impl FrameHeader {
    pub fn rgb8(trace: Trace, camera_id: u32, width: u32, height: u32) -> FrameHeader {
        FrameHeader {
            trace,
            camera_id,
            width,
            height,
            stride: width * 3,
            encoding: encoding::RGB8,
            _reserved: 0,
        }
    }

    pub fn payload_len(&self) -> usize {
        self.stride as usize * self.height as usize
    }
}

/// Where a traversability mask came from.
pub mod mask_source {
    pub const MODEL: u32 = 1;
    /// Rendered by the simulator from the world: the ground truth.
    pub const GROUND_TRUTH: u32 = 2;
}

/// A binary traversability mask, row-major, one byte per pixel: 1 = safe ground, 0 = not.
/// Payload: `[u8]` of `width * height` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.MaskHeader.v1")]
pub struct MaskHeader {
    pub trace: Trace,
    pub width: u32,
    pub height: u32,
    /// Probability threshold the mask was cut at (the paper uses 0.95).
    pub threshold: f32,
    pub source: u32,
}

/// Length of a feature descriptor slot. ALIKED-n16/n32 and DISK use 128; shorter descriptors
/// (ALIKED-t16: 64) fill the head and leave the rest zero.
pub const DESCRIPTOR_SLOT: usize = 128;

/// One keypoint with its descriptor, in pixel coordinates of the frame it was detected in.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.FeaturePoint.v1")]
pub struct FeaturePoint {
    pub x: f32,
    pub y: f32,
    pub score: f32,
    pub descriptor: [f32; DESCRIPTOR_SLOT],
}

impl Default for FeaturePoint {
    fn default() -> Self {
        FeaturePoint {
            x: 0.0,
            y: 0.0,
            score: 0.0,
            descriptor: [0.0; DESCRIPTOR_SLOT],
        }
    }
}

/// Keypoints and descriptors of one frame. Payload: `[FeaturePoint]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.FeaturesHeader.v2")]
pub struct FeaturesHeader {
    pub trace: Trace,
    /// Size of the image the coordinates refer to.
    pub image_width: u32,
    pub image_height: u32,
    /// Used length of each descriptor slot.
    pub descriptor_dim: u32,
    /// Fingerprint of the extractor that made the descriptors (0: not stated); a graph built by
    /// another is refused.
    pub extractor: u32,
    /// Image pixels per pixel of the extractor's input (it found the keypoints at its own
    /// resolution, scaled to the image's): pixel thresholds on keypoints are meant in the
    /// extractor's pixels (0: the same as 1).
    pub keypoint_scale: f32,
}

/// A global (place-recognition) descriptor of one frame, L2-normalised. Payload: `[f32]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.GlobalDescriptorHeader.v1")]
pub struct GlobalDescriptorHeader {
    pub trace: Trace,
    pub dim: u32,
    /// As in [`FeaturesHeader::extractor`].
    pub extractor: u32,
}

/// The localizer's state.
pub mod localization_state {
    pub const TRACKING: u32 = 1;
    /// Confidence fell below the threshold: the subgoal is not to be trusted.
    pub const LOST: u32 = 2;
    pub const GOAL_REACHED: u32 = 3;
}

/// Where the robot is on the graph and which image to head for.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.Subgoal.v1")]
pub struct Subgoal {
    pub trace: Trace,
    pub localized_node: u32,
    pub subgoal_node: u32,
    pub goal_node: u32,
    /// Nodes on the path from the localized node to the goal (0 at the goal).
    pub path_nodes: u32,
    /// Posterior probability of the localized node, 0..1.
    pub confidence: f32,
    pub state: u32,
    pub goal_reached: bool,
    pub _reserved: [u8; 7],
}

/// Why a subgoal pixel is not valid.
pub mod subgoal_pixel_status {
    pub const OK: u32 = 0;
    pub const TOO_FEW_MATCHES: u32 = 1;
    pub const TOO_FEW_INLIERS: u32 = 2;
    pub const EMPTY_MASK: u32 = 3;
    pub const NO_SUBGOAL: u32 = 4;
    pub const GOAL_REACHED: u32 = 5;

    /// A status in words, for reports and logs.
    pub fn name(status: u32) -> &'static str {
        match status {
            OK => "ok",
            TOO_FEW_MATCHES => "too few matches",
            TOO_FEW_INLIERS => "too few inliers",
            EMPTY_MASK => "empty mask",
            NO_SUBGOAL => "no subgoal",
            GOAL_REACHED => "goal reached",
            _ => "unknown",
        }
    }
}

/// The pixel of the current frame the controller steers to (paper section 3.4).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.SubgoalPixel.v2")]
pub struct SubgoalPixel {
    pub trace: Trace,
    pub u: f32,
    pub v: f32,
    /// Relative yaw from the current frame to the subgoal image, radians, positive = turn left.
    pub alpha: f32,
    /// The heading change the ray was drawn for: alpha pulled toward `bearing`, or a held angle;
    /// NaN when none was.
    pub steer: f32,
    /// Bearing of the place of `bearing_node` (radians, positive = left); NaN when none was
    /// taken (off, held off after a detour, or no node ahead matched).
    pub bearing: f32,
    /// `u32::MAX` when no bearing was taken.
    pub bearing_node: u32,
    pub inliers: u32,
    pub matches: u32,
    pub subgoal_node: u32,
    pub status: u32,
    pub valid: bool,
    pub goal_reached: bool,
    pub _reserved: [u8; 6],
}

impl Default for SubgoalPixel {
    /// No pixel: no node, no steering angle, no bearing (the "none" markers, not zeros).
    fn default() -> Self {
        SubgoalPixel {
            trace: Trace::default(),
            u: 0.0,
            v: 0.0,
            alpha: 0.0,
            steer: f32::NAN,
            bearing: f32::NAN,
            bearing_node: u32::MAX,
            inliers: 0,
            matches: 0,
            subgoal_node: u32::MAX,
            status: 0,
            valid: false,
            goal_reached: false,
            _reserved: [0; 6],
        }
    }
}

impl SubgoalPixel {
    /// The angle the ray was drawn for, if one was.
    pub fn steer_rad(&self) -> Option<f32> {
        Some(self.steer).filter(|a| a.is_finite())
    }

    /// The node whose place's bearing pulled the yaw, with that bearing, if one did.
    pub fn bearing_pull(&self) -> Option<(u32, f32)> {
        (self.bearing_node != u32::MAX && self.bearing.is_finite())
            .then_some((self.bearing_node, self.bearing))
    }
}

/// One keypoint match between the current frame and the node image the subgoal stage matched
/// it with (paper section 3.4's M = {(x_i, x'_i)}), each in its own image's pixels.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.KeypointMatch.v1")]
pub struct KeypointMatch {
    pub x: f32,
    pub y: f32,
    pub node_x: f32,
    pub node_y: f32,
    /// Consistent with the essential matrix RANSAC found (false when none was found).
    pub inlier: bool,
    pub _reserved: [u8; 3],
}

/// The matches behind one subgoal pixel (same trace), for viewers. Payload: `[KeypointMatch]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.MatchesHeader.v1")]
pub struct MatchesHeader {
    pub trace: Trace,
    /// The node image matched (`SubgoalPixel::subgoal_node`).
    pub node: u32,
    /// Size of the image the current frame's coordinates refer to.
    pub image_width: u32,
    pub image_height: u32,
    pub inliers: u32,
}

/// A ground point of a rollout, metres in the robot frame at planning time (x forward, y left).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.RolloutPoint.v1")]
pub struct RolloutPoint {
    pub x: f32,
    pub y: f32,
}

/// MPPI's rollouts of one control step (same trace as its command), for viewers. Payload:
/// `paths * points_per_path` [`RolloutPoint`]s, path after path: the chosen sequence's first,
/// then sampled ones.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.RolloutsHeader.v1")]
pub struct RolloutsHeader {
    pub trace: Trace,
    pub paths: u32,
    /// The start (the robot) and one point per horizon step.
    pub points_per_path: u32,
}

impl RolloutsHeader {
    /// Path `i` of `points`, if the payload holds it.
    pub fn path<'a>(&self, points: &'a [RolloutPoint], i: usize) -> Option<&'a [RolloutPoint]> {
        let n = self.points_per_path as usize;
        points.get(i.checked_mul(n)?..(i + 1).checked_mul(n)?)
    }
}

/// A velocity command for a unicycle base.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.Command.v1")]
pub struct Command {
    pub trace: Trace,
    /// Linear velocity, m/s, forward positive.
    pub v: f32,
    /// Angular velocity, rad/s, counter-clockwise (left) positive.
    pub w: f32,
    pub issued_ns: u64,
    /// CLOCK_MONOTONIC ns after which the base must not execute this command.
    pub deadline_ns: u64,
    /// The controller chose to stand still (no safe motion found, or goal reached).
    pub idle: bool,
    pub goal_reached: bool,
    pub _reserved: [u8; 6],
}

impl Command {
    /// Whether a base may still execute this command at `now_ns` (CLOCK_MONOTONIC): before its
    /// own deadline and within the base's watchdog timeout of being issued. The one rule every
    /// base (simulated or real) applies.
    pub fn executable_at(&self, now_ns: u64, watchdog_timeout_ns: u64) -> bool {
        now_ns <= self.valid_until(watchdog_timeout_ns)
    }

    /// The last instant (CLOCK_MONOTONIC ns) a base may execute this command: its own deadline
    /// or the watchdog timeout after issue, whichever comes first.
    pub fn valid_until(&self, watchdog_timeout_ns: u64) -> u64 {
        self.deadline_ns
            .min(self.issued_ns.saturating_add(watchdog_timeout_ns))
    }
}

/// Service lifecycle states reported in heartbeats.
pub mod service_state {
    pub const STARTING: u32 = 1;
    /// Ports open, ready to process.
    pub const READY: u32 = 2;
    pub const STOPPING: u32 = 3;
}

/// Length of the service name field in a heartbeat.
pub const SERVICE_NAME_LEN: usize = 32;

/// "I am alive": every service publishes one periodically; the supervisor watches them.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.Heartbeat.v1")]
pub struct Heartbeat {
    pub service: [u8; SERVICE_NAME_LEN],
    pub pid: u32,
    pub state: u32,
    pub seq: u64,
    pub stamp_ns: u64,
    /// Messages this service published so far.
    pub published: u64,
}

impl Heartbeat {
    pub fn new(service: &str, state: u32, seq: u64, stamp_ns: u64, published: u64) -> Heartbeat {
        let mut name = [0u8; SERVICE_NAME_LEN];
        let bytes = service.as_bytes();
        let n = bytes.len().min(SERVICE_NAME_LEN);
        name[..n].copy_from_slice(&bytes[..n]);
        Heartbeat {
            service: name,
            pid: std::process::id(),
            state,
            seq,
            stamp_ns,
            published,
        }
    }

    pub fn service_name(&self) -> &str {
        let end = self
            .service
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(SERVICE_NAME_LEN);
        std::str::from_utf8(&self.service[..end]).unwrap_or("?")
    }
}

/// Pose estimate of the base from its own sensors (wheel odometry, or the simulator's noisy one).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.Odometry.v1")]
pub struct Odometry {
    pub trace: Trace,
    pub x: f32,
    pub y: f32,
    pub theta: f32,
    pub v: f32,
    pub w: f32,
    /// How often the robot was placed by hand so far (an operator's intervention): the motion
    /// since the last message is not in x, y, theta, and what a service remembers of the
    /// surroundings is wrong once this changes.
    pub placed: u32,
}

/// What the simulator knows and a robot never would: the true pose and every contact.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("pixelnav.SimTruth.v1")]
pub struct SimTruth {
    pub trace: Trace,
    pub x: f32,
    pub y: f32,
    pub theta: f32,
    /// Velocities actually executed after limits.
    pub v: f32,
    pub w: f32,
    pub sim_time_s: f32,
    /// Contacts since the start of the run.
    pub collisions: u32,
    /// Object id of the latest contact (0 = none yet; walls have ids too).
    pub last_collision_object: u32,
    /// Whether that object was visible in the frame at the moment of contact (direct collision).
    pub last_collision_visible: bool,
    /// The base stopped because no fresh command arrived in time.
    pub watchdog_stopped: bool,
    pub _reserved: [u8; 6],
}

#[cfg(test)]
mod tests {
    use super::Command;

    #[test]
    fn a_command_is_executable_until_the_earlier_of_its_deadline_and_the_watchdog() {
        let c = Command {
            issued_ns: 1_000,
            deadline_ns: 1_500,
            ..Default::default()
        };
        assert!(c.executable_at(1_000, 1_000));
        assert!(c.executable_at(1_500, 1_000));
        assert!(!c.executable_at(1_501, 1_000), "own deadline first");
        assert!(c.executable_at(1_200, 200));
        assert!(!c.executable_at(1_201, 200), "watchdog first");
        let unbounded = Command {
            issued_ns: u64::MAX - 1,
            deadline_ns: u64::MAX,
            ..Default::default()
        };
        assert!(unbounded.executable_at(u64::MAX, u64::MAX), "no overflow");
    }
}
