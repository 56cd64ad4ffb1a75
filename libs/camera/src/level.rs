//! Not in the paper: the image a level camera with the same lens at the same place would take.
//!
//! A network trained on level pinhole images learns where the floor can be in the image: a
//! camera tilted 5 degrees down moves the horizon about 14 rows up (at 320x240, 90 degrees), and
//! such a network then misses the far floor (on Space 1 and 2's route views the shipped one fell
//! from IoU 0.96 to 0.80). A pure rotation needs no depth, so the level view is exact: each pixel
//! of the level camera looks along its ray, turned by the pitch, into the real one.
//! The level image keeps the camera's K, lens and size, so the horizon sits at row `cy` as in the
//! network's training images (a taller level image, showing the nearest floor the tilted camera
//! sees below the level one's bottom row, confused the shipped network: IoU 0.45). The lens
//! stays: undistorting stretched the barrel lens's compressed edges into blur the network called
//! obstacles (route views through the realistic camera: missed obstacle columns 2.3 % undistorted,
//! 0.7 % with the lens kept; through the lens alone the network scores as on a pinhole image,
//! IoU 0.962 vs 0.963). Results on the level image come back to every pixel of the real one by
//! the inverse map; those few bottom rows take a level row just above the level image's bottom
//! (`BOTTOM_MARGIN_ROWS`).

use crate::{GroundCamera, Intrinsics};

/// The tilted camera's bottom rows see floor below the level image: they take the level row this
/// many rows above its bottom one. The network's last rows are unreliable: a blob of "obstacle"
/// there, copied down every row below the level image, stopped the robot at Space 2's hall
/// entrance through the realistic camera. An obstacle whose foot is below the level image reaches
/// further up than this in it (10 cm tall at 0.6 m, camera 0.5 m high: 13 rows). Not at the
/// sides: walls stand in the level image's edge columns (a side margin missed them, the route
/// views' missed columns 2.3 -> 3.3 %).
const BOTTOM_MARGIN_ROWS: usize = 8;

/// Lookup tables between a camera's image and its level view (both at the camera's resolution).
#[derive(Debug, Clone)]
pub struct LevelView {
    /// The camera's image size.
    width: usize,
    height: usize,
    /// Per level pixel, where it samples the camera's image (pixel coordinates), or NaN where
    /// the camera does not look.
    sample_at: Vec<(f32, f32)>,
    /// Per camera pixel, the level pixel that sees it (row-major index).
    back: Vec<u32>,
}

