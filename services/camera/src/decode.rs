//! Pixel formats cameras deliver, to the pipeline's RGB8: YUYV 4:2:2 (BT.601, limited range, what
//! UVC cameras send uncompressed) and MJPEG (often without Huffman tables), plus resizing to the
//! resolution the pipeline processes.

use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodeError(pub String);

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DecodeError {}

/// YUYV (Y0 U Y1 V per pixel pair) to RGB8, BT.601 limited range, integer arithmetic.
pub fn yuyv_to_rgb(
    src: &[u8],
    width: u32,
    height: u32,
    stride: u32,
    out: &mut Vec<u8>,
) -> Result<(), DecodeError> {
    let (w, h, stride) = (width as usize, height as usize, stride as usize);
    if w == 0
        || h == 0
        || !w.is_multiple_of(2)
        || stride < 2 * w
        || src.len() < stride * (h - 1) + 2 * w
    {
        return Err(DecodeError(format!(
            "YUYV buffer of {} bytes does not hold {width}x{height} with stride {stride}",
            src.len()
        )));
    }
    out.resize(w * h * 3, 0);
    let clamp = |x: i32| x.clamp(0, 255) as u8;
    for (row, dst) in out.chunks_exact_mut(w * 3).enumerate() {
        let line = &src[row * stride..row * stride + 2 * w];
        for (pair, px) in line.chunks_exact(4).zip(dst.chunks_exact_mut(6)) {
            let (d, e) = (pair[1] as i32 - 128, pair[3] as i32 - 128);
            for (k, y) in [pair[0], pair[2]].into_iter().enumerate() {
                let c = 298 * (y as i32 - 16);
                px[3 * k] = clamp((c + 409 * e + 128) >> 8);
                px[3 * k + 1] = clamp((c - 100 * d - 208 * e + 128) >> 8);
                px[3 * k + 2] = clamp((c + 516 * d + 128) >> 8);
            }
        }
    }
    Ok(())
}

/// The standard Huffman tables of JPEG Annex K.3 as one DHT segment: what a decoder must assume
/// for the MJPEG frames (AVI1) that UVC cameras send without tables.
#[rustfmt::skip]
const STANDARD_DHT: [u8; 420] = {
    const DC_LUMA_BITS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
    const DC_CHROMA_BITS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
    const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
    const AC_LUMA_BITS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d];
    const AC_LUMA_VALUES: [u8; 162] = [
        0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07,
        0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0,
        0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25, 0x26, 0x27, 0x28,
        0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49,
        0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69,
        0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
        0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7,
        0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5,
        0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2,
        0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
        0xf9, 0xfa,
    ];
    const AC_CHROMA_BITS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
    const AC_CHROMA_VALUES: [u8; 162] = [
        0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71,
        0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0,
        0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26,
        0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48,
        0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68,
        0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87,
        0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5,
        0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3,
        0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda,
        0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
        0xf9, 0xfa,
    ];
    // FF C4, length (2 + 4 tables), then per table: class/id, 16 counts, values.
    let mut s = [0u8; 420];
    s[0] = 0xFF;
    s[1] = 0xC4;
    let len = 420 - 2;
    s[2] = (len >> 8) as u8;
    s[3] = (len & 0xFF) as u8;
    let mut i = 4;
    macro_rules! table {
        ($class_id:expr, $bits:expr, $values:expr) => {
            s[i] = $class_id;
            i += 1;
            let mut k = 0;
            while k < 16 { s[i] = $bits[k]; i += 1; k += 1; }
            let mut k = 0;
            while k < $values.len() { s[i] = $values[k]; i += 1; k += 1; }
        };
    }
    table!(0x00, DC_LUMA_BITS, DC_VALUES);
    table!(0x10, AC_LUMA_BITS, AC_LUMA_VALUES);
    table!(0x01, DC_CHROMA_BITS, DC_VALUES);
    table!(0x11, AC_CHROMA_BITS, AC_CHROMA_VALUES);
    assert!(i == 420);
    s
};

/// Inserts the standard tables before the first scan when a JPEG has none.
pub fn with_huffman_tables(jpeg: &[u8]) -> Result<std::borrow::Cow<'_, [u8]>, DecodeError> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return Err(DecodeError("not a JPEG frame (no SOI marker)".into()));
    }
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return Err(DecodeError(format!("corrupt JPEG: no marker at byte {i}")));
        }
        match jpeg[i + 1] {
            0xC4 => return Ok(std::borrow::Cow::Borrowed(jpeg)),
            0xDA => {
                let mut fixed = Vec::with_capacity(jpeg.len() + STANDARD_DHT.len());
                fixed.extend_from_slice(&jpeg[..i]);
                fixed.extend_from_slice(&STANDARD_DHT);
                fixed.extend_from_slice(&jpeg[i..]);
                return Ok(std::borrow::Cow::Owned(fixed));
            }
            // Fill bytes before a marker.
            0xFF => i += 1,
            _ => i += 2 + u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]) as usize,
        }
    }
    Err(DecodeError("truncated JPEG: no scan".into()))
}

