//! A session's `session.mcap`: every recorded message on one timeline, readable by Foxglove and
//! ROS 2's bag tools. Frames and masks are `sensor_msgs/msg/Image`, commands
//! `geometry_msgs/msg/TwistStamped`, odometry `nav_msgs/msg/Odometry` (ROS 2 CDR); subgoals,
//! subgoal pixels, the keypoint matches behind them and MPPI's rollouts JSON; `/pixelnav/trace` holds every message's trace with the fields its ROS
//! type has no room for, so nothing the folder records is missing. Messages are logged at their
//! last stage's publication time (CLOCK_MONOTONIC), the order the bus delivered them in.

use std::collections::BTreeMap;
use std::path::Path;

use pixelnav_mcap::ros2::{Image, OdometryOut, image_type, odometry_type, twist_stamped_type};
use pixelnav_mcap::{Channel, McapFileError, McapWriter, WriterOptions};
use pixelnav_types::{
    Command, FrameHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, RolloutPoint,
    RolloutsHeader, Subgoal, SubgoalPixel, Trace,
};
use serde_json::{Value, json};

use crate::sink::{SessionSink, SinkError};
use crate::traces::trace_value;

/// The file's name inside a session folder.
pub const FILE: &str = "session.mcap";

/// Channel topics, `/pixelnav/<bus topic>`.
pub mod channel {
    pub const FRAME: &str = "/pixelnav/frame";
    pub const MASK: &str = "/pixelnav/mask";
    pub const COMMAND: &str = "/pixelnav/command";
    pub const ODOMETRY: &str = "/pixelnav/odometry";
    pub const SUBGOAL: &str = "/pixelnav/subgoal";
    pub const SUBGOAL_PIXEL: &str = "/pixelnav/subgoal_pixel";
    pub const MATCHES: &str = "/pixelnav/matches";
    pub const ROLLOUTS: &str = "/pixelnav/rollouts";
    pub const TRACE: &str = "/pixelnav/trace";
}

/// ROS frame ids: the camera's, the odometry's world and the robot's body.
const CAMERA_FRAME: &str = "camera";
const ODOM_FRAME: &str = "odom";
const BASE_FRAME: &str = "base_link";

struct Channels {
    frame: Channel,
    mask: Channel,
    command: Channel,
    odometry: Channel,
    subgoal: Channel,
    subgoal_pixel: Channel,
    matches: Channel,
    rollouts: Channel,
    trace: Channel,
}

pub struct SessionMcap {
    w: McapWriter,
    ch: Channels,
    /// Masks scaled to 0/255 for viewers (the bus carries 0/1), reused.
    mask: Vec<u8>,
}

fn schema(title: &str, properties: Value) -> Value {
    json!({"$schema": "http://json-schema.org/draft-07/schema#", "title": title, "type": "object", "properties": properties})
}

fn trace_schema() -> Value {
    json!({"type": "object", "properties": {
        "frame_id": {"type": "integer"}, "capture_ns": {"type": "integer"},
        "stages": {"type": "array", "items": {"type": "object", "properties": {
            "stage": {"type": "string"}, "pid": {"type": "integer"},
            "received_ns": {"type": "integer"}, "published_ns": {"type": "integer"}}}}}})
}

/// When the message reached the bus: its last stage's publication, else its capture.
fn log_ns(t: &Trace) -> u64 {
    t.last().map_or(t.capture_ns, |s| s.published_ns)
}

/// A float for JSON: NaN (the "none" marker of some fields) as null.
fn num(x: f32) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

impl SessionMcap {
    /// `dir/session.mcap`.
    pub fn create(dir: &Path, options: WriterOptions) -> Result<SessionMcap, McapFileError> {
        SessionMcap::create_at(&dir.join(FILE), options)
    }