impl LevelView {
    /// The tables for `camera` at its own resolution; `None` when the camera is already level
    /// (the view would be the image itself).
    pub fn new(camera: &GroundCamera) -> Option<LevelView> {
        if !LevelView::needed(camera) {
            return None;
        }
        let k = &camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let (sin, cos) = camera.pitch_sin_cos();
        // Where each camera pixel lies in the level image, clamped into it; below its bottom
        // (floor nearer than the level camera sees) a row a margin above its bottom one.
        let to_level = |u: f64, v: f64| -> (f64, f64) {
            let (x, y) = k.undistort_to_normalized(u, v);
            let (down, forward) = (y * cos + sin, cos - y * sin);
            let forward = forward.max(1e-6);
            k.distort_normalized(x / forward, down / forward)
        };
        let mut back = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let (lu, lv) = to_level(u as f64 + 0.5, v as f64 + 0.5);
                let lu = lu.clamp(0.0, w as f64 - 1.0) as usize;
                let lv = if lv >= h as f64 {
                    (h - 1).saturating_sub(BOTTOM_MARGIN_ROWS)
                } else {
                    lv.max(0.0) as usize
                };
                back.push((lv * w + lu) as u32);
            }
        }
        let mut sample_at = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let (x, y) = k.undistort_to_normalized(u as f64 + 0.5, v as f64 + 0.5);
                // The level ray (x, y, 1) seen by the tilted camera.
                let (ty, tz) = (y * cos - sin, cos + y * sin);
                sample_at.push(if tz <= 1e-6 {
                    (f32::NAN, f32::NAN)
                } else {
                    let (pu, pv) = k.distort_normalized(x / tz, ty / tz);
                    ((pu - 0.5) as f32, (pv - 0.5) as f32)
                });
            }
        }
        Some(LevelView {
            width: w,
            height: h,
            sample_at,
            back,
        })
    }

    /// Whether `camera`'s images differ from its level view (a tilted camera).
    pub fn needed(camera: &GroundCamera) -> bool {
        camera.pitch_deg != 0.0
    }

    /// The tables for `camera` seen at `width` x `height` (another resolution than its
    /// calibration's).
    pub fn at_resolution(camera: &GroundCamera, width: u32, height: u32) -> Option<LevelView> {
        let scaled = GroundCamera {
            intrinsics: Intrinsics::scaled(&camera.intrinsics, width, height),
            ..*camera
        };
        LevelView::new(&scaled)
    }

    /// The image size this view was made for (the level image's too).
    pub fn image_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The level image of an RGB8 image of the camera (bilinear; beyond the camera's edges its
    /// edge pixels go on; black only behind it).
    pub fn level_rgb(&self, rgb: &[u8], out: &mut Vec<u8>) {
        let (w, h) = (self.width, self.height);
        assert_eq!(rgb.len(), w * h * 3, "RGB8 buffer size");
        out.clear();
        out.resize(self.sample_at.len() * 3, 0);
        for (px, &(su, sv)) in out.chunks_exact_mut(3).zip(&self.sample_at) {
            if su.is_nan() || sv.is_nan() {
                continue;
            }
            // Outside the camera's view the edge pixel goes on (black bands read as obstacles).
            let (su, sv) = (su.clamp(0.0, (w - 1) as f32), sv.clamp(0.0, (h - 1) as f32));
            let (u0, v0) = (su.floor(), sv.floor());
            let (fu, fv) = (su - u0, sv - v0);
            let clamp = |a: f32, n: usize| (a.max(0.0) as usize).min(n - 1);
            let (ua, ub) = (clamp(u0, w), clamp(u0 + 1.0, w));
            let (va, vb) = (clamp(v0, h), clamp(v0 + 1.0, h));
            for (c, out) in px.iter_mut().enumerate() {
                let at = |u: usize, v: usize| rgb[(v * w + u) * 3 + c] as f32;
                let top = at(ua, va) * (1.0 - fu) + at(ub, va) * fu;
                let bottom = at(ua, vb) * (1.0 - fu) + at(ub, vb) * fu;
                *out = (top * (1.0 - fv) + bottom * fv).round() as u8;
            }
        }
    }

    /// Per pixel of the camera's image, the value of the level image's pixel that sees it.
    pub fn back<T: Copy>(&self, level: &[T]) -> Vec<T> {
        assert_eq!(level.len(), self.sample_at.len(), "level image size");
        self.back.iter().map(|&i| level[i as usize]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(pitch_deg: f64, distortion: [f64; 5]) -> GroundCamera {
        GroundCamera {
            intrinsics: Intrinsics {
                distortion,
                ..Intrinsics::from_hfov(320, 240, 90.0)
            },
            height_m: 0.5,
            forward_offset_m: 0.0,
            pitch_deg,
        }
    }

    #[test]
    fn a_level_camera_needs_no_view() {
        assert!(LevelView::new(&camera(0.0, [0.0; 5])).is_none());
        assert!(LevelView::new(&camera(5.0, [0.0; 5])).is_some());
        // The lens stays in the level view: a level camera's image is its level view.
        assert!(LevelView::new(&camera(0.0, [-0.08, 0.0, 0.0, 0.0, 0.0])).is_none());
    }

    #[test]
    fn a_ground_point_lands_where_the_level_camera_sees_it() {
        // The tilted, distorting camera sees a ground point at its pixel; the level view puts
        // the same point where a level camera with the same lens projects it.
        let lens = [-0.08, 0.012, 0.0, 0.0, 0.0];
        let tilted = camera(5.0, lens);
        let level = camera(0.0, lens);
        let view = LevelView::new(&tilted).unwrap();
        let (w, lh) = view.image_size();
        // Mark each level pixel with its own index, map back, read the index at the point.
        let index: Vec<u32> = (0..(w * lh) as u32).collect();
        let back = view.back(&index);
        for (x, y) in [(1.5, 0.0), (2.0, 0.4), (3.0, -1.0), (6.0, 0.5)] {
            let (u, v) = tilted.project(x, y).unwrap();
            let (lu, lv) = level.project(x, y).unwrap();
            let i = back[v as usize * 320 + u as usize] as usize;
            let (bu, bv) = ((i % w) as f64, (i / w) as f64);
            assert!(
                (bu - lu).abs() <= 1.5 && (bv - lv).abs() <= 1.5,
                "({x}, {y}): level ({lu:.1}, {lv:.1}), view ({bu}, {bv})"
            );
        }
        // The horizon of the level view is the level camera's row cy.
        assert!((level.horizon_row() - 120.0).abs() < 1e-9);
    }

    #[test]
    fn the_level_image_shows_what_the_camera_saw() {
        // A camera image whose colour encodes the ground point's distance: the level image
        // shows, at the level camera's pixel of a ground point, the colour of that distance.
        let lens = [-0.08, 0.012, 0.0, 0.0, 0.0];
        let tilted = camera(8.0, lens);
        let level = camera(0.0, lens);
        let view = LevelView::new(&tilted).unwrap();
        let mut rgb = vec![0u8; 320 * 240 * 3];
        for v in 0..240 {
            for u in 0..320 {
                if let Some((x, _)) = tilted.back_project(u as f64 + 0.5, v as f64 + 0.5) {
                    rgb[(v * 320 + u) * 3] = (x * 20.0).min(255.0) as u8;
                }
            }
        }
        let mut out = Vec::new();
        view.level_rgb(&rgb, &mut out);
        for x in [1.5f64, 2.5, 4.0] {
            let (lu, lv) = level.project(x, 0.3).unwrap();
            let got = out[(lv as usize * 320 + lu as usize) * 3] as f64 / 20.0;
            assert!((got - x).abs() < 0.15 * x, "{x} m shows {got:.2} m");
        }
    }
}