/// An MJPEG frame to RGB8; returns its width and height.
pub fn mjpeg_to_rgb(jpeg: &[u8], out: &mut Vec<u8>) -> Result<(u32, u32), DecodeError> {
    // A frame cut short on the USB link still decodes (grey below the cut) in lenient decoders;
    // the end-of-image marker tells. Some cameras pad frames with zeros after it.
    let end = jpeg.iter().rposition(|b| *b != 0).map_or(0, |i| i + 1);
    if !jpeg[..end].ends_with(&[0xFF, 0xD9]) {
        return Err(DecodeError(format!(
            "truncated MJPEG frame of {} bytes: no end-of-image marker",
            jpeg.len()
        )));
    }
    let bytes = with_huffman_tables(jpeg)?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map_err(|e| DecodeError(format!("cannot decode MJPEG frame: {e}")))?
        .into_rgb8();
    let (w, h) = img.dimensions();
    *out = img.into_raw();
    Ok((w, h))
}

/// Bilinear resize of an RGB8 image (a copy when the size already matches).
pub fn resize_rgb(src: &[u8], sw: u32, sh: u32, dw: u32, dh: u32) -> Result<Vec<u8>, DecodeError> {
    if src.len() != sw as usize * sh as usize * 3 {
        return Err(DecodeError(format!(
            "RGB buffer of {} bytes is not {sw}x{sh}",
            src.len()
        )));
    }
    let size = |w: u32, h: u32| (w as usize, h as usize);
    Ok(pixelnav_geometry::resample::bilinear_rgb8(
        src,
        size(sw, sh),
        size(dw, dh),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> Vec<u8> {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/fixtures/camera")
            .join(name);
        std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    fn reference() -> (Vec<u8>, u32, u32) {
        let img = image::load_from_memory(&fixture("reference.png"))
            .unwrap()
            .into_rgb8();
        let (w, h) = img.dimensions();
        (img.into_raw(), w, h)
    }

    fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x as i32 - *y as i32).unsigned_abs() as f64)
            .sum::<f64>()
            / a.len() as f64
    }

    #[test]
    fn recorded_yuyv_decodes_to_the_reference_frame() {
        let (rgb, w, h) = reference();
        let mut out = Vec::new();
        yuyv_to_rgb(&fixture("frame.yuyv"), w, h, w * 2, &mut out).unwrap();
        let err = mean_abs_diff(&out, &rgb);
        // 4:2:2 chroma halves colour resolution; rounding in Y'CbCr costs about one level.
        assert!(err < 3.0, "mean abs error {err:.2}");
        let mut bad = Vec::new();
        assert!(yuyv_to_rgb(&fixture("frame.yuyv")[..1000], w, h, w * 2, &mut bad).is_err());
    }

    #[test]
    fn recorded_mjpeg_decodes_with_and_without_huffman_tables() {
        let (rgb, w, h) = reference();
        let mut with = Vec::new();
        assert_eq!(
            mjpeg_to_rgb(&fixture("frame.jpg"), &mut with).unwrap(),
            (w, h)
        );
        let err = mean_abs_diff(&with, &rgb);
        assert!(err < 4.0, "mean abs error {err:.2} at quality 90");
        let mut without = Vec::new();
        let stripped = fixture("frame_nodht.jpg");
        assert!(matches!(
            with_huffman_tables(&stripped).unwrap(),
            std::borrow::Cow::Owned(_)
        ));
        assert_eq!(mjpeg_to_rgb(&stripped, &mut without).unwrap(), (w, h));
        assert_eq!(
            without, with,
            "the standard tables are the ones the encoder used"
        );
        assert!(mjpeg_to_rgb(b"not a jpeg", &mut without).is_err());
        assert!(mjpeg_to_rgb(&stripped[..300], &mut without).is_err());
    }

    #[test]
    fn resizing_keeps_flat_colour_and_checks_sizes() {
        let src = [10u8, 200, 30].repeat(64 * 48);
        let out = resize_rgb(&src, 64, 48, 32, 24).unwrap();
        assert_eq!(out.len(), 32 * 24 * 3);
        assert!(out.chunks(3).all(|p| p == [10, 200, 30]));
        assert!(resize_rgb(&src[1..], 64, 48, 32, 24).is_err());
    }
}
