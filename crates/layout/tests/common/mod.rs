//! The random graph shared by the tests.

use flypipe_layout::{Graph, SplitMix64};

/// An Erdos-Renyi-like graph: `m` edges between uniformly drawn distinct endpoints, weights
/// uniform in [1, 10).
pub fn random_graph(n: usize, m: usize, seed: u64) -> Graph {
    let mut rng = SplitMix64::new(seed);
    let edges: Vec<(u32, u32, f64)> = (0..m)
        .map(|_| {
            let i = rng.below(n as u64) as u32;
            let j = rng.below(n as u64) as u32;
            (i, j, 1.0 + 9.0 * rng.uniform())
        })
        .collect();
    Graph::from_edges(n, edges).unwrap()
}
