//! A message's trace as one line of `traces.jsonl`, and back.

use pixelnav_types::{MAX_STAGES, Stage, StageStamp, Trace};
use serde_json::{Value, json};

/// The `traces.jsonl` line of a message of `topic`.
pub fn trace_json(topic: &str, t: &Trace) -> String {
    trace_value(topic, t).to_string()
}

/// [`trace_json`] as a JSON value, for a message that adds fields to it.
pub fn trace_value(topic: &str, t: &Trace) -> Value {
    let stages: Vec<Value> = t
        .stamps()
        .iter()
        .map(|s| {
            json!({
                "stage": Stage::from_u32(s.stage).map(|s| s.name()).unwrap_or("?"),
                "pid": s.pid,
                "received_ns": s.received_ns,
                "published_ns": s.published_ns,
            })
        })
        .collect();
    json!({
        "topic": topic,
        "frame_id": t.frame_id,
        "capture_ns": t.capture_ns,
        "stages": stages,
    })
}

/// A `traces.jsonl` line that is not a trace.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct TraceLineError(String);

/// The inverse of [`trace_json`]: the topic and the trace (stages of unknown name are an error).
pub fn parse_trace_line(line: &str) -> Result<(String, Trace), TraceLineError> {
    let bad = |why: &str| TraceLineError(format!("{why} in {line:?}"));
    let v: Value = serde_json::from_str(line).map_err(|e| bad(&e.to_string()))?;
    let u64_of = |v: &Value, key: &str| v[key].as_u64().ok_or_else(|| bad(key));
    let topic = v["topic"].as_str().ok_or_else(|| bad("topic"))?;
    let mut trace = Trace::new(u64_of(&v, "frame_id")?, u64_of(&v, "capture_ns")?);
    let stages = v["stages"].as_array().ok_or_else(|| bad("stages"))?;
    if stages.len() > MAX_STAGES {
        return Err(bad("too many stages"));
    }
    for (slot, s) in trace.stamps.iter_mut().zip(stages) {
        let name = s["stage"].as_str().ok_or_else(|| bad("stage"))?;
        let stage = Stage::ALL
            .into_iter()
            .find(|st| st.name() == name)
            .ok_or_else(|| bad("unknown stage"))?;
        *slot = StageStamp {
            stage: stage as u32,
            pid: u64_of(s, "pid")? as u32,
            received_ns: u64_of(s, "received_ns")?,
            published_ns: u64_of(s, "published_ns")?,
        };
    }
    trace.len = stages.len() as u32;
    Ok((topic.to_string(), trace))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trace_line_reads_back_as_the_trace_it_was_written_from() {
        let mut t = Trace::new(42, 1_000);
        t.push(Stage::Camera, 1_000, 1_100);
        t.push(Stage::Traversability, 1_200, 1_900);
        let (topic, back) = parse_trace_line(&trace_json("mask", &t)).unwrap();
        assert_eq!(topic, "mask");
        assert_eq!(back, t);
        assert!(parse_trace_line(r#"{"topic":"mask"}"#).is_err());
    }
}
