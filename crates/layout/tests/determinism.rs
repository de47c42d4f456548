//! The same seed gives the same bytes on any number of threads; another seed gives another
//! layout.

mod common;

use flypipe_layout::{layout, ForceAtlas2Params, Graph};

/// The layout's coordinates as raw bits.
fn bits(g: &Graph, params: &ForceAtlas2Params, threads: usize) -> Vec<u64> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let out = pool.install(|| layout(g, params, |_, _| {})).unwrap();
    out.positions.iter().flat_map(|p| p.map(f64::to_bits)).chain([out.global_speed.to_bits()]).collect()
}

/// More nodes than one chunk of the global sums (4,096), so they are split across threads.
fn graph() -> Graph {
    common::random_graph(6000, 15000, 11)
}

#[test]
fn one_and_two_threads_give_identical_bytes() {
    let g = graph();
    for params in [
        ForceAtlas2Params { iterations: 40, ..ForceAtlas2Params::default() },
        ForceAtlas2Params {
            iterations: 40,
            lin_log: true,
            strong_gravity: true,
            edge_weight_influence: 0.5,
            seed: 9,
            ..ForceAtlas2Params::default()
        },
    ] {
        let one = bits(&g, &params, 1);
        assert_eq!(one, bits(&g, &params, 2), "1 vs 2 threads, {params:?}");
        assert_eq!(one, bits(&g, &params, 3), "1 vs 3 threads, {params:?}");
    }
}

#[test]
fn another_seed_gives_another_layout() {
    let g = graph();
    let params = ForceAtlas2Params { iterations: 20, ..ForceAtlas2Params::default() };
    let a = layout(&g, &params, |_, _| {}).unwrap();
    let b = layout(&g, &ForceAtlas2Params { seed: 1, ..params.clone() }, |_, _| {}).unwrap();
    let moved = a.positions.iter().zip(&b.positions).filter(|(p, q)| p != q).count();
    assert_eq!(moved, g.node_count(), "every node should sit elsewhere under another seed");
    // The same seed again: the same layout.
    assert_eq!(a, layout(&g, &params, |_, _| {}).unwrap());
}
