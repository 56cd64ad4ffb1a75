//! Reading a session back: the recorded messages of the stage inputs and outputs, in the order
//! they became available on the bus, for replaying a stage without processes
//! (`pixelnav_bus::Node::testing`).
//!
//! Each CSV row of `masks.csv`, `subgoal_pixels.csv`, `odometry.csv`, `commands.csv` and
//! `subgoals.csv` has its trace in `traces.jsonl` (the n-th line of that topic), which gives the
//! absolute capture time and every stage's stamps. Odometry, masks and subgoal pixels are only there in sessions
//! recorded with `--stage-inputs`.

use std::path::{Path, PathBuf};

use pixelnav_types::{Command, MaskHeader, Odometry, Subgoal, SubgoalPixel, Trace};

use crate::session::FORMAT;
use crate::traces::parse_trace_line;

/// A session file that cannot be read as the recorder writes it.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", file.display())]
pub struct SessionError {
    pub file: PathBuf,
    pub reason: String,
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Mask {
        header: MaskHeader,
        mask: Vec<u8>,
    },
    SubgoalPixel(SubgoalPixel),
    Odometry(Odometry),
    /// `v` and `w` as recorded, to 4 decimals.
    Command(Command),
    /// The localizer's output (`path_nodes` and `goal_reached` are not in the folder).
    Subgoal(Subgoal),
}

/// A message and when it became available: its last stage's publication time.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    pub published_ns: u64,
    pub message: Message,
}

/// The recorded messages of the session in `dir`, in publication order.
pub fn read_session(dir: &Path) -> Result<Vec<Recorded>, SessionError> {
    read_session_with(dir, &read_traces(dir)?)
}

/// Every line of the session's `traces.jsonl`: (topic, trace), in file order.
pub(crate) fn read_traces(dir: &Path) -> Result<Vec<(String, Trace)>, SessionError> {
    let traces_file = dir.join("traces.jsonl");
    let mut traces = Vec::new();
    for (i, line) in read(&traces_file)?.lines().enumerate() {
        let t = parse_trace_line(line)
            .map_err(|e| err(&traces_file, format!("line {}: {e}", i + 1)))?;
        traces.push(t);
    }
    Ok(traces)
}

/// [`read_session`] with the traces already read.
pub(crate) fn read_session_with(
    dir: &Path,
    traces: &[(String, Trace)],
) -> Result<Vec<Recorded>, SessionError> {
    let manifest = dir.join("session.json");
    let text = read(&manifest)?;
    let m: serde_json::Value = serde_json::from_str(&text).map_err(|e| err(&manifest, e))?;
    if m["format"] != FORMAT {
        return Err(err(
            &manifest,
            format!("format {} is not {FORMAT}", m["format"]),
        ));
    }
    let mut out = Vec::new();
    for (topic, file) in [
        ("mask", "masks.csv"),
        ("subgoal_pixel", "subgoal_pixels.csv"),
        ("odometry", "odometry.csv"),
        ("command", "commands.csv"),
        ("subgoal", "subgoals.csv"),
    ] {
        let path = dir.join(file);
        if !path.exists() {
            continue;
        }
        let of_topic = traces.iter().filter(|(t, _)| t == topic).map(|(_, t)| *t);
        let rows = read(&path)?;
        let mut rows = rows.lines().skip(1).enumerate().peekable();
        if topic == "odometry" && rows.peek().is_some() && !traces.iter().any(|(t, _)| t == topic) {
            continue; // a session recorded without --stage-inputs: no odometry traces
        }
        let mut traces_of_topic = of_topic.peekable();
        for (i, row) in rows {
            let bad = |why: &dyn std::fmt::Display| err(&path, format!("line {}: {why}", i + 2));
            let trace = traces_of_topic
                .next()
                .ok_or_else(|| bad(&format!("no {topic} line left in traces.jsonl")))?;
            let f: Vec<&str> = row.split(',').collect();
            let message = parse_row(dir, topic, &f, trace).map_err(|e| bad(&e))?;
            let published_ns = trace.last().map_or(trace.capture_ns, |s| s.published_ns);
            out.push(Recorded {
                published_ns,
                message,
            });
        }
    }
    out.sort_by_key(|r| r.published_ns);
    Ok(out)
}

