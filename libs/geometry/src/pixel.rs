//! Image coordinates.

/// A point in the image, pixels: `u` to the right, `v` down, (0, 0) the top-left corner of the
/// top-left pixel (so that pixel's centre is (0.5, 0.5)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pixel {
    pub u: f64,
    pub v: f64,
}

impl Pixel {
    pub const fn new(u: f64, v: f64) -> Pixel {
        Pixel { u, v }
    }

    /// The centre of the pixel in column `x`, row `y`.
    pub fn centre(x: usize, y: usize) -> Pixel {
        Pixel::new(x as f64 + 0.5, y as f64 + 0.5)
    }

    /// The same point in an image scaled by (sx, sy) (pixel corners stay aligned).
    pub fn scaled(self, sx: f64, sy: f64) -> Pixel {
        Pixel::new(self.u * sx, self.v * sy)
    }
}

impl From<(f64, f64)> for Pixel {
    fn from((u, v): (f64, f64)) -> Pixel {
        Pixel::new(u, v)
    }
}

impl From<Pixel> for (f64, f64) {
    fn from(p: Pixel) -> (f64, f64) {
        (p.u, p.v)
    }
}
