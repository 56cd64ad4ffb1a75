//! The floor seen in a traversability mask: ground points of pixels and the mask's obstacle
//! edges, for an ideal camera at a known height.
//!
//! The controller has its own copy of this projection (which also honours the camera's
//! `forward_offset_m`, this one does not); the shared geometry library is to replace both, and
//! this module is the one place to swap here.

use pixelnav_camera::Intrinsics;

/// A traversability mask (1 = traversable) and the camera it was seen with, at its resolution.
#[derive(Debug, Clone, Copy)]
pub struct FloorView<'a> {
    pub mask: &'a [u8],
    pub width: usize,
    pub height: usize,
    pub k: &'a Intrinsics,
    pub camera_height_m: f64,
}

/// The ground point (forward, left) of an ideal-camera pixel below the horizon.
pub fn ground(k: &Intrinsics, h: f64, p: (f64, f64)) -> Option<(f64, f64)> {
    let dv = p.1 - k.cy;
    if dv <= 1e-9 {
        return None;
    }
    let x = k.fy * h / dv;
    Some((x, -(p.0 - k.cx) * x / k.fx))
}

/// Ground points of the obstacle edges of a mask: non-traversable pixels next to traversable
/// ones, away from the image border (where the image ends, not the floor).
pub fn obstacle_edges(view: &FloorView) -> Vec<(f64, f64)> {
    let FloorView {
        mask,
        width: w,
        height: h,
        k,
        camera_height_m,
    } = *view;
    let mut out = Vec::new();
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            if mask[y * w + x] != 0 {
                continue;
            }
            let near =
                mask[y * w + x - 1] != 0 || mask[y * w + x + 1] != 0 || mask[(y + 1) * w + x] != 0;
            if near && let Some(g) = ground(k, camera_height_m, (x as f64 + 0.5, y as f64 + 1.0)) {
                out.push(g);
            }
        }
    }
    out
}

/// Ground depth of the image row `v` for a camera `h` metres above the floor (infinite at and
/// above the horizon).
pub fn row_depth(k: &Intrinsics, h: f64, v: f64) -> f64 {
    if v <= k.cy {
        f64::INFINITY
    } else {
        k.fy * h / (v - k.cy)
    }
}
