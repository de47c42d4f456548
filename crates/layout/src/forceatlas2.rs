//! ForceAtlas2's forces, adaptive speed and iteration loop.

use crate::graph::Graph;
use crate::quadtree::QuadTree;
use crate::rng::SplitMix64;
use anyhow::{bail, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Nodes per partial sum of the global swinging and traction: the chunks and the order their
/// sums are added in are fixed, so the totals do not depend on how rayon splits the work.
const SUM_CHUNK: usize = 4096;

/// ForceAtlas2's settings. Defaults ([`Default`]) are Gephi's for graphs of 100 nodes or more,
/// with 400 iterations (our choice: minutes at 139k nodes on 2 cores, see the crate's bench).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceAtlas2Params {
    /// Iterations to run. Default 400.
    pub iterations: usize,
    /// Barnes-Hut accuracy: a cell counts as one body when its size is below `theta` times its
    /// distance; 0 is exact (O(n^2)), larger is faster and coarser. Keep it below 2, where a
    /// node's own cell is always opened. Default 1.2 (Gephi).
    pub theta: f64,
    /// k_r, the repulsion's scale (larger spreads the layout). Default 2.0 (Gephi, >= 100 nodes).
    pub scaling_ratio: f64,
    /// k_g, the pull towards the origin. Default 1.0 (Gephi).
    pub gravity: f64,
    /// Gravity `k_g (deg + 1) d` growing with the distance d from the origin instead of the
    /// constant `k_g (deg + 1)`. Default false (Gephi).
    pub strong_gravity: bool,
    /// delta: an edge of weight w attracts with weight `w^delta` (0 ignores weights). Default 1.0
    /// (Gephi).
    pub edge_weight_influence: f64,
    /// tau: how much swinging the adaptive speed tolerates; higher is faster and less precise.
    /// Default 1.0 (Gephi).
    pub jitter_tolerance: f64,
    /// LinLog mode: attraction `w log(1 + d)` instead of `w d` (tighter clusters). Default false
    /// (Gephi).
    pub lin_log: bool,
    /// Seed of the initial positions. Default 0.
    pub seed: u64,
}

impl Default for ForceAtlas2Params {
    fn default() -> Self {
        ForceAtlas2Params {
            iterations: 400,
            theta: 1.2,
            scaling_ratio: 2.0,
            gravity: 1.0,
            strong_gravity: false,
            edge_weight_influence: 1.0,
            jitter_tolerance: 1.0,
            lin_log: false,
            seed: 0,
        }
    }
}

impl ForceAtlas2Params {
    /// Checks the ranges: `theta`, `gravity` finite and >= 0; `scaling_ratio`,
    /// `jitter_tolerance` finite and > 0; `edge_weight_influence` finite.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            ("theta", self.theta, self.theta >= 0.0),
            ("gravity", self.gravity, self.gravity >= 0.0),
            ("scaling_ratio", self.scaling_ratio, self.scaling_ratio > 0.0),
            ("jitter_tolerance", self.jitter_tolerance, self.jitter_tolerance > 0.0),
            ("edge_weight_influence", self.edge_weight_influence, true),
        ];
        for (name, value, in_range) in checks {
            if !(value.is_finite() && in_range) {
                bail!("forceatlas2.{name} = {value} is out of range");
            }
        }
        Ok(())
    }
}

/// Wall time of one iteration's phases.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Building the quadtree (sequential).
    pub tree: Duration,
    /// Barnes-Hut repulsion of every node.
    pub repulsion: Duration,
    /// Attraction along the edges and gravity.
    pub attraction: Duration,
    /// Swinging, traction, the speed update and moving the nodes.
    pub update: Duration,
}

impl StepTimes {
    /// The sum of the phases.
    pub fn total(&self) -> Duration {
        self.tree + self.repulsion + self.attraction + self.update
    }
}

/// Positions uniform in a square of side sqrt(n) centred on the origin (one node per unit of
/// area), a pure function of `n` and `seed`.
pub fn initial_positions(n: usize, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = SplitMix64::new(seed);
    let side = (n as f64).sqrt();
    (0..n).map(|_| [(rng.uniform() - 0.5) * side, (rng.uniform() - 0.5) * side]).collect()
}

