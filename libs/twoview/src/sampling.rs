//! What every RANSAC of this crate shares: a seeded random source that draws distinct indices,
//! and the adaptive number of iterations for an observed inlier ratio.

/// xorshift64: deterministic for a seed, cheap, good enough to draw samples.
pub(crate) struct Sampler(u64);

impl Sampler {
    pub(crate) fn new(seed: u64) -> Sampler {
        Sampler(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    fn below(&mut self, m: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % m as u64) as usize
    }

    /// Fills `out` with distinct indices below `n` (`n >= out.len()`).
    pub(crate) fn distinct(&mut self, n: usize, out: &mut [usize]) {
        let mut filled = 0;
        while filled < out.len() {
            let c = self.below(n);
            if !out[..filled].contains(&c) {
                out[filled] = c;
                filled += 1;
            }
        }
    }
}

/// Iterations needed to draw, with `confidence`, one sample of `sample_size` inliers when a
/// fraction `w` of the matches are inliers; `None` when any number would do (w = 1) or none can.
pub(crate) fn iterations_needed(w: f64, sample_size: i32, confidence: f64) -> Option<f64> {
    let denom = (1.0 - w.powi(sample_size)).max(1e-12).ln();
    (denom < 0.0).then(|| ((1.0 - confidence).ln() / denom).ceil())
}
