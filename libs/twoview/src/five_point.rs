//! The minimal solver for the essential matrix: five matches of calibrated rays give up to ten
//! essential matrices (Nistér, PAMI 2004; the Gröbner-basis formulation of Stewénius, Engels and
//! Nistér, ISPRS 2006), what OpenCV's findEssentialMat samples. RANSAC needs an all-inlier
//! sample; at 40 % inliers one of five comes about 15 times as often as one of eight, which is
//! what decides wide, hand-held baselines where the matcher returns many outliers.
//!
//! The steps: the five epipolar constraints leave E in a four-dimensional null space,
//! `E = x X + y Y + z Z + W`; det(E) = 0 and the trace constraint `2 E E^T E - tr(E E^T) E = 0`
//! are ten cubics in (x, y, z); eliminating their ten cubic monomials expresses them in the ten
//! monomials of degree <= 2, and the action matrix of multiplication by x on those has the
//! solutions' x as its eigenvalues.

use nalgebra::linalg::Schur;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Monomials x^i y^j z^k of degree <= 3, the ten cubics first, then the basis of degree <= 2
/// in the order the action matrix uses.
const MONOMIALS: [(u8, u8, u8); 20] = [
    (3, 0, 0),
    (2, 1, 0),
    (2, 0, 1),
    (1, 2, 0),
    (1, 1, 1),
    (1, 0, 2),
    (0, 3, 0),
    (0, 2, 1),
    (0, 1, 2),
    (0, 0, 3),
    // The basis: x^2, xy, xz, y^2, yz, z^2, x, y, z, 1.
    (2, 0, 0),
    (1, 1, 0),
    (1, 0, 1),
    (0, 2, 0),
    (0, 1, 1),
    (0, 0, 2),
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (0, 0, 0),
];
const CUBICS: usize = 10;
/// Basis positions (within the basis) of x, y, z and 1.
const B_X: usize = 6;
const B_Y: usize = 7;
const B_Z: usize = 8;
const B_ONE: usize = 9;

/// A polynomial of degree <= 3 in (x, y, z), coefficients in [`MONOMIALS`] order.
type Poly = [f64; 20];

