//! The `camera` service: frames from a V4L2 device or a replay, resized to the robot's processing
//! resolution, published on `frame` with a trace that starts at the capture time.

use std::path::PathBuf;

use anyhow::{Context, Result};
use pixelnav_bus::{Node, shutdown_requested};
use pixelnav_config::RobotConfig;
use pixelnav_types::topics;

use crate::source::{CameraStage, FrameSource, Next};
use crate::v4l2::PixelFormat;

#[derive(clap::Args, Debug, Clone)]
pub struct CameraArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub camera_id: u32,
    /// A V4L2 capture device (/dev/video0).
    #[arg(long, required_unless_present = "replay", conflicts_with = "replay")]
    pub device: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "mjpeg")]
    pub format: PixelFormat,
    /// Capture resolution asked of the device (frames are resized to the robot's intrinsics).
    #[arg(long, default_value_t = 640)]
    pub capture_width: u32,
    #[arg(long, default_value_t = 480)]
    pub capture_height: u32,
    /// Device frame rate; for a replay without timestamps, the replay rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Replay an image folder, a recorded session or an MCAP file (`session.mcap`, a ROS 2
    /// bag) instead of a device.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// The image topic of an MCAP replay (default: the recorder's frames, or the file's only
    /// image topic).
    #[arg(long, requires = "replay")]
    pub topic: Option<String>,
    /// Replay times, one per image (TUM, CSV or plain; first numeric field).
    #[arg(long, requires = "replay")]
    pub timestamps: Option<PathBuf>,
    /// Replay speed factor (2 = twice as fast as recorded).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start the replay over at its end instead of exiting.
    #[arg(long = "loop")]
    pub looped: bool,
    /// A device that delivers no frame for this long is an error (the supervisor restarts us).
    #[arg(long, default_value_t = 2.0)]
    pub stall_timeout_s: f64,
}

/// The replay, or the device (`--device`), opened as the arguments say.
fn open_source(a: &CameraArgs) -> Result<FrameSource> {
    Ok(match &a.replay {
        Some(dir) => {
            let ts = a.timestamps.as_deref();
            let topic = a.topic.as_deref();
            FrameSource::replay(dir, ts, a.fps, a.speed, a.looped, topic)?
        }
        None => {
            let path = a.device.clone().context("give --device or --replay")?;
            let size = (a.capture_width, a.capture_height);
            FrameSource::device(path, a.format, size, a.fps, a.stall_timeout_s)?
        }
    })
}

pub fn run(args: CameraArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let k = robot.camera.intrinsics;
    let mut node = Node::open(&args.pipeline, "camera")?;
    let frame_len = k.width as usize * k.height as usize * 3;
    let frames = node.bus().slice_publisher(&topics::FRAME, frame_len)?;
    let mut stage = CameraStage::new(args.camera_id, k.width, k.height);
    let mut source = open_source(&args)?;
    node.ready()?;
    let mut rgb = Vec::new();
    while !shutdown_requested() {
        match source.next(&mut rgb)? {
            Next::Image {
                width: w,
                height: h,
                capture_ns: t,
            } => {
                let (header, pixels) = stage.on_image(&rgb, w, h, t)?;
                frames.send_copy(header, &pixels)?;
            }
            Next::Waiting => {}
            Next::Skipped(why) => eprintln!("camera: skipped {why}"),
            Next::End => {
                let bad = source.bad_frames();
                let published = stage.frames();
                eprintln!(
                    "camera: replay finished, {published} frames published, {bad} unreadable"
                );
                break;
            }
        }
        node.beat_if_due(frames.sent())?;
    }
    node.stopping(frames.sent())?;
    Ok(())
}
