//! A frame payload that can be checked byte for byte: its content is a function of the frame id.

/// Fills `buf` with the pattern of frame `id`.
pub fn fill(id: u64, buf: &mut [u8]) {
    let mut state = id.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for chunk in buf.chunks_mut(8) {
        // xorshift64: cheap, and any corruption or mix-up of frames changes the bytes.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let bytes = state.to_le_bytes();
        chunk.copy_from_slice(&bytes[..chunk.len()]);
    }
}

/// Whether `buf` holds exactly the pattern of frame `id`.
pub fn check(id: u64, buf: &[u8]) -> bool {
    let mut expected = vec![0u8; buf.len()];
    fill(id, &mut expected);
    expected == buf
}

#[cfg(test)]
mod tests {
    #[test]
    fn patterns_differ_between_frames_and_detect_a_flipped_byte() {
        let mut a = vec![0u8; 1001];
        let mut b = vec![0u8; 1001];
        super::fill(1, &mut a);
        super::fill(2, &mut b);
        assert_ne!(a, b);
        assert!(super::check(1, &a));
        a[500] ^= 1;
        assert!(!super::check(1, &a));
    }
}
