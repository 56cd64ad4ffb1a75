//! Writing a session folder (the layout is in the crate's documentation): one [`SessionWriter`]
//! takes every message the recorder receives and appends it to its file.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Sender, TrySendError, bounded};
use pixelnav_files::{AppendLog, FileError, write_atomically};
use pixelnav_graph::tum::{PlanarPose, camera_convention_line};
use pixelnav_types::{
    Command, FrameHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, RolloutPoint,
    RolloutsHeader, Subgoal, SubgoalPixel, Trace, encoding,
};

use crate::sink::{SessionSink, SinkError, SinkOptions};
use crate::traces::trace_json;

/// The manifest's format tag; a reader refuses others.
pub const FORMAT: &str = "pixelnav-session-1";

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: already holds a session; record into a new folder", .0.display())]
    Exists(PathBuf),
    #[error("every must be at least 1")]
    ZeroEvery,
    #[error("{}: cannot create: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    File(#[from] FileError),
    #[error("cannot encode {}: {source}", path.display())]
    Encode {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("the image writer stopped")]
    WriterStopped,
    #[error("the image writer panicked")]
    WriterPanicked,
    #[error(transparent)]
    Sink(#[from] SinkError),
}

/// What to record beside frames, commands, subgoals and odometry.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// The pipeline's name, for the manifest.
    pub pipeline: String,
    /// Record every n-th frame.
    pub every: u64,
    /// Images waiting for the disk before new ones are dropped.
    pub queue: usize,
    /// Also every mask and subgoal pixel: the controller's inputs, so that its stage can be
    /// replayed from the session.
    pub stage_inputs: bool,
    /// Timelines of every recorded message beside the folder: `session.mcap`, rerun.
    pub sinks: SinkOptions,
}

impl SessionOptions {
    /// Whether masks and subgoal pixels are recorded (into the folder, the MCAP file or rerun).
    pub fn records_stage_inputs(&self) -> bool {
        self.stage_inputs || !self.sinks.is_empty()
    }
}

/// How often the sinks write out what they hold (the MCAP file its open chunk): what a kill can
/// lose at most.
const SINK_FLUSH: Duration = Duration::from_secs(1);

#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    frames_seen: u64,
    frames_recorded: u64,
    frames_dropped: u64,
    masks_recorded: u64,
    masks_dropped: u64,
    commands: u64,
    subgoals: u64,
    subgoal_pixels: u64,
    odometry: u64,
    /// Messages that arrived after recording stopped.
    unrecorded: u64,
    /// Messages whose payload does not fit their header (skipped, said once per topic).
    malformed: u64,
}

/// A PNG to write off the event loop.
enum Image {
    Rgb(PathBuf, Vec<u8>, u32, u32),
    Gray(PathBuf, Vec<u8>, u32, u32),
}

/// Images the writer thread finished: [frames, masks].
type Written = Arc<[AtomicU64; 2]>;

impl Image {
    fn kind(&self) -> usize {
        match self {
            Image::Rgb(..) => 0,
            Image::Gray(..) => 1,
        }
    }
}

fn encode(image: Image) -> Result<(), RecordError> {
    let (path, png) = match image {
        Image::Rgb(path, rgb, w, h) => {
            let png = pixelnav_draw::encode_png(&rgb, w, h);
            let png = png.map_err(|source| RecordError::Encode {
                path: path.clone(),
                source,
            })?;
            (path, png)
        }
        Image::Gray(path, gray, w, h) => {
            use image::ImageEncoder;
            let mut png = Vec::new();
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image(&gray, w, h, image::ExtendedColorType::L8)
                .map_err(|source| RecordError::Encode {
                    path: path.clone(),
                    source,
                })?;
            (path, png)
        }
    };
    write_atomically(&path, &png)?;
    Ok(())
}

/// The first `NNNN` folder under `root` that does not exist yet (one session per start, for a
/// recorder that restarts).
pub fn next_session(root: &Path) -> PathBuf {
    (0u32..)
        .map(|i| root.join(format!("{i:04}")))
        .find(|p| !p.exists())
        .expect("a free session number")
}

