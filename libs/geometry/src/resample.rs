//! Bilinear resampling of RGB8 images, pixel centres aligned: one sampler for the model inputs
//! (features, traversability: planar f32) and the camera's processing size (RGB8).

/// The two source indices and the weight of the second for each output coordinate along one
/// axis of `n_in` samples resampled to `n_out`.
fn taps(n_in: usize, n_out: usize) -> Vec<(usize, usize, f32)> {
    let scale = n_in as f32 / n_out as f32;
    (0..n_out)
        .map(|i| {
            let f = ((i as f32 + 0.5) * scale - 0.5).clamp(0.0, (n_in - 1) as f32);
            let i0 = f.floor() as usize;
            (i0, (i0 + 1).min(n_in - 1), f.fract())
        })
        .collect()
}

/// Calls `emit(channel, output index, value)` for every channel of every output pixel of the
/// `w x h` RGB8 image resampled to `ow x oh`, with values in 0..=255 (exactly the source's when
/// the sizes match).
fn for_each_sample(
    rgb: &[u8],
    (w, h): (usize, usize),
    (ow, oh): (usize, usize),
    mut emit: impl FnMut(usize, usize, f32),
) {
    assert_eq!(rgb.len(), w * h * 3, "RGB8 buffer of {w}x{h}");
    if (w, h) == (ow, oh) {
        for (i, px) in rgb.chunks_exact(3).enumerate() {
            for (c, value) in px.iter().enumerate() {
                emit(c, i, *value as f32);
            }
        }
        return;
    }
    let (xs, ys) = (taps(w, ow), taps(h, oh));
    for (y, &(y0, y1, ty)) in ys.iter().enumerate() {
        for (x, &(x0, x1, tx)) in xs.iter().enumerate() {
            for c in 0..3 {
                let p = |xx: usize, yy: usize| rgb[(yy * w + xx) * 3 + c] as f32;
                let top = p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx;
                let bottom = p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx;
                emit(c, y * ow + x, top * (1.0 - ty) + bottom * ty);
            }
        }
    }
}

/// RGB8 (`w x h`) resampled to a planar f32 tensor (C, oh, ow), each value `map(channel,
/// value in 0..=255)`: a network's input normalisation.
pub fn bilinear_planar(
    rgb: &[u8],
    (w, h): (usize, usize),
    (ow, oh): (usize, usize),
    out: &mut Vec<f32>,
    map: impl Fn(usize, f32) -> f32,
) {
    out.resize(3 * ow * oh, 0.0);
    let plane = ow * oh;
    for_each_sample(rgb, (w, h), (ow, oh), |c, i, v| {
        out[c * plane + i] = map(c, v)
    });
}

/// RGB8 (`w x h`) resampled to RGB8 (`ow x oh`), rounded to the nearest value.
pub fn bilinear_rgb8(rgb: &[u8], (w, h): (usize, usize), (ow, oh): (usize, usize)) -> Vec<u8> {
    let mut out = vec![0u8; ow * oh * 3];
    for_each_sample(rgb, (w, h), (ow, oh), |c, i, v| {
        out[i * 3 + c] = v.round().clamp(0.0, 255.0) as u8
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A horizontal ramp 0, 10, 20, ... in every channel of a `w x 2` image.
    fn ramp(w: usize) -> Vec<u8> {
        (0..2 * w).flat_map(|i| [(i % w * 10) as u8; 3]).collect()
    }

    #[test]
    fn halving_averages_neighbours_and_same_size_copies() {
        let src = ramp(8);
        let out = bilinear_rgb8(&src, (8, 2), (4, 1));
        // Output pixel i samples source x = 2i + 0.5: the mean of columns 2i and 2i + 1.
        assert_eq!(out, [5, 5, 5, 25, 25, 25, 45, 45, 45, 65, 65, 65]);
        assert_eq!(bilinear_rgb8(&src, (8, 2), (8, 2)), src);
    }

    #[test]
    fn planar_output_is_channel_major_and_mapped() {
        let src: Vec<u8> = (0..4).flat_map(|i| [i * 10, 100 + i, 200]).collect();
        let mut out = Vec::new();
        bilinear_planar(&src, (2, 2), (2, 2), &mut out, |c, v| v + c as f32 * 1000.0);
        assert_eq!(&out[..4], &[0.0, 10.0, 20.0, 30.0]);
        assert_eq!(&out[4..8], &[1100.0, 1101.0, 1102.0, 1103.0]);
        assert_eq!(&out[8..], &[2200.0; 4]);
        // Upsampling keeps the range and the border values.
        bilinear_planar(&ramp(4), (4, 2), (8, 4), &mut out, |_, v| v);
        assert_eq!((out[0], out[7]), (0.0, 30.0));
        assert!(out.iter().all(|v| (0.0..=30.0).contains(v)));
    }
}
