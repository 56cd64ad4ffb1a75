//! The `camera` service: frames from a V4L2 device or a replay, resized to the robot's processing
//! resolution, published on `frame` with a trace that starts at the capture time.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use pixelnav_bus::{Bus, HeartbeatPublisher, Publisher, shutdown_requested};
use pixelnav_config::RobotConfig;
use pixelnav_types::{
    FrameHeader, PipelineName, Stage, Trace, monotonic_ns, service_state, topics,
};

use crate::decode::resize_rgb;
use crate::replay::Replay;
use crate::v4l2::{PixelFormat, V4l2Camera};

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
    /// Replay an image folder or a recorded session instead of a device.
    #[arg(long)]
    pub replay: Option<PathBuf>,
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

struct Output {
    publisher: Publisher<FrameHeader, [u8]>,
    camera_id: u32,
    width: u32,
    height: u32,
    frame_id: u64,
}

impl Output {
    fn publish(&mut self, rgb: &[u8], w: u32, h: u32, capture_ns: u64) -> Result<()> {
        let resized;
        let pixels = if (w, h) == (self.width, self.height) {
            rgb
        } else {
            resized = resize_rgb(rgb, w, h, self.width, self.height)?;
            &resized
        };
        let mut trace = Trace::new(self.frame_id, capture_ns);
        trace.push(Stage::Camera, capture_ns, monotonic_ns());
        self.publisher.send_copy(
            FrameHeader::rgb8(trace, self.camera_id, self.width, self.height),
            pixels,
        )?;
        self.frame_id += 1;
        Ok(())
    }
}

pub fn run(args: CameraArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let k = robot.camera.intrinsics;
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "camera")?;
    let mut out = Output {
        publisher: bus.slice_publisher(&topics::FRAME, k.width as usize * k.height as usize * 3)?,
        camera_id: args.camera_id,
        width: k.width,
        height: k.height,
        frame_id: 0,
    };
    let mut heartbeat = HeartbeatPublisher::new(&bus, "camera", Duration::from_millis(250))?;
    if let Some(dir) = &args.replay {
        let mut replay = Replay::open(
            dir,
            args.timestamps.as_deref(),
            args.fps,
            args.speed,
            args.looped,
        )?;
        eprintln!(
            "camera: replaying {} frames from {} at {}x speed",
            replay.len(),
            dir.display(),
            args.speed
        );
        heartbeat.beat(service_state::READY, 0)?;
        while let Some(due) = replay.due() {
            loop {
                if shutdown_requested() {
                    return stop(&mut heartbeat, &out);
                }
                let left = due.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                std::thread::sleep(left.min(Duration::from_millis(20)));
                heartbeat.beat_if_due(out.publisher.sent())?;
            }
            match replay.take() {
                Ok((rgb, w, h)) => out.publish(&rgb, w, h, monotonic_ns())?,
                Err(e) => eprintln!("camera: skipped {e}"),
            }
            heartbeat.beat_if_due(out.publisher.sent())?;
        }
        eprintln!(
            "camera: replay finished, {} frames published, {} unreadable",
            out.frame_id, replay.bad_frames
        );
        return stop(&mut heartbeat, &out);
    }

    let device = args.device.as_ref().context("give --device or --replay")?;
    let mut cam = V4l2Camera::open(
        device,
        args.format,
        args.capture_width,
        args.capture_height,
        args.fps.round().max(1.0) as u32,
    )?;
    eprintln!("camera: streaming {}", cam.describe());
    heartbeat.beat(service_state::READY, 0)?;
    let mut rgb = Vec::new();
    let mut last_frame = Instant::now();
    while !shutdown_requested() {
        match cam.next_frame(&mut rgb, Duration::from_millis(100))? {
            Some(capture) => {
                out.publish(&rgb, cam.width, cam.height, capture)?;
                last_frame = Instant::now();
            }
            None if last_frame.elapsed().as_secs_f64() > args.stall_timeout_s => bail!(
                "{}: no good frame for {:.1} s ({} bad frames)",
                device.display(),
                last_frame.elapsed().as_secs_f64(),
                cam.bad_frames
            ),
            None => {}
        }
        heartbeat.beat_if_due(out.publisher.sent())?;
    }
    stop(&mut heartbeat, &out)
}

fn stop(heartbeat: &mut HeartbeatPublisher, out: &Output) -> Result<()> {
    heartbeat.beat(service_state::STOPPING, out.publisher.sent())?;
    Ok(())
}