/// A ForceAtlas2 run in progress over one graph.
#[derive(Debug, Clone)]
pub struct ForceAtlas2<'g> {
    graph: &'g Graph,
    params: ForceAtlas2Params,
    positions: Vec<[f64; 2]>,
    /// deg + 1 per node.
    mass: Vec<f64>,
    /// `w^delta` per CSR entry of the graph.
    attraction_weight: Vec<f64>,
    force: Vec<[f64; 2]>,
    previous_force: Vec<[f64; 2]>,
    /// The last iteration's tree, whose order the next one is sorted from.
    tree: Option<QuadTree>,
    speed: f64,
    speed_efficiency: f64,
    iteration: usize,
}

impl<'g> ForceAtlas2<'g> {
    /// Starts from [`initial_positions`] drawn with `params.seed`.
    pub fn new(graph: &'g Graph, params: &ForceAtlas2Params) -> Result<ForceAtlas2<'g>> {
        ForceAtlas2::with_positions(graph, params, initial_positions(graph.node_count(), params.seed))
    }

    /// Starts from the given positions (one per node, finite).
    pub fn with_positions(
        graph: &'g Graph,
        params: &ForceAtlas2Params,
        positions: Vec<[f64; 2]>,
    ) -> Result<ForceAtlas2<'g>> {
        params.validate()?;
        let n = graph.node_count();
        if positions.len() != n {
            bail!("{} initial positions for {n} nodes", positions.len());
        }
        if let Some(i) = positions.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            bail!("initial position of node {i} is not finite: {:?}", positions[i]);
        }
        let delta = params.edge_weight_influence;
        let attraction_weight = graph
            .all_weights()
            .iter()
            .map(|&w| {
                if delta == 0.0 {
                    1.0
                } else if delta == 1.0 {
                    w
                } else {
                    w.powf(delta)
                }
            })
            .collect();
        Ok(ForceAtlas2 {
            graph,
            params: params.clone(),
            positions,
            mass: (0..n).map(|i| (graph.degree(i) + 1) as f64).collect(),
            attraction_weight,
            force: vec![[0.0; 2]; n],
            previous_force: vec![[0.0; 2]; n],
            tree: None,
            speed: 1.0,
            speed_efficiency: 1.0,
            iteration: 0,
        })
    }

    /// One iteration: forces from the current positions, then the adaptive-speed move.
    pub fn step(&mut self) -> StepTimes {
        let p = &self.params;
        let mut times = StepTimes::default();

        let t = Instant::now();
        let tree = match &self.tree {
            Some(last) => last.rebuild(&self.positions, &self.mass),
            None => QuadTree::build(&self.positions, &self.mass),
        };
        times.tree = t.elapsed();

        let t = Instant::now();
        let repulsion = tree.repulsion_all(p.scaling_ratio, p.theta);
        self.previous_force = std::mem::replace(&mut self.force, repulsion);
        self.tree = Some(tree);
        times.repulsion = t.elapsed();

        let t = Instant::now();
        let (graph, weight, positions, mass) = (self.graph, &self.attraction_weight, &self.positions, &self.mass);
        self.force.par_iter_mut().enumerate().for_each(|(i, f)| {
            let [x, y] = positions[i];
            let row = graph.offsets()[i]..graph.offsets()[i + 1];
            for (&j, &w) in graph.neighbors(i).iter().zip(&weight[row]) {
                let [qx, qy] = positions[j as usize];
                let (dx, dy) = (qx - x, qy - y);
                let scale = if p.lin_log {
                    let d = (dx * dx + dy * dy).sqrt();
                    if d > 0.0 {
                        w * d.ln_1p() / d
                    } else {
                        0.0
                    }
                } else {
                    w
                };
                f[0] += scale * dx;
                f[1] += scale * dy;
            }
            let d = (x * x + y * y).sqrt();
            if d > 0.0 {
                let g = if p.strong_gravity { p.gravity * mass[i] } else { p.gravity * mass[i] / d };
                f[0] -= g * x;
                f[1] -= g * y;
            }
        });
        times.attraction = t.elapsed();

        let t = Instant::now();
        self.adjust_speed();
        let (mass, force, previous, speed) = (&self.mass, &self.force, &self.previous_force, self.speed);
        self.positions.par_iter_mut().enumerate().for_each(|(i, pos)| {
            let swinging = mass[i] * norm(force[i], previous[i], -1.0);
            let factor = speed / (1.0 + (speed * swinging).sqrt());
            pos[0] += force[i][0] * factor;
            pos[1] += force[i][1] * factor;
        });
        times.update = t.elapsed();
        self.iteration += 1;
        times
    }

    /// Gephi's adaptive global speed (ForceAtlas2.java, Gephi 0.10), which refines the paper's
    /// `s(G) = tau * traction(G) / swinging(G)` (rising by at most 50% per iteration) with a
    /// jitter tolerance scaled to the graph's size and a slowly adapted speed efficiency.
    fn adjust_speed(&mut self) {
        let (swinging, traction) = self.swinging_and_traction();
        if swinging <= 0.0 {
            // No force changed: nothing to adapt to (and 0 / 0 would poison the speed).
            return;
        }
        let n = self.positions.len() as f64;
        let tau = self.params.jitter_tolerance;
        let estimated_optimal = 0.05 * n.sqrt();
        let min_jt = estimated_optimal.sqrt();
        let max_jt = 10.0f64;
        let mut jt = tau * min_jt.max(max_jt.min(estimated_optimal * traction / (n * n)));
        let min_efficiency = 0.05;
        if swinging > 2.0 * traction {
            if self.speed_efficiency > min_efficiency {
                self.speed_efficiency *= 0.5;
            }
            jt = jt.max(tau);
        }
        let target = jt * self.speed_efficiency * traction / swinging;
        if swinging > jt * traction {
            if self.speed_efficiency > min_efficiency {
                self.speed_efficiency *= 0.7;
            }
        } else if self.speed < 1000.0 {
            self.speed_efficiency *= 1.3;
        }
        let max_rise = 0.5;
        self.speed += (target - self.speed).min(max_rise * self.speed);
    }

    /// `sum_i (deg_i + 1) |F_i - F'_i|` and `sum_i (deg_i + 1) |F_i + F'_i| / 2` over this and the
    /// previous iteration's forces, in fixed chunks added in a fixed order.
    fn swinging_and_traction(&self) -> (f64, f64) {
        let partial: Vec<(f64, f64)> = self
            .mass
            .par_chunks(SUM_CHUNK)
            .zip(self.force.par_chunks(SUM_CHUNK))
            .zip(self.previous_force.par_chunks(SUM_CHUNK))
            .map(|((m, f), g)| {
                m.iter().zip(f).zip(g).fold((0.0, 0.0), |(s, t), ((&m, &f), &g)| {
                    (s + m * norm(f, g, -1.0), t + m * 0.5 * norm(f, g, 1.0))
                })
            })
            .collect();
        partial.iter().fold((0.0, 0.0), |(s, t), &(a, b)| (s + a, t + b))
    }

    /// Runs the iterations left of `params.iterations`, calling `progress(done, total)` after each.
    pub fn run(&mut self, mut progress: impl FnMut(usize, usize)) {
        while self.iteration < self.params.iterations {
            self.step();
            progress(self.iteration, self.params.iterations);
        }
    }

    /// Current positions, one per node.
    pub fn positions(&self) -> &[[f64; 2]] {
        &self.positions
    }

    /// The positions, consuming the run.
    pub fn into_positions(self) -> Vec<[f64; 2]> {
        self.positions
    }

    /// The current global speed s(G).
    pub fn global_speed(&self) -> f64 {
        self.speed
    }

    /// Iterations done so far.
    pub fn iteration(&self) -> usize {
        self.iteration
    }
}

/// `|a + sign * b|`.
fn norm(a: [f64; 2], b: [f64; 2], sign: f64) -> f64 {
    let (x, y) = (a[0] + sign * b[0], a[1] + sign * b[1]);
    (x * x + y * y).sqrt()
}

/// The result of [`layout`].
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// One position per node.
    pub positions: Vec<[f64; 2]>,
    /// Iterations run.
    pub iterations: usize,
    /// The global speed after the last iteration.
    pub global_speed: f64,
}

/// Lays out `graph` with `params` from seeded initial positions, calling
/// `progress(done, total)` after every iteration. Runs on the current rayon pool; the result
/// is the same bit for bit on any number of threads.
pub fn layout(graph: &Graph, params: &ForceAtlas2Params, progress: impl FnMut(usize, usize)) -> Result<Layout> {
    let mut run = ForceAtlas2::new(graph, params)?;
    run.run(progress);
    let (iterations, global_speed) = (run.iteration(), run.global_speed());
    Ok(Layout { positions: run.into_positions(), iterations, global_speed })
}
