//! The floor seen in a traversability mask, through the one camera model of the geometry library
//! (P^-1 with the camera's height, forward offset and distortion): every ground point is measured
//! from the base's rotation centre, as the controller's are, so the ray clearance and the
//! controller's collision radius (both the robot's `clearance_m`) share one reference point.

use pixelnav_camera::{GroundCamera, Intrinsics};
use pixelnav_geometry::{Pixel, ground};

/// A traversability mask (1 = traversable) and the camera it was seen with, at its resolution.
#[derive(Debug, Clone, Copy)]
pub struct FloorView<'a> {
    pub mask: &'a [u8],
    pub width: usize,
    pub height: usize,
    /// The robot's camera with its intrinsics scaled to the mask.
    pub camera: GroundCamera,
}

impl<'a> FloorView<'a> {
    /// `mask` (`width x height`) seen by `camera` (at any resolution: scaled to the mask's).
    pub fn new(
        mask: &'a [u8],
        width: usize,
        height: usize,
        camera: &GroundCamera,
    ) -> FloorView<'a> {
        FloorView {
            mask,
            width,
            height,
            camera: GroundCamera {
                intrinsics: camera.intrinsics.scaled(width as u32, height as u32),
                ..*camera
            },
        }
    }

    /// The intrinsics at the mask's resolution.
    pub fn k(&self) -> &Intrinsics {
        &self.camera.intrinsics
    }

    /// The ground point (forward, left) of a pixel below the horizon.
    pub fn ground(&self, p: (f64, f64)) -> Option<(f64, f64)> {
        ground::ground_point(&self.camera, Pixel::from(p)).map(|g| (g.x, g.y))
    }

    /// Ground points of the mask's obstacle edges.
    pub fn obstacle_edges(&self) -> Vec<(f64, f64)> {
        ground::obstacle_edges(self.mask, self.width, self.height, &self.camera)
            .into_iter()
            .map(|g| (g.x, g.y))
            .collect()
    }

    /// How far ahead of the base the floor at image row `v` lies (infinite at and above the
    /// horizon).
    pub fn row_depth(&self, v: f64) -> f64 {
        ground::row_depth(&self.camera, v)
    }
}
