//! `pixelnav record convert DIR --to mcap|rrd`: a session recorded as a folder (before the
//! recorder wrote MCAP, or with `--no-mcap`) into its `session.mcap` or `session.rrd`, through
//! the sink the recorder writes live. The file is written under a temporary name and renamed when
//! complete, so a failed or interrupted conversion leaves no half file. Masks and subgoal pixels
//! are in a folder only when it was recorded with `--stage-inputs`.

use std::collections::HashMap;
use std::path::Path;

use pixelnav_mcap::WriterOptions;
use pixelnav_types::{FrameHeader, Odometry, Trace};

use crate::mcap_session::SessionMcap;
use crate::read::{Message, SessionError, err, read_session_with, read_traces};
use crate::sink::{RRD_FILE, SessionSink, rerun_file};

/// Messages written per kind.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Converted {
    pub frames: u64,
    pub masks: u64,
    pub commands: u64,
    pub odometry: u64,
    pub subgoals: u64,
    pub subgoal_pixels: u64,
}

/// What a session converts into.
#[derive(Debug, Clone, Copy)]
pub enum ConvertTo<'a> {
    /// `session.mcap`, written this way.
    Mcap(WriterOptions),
    /// `session.rrd` (needs the `rerun` feature), with this taught graph drawn.
    Rrd(Option<&'a Path>),
}

impl ConvertTo<'_> {
    /// The file's name in the session folder.
    pub fn file(&self) -> &'static str {
        match self {
            ConvertTo::Mcap(_) => crate::mcap_session::FILE,
            ConvertTo::Rrd(_) => RRD_FILE,
        }
    }

    fn create(&self, path: &Path) -> Result<Box<dyn SessionSink>, SessionError> {
        Ok(match self {
            ConvertTo::Mcap(o) => Box::new(SessionMcap::create_at(path, *o)?),
            ConvertTo::Rrd(graph) => rerun_file(path, *graph)?,
        })
    }
}

