//! Savitzky-Golay smoothing of a control sequence: a least-squares polynomial fit over a sliding
//! window, with the fit of the first/last window used at the ends (no padding artefacts).

use nalgebra::DMatrix;

/// Coefficients for every output position of a window: `coeffs[p][j]` weights sample `j` of the
/// window when evaluating the fitted polynomial at position `p` (the centre for interior points).
pub fn edge_coefficients(window: usize, order: usize) -> Vec<Vec<f32>> {
    let half = (window / 2) as f64;
    let a = DMatrix::from_fn(window, order + 1, |i, j| (i as f64 - half).powi(j as i32));
    let pinv = (a.transpose() * &a)
        .try_inverse()
        .expect("Vandermonde normal matrix of distinct points is invertible")
        * a.transpose();
    (0..window)
        .map(|p| {
            let t = p as f64 - half;
            (0..window)
                .map(|j| {
                    (0..=order)
                        .map(|d| t.powi(d as i32) * pinv[(d, j)])
                        .sum::<f64>() as f32
                })
                .collect()
        })
        .collect()
}

/// Smooths both channels of `seq` in place.
pub fn smooth(seq: &mut [[f32; 2]], coeffs: &[Vec<f32>]) {
    let w = coeffs.len();
    let n = seq.len();
    if n < w {
        return;
    }
    let half = w / 2;
    let src = seq.to_vec();
    for (i, out) in seq.iter_mut().enumerate() {
        // Interior points use the centred window; the ends evaluate the first/last fit.
        let (start, pos) = if i < half {
            (0, i)
        } else if i + half >= n {
            (n - w, i - (n - w))
        } else {
            (i - half, half)
        };
        for ch in 0..2 {
            out[ch] = (0..w).map(|j| coeffs[pos][j] * src[start + j][ch]).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomials_up_to_the_order_pass_unchanged() {
        let c = edge_coefficients(7, 2);
        let mut seq: Vec<[f32; 2]> = (0..20)
            .map(|i| {
                let t = i as f32;
                [0.5 + 0.1 * t - 0.01 * t * t, -0.2 * t]
            })
            .collect();
        let orig = seq.clone();
        smooth(&mut seq, &c);
        for (a, b) in seq.iter().zip(&orig) {
            assert!((a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4);
        }
        // And a zig-zag is flattened.
        let mut zz: Vec<[f32; 2]> = (0..20)
            .map(|i| [if i % 2 == 0 { 1.0 } else { -1.0 }, 0.0])
            .collect();
        smooth(&mut zz, &c);
        assert!(zz[10][0].abs() < 0.5);
    }
}
