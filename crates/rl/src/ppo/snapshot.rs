//! PPO's resume snapshot: the loop's whole state between segments (weights and normaliser,
//! both optimisers, the sampling generator, the reward normaliser with its running returns, the
//! schedules, the logs) and the running episodes, written at every segment's end and read at a
//! resume ([`flypipe_nn::snapshot`] does the atomic files).

use super::PpoParams;
use crate::env::EnvCarry;
use crate::logs::{self, EpisodeLog, UpdateLog};
use crate::reward_norm::RewardNorm;
use anyhow::{ensure, Context, Result};
use flypipe_nn::critic::ValueNet;
use flypipe_nn::optim::AdamW;
use flypipe_nn::rng::Rng;
use flypipe_nn::schedule::Plateau;
use flypipe_nn::{checkpoint, snapshot, Policy};
use serde_json::json;
use std::path::{Path, PathBuf};
use tch::{Kind, Tensor};

/// The loop's state between iterations (what the snapshot holds besides the networks).
pub(super) struct LoopState {
    pub(super) segment: usize,
    pub(super) iteration: usize,
    pub(super) env_steps: usize,
    pub(super) rng: Rng,
    pub(super) reward_norm: RewardNorm,
    pub(super) plateau: Plateau,
    pub(super) plateau_lr: f64,
    pub(super) updates: Vec<UpdateLog>,
    pub(super) episodes: Vec<EpisodeLog>,
    pub(super) checkpoints: Vec<(usize, PathBuf)>,
    /// Each environment's return so far in its running episode.
    pub(super) ep_ret: Vec<f64>,
}

/// The running episodes a resume snapshot hands over: the environments' carry and the
/// recurrent states of the policy and the reference (empty for a model without state).
pub(super) struct Running {
    pub(super) env: EnvCarry,
    pub(super) policy: Vec<Tensor>,
    pub(super) reference: Vec<Tensor>,
}

/// Name and format of the snapshot files ([`flypipe_nn::snapshot`]).
pub const SNAPSHOT: &str = "ppo_resume";
/// Format tag of the snapshot.
pub const SNAPSHOT_FORMAT: &str = "flypipe-ppo-resume/2";

pub(super) fn resume_key(extra: &str, policy: &dyn Policy, p: &PpoParams, seed: u64) -> String {
    let head = json!({"format": SNAPSHOT_FORMAT, "extra": extra, "params": p, "config": policy.config(), "graph": policy.graph_fingerprint(), "seed": seed, "torch_threads": tch::get_num_threads()});
    digest(head.to_string().as_bytes())
}

