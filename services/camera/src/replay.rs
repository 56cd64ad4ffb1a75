//! Replay of recorded images as if a camera delivered them: an image folder (sorted by name) with
//! optional timestamps, or a session written by the recorder (`frames/` + `frames.csv`). Frames
//! are paced by their recorded times (scaled by `speed`) or at a fixed rate.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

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

pub struct Replay {
    frames: Vec<PathBuf>,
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
        Ok(Replay {
            frames,
            times,
            speed,
            looped,
            next: 0,
            start: Instant::now(),
            bad_frames: 0,
        })
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// When the next frame is due, or `None` at the end of a replay that does not loop.
    pub fn due(&mut self) -> Option<Instant> {
        if self.next == self.frames.len() {
            if !self.looped {
                return None;
            }
            // Start over one frame period after the last frame.
            let period = self.times.last().copied().unwrap_or(0.0) / self.frames.len() as f64;
            self.start +=
                Duration::from_secs_f64((self.times.last().unwrap_or(&0.0) + period) / self.speed);
            self.next = 0;
        }
        Some(self.start + Duration::from_secs_f64(self.times[self.next] / self.speed))
    }

    /// Loads the next frame as RGB8 (width, height); advances even when the image is bad.
    pub fn take(&mut self) -> Result<(Vec<u8>, u32, u32), BadFrame> {
        let path = &self.frames[self.next];
        self.next += 1;
        let img = image::open(path).map_err(|source| {
            self.bad_frames += 1;
            BadFrame {
                path: path.clone(),
                source,
            }
        })?;
        let rgb = img.into_rgb8();
        let (w, h) = rgb.dimensions();
        Ok((rgb.into_raw(), w, h))
    }
}

/// A recorded image that cannot be read (it is skipped and counted).
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct BadFrame {
    pub path: PathBuf,
    pub source: image::ImageError,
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
}
