//! Border following of Suzuki and Abe (1985), "Topological structural analysis of digitized binary
//! images by border following": every outer border and hole border of the 1-regions of a binary
//! image, 8-connected, as full pixel chains (what OpenCV's findContours returns with RETR_LIST and
//! CHAIN_APPROX_NONE).

/// One border: its pixels in following order, and whether it bounds a hole.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contour {
    /// (x, y) pixel coordinates.
    pub points: Vec<(u32, u32)>,
    pub is_hole: bool,
}

/// Neighbour offsets (row, col) in clockwise order as seen on screen (rows grow downwards),
/// starting east.
const DIRS: [(i32, i32); 8] = [
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
];

fn dir_index(from: (i32, i32), to: (i32, i32)) -> usize {
    let d = (to.0 - from.0, to.1 - from.1);
    DIRS.iter()
        .position(|x| *x == d)
        .expect("neighbouring pixels")
}

/// All borders of the non-zero regions of `mask` (`width * height`, row-major).
pub fn find_contours(mask: &[u8], width: usize, height: usize) -> Vec<Contour> {
    assert_eq!(mask.len(), width * height, "mask size");
    // A frame of zeros around the image, so every border is closed inside the array.
    let (w, h) = (width + 2, height + 2);
    let mut f = vec![0i32; w * h];
    for y in 0..height {
        for x in 0..width {
            f[(y + 1) * w + x + 1] = (mask[y * width + x] != 0) as i32;
        }
    }
    let at = |f: &[i32], p: (i32, i32)| f[p.0 as usize * w + p.1 as usize];
    let mut contours = Vec::new();
    let mut nbd = 1i32;
    for i in 1..(h - 1) as i32 {
        for j in 1..(w - 1) as i32 {
            let here = at(&f, (i, j));
            let start = if here == 1 && at(&f, (i, j - 1)) == 0 {
                Some(((i, j - 1), false))
            } else if here >= 1 && at(&f, (i, j + 1)) == 0 {
                Some(((i, j + 1), true))
            } else {
                None
            };
            let Some((from, is_hole)) = start else {
                continue;
            };
            nbd += 1;
            let mut points = Vec::new();
            // 3.1: clockwise from `from` around (i, j) for a non-zero pixel.
            let d0 = dir_index((i, j), from);
            let first = (0..8)
                .map(|k| (d0 + k) % 8)
                .map(|d| (i + DIRS[d].0, j + DIRS[d].1))
                .find(|p| at(&f, *p) != 0);
            let Some(p1) = first else {
                // An isolated pixel.
                f[i as usize * w + j as usize] = -nbd;
                points.push(((j - 1) as u32, (i - 1) as u32));
                contours.push(Contour { points, is_hole });
                continue;
            };
            let mut p2 = p1;
            let mut p3 = (i, j);
            loop {
                points.push(((p3.1 - 1) as u32, (p3.0 - 1) as u32));
                // 3.3: counter-clockwise around p3, starting after p2.
                let d2 = dir_index(p3, p2);
                let mut east_zero = false;
                let mut p4 = p3;
                for k in 1..=8 {
                    let d = (d2 + 8 - k) % 8;
                    let q = (p3.0 + DIRS[d].0, p3.1 + DIRS[d].1);
                    if at(&f, q) != 0 {
                        p4 = q;
                        break;
                    }
                    if d == 0 {
                        east_zero = true;
                    }
                }
                // 3.4: mark the border pixel.
                let idx = p3.0 as usize * w + p3.1 as usize;
                if east_zero {
                    f[idx] = -nbd;
                } else if f[idx] == 1 {
                    f[idx] = nbd;
                }
                // 3.5: back at the start with the same next pixel: done.
                if p4 == (i, j) && p3 == p1 {
                    break;
                }
                p2 = p3;
                p3 = p4;
            }
            contours.push(Contour { points, is_hole });
        }
    }
    contours
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(rows: &[&str]) -> (Vec<u8>, usize, usize) {
        let h = rows.len();
        let w = rows[0].len();
        let m = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| (b == b'#') as u8))
            .collect();
        (m, w, h)
    }

    #[test]
    fn a_filled_square_has_one_outer_border_of_its_edge_pixels() {
        let (m, w, h) = img(&["......", ".####.", ".####.", ".####.", "......"]);
        let c = find_contours(&m, w, h);
        assert_eq!(c.len(), 1);
        assert!(!c[0].is_hole);
        assert_eq!(c[0].points.len(), 10, "{:?}", c[0].points);
        assert_eq!(c[0].points[0], (1, 1));
        for (x, y) in &c[0].points {
            assert!(*x == 1 || *x == 4 || *y == 1 || *y == 3);
        }
    }

    #[test]
    fn a_ring_has_an_outer_and_a_hole_border() {
        let (m, w, h) = img(&[
            ".......", ".#####.", ".#...#.", ".#...#.", ".#####.", ".......",
        ]);
        let c = find_contours(&m, w, h);
        assert_eq!(c.len(), 2, "{c:?}");
        assert_eq!(c.iter().filter(|c| c.is_hole).count(), 1);
        for cc in &c {
            // The outer border visits every ring pixel; the hole border skips the four corners,
            // which touch the hole only diagonally.
            assert_eq!(cc.points.len(), if cc.is_hole { 10 } else { 14 }, "{cc:?}");
        }
    }

    #[test]
    fn separate_blobs_and_single_pixels() {
        let (m, w, h) = img(&["#...#", ".....", "..#..", "....."]);
        let c = find_contours(&m, w, h);
        assert_eq!(c.len(), 3);
        assert!(c.iter().all(|c| c.points.len() == 1 && !c.is_hole));
    }

    #[test]
    fn a_diagonal_line_is_followed_both_ways() {
        let (m, w, h) = img(&["#...", ".#..", "..#.", "...#"]);
        let c = find_contours(&m, w, h);
        assert_eq!(c.len(), 1);
        // Out along the diagonal and back: 4 + 2 pixels.
        assert_eq!(c[0].points.len(), 6, "{:?}", c[0].points);
    }
}
