//! FNV-1a (64-bit), the crate's cheap fingerprints: the model graph's, the IL resume key, and
//! every resume snapshot's tensor-file check ([`crate::snapshot`]). The runner's cache keys use
//! blake3.

/// The FNV-1a offset basis: the state before any byte.
pub(crate) const OFFSET: u64 = 0xcbf29ce484222325;

/// Folds `bytes` into the state `h`.
pub(crate) fn update(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

/// FNV-1a of `bytes`.
pub(crate) fn of(bytes: &[u8]) -> u64 {
    let mut h = OFFSET;
    update(&mut h, bytes);
    h
}

#[cfg(test)]
mod tests {
    #[test]
    fn known_values() {
        // The published FNV-1a 64 test vectors.
        assert_eq!(super::of(b""), 0xcbf29ce484222325);
        assert_eq!(super::of(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(super::of(b"foobar"), 0x85944171f73967e8);
    }
}