    /// The session's MCAP file at `path` (a conversion's temporary name).
    pub fn create_at(path: &Path, options: WriterOptions) -> Result<SessionMcap, McapFileError> {
        let mut w = McapWriter::create(path, options)?;
        let int = json!({"type": "integer"});
        let number = json!({"type": ["number", "null"]});
        let boolean = json!({"type": "boolean"});
        let ch = Channels {
            frame: w.ros2_channel(channel::FRAME, &image_type())?,
            mask: w.ros2_channel(channel::MASK, &image_type())?,
            command: w.ros2_channel(channel::COMMAND, &twist_stamped_type())?,
            odometry: w.ros2_channel(channel::ODOMETRY, &odometry_type())?,
            subgoal: w.json_channel(
                channel::SUBGOAL,
                "pixelnav.Subgoal",
                &schema(
                    "The localizer's belief and the subgoal node",
                    json!({"localized_node": int, "subgoal_node": int, "goal_node": int,
                        "path_nodes": int, "confidence": number, "state": int,
                        "goal_reached": boolean, "trace": trace_schema()}),
                ),
            )?,
            subgoal_pixel: w.json_channel(
                channel::SUBGOAL_PIXEL,
                "pixelnav.SubgoalPixel",
                &schema(
                    "The subgoal pixel and the relative yaw it came from",
                    json!({"valid": boolean, "u": number, "v": number, "alpha": number,
                        "steer": number, "bearing": number, "bearing_node": int,
                        "inliers": int, "matches": int, "subgoal_node": int, "status": int,
                        "status_name": {"type": "string"}, "goal_reached": boolean,
                        "trace": trace_schema()}),
                ),
            )?,
            matches: w.json_channel(
                channel::MATCHES,
                "pixelnav.Matches",
                &schema(
                    "The keypoint matches behind a subgoal pixel: current frame (x, y), node image (node_x, node_y)",
                    json!({"node": int, "image_width": int, "image_height": int, "inliers": int,
                        "matches": {"type": "array", "items": {"type": "object", "properties": {
                            "x": number, "y": number, "node_x": number, "node_y": number,
                            "inlier": boolean}}},
                        "trace": trace_schema()}),
                ),
            )?,
            rollouts: w.json_channel(
                channel::ROLLOUTS,
                "pixelnav.Rollouts",
                &schema(
                    "MPPI's rollouts behind a command, metres in base_link at planning time (x forward, y left): the chosen one, then sampled ones",
                    json!({"frame_id": {"type": "string"},
                        "chosen": {"type": "array", "items": {"type": "array", "items": number}},
                        "sampled": {"type": "array", "items": {"type": "array", "items": {"type": "array", "items": number}}},
                        "trace": trace_schema()}),
                ),
            )?,
            trace: w.json_channel(
                channel::TRACE,
                "pixelnav.Trace",
                &schema(
                    "One message's per-stage stamps, with the fields its ROS type lacks",
                    json!({"topic": {"type": "string"}, "frame_id": int, "capture_ns": int,
                        "stages": trace_schema()["properties"]["stages"], "extra": {"type": "object"}}),
                ),
            )?,
        };
        Ok(SessionMcap {
            w,
            ch,
            mask: Vec::new(),
        })
    }

    fn trace(&mut self, topic: &str, t: &Trace, extra: Value) -> Result<(), SinkError> {
        let mut v = trace_value(topic, t);
        v["extra"] = extra;
        Ok(self.w.json(self.ch.trace, log_ns(t), &v)?)
    }
}

