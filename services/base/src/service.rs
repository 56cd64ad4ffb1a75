//! The `base` service: the last process between the pipeline and the motors. At `rate_hz` it
//! sends the freshest executable command (clamped to the robot's limits) or, when none is fresh,
//! zero velocity: the watchdog, independent of the supervisor. On SIGINT/SIGTERM, on an error and
//! on a panic it commands zero before it exits.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{EventLoop, Flow, Node, Publisher, Source, Subscriber, Task, Wake};
use pixelnav_config::RobotConfig;
use pixelnav_types::{Command, Odometry, topics};

pub use crate::drivers::{DriverKind, open_driver};
use crate::stage::BaseStage;
use crate::wire::Encoding;

#[derive(clap::Args, Debug, Clone)]
pub struct BaseArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    #[arg(long, value_enum)]
    pub driver: DriverKind,
    /// host:port (udp), device path (serial) or CAN interface (agilex).
    #[arg(long)]
    pub target: String,
    #[arg(long, value_enum, default_value = "text")]
    pub encoding: Encoding,
    #[arg(long, default_value_t = 115200)]
    pub baud: u32,
    /// Set-points per second; bases expect a steady stream (AgileX: at least 20 Hz... we send 50).
    #[arg(long, default_value_t = 50.0)]
    pub rate_hz: f64,
    /// Zero-velocity set-points sent on shutdown, 10 ms apart, so one lost packet cannot leave
    /// the robot moving.
    #[arg(long, default_value_t = 5)]
    pub stop_repeats: u32,
}

struct Wiring<'a> {
    commands: &'a Subscriber<(), Command>,
    odometry: Publisher<(), Odometry>,
    stage: BaseStage,
}

impl Task for Wiring<'_> {
    type Error = anyhow::Error;

    fn process(&mut self, wake: Wake) -> Result<Flow> {
        let fresh = match self.commands.latest()? {
            Some((c, _)) => {
                self.stage.on_command(c.payload());
                true
            }
            None => false,
        };
        // A new command goes out at once; otherwise the tick repeats the current set-point.
        if (fresh || wake.tick)
            && let Some(o) = self.stage.send_set_point()?
        {
            self.odometry.send(o)?;
        }
        Ok(Flow::Continue)
    }

    fn published(&self) -> u64 {
        self.stage.sent()
    }
}

pub fn run(args: BaseArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    anyhow::ensure!(
        args.rate_hz > 0.0 && args.rate_hz <= 1000.0,
        "--rate-hz {} is out of range: use (0, 1000]",
        args.rate_hz
    );
    let node = Node::open(&args.pipeline, "base")?;
    let commands = node.bus().subscriber(&topics::COMMAND)?;
    let odometry = node.bus().publisher(&topics::ODOMETRY)?;
    let driver = open_driver(args.driver, &args.target, args.encoding, args.baud)?;
    let stage = BaseStage::new(driver, args.stop_repeats, &robot);
    eprintln!(
        "base: {} at {:.0} Hz, watchdog {:.0} ms",
        stage.describe(),
        args.rate_hz,
        stage.timeout_ns() as f64 / 1e6
    );
    let mut wiring = Wiring {
        commands: &commands,
        odometry,
        stage,
    };
    let sources: [&dyn Source; 1] = [&commands];
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    node.run(EventLoop::new().tick(period), &sources, &mut wiring)?;
    let stage = wiring.stage;
    eprintln!(
        "base: {} set-points sent, {} watchdog stops; stopping the base",
        stage.sent(),
        stage.watchdog_stops()
    );
    drop(stage);
    Ok(())
}
