//! The camera model of the paper (section 3.5): a pinhole camera rigidly mounted at height
//! `h_cam` above flat ground, image plane orthogonal to the ground.
//!
//! Frames: the robot frame R is ROS-style (x forward, y left, z up); the camera frame C is
//! OpenCV-style (x right, y down, z forward). A ground point (x, y) in R is (-y, h_cam, x) in C,
//! so with intrinsics K:
//!
//! ```text
//! P(x, y)   = ( fx * (-y / x) + cx,  fy * (h / x) + cy )
//! P^-1(u, v) = ( fy * h / (v - cy),  -(u - cx) * fy * h / (fx * (v - cy)) )
//! ```
//!
//! The paper prints `f_h` in the second component of P^-1; only `f_y` makes P^-1(P(p)) = p hold
//! (the tests check it), so that is what is implemented.
//!
//! Not in the paper: a camera tilted down by `pitch_deg` (a robot's camera usually looks slightly
//! at the floor). The level camera's point (X, Y, Z) is seen at (X, Y cos - Z sin, Z cos + Y sin)
//! by the tilted one; with pitch 0 both maps are the paper's.

use serde::{Deserialize, Serialize};

pub mod camera_info;
pub mod level;

/// A camera model or calibration file value that cannot be used: the field and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct CalibrationError {
    pub field: String,
    pub reason: String,
}

impl CalibrationError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> CalibrationError {
        CalibrationError {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Pinhole intrinsics plus OpenCV's plumb-bob distortion (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// A distortion-free camera with the given horizontal field of view, square pixels and the
    /// principal point at the image centre.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Intrinsics {
        let fx = width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            distortion: [0.0; 5],
        }
    }

    /// The same camera at another resolution (the principal point and focal lengths scale).
    pub fn scaled(&self, width: u32, height: u32) -> Intrinsics {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            distortion: self.distortion,
        }
    }

    pub fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|d| *d != 0.0)
    }

    /// Checks the values a camera model needs to be meaningful.
    pub fn check(&self) -> Result<(), CalibrationError> {
        if self.width == 0 || self.height == 0 {
            let size = format!("{}x{} is empty", self.width, self.height);
            return Err(CalibrationError::new("size", size));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                let reason = format!("{v} must be a positive number");
                return Err(CalibrationError::new(name, reason));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(CalibrationError::new(name, format!("{v} must be finite")));
            }
        }
        Ok(())
    }

    /// Normalised image coordinates -> distorted pixel.
    pub fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    /// Pixel -> undistorted normalised coordinates (fixed-point iteration, as OpenCV's
    /// undistortPoints does).
    pub fn undistort_to_normalized(&self, u: f64, v: f64) -> (f64, f64) {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        if !self.has_distortion() {
            return (xd, yd);
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        (x, y)
    }

    /// Pixel -> the pixel an ideal (distortion-free) camera with the same K would see.
    pub fn undistort_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let (x, y) = self.undistort_to_normalized(u, v);
        (self.fx * x + self.cx, self.fy * y + self.cy)
    }
}

/// The camera on the robot: intrinsics, height above the ground, and where it sits on the base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundCamera {
    pub intrinsics: Intrinsics,
    /// Height of the optical centre above the ground, metres (`h_cam`).
    pub height_m: f64,
    /// Forward offset of the optical centre from the base's rotation centre, metres.
    #[serde(default)]
    pub forward_offset_m: f64,
    /// Downward tilt of the optical axis from the horizontal, degrees (0: the paper's camera,
    /// image plane orthogonal to the ground).
    #[serde(default)]
    pub pitch_deg: f64,
}

/// Ground points closer than this (in front of the camera) have no usable projection.
pub const MIN_DEPTH_M: f64 = 1e-3;

impl GroundCamera {
    /// (sin, cos) of the downward tilt.
    pub fn pitch_sin_cos(&self) -> (f64, f64) {
        self.pitch_deg.to_radians().sin_cos()
    }

    /// A ground point in the robot frame -> its normalised coordinates (x right, y down) on the
    /// ideal image plane, and its depth along the optical axis.
    fn in_camera(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (sin, cos) = self.pitch_sin_cos();
        let (level_y, level_z) = (self.height_m, x - self.forward_offset_m);
        let depth = level_z * cos + level_y * sin;
        (-y / depth, (level_y * cos - level_z * sin) / depth, depth)
    }

    /// P: a ground point in the robot frame -> its pixel (with distortion applied). `None` for
    /// points at or behind the image plane.
    pub fn project(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (xn, yn, depth) = self.in_camera(x, y);
        if depth < MIN_DEPTH_M || x - self.forward_offset_m < MIN_DEPTH_M {
            return None;
        }
        Some(self.intrinsics.distort_normalized(xn, yn))
    }

    /// The paper's P as its planner uses it: the ideal camera (no distortion), the depth clamped
    /// to at least `min_depth_m` so that points under and behind the camera stay finite, the
    /// pixel clamped to the image.
    pub fn project_clamped(&self, x: f64, y: f64, min_depth_m: f64) -> (f64, f64) {
        let k = &self.intrinsics;
        let (xn, yn, _) = self.in_camera(x.max(self.forward_offset_m + min_depth_m), y);
        (
            (k.fx * xn + k.cx).clamp(0.0, k.width as f64),
            (k.fy * yn + k.cy).clamp(0.0, k.height as f64),
        )
    }