/// One sink and its manifest entry.
struct SinkSlot {
    /// None once it was dropped or finished.
    sink: Option<Box<dyn SessionSink>>,
    key: &'static str,
    target: String,
    /// Messages per channel, once finished.
    counts: Option<std::collections::BTreeMap<String, u64>>,
    /// Why an optional sink (a viewer) was dropped.
    dropped: Option<String>,
}

pub struct SessionWriter {
    dir: PathBuf,
    options: SessionOptions,
    c: Counts,
    frames_csv: AppendLog,
    frames_tum: AppendLog,
    masks_csv: Option<AppendLog>,
    commands_csv: AppendLog,
    subgoals_csv: AppendLog,
    subgoal_pixels_csv: Option<AppendLog>,
    odometry_csv: AppendLog,
    traces: AppendLog,
    /// `session.mcap` and the rerun recordings asked for.
    sinks: Vec<SinkSlot>,
    last_sink_flush: Instant,
    /// None once finished.
    images: Option<Sender<Image>>,
    writer: Option<JoinHandle<Result<(), RecordError>>>,
    images_written: Written,
    /// Why recording stopped early (the disk failed): the files written before stay, nothing
    /// more is written, and the recorder keeps running so that the pipeline does not go down.
    stopped: Option<String>,
    /// Capture time of the first message: CSV times are seconds since then.
    t0: Option<u64>,
    pose: PlanarPose,
    last_manifest: Instant,
    /// Topics a malformed message was already reported for.
    malformed_topics: Vec<&'static str>,
}

