//! The topics the recorder subscribes to, and which session file each message goes to.

use pixelnav_bus::{Bus, BusError, Source, Subscriber};
use pixelnav_types::{
    Command, FrameHeader, KeypointMatch, MaskHeader, MatchesHeader, Odometry, RolloutPoint,
    RolloutsHeader, Subgoal, SubgoalPixel, topics,
};

use crate::session::{RecordError, SessionWriter};

/// The controller's inputs beside the frames: masks and subgoal pixels.
type StageInputs = (Subscriber<MaskHeader, [u8]>, Subscriber<(), SubgoalPixel>);

/// What viewers draw beside: the matches behind subgoal pixels, the rollouts behind commands.
type ViewerTopics = (
    Subscriber<MatchesHeader, [KeypointMatch]>,
    Subscriber<RolloutsHeader, [RolloutPoint]>,
);

/// The recorded topics; masks and subgoal pixels only with `--stage-inputs`, matches and
/// rollouts only for the timelines (MCAP, rerun).
pub struct Topics {
    frames: Subscriber<FrameHeader, [u8]>,
    commands: Subscriber<(), Command>,
    subgoals: Subscriber<(), Subgoal>,
    odometry: Subscriber<(), Odometry>,
    inputs: Option<StageInputs>,
    viewer: Option<ViewerTopics>,
}

impl Topics {
    /// With `stage_inputs`, masks and subgoal pixels too; with `viewer`, matches and rollouts.
    pub fn open(bus: &Bus, stage_inputs: bool, viewer: bool) -> Result<Topics, BusError> {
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
            viewer: viewer
                .then(|| -> Result<_, BusError> {
                    Ok((
                        bus.slice_subscriber(&topics::MATCHES)?,
                        bus.slice_subscriber(&topics::ROLLOUTS)?,
                    ))
                })
                .transpose()?,
        })
    }

    /// What wakes the recorder: every recorded topic.
    pub fn sources(&self) -> Vec<&dyn Source> {
        let mut sources: Vec<&dyn Source> =
            vec![&self.frames, &self.commands, &self.subgoals, &self.odometry];
        if let Some((masks, pixels)) = &self.inputs {
            sources.extend([masks as &dyn Source, pixels]);
        }
        if let Some((matches, rollouts)) = &self.viewer {
            sources.extend([matches as &dyn Source, rollouts]);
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
        if let Some((matches, rollouts)) = &self.viewer {
            while let Some(m) = matches.receive()? {
                s.on_matches(m.user_header(), m.payload())?;
            }
            while let Some(r) = rollouts.receive()? {
                s.on_rollouts(r.user_header(), r.payload())?;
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
