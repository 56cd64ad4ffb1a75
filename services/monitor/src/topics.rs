//! The topics the monitor watches, and how each message is observed.

use pixelnav_bus::{Bus, BusError, Source, Subscriber};
use pixelnav_types::{
    Command, FeaturePoint, FeaturesHeader, FrameHeader, GlobalDescriptorHeader, Heartbeat,
    MaskHeader, Subgoal, SubgoalPixel, topics,
};

use crate::Monitor;

/// Every traced topic of the pipeline, and the heartbeats.
pub struct Topics {
    frames: Subscriber<FrameHeader, [u8]>,
    masks: Subscriber<MaskHeader, [u8]>,
    features: Subscriber<FeaturesHeader, [FeaturePoint]>,
    globals: Subscriber<GlobalDescriptorHeader, [f32]>,
    subgoals: Subscriber<(), Subgoal>,
    pixels: Subscriber<(), SubgoalPixel>,
    commands: Subscriber<(), Command>,
    heartbeats: Subscriber<(), Heartbeat>,
}

impl Topics {
    pub fn open(bus: &Bus) -> Result<Topics, BusError> {
        Ok(Topics {
            frames: bus.slice_subscriber(&topics::FRAME)?,
            masks: bus.slice_subscriber(&topics::MASK)?,
            features: bus.slice_subscriber(&topics::FEATURES)?,
            globals: bus.slice_subscriber(&topics::GLOBAL_DESCRIPTOR)?,
            subgoals: bus.subscriber(&topics::SUBGOAL)?,
            pixels: bus.subscriber(&topics::SUBGOAL_PIXEL)?,
            commands: bus.subscriber(&topics::COMMAND)?,
            heartbeats: bus.subscriber(&topics::HEARTBEAT)?,
        })
    }

    /// What wakes the monitor: every topic.
    pub fn sources(&self) -> [&dyn Source; 8] {
        [
            &self.frames,
            &self.masks,
            &self.features,
            &self.globals,
            &self.subgoals,
            &self.pixels,
            &self.commands,
            &self.heartbeats,
        ]
    }

    /// Hands every message received since the last call to `m`, stamped `now`.
    pub fn observe(&self, m: &mut Monitor, now: u64) -> Result<(), BusError> {
        while let Some(s) = self.frames.receive()? {
            m.observe("frame", &s.user_header().trace, now);
        }
        while let Some(s) = self.masks.receive()? {
            m.observe("mask", &s.user_header().trace, now);
        }
        while let Some(s) = self.features.receive()? {
            m.observe("features", &s.user_header().trace, now);
        }
        while let Some(s) = self.globals.receive()? {
            m.observe("global_descriptor", &s.user_header().trace, now);
        }
        while let Some(s) = self.subgoals.receive()? {
            m.observe("subgoal", &s.payload().trace, now);
        }
        while let Some(s) = self.pixels.receive()? {
            m.observe("subgoal_pixel", &s.payload().trace, now);
            m.subgoal_pixel(s.payload().status);
        }
        while let Some(s) = self.commands.receive()? {
            m.command(s.payload(), now);
        }
        while let Some(s) = self.heartbeats.receive()? {
            m.heartbeat(s.payload().service_name(), s.payload().pid);
        }
        Ok(())
    }
}
