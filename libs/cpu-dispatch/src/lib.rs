//! Run-time CPU dispatch for hot kernels (the MPPI rollouts, the localizer's descriptor scores).
//!
//! Kernels are written as plain Rust that LLVM vectorises; compiled once per vector unit and
//! picked by `is_x86_feature_detected!`, one binary runs at full width on every x86-64 and on
//! other architectures falls back to the plain build. The vectoriser is fragile: after changing
//! a kernel, check the wide registers (zmm/ymm) in `perf annotate` of its benchmark.

/// Defines `fn name(args)` that runs `implementation(args)` compiled for AVX-512 (F and BW: byte
/// and word lanes, which integer kernels need; without BW the localizer's i8 scores ran 4x
/// slower than on AVX2) or AVX2 when
/// the CPU has them (checked at run time, so one binary serves every x86-64), plain otherwise.
/// `implementation` should be `#[inline(always)]` so each copy is vectorised for its unit.
#[macro_export]
macro_rules! multiversion {
    ($(#[$meta:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $implementation:ident) => {
        $(#[$meta])*
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512bw")]
                unsafe fn avx512($($arg: $ty),*) {
                    $implementation($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) {
                    $implementation($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                {
                    // SAFETY: the CPU supports AVX-512F and BW, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $implementation($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    fn sum_impl(xs: &[f32], out: &mut f32) {
        *out = xs.iter().sum();
    }

    multiversion! {
        /// A dispatched kernel gives what the plain one gives.
        fn sum(xs: &[f32], out: &mut f32) => sum_impl
    }

    #[test]
    fn every_version_computes_the_same() {
        let xs: Vec<f32> = (0..1000).map(|i| i as f32 * 0.5).collect();
        let (mut a, mut b) = (0.0, 0.0);
        sum(&xs, &mut a);
        sum_impl(&xs, &mut b);
        assert_eq!(a, b);
        assert_eq!(a, 249_750.0);
    }
}
