//! ForceAtlas2 (Jacomy, Venturini, Heymann and Bastian 2014, PLoS ONE 9(6): e98679) with a
//! Barnes-Hut quadtree, parallel over nodes with rayon and deterministic: the seed and the
//! parameters fix the output bit for bit, whatever the number of threads.
//!
//! # The model
//! Every node n has mass deg(n) + 1 (its degree in the undirected graph, plus one) and feels,
//! per iteration:
//! - repulsion from every other node, `k_r (deg_i + 1)(deg_j + 1) / d` along the line between
//!   them (`scaling_ratio` = k_r), summed with a Barnes-Hut quadtree rebuilt each iteration: a
//!   cell whose size is below `theta` times its distance acts as one body of its total mass at
//!   its centre of mass ([`QuadTree`]);
//! - attraction along each edge, `w^delta d` (linear) or `w^delta log(1 + d)` (LinLog mode),
//!   with w the edge weight and delta the `edge_weight_influence`;
//! - gravity towards the origin, `k_g (deg + 1)`, or `k_g (deg + 1) d` in strong-gravity mode.
//!
//! Nodes then move by their force times a per-node speed
//! `s(n) = s(G) / (1 + sqrt(s(G) swg(n)))`, where the swinging `swg(n) = (deg + 1) |F_t - F_{t-1}|`
//! measures how much a node's force changed direction. The global speed s(G) follows
//! `tau * traction(G) / swinging(G)` (traction: `(deg + 1) |F_t + F_{t-1}| / 2`, both summed over
//! nodes), rising by at most 50% per iteration; `tau` (`jitter_tolerance`) sets how much
//! swinging is tolerated. The speed rule is Gephi's implementation of the paper (ForceAtlas2.java),
//! with its size-dependent jitter tolerance and speed efficiency.
//!
//! # Determinism
//! The quadtree is built sequentially, then read immutably: each node's repulsion is one walk of
//! the tree in a fixed order, its attraction one pass over its CSR row (both directions stored,
//! neighbours ascending), so each node's force is computed independently of the others and of
//! the thread that computes it. The global swinging and traction are summed in fixed-size chunks
//! whose partial sums are added in a fixed order (never rayon's `sum`, whose association depends
//! on how the work was split). Initial positions come from a seeded SplitMix64
//! ([`initial_positions`]). Coincident nodes exert no force on each other.
//!
//! ```
//! use flypipe_layout::{layout, ForceAtlas2Params, Graph};
//! let g = Graph::from_edges(4, [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)])?;
//! let params = ForceAtlas2Params { iterations: 50, ..ForceAtlas2Params::default() };
//! let out = layout(&g, &params, |_done, _total| {})?;
//! assert_eq!(out.positions.len(), 4);
//! # anyhow::Ok(())
//! ```

#![deny(missing_docs)]

mod forceatlas2;
mod graph;
mod quadtree;
mod rng;

pub use forceatlas2::{initial_positions, layout, ForceAtlas2, ForceAtlas2Params, Layout, StepTimes};
pub use graph::Graph;
pub use quadtree::QuadTree;
pub use rng::SplitMix64;
