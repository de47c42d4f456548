//! ForceAtlas2 at the full FlyWire size: `cargo bench -p flypipe-layout` (threads: rayon's
//! default, one per core, or `RAYON_NUM_THREADS`; iterations timed: `FLYPIPE_BENCH_ITERS`,
//! default 20).
//!
//! The graph: 139,255 nodes (the v783 proofread neurons) and 350,000 undirected edges. The
//! notes (shared/notes/flywire.md) give 2,700,513 pairs with >= 5 synapses but no count above
//! 25 (the figure's threshold), so the edge count is an estimate between two extrapolations:
//! the repository's synthetic stand-in keeps 8.6% of its >= 5 pairs above 25 (demo profile:
//! 3,147 of 36,804; 3,111 undirected), ~230,000 undirected edges at v783 scale; a power-law
//! tail through the v783 fractions of pairs with >= 1 and >= 5 synapses (100%, 17.9%) gives
//! ~460,000 pairs, ~430,000 undirected at reciprocity 0.14. Endpoints are drawn Chung-Lu style
//! with weights `(i + 1)^(-1/2)`, i.e. expected degrees following a power law of exponent 3
//! (the notes: node strength roughly power-law, exponent ~3), which puts the largest degree at
//! 947 and leaves 4,441 nodes (3%) isolated; edge weights (synapse counts) are Pareto above 25
//! with tail exponent 2. All from a fixed seed.

use flypipe_layout::{ForceAtlas2, ForceAtlas2Params, Graph, SplitMix64, StepTimes};
use std::collections::HashSet;
use std::time::{Duration, Instant};

const NODES: usize = 139_255;
const EDGES: usize = 350_000;
const SEED: u64 = 0;

/// The synthetic kept graph described in the module documentation.
fn synthetic_graph() -> Graph {
    let mut rng = SplitMix64::new(SEED);
    let mut cumulative = Vec::with_capacity(NODES);
    let mut total = 0.0;
    for i in 0..NODES {
        total += 1.0 / ((i + 1) as f64).sqrt();
        cumulative.push(total);
    }
    let draw = |rng: &mut SplitMix64| {
        let u = rng.uniform() * total;
        cumulative.partition_point(|&c| c <= u).min(NODES - 1) as u32
    };
    let mut seen = HashSet::with_capacity(EDGES);
    let mut edges = Vec::with_capacity(EDGES);
    while edges.len() < EDGES {
        let (i, j) = (draw(&mut rng), draw(&mut rng));
        if i != j && seen.insert((i.min(j), i.max(j))) {
            let synapses = (25.0 / (1.0 - rng.uniform()).sqrt()).floor() + 1.0;
            edges.push((i, j, synapses));
        }
    }
    Graph::from_edges(NODES, edges).expect("a valid graph")
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

fn main() {
    let iterations: usize = match std::env::var("FLYPIPE_BENCH_ITERS") {
        Ok(v) => v.parse().expect("FLYPIPE_BENCH_ITERS: a whole number of iterations"),
        Err(_) => 20,
    };
    let t = Instant::now();
    let graph = synthetic_graph();
    let build = t.elapsed();
    let degrees: Vec<usize> = (0..graph.node_count()).map(|i| graph.degree(i)).collect();
    let isolated = degrees.iter().filter(|&&d| d == 0).count();
    println!(
        "graph: {} nodes, {} undirected edges, max degree {}, {} isolated; built in {:.2} s",
        graph.node_count(),
        graph.edge_count(),
        degrees.iter().max().unwrap_or(&0),
        isolated,
        secs(build)
    );
    println!("threads: {}", rayon::current_num_threads());

    let params = ForceAtlas2Params::default();
    let mut run = ForceAtlas2::new(&graph, &params).expect("valid parameters");
    let mut sum = StepTimes::default();
    let mut last = StepTimes::default();
    for _ in 0..iterations {
        last = run.step();
        sum.tree += last.tree;
        sum.repulsion += last.repulsion;
        sum.attraction += last.attraction;
        sum.update += last.update;
    }
    let per = |d: Duration| secs(d) / iterations as f64;
    println!(
        "{iterations} iterations, mean s/iteration: total {:.4} = quadtree {:.4} + repulsion {:.4} + attraction/gravity {:.4} + speed/move {:.4}",
        per(sum.total()),
        per(sum.tree),
        per(sum.repulsion),
        per(sum.attraction),
        per(sum.update)
    );
    println!(
        "last iteration: total {:.4} (quadtree {:.4}, repulsion {:.4}); global speed {:.4e}",
        secs(last.total()),
        secs(last.tree),
        secs(last.repulsion),
        run.global_speed()
    );
    println!(
        "projected for the default {} iterations: {:.1} s",
        params.iterations,
        per(sum.total()) * params.iterations as f64
    );
}
