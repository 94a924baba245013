//! Digests of input files, stable across runs, machines and Rust versions (partial images rendered
//! on different machines compare them).

/// A 64-bit FNV-1a digest taken over the bytes as little-endian 64-bit words (the last, partial
/// word zero-padded) and then the length: one multiply per eight bytes, so that hashing a large
/// OBJ file costs a few milliseconds. Not cryptographic: it tells changed files apart, it does not
/// resist forgery. Any change of one word changes the digest (each step is a bijection).
pub fn digest(bytes: &[u8]) -> u64 {
    const PRIME: u64 = 0x0100_0000_01b3;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut words = bytes.chunks_exact(8);
    for w in &mut words {
        h = (h ^ u64::from_le_bytes(w.try_into().expect("eight bytes"))).wrapping_mul(PRIME);
    }
    let mut last = [0u8; 8];
    last[..words.remainder().len()].copy_from_slice(words.remainder());
    h = (h ^ u64::from_le_bytes(last)).wrapping_mul(PRIME);
    (h ^ bytes.len() as u64).wrapping_mul(PRIME)
}

#[cfg(test)]
mod tests {
    use super::digest;

    #[test]
    fn every_byte_and_the_length_count() {
        let base = digest(b"size 64 48\ncamera 0 0 4 0 0 0 0 1 0 45\n");
        assert_ne!(base, digest(b"size 64 48\ncamera 0 0 4 0 0 0 0 1 0 46\n"));
        assert_ne!(base, digest(b"size 64 48\ncamera 0 0 4 0 0 0 0 1 0 45\n\0"));
        assert_ne!(digest(b""), digest(b"\0"));
        assert_eq!(base, digest(b"size 64 48\ncamera 0 0 4 0 0 0 0 1 0 45\n"));
    }
}
