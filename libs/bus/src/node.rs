//! One process's lifecycle, the same for every service: join the pipeline, say READY, handle
//! wakes while sending a heartbeat every [`HEARTBEAT_PERIOD`], say STOPPING with the count of
//! samples published.
//!
//! The shape follows dora's node (`DoraNode::init_from_env` and its event stream) and copper's
//! task lifecycle (`new` / `start` / `process` / `stop`): a service builds its stage (new), opens
//! a [`Node`] and its ports, and hands a [`Task`] to [`Node::run`], which says READY (start), calls
//! [`Task::process`] on every wake of the [`EventLoop`] and [`Task::stop`] at the end. Services
//! with a loop of their own (the simulator's lockstep, a camera's capture) call [`Node::ready`],
//! [`Node::beat_if_due`] and [`Node::stopping`] themselves.
//!
//! [`Node::testing`] is the same lifecycle without a bus, for regression tests of a stage.

use std::time::Duration;

use pixelnav_types::{PipelineName, service_state};

use crate::{Bus, BusError, EventLoop, Exit, Flow, HeartbeatPublisher, Source, Wake};

/// How often a service says it is alive; the supervisor's liveness check expects this rate.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(250);

/// What a service does on each wake of its event loop (copper's `process`). Its subscribers are
/// borrowed, so that the same ports can be watched by the loop.
pub trait Task {
    type Error: From<BusError>;

    /// Reads the sources that have data, runs the stage, publishes. `Flow::Stop` ends the loop.
    fn process(&mut self, wake: Wake) -> Result<Flow, Self::Error>;

    /// Samples published so far: heartbeats carry it, so the supervisor sees a stage that is
    /// alive but silent.
    fn published(&self) -> u64;

    /// After the loop ends, before STOPPING (the controller's last zero command).
    fn stop(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// A service's connection to its pipeline and its heartbeat.
pub struct Node {
    bus: Bus,
    heartbeat: HeartbeatPublisher,
}

impl Node {
    /// Joins `pipeline` as `name`, the name of the iceoryx2 node and of the heartbeats.
    pub fn open(pipeline: &str, name: &str) -> Result<Node, BusError> {
        let pipeline =
            PipelineName::new(pipeline).map_err(|e| BusError::new(name, e.to_string()))?;
        let bus = Bus::open(&pipeline, name)?;
        let heartbeat = HeartbeatPublisher::new(&bus, name, HEARTBEAT_PERIOD)?;
        Ok(Node { bus, heartbeat })
    }

    /// The bus, to open the service's publishers and subscribers.
    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    /// The READY heartbeat: the supervisor starts the services that depend on this one.
    pub fn ready(&mut self) -> Result<(), BusError> {
        self.heartbeat.beat(service_state::READY, 0)
    }

    /// A READY heartbeat if a period has passed since the last one; call it after every wake.
    pub fn beat_if_due(&mut self, published: u64) -> Result<(), BusError> {
        self.heartbeat.beat_if_due(published)
    }

    /// The last heartbeat, STOPPING, with the count of samples published; says on stderr how
    /// many messages the service sent per topic (what a recording of the run is checked against)
    /// and the CPU time it used.
    pub fn stopping(mut self, published: u64) -> Result<(), BusError> {
        let sent: Vec<String> = (self.bus.sent_counts().into_iter())
            .filter(|(topic, _)| *topic != pixelnav_types::topics::HEARTBEAT.name)
            .map(|(topic, n)| format!("{topic} {n}"))
            .collect();
        let service = self.heartbeat.service();
        if !sent.is_empty() {
            eprintln!("{service}: sent {}", sent.join(", "));
        }
        if let Some(cpu_s) = process_cpu_s() {
            eprintln!("{service}: cpu {cpu_s:.3} s");
        }
        self.heartbeat.beat(service_state::STOPPING, published)
    }

    /// [`Node::run`] woken by `sources` and by a tick of one heartbeat period (so a service with
    /// silent inputs still reports alive): what a stage driven by its inputs needs.
    pub fn serve<T: Task>(self, sources: &[&dyn Source], task: &mut T) -> Result<(), T::Error> {
        self.run(EventLoop::new().tick(HEARTBEAT_PERIOD), sources, task)?;
        Ok(())
    }

    /// Says READY, runs `task` on every wake of `event_loop` over `sources` (heartbeat after each),
    /// then [`Task::stop`] and STOPPING. An error ends the process without STOPPING, so that the
    /// supervisor sees a failure.
    pub fn run<T: Task>(
        mut self,
        event_loop: EventLoop,
        sources: &[&dyn Source],
        task: &mut T,
    ) -> Result<Exit, T::Error> {
        self.ready()?;
        let exit = event_loop.run(sources, |wake| -> Result<Flow, T::Error> {
            let flow = task.process(wake)?;
            self.beat_if_due(task.published())?;
            Ok(flow)
        })?;
        task.stop()?;
        self.stopping(task.published())?;
        Ok(exit)
    }

    /// The lifecycle without a bus: feeds `inputs` (a recorded session's messages, in the order
    /// the service received them) to `process`, which runs the stage and pushes what the service
    /// would publish; returns everything published, in order.
    pub fn testing<I, O, E>(
        inputs: impl IntoIterator<Item = I>,
        mut process: impl FnMut(I, &mut Vec<O>) -> Result<(), E>,
    ) -> Result<Vec<O>, E> {
        let mut published = Vec::new();
        for input in inputs {
            process(input, &mut published)?;
        }
        Ok(published)
    }
}

/// CPU time (user + system, every thread) this process has used: what `bench record` adds up.
fn process_cpu_s() -> Option<f64> {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return None;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    Some(s(u.ru_utime) + s(u.ru_stime))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn testing_collects_what_the_stage_publishes_in_input_order() {
        let out = Node::testing([3, 0, 2], |n: u32, out: &mut Vec<u32>| -> Result<(), ()> {
            out.extend((0..n).map(|i| n * 10 + i));
            Ok(())
        });
        assert_eq!(out, Ok(vec![30, 31, 32, 20, 21]));
    }

    #[test]
    fn testing_stops_at_the_first_error() {
        let mut seen = Vec::new();
        let out = Node::testing([1, 2, 3], |n: u32, out: &mut Vec<u32>| {
            seen.push(n);
            if n == 2 {
                return Err("bad input");
            }
            out.push(n);
            Ok(())
        });
        assert_eq!(out, Err("bad input"));
        assert_eq!(seen, [1, 2]);
    }
}