fn read(path: &Path) -> Result<String, SessionError> {
    std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))
}

pub(crate) fn err(file: &Path, reason: impl ToString) -> SessionError {
    SessionError {
        file: file.to_path_buf(),
        reason: reason.to_string(),
    }
}

impl From<pixelnav_mcap::McapFileError> for SessionError {
    fn from(e: pixelnav_mcap::McapFileError) -> SessionError {
        err(&e.path, e.reason)
    }
}

impl From<crate::sink::SinkError> for SessionError {
    fn from(e: crate::sink::SinkError) -> SessionError {
        err(&e.path, e.reason)
    }
}

/// Why one CSV row is not a message.
#[derive(Debug, thiserror::Error)]
enum RowError {
    #[error("column {0} is missing or not a number")]
    Column(&'static str),
    #[error("{}: {reason}", file.display())]
    Mask { file: PathBuf, reason: String },
}

fn field<T: std::str::FromStr>(f: &[&str], i: usize, name: &'static str) -> Result<T, RowError> {
    f.get(i)
        .and_then(|s| s.parse().ok())
        .ok_or(RowError::Column(name))
}

fn parse_row(dir: &Path, topic: &str, f: &[&str], trace: Trace) -> Result<Message, RowError> {
    Ok(match topic {
        // frame_id,capture_s,width,height,threshold,source,file
        "mask" => {
            let header = MaskHeader {
                trace,
                width: field(f, 2, "width")?,
                height: field(f, 3, "height")?,
                threshold: field(f, 4, "threshold")?,
                source: field(f, 5, "source")?,
            };
            let file = dir.join(f.get(6).ok_or(RowError::Column("file"))?);
            let mask = match image::open(&file) {
                Ok(image) => image.into_luma8(),
                Err(e) => {
                    return Err(RowError::Mask {
                        file,
                        reason: e.to_string(),
                    });
                }
            };
            if mask.dimensions() != (header.width, header.height) {
                let reason = format!("not {}x{}", header.width, header.height);
                return Err(RowError::Mask { file, reason });
            }
            Message::Mask {
                header,
                mask: mask.into_raw(),
            }
        }
        // capture_s,frame_id,valid,u,v,alpha,goal_reached,status
        "subgoal_pixel" => Message::SubgoalPixel(SubgoalPixel {
            trace,
            valid: field(f, 2, "valid")?,
            u: field(f, 3, "u")?,
            v: field(f, 4, "v")?,
            alpha: field(f, 5, "alpha")?,
            goal_reached: field(f, 6, "goal_reached")?,
            status: field(f, 7, "status")?,
            ..SubgoalPixel::default()
        }),
        // capture_s,x,y,theta,v,w,placed
        "odometry" => Message::Odometry(Odometry {
            trace,
            x: field(f, 1, "x")?,
            y: field(f, 2, "y")?,
            theta: field(f, 3, "theta")?,
            v: field(f, 4, "v")?,
            w: field(f, 5, "w")?,
            placed: field(f, 6, "placed")?,
        }),
        // capture_s,frame_id,localized_node,subgoal_node,goal_node,confidence,state
        "subgoal" => Message::Subgoal(Subgoal {
            trace,
            localized_node: field(f, 2, "localized_node")?,
            subgoal_node: field(f, 3, "subgoal_node")?,
            goal_node: field(f, 4, "goal_node")?,
            confidence: field(f, 5, "confidence")?,
            state: field(f, 6, "state")?,
            ..Subgoal::default()
        }),
        // capture_s,frame_id,v,w,idle,goal_reached,end_to_end_ms
        _ => Message::Command(Command {
            trace,
            v: field(f, 2, "v")?,
            w: field(f, 3, "w")?,
            idle: field(f, 4, "idle")?,
            goal_reached: field(f, 5, "goal_reached")?,
            ..Command::default()
        }),
    })
}
