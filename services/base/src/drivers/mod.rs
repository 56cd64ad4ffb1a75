//! Drivers, one per way of reaching motors. All go through [`crate::BaseDriver`], so the
//! service's watchdog and limits apply to every one of them.

pub mod agilex;
pub mod ros2;
pub mod serial;
pub mod socketcan;
pub mod udp;

use anyhow::{Context, Result};

use crate::BaseDriver;
use crate::wire::Encoding;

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

/// Opens the driver of `kind` at `target` (host:port, device path, CAN interface or zenoh key).
pub fn open_driver(
    kind: DriverKind,
    target: &str,
    encoding: Encoding,
    baud: u32,
) -> Result<Box<dyn BaseDriver>> {
    Ok(match kind {
        DriverKind::Udp => Box::new(
            udp::UdpSink::connect(target, encoding)
                .with_context(|| format!("--target {target}"))?,
        ),
        DriverKind::Serial => Box::new(
            serial::SerialSink::open(target.as_ref(), baud, encoding)
                .with_context(|| format!("--target {target}"))?,
        ),
        DriverKind::Agilex => Box::new(
            agilex::AgilexBase::new(
                socketcan::CanSocket::open(target).with_context(|| format!("--target {target}"))?,
            )
            .context("cannot enable CAN control on the base")?,
        ),
        #[cfg(feature = "ros2-zenoh")]
        DriverKind::Ros2 => {
            let (key, endpoint) = match target.split_once('@') {
                Some((k, e)) => (k, Some(e)),
                None => (target, None),
            };
            Box::new(
                ros2::ZenohTwist::open(key, endpoint)
                    .with_context(|| format!("--target {target}"))?,
            )
        }
    })
}
