//! The life of one supervised service, as a pure state machine over time (seconds since the
//! supervisor started): what to do on exits, readiness, heartbeats and the passing of time.
//!
//! ```text
//! Starting --ready--> Running --exit/hung--> (restart?) Backoff --delay--> Starting
//!     |                  |                      \--no: Failed (terminal)
//!     +--not ready in time: killed, counted as a failure
//! any --stop requested--> Stopping --exit--> Stopped (terminal)
//! clean exit without restart ----------------> Stopped (terminal)
//! ```

use std::collections::VecDeque;

use crate::config::{RestartPolicy, ServiceDef};

#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    Starting {
        since: f64,
    },
    Running {
        since: f64,
    },
    Backoff {
        until: f64,
    },
    Stopping {
        since: f64,
    },
    /// Ended and not to be restarted: a clean exit, or stopped on request.
    Stopped,
    /// Ended for good with an error.
    Failed {
        reason: String,
    },
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Starting { .. } => "starting",
            Phase::Running { .. } => "running",
            Phase::Backoff { .. } => "backoff",
            Phase::Stopping { .. } => "stopping",
            Phase::Stopped => "stopped",
            Phase::Failed { .. } => "failed",
        }
    }

    pub fn is_terminal(&self) -> bool {
        matches!(self, Phase::Stopped | Phase::Failed { .. })
    }

    /// A process is (or should be) alive in this phase.
    pub fn has_process(&self) -> bool {
        matches!(
            self,
            Phase::Starting { .. } | Phase::Running { .. } | Phase::Stopping { .. }
        )
    }
}

/// How a process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExitInfo {
    pub code: Option<i32>,
    pub signal: Option<i32>,
}

impl std::fmt::Display for ExitInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.code, self.signal) {
            (Some(c), _) => write!(f, "exit code {c}"),
            (None, Some(s)) => write!(f, "signal {s}"),
            _ => write!(f, "unknown exit"),
        }
    }
}

/// What the supervisor must do for this service now.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    None,
    Spawn,
    /// Kill the process (it is hung or never became ready).
    Kill {
        reason: String,
    },
    /// The service failed for good.
    Failed {
        reason: String,
    },
    /// The service ended cleanly and will not run again.
    Stopped,
}

#[derive(Debug, Clone)]
pub struct ServiceState {
    pub def: ServiceDef,
    pub phase: Phase,
    /// Times of restarts within the intensity window.
    restarts: VecDeque<f64>,
    consecutive_failures: u32,
    last_heartbeat: f64,
    started_at: f64,
    /// Why the running process is being killed, so its exit is reported with it.
    kill_reason: Option<String>,
    pub last_exit: Option<ExitInfo>,
    pub total_restarts: usize,
}

impl ServiceState {
    pub fn new(def: ServiceDef) -> ServiceState {
        ServiceState {
            def,
            phase: Phase::Backoff { until: 0.0 },
            restarts: VecDeque::new(),
            consecutive_failures: 0,
            last_heartbeat: 0.0,
            started_at: 0.0,
            kill_reason: None,
            last_exit: None,
            total_restarts: 0,
        }
    }

    /// The process was started.
    pub fn spawned(&mut self, now: f64) {
        self.phase = Phase::Starting { since: now };
        self.started_at = now;
        self.last_heartbeat = now;
        self.kill_reason = None;
    }

    /// A heartbeat from the process arrived; `ready` if it reports READY.
    pub fn heartbeat(&mut self, now: f64, ready: bool) {
        self.last_heartbeat = now;
        if ready && let Phase::Starting { .. } = self.phase {
            self.phase = Phase::Running { since: now };
        }
    }

    /// A stop was requested (shutdown, swap): the exit that follows is expected.
    pub fn stop_requested(&mut self, now: f64) {
        if self.phase.has_process() {
            self.phase = Phase::Stopping { since: now };
        } else if !self.phase.is_terminal() {
            self.phase = Phase::Stopped;
        }
    }

    pub fn uptime(&self, now: f64) -> f64 {
        match self.phase {
            Phase::Running { .. } | Phase::Starting { .. } => now - self.started_at,
            _ => 0.0,
        }
    }

    /// The process ended.
    pub fn exited(&mut self, now: f64, exit: ExitInfo) -> Action {
        self.last_exit = Some(exit);
        if let Phase::Stopping { .. } = self.phase {
            self.phase = Phase::Stopped;
            return Action::Stopped;
        }
        let why = match self.kill_reason.take() {
            Some(r) => format!("{r} ({exit})"),
            None => format!("{exit}"),
        };
        if exit.code == Some(self.def.permanent_failure_exit_code) {
            return self.fail(format!("{why}: permanent failure, not restarted"));
        }
        let clean = exit.code == Some(0);
        let restart = match self.def.restart {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !clean,
            RestartPolicy::Always => true,
        };
        if !restart {
            if clean {
                self.phase = Phase::Stopped;
                return Action::Stopped;
            }
            return self.fail(format!("{why}; restart policy is never"));
        }
        // Intensity: at most N restarts in a sliding window of M seconds.
        let window = self.def.intensity.window_s;
        while self.restarts.front().is_some_and(|t| now - t > window) {
            self.restarts.pop_front();
        }
        if self.restarts.len() >= self.def.intensity.restarts {
            return self.fail(format!(
                "{why}; more than {} restarts in {} s",
                self.def.intensity.restarts, window
            ));
        }
        self.restarts.push_back(now);
        self.total_restarts += 1;
        if now - self.started_at >= self.def.backoff.reset_after_s {
            self.consecutive_failures = 0;
        }
        let b = &self.def.backoff;
        let delay = (b.initial_s * b.factor.powi(self.consecutive_failures as i32)).min(b.max_s);
        self.consecutive_failures += 1;
        self.phase = Phase::Backoff { until: now + delay };
        Action::None
    }