impl SessionWriter {
    /// Starts a session in `dir`, which must not hold one.
    pub fn create(dir: &Path, options: SessionOptions) -> Result<SessionWriter, RecordError> {
        if dir.join("session.json").exists() {
            return Err(RecordError::Exists(dir.to_path_buf()));
        }
        if options.every == 0 {
            return Err(RecordError::ZeroEvery);
        }
        // Before anything is created: a build without rerun refuses --rerun here.
        options.sinks.check()?;
        let mut folders = vec![dir.join("frames")];
        if options.stage_inputs {
            folders.push(dir.join("masks"));
        }
        for path in folders {
            std::fs::create_dir_all(&path).map_err(|source| RecordError::Create {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let log = |name: &str, header: Option<&str>| AppendLog::open(&dir.join(name), header);
        let optional = |name: &str, header: &str| -> Result<Option<AppendLog>, FileError> {
            options
                .stage_inputs
                .then(|| log(name, Some(header)))
                .transpose()
        };
        // PNG encoding and the disk run on a writer thread; the loop only hands images over.
        let (images, rx) = bounded::<Image>(options.queue.max(1));
        let images_written: Written = Arc::new([AtomicU64::new(0), AtomicU64::new(0)]);
        let written = images_written.clone();
        let writer = std::thread::spawn(move || -> Result<(), RecordError> {
            for image in rx {
                let kind = image.kind();
                encode(image)?;
                written[kind].fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        });
        let sinks = options
            .sinks
            .open(dir)?
            .into_iter()
            .map(|sink| SinkSlot {
                key: sink.manifest_key(),
                target: sink.target(),
                sink: Some(sink),
                counts: None,
                dropped: None,
            })
            .collect();
        let w = SessionWriter {
            dir: dir.to_path_buf(),
            sinks,
            last_sink_flush: Instant::now(),
            frames_csv: log("frames.csv", Some("frame_id,capture_s,file"))?,
            frames_tum: log("frames.tum", None)?,
            masks_csv: optional(
                "masks.csv",
                "frame_id,capture_s,width,height,threshold,source,file",
            )?,
            commands_csv: log(
                "commands.csv",
                Some("capture_s,frame_id,v,w,idle,goal_reached,end_to_end_ms"),
            )?,
            subgoals_csv: log(
                "subgoals.csv",
                Some("capture_s,frame_id,localized_node,subgoal_node,goal_node,confidence,state"),
            )?,
            subgoal_pixels_csv: optional(
                "subgoal_pixels.csv",
                "capture_s,frame_id,valid,u,v,alpha,goal_reached,status",
            )?,
            odometry_csv: log("odometry.csv", Some("capture_s,x,y,theta,v,w,placed"))?,
            traces: log("traces.jsonl", None)?,
            images: Some(images),
            writer: Some(writer),
            images_written,
            stopped: None,
            options,
            c: Counts::default(),
            t0: None,
            pose: PlanarPose::default(),
            last_manifest: Instant::now(),
            malformed_topics: Vec::new(),
        };
        w.write_manifest(false)?;
        Ok(w)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Frames handed to the disk so far (the heartbeat's count).
    pub fn frames_recorded(&self) -> u64 {
        self.c.frames_recorded
    }

    /// Whether messages are still written; counts the ones that are not.
    fn recording(&mut self) -> bool {
        if self.stopped.is_some() {
            self.c.unrecorded += 1;
        }
        self.stopped.is_none()
    }

    /// Why recording stopped, if it did.
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }

    fn written(&self) -> (u64, u64) {
        let [frames, masks] = &*self.images_written;
        (
            frames.load(Ordering::Relaxed),
            masks.load(Ordering::Relaxed),
        )
    }

    /// A write failed (a full disk, a failing device): stops recording for good, says so once
    /// on stderr, and marks the manifest where the disk still allows. Every file completed
    /// before stays as it is (each image is written atomically, each CSV line flushed), and the
    /// image lists are cut back to the images on disk, so that frames.tum still has one pose
    /// per image (what `graph build` needs).
    pub fn stop_recording(&mut self, cause: RecordError) {
        if self.stopped.is_some() {
            return;
        }
        drop(self.images.take());
        for slot in &mut self.sinks {
            // The MCAP summary where the disk still takes it; otherwise the file ends after its
            // last complete chunk.
            if let Some(mut sink) = slot.sink.take() {
                let _ = sink.finish();
            }
        }
        let writer = self.writer.take().map(|w| w.join());
        // The image writer's own error says more than "it stopped".
        let reason = match (&cause, writer) {
            (RecordError::WriterStopped, Some(Ok(Err(e)))) => e.to_string(),
            _ => cause.to_string(),
        };
        // The writer wrote in the order the lists name them, and stopped at its first failure.
        let (frames, masks) = self.written();
        let cut = [
            self.frames_csv.keep_first(frames),
            self.frames_tum.keep_first(frames),
            self.masks_csv
                .as_mut()
                .map_or(Ok(()), |m| m.keep_first(masks)),
        ];
        let cut = cut
            .into_iter()
            .filter_map(Result::err)
            .map(|e| format!("; {e}"))
            .collect::<String>();
        eprintln!(
            "recorder: recording stopped: {reason}. {} keeps what was written before it ({frames} frames, {masks} masks, {} commands, {} subgoals){cut}; the pipeline goes on unrecorded",
            self.dir.display(),
            self.c.commands,
            self.c.subgoals
        );
        self.stopped = Some(reason);
        let _ = self.write_manifest(false);
    }

    /// Hands a message to every sink. An essential sink's failure (the MCAP file's disk) is the
    /// recording's; an optional one (a viewer that went away) is dropped with a warning, and the
    /// folder and the files go on.
    fn each_sink(
        &mut self,
        mut f: impl FnMut(&mut dyn SessionSink) -> Result<(), SinkError>,
    ) -> Result<(), RecordError> {
        for slot in &mut self.sinks {
            let Some(sink) = slot.sink.as_mut() else {
                continue;
            };
            if let Err(e) = f(sink.as_mut()) {
                if sink.essential() {
                    return Err(e.into());
                }
                eprintln!(
                    "recorder: {} dropped: {e}; the session goes on without it",
                    slot.target
                );
                slot.dropped = Some(e.to_string());
                slot.sink = None;
            }
        }
        Ok(())
    }

    /// Seconds since the session's first message.
    fn rel(&mut self, ns: u64) -> f64 {
        let base = *self.t0.get_or_insert(ns);
        (ns as f64 - base as f64) / 1e9
    }

    pub fn on_odometry(&mut self, o: &Odometry) -> Result<(), RecordError> {
        if !self.recording() {
            return Ok(());
        }
        let t = self.rel(o.trace.capture_ns);
        self.each_sink(|sink| sink.odometry(o))?;
        if self.options.stage_inputs {
            self.traces.line(&trace_json("odometry", &o.trace))?;
        }
        self.pose = PlanarPose {
            t,
            x: o.x as f64,
            y: o.y as f64,
            theta: o.theta as f64,
        };
        self.odometry_csv.line(&format!(
            "{t:.6},{:.5},{:.5},{:.6},{:.4},{:.4},{}",
            o.x, o.y, o.theta, o.v, o.w, o.placed
        ))?;
        self.c.odometry += 1;
        Ok(())
    }

    /// Hands an image to the writer thread; false when its queue is full (the image is dropped).
    fn queue(&self, image: Image) -> Result<bool, RecordError> {
        let images = self.images.as_ref().ok_or(RecordError::WriterStopped)?;
        match images.try_send(image) {
            Ok(()) => Ok(true),
            Err(TrySendError::Full(_)) => Ok(false),
            Err(TrySendError::Disconnected(_)) => Err(RecordError::WriterStopped),
        }
    }

    /// Whether a message's payload fits its header; one that does not is counted, said once per
    /// topic and skipped (a publisher's bug must not take the recorder down).
    fn well_formed(&mut self, topic: &'static str, problem: Option<String>) -> bool {
        let Some(problem) = problem else {
            return true;
        };
        self.c.malformed += 1;
        if !self.malformed_topics.contains(&topic) {
            self.malformed_topics.push(topic);
            eprintln!("recorder: skipping malformed {topic} messages: {problem}");
        }
        false
    }

    pub fn on_frame(&mut self, h: &FrameHeader, rgb: &[u8]) -> Result<(), RecordError> {
        if !self.recording() || !self.well_formed("frame", frame_problem(h, rgb.len())) {
            return Ok(());
        }
        self.c.frames_seen += 1;
        self.traces.line(&trace_json("frame", &h.trace))?;
        if !h.trace.frame_id.is_multiple_of(self.options.every) {
            return Ok(());
        }
        self.each_sink(|sink| sink.frame(h, rgb))?;
        let t = self.rel(h.trace.capture_ns);
        let name = format!("{:06}.png", self.c.frames_recorded + self.c.frames_dropped);
        let path = self.dir.join("frames").join(&name);
        let pixels = crate::sink::packed_rgb(h, rgb).into_owned();
        if self.queue(Image::Rgb(path, pixels, h.width, h.height))? {
            self.c.frames_recorded += 1;
            let id = h.trace.frame_id;
            self.frames_csv
                .line(&format!("{id},{t:.6},frames/{name}"))?;
            let pose = PlanarPose { t, ..self.pose };
            self.frames_tum
                .line(camera_convention_line(&pose, 1.0).trim_end())?;
        } else {
            self.c.frames_dropped += 1;
        }
        Ok(())
    }

    pub fn on_mask(&mut self, h: &MaskHeader, mask: &[u8]) -> Result<(), RecordError> {
        let needed = h.width as u64 * h.height as u64;
        let problem = too_short(mask.len(), needed, || {
            format!("bytes for a {}x{} mask", h.width, h.height)
        });
        if !self.recording() || !self.well_formed("mask", problem) {
            return Ok(());
        }
        self.each_sink(|sink| sink.mask(h, mask))?;
        if !self.options.stage_inputs {
            return Ok(());
        }
        let t = self.rel(h.trace.capture_ns);
        let name = format!("{:06}.png", self.c.masks_recorded + self.c.masks_dropped);
        let path = self.dir.join("masks").join(&name);
        let pixels = mask[..(h.width * h.height) as usize].to_vec();
        if !self.queue(Image::Gray(path, pixels, h.width, h.height))? {
            self.c.masks_dropped += 1;
            return Ok(());
        }
        self.c.masks_recorded += 1;
        if let Some(csv) = &mut self.masks_csv {
            csv.line(&format!(
                "{},{t:.6},{},{},{},{},masks/{name}",
                h.trace.frame_id, h.width, h.height, h.threshold, h.source
            ))?;
        }
        self.traces.line(&trace_json("mask", &h.trace))?;
        Ok(())
    }

    pub fn on_command(&mut self, m: &Command) -> Result<(), RecordError> {
        if !self.recording() {
            return Ok(());
        }
        let t = self.rel(m.trace.capture_ns);
        let e2e = m
            .trace
            .end_to_end_ns()
            .map(|n| n as f64 / 1e6)
            .unwrap_or(f64::NAN);
        let row = format!(
            "{t:.6},{},{:.4},{:.4},{},{},{e2e:.3}",
            m.trace.frame_id, m.v, m.w, m.idle, m.goal_reached
        );
        row_and_trace(
            &mut self.commands_csv,
            &mut self.traces,
            "command",
            &m.trace,
            &row,
        )?;
        self.each_sink(|sink| sink.command(m))?;
        self.c.commands += 1;
        Ok(())
    }

    pub fn on_subgoal(&mut self, s: &Subgoal) -> Result<(), RecordError> {
        if !self.recording() {
            return Ok(());
        }
        let t = self.rel(s.trace.capture_ns);
        let row = format!(
            "{t:.6},{},{},{},{},{:.4},{}",
            s.trace.frame_id, s.localized_node, s.subgoal_node, s.goal_node, s.confidence, s.state
        );
        row_and_trace(
            &mut self.subgoals_csv,
            &mut self.traces,
            "subgoal",
            &s.trace,
            &row,
        )?;
        self.each_sink(|sink| sink.subgoal(s))?;
        self.c.subgoals += 1;
        Ok(())
    }

    /// Written with every digit (`{}` prints the shortest exact form), so a replay plans on the
    /// very pixel the controller had.
    pub fn on_subgoal_pixel(&mut self, p: &SubgoalPixel) -> Result<(), RecordError> {
        if !self.recording() {
            return Ok(());
        }
        self.each_sink(|sink| sink.subgoal_pixel(p))?;
        let t = self.rel(p.trace.capture_ns);
        if let Some(csv) = &mut self.subgoal_pixels_csv {
            let row = format!(
                "{t:.6},{},{},{},{},{},{},{}",
                p.trace.frame_id, p.valid, p.u, p.v, p.alpha, p.goal_reached, p.status
            );
            row_and_trace(csv, &mut self.traces, "subgoal_pixel", &p.trace, &row)?;
            self.c.subgoal_pixels += 1;
        }
        Ok(())
    }

    /// Only the timelines (MCAP, rerun) hold matches; the folder does not.
    pub fn on_matches(
        &mut self,
        h: &MatchesHeader,
        matches: &[KeypointMatch],
    ) -> Result<(), RecordError> {
        if !self.recording() {
            return Ok(());
        }
        self.each_sink(|sink| sink.matches(h, matches))
    }

    /// Only the timelines (MCAP, rerun) hold rollouts; the folder does not.
    pub fn on_rollouts(
        &mut self,
        h: &RolloutsHeader,
        points: &[RolloutPoint],
    ) -> Result<(), RecordError> {
        let needed = h.paths as u64 * h.points_per_path as u64;
        let problem = too_short(points.len(), needed, || {
            format!("points for {} paths of {}", h.paths, h.points_per_path)
        });
        if !self.recording() || !self.well_formed("rollouts", problem) {
            return Ok(());
        }
        self.each_sink(|sink| sink.rollouts(h, points))
    }

    /// Rewrites the manifest every 2 s, so a crash leaves an accurate one, and flushes the sinks
    /// every second.
    pub fn tick(&mut self) -> Result<(), RecordError> {
        if self.last_sink_flush.elapsed() > SINK_FLUSH {
            self.each_sink(|sink| sink.flush())?;
            self.last_sink_flush = Instant::now();
        }
        if self.stopped.is_none() && self.last_manifest.elapsed() > Duration::from_secs(2) {
            self.write_manifest(false)?;
            self.last_manifest = Instant::now();
        }
        Ok(())
    }

    fn write_manifest(&self, done: bool) -> Result<(), RecordError> {
        let (c, o) = (&self.c, &self.options);
        let mut m = serde_json::json!({
            "format": FORMAT,
            "pipeline": o.pipeline,
            "every": o.every,
            "complete": done,
            "frames_seen": c.frames_seen,
            "frames_recorded": c.frames_recorded,
            "frames_dropped": c.frames_dropped,
            "commands": c.commands,
            "subgoals": c.subgoals,
            "odometry": c.odometry,
            "frames_written": self.written().0,
        });
        if c.malformed > 0 {
            m["malformed"] = c.malformed.into();
        }
        if let Some(reason) = &self.stopped {
            m["stopped"] = reason.as_str().into();
            m["unrecorded"] = c.unrecorded.into();
        }
        for slot in &self.sinks {
            let key = slot.key;
            m[key] = slot.target.as_str().into();
            if let Some(counts) = &slot.counts {
                m[format!("{key}_messages")] = serde_json::json!(counts);
            }
            if let Some(why) = &slot.dropped {
                m[format!("{key}_dropped")] = why.as_str().into();
            }
        }
        if o.stage_inputs {
            m["masks_recorded"] = c.masks_recorded.into();
            m["masks_dropped"] = c.masks_dropped.into();
            m["subgoal_pixels"] = c.subgoal_pixels.into();
        }
        let text = serde_json::to_string_pretty(&m).expect("a JSON value serializes");
        write_atomically(&self.dir.join("session.json"), text.as_bytes())?;
        Ok(())
    }

    /// Waits for the images, syncs every file and marks the session complete; returns a summary.
    pub fn finish(&mut self) -> Result<String, RecordError> {
        if let Some(reason) = &self.stopped {
            return Ok(format!(
                "recording had stopped ({reason}); {} frames, {} commands, {} subgoals in {}",
                self.written().0,
                self.c.commands,
                self.c.subgoals,
                self.dir.display()
            ));
        }
        drop(self.images.take());
        let writer = self.writer.take().ok_or(RecordError::WriterStopped)?;
        writer.join().map_err(|_| RecordError::WriterPanicked)??;
        for slot in &mut self.sinks {
            let Some(mut sink) = slot.sink.take() else {
                continue;
            };
            match sink.finish() {
                Ok(counts) => slot.counts = Some(counts),
                Err(e) if !sink.essential() => slot.dropped = Some(e.to_string()),
                Err(e) => return Err(e.into()),
            }
        }
        let (frames, masks) = self.written();
        let written = frames + masks;
        for log in [
            Some(&mut self.frames_csv),
            Some(&mut self.frames_tum),
            self.masks_csv.as_mut(),
            Some(&mut self.commands_csv),
            Some(&mut self.subgoals_csv),
            self.subgoal_pixels_csv.as_mut(),
            Some(&mut self.odometry_csv),
            Some(&mut self.traces),
        ]
        .into_iter()
        .flatten()
        {
            log.sync()?;
        }
        self.write_manifest(true)?;
        let c = &self.c;
        Ok(format!(
            "{written} images ({} frames dropped), {} commands, {} subgoals in {}",
            c.frames_dropped,
            c.commands,
            c.subgoals,
            self.dir.display()
        ))
    }
}
/// What is wrong with a frame of `len` payload bytes under `h`, if anything.
fn frame_problem(h: &FrameHeader, len: usize) -> Option<String> {
    if h.encoding != encoding::RGB8 {
        return Some(format!(
            "encoding {} (only RGB8 = 1 is recorded)",
            h.encoding
        ));
    }
    if (h.stride as u64) < h.width as u64 * 3 {
        return Some(format!("stride {} < 3 x width {}", h.stride, h.width));
    }
    let needed = h.stride as u64 * h.height as u64;
    too_short(len, needed, || {
        format!(
            "bytes for a {}x{} frame of stride {}",
            h.width, h.height, h.stride
        )
    })
}

/// "`len` <what> (needs `needed`)" when a payload of `len` elements is shorter than its header
/// says.
fn too_short(len: usize, needed: u64, what: impl FnOnce() -> String) -> Option<String> {
    ((len as u64) < needed).then(|| format!("{len} {} (needs {needed})", what()))
}

/// One CSV row and its trace line, always together: [`crate::read::read_session`] pairs the n-th row of
/// a topic with the n-th trace line of that topic.
fn row_and_trace(
    csv: &mut AppendLog,
    traces: &mut AppendLog,
    topic: &str,
    trace: &Trace,
    row: &str,
) -> Result<(), RecordError> {
    csv.line(row)?;
    traces.line(&trace_json(topic, trace))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_types::Stage;

    fn trace(i: u64, stage: Stage) -> Trace {
        let t = 1_000_000_000 + i * 100_000_000;
        Trace::new(i, t).derive(stage, t + 1_000, t + 2_000)
    }

    #[test]
    fn messages_whose_payload_does_not_fit_their_header_are_skipped_and_counted() {
        let dir = pixelnav_files::scratch_dir("malformed").unwrap();
        let options = SessionOptions {
            pipeline: "p".into(),
            every: 1,
            queue: 8,
            stage_inputs: true,
            sinks: SinkOptions {
                mcap: Some(Default::default()),
                ..Default::default()
            },
        };
        let mut w = SessionWriter::create(&dir, options).unwrap();
        let h = FrameHeader::rgb8(trace(0, Stage::Camera), 0, 4, 2);
        w.on_frame(&h, &[7; 24]).unwrap();
        w.on_frame(&h, &[7; 23]).unwrap();
        let padded_wrong = FrameHeader { stride: 11, ..h };
        w.on_frame(&padded_wrong, &[7; 24]).unwrap();
        // Rows padded to 16 bytes: recorded, packed for the PNG.
        let padded = FrameHeader { stride: 16, ..h };
        w.on_frame(&padded, &[9; 32]).unwrap();
        let m = MaskHeader {
            trace: trace(0, Stage::Traversability),
            width: 4,
            height: 2,
            ..MaskHeader::default()
        };
        w.on_mask(&m, &[1; 8]).unwrap();
        w.on_mask(&m, &[1; 7]).unwrap();
        let r = RolloutsHeader {
            trace: trace(0, Stage::Controller),
            paths: 2,
            points_per_path: 3,
        };
        w.on_rollouts(&r, &[RolloutPoint::default(); 6]).unwrap();
        w.on_rollouts(&r, &[RolloutPoint::default(); 5]).unwrap();
        let matches = MatchesHeader {
            trace: trace(0, Stage::Subgoal),
            node: 3,
            image_width: 4,
            image_height: 2,
            inliers: 1,
        };
        w.on_matches(&matches, &[KeypointMatch::default(); 2])
            .unwrap();
        w.finish().unwrap();
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("session.json")).unwrap()).unwrap();
        assert_eq!(manifest["malformed"], 4, "{manifest}");
        assert_eq!(manifest["frames_recorded"], 2, "{manifest}");
        assert_eq!(manifest["masks_recorded"], 1, "{manifest}");
        let counts = &manifest["mcap_messages"];
        assert_eq!(counts["/pixelnav/frame"], 2, "{manifest}");
        let png = image::open(dir.join("frames/000001.png"))
            .unwrap()
            .into_rgb8();
        assert_eq!((png.width(), png.height(), png.as_raw()[0]), (4, 2, 9));
        assert_eq!(counts["/pixelnav/mask"], 1, "{manifest}");
        assert_eq!(counts["/pixelnav/rollouts"], 1, "{manifest}");
        assert_eq!(counts["/pixelnav/matches"], 1, "{manifest}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