/// `PRODUCT[i][j]`: the monomial of `MONOMIALS[i] * MONOMIALS[j]`, or `NONE` beyond degree 3.
const NONE: u8 = u8::MAX;
const PRODUCT: [[u8; 20]; 20] = {
    let mut table = [[NONE; 20]; 20];
    let mut i = 0;
    while i < 20 {
        let mut j = 0;
        while j < 20 {
            let (p, q) = (MONOMIALS[i], MONOMIALS[j]);
            let m = (p.0 + q.0, p.1 + q.1, p.2 + q.2);
            let mut k = 0;
            while k < 20 {
                let n = MONOMIALS[k];
                if n.0 == m.0 && n.1 == m.1 && n.2 == m.2 {
                    table[i][j] = k as u8;
                }
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    table
};

/// The product of two polynomials whose product has degree <= 3 (linear x linear, quadratic x
/// linear): terms beyond the third degree would mean a wrong use and are not kept. `b` is
/// linear (its terms sit in the last four places), which keeps this a few dozen products.
fn mul(a: &Poly, b: &Poly) -> Poly {
    let mut out = [0.0; 20];
    for (i, &ca) in a.iter().enumerate() {
        if ca == 0.0 {
            continue;
        }
        for (j, &cb) in b.iter().enumerate().skip(CUBICS + B_X) {
            let k = PRODUCT[i][j];
            if k != NONE {
                out[k as usize] += ca * cb;
            }
        }
    }
    out
}

fn add(a: &Poly, b: &Poly, scale_b: f64) -> Poly {
    let mut out = *a;
    out.iter_mut().zip(b).for_each(|(o, v)| *o += scale_b * v);
    out
}

/// Up to ten essential matrices (unit Frobenius norm) with `x2[i]^T E x1[i] = 0` for the five
/// matches, rays on the normalised image plane.
pub fn five_point(x1: &[Vector3<f64>; 5], x2: &[Vector3<f64>; 5]) -> Vec<Matrix3<f64>> {
    // Each match is one row of the linear system in E's nine entries (row-major).
    let mut a = SMatrix::<f64, 5, 9>::zeros();
    for (r, (p, q)) in x1.iter().zip(x2).enumerate() {
        for i in 0..3 {
            for j in 0..3 {
                a[(r, 3 * i + j)] = q[i] * p[j];
            }
        }
    }
    let Some(basis) = null_space(&a) else {
        return Vec::new();
    };

    // E's entries as linear polynomials: x X + y Y + z Z + W.
    let e: [[Poly; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let mut p = [0.0; 20];
            p[CUBICS + B_X] = basis[0][(i, j)];
            p[CUBICS + B_Y] = basis[1][(i, j)];
            p[CUBICS + B_Z] = basis[2][(i, j)];
            p[CUBICS + B_ONE] = basis[3][(i, j)];
            p
        })
    });

    let mut m = SMatrix::<f64, 10, 20>::zeros();
    // det(E) = 0.
    let minor = |r1: usize, c1: usize, r2: usize, c2: usize| {
        add(
            &mul(&e[r1][c1], &e[r2][c2]),
            &mul(&e[r1][c2], &e[r2][c1]),
            -1.0,
        )
    };
    let det = [
        mul(&minor(1, 1, 2, 2), &e[0][0]),
        mul(&minor(1, 0, 2, 2), &e[0][1]),
        mul(&minor(1, 0, 2, 1), &e[0][2]),
    ];
    let det = add(&add(&det[0], &det[1], -1.0), &det[2], 1.0);
    m.row_mut(0).copy_from_slice(&det);
    // 2 E E^T E - tr(E E^T) E = 0.
    let eet: [[Poly; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            (0..3).fold([0.0; 20], |acc, k| add(&acc, &mul(&e[i][k], &e[j][k]), 1.0))
        })
    });
    let trace = add(&add(&eet[0][0], &eet[1][1], 1.0), &eet[2][2], 1.0);
    for (r, (i, j)) in (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).enumerate() {
        let prod = (0..3).fold([0.0; 20], |acc, k| {
            add(&acc, &mul(&eet[i][k], &e[k][j]), 1.0)
        });
        let row = add(&add(&[0.0; 20], &prod, 2.0), &mul(&trace, &e[i][j]), -1.0);
        m.row_mut(1 + r).copy_from_slice(&row);
    }

    // Eliminate the cubic monomials: cubics = -B basis.
    let cubic: SMatrix<f64, 10, 10> = m.fixed_columns::<10>(0).into_owned();
    let rest: SMatrix<f64, 10, 10> = m.fixed_columns::<10>(CUBICS).into_owned();
    let Some(b) = cubic.lu().solve(&rest) else {
        return Vec::new();
    };
    // Multiplication by x on the basis: x * (x^2, xy, xz, y^2, yz, z^2) are the first six cubics
    // (x^3, x^2 y, x^2 z, x y^2, x y z, x z^2); x * (x, y, z, 1) = (x^2, xy, xz, x).
    let mut action = SMatrix::<f64, 10, 10>::zeros();
    for r in 0..6 {
        action.set_row(r, &(-b.row(r)));
    }
    action[(6, 0)] = 1.0;
    action[(7, 1)] = 1.0;
    action[(8, 2)] = 1.0;
    action[(9, B_X)] = 1.0;

    if !action.iter().all(|v| v.is_finite()) {
        return Vec::new();
    }
    // Capped, as LAPACK caps its QR iterations (30 per row): nalgebra's plain eigenvalue call
    // iterates without a bound, and a sample that does not converge must not stall the stage.
    let Some(schur) = Schur::try_new(action, f64::EPSILON, 30 * 10) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for lambda in schur.complex_eigenvalues().iter() {
        if lambda.im.abs() > 1e-8 * (1.0 + lambda.re.abs()) {
            continue;
        }
        let x = lambda.re;
        if let Some((y, z)) = y_z_of(&action, x) {
            let e = basis[0] * x + basis[1] * y + basis[2] * z + basis[3];
            let n = e.norm();
            if n > 1e-12 && n.is_finite() {
                out.push(e / n);
            }
        }
    }
    out
}

