//! Appearance changes between teaching and repeating (the paper evaluates 12-24 h later):
//! global brightness, colour temperature and sensor noise.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Appearance {
    /// Multiplies every channel (1 = as taught).
    pub brightness: f64,
    /// Colour temperature shift, kelvin relative to the teach run: negative is warmer (redder),
    /// positive cooler (bluer).
    pub temperature_shift_k: f64,
    /// Standard deviation of additive Gaussian sensor noise, in 8-bit levels.
    pub noise_sigma: f64,
}

impl Default for Appearance {
    fn default() -> Self {
        Appearance {
            brightness: 1.0,
            temperature_shift_k: 0.0,
            noise_sigma: 0.0,
        }
    }
}

impl Appearance {
    pub fn is_identity(&self) -> bool {
        *self == Appearance::default()
    }

    /// Per-channel gains of the colour temperature shift (a linear fit of the blackbody locus
    /// around 5000 K, good to a few percent over +-2000 K).
    fn gains(&self) -> [f64; 3] {
        let t = self.temperature_shift_k / 1000.0;
        [
            (1.0 - 0.09 * t) * self.brightness,
            (1.0 - 0.01 * t) * self.brightness,
            (1.0 + 0.11 * t) * self.brightness,
        ]
    }

    /// Applies the change in place; `seed` makes the noise of a frame reproducible.
    pub fn apply(&self, rgb: &mut [u8], seed: u64) {
        if self.is_identity() {
            return;
        }
        let g = self.gains();
        let mut rng = SplitMix64(seed ^ 0xA5A5_5A5A_1234_5678);
        for px in rgb.chunks_exact_mut(3) {
            for c in 0..3 {
                let mut v = px[c] as f64 * g[c];
                if self.noise_sigma > 0.0 {
                    v += self.noise_sigma * rng.gaussian();
                }
                px[c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// A small deterministic generator for noise that must be reproducible per frame.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brightness_temperature_and_noise() {
        let mut img = vec![100u8; 3 * 1000];
        Appearance {
            brightness: 1.2,
            ..Appearance::default()
        }
        .apply(&mut img, 1);
        assert!(img.iter().all(|v| *v == 120));

        let mut img = vec![100u8; 3 * 1000];
        Appearance {
            temperature_shift_k: -1500.0,
            ..Appearance::default()
        }
        .apply(&mut img, 1);
        assert!(img[0] > img[2], "warmer light is redder");

        let mut a = vec![100u8; 3 * 10000];
        let mut b = a.clone();
        let noisy = Appearance {
            noise_sigma: 5.0,
            ..Appearance::default()
        };
        noisy.apply(&mut a, 7);
        noisy.apply(&mut b, 7);
        assert_eq!(a, b, "same seed, same noise");
        let var = a.iter().map(|v| (*v as f64 - 100.0).powi(2)).sum::<f64>() / a.len() as f64;
        assert!((var.sqrt() - 5.0).abs() < 0.3, "sigma {}", var.sqrt());
    }
}
