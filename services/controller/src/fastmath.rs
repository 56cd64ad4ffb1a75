//! Branch-free approximations that the compiler can vectorise across rollouts: the MPPI inner
//! loop must not call libm.

/// Natural logarithm for x in (0, inf), relative error below 2e-7 over [1e-30, 1].
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    // Mantissa in [1, 2), then shifted to [sqrt(0.5), sqrt(2)) for a symmetric series.
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    let m = if big { m * 0.5 } else { m };
    let e = if big { e + 1 } else { e } as f32;
    // ln(m) = 2 atanh(t), t = (m - 1) / (m + 1), |t| < 0.1716.
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let series =
        t * (2.0 + t2 * (0.666_666_7 + t2 * (0.4 + t2 * (0.285_714_3 + t2 * 0.222_222_2))));
    series + e * std::f32::consts::LN_2
}

/// exp(-x) for x >= 0 (an MPPI weight), relative error below 1e-6 * (1 + x) (the rounding of
/// x itself in f32); 0 from x = 64 ln 2 (about 44, exp(-x) = 5e-20) on, and for NaN. Weights that
/// small change no f32 sum next to the best sample's 1, and as denormals, multiplied by the noise,
/// they made the update ten times slower.
#[inline(always)]
pub fn exp_neg(x: f32) -> f32 {
    // exp(-x) = 2^-m = 2^-n * exp(-f ln 2), n = floor(m), f in [0, 1).
    // fmin first: it maps NaN to the cut-off.
    let m = fmax(fmin(x * std::f32::consts::LOG2_E, 64.0), 0.0);
    let n = to_index(m, 64.0);
    let g = (m - n as f32) * std::f32::consts::LN_2;
    let p = 1.0
        - g * (1.0
            - g * (0.5
                - g * (0.166_666_67
                    - g * (0.041_666_668
                        - g * (0.008_333_334
                            - g * (0.001_388_889 - g * (0.000_198_412_7 - g * 2.480_158_7e-5)))))));
    if m < 64.0 {
        p * f32::from_bits((127 - n) << 23)
    } else {
        0.0
    }
}

/// sin and cos for x in [-pi, pi], absolute error below 3e-6.
#[inline(always)]
pub fn sin_cos(x: f32) -> (f32, f32) {
    // Reduce to [-pi/2, pi/2] with sin(pi - x) = sin x, cos(pi - x) = -cos x.
    let half_pi = std::f32::consts::FRAC_PI_2;
    let pi = std::f32::consts::PI;
    let (y, sign) = if x > half_pi {
        (pi - x, -1.0)
    } else if x < -half_pi {
        (-pi - x, -1.0)
    } else {
        (x, 1.0)
    };
    let y2 = y * y;
    let s = y
        * (1.0
            + y2 * (-0.166_666_67
                + y2 * (0.008_333_333
                    + y2 * (-0.000_198_412_7 + y2 * (2.755_73e-6 - y2 * 2.505_2e-8)))));
    let c = 1.0
        + y2 * (-0.5
            + y2 * (0.041_666_66 + y2 * (-0.001_388_883 + y2 * (2.480_2e-5 - y2 * 2.6e-7))));
    (s, c * sign)
}

/// sin and cos of a small angle (|x| <= 0.6): the per-step heading change.
#[inline(always)]
pub fn sin_cos_small(x: f32) -> (f32, f32) {
    let x2 = x * x;
    let s = x * (1.0 + x2 * (-0.166_666_67 + x2 * (0.008_333_333 - x2 * 0.000_198_412_7)));
    let c = 1.0 + x2 * (-0.5 + x2 * (0.041_666_668 + x2 * (-0.001_388_889 + x2 * 2.480_2e-5)));
    (s, c)
}

/// max without NaN handling (one instruction); f32::max's NaN rule costs a compare and blend.
#[inline(always)]
pub fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// min without NaN handling.
#[inline(always)]
pub fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `x` limited to [lo, hi] (lo <= hi), without NaN handling or bound checks.
#[inline(always)]
pub fn fclamp(x: f32, lo: f32, hi: f32) -> f32 {
    fmin(fmax(x, lo), hi)
}

/// `x` clamped to [0, max] and truncated to an index (max < 2^31). Rust's saturating `as` casts
/// check for NaN and range per lane and kept the grid lookup scalar; after this clamp neither
/// can happen (fclamp maps NaN to 0), so the plain conversion instruction is enough.
#[inline(always)]
pub fn to_index(x: f32, max: f32) -> u32 {
    debug_assert!(max < 2_147_483_648.0);
    let c = fclamp(x, 0.0, max);
    // SAFETY: c is finite and in [0, max] with max < 2^31: fclamp returns lo or hi for NaN
    // (both comparisons are false), so the value fits an i32 exactly as to_int_unchecked needs.
    (unsafe { c.to_int_unchecked::<i32>() }) as u32
}

/// One step of a 32-bit xorshift generator per lane.
#[inline(always)]
pub fn xorshift32(s: &mut u32) -> u32 {
    let mut x = *s;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *s = x;
    x
}

/// A uniform in (0, 1] from the top 23 bits.
#[inline(always)]
pub fn unit_open0(r: u32) -> f32 {
    f32::from_bits((r >> 9) | 0x3f80_0000) - 0.999_999_94
}

/// Two independent standard normals from two uniform draws (Box-Muller).
#[inline(always)]
pub fn gaussian_pair(r1: u32, r2: u32) -> (f32, f32) {
    let u1 = unit_open0(r1);
    let a = (unit_open0(r2) - 0.5) * std::f32::consts::TAU;
    let radius = (-2.0 * ln(u1)).sqrt();
    let (s, c) = sin_cos(a);
    (radius * c, radius * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approximations_match_libm() {
        for i in 1..10_000 {
            let x = i as f32 / 10_000.0;
            assert!(
                (ln(x) - x.ln()).abs() < 2e-6 * x.ln().abs().max(1.0),
                "ln {x}"
            );
            let a = (x - 0.5) * std::f32::consts::TAU;
            let (s, c) = sin_cos(a);
            assert!(
                (s - a.sin()).abs() < 3e-6 && (c - a.cos()).abs() < 3e-6,
                "sincos {a}"
            );
            let b = (x - 0.5) * 1.2;
            let (s, c) = sin_cos_small(b);
            assert!(
                (s - b.sin()).abs() < 1e-6 && (c - b.cos()).abs() < 1e-6,
                "small {b}"
            );
        }
        assert!((ln(1e-30) - 1e-30f32.ln()).abs() < 1e-4);
        for i in 0..44_000 {
            let x = i as f32 / 1000.0;
            let want = (-x as f64).exp();
            assert!(
                ((exp_neg(x) as f64 - want) / want).abs() < 1e-6 * (1.0 + x as f64),
                "exp_neg {x}: {} vs {want}",
                exp_neg(x)
            );
        }
        assert!(exp_neg(44.4) == 0.0 && exp_neg(1e6) == 0.0 && exp_neg(f32::NAN) == 0.0);
    }

    #[test]
    fn gaussian_pairs_have_unit_moments() {
        let mut s = 12345u32;
        let (mut m, mut v, mut c) = (0.0f64, 0.0f64, 0.0f64);
        let n = 200_000;
        for _ in 0..n {
            let (a, b) = gaussian_pair(xorshift32(&mut s), xorshift32(&mut s));
            m += a as f64;
            v += (a as f64).powi(2);
            c += (a * b) as f64;
        }
        let n = n as f64;
        assert!((m / n).abs() < 0.01 && (v / n - 1.0).abs() < 0.02 && (c / n).abs() < 0.01);
    }
}
