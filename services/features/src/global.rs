//! Global descriptor for place recognition: Generalized-Mean (GeM) pooling of a dense descriptor
//! map, per channel `(mean x^p)^(1/p)`, optionally over a grid of image regions (their
//! concatenation keeps coarse layout), then L2-normalised. With a DINOv2 model this is AnyLoc's
//! GeM configuration; with ALIKED's map it is the free default.

use serde::{Deserialize, Serialize};

use crate::detect::DescriptorMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GlobalConfig {
    /// A separate model for the global descriptor (AnyLoc's DINOv2 + GeM): input `image`
    /// (1, 3, H, W) normalised with `mean`/`std`, output `descriptors` (1, D, h, w). Unset: GeM of
    /// the local model's descriptor map (the free default).
    pub model: Option<std::path::PathBuf>,
    pub mean: [f32; 3],
    pub std: [f32; 3],
    /// GeM exponent p (3 is the usual choice; 1 is average pooling).
    pub p: f32,
    /// Regions across and down; [1, 1] is plain GeM over the whole image.
    pub grid: [usize; 2],
    /// Use every n-th pixel of the image in each direction (the mean barely changes, the cost drops
    /// n^2); on a map coarser than the image (XFeat's 1/8), every n-th pixel's cell.
    pub stride: usize,
}

impl Default for GlobalConfig {
    fn default() -> Self {
        GlobalConfig {
            model: None,
            mean: [0.485, 0.456, 0.406],
            std: [0.229, 0.224, 0.225],
            p: 3.0,
            grid: [2, 2],
            stride: 2,
        }
    }
}

/// The pixels GeM reads and their scales, region by region, kept from frame to frame so that a
/// frame walks each region once and allocates nothing for it.
#[derive(Debug, Default)]
pub struct GemSamples {
    /// (pixel index, scale) of every pixel read.
    at: Vec<(usize, f32)>,
    /// Where each region's pixels start in `at` (one more entry at the end).
    starts: Vec<usize>,
}

/// GeM of a descriptor map; length `dim * grid[0] * grid[1]`, L2-normalised. `local`: the map
/// is the keypoint model's, whose pixels are L2-normalised first (as the keypoint descriptors;
/// see [`DescriptorMap::inverse_norm`]); a separate global model's map is pooled as it comes.
pub fn gem(
    map: DescriptorMap,
    cfg: &GlobalConfig,
    local: bool,
    samples: &mut GemSamples,
) -> Vec<f32> {
    let DescriptorMap {
        data,
        dim,
        w,
        h,
        stride: map_stride,
    } = map;
    let (gx, gy) = (cfg.grid[0].max(1), cfg.grid[1].max(1));
    let stride = (cfg.stride / map_stride).max(1);
    let plane = w * h;
    let region = |r: usize, n: usize, g: usize| (r * n / g, (r + 1) * n / g);
    let GemSamples { at, starts } = samples;
    at.clear();
    starts.clear();
    for ry in 0..gy {
        for rx in 0..gx {
            starts.push(at.len());
            let ((x0, x1), (y0, y1)) = (region(rx, w, gx), region(ry, h, gy));
            for y in (y0..y1).step_by(stride) {
                for x in (x0..x1).step_by(stride) {
                    let i = y * w + x;
                    at.push((i, if local { map.inverse_norm(i) } else { 1.0 }));
                }
            }
        }
    }
    starts.push(at.len());
    let mut out = Vec::with_capacity(dim * gx * gy);
    for r in starts.windows(2) {
        let pixels = &at[r[0]..r[1]];
        for c in 0..dim {
            let p = &data[c * plane..(c + 1) * plane];
            let mut sum = 0.0f32;
            for &(i, scale) in pixels {
                // GeM is defined on non-negative activations.
                let v = (p[i] * scale).max(1e-6);
                sum += if cfg.p == 3.0 {
                    v * v * v
                } else {
                    v.powf(cfg.p)
                };
            }
            out.push((sum / pixels.len().max(1) as f32).powf(1.0 / cfg.p));
        }
    }
    pixelnav_geometry::normalize_l2(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gem_of_a_constant_map_is_the_constant_direction() {
        let (w, h, dim) = (8, 6, 3);
        let mut map = vec![0.0f32; dim * w * h];
        for c in 0..dim {
            for i in 0..w * h {
                map[c * w * h + i] = (c + 1) as f32;
            }
        }
        let cfg = GlobalConfig {
            grid: [1, 1],
            stride: 1,
            p: 3.0,
            ..GlobalConfig::default()
        };
        let map = DescriptorMap {
            data: &map,
            dim,
            w,
            h,
            stride: 1,
        };
        let g = gem(map, &cfg, false, &mut GemSamples::default());
        let n = (1.0f32 + 4.0 + 9.0).sqrt();
        for (c, v) in g.iter().enumerate() {
            assert!((v - (c + 1) as f32 / n).abs() < 1e-5);
        }
        let g4 = gem(
            map,
            &GlobalConfig {
                grid: [2, 2],
                ..cfg
            },
            false,
            &mut GemSamples::default(),
        );
        assert_eq!(g4.len(), 12);
    }

    #[test]
    fn a_local_map_is_pooled_from_its_normalised_pixels() {
        // Half the pixels point along channel 0 with length 10, half along channel 1 with
        // length 1: normalised first, both directions weigh the same.
        let (w, h, dim) = (4, 2, 3);
        let mut data = vec![0.0f32; dim * w * h];
        for i in 0..w * h {
            if i % 2 == 0 {
                data[i] = 10.0;
            } else {
                data[w * h + i] = 1.0;
            }
        }
        let map = DescriptorMap {
            data: &data,
            dim,
            w,
            h,
            stride: 1,
        };
        let cfg = GlobalConfig {
            grid: [1, 1],
            stride: 1,
            ..GlobalConfig::default()
        };
        let local = gem(map, &cfg, true, &mut GemSamples::default());
        assert!((local[0] - local[1]).abs() < 1e-5, "{local:?}");
        let raw = gem(map, &cfg, false, &mut GemSamples::default());
        assert!(raw[0] > 5.0 * raw[1], "{raw:?}");
    }
}
