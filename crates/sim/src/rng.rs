//! A small deterministic random number generator (SplitMix64), so that results depend only on
//! the seed (never on threads or the platform's RNG).

use flypipe_rng::SplitMix64;

/// SplitMix64 (`flypipe_rng`) with a Box-Muller normal.
#[derive(Debug, Clone)]
pub struct Rng(SplitMix64);

impl Rng {
    /// A generator from `seed` (its state is `seed` xor the golden-ratio increment).
    pub fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed ^ 0x9E37_79B9_7F4A_7C15))
    }
    /// A stream derived from `seed` and `stream` (e.g. the episode index).
    pub fn stream(seed: u64, stream: u64) -> Self {
        let start = Rng::new(seed).0.state().wrapping_add(stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        let mut r = Rng(SplitMix64::new(start));
        r.next_u64();
        r
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [0, 1): the top 53 bits as `k / 2^53`.
    pub fn uniform(&mut self) -> f64 {
        self.0.uniform()
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        flypipe_rng::box_muller(u1, u2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streams every cached episode seed and noise draw came from, written out on a bare
    /// state: `new` is the seed xor the golden-ratio increment, `stream` adds the stream's odd
    /// multiple and discards one draw.
    #[test]
    fn streams_are_the_documented_splitmix64_states() {
        for (seed, stream) in [(0u64, 0u64), (7, 3), (u64::MAX, 12345)] {
            let mut bare = seed ^ 0x9E37_79B9_7F4A_7C15;
            let mut r = Rng::new(seed);
            for _ in 0..3 {
                assert_eq!(r.next_u64(), flypipe_rng::splitmix64(&mut bare));
            }
            let mut bare = (seed ^ 0x9E37_79B9_7F4A_7C15).wrapping_add(stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
            flypipe_rng::splitmix64(&mut bare);
            let mut r = Rng::stream(seed, stream);
            let u = r.clone().uniform();
            let first = r.next_u64();
            assert_eq!(first, flypipe_rng::splitmix64(&mut bare));
            assert_eq!(u, (first >> 11) as f64 / (1u64 << 53) as f64, "uniform is the top 53 bits of the same draw");
            assert!((0.0..1.0).contains(&u));
        }
    }
}
