//! Chaos in the loop (`pixelnav eval --chaos S`): while a run drives, a perception or control
//! service is stopped at random intervals uniform in [S, 2S] seconds, by SIGKILL (a crash) or
//! SIGSTOP (a hang, which only the supervisor's liveness check can see). The simulator, which
//! stands for the world, and the monitor are left alone. Each fault is followed through the
//! supervisor's status until the service runs again; the base's record of executed commands
//! ([`pixelnav_sim::executed`]) says whether the robot ever drove on a stale command meanwhile.

use std::time::{Duration, Instant};

use pixelnav_sim::appearance::SplitMix64;
use pixelnav_sim::executed::ExecutedSummary;
use pixelnav_supervisor::config::PipelineConfig;
use pixelnav_supervisor::control::{self, Request, Status};
use serde::{Deserialize, Serialize};

/// The services chaos may stop: every stage between the camera and the base.
pub const TARGETS: &[&str] = &[
    "traversability",
    "features",
    "localizer",
    "subgoal",
    "controller",
    "teach-repeat",
];

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChaosSettings {
    /// A fault every S..2S seconds.
    pub every_s: f64,
    /// The liveness timeout the targets run with: a hang must be seen within it.
    pub liveness_timeout_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// SIGKILL.
    Kill,
    /// SIGSTOP: the process is there but does nothing.
    Hang,
}

/// One injected fault and how the pipeline got over it (times from the fault, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Since the pipeline came up.
    pub at_s: f64,
    pub service: String,
    pub kind: FaultKind,
    pub pid: i32,
    /// When the supervisor no longer ran the stopped process (for a hang: its liveness check
    /// killed it).
    pub detected_after_s: Option<f64>,
    /// When a new process of the service was running again (READY).
    pub recovered_after_s: Option<f64>,
    /// How long the run went on after the fault: a fault just before the goal may get no time
    /// to be seen or repaired.
    pub run_left_s: f64,
}

/// A run's chaos: its faults, the executed commands' record, and the verdicts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChaosReport {
    pub every_s: f64,
    pub liveness_timeout_s: f64,
    pub kills: usize,
    pub hangs: usize,
    /// Faults the pipeline had not recovered from although the run went on for longer than the
    /// liveness timeout plus [`RECOVERY_GRACE_S`].
    pub unrecovered: usize,
    /// Faults the run's end cut short: too close to the end to be seen or repaired.
    pub cut_off: usize,
    pub max_recovery_s: Option<f64>,
    /// Hangs seen later than the liveness timeout plus the status poll (0.2 s), or not seen in
    /// a run that went on longer than that.
    pub hangs_detected_late: usize,
    pub executed: ExecutedSummary,
    pub faults: Vec<Fault>,
}

/// How late a detection may be seen by polling the supervisor's status.
const POLL_SLACK_S: f64 = 0.2;
/// Time to restart a service (backoff, loading its model) after it was seen stopped.
pub const RECOVERY_GRACE_S: f64 = 10.0;

impl ChaosReport {
    pub fn new(
        settings: &ChaosSettings,
        faults: Vec<Fault>,
        executed: ExecutedSummary,
    ) -> ChaosReport {
        let count = |k: FaultKind| faults.iter().filter(|f| f.kind == k).count();
        let seen_by = settings.liveness_timeout_s + POLL_SLACK_S;
        let late = faults
            .iter()
            .filter(|f| f.kind == FaultKind::Hang)
            .filter(|f| match f.detected_after_s {
                Some(d) => d > seen_by,
                None => f.run_left_s > seen_by,
            })
            .count();
        let open: Vec<&Fault> = faults
            .iter()
            .filter(|f| f.recovered_after_s.is_none())
            .collect();
        let cut_off = open
            .iter()
            .filter(|f| f.run_left_s <= seen_by + RECOVERY_GRACE_S)
            .count();
        ChaosReport {
            every_s: settings.every_s,
            liveness_timeout_s: settings.liveness_timeout_s,
            kills: count(FaultKind::Kill),
            hangs: count(FaultKind::Hang),
            unrecovered: open.len() - cut_off,
            cut_off,
            max_recovery_s: faults
                .iter()
                .filter_map(|f| f.recovered_after_s)
                .reduce(f64::max),
            hangs_detected_late: late,
            executed,
            faults,
        }
    }
}

/// The run's pipeline under chaos: the targets get the chaos liveness timeout.
pub fn apply(settings: &ChaosSettings, cfg: &mut PipelineConfig) {
    for s in cfg
        .services
        .iter_mut()
        .filter(|s| TARGETS.contains(&s.name.as_str()))
    {
        s.liveness_timeout_s = settings.liveness_timeout_s;
    }
}

/// Injects the faults of one run; [`Monkey::tick`] is called from the run's follow loop.
pub struct Monkey {
    settings: ChaosSettings,
    pipeline: String,
    rng: SplitMix64,
    /// Set once every service runs.
    up_since: Option<Instant>,
    next_at_s: f64,
    faults: Vec<Fault>,
}