/// Four orthonormal matrices spanning the null space of the 5 x 9 system. Orthonormal, not
/// the cheaper Gauss-Jordan basis with fixed free entries: E = x X + y Y + z Z + W fixes W's
/// coefficient at 1, and a robot's planar motion has E[2][2] = 0 (forward motion more zeros),
/// which an axis-aligned W could never represent.
fn null_space(a: &SMatrix<f64, 5, 9>) -> Option<[Matrix3<f64>; 4]> {
    let mut square = SMatrix::<f64, 9, 9>::zeros();
    square.fixed_rows_mut::<5>(0).copy_from(a);
    let v_t = square.svd(false, true).v_t?;
    // nalgebra sorts singular values in decreasing order: the last four rows.
    Some(std::array::from_fn(|k| {
        Matrix3::from_fn(|i, j| v_t[(5 + k, 3 * i + j)])
    }))
}

/// (y, z) of the solution with x = `x`: the eigenvector of `action` for that eigenvalue holds the
/// basis monomials at the solution, (.., x, y, z, 1). Found by inverse iteration (two solves
/// with the eigenvalue, shifted off exact singularity), cheaper here than an SVD of A - x I.
fn y_z_of(action: &SMatrix<f64, 10, 10>, x: f64) -> Option<(f64, f64)> {
    let shift = x + 1e-10 * (1.0 + x.abs());
    let lu = (action - SMatrix::<f64, 10, 10>::identity() * shift).lu();
    let mut v = SVector::<f64, 10>::from_element(1.0);
    for _ in 0..2 {
        v = lu.solve(&v)?;
        let n = v.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        v /= n;
    }
    let one = v[B_ONE];
    if one.abs() < 1e-12 {
        return None;
    }
    let (y, z) = (v[B_Y] / one, v[B_Z] / one);
    (y.is_finite() && z.is_finite()).then_some((y, z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::essential::{rotation_from_yaw, skew};

    /// Five points seen from two cameras `x2 = R x1 + t`, as rays on the image plane, noise-free
    /// and for any rotation (essential.rs's `scene_with` gives pixels, with noise, for a yaw).
    fn scene(
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        seed: u64,
    ) -> ([Vector3<f64>; 5], [Vector3<f64>; 5]) {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut x1 = [Vector3::zeros(); 5];
        let mut x2 = [Vector3::zeros(); 5];
        for k in 0..5 {
            let p = Vector3::new(next() * 2.0, next() * 1.5, 4.0 + 2.0 * next());
            let q = r * p + t;
            x1[k] = p / p.z;
            x2[k] = q / q.z;
        }
        (x1, x2)
    }

    #[test]
    fn the_true_essential_matrix_is_among_the_solutions() {
        for (k, (yaw_deg, t)) in [
            (-25.0, Vector3::new(0.9, 0.05, 0.3)),
            (5.0, Vector3::new(-0.1, 0.0, 1.0)),
            (30.0, Vector3::new(0.4, -0.2, -0.6)),
            (0.5, Vector3::new(0.02, 0.01, 0.2)),
            // A robot's planar motion, E[2][2] = 0 (no tilt below).
            (-15.0, Vector3::new(0.3, 0.0, -1.0)),
            (0.0, Vector3::new(0.0, 0.0, -1.0)),
        ]
        .into_iter()
        .enumerate()
        {
            let tilt = match t.y == 0.0 {
                true => Matrix3::identity(),
                false => Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.999, -0.0447, 0.0, 0.0447, 0.999),
            };
            let r = rotation_from_yaw(f64::to_radians(yaw_deg)) * tilt;
            let truth = skew(&t) * r;
            let truth = truth / truth.norm();
            let (x1, x2) = scene(&r, &t, 11 + k as u64);
            let solutions = five_point(&x1, &x2);
            assert!(!solutions.is_empty() && solutions.len() <= 10);
            let best = solutions
                .iter()
                .map(|e| (e - truth).norm().min((e + truth).norm()))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-4, "yaw {yaw_deg}: nearest solution {best:e} away");
            for e in &solutions {
                for (p, q) in x1.iter().zip(&x2) {
                    assert!((q.transpose() * e * p)[0].abs() < 1e-8);
                }
            }
        }
    }
}
