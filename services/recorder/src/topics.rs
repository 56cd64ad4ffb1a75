//! The topics the recorder subscribes to, and which session file each message goes to.

use pixelnav_bus::{Bus, BusError, Source, Subscriber};
use pixelnav_types::{Command, FrameHeader, MaskHeader, Odometry, Subgoal, SubgoalPixel, topics};

use crate::session::{RecordError, SessionWriter};

/// The controller's inputs beside the frames: masks and subgoal pixels.
type StageInputs = (Subscriber<MaskHeader, [u8]>, Subscriber<(), SubgoalPixel>);

/// The recorded topics; masks and subgoal pixels only with `--stage-inputs`.
pub struct Topics {
    frames: Subscriber<FrameHeader, [u8]>,
    commands: Subscriber<(), Command>,
    subgoals: Subscriber<(), Subgoal>,
    odometry: Subscriber<(), Odometry>,
    inputs: Option<StageInputs>,
}

impl Topics {
    /// With `stage_inputs`, masks and subgoal pixels too.
    pub fn open(bus: &Bus, stage_inputs: bool) -> Result<Topics, BusError> {
        let inputs = || -> Result<_, BusError> {
            Ok((
                bus.slice_subscriber(&topics::MASK)?,
                bus.subscriber(&topics::SUBGOAL_PIXEL)?,
            ))
        };
        Ok(Topics {
            frames: bus.slice_subscriber(&topics::FRAME)?,
            commands: bus.subscriber(&topics::COMMAND)?,
            subgoals: bus.subscriber(&topics::SUBGOAL)?,
            odometry: bus.subscriber(&topics::ODOMETRY)?,
            inputs: stage_inputs.then(inputs).transpose()?,
        })
    }

    /// What wakes the recorder: every recorded topic.
    pub fn sources(&self) -> Vec<&dyn Source> {
        let mut sources: Vec<&dyn Source> =
            vec![&self.frames, &self.commands, &self.subgoals, &self.odometry];
        if let Some((masks, pixels)) = &self.inputs {
            sources.extend([masks as &dyn Source, pixels]);
        }
        sources
    }

    /// Writes every message received since the last call into `s`.
    pub fn record(&self, s: &mut SessionWriter) -> Result<(), TopicError> {
        while let Some(o) = self.odometry.receive()? {
            s.on_odometry(o.payload())?;
        }
        while let Some(f) = self.frames.receive()? {
            s.on_frame(f.user_header(), f.payload())?;
        }
        if let Some((masks, pixels)) = &self.inputs {
            while let Some(m) = masks.receive()? {
                s.on_mask(m.user_header(), m.payload())?;
            }
            while let Some(p) = pixels.receive()? {
                s.on_subgoal_pixel(p.payload())?;
            }
        }
        while let Some(m) = self.commands.receive()? {
            s.on_command(m.payload())?;
        }
        while let Some(m) = self.subgoals.receive()? {
            s.on_subgoal(m.payload())?;
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TopicError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Record(#[from] RecordError),
}