impl Monkey {
    pub fn new(settings: ChaosSettings, pipeline: &str, seed: u64) -> Monkey {
        Monkey {
            settings,
            pipeline: pipeline.to_string(),
            rng: SplitMix64(seed ^ 0xC4A0_5EED),
            up_since: None,
            next_at_s: 0.0,
            faults: Vec::new(),
        }
    }

    fn interval(&mut self) -> f64 {
        self.settings.every_s * (1.0 + self.rng.uniform())
    }

    /// Follows open faults and injects the next one when due.
    pub fn tick(&mut self) {
        let Ok(v) = control::request(&self.pipeline, &Request::Status, Duration::from_secs(1))
        else {
            return;
        };
        let Ok(status) = serde_json::from_value::<Status>(v) else {
            return;
        };
        let Some(up) = self.up_since else {
            if status.services.iter().all(|s| s.state == "running") {
                self.up_since = Some(Instant::now());
                self.next_at_s = self.interval();
            }
            return;
        };
        let t = up.elapsed().as_secs_f64();
        for f in self
            .faults
            .iter_mut()
            .filter(|f| f.recovered_after_s.is_none())
        {
            let Some(s) = status.services.iter().find(|s| s.name == f.service) else {
                continue;
            };
            if s.pid != Some(f.pid) && f.detected_after_s.is_none() {
                f.detected_after_s = Some(t - f.at_s);
            }
            if s.state == "running" && s.pid.is_some_and(|p| p != f.pid) {
                f.recovered_after_s = Some(t - f.at_s);
            }
        }
        if t < self.next_at_s {
            return;
        }
        let open: Vec<&str> = self
            .faults
            .iter()
            .filter(|f| f.recovered_after_s.is_none())
            .map(|f| f.service.as_str())
            .collect();
        let candidates: Vec<(String, i32)> = status
            .services
            .iter()
            .filter(|s| TARGETS.contains(&s.name.as_str()) && s.state == "running")
            .filter(|s| !open.contains(&s.name.as_str()))
            .filter_map(|s| Some((s.name.clone(), s.pid?)))
            .collect();
        if candidates.is_empty() {
            return;
        }
        let (service, pid) =
            candidates[(self.rng.next_u64() % candidates.len() as u64) as usize].clone();
        let kind = if self.rng.uniform() < 0.5 {
            FaultKind::Kill
        } else {
            FaultKind::Hang
        };
        let sig = match kind {
            FaultKind::Kill => libc::SIGKILL,
            FaultKind::Hang => libc::SIGSTOP,
        };
        // SAFETY: a signal to a service of the pipeline this evaluation started.
        unsafe { libc::kill(pid, sig) };
        self.faults.push(Fault {
            at_s: t,
            service,
            kind,
            pid,
            detected_after_s: (kind == FaultKind::Kill).then_some(0.0),
            recovered_after_s: None,
            run_left_s: 0.0,
        });
        self.next_at_s = t + self.interval();
    }

    /// The faults, when the run has ended; a hung process the supervisor never replaced is
    /// killed so that nothing is left.
    pub fn finish(mut self) -> Vec<Fault> {
        let end = self.up_since.map(|up| up.elapsed().as_secs_f64());
        for f in &mut self.faults {
            f.run_left_s = end.map(|t| t - f.at_s).unwrap_or(0.0);
        }
        for f in &self.faults {
            if f.kind == FaultKind::Hang && f.detected_after_s.is_none() {
                // SAFETY: the process this monkey stopped.
                unsafe { libc::kill(f.pid, libc::SIGKILL) };
            }
        }
        self.faults
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(
        kind: FaultKind,
        detected: Option<f64>,
        recovered: Option<f64>,
        run_left_s: f64,
    ) -> Fault {
        Fault {
            at_s: 1.0,
            service: "features".into(),
            kind,
            pid: 7,
            detected_after_s: detected,
            recovered_after_s: recovered,
            run_left_s,
        }
    }

    #[test]
    fn the_report_counts_late_hangs_and_unrecovered_faults() {
        let s = ChaosSettings {
            every_s: 5.0,
            liveness_timeout_s: 2.0,
        };
        let faults = vec![
            fault(FaultKind::Kill, Some(0.0), Some(0.4), 30.0),
            fault(FaultKind::Hang, Some(1.9), Some(2.6), 30.0),
            fault(FaultKind::Hang, Some(2.5), Some(3.1), 30.0),
            fault(FaultKind::Hang, None, None, 30.0),
            // The goal came 1 s after the hang: not seen, and rightly so.
            fault(FaultKind::Hang, None, None, 1.0),
            // Seen, but the run ended before the restart was ready.
            fault(FaultKind::Kill, Some(0.0), None, 3.0),
        ];
        let r = ChaosReport::new(&s, faults, ExecutedSummary::default());
        assert_eq!((r.kills, r.hangs), (2, 4));
        assert_eq!((r.unrecovered, r.cut_off), (1, 2));
        assert_eq!(
            r.hangs_detected_late, 2,
            "2.5 s > 2.0 + 0.2, and never in 30 s"
        );
        assert_eq!(r.max_recovery_s, Some(3.1));
    }
}
