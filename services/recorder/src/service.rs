//! The `recorder` service: every message of the recorded topics into a session folder.

use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{EventLoop, Flow, Node, Task, Wake};

pub use crate::args::RecorderArgs;
use crate::session::SessionWriter;
use crate::topics::{TopicError, Topics};

struct Wiring<'a> {
    t: &'a Topics,
    session: SessionWriter,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    /// A write that fails stops the recording, not the recorder: a recorder that exits would be
    /// restarted into the same full disk, or take the pipeline down with it.
    fn process(&mut self, _: Wake) -> Result<Flow> {
        match self.t.record(&mut self.session) {
            Err(TopicError::Record(e)) => self.session.stop_recording(e),
            other => other?,
        }
        if let Err(e) = self.session.tick() {
            self.session.stop_recording(e);
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.session.frames_recorded()
    }

    fn stop(&mut self) -> Result<()> {
        eprintln!("recorder: {}", self.session.finish()?);
        Ok(())
    }
}

pub fn run(args: RecorderArgs) -> Result<()> {
    let dir = args.session_dir()?;
    let options = args.options();
    let (inputs, viewer) = (options.records_stage_inputs(), !options.sinks.is_empty());
    let session = SessionWriter::create(&dir, options)?;
    let node = Node::open(&args.pipeline, "recorder")?;
    let t = Topics::open(node.bus(), inputs, viewer)?;
    let sources = t.sources();
    eprintln!(
        "recorder: recording pipeline {} into {}",
        args.pipeline,
        dir.display()
    );
    let mut wiring = Wiring { t: &t, session };
    node.run(
        EventLoop::new().tick(Duration::from_millis(250)),
        &sources,
        &mut wiring,
    )?;
    Ok(())
}
