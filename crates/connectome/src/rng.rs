//! The connectome's seedable generator: xoshiro256++ seeded by SplitMix64, the workspace's one
//! copy (`flypipe_rng::Xoshiro256pp`), so that every synthetic graph and every control is a pure
//! function of its seed, independent of any crate's sampling algorithms changing between
//! versions.

pub use flypipe_rng::Xoshiro256pp as Rng;

/// One SplitMix64 step (the workspace's one copy, `flypipe_rng`), this generator's seeder.
pub use flypipe_rng::splitmix64;