/// Converts the folder session `dir` into `dir/session.mcap` or `dir/session.rrd` (which must
/// not exist); `progress` hears (frames done, frames in all).
pub fn convert_session(
    dir: &Path,
    to: ConvertTo<'_>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Converted, SessionError> {
    let out = dir.join(to.file());
    if out.exists() {
        return Err(err(&out, "already there; remove it to convert again"));
    }
    // Stage inputs, commands, subgoals: everything but frames, checked before anything is written.
    let traces = read_traces(dir)?;
    let messages = read_session_with(dir, &traces)?;
    let frame_traces: HashMap<u64, Trace> = traces
        .iter()
        .filter(|(topic, _)| topic == "frame")
        .map(|(_, t)| (t.frame_id, *t))
        .collect();
    let frames_csv = dir.join("frames.csv");
    let rows = std::fs::read_to_string(&frames_csv).map_err(|e| err(&frames_csv, e))?;
    let frames: Vec<(u64, f64, String)> = rows
        .lines()
        .skip(1)
        .enumerate()
        .map(|(i, row)| {
            let f: Vec<&str> = row.split(',').collect();
            let bad = || {
                err(
                    &frames_csv,
                    format!("line {}: not frame_id,capture_s,file", i + 2),
                )
            };
            match f.as_slice() {
                [id, t, file] => Ok((
                    id.parse().map_err(|_| bad())?,
                    t.parse().map_err(|_| bad())?,
                    file.to_string(),
                )),
                _ => Err(bad()),
            }
        })
        .collect::<Result<_, _>>()?;

    let tmp = dir.join(format!("{}.tmp.{}", to.file(), std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let written = to.create(&tmp).and_then(|mut sink| {
        write(
            dir,
            sink.as_mut(),
            &messages,
            &frames,
            &frame_traces,
            progress,
        )
    });
    match written {
        Ok(c) => {
            std::fs::rename(&tmp, &out)
                .map_err(|e| err(&out, format!("cannot rename into place: {e}")))?;
            Ok(c)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn write(
    dir: &Path,
    m: &mut dyn SessionSink,
    messages: &[crate::read::Recorded],
    frames: &[(u64, f64, String)],
    frame_traces: &HashMap<u64, Trace>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Converted, SessionError> {
    let mut c = Converted::default();
    // The session's clock origin: CSV times are seconds since the first message.
    let mut t0_ns: Option<u64> = None;
    for (i, (id, capture_s, file)) in frames.iter().enumerate() {
        let path = dir.join(file);
        let trace = frame_traces
            .get(id)
            .copied()
            .ok_or_else(|| err(&dir.join("traces.jsonl"), format!("no trace of frame {id}")))?;
        t0_ns.get_or_insert(trace.capture_ns.saturating_sub((capture_s * 1e9) as u64));
        let rgb = image::open(&path).map_err(|e| err(&path, e))?.into_rgb8();
        let (w, h) = rgb.dimensions();
        m.frame(&FrameHeader::rgb8(trace, 0, w, h), rgb.as_raw())?;
        c.frames += 1;
        progress(i + 1, frames.len());
    }
    for r in messages {
        match &r.message {
            Message::Mask { header, mask } => {
                m.mask(header, mask)?;
                c.masks += 1;
            }
            Message::SubgoalPixel(p) => {
                m.subgoal_pixel(p)?;
                c.subgoal_pixels += 1;
            }
            Message::Odometry(o) => {
                m.odometry(o)?;
                c.odometry += 1;
            }
            Message::Command(cmd) => {
                m.command(cmd)?;
                c.commands += 1;
            }
            Message::Subgoal(s) => {
                m.subgoal(s)?;
                c.subgoals += 1;
            }
        }
    }
    // Without --stage-inputs odometry has no traces: its stamps come from the CSV's times.
    if c.odometry == 0
        && let Some(t0) = t0_ns
    {
        let path = dir.join("odometry.csv");
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        for (i, row) in text.lines().skip(1).enumerate() {
            let f: Vec<f64> = row.split(',').filter_map(|x| x.parse().ok()).collect();
            let [t, x, y, theta, v, w, placed] = f[..] else {
                return Err(err(
                    &path,
                    format!("line {}: not capture_s,x,y,theta,v,w,placed", i + 2),
                ));
            };
            let o = Odometry {
                trace: Trace::new(0, t0 + (t * 1e9) as u64),
                x: x as f32,
                y: y as f32,
                theta: theta as f32,
                v: v as f32,
                w: w as f32,
                placed: placed as u32,
            };
            m.odometry(&o)?;
            c.odometry += 1;
        }
    }
    m.finish()?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap_session::FILE;
    use crate::session::{SessionOptions, SessionWriter};
    use pixelnav_types::{Command, Stage, Subgoal};

    fn trace(frame: u64, t_ns: u64, stage: Stage) -> Trace {
        let mut t = Trace::new(frame, t_ns);
        t.push(stage, t_ns + 1_000, t_ns + 2_000);
        t
    }

    /// Messages per channel topic in the file's summary.
    fn counts(file: &Path) -> HashMap<String, u64> {
        let bytes = std::fs::read(file).unwrap();
        let s = mcap::read::Summary::read(&bytes).unwrap().unwrap();
        let stats = s.stats.unwrap();
        (stats.channel_message_counts.iter())
            .map(|(id, n)| (s.channels[id].topic.clone(), *n))
            .collect()
    }

    #[test]
    fn a_folder_session_converts_to_mcap_with_every_message_and_never_twice() {
        let dir = pixelnav_files::scratch_dir("convert").unwrap();
        let options = SessionOptions {
            pipeline: "p".into(),
            every: 1,
            queue: 8,
            stage_inputs: false,
            sinks: Default::default(),
        };
        let mut w = SessionWriter::create(&dir, options).unwrap();
        let t0 = 7_000_000_000u64;
        for i in 0..3u64 {
            let t = t0 + i * 100_000_000;
            let o = Odometry {
                trace: Trace::new(i, t),
                x: i as f32,
                ..Odometry::default()
            };
            w.on_odometry(&o).unwrap();
            let h = FrameHeader::rgb8(trace(i, t, Stage::Camera), 0, 4, 2);
            w.on_frame(&h, &[i as u8 * 10; 24]).unwrap();
            let c = Command {
                trace: trace(i, t, Stage::Controller),
                v: 0.25,
                ..Command::default()
            };
            w.on_command(&c).unwrap();
        }
        let s = Subgoal {
            trace: trace(2, t0 + 200_000_000, Stage::Localizer),
            localized_node: 4,
            ..Subgoal::default()
        };
        w.on_subgoal(&s).unwrap();
        w.finish().unwrap();
        assert!(!dir.join(FILE).exists(), "recorded without MCAP");

        let mut seen = 0;
        let c = convert_session(
            &dir,
            ConvertTo::Mcap(WriterOptions::default()),
            &mut |done, _| seen = done,
        )
        .unwrap();
        assert_eq!((c.frames, c.commands, c.odometry, c.subgoals), (3, 3, 3, 1));
        assert_eq!(seen, 3);
        let n = counts(&dir.join(FILE));
        assert_eq!(n["/pixelnav/frame"], 3);
        assert_eq!(n["/pixelnav/command"], 3);
        assert_eq!(n["/pixelnav/odometry"], 3);
        assert_eq!(n["/pixelnav/subgoal"], 1);
        let bytes = std::fs::read(dir.join(FILE)).unwrap();
        let frames: Vec<_> = pixelnav_mcap::images::image_messages(&bytes, "/pixelnav/frame")
            .map(|(log, data, schema)| {
                let (rgb, w, h) = pixelnav_mcap::images::decode_rgb8(&schema, &data).unwrap();
                (log, rgb[0], w, h)
            })
            .collect();
        assert_eq!(
            frames[2],
            (t0 + 200_002_000, 20, 4, 2),
            "pixels and time kept"
        );

        let e = convert_session(
            &dir,
            ConvertTo::Mcap(WriterOptions::default()),
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(e.to_string().contains("already there"), "{e}");
        let leftovers = std::fs::read_dir(&dir)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains(".tmp.")
            })
            .count();
        assert_eq!(leftovers, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