/// FNV-1a of `b` as hex: a stable digest of the run's identity (not a security hash).
fn digest(b: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &x in b {
        h ^= x as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn f64_tensor(v: &[f64]) -> Tensor {
    Tensor::from_slice(v)
}

#[allow(clippy::too_many_arguments)]
pub(super) fn save_snapshot(dir: &Path, key: &str, st: &LoopState, running: &Running, policy: &dyn Policy, value: &ValueNet, a: &AdamW, c: &AdamW) -> Result<()> {
    let mut tensors: Vec<(String, Tensor)> = checkpoint::named_tensors(policy).into_iter().map(|(k, t)| (format!("policy/{k}"), t)).collect();
    tensors.extend(value.named_tensors());
    tensors.extend(a.state_tensors("actor_adamw/"));
    tensors.extend(c.state_tensors("critic_adamw/"));
    tensors.push(("reward_norm".into(), f64_tensor(&st.reward_norm.to_vec())));
    let (um, _) = logs::updates_matrix(&st.updates);
    tensors.push(("log/updates".into(), f64_tensor(&um)));
    let (em, reasons) = logs::episodes_matrix(&st.episodes);
    tensors.push(("log/episodes".into(), f64_tensor(&em)));
    tensors.push(("running/ep_ret".into(), f64_tensor(&st.ep_ret)));
    tensors.push(("running/env".into(), Tensor::from_slice(&running.env.data)));
    for (k, t) in running.policy.iter().enumerate() {
        tensors.push((format!("running/policy/{k}"), t.shallow_clone()));
    }
    for (k, t) in running.reference.iter().enumerate() {
        tensors.push((format!("running/reference/{k}"), t.shallow_clone()));
    }
    let (best, bad) = st.plateau.state();
    let meta = json!({
        "segment": st.segment, "iteration": st.iteration, "env_steps": st.env_steps,
        "rng": format!("{:016x}", st.rng.state()), "plateau_best": snapshot::f64_bits(best), "plateau_bad": bad,
        "plateau_lr": snapshot::f64_bits(st.plateau_lr), "reasons": reasons,
        "checkpoints": st.checkpoints.iter().map(|(i, p)| json!([i, p.to_string_lossy()])).collect::<Vec<_>>(),
        "running": {"env": running.env.meta, "policy_state": running.policy.len(), "reference_state": running.reference.len()},
    });
    snapshot::save(dir, SNAPSHOT, SNAPSHOT_FORMAT, key, meta, tensors, st.segment)
}

/// Restores the snapshot in `dir` into `st` and the networks and returns its running episodes;
/// `Ok(None)` when there is none. Everything is checked before anything is changed.
pub(super) fn load_snapshot(dir: &Path, key: &str, st: &mut LoopState, policy: &mut dyn Policy, value: &mut ValueNet, a: &mut AdamW, c: &mut AdamW) -> Result<Option<Running>> {
    let Some((meta, t)) = snapshot::load(dir, SNAPSHOT, SNAPSHOT_FORMAT, key)? else { return Ok(None) };
    let get = |k: &str| t.get(k).map(|x| x.shallow_clone());
    let f64s = |k: &str| -> Result<Vec<f64>> { Ok(Vec::<f64>::try_from(t.get(k).with_context(|| format!("no {k}"))?.to_kind(Kind::Double))?) };
    let current = checkpoint::named_tensors(policy);
    for (k, cur) in &current {
        let s = t.get(&format!("policy/{k}")).with_context(|| format!("no policy/{k}"))?;
        ensure!(s.size() == cur.size(), "policy/{k}: shape {:?}, the policy's {:?}", s.size(), cur.size());
    }
    let mut rn = st.reward_norm.clone();
    rn.load_vec(&f64s("reward_norm")?)?;
    let updates = logs::updates_from_matrix(&f64s("log/updates")?)?;
    let reasons: Vec<String> = serde_json::from_value(meta["reasons"].clone()).context("reasons")?;
    let episodes = logs::episodes_from_matrix(&f64s("log/episodes")?, &reasons)?;
    let int = |k: &str| meta[k].as_u64().map(|x| x as usize).with_context(|| format!("no {k}"));
    let ep_ret = f64s("running/ep_ret")?;
    ensure!(ep_ret.len() == st.ep_ret.len(), "running/ep_ret: {} environments, num_envs is {}", ep_ret.len(), st.ep_ret.len());
    let env_data = Vec::<f32>::try_from(t.get("running/env").context("no running/env")?.to_kind(Kind::Float))?;
    let states = |what: &str| -> Result<Vec<Tensor>> {
        let n = meta["running"][format!("{what}_state")].as_u64().with_context(|| format!("no running.{what}_state"))? as usize;
        (0..n).map(|k| t.get(&format!("running/{what}/{k}")).map(|x| x.shallow_clone()).with_context(|| format!("no running/{what}/{k}"))).collect()
    };
    let running = Running { env: EnvCarry { meta: meta["running"]["env"].clone(), data: env_data }, policy: states("policy")?, reference: states("reference")? };
    let (segment, iteration, env_steps) = (int("segment")?, int("iteration")?, int("env_steps")?);
    ensure!(updates.len() == iteration, "the log has {} updates, the snapshot is at iteration {iteration}", updates.len());
    let rng = u64::from_str_radix(meta["rng"].as_str().context("no rng")?, 16)?;
    let plateau_best = snapshot::from_bits(&meta["plateau_best"], "plateau_best")?;
    let plateau_bad = int("plateau_bad")?;
    let plateau_lr = snapshot::from_bits(&meta["plateau_lr"], "plateau_lr")?;
    let checkpoints: Vec<(usize, PathBuf)> = meta["checkpoints"]
        .as_array()
        .context("no checkpoints")?
        .iter()
        .map(|x| Ok((x[0].as_u64().context("checkpoint iteration")? as usize, PathBuf::from(x[1].as_str().context("checkpoint path")?))))
        .collect::<Result<_>>()?;
    // Optimiser state and the critic are checked by their loaders before they change anything.
    a.load_state("actor_adamw/", &get)?;
    c.load_state("critic_adamw/", &get)?;
    value.load_named(&get)?;
    let pick: Vec<(String, Tensor)> = current.iter().map(|(k, _)| (k.clone(), t[&format!("policy/{k}")].shallow_clone())).collect();
    checkpoint::restore(policy, &pick)?;
    *st = LoopState {
        segment,
        iteration,
        env_steps,
        rng: Rng::from_state(rng),
        reward_norm: rn,
        plateau: Plateau::from_state(st.plateau.clone(), plateau_best, plateau_bad),
        plateau_lr,
        updates,
        episodes,
        checkpoints,
        ep_ret,
    };
    Ok(Some(running))
}
