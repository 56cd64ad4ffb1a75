//! A timeline of a session's messages beside its folder: the MCAP file ([`crate::mcap_session`]),
//! a rerun recording ([`crate::rerun_session`], with the `rerun` feature). The recorder feeds
//! every sink the same messages as they arrive; `record convert` feeds one from a folder session.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pixelnav_types::{
    Command, FrameHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, RolloutPoint,
    RolloutsHeader, Subgoal, SubgoalPixel,
};

/// The frame's pixels with its rows packed (`width * 3` bytes each, as PNG and viewers want them),
/// borrowed when they already are. `rgb` holds at least `stride * height` bytes with a stride of
/// at least `width * 3` (the recorder checks this before).
pub fn packed_rgb<'a>(h: &FrameHeader, rgb: &'a [u8]) -> std::borrow::Cow<'a, [u8]> {
    let row = h.width as usize * 3;
    if h.stride as usize == row {
        return std::borrow::Cow::Borrowed(&rgb[..row * h.height as usize]);
    }
    let packed = rgb
        .chunks(h.stride as usize)
        .take(h.height as usize)
        .flat_map(|r| &r[..row])
        .copied()
        .collect();
    std::borrow::Cow::Owned(packed)
}

/// A sink that cannot take a message: where it writes and why.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct SinkError {
    /// The file written, or the viewer's address.
    pub path: PathBuf,
    pub reason: String,
}

impl From<pixelnav_mcap::McapFileError> for SinkError {
    fn from(e: pixelnav_mcap::McapFileError) -> SinkError {
        SinkError {
            path: e.path,
            reason: e.reason,
        }
    }
}

/// One timeline of every recorded message.
pub trait SessionSink {
    /// The manifest's key for it ("mcap", "rerun", "rerun_connect"); its counts go under
    /// `<key>_messages`.
    fn manifest_key(&self) -> &'static str;
    /// Whether its failure stops the recording (a file on the session's disk), or only drops it
    /// (a viewer that is not there or went away).
    fn essential(&self) -> bool {
        true
    }
    /// What it writes to: a file name inside the session folder, or a viewer's address.
    fn target(&self) -> String;
    fn frame(&mut self, h: &FrameHeader, rgb: &[u8]) -> Result<(), SinkError>;
    /// `mask` as published: 1 = traversable.
    fn mask(&mut self, h: &MaskHeader, mask: &[u8]) -> Result<(), SinkError>;
    fn command(&mut self, c: &Command) -> Result<(), SinkError>;
    fn odometry(&mut self, o: &Odometry) -> Result<(), SinkError>;
    fn subgoal(&mut self, s: &Subgoal) -> Result<(), SinkError>;
    fn subgoal_pixel(&mut self, p: &SubgoalPixel) -> Result<(), SinkError>;
    /// The keypoint matches behind a subgoal pixel.
    fn matches(&mut self, h: &MatchesHeader, matches: &[KeypointMatch]) -> Result<(), SinkError>;
    /// MPPI's rollouts behind a command; `points` holds `h.paths` whole paths.
    fn rollouts(&mut self, h: &RolloutsHeader, points: &[RolloutPoint]) -> Result<(), SinkError>;
    /// Makes what was written so far durable (a kill from here on loses none of it).
    fn flush(&mut self) -> Result<(), SinkError>;
    /// Completes it; messages written per channel.
    fn finish(&mut self) -> Result<BTreeMap<String, u64>, SinkError>;
}

/// Where a rerun recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RerunTo {
    /// `session.rrd` in the session folder.
    File,
    /// A live stream to a viewer's gRPC address (`rerun+http://127.0.0.1:9876/proxy`).
    Viewer(String),
}

/// The sinks a session writes besides its folder.
#[derive(Debug, Clone, Default)]
pub struct SinkOptions {
    /// `session.mcap`, written this way.
    pub mcap: Option<pixelnav_mcap::WriterOptions>,
    /// Rerun recordings (needs the `rerun` feature).
    pub rerun: Vec<RerunTo>,
    /// The taught graph, drawn in rerun recordings with the localizer's belief on it.
    pub graph: Option<PathBuf>,
}

impl SinkOptions {
    /// Refuses what this build cannot write, before anything is created.
    pub fn check(&self) -> Result<(), SinkError> {
        match self.rerun.first() {
            Some(to) if !cfg!(feature = "rerun") => {
                let path = match to {
                    RerunTo::File => PathBuf::from(RRD_FILE),
                    RerunTo::Viewer(url) => PathBuf::from(url),
                };
                Err(without_rerun(&path))
            }
            _ => Ok(()),
        }
    }

    /// Opens every sink for the session folder `dir`.
    pub fn open(&self, dir: &Path) -> Result<Vec<Box<dyn SessionSink>>, SinkError> {
        let mut sinks: Vec<Box<dyn SessionSink>> = Vec::new();
        if let Some(o) = self.mcap {
            sinks.push(Box::new(crate::mcap_session::SessionMcap::create(dir, o)?));
        }
        for to in &self.rerun {
            sinks.push(open_rerun(dir, to, self.graph.as_deref())?);
        }
        Ok(sinks)
    }

    pub fn is_empty(&self) -> bool {
        self.mcap.is_none() && self.rerun.is_empty()
    }
}

/// A session's rerun recording, inside its folder.
pub const RRD_FILE: &str = "session.rrd";

fn open_rerun(
    dir: &Path,
    to: &RerunTo,
    graph: Option<&Path>,
) -> Result<Box<dyn SessionSink>, SinkError> {
    match to {
        RerunTo::File => rerun_file(&dir.join(RRD_FILE), graph),
        RerunTo::Viewer(url) => rerun_viewer(url, graph),
    }
}

/// A rerun recording written to `path` (with the taught graph drawn, when given).
#[cfg(feature = "rerun")]
pub fn rerun_file(path: &Path, graph: Option<&Path>) -> Result<Box<dyn SessionSink>, SinkError> {
    let mut s = crate::rerun_session::SessionRerun::save(path)?;
    draw_graph(&mut s, graph);
    Ok(Box::new(s))
}

/// The graph is a drawing aid: one that cannot be read is said, not fatal.
#[cfg(feature = "rerun")]
fn draw_graph(s: &mut crate::rerun_session::SessionRerun, graph: Option<&Path>) {
    if let Some(Err(e)) = graph.map(|g| s.draw_graph(g)) {
        eprintln!("recorder: the rerun recording goes on without the graph: {e}");
    }
}

#[cfg(feature = "rerun")]
fn rerun_viewer(url: &str, graph: Option<&Path>) -> Result<Box<dyn SessionSink>, SinkError> {
    let mut s = crate::rerun_session::SessionRerun::connect(url)?;
    draw_graph(&mut s, graph);
    Ok(Box::new(s))
}

#[cfg(not(feature = "rerun"))]
pub fn rerun_file(path: &Path, _graph: Option<&Path>) -> Result<Box<dyn SessionSink>, SinkError> {
    Err(without_rerun(path))
}

#[cfg(not(feature = "rerun"))]
fn rerun_viewer(url: &str, _graph: Option<&Path>) -> Result<Box<dyn SessionSink>, SinkError> {
    Err(without_rerun(Path::new(url)))
}

fn without_rerun(path: &Path) -> SinkError {
    SinkError {
        path: path.to_path_buf(),
        reason: "this pixelnav was built without rerun; build it with `cargo build --release --features rerun`".into(),
    }
}
