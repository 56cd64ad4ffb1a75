//! AgileX Tracer / Scout / Hunter bases, CAN protocol V2 (500 kbit/s, standard 11-bit ids, all
//! multi-byte fields big-endian). The paper's robot is an AgileX Tracer. Only what navigation needs:
//! enable CAN command mode, motion command, and the feedback frames for state, measured motion
//! and wheel odometry.

use crate::drivers::socketcan::{CanFrame, CanTransport};
use crate::{BaseDriver, Feedback, Velocity};

pub const MOTION_COMMAND: u32 = 0x111;
pub const SYSTEM_STATE: u32 = 0x211;
pub const MOTION_STATE: u32 = 0x221;
pub const ODOMETRY: u32 = 0x311;
pub const CTRL_MODE_CONFIG: u32 = 0x421;
/// 0x421 payload: accept motion commands from CAN (rather than the RC transmitter only).
pub const CTRL_MODE_CAN: u8 = 0x01;

/// Motion command: linear mm/s and angular mrad/s as int16 big-endian; lateral speed and
/// steering angle (zero for differential / skid-steer bases).
pub fn motion_command(v: Velocity) -> CanFrame {
    let scale = |x: f64| (x * 1000.0).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16;
    let lin = scale(v.v).to_be_bytes();
    let ang = scale(v.w).to_be_bytes();
    CanFrame::new(
        MOTION_COMMAND,
        &[lin[0], lin[1], ang[0], ang[1], 0, 0, 0, 0],
    )
}

pub fn enable_can_control() -> CanFrame {
    CanFrame::new(CTRL_MODE_CONFIG, &[CTRL_MODE_CAN])
}

/// Decodes one feedback frame into `fb`; returns whether the id was one we read.
pub fn decode_feedback(frame: &CanFrame, fb: &mut Feedback) -> bool {
    let d = frame.data();
    let i16_at = |i: usize| i16::from_be_bytes([d[i], d[i + 1]]);
    match frame.id {
        SYSTEM_STATE if d.len() >= 6 => {
            fb.battery_v = Some(u16::from_be_bytes([d[2], d[3]]) as f64 * 0.1);
            let error = u16::from_be_bytes([d[4], d[5]]);
            fb.fault = match (d[0], error) {
                (0, 0) => None,
                (1, _) => Some("emergency stop".into()),
                (s, e) => Some(format!("vehicle state {s}, error code 0x{e:04x}")),
            };
            true
        }
        MOTION_STATE if d.len() >= 4 => {
            fb.measured = Some(Velocity {
                v: i16_at(0) as f64 / 1000.0,
                w: i16_at(2) as f64 / 1000.0,
            });
            true
        }
        ODOMETRY if d.len() >= 8 => {
            let left = i32::from_be_bytes([d[0], d[1], d[2], d[3]]);
            let right = i32::from_be_bytes([d[4], d[5], d[6], d[7]]);
            fb.wheel_odometry_m = Some((left as f64 / 1000.0, right as f64 / 1000.0));
            true
        }
        _ => false,
    }
}

/// The base behind a CAN transport. Re-sends the control-mode frame now and then, because a base
/// that was power-cycled or switched to RC falls back out of CAN mode.
pub struct AgilexBase<T: CanTransport> {
    can: T,
    sends: u64,
    feedback: Feedback,
}

/// Motion commands between two control-mode frames.
const MODE_REFRESH: u64 = 50;

impl<T: CanTransport> AgilexBase<T> {
    pub fn new(can: T) -> std::io::Result<AgilexBase<T>> {
        let mut base = AgilexBase {
            can,
            sends: 0,
            feedback: Feedback::default(),
        };
        base.can.send(&enable_can_control())?;
        Ok(base)
    }

    fn command(&mut self, v: Velocity) -> std::io::Result<()> {
        self.sends += 1;
        if self.sends.is_multiple_of(MODE_REFRESH) {
            self.can.send(&enable_can_control())?;
        }
        self.can.send(&motion_command(v))
    }
}

impl<T: CanTransport> BaseDriver for AgilexBase<T> {
    fn describe(&self) -> String {
        format!("agilex (CAN protocol v2) on {}", self.can.describe())
    }

    fn send(&mut self, _seq: u32, velocity: Velocity, _valid_ms: u16) -> std::io::Result<()> {
        self.command(velocity)
    }

    fn stop(&mut self, _seq: u32) -> std::io::Result<()> {
        self.command(Velocity::default())
    }

    fn poll_feedback(&mut self) -> std::io::Result<Feedback> {
        while let Some(f) = self.can.try_receive()? {
            decode_feedback(&f, &mut self.feedback);
        }
        Ok(self.feedback.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_commands_match_the_documented_encoding() {
        // 0.5 m/s = 500 mm/s = 0x01F4; -0.3 rad/s = -300 mrad/s = 0xFED4 (two's complement).
        let f = motion_command(Velocity { v: 0.5, w: -0.3 });
        assert_eq!(f.id, 0x111);
        assert_eq!(f.data(), &[0x01, 0xF4, 0xFE, 0xD4, 0, 0, 0, 0]);
        let stop = motion_command(Velocity::default());
        assert_eq!(stop.data(), &[0; 8]);
        // Out-of-range values saturate instead of wrapping into the opposite direction.
        let f = motion_command(Velocity { v: 40.0, w: -40.0 });
        assert_eq!(f.data()[..4], [0x7F, 0xFF, 0x80, 0x00]);
        let mode = enable_can_control();
        assert_eq!((mode.id, mode.data()), (0x421, &[0x01][..]));
    }

    #[test]
    fn feedback_frames_decode_to_state_motion_and_odometry() {
        let mut fb = Feedback::default();
        // Normal state, CAN mode, 25.6 V (256 = 0x0100), no error.
        assert!(decode_feedback(
            &CanFrame::new(SYSTEM_STATE, &[0, 1, 0x01, 0x00, 0, 0, 0, 0]),
            &mut fb
        ));
        assert_eq!(fb.fault, None);
        assert!((fb.battery_v.unwrap() - 25.6).abs() < 1e-9);
        decode_feedback(
            &CanFrame::new(SYSTEM_STATE, &[1, 1, 0x01, 0x00, 0, 0, 0, 0]),
            &mut fb,
        );
        assert_eq!(fb.fault.as_deref(), Some("emergency stop"));
        decode_feedback(
            &CanFrame::new(MOTION_STATE, &[0x01, 0xF4, 0xFE, 0xD4, 0, 0, 0, 0]),
            &mut fb,
        );
        assert_eq!(fb.measured, Some(Velocity { v: 0.5, w: -0.3 }));
        // Left 1.5 m, right -2 m.
        let (l, r) = (1500i32.to_be_bytes(), (-2000i32).to_be_bytes());
        decode_feedback(
            &CanFrame::new(ODOMETRY, &[l[0], l[1], l[2], l[3], r[0], r[1], r[2], r[3]]),
            &mut fb,
        );
        assert_eq!(fb.wheel_odometry_m, Some((1.5, -2.0)));
        assert!(!decode_feedback(&CanFrame::new(0x123, &[]), &mut fb));
    }
}
