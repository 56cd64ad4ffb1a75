//! The simulator's ports: what it publishes for each frame (as a camera driver would, plus the
//! ground truth and the odometry) and what it reads (commands, and for a scored run the
//! pipeline's beliefs).

use anyhow::Result;
use pixelnav_bus::{Bus, BusError, Node, Publisher, Subscriber};
use pixelnav_types::{
    Command, FrameHeader, MaskHeader, Odometry, SimTruth, Subgoal, SubgoalPixel, topics,
};

use crate::lockstep::Waiting;
use crate::simulation::Simulation;

/// The pipeline's beliefs: subgoals and subgoal pixels.
type Beliefs = (Subscriber<(), Subgoal>, Subscriber<(), SubgoalPixel>);

pub struct SimPorts {
    frames: Publisher<FrameHeader, [u8]>,
    truth_masks: Publisher<MaskHeader, [u8]>,
    /// With `truth_as_mask`: the upper-bound baseline, with no traversability service running.
    masks: Option<Publisher<MaskHeader, [u8]>>,
    truth: Publisher<(), SimTruth>,
    odometry: Publisher<(), Odometry>,
    pub commands: Subscriber<(), Command>,
    /// What the pipeline believes, recorded beside the true path (only for a scored episode).
    beliefs: Option<Beliefs>,
}

impl SimPorts {
    /// Frames of `pixels` pixels.
    pub fn open(bus: &Bus, pixels: usize, truth_as_mask: bool) -> Result<SimPorts, BusError> {
        let masks = truth_as_mask.then(|| bus.slice_publisher(&topics::MASK, pixels));
        Ok(SimPorts {
            frames: bus.slice_publisher(&topics::FRAME, pixels * 3)?,
            truth_masks: bus.slice_publisher(&topics::MASK_TRUTH, pixels)?,
            masks: masks.transpose()?,
            truth: bus.publisher(&topics::SIM_TRUTH)?,
            odometry: bus.publisher(&topics::ODOMETRY)?,
            commands: bus.subscriber(&topics::COMMAND)?,
            beliefs: None,
        })
    }

    /// Also reads the subgoals and subgoal pixels, for the episode's navigation record.
    pub fn watch_beliefs(&mut self, bus: &Bus) -> Result<(), BusError> {
        let subgoals = bus.subscriber(&topics::SUBGOAL)?;
        self.beliefs = Some((subgoals, bus.subscriber(&topics::SUBGOAL_PIXEL)?));
        Ok(())
    }

    /// Frames published so far, repeats included (the heartbeat's count).
    pub fn frames_sent(&self) -> u64 {
        self.frames.sent()
    }

    /// The frame just rendered (with `headers`), its masks, the truth and the odometry.
    pub fn publish(
        &self,
        sim: &Simulation,
        headers: (FrameHeader, MaskHeader),
        watchdog_stopped: bool,
    ) -> Result<(), BusError> {
        let (rgb, mask) = sim.rendered();
        self.frames.send_copy(headers.0, rgb)?;
        self.truth_masks.send_copy(headers.1, mask)?;
        if let Some(p) = &self.masks {
            p.send_copy(headers.1, mask)?;
        }
        self.truth
            .send(sim.truth(headers.0.trace, watchdog_stopped))?;
        self.odometry.send(sim.odometry(headers.0.trace))
    }

    /// Hands the pipeline's latest beliefs to `sim`.
    pub fn drain_beliefs(&self, sim: &mut Simulation) -> Result<(), BusError> {
        if let Some((subgoals, pixels)) = &self.beliefs {
            while let Some(m) = subgoals.receive()? {
                sim.note_beliefs(Some(*m.payload()), None);
            }
            while let Some(m) = pixels.receive()? {
                sim.note_beliefs(None, Some(*m.payload()));
            }
        }
        Ok(())
    }
}

/// A step waiting for its command: it keeps the heartbeat going and can send its frame again.
pub struct WaitingStep<'a> {
    pub node: &'a mut Node,
    pub ports: &'a SimPorts,
    pub sim: &'a Simulation,
    pub headers: (FrameHeader, MaskHeader),
}

impl Waiting for WaitingStep<'_> {
    fn beat(&mut self) -> Result<()> {
        Ok(self.node.beat_if_due(self.ports.frames_sent())?)
    }

    fn republish(&mut self) -> Result<()> {
        let (rgb, mask) = self.sim.rendered();
        self.ports.frames.send_copy(self.headers.0, rgb)?;
        if let Some(p) = &self.ports.masks {
            p.send_copy(self.headers.1, mask)?;
        }
        Ok(())
    }
}
