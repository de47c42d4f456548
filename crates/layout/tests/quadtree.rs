//! Barnes-Hut repulsion against the exact O(n^2) sum.

mod common;

use flypipe_layout::{initial_positions, QuadTree};

/// `k_r m_i m_j / d` away from every other node, summed pair by pair.
fn exact_repulsion(points: &[[f64; 2]], masses: &[f64], k_r: f64) -> Vec<[f64; 2]> {
    points
        .iter()
        .zip(masses)
        .map(|(p, &m)| {
            let mut f = [0.0; 2];
            for (q, &mq) in points.iter().zip(masses) {
                let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
                let d2 = dx * dx + dy * dy;
                if d2 > 0.0 {
                    f[0] += k_r * m * mq * dx / d2;
                    f[1] += k_r * m * mq * dy / d2;
                }
            }
            f
        })
        .collect()
}

/// The positions, masses (degree + 1) and exact forces of a 600-node random graph.
fn setup() -> (Vec<[f64; 2]>, Vec<f64>, Vec<[f64; 2]>) {
    let g = common::random_graph(600, 1500, 7);
    let points = initial_positions(g.node_count(), 3);
    let masses: Vec<f64> = (0..g.node_count()).map(|i| (g.degree(i) + 1) as f64).collect();
    let exact = exact_repulsion(&points, &masses, 2.0);
    (points, masses, exact)
}

/// Per-node relative errors |F_bh - F_exact| / |F_exact| (ascending), and the relative error of
/// all forces together, ||F_bh - F_exact|| / ||F_exact|| over the concatenated vectors.
fn errors(tree: &QuadTree, points: &[[f64; 2]], masses: &[f64], exact: &[[f64; 2]], theta: f64) -> (Vec<f64>, f64) {
    let mut per_node = Vec::with_capacity(points.len());
    let (mut diff2, mut norm2) = (0.0, 0.0);
    for ((p, &m), e) in points.iter().zip(masses).zip(exact) {
        let f = tree.repulsion(*p, m, 2.0, theta);
        let d2 = (f[0] - e[0]).powi(2) + (f[1] - e[1]).powi(2);
        let e2 = e[0] * e[0] + e[1] * e[1];
        per_node.push((d2 / e2).sqrt());
        diff2 += d2;
        norm2 += e2;
    }
    per_node.sort_by(f64::total_cmp);
    (per_node, (diff2 / norm2).sqrt())
}

#[test]
fn theta_zero_is_the_exact_sum() {
    let (points, masses, exact) = setup();
    let tree = QuadTree::build(&points, &masses);
    assert!(tree.cell_count() > 50, "a real tree, not one leaf: {} cells", tree.cell_count());
    let (per_node, _) = errors(&tree, &points, &masses, &exact, 0.0);
    let worst = per_node[per_node.len() - 1];
    assert!(worst < 1e-6, "largest relative error at theta = 0: {worst:e}");
}

#[test]
fn theta_1_2_is_within_a_few_percent() {
    let (points, masses, exact) = setup();
    let tree = QuadTree::build(&points, &masses);
    let (per_node, overall) = errors(&tree, &points, &masses, &exact, 1.2);
    let quantile = |q: f64| per_node[((per_node.len() - 1) as f64 * q) as usize];
    // Measured: 1.0% overall; per node median 0.9%, p90 2.4%, p99 7.6%, max 23% (a node whose
    // forces nearly cancel).
    assert!(overall < 0.03, "overall relative error at theta = 1.2: {overall}");
    assert!(quantile(0.9) < 0.05, "90% of the nodes within 5%: {}", quantile(0.9));
    // And it is an approximation: not the exact sum.
    assert!(overall > 1e-6, "theta = 1.2 should approximate: {overall:e}");
}

#[test]
fn coincident_points_exert_no_force_and_build_a_finite_tree() {
    // 50 points on one spot, 50 spread around it, one far away.
    let mut points = vec![[1.5, -2.0]; 50];
    points.extend(initial_positions(50, 1));
    points.push([1e6, 1e6]);
    let masses = vec![3.0; points.len()];
    let tree = QuadTree::build(&points, &masses);
    let exact = exact_repulsion(&points, &masses, 2.0);
    for theta in [0.0, 1.2] {
        for (p, e) in points.iter().zip(&exact) {
            let f = tree.repulsion(*p, 3.0, 2.0, theta);
            assert!(f[0].is_finite() && f[1].is_finite(), "theta {theta}: force {f:?} at {p:?}");
            if theta == 0.0 {
                let err = ((f[0] - e[0]).powi(2) + (f[1] - e[1]).powi(2)).sqrt();
                assert!(err <= 1e-6 * e[0].hypot(e[1]), "theta 0 at {p:?}: {f:?} vs {e:?}");
            }
        }
    }
    // All points on one spot: one leaf, no force anywhere.
    let same = vec![[0.25, 0.25]; 1000];
    let tree = QuadTree::build(&same, &vec![1.0; 1000]);
    assert_eq!(tree.cell_count(), 1);
    assert_eq!(tree.repulsion([0.25, 0.25], 1.0, 2.0, 1.2), [0.0, 0.0]);
}

#[test]
fn rebuilding_from_the_last_order_gives_the_same_tree() {
    let (points, masses, _) = setup();
    let tree = QuadTree::build(&points, &masses);
    // Every point moved a little, as between two iterations; a few swapped places.
    let mut moved: Vec<[f64; 2]> =
        points.iter().enumerate().map(|(i, p)| [p[0] + 0.01 * (i % 7) as f64, p[1] - 0.02 * (i % 3) as f64]).collect();
    moved.swap(0, 599);
    moved.swap(17, 301);
    let rebuilt = tree.rebuild(&moved, &masses);
    assert_eq!(rebuilt, QuadTree::build(&moved, &masses));
    assert_ne!(rebuilt, tree);
}
