//! The layout's seeded generator for initial positions and synthetic graphs: SplitMix64
//! (Steele, Lea and Flood 2014), the workspace's one copy (`flypipe_rng`), the same sequence
//! on every platform.

pub use flypipe_rng::SplitMix64;
