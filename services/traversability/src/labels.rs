//! Footprint labels from a teach run (not in the paper; Wild Visual Navigation's supervision):
//! in each taught frame, the ground the robot went on to drive over is traversable. The path of
//! the next `horizon_m`, swept by the robot's width, is projected into the frame with the
//! camera's calibration, height and pitch. It stops where the path leaves the view or has turned
//! by more than `max_turn_deg` (past a corner the driven floor is likely hidden behind the wall).
//! What was never driven over is unknown, not an obstacle: see `learn` for what is done with it.

use pixelnav_camera::GroundCamera;
use pixelnav_geometry::plane::{Vec2, point_segment_distance, wrap_angle};
use pixelnav_geometry::pose::Pose;
use serde::{Deserialize, Serialize};

/// How far ahead, and how wide, the driven ground is taken as traversable.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootprintLabels {
    /// Path length labelled in each frame, metres, from where the path comes into view.
    pub horizon_m: f64,
    /// Skip this much path right in front of the robot, metres (it is under the image's bottom
    /// edge anyway with most mounts; 0 keeps all).
    pub skip_m: f64,
    /// Stop once the heading has turned this far from the frame's, degrees.
    pub max_turn_deg: f64,
    /// A cell is a positive when at least this fraction of its samples lies on the footprint.
    pub min_cover: f64,
}

impl Default for FootprintLabels {
    fn default() -> Self {
        FootprintLabels {
            horizon_m: 6.0,
            skip_m: 0.0,
            max_turn_deg: 60.0,
            min_cover: 0.75,
        }
    }
}

/// Samples per cell side when measuring how much of a cell the footprint covers.
const SAMPLES: usize = 4;

impl FootprintLabels {
    /// The path (in the frame of `poses[i]`) that frame `i` sees driven: from pose `i` on, until
    /// the horizon, a turn beyond the limit, or a point that leaves the view.
    pub fn visible_path(&self, camera: &GroundCamera, poses: &[Pose], i: usize) -> Vec<Vec2> {
        let origin = poses[i];
        let (w, h) = (
            camera.intrinsics.width as f64,
            camera.intrinsics.height as f64,
        );
        let mut path = vec![Vec2::new(0.0, 0.0)];
        let mut length = 0.0;
        let mut seen = false;
        for pair in poses[i..].windows(2) {
            // Counted from where the ground comes into view: a camera high up (a car's) sees
            // none of the first metres.
            if seen {
                length += pair[1].position().minus(pair[0].position()).norm();
            }
            if length > self.horizon_m
                || wrap_angle(pair[1].theta - origin.theta).abs() > self.max_turn_deg.to_radians()
            {
                break;
            }
            let local = origin.to_local(pair[1].position());
            match camera.project(local.x, local.y) {
                Some((u, v)) if (0.0..w).contains(&u) && v < h => seen = true,
                // Below the image (under the camera) is still ahead; sideways or behind is out.
                Some((u, _)) if (0.0..w).contains(&u) && !seen => {}
                _ if !seen && local.x <= camera.forward_offset_m => {}
                _ => break,
            }
            path.push(local);
        }
        path
    }

    /// Per cell of a `cols x rows` grid over the image: 1 where the driven footprint (the path
    /// swept by `width_m`) covers at least `min_cover` of the cell, else 0.
    pub fn cells(
        &self,
        camera: &GroundCamera,
        poses: &[Pose],
        i: usize,
        width_m: f64,
        (cols, rows): (usize, usize),
    ) -> Vec<u8> {
        let path = self.visible_path(camera, poses, i);
        let mut out = vec![0u8; cols * rows];
        if path.len() < 2 {
            return out;
        }
        let (cw, ch) = (
            camera.intrinsics.width as f64 / cols as f64,
            camera.intrinsics.height as f64 / rows as f64,
        );
        let half = width_m / 2.0;
        let on_footprint = |p: Vec2| {
            path.windows(2).enumerate().any(|(k, s)| {
                // The first metres of the path are skipped by their distance from the start.
                (k > 0 || p.norm() >= self.skip_m) && point_segment_distance(p, s[0], s[1]) <= half
            })
        };
        for r in 0..rows {
            for c in 0..cols {
                let mut hits = 0;
                for sy in 0..SAMPLES {
                    for sx in 0..SAMPLES {
                        let u = (c as f64 + (sx as f64 + 0.5) / SAMPLES as f64) * cw;
                        let v = (r as f64 + (sy as f64 + 0.5) / SAMPLES as f64) * ch;
                        if let Some((x, y)) = camera.back_project(u, v) {
                            hits += on_footprint(Vec2::new(x, y)) as usize;
                        }
                    }
                }
                out[r * cols + c] =
                    (hits as f64 >= self.min_cover * (SAMPLES * SAMPLES) as f64) as u8;
            }
        }
        out
    }
}

