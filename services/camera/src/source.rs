//! Where the camera service's frames come from (a V4L2 device or a replay), and the stage that
//! turns each into a `frame` message: numbered, resized to the processing resolution, traced from
//! its capture time.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use pixelnav_types::{FrameHeader, Stage, Trace, monotonic_ns};

use crate::decode::{DecodeError, resize_rgb};
use crate::replay::Replay;
use crate::v4l2::{PixelFormat, V4l2Camera};

/// Numbers frames and brings them to the resolution the pipeline processes.
pub struct CameraStage {
    camera_id: u32,
    width: u32,
    height: u32,
    frame_id: u64,
}

impl CameraStage {
    pub fn new(camera_id: u32, width: u32, height: u32) -> CameraStage {
        CameraStage {
            camera_id,
            width,
            height,
            frame_id: 0,
        }
    }

    /// Frames handed out so far.
    pub fn frames(&self) -> u64 {
        self.frame_id
    }

    /// The `frame` message of an RGB8 image `w`x`h` captured at `capture_ns`.
    pub fn on_image<'a>(
        &mut self,
        rgb: &'a [u8],
        w: u32,
        h: u32,
        capture_ns: u64,
    ) -> Result<(FrameHeader, Cow<'a, [u8]>), DecodeError> {
        let pixels = if (w, h) == (self.width, self.height) {
            Cow::Borrowed(rgb)
        } else {
            Cow::Owned(resize_rgb(rgb, w, h, self.width, self.height)?)
        };
        let mut trace = Trace::new(self.frame_id, capture_ns);
        trace.push(Stage::Camera, capture_ns, monotonic_ns());
        self.frame_id += 1;
        let header = FrameHeader::rgb8(trace, self.camera_id, self.width, self.height);
        Ok((header, pixels))
    }
}

/// What [`FrameSource::next`] found.
pub enum Next {
    /// An image in the source's buffer: its size and capture time.
    Image {
        width: u32,
        height: u32,
        capture_ns: u64,
    },
    /// Nothing yet (the service beats and checks for shutdown before asking again).
    Waiting,
    /// A recorded image could not be read; the replay goes on.
    Skipped(String),
    /// The replay is over.
    End,
}

#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("{}: no good frame for {seconds:.1} s ({bad_frames} bad frames)", device.display())]
    Stalled {
        device: PathBuf,
        seconds: f64,
        bad_frames: u64,
    },
    #[error("{}: {source}", device.display())]
    Device {
        device: PathBuf,
        source: std::io::Error,
    },
}

pub enum FrameSource {
    /// Recorded images, paced by their times.
    Replay(Replay),
    /// A device that delivers no frame for `stall_timeout_s` is an error (the supervisor restarts
    /// the service).
    Device {
        camera: V4l2Camera,
        path: PathBuf,
        stall_timeout_s: f64,
        last_frame: Instant,
    },
}

impl FrameSource {
    /// Replays the images of `dir` (a folder or a recorded session) at `speed` times their
    /// recorded pace (`fps` without timestamps).
    pub fn replay(
        dir: &Path,
        timestamps: Option<&Path>,
        fps: f64,
        speed: f64,
        looped: bool,
        topic: Option<&str>,
    ) -> anyhow::Result<FrameSource> {
        let is_mcap = dir
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
        let replay = match (is_mcap, timestamps, topic) {
            (true, None, _) => Replay::open_mcap(dir, topic, speed, looped)?,
            (true, Some(_), _) => anyhow::bail!(
                "--timestamps: {} carries its own times; replay it without",
                dir.display()
            ),
            (false, _, Some(_)) => anyhow::bail!(
                "--topic: {} is not an MCAP file; --topic picks an MCAP file's image topic",
                dir.display()
            ),
            (false, _, None) => Replay::open(dir, timestamps, fps, speed, looped)?,
        };
        eprintln!(
            "camera: replaying {} frames from {} at {speed}x speed",
            replay.len(),
            dir.display(),
        );
        Ok(FrameSource::Replay(replay))
    }

    /// Streams the V4L2 device at `path`, asked for `size` and `fps`.
    pub fn device(
        path: PathBuf,
        format: PixelFormat,
        size: (u32, u32),
        fps: f64,
        stall_timeout_s: f64,
    ) -> anyhow::Result<FrameSource> {
        let fps = fps.round().max(1.0) as u32;
        let camera = V4l2Camera::open(&path, format, size.0, size.1, fps)?;
        eprintln!("camera: streaming {}", camera.describe());
        Ok(FrameSource::Device {
            camera,
            path,
            stall_timeout_s,
            last_frame: Instant::now(),
        })
    }

    /// Images that could not be read or decoded so far.
    pub fn bad_frames(&self) -> u64 {
        match self {
            FrameSource::Replay(replay) => replay.bad_frames,
            FrameSource::Device { camera, .. } => camera.bad_frames,
        }
    }

    /// Sleeps at most 20 ms (a replay) or 100 ms (a device) for the next image, into `rgb`.
    pub fn next(&mut self, rgb: &mut Vec<u8>) -> Result<Next, SourceError> {
        match self {
            FrameSource::Replay(replay) => {
                let Some(due) = replay.due() else {
                    return Ok(Next::End);
                };
                let left = due.saturating_duration_since(Instant::now());
                if !left.is_zero() {
                    std::thread::sleep(left.min(Duration::from_millis(20)));
                    return Ok(Next::Waiting);
                }
                Ok(match replay.take() {
                    Ok((image, width, height)) => {
                        *rgb = image;
                        Next::Image {
                            width,
                            height,
                            capture_ns: monotonic_ns(),
                        }
                    }
                    Err(e) => Next::Skipped(e.to_string()),
                })
            }
            FrameSource::Device {
                camera,
                path,
                stall_timeout_s,
                last_frame,
            } => match camera.next_frame(rgb, Duration::from_millis(100)) {
                Ok(Some(capture_ns)) => {
                    *last_frame = Instant::now();
                    Ok(Next::Image {
                        width: camera.width,
                        height: camera.height,
                        capture_ns,
                    })
                }
                Ok(None) if last_frame.elapsed().as_secs_f64() > *stall_timeout_s => {
                    Err(SourceError::Stalled {
                        device: path.clone(),
                        seconds: last_frame.elapsed().as_secs_f64(),
                        bad_frames: camera.bad_frames,
                    })
                }
                Ok(None) => Ok(Next::Waiting),
                Err(source) => Err(SourceError::Device {
                    device: path.clone(),
                    source,
                }),
            },
        }
    }
}
