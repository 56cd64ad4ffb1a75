//! Drivers, one per way of reaching motors. All go through [`crate::BaseDriver`], so the
//! service's watchdog and limits apply to every one of them.

pub mod agilex;
pub mod ros2;
pub mod serial;
pub mod socketcan;
pub mod udp;
