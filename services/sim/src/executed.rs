//! The base's own record of what it executed: one CSV line per control step with the command it
//! drove on (or none: the watchdog stopped it), when, and until when that command was valid. A
//! claim such as "the robot never drove on a stale command" is read from this record, not
//! assumed from the code that is meant to ensure it.

use std::path::Path;

use pixelnav_files::{AppendLog, FileError};
use pixelnav_types::Command;

const HEADER: &str = "executed_ns,frame_id,issued_ns,valid_until_ns,v,w,idle";

/// Appends a line per step; flushed per line, so a killed simulator leaves every step but the
/// one being written.
pub struct ExecutedLog {
    log: AppendLog,
    watchdog_timeout_ns: u64,
}

impl ExecutedLog {
    pub fn create(path: &Path, watchdog_timeout_ns: u64) -> Result<ExecutedLog, FileError> {
        let _ = std::fs::remove_file(path);
        Ok(ExecutedLog {
            log: AppendLog::open(path, Some(HEADER))?,
            watchdog_timeout_ns,
        })
    }

    /// The step of `frame_id` executes `command` from `now_ns` on.
    pub fn record(
        &mut self,
        now_ns: u64,
        frame_id: u64,
        command: Option<&Command>,
    ) -> Result<(), FileError> {
        let line = match command {
            Some(c) => format!(
                "{now_ns},{frame_id},{},{},{},{},{}",
                c.issued_ns,
                c.valid_until(self.watchdog_timeout_ns),
                c.v,
                c.w,
                c.idle as u8
            ),
            None => format!("{now_ns},{frame_id},0,0,0,0,1"),
        };
        self.log.line(&line)
    }
}

/// What a record says about stale commands.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExecutedSummary {
    pub steps: u64,
    /// Steps the base stopped for lack of a fresh command.
    pub watchdog_steps: u64,
    /// Control periods the base moved.
    pub moving_s: f64,
    /// Control periods the base moved on a command already past its validity when executed:
    /// must be 0.
    pub stale_moving_s: f64,
    /// The oldest command (since issued) the base started a moving period on.
    pub max_moving_age_s: f64,
}

/// Reads a record written by [`ExecutedLog`]; `period_s` is the robot's control period (each
/// line's command holds for one period).
pub fn summarize(path: &Path, period_s: f64) -> Result<ExecutedSummary, FileError> {
    let bad = |line: usize, reason: String| FileError {
        path: path.to_path_buf(),
        reason: format!("line {line}: {reason}"),
    };
    let text = std::fs::read_to_string(path).map_err(|e| FileError {
        path: path.to_path_buf(),
        reason: format!("cannot read: {e}"),
    })?;
    let mut s = ExecutedSummary::default();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            // The last line of a killed writer may be cut.
            continue;
        }
        let int = |k: usize| {
            f[k].parse::<u64>()
                .map_err(|e| bad(i + 1, format!("field {k}: {e}")))
        };
        let float = |k: usize| {
            f[k].parse::<f64>()
                .map_err(|e| bad(i + 1, format!("field {k}: {e}")))
        };
        let (now, issued, until) = (int(0)?, int(2)?, int(3)?);
        let (v, w, idle) = (float(4)?, float(5)?, int(6)? == 1);
        s.steps += 1;
        if issued == 0 {
            s.watchdog_steps += 1;
            continue;
        }
        if idle || (v == 0.0 && w == 0.0) {
            continue;
        }
        s.moving_s += period_s;
        if now > until {
            s.stale_moving_s += period_s;
        }
        s.max_moving_age_s = s
            .max_moving_age_s
            .max(now.saturating_sub(issued) as f64 / 1e9);
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_executed_past_its_validity_counts_as_stale_motion() {
        let dir = pixelnav_files::scratch_dir("executed").unwrap();
        let path = dir.join("executed.csv");
        let mut log = ExecutedLog::create(&path, 300_000_000).unwrap();
        let c = |issued_ns: u64, v: f32| Command {
            issued_ns,
            deadline_ns: issued_ns + 1_000_000_000,
            v,
            ..Command::default()
        };
        log.record(1_100_000_000, 0, Some(&c(1_000_000_000, 0.3)))
            .unwrap();
        log.record(1_200_000_000, 1, None).unwrap();
        // Issued 0.5 s before: past the 0.3 s watchdog timeout.
        log.record(1_500_000_000, 2, Some(&c(1_000_000_000, 0.3)))
            .unwrap();
        log.record(1_600_000_000, 3, Some(&c(1_500_000_000, 0.0)))
            .unwrap();
        let s = summarize(&path, 0.1).unwrap();
        assert_eq!((s.steps, s.watchdog_steps), (4, 1));
        assert!((s.moving_s - 0.2).abs() < 1e-9, "{s:?}");
        assert!((s.stale_moving_s - 0.1).abs() < 1e-9, "{s:?}");
        assert!((s.max_moving_age_s - 0.5).abs() < 1e-9, "{s:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
