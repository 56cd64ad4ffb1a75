//! Feature vectors (keypoint descriptors, global descriptors) as unit vectors, so that a dot
//! product is their cosine similarity.

/// Scales `v` to unit length; a zero vector stays zero.
pub fn normalize_l2(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
    v.iter_mut().for_each(|x| *x /= n);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_length_and_zero_stays_zero() {
        let mut v = [3.0, 4.0];
        normalize_l2(&mut v);
        assert_eq!(v, [0.6, 0.8]);
        let mut z = [0.0f32; 3];
        normalize_l2(&mut z);
        assert_eq!(z, [0.0; 3]);
    }
}
