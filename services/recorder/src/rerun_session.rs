//! A session for the rerun viewer (`session.rrd`, or a live stream): the messages the MCAP file
//! holds, drawn the way a robot builder scrubs through a run. Entities:
//!
//! - `camera/image` the frame; `camera/mask` the traversability mask as a segmentation layer
//!   (class 1 traversable, class 0 not, from the annotation context on `camera`);
//!   `camera/subgoal_pixel` and `camera/subgoal_ray` (from the bottom centre of the image, where
//!   the robot stands, to the pixel the controller steers to), cleared while none is valid;
//!   `camera/matches` the keypoint matches behind it, each a line from the keypoint in the frame
//!   to where its match lies in the node image (green inlier, red outlier);
//! - `top/path` the odometry's path (every tenth pose the whole line, `top/path_tail` the poses
//!   since) and `top/robot` its pose as an arrow (metres, top view);
//!   `top/rollouts/chosen` (orange) and `top/rollouts/sampled` (light blue) MPPI's rollouts behind
//!   each command, placed at the newest odometry pose;
//! - `belief/localized_node`, `belief/subgoal_node`, `belief/confidence`: the localizer's belief;
//!   with the taught graph given (`--graph`), `graph/nodes` and `graph/edges` in the teach run's
//!   frame, `graph/localized` and `graph/subgoal` the belief's nodes on it, and
//!   `graph/localized_trail` the robot's path on the graph (the nodes it was localized at);
//! - `matching/inliers`, `matching/matches`, `matching/alpha_deg`: the subgoal stage's two-view
//!   fit; `status` logs each change of the subgoal pixel's status;
//! - `command/v`, `command/w`;
//! - `latency/<topic>/<stage>` each stage's time from receiving its input to publishing (ms) and
//!   `latency/<topic>/end_to_end` capture to publication.
//!
//! Two timelines: `time` (seconds since the session's first message, by its last stage's
//! publication, as in the MCAP file) and `frame` (the frame id every message carries), so a frame,
//! its mask and its subgoal pixel line up.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pixelnav_types::{
    Command, FrameHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, RolloutPoint,
    RolloutsHeader, Stage, Subgoal, SubgoalPixel, Trace, subgoal_pixel_status,
};
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::sink::{SessionSink, SinkError};

/// The application id a viewer groups our recordings under.
const APP_ID: &str = "pixelnav";

/// Odometry messages between two logs of the whole path (a line strip is logged whole: every
/// message would make the file grow with the square of the run's length, every tenth a tenth of
/// that; the poses since go to `top/path_tail`, and the whole path once more at the end).
const PATH_EVERY: u64 = 10;

pub struct SessionRerun {
    rec: RecordingStream,
    /// The file or the viewer's address, for errors.
    target: PathBuf,
    /// A live viewer (optional: its failure drops it) rather than a file.
    viewer: bool,
    counts: BTreeMap<String, u64>,
    t0_ns: Option<u64>,
    path: Vec<[f32; 2]>,
    odometry_seen: u64,
    /// The frame's size, for the subgoal ray's start.
    image_size: Option<(u32, u32)>,
    last_status: Option<u32>,
    /// The taught graph's node positions, once drawn.
    nodes: Vec<[f32; 2]>,
    /// The positions of the nodes the robot was localized at, in order.
    trail: Vec<[f32; 2]>,
    /// The newest odometry pose (x, y, theta): where rollouts start.
    pose: Option<[f32; 3]>,
}

fn failed(target: &Path, e: impl std::fmt::Display) -> SinkError {
    SinkError {
        path: target.to_path_buf(),
        reason: e.to_string(),
    }
}

/// When the message reached the bus: its last stage's publication, else its capture.
fn log_ns(t: &Trace) -> u64 {
    t.last().map_or(t.capture_ns, |s| s.published_ns)
}

/// The odometry's path (or its tail) as one line, one colour.
fn path_line(points: Vec<[f32; 2]>) -> rerun::LineStrips2D {
    rerun::LineStrips2D::new([points]).with_colors([rerun::Color::from_rgb(80, 140, 230)])
}

impl SessionRerun {
    /// A recording written to `path`.
    pub fn save(path: &Path) -> Result<SessionRerun, SinkError> {
        let rec = RecordingStreamBuilder::new(APP_ID)
            .save(path)
            .map_err(|e| failed(path, e))?;
        SessionRerun::new(rec, path.to_path_buf())
    }

    /// A live stream to the viewer at `url`. The SDK sends in the background; a viewer that is
    /// not there or goes away makes a flush fail, and the recorder then drops this sink only.
    pub fn connect(url: &str) -> Result<SessionRerun, SinkError> {
        let rec = RecordingStreamBuilder::new(APP_ID)
            .connect_grpc_opts(url)
            .map_err(|e| failed(Path::new(url), e))?;
        let mut s = SessionRerun::new(rec, PathBuf::from(url))?;
        s.viewer = true;
        Ok(s)
    }