    /// P^-1 (inverse perspective mapping): a pixel known to show the ground -> the ground point
    /// in the robot frame. `None` for pixels on or above the horizon.
    pub fn back_project(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let (xn, yn) = self.intrinsics.undistort_to_normalized(u, v);
        // The pixel's ray (xn, yn, 1) in the level camera's frame.
        let (sin, cos) = self.pitch_sin_cos();
        let (down, forward) = (yn * cos + sin, cos - yn * sin);
        if down <= 1e-9 || forward <= 0.0 {
            return None;
        }
        let t = self.height_m / down;
        Some((forward * t + self.forward_offset_m, -xn * t))
    }

    /// The image row of the horizon (ground points infinitely far away), for a camera without
    /// distortion.
    pub fn horizon_row(&self) -> f64 {
        let (sin, cos) = self.pitch_sin_cos();
        self.intrinsics.cy - self.intrinsics.fy * sin / cos
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(distortion: [f64; 5]) -> GroundCamera {
        let mut k = Intrinsics::from_hfov(320, 240, 90.0);
        k.fy = 150.0; // fx != fy catches the paper's f_h typo
        k.distortion = distortion;
        GroundCamera {
            intrinsics: k,
            height_m: 0.55,
            forward_offset_m: 0.1,
            pitch_deg: 0.0,
        }
    }

    #[test]
    fn inverse_perspective_mapping_inverts_projection() {
        let mut checked = 0;
        for (d, pitch_deg) in [
            ([0.0; 5], 0.0),
            ([-0.2, 0.05, 0.001, -0.002, 0.0], 0.0),
            ([0.0; 5], 8.0),
            ([-0.2, 0.05, 0.001, -0.002, 0.0], 5.0),
        ] {
            let cam = GroundCamera {
                pitch_deg,
                ..camera(d)
            };
            for x in [0.8, 1.5, 3.0, 7.0] {
                for y in [-2.0, -0.5, 0.0, 0.7, 2.5] {
                    let (u, v) = cam.project(x, y).unwrap();
                    let k = cam.intrinsics;
                    if u < 0.0 || v < 0.0 || u >= k.width as f64 || v >= k.height as f64 {
                        continue; // the distortion polynomial is only meaningful in the image
                    }
                    let (bx, by) = cam.back_project(u, v).unwrap();
                    assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6, "{x},{y}");
                    checked += 1;
                }
            }
        }
        assert!(checked >= 40, "only {checked} points fell inside the image");
    }

    #[test]
    fn projection_matches_the_papers_formula() {
        let cam = GroundCamera {
            forward_offset_m: 0.0,
            ..camera([0.0; 5])
        };
        let k = cam.intrinsics;
        let (u, v) = cam.project(2.0, 0.5).unwrap();
        assert!((u - (k.fx * (-0.5 / 2.0) + k.cx)).abs() < 1e-12);
        assert!((v - (k.fy * (0.55 / 2.0) + k.cy)).abs() < 1e-12);
        // A point straight ahead lands on the centre column, below the horizon.
        let (u, v) = cam.project(3.0, 0.0).unwrap();
        assert!((u - k.cx).abs() < 1e-12 && v > k.cy);
        // A point to the left (y > 0) lands left of centre.
        assert!(cam.project(3.0, 1.0).unwrap().0 < k.cx);
    }

    #[test]
    fn a_camera_tilted_down_sees_the_horizon_higher_and_the_ground_nearer_the_bottom() {
        let level = camera([0.0; 5]);
        let tilted = GroundCamera {
            pitch_deg: 10.0,
            ..level
        };
        let k = level.intrinsics;
        assert!((tilted.horizon_row() - (k.cy - k.fy * 10f64.to_radians().tan())).abs() < 1e-9);
        // A far point straight ahead lies just under the horizon; under the tilted camera's
        // optical axis lies the ground where that axis meets it.
        let (_, v) = tilted.project(1000.0, 0.0).unwrap();
        assert!((v - tilted.horizon_row()).abs() < 0.2, "{v}");
        let ahead = 0.55 / 10f64.to_radians().tan() + 0.1;
        let (u, v) = tilted.project(ahead, 0.0).unwrap();
        assert!(
            (u - k.cx).abs() < 1e-9 && (v - k.cy).abs() < 1e-9,
            "{u},{v}"
        );
        assert!(
            tilted
                .back_project(k.cx, tilted.horizon_row() - 1.0)
                .is_none()
        );
        // The planner's clamped P is the paper's for the level camera.
        let (u, v) = level.project_clamped(2.1, 0.5, 0.01);
        assert!((u - (k.fx * (-0.5 / 2.0) + k.cx)).abs() < 1e-9);
        assert!((v - (k.fy * (0.55 / 2.0) + k.cy)).abs() < 1e-9);
        assert_eq!(level.project_clamped(-3.0, 0.0, 0.01).1, k.height as f64);
    }

    #[test]
    fn points_behind_or_above_the_horizon_have_no_mapping() {
        let cam = camera([0.0; 5]);
        assert!(cam.project(0.05, 0.0).is_none());
        assert!(cam.back_project(160.0, 120.0).is_none());
        assert!(cam.back_project(160.0, 60.0).is_none());
    }

    #[test]
    fn scaling_keeps_rays() {
        let k = Intrinsics::from_hfov(640, 480, 90.0);
        let s = k.scaled(320, 240);
        let a = k.undistort_to_normalized(100.0, 400.0);
        let b = s.undistort_to_normalized(50.0, 200.0);
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
    }
}
