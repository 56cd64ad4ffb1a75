//! A progress bar on stderr for long work, redrawn in place on a terminal and printed every 10%
//! otherwise (logs stay readable).

use std::io::{IsTerminal, Write};
use std::time::Instant;

pub struct Progress {
    label: String,
    start: Instant,
    tty: bool,
    last_decile: i64,
    enabled: bool,
}

impl Progress {
    pub fn new(label: &str, enabled: bool) -> Progress {
        Progress {
            label: label.to_string(),
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            last_decile: -1,
            enabled,
        }
    }

    /// `fraction` in 0..=1; `detail` is shown after the bar.
    pub fn update(&mut self, fraction: f64, detail: &str) {
        if !self.enabled {
            return;
        }
        let f = fraction.clamp(0.0, 1.0);
        let elapsed = self.start.elapsed().as_secs_f64();
        if self.tty {
            let filled = (f * 30.0).round() as usize;
            eprint!(
                "\r{} [{}{}] {:>3.0}% {:>5.0}s {detail}   ",
                self.label,
                "#".repeat(filled),
                " ".repeat(30 - filled),
                f * 100.0,
                elapsed
            );
            let _ = std::io::stderr().flush();
        } else {
            let decile = (f * 10.0).floor() as i64;
            if decile > self.last_decile {
                self.last_decile = decile;
                eprintln!(
                    "{}: {:>3.0}% after {elapsed:.0}s {detail}",
                    self.label,
                    f * 100.0
                );
            }
        }
    }

    pub fn finish(&mut self, detail: &str) {
        if !self.enabled {
            return;
        }
        if self.tty {
            self.update(1.0, detail);
            eprintln!();
        } else if self.last_decile < 10 {
            self.last_decile = 9;
            self.update(1.0, detail);
        }
    }
}
