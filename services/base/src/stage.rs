//! The base stage without its transport: which set-point goes to the motors now (the freshest
//! executable command within the robot's limits, or zero: the watchdog), and the odometry dead
//! reckoned from what the base measured.

use pixelnav_geometry::{Pose, Unicycle};
use std::time::{Duration, Instant};

use pixelnav_config::{Limits, RobotConfig};
use pixelnav_types::{Command, Odometry, Stage, Trace, monotonic_ns};

use crate::{BaseDriver, Velocity, limit};

/// Consecutive failed sends after which the base gives up (and the supervisor restarts it,
/// reopening the link).
const GIVE_UP_AFTER: Duration = Duration::from_secs(1);

/// Why the base stage stopped.
#[derive(Debug, thiserror::Error)]
pub enum BaseError {
    #[error("{driver} has failed for {seconds:.1} s: {source}")]
    GaveUp {
        driver: String,
        seconds: f64,
        source: std::io::Error,
    },
    #[error("{driver}: cannot read feedback: {source}")]
    Feedback {
        driver: String,
        source: std::io::Error,
    },
}

/// Owns the driver and commands zero velocity when dropped, whatever the reason: the robot never
/// outlives the process moving.
struct StopOnDrop {
    driver: Box<dyn BaseDriver>,
    seq: u32,
    repeats: u32,
}

impl StopOnDrop {
    fn next_seq(&mut self) -> u32 {
        self.seq = self.seq.wrapping_add(1);
        self.seq
    }
}

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        for i in 0..self.repeats.max(1) {
            let seq = self.next_seq();
            if let Err(e) = self.driver.stop(seq) {
                eprintln!("base: stop to {} failed: {e}", self.driver.describe());
            }
            if i + 1 < self.repeats {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

pub struct BaseStage {
    base: StopOnDrop,
    limits: Limits,
    timeout_ns: u64,
    latest: Option<Command>,
    previous: Velocity,
    last_sent: Instant,
    failing_since: Option<Instant>,
    stopped_by_watchdog: bool,
    sent: u64,
    watchdog_stops: u64,
    /// Dead-reckoned pose from the commands executed (the base reports no encoders here).
    pose: Pose,
    last_odometry: Instant,
}

impl BaseStage {
    /// Drives `driver`; on drop it sends `stop_repeats` zero set-points, 10 ms apart.
    pub fn new(driver: Box<dyn BaseDriver>, stop_repeats: u32, robot: &RobotConfig) -> BaseStage {
        BaseStage {
            base: StopOnDrop {
                driver,
                seq: 0,
                repeats: stop_repeats,
            },
            limits: robot.limits,
            timeout_ns: robot.command_timeout().as_nanos() as u64,
            latest: None,
            previous: Velocity::default(),
            last_sent: Instant::now(),
            failing_since: None,
            stopped_by_watchdog: true,
            sent: 0,
            watchdog_stops: 0,
            pose: Pose::default(),
            last_odometry: Instant::now(),
        }
    }

    pub fn describe(&self) -> String {
        self.base.driver.describe()
    }

    pub fn timeout_ns(&self) -> u64 {
        self.timeout_ns
    }

    /// Set-points sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Times the watchdog stopped a moving base.
    pub fn watchdog_stops(&self) -> u64 {
        self.watchdog_stops
    }

    pub fn on_command(&mut self, command: &Command) {
        self.latest = Some(*command);
    }

    /// Sends the set-point due now; returns the odometry when the base measured its motion.
    pub fn send_set_point(&mut self) -> Result<Option<Odometry>, BaseError> {
        let now = monotonic_ns();
        let dt = self.last_sent.elapsed().as_secs_f64().min(1.0);
        let timeout_ns = self.timeout_ns;
        let executable = self
            .latest
            .filter(|c| !c.idle && c.executable_at(now, timeout_ns));
        let seq = self.base.next_seq();
        let result = match executable {
            Some(c) => {
                let target = Velocity {
                    v: c.v as f64,
                    w: c.w as f64,
                };
                let out = limit(target, self.previous, &self.limits, dt);
                let until = c.deadline_ns.min(c.issued_ns.saturating_add(timeout_ns));
                let valid_ms = (until.saturating_sub(now) / 1_000_000).min(u16::MAX as u64);
                self.stopped_by_watchdog = false;
                self.previous = out;
                self.base.driver.send(seq, out, valid_ms as u16)
            }
            None => {
                if !self.stopped_by_watchdog && self.latest.is_some_and(|c| !c.idle) {
                    self.watchdog_stops += 1;
                    eprintln!(
                        "base: watchdog: no fresh command for {:.0} ms, stopping",
                        timeout_ns as f64 / 1e6
                    );
                }
                self.stopped_by_watchdog = true;
                self.previous = Velocity::default();
                self.base.driver.stop(seq)
            }
        };
        self.last_sent = Instant::now();
        match result {
            Ok(()) => {
                self.sent += 1;
                self.failing_since = None;
            }
            Err(source) => {
                let since = *self.failing_since.get_or_insert_with(Instant::now);
                if since.elapsed() > GIVE_UP_AFTER {
                    return Err(BaseError::GaveUp {
                        driver: self.describe(),
                        seconds: since.elapsed().as_secs_f64(),
                        source,
                    });
                }
            }
        }
        let fb = self
            .base
            .driver
            .poll_feedback()
            .map_err(|source| BaseError::Feedback {
                driver: self.describe(),
                source,
            })?;
        if let Some(fault) = &fb.fault {
            eprintln!("base: the base reports {fault}");
        }
        Ok(fb.measured.map(|m| self.dead_reckon(m)))
    }

    /// Dead reckoning from the measured twist: the base's own odometry for the teach-and-repeat
    /// baseline and for recordings.
    fn dead_reckon(&mut self, m: Velocity) -> Odometry {
        let dt = self.last_odometry.elapsed().as_secs_f64().min(1.0);
        self.last_odometry = Instant::now();
        self.pose = Unicycle::arc(self.pose, m.v, m.w, dt);
        let pose = self.pose;
        let t = monotonic_ns();
        let mut trace = Trace::new(self.sent, t);
        trace.push(Stage::Base, t, t);
        Odometry {
            trace,
            x: pose.x as f32,
            y: pose.y as f32,
            theta: pose.theta as f32,
            v: m.v as f32,
            w: m.w as f32,
            // No driver here reports being carried; a teleop takeover could.
            placed: 0,
        }
    }
}
