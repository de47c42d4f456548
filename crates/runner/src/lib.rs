//! flypipe's runner as a library: the pipeline file, the instance graph, cache keys, the
//! content-addressed store, stage execution (here, or as Slurm jobs: [`executor`], [`slurm`],
//! [`slurm_run`], [`task`]) and the commands built on them.
//!
//! The binary `flypipe` (src/main.rs) is a thin command-line layer over [`commands`].

#![deny(missing_docs)]

pub mod graph;
pub mod config_error;
pub mod pipeline;
pub mod experiment;
pub mod experiment_inputs;
pub mod value;
pub mod range;
pub mod code_id;
pub mod env_facts;
pub mod hash;
pub mod key;
pub mod lock;
pub mod store;
pub mod exec;
pub mod executor;
pub mod slurm;
pub mod slurm_run;
pub mod task;
pub mod instance_build;
pub mod lockfile;
pub mod publish;
pub mod project;
pub mod run;
pub mod ui;
pub mod status;
pub mod commands;
