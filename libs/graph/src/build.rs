//! Edges by the paper's criteria, in near-linear time with a uniform grid of cell rho * mu.

use pixelnav_config::{FieldError, check};
use pixelnav_geometry::wrap_angle;
use serde::{Deserialize, Serialize};

/// The `[graph]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BuildParams {
    /// rho of the Euclidean criterion (in units of mu).
    pub rho: f64,
    /// phi_max of the angular criterion, degrees.
    pub phi_max_deg: f64,
    /// Keep every n-th image (1 = all).
    pub downsample: usize,
    pub plane: crate::tum::GroundPlane,
    /// Also join consecutive nodes of a run even where the criteria fail (a sharp turn): the
    /// robot drove from one to the next, so the taught route stays one path. Not in the paper.
    pub connect_consecutive: bool,
}

impl Default for BuildParams {
    fn default() -> Self {
        // The paper gives no values; these connect each node to its few neighbours along the
        // route and across nearby passes in the same direction.
        BuildParams {
            rho: 3.0,
            phi_max_deg: 45.0,
            downsample: 5,
            plane: crate::tum::GroundPlane::Xz,
            connect_consecutive: true,
        }
    }
}

impl BuildParams {
    /// Values a graph cannot be built with, named by their key in `[graph]`.
    pub fn validate(&self) -> Result<(), FieldError> {
        pixelnav_config::check_positive(&[("graph.rho", self.rho)])?;
        check(
            self.phi_max_deg > 0.0 && self.phi_max_deg <= 180.0,
            "graph.phi_max_deg",
            format!("must be in (0, 180], got {}", self.phi_max_deg),
        )?;
        check(
            self.downsample > 0,
            "graph.downsample",
            "must be at least 1",
        )
    }
}

impl pixelnav_config::Section for BuildParams {
    const NAME: &'static str = "graph";

    fn validate(&self) -> Result<(), FieldError> {
        BuildParams::validate(self)
    }
}

/// The angular criterion's angle difference, wrapped: [`pixelnav_geometry::wrap_angle`] (this
/// name stays for `bench graph`'s import).
pub use pixelnav_geometry::wrap_angle as wrap;

/// phi[i] = atan2(z[i+1] - z[i]); a zero step keeps the previous direction, the last node takes
/// the one before it.
pub fn node_directions(z: &[[f64; 2]]) -> Vec<f64> {
    let n = z.len();
    let mut phi = vec![0.0; n];
    let mut last = None;
    for i in 0..n.saturating_sub(1) {
        let (dx, dy) = (z[i + 1][0] - z[i][0], z[i + 1][1] - z[i][1]);
        if dx != 0.0 || dy != 0.0 {
            last = Some(dy.atan2(dx));
        }
        phi[i] = last.unwrap_or(0.0);
    }
    // Leading zero steps take the first real direction.
    let first = (0..n.saturating_sub(1)).find(|i| {
        let (dx, dy) = (z[i + 1][0] - z[*i][0], z[i + 1][1] - z[*i][1]);
        dx != 0.0 || dy != 0.0
    });
    if let Some(f) = first {
        let d = phi[f];
        for p in phi.iter_mut().take(f) {
            *p = d;
        }
    }
    if n >= 2 {
        phi[n - 1] = phi[n - 2];
    }
    phi
}

/// mu: the mean of the non-zero distances between consecutive poses (None if all are zero).
pub fn mean_step(z: &[[f64; 2]]) -> Option<f64> {
    let steps: Vec<f64> = z
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .filter(|d| *d > 0.0)
        .collect();
    (!steps.is_empty()).then(|| steps.iter().sum::<f64>() / steps.len() as f64)
}

/// All pairs (i < j) meeting both criteria, with their distance, for poses `z` in units where
/// the threshold is `radius` (rho * mu).
pub fn build_edges(z: &[[f64; 2]], phi: &[f64], radius: f64, phi_max: f64) -> Vec<(u32, u32, f64)> {
    use std::collections::HashMap;
    let cell = radius.max(1e-12);
    let key = |p: &[f64; 2]| ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::with_capacity(z.len());
    for (i, p) in z.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i as u32);
    }
    let r2 = radius * radius;
    let mut edges = Vec::new();
    for (i, p) in z.iter().enumerate() {
        let (cx, cy) = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(bucket) = grid.get(&(cx + dx, cy + dy)) else {
                    continue;
                };
                for &j in bucket {
                    let j = j as usize;
                    if j <= i {
                        continue;
                    }
                    let d2 = (z[j][0] - p[0]).powi(2) + (z[j][1] - p[1]).powi(2);
                    if d2 < r2 && wrap_angle(phi[i] - phi[j]).abs() < phi_max {
                        edges.push((i as u32, j as u32, d2.sqrt()));
                    }
                }
            }
        }
    }
    edges.sort_unstable_by_key(|e| (e.0, e.1));
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mu_excludes_zero_steps() {
        let z = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [3.0, 0.0]];
        assert_eq!(mean_step(&z), Some(1.5));
        assert_eq!(mean_step(&[[1.0, 1.0], [1.0, 1.0]]), None);
    }

    #[test]
    fn directions_survive_zero_steps() {
        let z = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0]];
        let phi = node_directions(&z);
        assert_eq!(phi[0], 0.0);
        assert_eq!(phi[1], 0.0);
        assert!((phi[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            (phi[3] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "zero step keeps direction"
        );
        assert!((phi[4] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn both_criteria_exactly_as_written_with_wrap_around() {
        // Three nodes close together: i and j head nearly the same way across the +-pi seam
        // (179 and -179 degrees: 2 degrees apart), k heads 60 degrees off.
        let z = [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [5.0, 5.0]];
        let phi = [
            179f64.to_radians(),
            (-179f64).to_radians(),
            119f64.to_radians(),
            179f64.to_radians(),
        ];
        let e = build_edges(&z, &phi, 1.0, 45f64.to_radians());
        let pairs: Vec<(u32, u32)> = e.iter().map(|e| (e.0, e.1)).collect();
        // (0,1): 0.5 apart, 2 degrees: edge. (0,2): 60 degrees: no. (1,2): 0.71 apart, 62 deg: no.
        // 3 is far from all.
        assert_eq!(pairs, vec![(0, 1)]);
        // Strictly less than: a pair at exactly the radius is not joined.
        let e = build_edges(&[[0.0, 0.0], [1.0, 0.0]], &[0.0, 0.0], 1.0, 1.0);
        assert!(e.is_empty());
    }

    #[test]
    fn grid_search_equals_brute_force() {
        let mut s = 99u64;
        let mut r = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 10_000) as f64 / 10_000.0
        };
        let z: Vec<[f64; 2]> = (0..500).map(|_| [r() * 20.0, r() * 20.0]).collect();
        let phi: Vec<f64> = (0..500)
            .map(|_| (r() - 0.5) * std::f64::consts::TAU)
            .collect();
        let fast = build_edges(&z, &phi, 1.3, 0.7);
        let mut brute = Vec::new();
        for i in 0..z.len() {
            for j in i + 1..z.len() {
                let d = ((z[i][0] - z[j][0]).powi(2) + (z[i][1] - z[j][1]).powi(2)).sqrt();
                if d < 1.3 && wrap_angle(phi[i] - phi[j]).abs() < 0.7 {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        let fast: Vec<(u32, u32)> = fast.iter().map(|e| (e.0, e.1)).collect();
        assert_eq!(fast, brute);
    }
}
