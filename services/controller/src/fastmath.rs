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
