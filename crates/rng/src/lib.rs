//! SplitMix64 (Steele, Lea & Flood 2014; Vigna's `splitmix64.c`), the one copy of the step that
//! every flypipe crate draws its random numbers from: the connectome's synthetic graphs and
//! controls (as the seeder of xoshiro256++), the simulator's episode seeds and noise, the data
//! order and noise of training, the representation analysis' sampling, the layout's initial
//! positions, the dataset's ambiguity queries. Written out rather than taken from `rand`, so that
//! every draw is a pure function of its seed, independent of any crate's sampling algorithm.
//!
//! [`splitmix64`] is the step on a bare `u64` state; [`SplitMix64`] wraps it with the derived
//! draws that more than one crate needs. [`Xoshiro256pp`] (Blackman & Vigna), seeded through
//! SplitMix64, is the connectome's generator. [`box_muller`] is the one normal transform; its
//! users choose the uniform they feed it (`1 - u` or `max(u, 1e-300)`), a choice that is part of
//! their cached results.

#![deny(missing_docs)]

/// One SplitMix64 step: adds the golden-ratio increment to `state` and returns the mixed value.
#[inline]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A SplitMix64 generator: one `u64` of state, advanced by [`splitmix64`].
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose stream is determined by `seed` (the seed is the initial state).
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }

    /// The whole state, for a snapshot ([`SplitMix64::new`] of it continues the stream exactly).
    pub fn state(&self) -> u64 {
        self.state
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        splitmix64(&mut self.state)
    }

    /// Uniform in `[0, 1)`: the top 53 bits of [`SplitMix64::next_u64`] as `k / 2^53`.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in `[0, n)`, unbiased: Lemire's multiply-shift with rejection of the
    /// `2^64 mod n` low products (a draw is rejected with probability below `n / 2^64`); `n > 0`.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(n);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }
}

/// The basic (trigonometric) Box-Muller transform, the cosine half: a standard normal from
/// `u1` in (0, 1] and `u2` in [0, 1): `sqrt(-2 ln u1) cos(2 pi u2)`.
#[inline]
pub fn box_muller(u1: f64, u2: f64) -> f64 {
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// xoshiro256++ (Blackman & Vigna), seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Xoshiro256pp {
    s: [u64; 4],
}

impl Xoshiro256pp {
    /// A generator whose whole stream is determined by `seed`.
    pub fn new(seed: u64) -> Xoshiro256pp {
        let mut st = seed;
        let s = [splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st), splitmix64(&mut st)];
        Xoshiro256pp { s }
    }

    /// An independent stream for sub-task `stream` of seed `seed` (e.g. one per block pair).
    pub fn derive(seed: u64, stream: u64) -> Xoshiro256pp {
        let mut st = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Xoshiro256pp::new(splitmix64(&mut st))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in `[0, n)` (Lemire's multiply-shift; `n > 0`).
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!(n > 0);
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }

    /// `true` with probability `p`.
    #[inline]
    pub fn chance(&mut self, p: f64) -> bool {
        self.f64() < p
    }

    /// Standard normal deviate ([`box_muller`] of `1 - u1` in (0, 1] and `u2`).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.f64(); // (0, 1]
        let u2 = self.f64();
        box_muller(u1, u2)
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            v.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_gives_the_reference_values() {
        // Vigna's splitmix64.c from seed 1234567 and from seed 0.
        let mut s = 1234567u64;
        assert_eq!(splitmix64(&mut s), 6457827717110365317);
        assert_eq!(splitmix64(&mut s), 3203168211198807973);
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let again = SplitMix64::new(r.state()).next_u64();
        assert_eq!(again, r.next_u64(), "a snapshot of the state continues the stream");
    }

    #[test]
    fn uniform_and_below_are_in_range_and_even() {
        let mut r = SplitMix64::new(1);
        let mut hist = [0u32; 5];
        for _ in 0..50_000 {
            let x = r.uniform();
            assert!((0.0..1.0).contains(&x));
            hist[r.below(5) as usize] += 1;
        }
        for h in hist {
            assert!((9_500..10_500).contains(&h), "{hist:?}");
        }
        assert_eq!(SplitMix64::new(3).below(1), 0);
    }
}

#[cfg(test)]
mod xoshiro_tests {
    use super::*;

    #[test]
    fn deterministic_and_in_range() {
        let mut a = Xoshiro256pp::new(7);
        let mut b = Xoshiro256pp::new(7);
        for _ in 0..1000 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let mut r = Xoshiro256pp::new(1);
        let mut hist = [0u32; 5];
        for _ in 0..50_000 {
            let x = r.f64();
            assert!((0.0..1.0).contains(&x));
            hist[r.below(5) as usize] += 1;
        }
        for h in hist {
            assert!((9_500..10_500).contains(&h), "{hist:?}");
        }
        let mean: f64 = (0..20_000).map(|_| r.normal()).sum::<f64>() / 20_000.0;
        assert!(mean.abs() < 0.05, "{mean}");
    }
}