impl SessionSink for SessionMcap {
    fn manifest_key(&self) -> &'static str {
        "mcap"
    }

    fn target(&self) -> String {
        FILE.into()
    }

    fn frame(&mut self, h: &FrameHeader, rgb: &[u8]) -> Result<(), SinkError> {
        let image = Image {
            stamp_ns: h.trace.capture_ns,
            frame_id: CAMERA_FRAME,
            width: h.width,
            height: h.height,
            encoding: "rgb8",
            step: h.stride,
            data: &rgb[..h.payload_len()],
        };
        self.w.image(self.ch.frame, log_ns(&h.trace), &image)?;
        self.trace("frame", &h.trace, json!({"camera_id": h.camera_id}))
    }

    /// The mask as mono8 with 255 = traversable (the bus's 1), so that viewers show it.
    fn mask(&mut self, h: &MaskHeader, mask: &[u8]) -> Result<(), SinkError> {
        let n = (h.width * h.height) as usize;
        self.mask.clear();
        self.mask
            .extend(mask[..n].iter().map(|&m| if m > 0 { 255 } else { 0 }));
        let image = Image {
            stamp_ns: h.trace.capture_ns,
            frame_id: CAMERA_FRAME,
            width: h.width,
            height: h.height,
            encoding: "mono8",
            step: h.width,
            data: &self.mask,
        };
        self.w.image(self.ch.mask, log_ns(&h.trace), &image)?;
        let extra =
            json!({"threshold": h.threshold, "source": h.source, "values": "255 = traversable"});
        self.trace("mask", &h.trace, extra)
    }

    fn command(&mut self, c: &Command) -> Result<(), SinkError> {
        let t = &c.trace;
        self.w.twist_stamped(
            self.ch.command,
            log_ns(t),
            t.capture_ns,
            BASE_FRAME,
            c.v as f64,
            c.w as f64,
        )?;
        let extra = json!({"idle": c.idle, "goal_reached": c.goal_reached,
            "issued_ns": c.issued_ns, "deadline_ns": c.deadline_ns});
        self.trace("command", t, extra)
    }

    fn odometry(&mut self, o: &Odometry) -> Result<(), SinkError> {
        let m = OdometryOut {
            stamp_ns: o.trace.capture_ns,
            frame_id: ODOM_FRAME,
            child_frame_id: BASE_FRAME,
            x: o.x as f64,
            y: o.y as f64,
            theta: o.theta as f64,
            v: o.v as f64,
            w: o.w as f64,
        };
        self.w.odometry(self.ch.odometry, log_ns(&o.trace), &m)?;
        self.trace("odometry", &o.trace, json!({"placed": o.placed}))
    }

    fn subgoal(&mut self, s: &Subgoal) -> Result<(), SinkError> {
        let v = json!({"localized_node": s.localized_node, "subgoal_node": s.subgoal_node,
            "goal_node": s.goal_node, "path_nodes": s.path_nodes, "confidence": num(s.confidence),
            "state": s.state, "goal_reached": s.goal_reached, "trace": trace_value("subgoal", &s.trace)});
        Ok(self.w.json(self.ch.subgoal, log_ns(&s.trace), &v)?)
    }

    fn subgoal_pixel(&mut self, p: &SubgoalPixel) -> Result<(), SinkError> {
        let v = json!({"valid": p.valid, "u": num(p.u), "v": num(p.v), "alpha": num(p.alpha),
            "steer": num(p.steer), "bearing": num(p.bearing), "bearing_node": p.bearing_node,
            "inliers": p.inliers, "matches": p.matches, "subgoal_node": p.subgoal_node,
            "status": p.status,
            "status_name": pixelnav_types::subgoal_pixel_status::name(p.status),
            "goal_reached": p.goal_reached, "trace": trace_value("subgoal_pixel", &p.trace)});
        Ok(self.w.json(self.ch.subgoal_pixel, log_ns(&p.trace), &v)?)
    }

    fn matches(&mut self, h: &MatchesHeader, matches: &[KeypointMatch]) -> Result<(), SinkError> {
        let list: Vec<Value> = matches
            .iter()
            .map(|m| json!({"x": m.x, "y": m.y, "node_x": m.node_x, "node_y": m.node_y, "inlier": m.inlier}))
            .collect();
        let v = json!({"node": h.node, "image_width": h.image_width,
            "image_height": h.image_height, "inliers": h.inliers, "matches": list,
            "trace": trace_value("matches", &h.trace)});
        Ok(self.w.json(self.ch.matches, log_ns(&h.trace), &v)?)
    }

    fn rollouts(&mut self, h: &RolloutsHeader, points: &[RolloutPoint]) -> Result<(), SinkError> {
        let path = |i: usize| -> Value {
            let p = h.path(points, i).unwrap_or(&[]);
            p.iter().map(|q| json!([q.x, q.y])).collect()
        };
        let sampled: Vec<Value> = (1..h.paths as usize).map(path).collect();
        let v = json!({"frame_id": BASE_FRAME, "chosen": path(0), "sampled": sampled,
            "trace": trace_value("rollouts", &h.trace)});
        Ok(self.w.json(self.ch.rollouts, log_ns(&h.trace), &v)?)
    }

    /// Writes the open chunk: a kill from here on loses nothing recorded so far.
    fn flush(&mut self) -> Result<(), SinkError> {
        Ok(self.w.flush()?)
    }

    /// The summary and footer; messages per channel topic.
    fn finish(&mut self) -> Result<BTreeMap<String, u64>, SinkError> {
        Ok(self.w.finish()?)
    }
}
