//! TUM trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw`; `#` starts a
//! comment. DPVO and most visual odometries write this.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::GraphError;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TumPose {
    pub t: f64,
    pub position: [f64; 3],
    /// qx, qy, qz, qw
    pub orientation: [f64; 4],
}

/// Which plane of the trajectory is the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GroundPlane {
    /// Camera convention (x right, y down, z forward), as DPVO writes: ground = (z, -x).
    #[default]
    Xz,
    /// Robot convention (x forward, y left, z up): ground = (x, y).
    Xy,
}

impl GroundPlane {
    /// The 2-D ground position (forward, left) of a 3-D position.
    pub fn project(self, p: [f64; 3]) -> [f64; 2] {
        match self {
            GroundPlane::Xz => [p[2], -p[0]],
            GroundPlane::Xy => [p[0], p[1]],
        }
    }
}

pub fn read(path: &Path) -> Result<Vec<TumPose>, GraphError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| GraphError::new(path, format!("cannot read: {e}")))?;
    parse(path, &text)
}

pub fn parse(path: &Path, text: &str) -> Result<Vec<TumPose>, GraphError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|f| f.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| GraphError::new(path, format!("line {}: not a number ({e})", i + 1)))?;
        if v.len() != 8 {
            return Err(GraphError::new(
                path,
                format!(
                    "line {}: {} fields, a TUM pose has 8 (t tx ty tz qx qy qz qw)",
                    i + 1,
                    v.len()
                ),
            ));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(GraphError::new(
                path,
                format!("line {}: non-finite value", i + 1),
            ));
        }
        out.push(TumPose {
            t: v[0],
            position: [v[1], v[2], v[3]],
            orientation: [v[4], v[5], v[6], v[7]],
        });
    }
    if out.is_empty() {
        return Err(GraphError::new(path, "no poses"));
    }
    Ok(out)
}

impl GroundPlane {
    /// The heading on the ground (counter-clockwise from the ground's forward axis) of a pose
    /// whose camera (`Xz`: optical axis z) or body (`Xy`: x) looks along the orientation
    /// `[qx, qy, qz, qw]`.
    pub fn heading(self, q: [f64; 4]) -> f64 {
        let [x, y, z, w] = q;
        match self {
            // The rotated z axis, (forward, left) = (z, -x).
            GroundPlane::Xz => {
                let (fx, fz) = (2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y));
                (-fx).atan2(fz)
            }
            GroundPlane::Xy => {
                let (fx, fy) = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z));
                fy.atan2(fx)
            }
        }
    }
}

/// A ground-plane pose: x forward, y left (metres), heading theta (radians, counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarPose {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// One TUM line in the camera convention a visual odometry such as DPVO uses (x right, y down,
/// z forward): ground motion (x, y) becomes (tx, tz) = (-y, x) times `scale`, and yaw about the
/// robot's z (up) is a rotation about the camera's -y.
pub fn camera_convention_line(p: &PlanarPose, scale: f64) -> String {
    let half = -p.theta / 2.0;
    format!(
        "{:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}\n",
        p.t,
        -p.y * scale,
        0.0,
        p.x * scale,
        0.0,
        half.sin(),
        0.0,
        half.cos()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headings_read_back_what_the_camera_convention_writes() {
        for theta in [0.0, 0.4, -1.2, 2.9] {
            let line = camera_convention_line(
                &PlanarPose {
                    t: 0.0,
                    x: 1.0,
                    y: 2.0,
                    theta,
                },
                1.0,
            );
            let p = parse(Path::new("t.tum"), &line).unwrap()[0];
            let h = GroundPlane::Xz.heading(p.orientation);
            assert!((h - theta).abs() < 1e-6, "{h} vs {theta}");
            let half = theta / 2.0;
            let q = [0.0, 0.0, half.sin(), half.cos()];
            assert!((GroundPlane::Xy.heading(q) - theta).abs() < 1e-9);
        }
    }

    #[test]
    fn parses_and_reports_bad_lines() {
        let p = Path::new("t.tum");
        let ok = parse(p, "# header\n0.0 1 2 3 0 0 0 1\n\n0.1 4 5 6 0 0 0 1\n").unwrap();
        assert_eq!(ok.len(), 2);
        assert_eq!(GroundPlane::Xz.project(ok[1].position), [6.0, -4.0]);
        let e = parse(p, "0.0 1 2 3 0 0 0 1\n0.1 1 2 x 0 0 0 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.tum") && e.contains("line 2"), "{e}");
        let e = parse(p, "0.0 1 2 3\n").unwrap_err().to_string();
        assert!(e.contains("8"), "{e}");
    }
}
