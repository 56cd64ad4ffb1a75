//! Pictures for people: an RGB canvas with the few primitives PixelNav's plots and overlays need,
//! PNG output written atomically, and image input with errors that name the file.

mod font;

use std::path::Path;

pub type Colour = [u8; 3];

pub const WHITE: Colour = [255, 255, 255];
pub const BLACK: Colour = [0, 0, 0];
pub const GREEN: Colour = [40, 200, 60];
pub const RED: Colour = [230, 40, 40];
pub const BLUE: Colour = [40, 90, 230];
pub const YELLOW: Colour = [250, 210, 30];
pub const ORANGE: Colour = [250, 140, 20];
pub const GREY: Colour = [128, 128, 128];
pub const MAGENTA: Colour = [220, 40, 200];
pub const CYAN: Colour = [30, 200, 220];

/// An image that could not be read or written, with its file: the files library's error.
pub use pixelnav_files::FileError as ImageError;

/// An RGB8 image, row-major, no padding.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width: u32, height: u32, fill: Colour) -> Canvas {
        let mut rgb = Vec::with_capacity(width as usize * height as usize * 3);
        for _ in 0..width as usize * height as usize {
            rgb.extend_from_slice(&fill);
        }
        Canvas { width, height, rgb }
    }

    pub fn from_rgb(width: u32, height: u32, rgb: Vec<u8>) -> Canvas {
        assert_eq!(
            rgb.len(),
            width as usize * height as usize * 3,
            "RGB8 buffer size"
        );
        Canvas { width, height, rgb }
    }

    /// A grey-scale mask (0/1 or 0/255) as a black-and-white image.
    pub fn from_mask(width: u32, height: u32, mask: &[u8]) -> Canvas {
        let rgb = mask
            .iter()
            .flat_map(|m| {
                let v = if *m > 0 { 255 } else { 0 };
                [v, v, v]
            })
            .collect();
        Canvas::from_rgb(width, height, rgb)
    }

    /// Reads any PNG or JPEG (grey or colour) as RGB8.
    pub fn load(path: impl AsRef<Path>) -> Result<Canvas, ImageError> {
        let path = path.as_ref();
        let img = image::ImageReader::open(path)
            .map_err(|e| ImageError {
                path: path.into(),
                reason: format!("cannot open: {e}"),
            })?
            .with_guessed_format()
            .map_err(|e| ImageError {
                path: path.into(),
                reason: format!("cannot read: {e}"),
            })?
            .decode()
            .map_err(|e| ImageError {
                path: path.into(),
                reason: format!("not a readable image: {e}"),
            })?
            .to_rgb8();
        let (w, h) = img.dimensions();
        if w == 0 || h == 0 {
            return Err(ImageError {
                path: path.into(),
                reason: "the image is empty".into(),
            });
        }
        Ok(Canvas::from_rgb(w, h, img.into_raw()))
    }

    /// Writes a PNG through a temporary file and a rename: readers never see half a picture.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<(), ImageError> {
        let path = path.as_ref();
        let err = |reason: String| ImageError {
            path: path.into(),
            reason,
        };
        let png = encode_png(&self.rgb, self.width, self.height)
            .map_err(|e| err(format!("cannot encode: {e}")))?;
        pixelnav_files::write_atomically(path, &png).map_err(|e| ImageError {
            path: e.path,
            reason: e.reason,
        })
    }

    /// Nearest-neighbour resize.
    pub fn resized(&self, width: u32, height: u32) -> Canvas {
        let mut out = Canvas::new(width, height, BLACK);
        for y in 0..height {
            let sy = (y as u64 * self.height as u64 / height as u64) as u32;
            for x in 0..width {
                let sx = (x as u64 * self.width as u64 / width as u64) as u32;
                out.set(x as i64, y as i64, self.get(sx, sy));
            }
        }
        out
    }

    pub fn get(&self, x: u32, y: u32) -> Colour {
        let o = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[o], self.rgb[o + 1], self.rgb[o + 2]]
    }

    pub fn set(&mut self, x: i64, y: i64, c: Colour) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let o = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[o..o + 3].copy_from_slice(&c);
        }
    }

    pub fn blend(&mut self, x: i64, y: i64, c: Colour, alpha: f32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let o = (y as usize * self.width as usize + x as usize) * 3;
            for (dst, src) in self.rgb[o..o + 3].iter_mut().zip(c) {
                let v = *dst as f32 * (1.0 - alpha) + src as f32 * alpha;
                *dst = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Tints every pixel where `mask` is non-zero (a mask of the same size).
    pub fn overlay_mask(&mut self, mask: &[u8], c: Colour, alpha: f32) {
        assert_eq!(
            mask.len(),
            self.width as usize * self.height as usize,
            "mask size"
        );
        for (i, m) in mask.iter().enumerate() {
            if *m > 0 {
                let (x, y) = (i as u32 % self.width, i as u32 / self.width);
                self.blend(x as i64, y as i64, c, alpha);
            }
        }
    }

    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Colour) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.set(xx, yy, c);
            }
        }
    }

    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Colour) {
        self.line(x as f64, y as f64, (x + w) as f64, y as f64, c, 1);
        self.line(
            x as f64,
            (y + h) as f64,
            (x + w) as f64,
            (y + h) as f64,
            c,
            1,
        );
        self.line(x as f64, y as f64, x as f64, (y + h) as f64, c, 1);
        self.line(
            (x + w) as f64,
            y as f64,
            (x + w) as f64,
            (y + h) as f64,
            c,
            1,
        );
    }

    /// A line of `thickness` pixels.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Colour, thickness: u32) {
        let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
        let steps = (len.ceil() as usize).clamp(1, 100_000);
        let r = thickness as f64 / 2.0;
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
            if thickness <= 1 {
                self.set(x.round() as i64, y.round() as i64, c);
            } else {
                self.disk(x, y, r, c);
            }
        }
    }

    pub fn polyline(&mut self, pts: &[(f64, f64)], c: Colour, thickness: u32) {
        for w in pts.windows(2) {
            self.line(w[0].0, w[0].1, w[1].0, w[1].1, c, thickness);
        }
    }

    pub fn disk(&mut self, cx: f64, cy: f64, r: f64, c: Colour) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r {
                    self.set(x, y, c);
                }
            }
        }
    }

    pub fn circle(&mut self, cx: f64, cy: f64, r: f64, c: Colour) {
        let n = ((r * 8.0) as usize).clamp(16, 2000);
        for i in 0..n {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            self.set(
                (cx + r * a.cos()).round() as i64,
                (cy + r * a.sin()).round() as i64,
                c,
            );
        }
    }

    /// A cross marker.
    pub fn cross(&mut self, x: f64, y: f64, size: f64, c: Colour, thickness: u32) {
        self.line(x - size, y - size, x + size, y + size, c, thickness);
        self.line(x - size, y + size, x + size, y - size, c, thickness);
    }

    /// Text in the 5x7 font, `scale` pixels per font pixel; returns the width drawn.
    pub fn text(&mut self, x: i64, y: i64, s: &str, c: Colour, scale: u32) -> i64 {
        let sc = scale.max(1) as i64;
        let mut cx = x;
        for ch in s.chars() {
            let g = font::glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        self.fill_rect(cx + col * sc, y + row as i64 * sc, sc, sc, c);
                    }
                }
            }
            cx += 6 * sc;
        }
        cx - x
    }

    /// Text on a filled background box, for labels over photos.
    pub fn label(&mut self, x: i64, y: i64, s: &str, fg: Colour, bg: Colour, scale: u32) {
        let sc = scale.max(1) as i64;
        let w = s.chars().count() as i64 * 6 * sc + 2 * sc;
        self.fill_rect(x, y, w, 9 * sc, bg);
        self.text(x + sc, y + sc, s, fg, scale);
    }

    /// Copies `other` with its top-left corner at (x, y).
    pub fn blit(&mut self, other: &Canvas, x: i64, y: i64) {
        for yy in 0..other.height {
            for xx in 0..other.width {
                self.set(x + xx as i64, y + yy as i64, other.get(xx, yy));
            }
        }
    }

    /// Pictures side by side on a white background with `gap` pixels between them.
    pub fn hstack(parts: &[&Canvas], gap: u32) -> Canvas {
        let w =
            parts.iter().map(|p| p.width).sum::<u32>() + gap * parts.len().saturating_sub(1) as u32;
        let h = parts.iter().map(|p| p.height).max().unwrap_or(1);
        let mut out = Canvas::new(w.max(1), h, WHITE);
        let mut x = 0i64;
        for p in parts {
            out.blit(p, x, 0);
            x += (p.width + gap) as i64;
        }
        out
    }

    /// Pictures above one another.
    pub fn vstack(parts: &[&Canvas], gap: u32) -> Canvas {
        let h = parts.iter().map(|p| p.height).sum::<u32>()
            + gap * parts.len().saturating_sub(1) as u32;
        let w = parts.iter().map(|p| p.width).max().unwrap_or(1);
        let mut out = Canvas::new(w, h.max(1), WHITE);
        let mut y = 0i64;
        for p in parts {
            out.blit(p, 0, y);
            y += (p.height + gap) as i64;
        }
        out
    }
}

