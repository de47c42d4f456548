//! What the stages that put a policy (or the expert) into the walking world read first from
//! their job, written once: the model stages' matrix values (`il`, `ppo`, `eval`), the IL
//! policy a later stage starts from (`ppo`, `eval`), and the world's inputs, the calibration and
//! the task set-up beside the rollouts (`il`, `ppo`, `eval`, `eval_expert`).

use anyhow::{ensure, Result};
use flypipe_nn::checkpoint::Trained;
use flypipe_sim::calibrate::Calibration;
use flypipe_sim::world::{BankConfig, EnvSpec, World};
use flypipe_stage::Job;
use std::path::{Path, PathBuf};

/// The model stages' matrix values: the model's name (`model`) and the seed (`seed`).
pub fn model_and_seed(job: &Job) -> Result<(String, u64)> {
    Ok((job.matrix_value("model")?, job.matrix_value("seed")?))
}

/// The IL policy a later stage starts from: the `il` input's `policy` checkpoint on its graph
/// (from the `connectome` and `controls` inputs), and the `il` folder.
pub fn trained_il(job: &Job) -> Result<(PathBuf, Trained)> {
    trained_from(job, "il")
}

/// The `policy` checkpoint of the input from `stage` (e.g. `il`, `flight_il`) on its graph, and
/// that input's folder.
pub fn trained_from(job: &Job, stage: &str) -> Result<(PathBuf, Trained)> {
    let il_dir = job.input(stage)?.to_path_buf();
    let trained = Trained::open(&il_dir, "policy", job.input("connectome")?, job.input("controls")?)?;
    Ok((il_dir, trained))
}

/// What identifies a job's run beyond the training parameters, for its resume snapshot: its
/// parameters, matrix values, input hashes and environment facts (JSON). A snapshot written
/// under another key is ignored.
pub fn resume_key(job: &Job) -> Result<String> {
    let inputs: Vec<(&String, Vec<&str>)> = job.inputs.iter().map(|(k, v)| (k, v.iter().map(|i| i.hash.as_str()).collect())).collect();
    Ok(serde_json::to_string(&serde_json::json!({"params": job.params, "matrix": job.matrix, "inputs": inputs, "env": job.env}))?)
}

/// The test hook `var` (e.g. `FLYPIPE_PPO_STOP_AFTER_SEGMENT=k`): stop right after snapshot
/// `k` of the loop's `what` (`an epoch`, `a segment`), as a killed run would; `None` when unset.
pub fn stop_after(var: &str, what: &str) -> Result<Option<usize>> {
    use anyhow::Context;
    match std::env::var(var) {
        Ok(v) => Ok(Some(v.parse::<usize>().with_context(|| format!("{var}={v}: not {what} number"))?)),
        Err(_) => Ok(None),
    }
}

/// What the walking world is built from, as the rollouts were made.
pub struct WorldInputs {
    /// flygym's data files under the project.
    pub flygym: PathBuf,
    /// The `calibrate` input's calibration.
    pub cal: Calibration,
    /// The task set-up the rollouts wrote (`env.json` of the `rollouts` input).
    pub spec: EnvSpec,
}

impl WorldInputs {
    /// Reads them from the job's `calibrate` and `rollouts` inputs.
    pub fn read(job: &Job) -> Result<WorldInputs> {
        Ok(WorldInputs { flygym: flypipe_sim::flygym_data_dir(&job.project_dir)?, cal: Calibration::read(job.input("calibrate")?)?, spec: EnvSpec::read(job.input("rollouts")?)? })
    }

    /// The world, its starts from `bank`, built on `threads` threads.
    pub fn build(self, bank: &BankConfig, threads: usize) -> Result<World> {
        World::build(Path::new(&self.flygym), self.cal, self.spec, bank, threads)
    }
}

/// Refuses a policy of `obs_dim -> act_dim` that does not fit the world's task (`what` names it).
pub fn ensure_fits(world: &World, obs_dim: usize, act_dim: usize, what: &str) -> Result<()> {
    ensure!(
        obs_dim == world.obs_dim() && act_dim == world.act_dim(),
        "the {what} ({obs_dim} -> {act_dim}) does not fit the rollouts' task ({} -> {})",
        world.obs_dim(),
        world.act_dim()
    );
    Ok(())
}