    fn new(rec: RecordingStream, target: PathBuf) -> Result<SessionRerun, SinkError> {
        let mut s = SessionRerun {
            rec,
            target,
            viewer: false,
            counts: BTreeMap::new(),
            t0_ns: None,
            path: Vec::new(),
            odometry_seen: 0,
            image_size: None,
            last_status: None,
            nodes: Vec::new(),
            trail: Vec::new(),
            pose: None,
        };
        let context = rerun::AnnotationContext::new([
            (
                0,
                "not traversable",
                rerun::Rgba32::from_unmultiplied_rgba(0, 0, 0, 0),
            ),
            (1, "traversable", rerun::Rgba32::from_rgb(40, 200, 90)),
        ]);
        s.log_static("camera", &context)?;
        Ok(s)
    }

    /// Draws the taught graph at `path` (static), so that each subgoal shows where on it the
    /// localizer believes the robot is.
    pub fn draw_graph(&mut self, path: &Path) -> Result<(), SinkError> {
        let graph = pixelnav_graph::Graph::load(path).map_err(|e| failed(path, e))?;
        self.nodes = graph
            .nodes
            .iter()
            .map(|n| [n.pose[0] as f32, n.pose[1] as f32])
            .collect();
        let nodes = rerun::Points2D::new(self.nodes.clone())
            .with_radii([rerun::Radius::new_ui_points(2.5)])
            .with_colors([rerun::Color::from_rgb(150, 150, 150)]);
        self.log_static("graph/nodes", &nodes)?;
        let edges: Vec<[[f32; 2]; 2]> = graph
            .edges
            .iter()
            .filter_map(|e| {
                Some([
                    *self.nodes.get(e.a as usize)?,
                    *self.nodes.get(e.b as usize)?,
                ])
            })
            .collect();
        let edges = rerun::LineStrips2D::new(edges)
            .with_colors([rerun::Color::from_rgb(90, 90, 90)])
            .with_draw_order(0.5);
        self.log_static("graph/edges", &edges)
    }

    /// A node of the drawn graph as a marker at `entity`.
    fn node_marker(&mut self, entity: &str, node: u32, color: [u8; 3]) -> Result<(), SinkError> {
        let Some(&at) = self.nodes.get(node as usize) else {
            return self.log(entity, &rerun::Clear::flat());
        };
        let marker = rerun::Points2D::new([at])
            .with_radii([rerun::Radius::new_ui_points(7.0)])
            .with_colors([rerun::Color::from_rgb(color[0], color[1], color[2])])
            .with_draw_order(3.0);
        self.log(entity, &marker)
    }

    /// The robot's path on the graph, as the localizer saw it: the nodes it was localized at, in
    /// order (logged when the node changes).
    fn localized_trail(&mut self, node: u32) -> Result<(), SinkError> {
        let Some(&at) = self.nodes.get(node as usize) else {
            return Ok(());
        };
        if self.trail.last() == Some(&at) {
            return Ok(());
        }
        self.trail.push(at);
        let trail = rerun::LineStrips2D::new([self.trail.clone()])
            .with_colors([rerun::Color::from_rgb(255, 120, 90)])
            .with_draw_order(2.0);
        self.log("graph/localized_trail", &trail)
    }

    fn log_static(
        &mut self,
        entity: &str,
        what: &impl rerun::AsComponents,
    ) -> Result<(), SinkError> {
        let target = &self.target;
        self.rec
            .log_static(entity, what)
            .map_err(|e| failed(target, e))
    }

    fn log(&mut self, entity: &str, what: &impl rerun::AsComponents) -> Result<(), SinkError> {
        let target = &self.target;
        self.rec.log(entity, what).map_err(|e| failed(target, e))
    }

    fn scalar(&mut self, entity: &str, value: f64) -> Result<(), SinkError> {
        if value.is_finite() {
            self.log(entity, &rerun::Scalars::single(value))?;
        }
        Ok(())
    }

    /// Sets both timelines to this message's.
    fn at(&mut self, t: &Trace) {
        let ns = log_ns(t);
        let t0 = *self.t0_ns.get_or_insert(ns);
        self.rec
            .set_duration_secs("time", (ns as f64 - t0 as f64) / 1e9);
        self.rec.set_time_sequence("frame", t.frame_id as i64);
    }

    /// One more message of `channel` logged.
    fn logged(&mut self, channel: &str) -> Result<(), SinkError> {
        *self.counts.entry(channel.to_string()).or_default() += 1;
        Ok(())
    }

