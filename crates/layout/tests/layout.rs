//! Layouts that show the forces at work: clusters separate, coincident nodes stay finite,
//! progress is reported.

mod common;

use flypipe_layout::{layout, ForceAtlas2, ForceAtlas2Params, Graph};

/// Two cliques of `k` nodes each (nodes `0..k` and `k..2k`), joined by the single edge
/// (0, k); unit weights.
fn two_cliques(k: u32) -> Graph {
    let mut edges = Vec::new();
    for base in [0, k] {
        for i in 0..k {
            for j in i + 1..k {
                edges.push((base + i, base + j, 1.0));
            }
        }
    }
    edges.push((0, k, 1.0));
    Graph::from_edges(2 * k as usize, edges).unwrap()
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn centroid(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len() as f64;
    let s = points.iter().fold([0.0; 2], |s, p| [s[0] + p[0], s[1] + p[1]]);
    [s[0] / n, s[1] / n]
}

/// Mean distance over the pairs within `points`.
fn mean_pair_distance(points: &[[f64; 2]]) -> f64 {
    let mut sum = 0.0;
    let mut pairs = 0;
    for (i, p) in points.iter().enumerate() {
        for q in &points[i + 1..] {
            sum += distance(*p, *q);
            pairs += 1;
        }
    }
    sum / pairs as f64
}

#[test]
fn two_cliques_joined_by_one_edge_separate() {
    let k = 20;
    let g = two_cliques(k as u32);
    // LinLog's logarithmic attraction holds a clique less tightly: 0.065 and 0.195 measured.
    for (lin_log, max_ratio) in [(false, 0.1), (true, 0.25)] {
        let params = ForceAtlas2Params { iterations: 300, lin_log, ..ForceAtlas2Params::default() };
        let out = layout(&g, &params, |_, _| {}).unwrap();
        let (a, b) = out.positions.split_at(k);
        let intra = 0.5 * (mean_pair_distance(a) + mean_pair_distance(b));
        let inter = distance(centroid(a), centroid(b));
        eprintln!("lin_log {lin_log}: mean intra-cluster distance {intra:.3}, centroid distance {inter:.3}");
        assert!(intra < max_ratio * inter, "lin_log {lin_log}: intra {intra} vs inter {inter}");
    }
}

#[test]
fn coincident_nodes_stay_finite() {
    let g = common::random_graph(300, 900, 5);
    let spread = flypipe_layout::initial_positions(300, 2);
    // Every node on one spot (the origin, where gravity has no direction either) ...
    let all_at_origin = vec![[0.0, 0.0]; 300];
    // ... and groups of ten nodes sharing a spot, neighbours among them.
    let groups: Vec<[f64; 2]> = (0..300).map(|i| spread[i / 10]).collect();
    for start in [all_at_origin, groups] {
        for (lin_log, strong_gravity) in [(false, false), (true, true)] {
            let params = ForceAtlas2Params { iterations: 100, lin_log, strong_gravity, ..ForceAtlas2Params::default() };
            let mut run = ForceAtlas2::with_positions(&g, &params, start.clone()).unwrap();
            run.run(|_, _| {});
            assert!(run.global_speed().is_finite(), "speed {}", run.global_speed());
            for (i, p) in run.positions().iter().enumerate() {
                assert!(p[0].is_finite() && p[1].is_finite(), "node {i} at {p:?} (lin_log {lin_log})");
            }
        }
    }
}

#[test]
fn isolated_nodes_are_held_by_gravity_and_progress_is_reported() {
    // Nodes 3..50 have no edge: repulsion pushes them out, gravity holds them.
    let g = Graph::from_edges(50, [(0, 1, 1.0), (1, 2, 1.0)]).unwrap();
    let params = ForceAtlas2Params { iterations: 200, ..ForceAtlas2Params::default() };
    let mut calls = Vec::new();
    let out = layout(&g, &params, |done, total| calls.push((done, total))).unwrap();
    assert_eq!(calls, (1..=200).map(|i| (i, 200)).collect::<Vec<_>>());
    assert_eq!(out.iterations, 200);
    let radius = out.positions.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    assert!(radius.is_finite() && radius < 1e3, "largest distance from the origin {radius}");
}

#[test]
fn bad_positions_and_params_are_errors() {
    let g = Graph::from_edges(3, [(0, 1, 1.0)]).unwrap();
    let p = ForceAtlas2Params::default();
    let e = ForceAtlas2::with_positions(&g, &p, vec![[0.0; 2]; 2]).unwrap_err().to_string();
    assert!(e.contains("2 initial positions for 3 nodes"), "{e}");
    let e = ForceAtlas2::with_positions(&g, &p, vec![[0.0, f64::NAN]; 3]).unwrap_err().to_string();
    assert!(e.contains("node 0"), "{e}");
    let bad = ForceAtlas2Params { theta: -1.0, ..p.clone() };
    let e = ForceAtlas2::new(&g, &bad).unwrap_err().to_string();
    assert!(e.contains("forceatlas2.theta = -1"), "{e}");
    let bad = ForceAtlas2Params { jitter_tolerance: 0.0, ..p };
    assert!(ForceAtlas2::new(&g, &bad).is_err());
}
