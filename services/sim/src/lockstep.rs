//! Which command a simulated step executes. In lockstep (the default for evaluation) the world
//! waits for the command derived from the frame it just published, so results do not depend on
//! how fast this machine is; in real time it runs at the control rate, the last command holds
//! until its deadline (the base's watchdog) and late commands are simply missed.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use pixelnav_bus::{Source, Subscriber, WaitResult, wait_until};
use pixelnav_types::{Command, monotonic_ns};

use crate::settings::SimSettings;

pub struct CommandWait {
    lockstep: bool,
    step_timeout: Duration,
    startup_timeout: Duration,
    min_step_wall: Duration,
    control_period: Duration,
    command_timeout_ns: u64,
    latest: Option<Command>,
    got_first_command: bool,
    next_tick: Instant,
}

/// What happens while a step waits: heartbeats, and the frame sent again.
pub trait Waiting {
    /// Called whenever the wait wakes (a heartbeat may be due).
    fn beat(&mut self) -> Result<()>;
    /// Lockstep: the frame went unanswered for a second; publish it again, so that a pipeline
    /// that came up late gets it.
    fn republish(&mut self) -> Result<()>;
}

impl CommandWait {
    pub fn new(settings: &SimSettings, control_period_s: f64, command_timeout: Duration) -> Self {
        CommandWait {
            lockstep: settings.lockstep,
            step_timeout: Duration::from_secs_f64(settings.step_timeout_s),
            startup_timeout: Duration::from_secs_f64(settings.startup_timeout_s),
            min_step_wall: Duration::from_secs_f64(settings.min_step_wall_s),
            control_period: Duration::from_secs_f64(control_period_s),
            command_timeout_ns: command_timeout.as_nanos() as u64,
            latest: None,
            got_first_command: false,
            next_tick: Instant::now(),
        }
    }

    /// The last step had no command although the pipeline had answered before.
    pub fn watchdog_stopped(&self) -> bool {
        self.latest.is_none() && self.got_first_command
    }

    /// The command for the step of frame `frame_id` (None: the base stops), or `Err` when the
    /// pipeline never answered; `Ok(None)` from the outer option on shutdown.
    pub fn command_for(
        &mut self,
        frame_id: u64,
        commands: &Subscriber<(), Command>,
        pipeline: &str,
        waiting: &mut impl Waiting,
    ) -> Result<Option<Option<Command>>> {
        let sources: [&dyn Source; 1] = [commands];
        let drain = |latest: &mut Option<Command>| -> Result<()> {
            while let Some(c) = commands.receive()? {
                *latest = Some(*c.payload());
            }
            Ok(())
        };
        if self.lockstep {
            self.latest = None;
            let limit = if self.got_first_command {
                self.step_timeout
            } else {
                self.startup_timeout
            };
            let started = Instant::now();
            loop {
                // Wait in slices of a second so that a pipeline that came up late, and missed the
                // frame, gets it again.
                let slice = limit
                    .saturating_sub(started.elapsed())
                    .min(Duration::from_secs(1));
                let latest = &mut self.latest;
                let r = wait_until(&sources, slice, || -> Result<bool> {
                    drain(latest)?;
                    waiting.beat()?;
                    Ok(latest.is_some_and(|c| c.trace.frame_id >= frame_id))
                })?;
                match r {
                    WaitResult::Ready => break,
                    WaitResult::Shutdown => return Ok(None),
                    WaitResult::TimedOut if started.elapsed() >= limit => {
                        if !self.got_first_command {
                            bail!(
                                "no command arrived within {:.0} s of the first frame: is the \
                                 pipeline '{pipeline}' running?",
                                self.startup_timeout.as_secs_f64()
                            );
                        }
                        self.latest = None;
                        break;
                    }
                    WaitResult::TimedOut => waiting.republish()?,
                }
            }
            if self.latest.is_some_and(|c| c.trace.frame_id < frame_id) {
                self.latest = None;
            }
            // Pace: no faster than min_step_wall_s per step.
            self.next_tick += self.min_step_wall;
            let now = Instant::now();
            if self.next_tick > now {
                std::thread::sleep(self.next_tick - now);
            } else {
                self.next_tick = now;
            }
        } else {
            self.next_tick += self.control_period;
            let wait = self.next_tick.saturating_duration_since(Instant::now());
            let r = wait_until(&sources, wait, || -> Result<bool> {
                waiting.beat()?;
                Ok(false)
            })?;
            if r == WaitResult::Shutdown {
                return Ok(None);
            }
            drain(&mut self.latest)?;
            let now = monotonic_ns();
            let timeout_ns = self.command_timeout_ns;
            self.latest = self.latest.filter(|c| c.executable_at(now, timeout_ns));
        }
        if self.latest.is_some() {
            self.got_first_command = true;
        }
        Ok(Some(self.latest))
    }
}