    /// Each stage's processing time and the end-to-end age of a message of `topic`.
    fn latency(&mut self, topic: &str, t: &Trace) -> Result<(), SinkError> {
        for s in t.stamps() {
            let stage = Stage::from_u32(s.stage).map_or("unknown", |s| s.name());
            let ms = s.published_ns.saturating_sub(s.received_ns) as f64 / 1e6;
            self.scalar(&format!("latency/{topic}/{stage}"), ms)?;
        }
        if let Some(last) = t.last() {
            let ms = last.published_ns.saturating_sub(t.capture_ns) as f64 / 1e6;
            self.scalar(&format!("latency/{topic}/end_to_end"), ms)?;
        }
        Ok(())
    }
}

impl SessionSink for SessionRerun {
    fn manifest_key(&self) -> &'static str {
        if self.viewer {
            "rerun_connect"
        } else {
            "rerun"
        }
    }

    fn essential(&self) -> bool {
        !self.viewer
    }

    fn target(&self) -> String {
        match self.target.file_name() {
            Some(name) if !self.viewer => name.to_string_lossy().into_owned(),
            _ => self.target.display().to_string(),
        }
    }

    fn frame(&mut self, h: &FrameHeader, rgb: &[u8]) -> Result<(), SinkError> {
        self.at(&h.trace);
        self.image_size = Some((h.width, h.height));
        // Rows may be padded: the viewer wants them packed.
        let packed = crate::sink::packed_rgb(h, rgb).into_owned();
        self.log(
            "camera/image",
            &rerun::Image::from_rgb24(packed, [h.width, h.height]),
        )?;
        self.latency("frame", &h.trace)?;
        self.logged("frame")
    }

    fn mask(&mut self, h: &MaskHeader, mask: &[u8]) -> Result<(), SinkError> {
        self.at(&h.trace);
        let n = (h.width * h.height) as usize;
        let classes: Vec<u8> = mask[..n].iter().map(|&m| u8::from(m > 0)).collect();
        let format = rerun::components::ImageFormat::l8([h.width, h.height]);
        self.log(
            "camera/mask",
            &rerun::SegmentationImage::new(classes, format)
                .with_opacity(0.45)
                .with_draw_order(1.0),
        )?;
        self.latency("mask", &h.trace)?;
        self.logged("mask")
    }

    fn command(&mut self, c: &Command) -> Result<(), SinkError> {
        self.at(&c.trace);
        self.scalar("command/v", c.v as f64)?;
        self.scalar("command/w", c.w as f64)?;
        self.latency("command", &c.trace)?;
        self.logged("command")
    }

    fn odometry(&mut self, o: &Odometry) -> Result<(), SinkError> {
        self.at(&o.trace);
        self.path.push([o.x, o.y]);
        self.pose = Some([o.x, o.y, o.theta]);
        self.odometry_seen += 1;
        let heading = [0.3 * o.theta.cos(), 0.3 * o.theta.sin()];
        self.log(
            "top/robot",
            &rerun::Arrows2D::from_vectors([heading]).with_origins([[o.x, o.y]]),
        )?;
        if self.odometry_seen % PATH_EVERY == 1 {
            self.log("top/path", &path_line(self.path.clone()))?;
        }
        // The poses since the whole path's last log, so that the line reaches the robot.
        let since = (self.odometry_seen - 1) % PATH_EVERY + 2;
        let tail = &self.path[self.path.len().saturating_sub(since as usize)..];
        self.log("top/path_tail", &path_line(tail.to_vec()))?;
        self.logged("odometry")
    }

    fn subgoal(&mut self, s: &Subgoal) -> Result<(), SinkError> {
        self.at(&s.trace);
        self.scalar("belief/localized_node", s.localized_node as f64)?;
        self.scalar("belief/subgoal_node", s.subgoal_node as f64)?;
        self.scalar("belief/confidence", s.confidence as f64)?;
        if !self.nodes.is_empty() {
            self.node_marker("graph/localized", s.localized_node, [255, 60, 40])?;
            self.node_marker("graph/subgoal", s.subgoal_node, [40, 200, 90])?;
            self.localized_trail(s.localized_node)?;
        }
        self.latency("subgoal", &s.trace)?;
        self.logged("subgoal")
    }

    fn subgoal_pixel(&mut self, p: &SubgoalPixel) -> Result<(), SinkError> {
        self.at(&p.trace);
        if p.valid && p.u.is_finite() && p.v.is_finite() {
            let pixel = rerun::Points2D::new([(p.u, p.v)])
                .with_radii([rerun::Radius::new_ui_points(6.0)])
                .with_colors([rerun::Color::from_rgb(255, 60, 40)])
                .with_draw_order(3.0);
            self.log("camera/subgoal_pixel", &pixel)?;
            if let Some((w, h)) = self.image_size {
                let ray = rerun::LineStrips2D::new([[(w as f32 / 2.0, h as f32), (p.u, p.v)]])
                    .with_colors([rerun::Color::from_rgb(255, 200, 0)])
                    .with_draw_order(2.0);
                self.log("camera/subgoal_ray", &ray)?;
            }
        } else {
            self.log("camera/subgoal_pixel", &rerun::Clear::flat())?;
            self.log("camera/subgoal_ray", &rerun::Clear::flat())?;
        }
        if self.last_status != Some(p.status) {
            self.last_status = Some(p.status);
            let node = match p.subgoal_node {
                u32::MAX => "none".to_string(),
                n => n.to_string(),
            };
            let text = format!(
                "subgoal pixel: {} (node {node}, {} matches, {} inliers)",
                subgoal_pixel_status::name(p.status),
                p.matches,
                p.inliers
            );
            self.log("status", &rerun::TextLog::new(text))?;
        }
        self.scalar("matching/inliers", p.inliers as f64)?;
        self.scalar("matching/matches", p.matches as f64)?;
        self.scalar("matching/alpha_deg", (p.alpha as f64).to_degrees())?;
        self.latency("subgoal_pixel", &p.trace)?;
        self.logged("subgoal_pixel")
    }

    fn matches(&mut self, h: &MatchesHeader, matches: &[KeypointMatch]) -> Result<(), SinkError> {
        self.at(&h.trace);
        // Features may come at another resolution than the frame drawn under them.
        let (sx, sy) = match self.image_size {
            Some((w, hh)) if h.image_width > 0 && h.image_height > 0 => (
                w as f32 / h.image_width as f32,
                hh as f32 / h.image_height as f32,
            ),
            _ => (1.0, 1.0),
        };
        let lines: Vec<[[f32; 2]; 2]> = matches
            .iter()
            .map(|m| [[m.x * sx, m.y * sy], [m.node_x * sx, m.node_y * sy]])
            .collect();
        let colors: Vec<rerun::Color> = matches
            .iter()
            .map(|m| match m.inlier {
                true => rerun::Color::from_rgb(40, 220, 90),
                false => rerun::Color::from_rgb(230, 50, 40),
            })
            .collect();
        let strips = rerun::LineStrips2D::new(lines)
            .with_colors(colors)
            .with_draw_order(1.5);
        self.log("camera/matches", &strips)?;
        self.logged("matches")
    }

    fn rollouts(&mut self, h: &RolloutsHeader, points: &[RolloutPoint]) -> Result<(), SinkError> {
        self.at(&h.trace);
        let [ox, oy, theta] = self.pose.unwrap_or_default();
        let (s, c) = theta.sin_cos();
        let place = |p: &[RolloutPoint]| -> Vec<[f32; 2]> {
            p.iter()
                .map(|q| [ox + c * q.x - s * q.y, oy + s * q.x + c * q.y])
                .collect()
        };
        let paths: Vec<Vec<[f32; 2]>> = (0..h.paths as usize)
            .filter_map(|i| h.path(points, i).map(place))
            .collect();
        if let Some((chosen, sampled)) = paths.split_first() {
            let sampled = rerun::LineStrips2D::new(sampled.to_vec())
                .with_colors([rerun::Color::from_rgb(150, 170, 255)])
                .with_draw_order(1.0);
            self.log("top/rollouts/sampled", &sampled)?;
            let chosen = rerun::LineStrips2D::new([chosen.clone()])
                .with_colors([rerun::Color::from_rgb(255, 150, 0)])
                .with_radii([rerun::Radius::new_ui_points(2.5)])
                .with_draw_order(2.0);
            self.log("top/rollouts/chosen", &chosen)?;
        }
        self.logged("rollouts")
    }

    /// A file is flushed to the disk; a viewer's stream is only pushed on (the event loop does
    /// not wait on the network).
    fn flush(&mut self) -> Result<(), SinkError> {
        let target = &self.target;
        let flushed = if self.viewer {
            self.rec.flush_async()
        } else {
            self.rec.flush_blocking()
        };
        flushed.map_err(|e| failed(target, e))
    }

    /// The whole path once more (the last poses since its last log), then the file closed.
    fn finish(&mut self) -> Result<BTreeMap<String, u64>, SinkError> {
        if !self.path.is_empty() {
            self.log("top/path", &path_line(self.path.clone()))?;
        }
        let target = &self.target;
        let flushed = if self.viewer {
            self.rec
                .flush_with_timeout(std::time::Duration::from_secs(2))
        } else {
            self.rec.flush_blocking()
        };
        flushed.map_err(|e| failed(target, e))?;
        // Ends the stream: the file's footer is written now, not when the process exits.
        self.rec.disconnect();
        Ok(self.counts.clone())
    }
}
