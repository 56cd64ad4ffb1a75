//! The base: where velocity commands leave the pipeline for motors. Everything here exists so that
//! the robot stops when anything upstream goes wrong: a command is executed only while fresh
//! ([`pixelnav_types::Command::executable_at`]), within the robot's limits, and every driver is told
//! to stop on shutdown and on drop.

pub mod drivers;
pub mod service;
pub mod stage;
pub mod wire;

use pixelnav_config::Limits;

/// A velocity the base should execute now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Velocity {
    /// m/s, forward positive.
    pub v: f64,
    /// rad/s, counter-clockwise positive.
    pub w: f64,
}

/// What a base reports about itself, where it can.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Feedback {
    /// Velocity the base measured.
    pub measured: Option<Velocity>,
    /// Wheel travel since power-on, metres (left, right).
    pub wheel_odometry_m: Option<(f64, f64)>,
    /// The base refuses motion (emergency stop pressed, fault).
    pub fault: Option<String>,
    pub battery_v: Option<f64>,
}

/// One way to reach motors. Implementations must be safe to call at the control rate and must
/// make `stop` effective even if earlier sends failed.
pub trait BaseDriver: Send {
    /// Short name for logs ("udp 10.0.0.2:9000").
    fn describe(&self) -> String;
    /// Sends one velocity set-point. `valid_ms` tells a receiver with its own watchdog how long
    /// the set-point may be executed.
    fn send(&mut self, seq: u32, velocity: Velocity, valid_ms: u16) -> std::io::Result<()>;
    /// Commands zero velocity.
    fn stop(&mut self, seq: u32) -> std::io::Result<()>;
    /// Reads whatever the base reported since the last call, without blocking.
    fn poll_feedback(&mut self) -> std::io::Result<Feedback> {
        Ok(Feedback::default())
    }
}

/// The robot's velocity and acceleration limits applied to a set-point, relative to the previous
/// one sent `dt` seconds earlier. Stopping is never rate-limited: a stop is a stop.
pub fn limit(target: Velocity, previous: Velocity, limits: &Limits, dt: f64) -> Velocity {
    let v = target.v.clamp(limits.v_min.min(0.0), limits.v_max);
    let w = target.w.clamp(-limits.w_max, limits.w_max);
    if v == 0.0 && w == 0.0 {
        return Velocity::default();
    }
    let dv = limits.a_max * dt;
    let dw = limits.alpha_max * dt;
    Velocity {
        v: v.clamp(previous.v - dv, previous.v + dv),
        w: w.clamp(previous.w - dw, previous.w + dw),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            v_min: 0.0,
            v_max: 0.5,
            w_max: 1.0,
            a_max: 1.0,
            alpha_max: 2.0,
        }
    }

    #[test]
    fn set_points_are_clamped_to_speed_and_acceleration_limits() {
        let l = limits();
        let zero = Velocity::default();
        let out = limit(Velocity { v: 2.0, w: -3.0 }, zero, &l, 0.1);
        assert!(
            (out.v - 0.1).abs() < 1e-12 && (out.w + 0.2).abs() < 1e-12,
            "{out:?}"
        );
        let cruising = Velocity { v: 0.5, w: 0.0 };
        let out = limit(Velocity { v: 9.0, w: 9.0 }, cruising, &l, 0.1);
        assert_eq!(out.v, 0.5);
        assert!((out.w - 0.2).abs() < 1e-12);
        assert_eq!(
            limit(Velocity { v: -1.0, w: 0.0 }, cruising, &l, 0.1),
            zero,
            "v_min = 0: no reversing, and a stop is immediate"
        );
    }
}