/// Maps world coordinates (metres, y up) to pixels of a top-down picture.
#[derive(Debug, Clone, Copy)]
pub struct TopView {
    pub min_x: f64,
    pub max_y: f64,
    pub px_per_m: f64,
    pub margin: f64,
}

impl TopView {
    /// A view that fits the box [min, max] into a picture about `width` pixels wide.
    pub fn fit(min: (f64, f64), max: (f64, f64), width: u32, margin: u32) -> (TopView, u32, u32) {
        let span_x = (max.0 - min.0).max(1e-3);
        let span_y = (max.1 - min.1).max(1e-3);
        let px_per_m = (width as f64 - 2.0 * margin as f64) / span_x;
        let h = (span_y * px_per_m + 2.0 * margin as f64).ceil() as u32;
        (
            TopView {
                min_x: min.0,
                max_y: max.1,
                px_per_m,
                margin: margin as f64,
            },
            width,
            h,
        )
    }

    pub fn px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.margin + (x - self.min_x) * self.px_per_m,
            self.margin + (self.max_y - y) * self.px_per_m,
        )
    }
}

/// An RGB8 image as PNG bytes.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_clear_errors() {
        let dir = pixelnav_files::scratch_dir("draw").unwrap();
        let mut c = Canvas::new(40, 30, WHITE);
        c.line(0.0, 0.0, 39.0, 29.0, RED, 2);
        c.text(2, 2, "IoU 0.93", BLACK, 1);
        let p = dir.join("a.png");
        c.save_png(&p).unwrap();
        assert_eq!(Canvas::load(&p).unwrap(), c);
        let e = Canvas::load(dir.join("missing.png"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing.png") && e.contains("cannot open"),
            "{e}"
        );
        std::fs::write(dir.join("bad.png"), b"not an image").unwrap();
        let e = Canvas::load(dir.join("bad.png")).unwrap_err().to_string();
        assert!(e.contains("bad.png"), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
