//! The `base` service: the last process between the pipeline and the motors. At `rate_hz` it
//! sends the freshest executable command (clamped to the robot's limits) or, when none is fresh,
//! zero velocity: the watchdog, independent of the supervisor. On SIGINT/SIGTERM, on an error and
//! on a panic it commands zero before it exits.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_config::RobotConfig;
use pixelnav_types::{
    Command, Odometry, PipelineName, Stage, Trace, monotonic_ns, service_state, topics,
};

use crate::drivers::agilex::AgilexBase;
use crate::drivers::serial::SerialSink;
use crate::drivers::socketcan::CanSocket;
use crate::drivers::udp::UdpSink;
use crate::wire::Encoding;
use crate::{BaseDriver, Velocity, limit};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverKind {
    /// Set-points as UDP datagrams to `--target host:port`.
    Udp,
    /// Set-points on a serial line `--target /dev/ttyUSB0` at `--baud`.
    Serial,
    /// AgileX Tracer/Scout over SocketCAN `--target can0`.
    Agilex,
    /// ROS 2 `geometry_msgs/Twist` through zenoh: `--target` is the key (`cmd_vel`), optionally
    /// `key@tcp/HOST:7447` for the bridge's endpoint (build with `--features ros2-zenoh`).
    #[cfg(feature = "ros2-zenoh")]
    Ros2,
}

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

pub fn open_driver(args: &BaseArgs) -> Result<Box<dyn BaseDriver>> {
    Ok(match args.driver {
        DriverKind::Udp => Box::new(
            UdpSink::connect(&args.target, args.encoding)
                .with_context(|| format!("--target {}", args.target))?,
        ),
        DriverKind::Serial => Box::new(
            SerialSink::open(args.target.as_ref(), args.baud, args.encoding)
                .with_context(|| format!("--target {}", args.target))?,
        ),
        DriverKind::Agilex => Box::new(
            AgilexBase::new(
                CanSocket::open(&args.target)
                    .with_context(|| format!("--target {}", args.target))?,
            )
            .context("cannot enable CAN control on the base")?,
        ),
        #[cfg(feature = "ros2-zenoh")]
        DriverKind::Ros2 => {
            let (key, endpoint) = match args.target.split_once('@') {
                Some((k, e)) => (k, Some(e)),
                None => (args.target.as_str(), None),
            };
            Box::new(
                crate::drivers::ros2::ZenohTwist::open(key, endpoint)
                    .with_context(|| format!("--target {}", args.target))?,
            )
        }
    })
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

/// Consecutive failed sends after which the base gives up (and the supervisor restarts it,
/// reopening the link).
const GIVE_UP_AFTER: Duration = Duration::from_secs(1);

pub fn run(args: BaseArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    anyhow::ensure!(
        args.rate_hz > 0.0 && args.rate_hz <= 1000.0,
        "--rate-hz {} is out of range: use (0, 1000]",
        args.rate_hz
    );
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "base")?;
    let commands = bus.subscriber(&topics::COMMAND)?;
    let odometry = bus.publisher(&topics::ODOMETRY)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "base", Duration::from_millis(250))?;
    let mut base = StopOnDrop {
        driver: open_driver(&args)?,
        seq: 0,
        repeats: args.stop_repeats,
    };
    let timeout_ns = robot.command_timeout().as_nanos() as u64;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    eprintln!(
        "base: {} at {:.0} Hz, watchdog {:.0} ms",
        base.driver.describe(),
        args.rate_hz,
        timeout_ns as f64 / 1e6
    );
    heartbeat.beat(service_state::READY, 0)?;

    let mut latest: Option<Command> = None;
    let mut previous = Velocity::default();
    let mut last_sent = Instant::now();
    let mut failing_since: Option<Instant> = None;
    let mut stopped_by_watchdog = true;
    let (mut sent, mut watchdog_stops) = (0u64, 0u64);
    let mut pose = (0.0f64, 0.0f64, 0.0f64);
    let mut last_odometry = Instant::now();
    let sources: [&dyn Source; 1] = [&commands];
    EventLoop::new()
        .tick(period)
        .run(&sources, |wake| -> Result<Flow> {
            let mut fresh = false;
            if let Some((c, _)) = commands.latest()? {
                latest = Some(*c.payload());
                fresh = true;
            }
            // A new command goes out at once; otherwise the tick repeats the current set-point.
            if !fresh && !wake.tick {
                return Ok(Flow::Continue);
            }
            let now = monotonic_ns();
            let dt = last_sent.elapsed().as_secs_f64().min(1.0);
            let executable = latest.filter(|c| !c.idle && c.executable_at(now, timeout_ns));
            let seq = base.next_seq();
            let result = match executable {
                Some(c) => {
                    let target = Velocity {
                        v: c.v as f64,
                        w: c.w as f64,
                    };
                    let out = limit(target, previous, &robot.limits, dt);
                    let until = c.deadline_ns.min(c.issued_ns.saturating_add(timeout_ns));
                    let valid_ms = (until.saturating_sub(now) / 1_000_000).min(u16::MAX as u64);
                    stopped_by_watchdog = false;
                    previous = out;
                    base.driver.send(seq, out, valid_ms as u16)
                }
                None => {
                    if !stopped_by_watchdog && latest.is_some_and(|c| !c.idle) {
                        watchdog_stops += 1;
                        eprintln!(
                            "base: watchdog: no fresh command for {:.0} ms, stopping",
                            timeout_ns as f64 / 1e6
                        );
                    }
                    stopped_by_watchdog = true;
                    previous = Velocity::default();
                    base.driver.stop(seq)
                }
            };
            last_sent = Instant::now();
            match result {
                Ok(()) => {
                    sent += 1;
                    failing_since = None;
                }
                Err(e) => {
                    let since = *failing_since.get_or_insert_with(Instant::now);
                    if since.elapsed() > GIVE_UP_AFTER {
                        anyhow::bail!(
                            "{} has failed for {:.1} s: {e}",
                            base.driver.describe(),
                            since.elapsed().as_secs_f64()
                        );
                    }
                }
            }
            let fb = base.driver.poll_feedback()?;
            if let Some(fault) = &fb.fault {
                eprintln!("base: the base reports {fault}");
            }
            if let Some(m) = fb.measured {
                // Dead reckoning from the measured twist: the base's own odometry for the
                // teach-and-repeat baseline and for recordings.
                let dt = last_odometry.elapsed().as_secs_f64().min(1.0);
                last_odometry = Instant::now();
                pose.2 += m.w * dt;
                pose.0 += m.v * dt * pose.2.cos();
                pose.1 += m.v * dt * pose.2.sin();
                let t = monotonic_ns();
                let mut trace = Trace::new(sent, t);
                trace.push(Stage::Base, t, t);
                odometry.send(Odometry {
                    trace,
                    x: pose.0 as f32,
                    y: pose.1 as f32,
                    theta: pose.2 as f32,
                    v: m.v as f32,
                    w: m.w as f32,
                    // No driver here reports being carried; a teleop takeover could.
                    placed: 0,
                })?;
            }
            heartbeat.beat_if_due(sent)?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, sent)?;
    eprintln!("base: {sent} set-points sent, {watchdog_stops} watchdog stops; stopping the base");
    drop(base);
    Ok(())
}
