//! The crate's only source of randomness: SplitMix64 (Steele, Lea & Flood 2014), the workspace's
//! one copy (`flypipe_rng`), so that a sample is a pure function of its seed, independent of
//! any crate's sampling algorithm. [`SplitMix64::uniform`] draws in `[0, 1)` with 53 bits,
//! [`SplitMix64::below`] an unbiased integer in `[0, n)`.

pub use flypipe_rng::SplitMix64;
