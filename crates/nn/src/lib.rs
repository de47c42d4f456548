//! The models of the study and their training, on libtorch (through `tch`).
//!
//! - [`sparse`]: the fixed sparse product `W · H` with a precomputed-`W^T` backward;
//! - [`fused`]: a linear layer fused with its bias and activation (FlyGM's `f_psi`);
//! - [`memory`]: keep freed memory for reuse (large tensors without page faults);
//! - [`graph`]: a graph folder (from the `connectome` or `controls` stage) made ready for the model;
//! - [`running_norm`], [`layers`]: observation normalisation; linear layers and the Gaussian head;
//! - [`flygm`]: the connectome graph model (paper Sec. 3.1, Alg. 1);
//! - [`gnn`]: the standard GNN layers of App. H (GCN, EdgeConv, GAT, GraphSAGE, PNA) and their memory budget;
//! - [`mlp`], [`snn`]: the baselines (paper Sec. 4.1, App. F);
//! - [`policy`]: the one interface all of them expose, their configs and the study's variants;
//! - [`gaussian`]: the policies' output distribution (log-density, entropy, seeded sampling);
//! - [`state`]: selecting and joining recurrent states by environment (replaying sequences);
//! - [`critic`]: PPO's value network;
//! - [`device`]: the `device` parameter (cpu, cuda, cuda:N), synchronisation and accelerator memory;
//! - [`checkpoint`]: safetensors weights + JSON config;
//! - [`optim`]: AdamW with saveable state, gradient-norm clipping;
//! - [`rng`], [`schedule`], [`logs`], [`snapshot`]: what the training loops share: the seeded
//!   generator, learning-rate schedules, Parquet logs, atomic resume snapshots;
//! - [`roofline`]: the FLOPs and bytes of one FlyGM training update, counted from its shapes;
//! - [`il`]: the imitation-learning loss and training loop (paper Sec. 3.2, App. A, E), resumable.
//!
//! ```no_run
//! use flypipe_nn::{checkpoint, models, policy::{self, Policy}};
//! # fn f(cfg: policy::PolicyConfig, obs: tch::Tensor) -> anyhow::Result<()> {
//! let mut p = models::build(&cfg, None, 0)?;      // an MLP or SNN config; FlyGM also takes a graph
//! p.reset();                                       // start of an episode
//! let g = p.step(&obs);                            // obs [B, obs_dim] -> N(g.mean, g.std)
//! checkpoint::save(p.as_ref(), std::path::Path::new("out"), "policy")?;
//! # Ok(()) }
//! ```

#![deny(missing_docs)]

pub mod checkpoint;
pub mod critic;
pub mod device;
mod fnv;
pub mod flygm;
pub mod fused;
pub mod gaussian;
pub mod gnn;
pub mod graph;
pub mod il;
pub mod layers;
pub mod logs;
pub mod memory;
pub mod mlp;
pub mod optim;
pub mod policy;
pub mod replica;
pub mod model_config;
pub mod models;
pub mod roofline;
pub mod rng;
pub mod running_norm;
pub mod schedule;
mod shim;
pub mod snapshot;
pub mod snn;
pub mod sparse;
pub mod state;

pub use policy::{Gaussian, Policy, PolicyConfig};
pub use sparse::SparseMatrix;
