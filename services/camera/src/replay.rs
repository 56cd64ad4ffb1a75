//! Replay of recorded images as if a camera delivered them: an image folder (sorted by name) with
//! optional timestamps, a session written by the recorder (`frames/` + `frames.csv`), or an MCAP
//! file (the recorder's `session.mcap`, or a ROS 2 bag's image topic). Frames are paced by their
//! recorded times (scaled by `speed`) or at a fixed rate.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use std::borrow::Cow;

use anyhow::{Context, Result, bail};
use pixelnav_mcap::images::{decode_rgb8, image_channels, image_messages};

/// Reads timestamps, one per frame: the first numeric field of each line (space- or
/// comma-separated), so TUM trajectories, `frames.csv`, `truth.csv` and plain lists all work.
/// Lines starting with `#` and a header line are skipped.
pub fn read_timestamps(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    parse_timestamps(path, &text)
}

/// [`read_timestamps`] of a file's text (`path` names it in errors).
pub fn parse_timestamps(path: &Path, text: &str) -> Result<Vec<f64>> {
    let mut out: Vec<f64> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first = line.split([' ', '\t', ',']).next().unwrap_or("");
        match first.parse::<f64>() {
            Ok(t) if t.is_finite() => {
                if let Some(prev) = out.last()
                    && t < *prev
                {
                    bail!(
                        "{}: line {}: time {t} goes back from {prev}",
                        path.display(),
                        i + 1
                    );
                }
                out.push(t);
            }
            _ if out.is_empty() => {} // a header
            _ => bail!(
                "{}: line {}: {first:?} is not a time in seconds",
                path.display(),
                i + 1
            ),
        }
    }
    Ok(out)
}

/// Where the replayed images come from.
enum Frames {
    Files(Vec<PathBuf>),
    Mcap(McapFrames),
}

/// One image topic of an MCAP file, read in file order.
struct McapFrames {
    path: PathBuf,
    topic: &'static str,
    /// The file's bytes, kept for the life of the process (a replay is what the process does).
    bytes: &'static [u8],
    messages: Box<dyn Iterator<Item = (u64, Cow<'static, [u8]>, String)>>,
    count: usize,
}

impl McapFrames {
    fn restart(&mut self) {
        self.messages = Box::new(image_messages(self.bytes, self.topic));
    }
}

pub struct Replay {
    frames: Frames,
    /// Seconds from the first frame.
    times: Vec<f64>,
    speed: f64,
    looped: bool,
    next: usize,
    start: Instant,
    /// Frames that failed to load (skipped, counted).
    pub bad_frames: u64,
}

impl Replay {
    /// `source` is an image folder or a recorder session. `timestamps` overrides the times
    /// (default: the session's `frames.csv`; for a plain folder, `fps`).
    pub fn open(
        source: &Path,
        timestamps: Option<&Path>,
        fps: f64,
        speed: f64,
        looped: bool,
    ) -> Result<Replay> {
        if !(speed > 0.0 && speed.is_finite()) {
            bail!("--speed {speed} must be positive");
        }
        let session = source.join("frames.csv");
        let (dir, stamps) = if source.join("frames").is_dir() && session.is_file() {
            (source.join("frames"), Some(timestamps.unwrap_or(&session)))
        } else {
            (source.to_path_buf(), timestamps)
        };
        let frames = pixelnav_files::list_images(&dir)?;
        let times = match stamps {
            Some(p) => {
                let t = read_timestamps(p)?;
                if t.len() != frames.len() {
                    bail!(
                        "{}: {} timestamps for {} images in {}: one per image",
                        p.display(),
                        t.len(),
                        frames.len(),
                        dir.display()
                    );
                }
                t.iter().map(|x| x - t[0]).collect()
            }
            None => {
                if !(fps > 0.0 && fps.is_finite()) {
                    bail!("--fps {fps} must be positive");
                }
                (0..frames.len()).map(|i| i as f64 / fps).collect()
            }
        };
        Ok(Replay::new(Frames::Files(frames), times, speed, looped))
    }

    fn new(frames: Frames, times: Vec<f64>, speed: f64, looped: bool) -> Replay {
        Replay {
            frames,
            times,
            speed,
            looped,
            next: 0,
            start: Instant::now(),
            bad_frames: 0,
        }
    }

    /// The images of `topic` in the MCAP file `path` (default: `/pixelnav/frame` when the file
    /// has it, else its only image topic), paced by their log times.
    pub fn open_mcap(path: &Path, topic: Option<&str>, speed: f64, looped: bool) -> Result<Replay> {
        if !(speed > 0.0 && speed.is_finite()) {
            bail!("--speed {speed} must be positive");
        }
        let bytes =
            std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        let channels = image_channels(path, bytes)?;
        let names = || {
            let n: Vec<String> = channels
                .iter()
                .map(|c| format!("{} ({})", c.topic, c.schema))
                .collect();
            if n.is_empty() {
                "none".to_string()
            } else {
                n.join(", ")
            }
        };
        let chosen = match topic {
            Some(t) => channels.iter().find(|c| c.topic == t),
            None => channels
                .iter()
                .find(|c| c.topic == OUR_FRAMES)
                .or(if channels.len() == 1 {
                    channels.first()
                } else {
                    None
                }),
        };
        let Some(chosen) = chosen else {
            match topic {
                Some(t) => bail!(
                    "{}: no image topic {t:?}; image topics: {}",
                    path.display(),
                    names()
                ),
                None => bail!(
                    "{}: pick the image topic with --topic; image topics: {}",
                    path.display(),
                    names()
                ),
            }
        };
        let topic: &'static str = Box::leak(chosen.topic.clone().into_boxed_str());
        let mut times = Vec::with_capacity(chosen.log_times_ns.len());
        for (i, &log_ns) in chosen.log_times_ns.iter().enumerate() {
            let t = log_ns as f64 / 1e9;
            if let Some(prev) = times.last()
                && t < *prev
            {
                bail!(
                    "{}: {topic} message {}: time {t} goes back from {prev}",
                    path.display(),
                    i + 1
                );
            }
            times.push(t);
        }
        if let Some(&t0) = times.first() {
            times.iter_mut().for_each(|t| *t -= t0);
        }
        let frames = Frames::Mcap(McapFrames {
            path: path.to_path_buf(),
            topic,
            bytes,
            messages: Box::new(image_messages(bytes, topic)),
            count: times.len(),
        });
        Ok(Replay::new(frames, times, speed, looped))
    }

