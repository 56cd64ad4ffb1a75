//! The generic velocity set-point that the UDP and serial sinks send, so a microcontroller or a
//! vendor bridge can drive motors from PixelNav with a few lines of code. Two encodings:
//!
//! - text, one line: `cmd_vel <seq> <v m/s> <w rad/s> <valid_ms>\n` (stop: v = w = 0);
//! - binary, 20 bytes little-endian: `b"PNV1"`, seq u32, v f32, w f32, valid_ms u16, flags u16
//!   (bit 0: stop).
//!
//! `valid_ms` is how long the receiver may execute the set-point without a newer one, so the
//! receiver can run its own watchdog and stop even if the link dies.

use crate::Velocity;

pub const MAGIC: &[u8; 4] = b"PNV1";
pub const BINARY_LEN: usize = 20;
pub const FLAG_STOP: u16 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    Text,
    Binary,
}

/// One set-point as it travels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetPoint {
    pub seq: u32,
    pub velocity: Velocity,
    pub valid_ms: u16,
    pub stop: bool,
}

impl SetPoint {
    /// Drive at `velocity` for at most `valid_ms`.
    pub fn moving(seq: u32, velocity: Velocity, valid_ms: u16) -> SetPoint {
        SetPoint {
            seq,
            velocity,
            valid_ms,
            stop: false,
        }
    }

    /// Stop now (zero velocity, nothing to expire).
    pub fn stopped(seq: u32) -> SetPoint {
        SetPoint {
            seq,
            velocity: Velocity::default(),
            valid_ms: 0,
            stop: true,
        }
    }

    pub fn encode(&self, encoding: Encoding) -> Vec<u8> {
        match encoding {
            Encoding::Text => format!(
                "cmd_vel {} {:.4} {:.4} {}\n",
                self.seq, self.velocity.v, self.velocity.w, self.valid_ms
            )
            .into_bytes(),
            Encoding::Binary => {
                let mut b = Vec::with_capacity(BINARY_LEN);
                b.extend_from_slice(MAGIC);
                b.extend_from_slice(&self.seq.to_le_bytes());
                b.extend_from_slice(&(self.velocity.v as f32).to_le_bytes());
                b.extend_from_slice(&(self.velocity.w as f32).to_le_bytes());
                b.extend_from_slice(&self.valid_ms.to_le_bytes());
                let flags = if self.stop { FLAG_STOP } else { 0 };
                b.extend_from_slice(&flags.to_le_bytes());
                b
            }
        }
    }

    /// The inverse of [`SetPoint::encode`], for receivers written in Rust and for tests.
    pub fn decode(bytes: &[u8]) -> Result<SetPoint, WireError> {
        if bytes.starts_with(MAGIC) {
            if bytes.len() != BINARY_LEN {
                return Err(WireError::BinaryLength(bytes.len()));
            }
            let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
            let u16_at = |i: usize| u16::from_le_bytes(bytes[i..i + 2].try_into().unwrap());
            return Ok(SetPoint {
                seq: u32_at(4),
                velocity: Velocity {
                    v: f32::from_bits(u32_at(8)) as f64,
                    w: f32::from_bits(u32_at(12)) as f64,
                },
                valid_ms: u16_at(16),
                stop: u16_at(18) & FLAG_STOP != 0,
            });
        }
        let text = std::str::from_utf8(bytes).map_err(|_| WireError::NotUtf8)?;
        let f: Vec<&str> = text.split_whitespace().collect();
        if f.len() != 5 || f[0] != "cmd_vel" {
            return Err(WireError::NotASetPoint(text.to_string()));
        }
        let bad = |field: &'static str| WireError::NotANumber {
            field,
            text: text.to_string(),
        };
        let velocity = Velocity {
            v: f[2].parse().map_err(|_| bad("v"))?,
            w: f[3].parse().map_err(|_| bad("w"))?,
        };
        Ok(SetPoint {
            seq: f[1].parse().map_err(|_| bad("seq"))?,
            velocity,
            valid_ms: f[4].parse().map_err(|_| bad("valid_ms"))?,
            stop: velocity == Velocity::default(),
        })
    }
}

/// Why bytes are not a set-point.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("binary set-point has {0} bytes, expected {BINARY_LEN}")]
    BinaryLength(usize),
    #[error("set-point is not UTF-8")]
    NotUtf8,
    #[error("expected `cmd_vel <seq> <v> <w> <valid_ms>`, got {0:?}")]
    NotASetPoint(String),
    #[error("set-point field {field} is not a number in {text:?}")]
    NotANumber { field: &'static str, text: String },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_encodings_round_trip_and_have_the_documented_layout() {
        let p = SetPoint {
            seq: 7,
            velocity: Velocity { v: 0.25, w: -0.5 },
            valid_ms: 300,
            stop: false,
        };
        let text = p.encode(Encoding::Text);
        assert_eq!(text, b"cmd_vel 7 0.2500 -0.5000 300\n");
        assert_eq!(SetPoint::decode(&text).unwrap(), p);
        let bin = p.encode(Encoding::Binary);
        assert_eq!(bin.len(), BINARY_LEN);
        assert_eq!(&bin[..8], b"PNV1\x07\x00\x00\x00");
        assert_eq!(&bin[8..12], &0.25f32.to_le_bytes());
        assert_eq!(&bin[16..], &[0x2c, 0x01, 0, 0]);
        assert_eq!(SetPoint::decode(&bin).unwrap(), p);
        let stop = SetPoint {
            velocity: Velocity::default(),
            stop: true,
            ..p
        };
        assert!(SetPoint::decode(&stop.encode(Encoding::Text)).unwrap().stop);
        assert_eq!(stop.encode(Encoding::Binary)[18], 1);
        assert!(matches!(
            SetPoint::decode(b"cmd_vel 1 x 0 3"),
            Err(WireError::NotANumber { field: "v", .. })
        ));
        assert_eq!(
            SetPoint::decode(b"PNV1short"),
            Err(WireError::BinaryLength(9))
        );
    }
}