/// Per cell: 1 where the whole cell lies above the horizon (sky, walls and ceiling for a robot on
/// flat ground), the negatives of the head's training.
pub fn above_horizon_cells(
    camera: &GroundCamera,
    (cols, rows): (usize, usize),
    margin_px: f64,
) -> Vec<u8> {
    let horizon = camera.horizon_row() - margin_px;
    let ch = camera.intrinsics.height as f64 / rows as f64;
    (0..rows * cols)
        .map(|k| (((k / cols) + 1) as f64 * ch <= horizon) as u8)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_camera::Intrinsics;

    fn camera() -> GroundCamera {
        GroundCamera {
            intrinsics: Intrinsics::from_hfov(320, 240, 90.0),
            height_m: 0.5,
            forward_offset_m: 0.0,
            pitch_deg: 0.0,
        }
    }

    fn straight(n: usize, step: f64) -> Vec<Pose> {
        (0..n)
            .map(|k| Pose::new(k as f64 * step, 0.0, 0.0))
            .collect()
    }

    #[test]
    fn a_straight_drive_labels_a_band_below_the_horizon_in_the_middle() {
        let cam = camera();
        let poses = straight(80, 0.1);
        let cells = FootprintLabels::default().cells(&cam, &poses, 0, 0.6, (40, 30));
        let at = |c: usize, r: usize| cells[r * 40 + c];
        // Bottom rows, image centre: driven; far left and right columns: not.
        assert_eq!(at(19, 29), 1);
        assert_eq!(at(20, 25), 1);
        assert_eq!(at(0, 29), 0);
        assert_eq!(at(39, 29), 0);
        // Nothing at or above the horizon (row 15 of 30 is at the image centre).
        assert!((0..16 * 40).all(|k| cells[k] == 0));
        // The band narrows with distance: fewer cells near the horizon than at the bottom.
        let row = |r: usize| (0..40).filter(|c| at(*c, r) == 1).count();
        assert!(row(29) > row(18), "{} vs {}", row(29), row(18));
        // The ground shows from 0.67 m on: 6.67 m ahead at 0.5 m height is 12 px under the
        // horizon at fy 160, so rows above stay 0.
        assert_eq!(row(16), 0);
    }

    #[test]
    fn the_path_stops_at_a_sharp_turn_and_where_it_leaves_the_view() {
        let cam = camera();
        // 1 m straight, then a quarter turn to the left and 2 m sideways.
        let mut poses = straight(11, 0.1);
        for k in 1..=20 {
            poses.push(Pose::new(1.0, k as f64 * 0.1, std::f64::consts::FRAC_PI_2));
        }
        let labels = FootprintLabels::default();
        let path = labels.visible_path(&cam, &poses, 0);
        assert!(path.iter().all(|p| p.y.abs() < 1e-9), "stops at the turn");
        let keep_turning = FootprintLabels {
            max_turn_deg: 180.0,
            ..labels
        };
        // The sideways part is out of the 90-degree view beyond y = x: it stops there.
        let path = keep_turning.visible_path(&cam, &poses, 0);
        assert!(path.iter().all(|p| p.y <= p.x + 0.11), "{path:?}");
        assert!(path.len() > 11);
    }

    #[test]
    fn the_sky_band_is_above_the_horizon_for_a_tilted_camera_too() {
        let mut cam = camera();
        let level = above_horizon_cells(&cam, (40, 30), 0.0);
        assert_eq!(level.iter().filter(|c| **c == 1).count(), 15 * 40);
        cam.pitch_deg = 10.0;
        let tilted = above_horizon_cells(&cam, (40, 30), 0.0);
        assert!(tilted.iter().filter(|c| **c == 1).count() < 15 * 40);
    }
}