    pub fn len(&self) -> usize {
        match &self.frames {
            Frames::Files(f) => f.len(),
            Frames::Mcap(m) => m.count,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// When the next frame is due, or `None` at the end of a replay that does not loop.
    pub fn due(&mut self) -> Option<Instant> {
        if self.next == self.len() {
            if !self.looped || self.is_empty() {
                return None;
            }
            if let Frames::Mcap(m) = &mut self.frames {
                m.restart();
            }
            // Start over one frame period after the last frame.
            let period = self.times.last().copied().unwrap_or(0.0) / self.len() as f64;
            self.start +=
                Duration::from_secs_f64((self.times.last().unwrap_or(&0.0) + period) / self.speed);
            self.next = 0;
        }
        Some(self.start + Duration::from_secs_f64(self.times[self.next] / self.speed))
    }

    /// Loads the next frame as RGB8 (width, height); advances even when the image is bad.
    pub fn take(&mut self) -> Result<(Vec<u8>, u32, u32), BadFrame> {
        let i = self.next;
        self.next += 1;
        let frame = match &mut self.frames {
            Frames::Files(files) => {
                let path = &files[i];
                image::open(path)
                    .map(|img| {
                        let rgb = img.into_rgb8();
                        let (w, h) = rgb.dimensions();
                        (rgb.into_raw(), w, h)
                    })
                    .map_err(|e| BadFrame {
                        image: path.display().to_string(),
                        reason: e.to_string(),
                    })
            }
            Frames::Mcap(m) => {
                let image = || format!("{} {} message {}", m.path.display(), m.topic, i + 1);
                match m.messages.next() {
                    Some((_, data, schema)) => decode_rgb8(&schema, &data).map_err(|e| BadFrame {
                        image: image(),
                        reason: e.to_string(),
                    }),
                    None => Err(BadFrame {
                        image: image(),
                        reason: "missing on the second read".into(),
                    }),
                }
            }
        };
        if frame.is_err() {
            self.bad_frames += 1;
        }
        frame
    }
}

/// The recorder's frame channel in `session.mcap`.
const OUR_FRAMES: &str = "/pixelnav/frame";

/// A recorded image that cannot be read (it is skipped and counted).
#[derive(Debug, thiserror::Error)]
#[error("{image}: {reason}")]
pub struct BadFrame {
    /// The file, or the MCAP file, topic and message number.
    pub image: String,
    pub reason: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_come_from_tum_csv_or_plain_lists_and_must_not_go_back() {
        let dir = pixelnav_files::scratch_dir("ts").unwrap();
        let f = dir.join("t");
        std::fs::write(&f, "# tum\n0.0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n").unwrap();
        assert_eq!(read_timestamps(&f).unwrap(), [0.0, 0.1]);
        std::fs::write(&f, "t,x,y\n0.5,1,2\n0.7,1,2\n").unwrap();
        assert_eq!(read_timestamps(&f).unwrap(), [0.5, 0.7]);
        std::fs::write(&f, "1\n0.5\n").unwrap();
        let e = read_timestamps(&f).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("goes back"), "{e}");
        std::fs::write(&f, "1\nx\n").unwrap();
        assert!(
            read_timestamps(&f)
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_mcap_file_replays_its_image_topic_at_its_log_times() {
        use pixelnav_mcap::ros2::{Image, image_type};
        use pixelnav_mcap::{McapWriter, WriterOptions};
        let dir = pixelnav_files::scratch_dir("mcap-replay").unwrap();
        let file = dir.join("bag.mcap");
        let mut w = McapWriter::create(&file, WriterOptions::default()).unwrap();
        let cam = w.ros2_channel("/cam/image", &image_type()).unwrap();
        let other = w.ros2_channel("/cam/depth", &image_type()).unwrap();
        for (i, t) in [(0u8, 5_000_000_000u64), (1, 5_500_000_000)] {
            let bgr = [i, 20, 30, i, 20, 30];
            let image = Image {
                stamp_ns: t,
                frame_id: "cam",
                width: 2,
                height: 1,
                encoding: "bgr8",
                step: 6,
                data: &bgr,
            };
            w.image(cam, t, &image).unwrap();
            w.image(other, t, &image).unwrap();
        }
        w.finish().unwrap();
        let err = |topic| {
            Replay::open_mcap(&file, topic, 1.0, false)
                .err()
                .unwrap()
                .to_string()
        };
        let e = err(None);
        assert!(e.contains("--topic") && e.contains("/cam/depth"), "{e}");
        let e = err(Some("/x"));
        assert!(e.contains("no image topic \"/x\""), "{e}");
        let mut r = Replay::open_mcap(&file, Some("/cam/image"), 1.0, false).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r.times, [0.0, 0.5]);
        assert_eq!(r.take().unwrap(), (vec![30, 20, 0, 30, 20, 0], 2, 1));
        assert_eq!(
            r.take().unwrap().0[2],
            1,
            "the second frame, BGR turned RGB"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
