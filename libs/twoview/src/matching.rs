//! Matching two sets of L2-normalised descriptors: mutual nearest neighbours with Lowe's ratio
//! test (the CPU default; LightGlue is the optional GPU-class matcher).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchConfig {
    /// Keep a match when best distance < ratio * second-best distance (1 disables the test).
    pub ratio: f32,
    /// Keep a match when its cosine similarity is at least this.
    pub min_similarity: f32,
}

impl Default for MatchConfig {
    fn default() -> Self {
        MatchConfig {
            ratio: 0.9,
            min_similarity: 0.5,
        }
    }
}

/// A match: index in A, index in B, cosine similarity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub a: usize,
    pub b: usize,
    pub similarity: f32,
}

/// Mutual nearest neighbours between `a` (na x dim) and `b` (nb x dim).
pub fn mutual_nearest(a: &[f32], b: &[f32], dim: usize, cfg: &MatchConfig) -> Vec<Match> {
    mutual_best(a, b, dim, cfg, |_, _| true)
}

/// Mutual best matches between `a` and `b` among the pairs `(i, j)` that `allowed` admits, with
/// Lowe's ratio against a row's second-best admitted candidate (a lone candidate passes it): the
/// whole matrix for [`mutual_nearest`], a band around the pose for guided matching.
pub(crate) fn mutual_best(
    a: &[f32],
    b: &[f32],
    dim: usize,
    cfg: &MatchConfig,
    allowed: impl Fn(usize, usize) -> bool,
) -> Vec<Match> {
    let (na, nb) = (a.len() / dim, b.len() / dim);
    if na == 0 || nb == 0 {
        return Vec::new();
    }
    // One pass over the similarity matrix, never stored: each row's best and second best, and
    // each column's best so far (ties go to the later row, as before).
    const NONE: usize = usize::MAX;
    let mut col_best = vec![(f32::MIN, NONE); nb];
    let mut rows = Vec::with_capacity(na);
    for i in 0..na {
        let da = &a[i * dim..(i + 1) * dim];
        let (mut best, mut second, mut bj) = (f32::MIN, f32::MIN, NONE);
        for (j, col) in col_best.iter_mut().enumerate() {
            if !allowed(i, j) {
                continue;
            }
            let s = dot(da, &b[j * dim..(j + 1) * dim]);
            if s > best {
                second = best;
                best = s;
                bj = j;
            } else if s > second {
                second = s;
            }
            if s >= col.0 {
                *col = (s, i);
            }
        }
        rows.push((best, second, bj));
    }
    let mut out = Vec::new();
    for (i, &(best, second, bj)) in rows.iter().enumerate() {
        if bj == NONE || col_best[bj].1 != i || best < cfg.min_similarity {
            continue;
        }
        // On unit vectors, distance^2 = 2 - 2 similarity.
        let d1 = (2.0 - 2.0 * best).max(0.0).sqrt();
        let d2 = (2.0 - 2.0 * second).max(0.0).sqrt();
        if second > f32::MIN && d1 >= cfg.ratio * d2 {
            continue;
        }
        out.push(Match {
            a: i,
            b: bj,
            similarity: best,
        });
    }
    out
}

/// A dot product in eight independent sums, which the compiler turns into vector instructions
/// (one running sum must be added in order, and stays scalar).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0f32; 8];
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutual_nearest_neighbours_find_the_permutation() {
        let dim = 4;
        let a = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        // b is a permuted and slightly perturbed copy of a, plus a distractor.
        let n = |v: [f32; 4]| {
            let s = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.map(|x| x / s)
        };
        let mut b = Vec::new();
        for v in [
            n([0.0, 0.1, 1.0, 0.0]),
            n([1.0, 0.1, 0.0, 0.0]),
            n([0.0, 0.0, 0.0, 1.0]),
            n([0.1, 1.0, 0.0, 0.0]),
        ] {
            b.extend_from_slice(&v);
        }
        let m = mutual_nearest(&a, &b, dim, &MatchConfig::default());
        let pairs: Vec<(usize, usize)> = m.iter().map(|m| (m.a, m.b)).collect();
        assert_eq!(pairs, vec![(0, 1), (1, 3), (2, 0)]);
    }
}