    fn fail(&mut self, reason: String) -> Action {
        self.phase = Phase::Failed {
            reason: reason.clone(),
        };
        Action::Failed { reason }
    }

    /// Time passed: start after backoff, kill when not ready in time or silent too long.
    pub fn tick(&mut self, now: f64) -> Action {
        match self.phase {
            Phase::Backoff { until } if now >= until => Action::Spawn,
            Phase::Starting { since }
                if now - since > self.def.ready_timeout_s && self.kill_reason.is_none() =>
            {
                let reason = format!("not ready within {} s", self.def.ready_timeout_s);
                self.kill_reason = Some(reason.clone());
                Action::Kill { reason }
            }
            Phase::Running { .. }
                if self.def.liveness_timeout_s > 0.0
                    && now - self.last_heartbeat > self.def.liveness_timeout_s
                    && self.kill_reason.is_none() =>
            {
                let reason = format!("no heartbeat for {:.1} s (hung)", now - self.last_heartbeat);
                self.kill_reason = Some(reason.clone());
                Action::Kill { reason }
            }
            _ => Action::None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Backoff, Intensity, OnExit};

    fn def(restart: RestartPolicy) -> ServiceDef {
        ServiceDef {
            name: "s".into(),
            stage: None,
            command: "x".into(),
            args: vec![],
            env: Default::default(),
            restart,
            backoff: Backoff {
                initial_s: 0.1,
                factor: 2.0,
                max_s: 1.0,
                reset_after_s: 10.0,
            },
            intensity: Intensity {
                restarts: 3,
                window_s: 5.0,
            },
            permanent_failure_exit_code: 125,
            ready_timeout_s: 2.0,
            liveness_timeout_s: 1.0,
            critical: true,
            on_exit: OnExit::Continue,
            cpus: vec![],
        }
    }

    const CRASH: ExitInfo = ExitInfo {
        code: Some(1),
        signal: None,
    };
    const CLEAN: ExitInfo = ExitInfo {
        code: Some(0),
        signal: None,
    };

    #[test]
    fn crash_loop_backs_off_then_fails_at_the_intensity_limit() {
        let mut s = ServiceState::new(def(RestartPolicy::OnFailure));
        let mut t = 0.0;
        let mut delays = vec![];
        assert_eq!(s.tick(t), Action::Spawn);
        loop {
            s.spawned(t);
            t += 0.01;
            match s.exited(t, CRASH) {
                Action::None => {}
                Action::Failed { reason } => {
                    assert!(reason.contains("more than 3 restarts"), "{reason}");
                    break;
                }
                other => panic!("{other:?}"),
            }
            let Phase::Backoff { until } = s.phase else {
                panic!()
            };
            delays.push(until - t);
            t = until;
            assert_eq!(s.tick(t), Action::Spawn);
        }
        assert_eq!(delays.len(), 3);
        assert!(
            (delays[0] - 0.1).abs() < 1e-9
                && (delays[1] - 0.2).abs() < 1e-9
                && (delays[2] - 0.4).abs() < 1e-9
        );
        assert!(s.phase.is_terminal());
    }

    #[test]
    fn permanent_exit_code_and_policies() {
        let mut s = ServiceState::new(def(RestartPolicy::Always));
        s.spawned(0.0);
        assert!(matches!(
            s.exited(
                1.0,
                ExitInfo {
                    code: Some(125),
                    signal: None
                }
            ),
            Action::Failed { .. }
        ));
        let mut s = ServiceState::new(def(RestartPolicy::OnFailure));
        s.spawned(0.0);
        assert_eq!(s.exited(1.0, CLEAN), Action::Stopped);
        let mut s = ServiceState::new(def(RestartPolicy::Never));
        s.spawned(0.0);
        assert!(matches!(s.exited(1.0, CRASH), Action::Failed { .. }));
        let mut s = ServiceState::new(def(RestartPolicy::Always));
        s.spawned(0.0);
        assert_eq!(s.exited(1.0, CLEAN), Action::None, "restarts");
    }

    #[test]
    fn readiness_and_liveness_timeouts_kill_and_the_exit_restarts() {
        let mut s = ServiceState::new(def(RestartPolicy::OnFailure));
        s.spawned(0.0);
        assert!(matches!(s.tick(2.5), Action::Kill { .. }), "never ready");
        assert_eq!(s.tick(2.6), Action::None, "killed once");
        assert_eq!(
            s.exited(
                2.7,
                ExitInfo {
                    code: None,
                    signal: Some(9)
                }
            ),
            Action::None
        );
        s.spawned(3.0);
        s.heartbeat(3.1, true);
        assert_eq!(s.phase, Phase::Running { since: 3.1 });
        assert_eq!(s.tick(3.5), Action::None);
        let Action::Kill { reason } = s.tick(4.2) else {
            panic!()
        };
        assert!(reason.contains("hung"));
    }

    #[test]
    fn a_requested_stop_ends_in_stopped() {
        let mut s = ServiceState::new(def(RestartPolicy::Always));
        s.spawned(0.0);
        s.stop_requested(1.0);
        assert_eq!(
            s.exited(
                1.1,
                ExitInfo {
                    code: None,
                    signal: Some(15)
                }
            ),
            Action::Stopped
        );
        assert_eq!(s.phase, Phase::Stopped);
    }
}
