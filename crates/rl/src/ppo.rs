//! PPO after imitation (paper Sec. 3.2): the loop that fine-tunes a policy from its IL
//! checkpoint with a separate MLP critic. Read top to bottom: the parameters, the segment loop
//! ([`train`]: checkpoints and the resume snapshot of `ppo/snapshot.rs`), one iteration's
//! rollout (`collect`: the policy in the loop) and its update (`update`, `minibatch`: the
//! recurrent re-run of stored sequences and the loss of [`crate::loss`]).
//!
//! **Rollout.** `num_envs` environments x `rollout_steps` control steps per iteration, the
//! policy's recurrent state carried from step to step (cleared per environment where an
//! episode ends) and across iterations. The environments receive the clipped action; the
//! buffer stores the unclipped Gaussian sample and its log-probability (as CleanRL does). The
//! observation normaliser is frozen during an iteration; with `update_obs_norm` it takes the
//! iteration's observations after the update (so the first minibatch's ratio is exactly the
//! collection's: 1).
//!
//! **Recurrent re-run.** The rollout is cut into chunks of `seq_len` steps and the policy's
//! state is stored at each chunk's start only (at v783 size FlyGM's state is ~18 MB per
//! environment). A minibatch is a set of (environment, chunk) sequences: their start states are
//! gathered ([`flypipe_nn::state`]), the sequence is re-run with the same per-environment
//! resets as in the rollout, and backpropagation runs through the chunk (CleanRL's LSTM PPO
//! re-runs whole rollouts; sb3-contrib stores every step's state; chunk starts sit between).
//!
//! **Update.** GAE with terminations and truncations apart ([`crate::gae`]) on rewards scaled
//! by the running std of the discounted return ([`crate::reward_norm`]); `epochs` passes over
//! the sequences in `minibatches` shuffled groups; the clipped surrogate, value and entropy
//! terms and the optional KL penalty toward the IL policy; separate AdamW optimisers and
//! learning rates for actor and critic, each with its gradient clipped; an optional target-KL
//! stop at the first minibatch past it (not applied); the first `critic_warmup` iterations
//! train the critic alone (the actor
//! frozen, so a random critic's advantages cannot damage the imitation prior).
//!
//! **Segments, checkpoints, resume.** The environments are built once and run on across
//! segments: an episode ends by termination or its time limit only, so PPO sees whole episodes
//! of the evaluation's horizon. Every `segment_iterations` iterations a checkpoint of policy and
//! critic is written, and so is a snapshot of the whole training state (weights and
//! normaliser, both optimisers, the sampling generator, the reward normaliser with its running
//! returns, the schedules, the logs, and the running episodes: each environment's
//! [`crate::env::EnvCarry`], the policy's and the reference's recurrent state, the episode
//! returns so far). A killed run resumes from the last snapshot, the environments replaying
//! their episodes to where they were, and ends with the same bytes as an uninterrupted one,
//! because nothing crosses a segment boundary but what the snapshot holds.
//!
//! **Guards.** A non-finite observation, loss, gradient norm or parameter stops the run with
//! a message naming the update and the last good checkpoint; a checkpoint is written only
//! after its parameters were checked finite.

use crate::env::VecEnvironment;
use crate::gae::{gae, Trajectory};
use crate::logs::{EpisodeLog, UpdateLog};
use crate::loss::{advantage_scale, explained_variance, policy_part, ppo_loss, ratio_stats, value_loss, Batch, LossCoefs};
use crate::reward_norm::RewardNorm;
use anyhow::{bail, ensure, Context, Result};
use flypipe_nn::critic::ValueNet;
use flypipe_nn::optim::{clip_grad_norm, AdamW, DecayOn};
use flypipe_nn::rng::Rng;
use flypipe_nn::schedule::{LinearAnneal, LrSchedule, Plateau};
use flypipe_nn::{checkpoint, state, Policy};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::{Kind, Tensor};

mod snapshot;
use snapshot::{load_snapshot, resume_key, save_snapshot, LoopState, Running};
pub use snapshot::{SNAPSHOT, SNAPSHOT_FORMAT};

/// The PPO stage's loop parameters (defaults and provenance: `pipeline.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoParams {
    /// Environments stepped together.
    pub num_envs: usize,
    /// Control steps per environment per iteration.
    pub rollout_steps: usize,
    /// Chunk length of the recurrent re-run (divides `rollout_steps`).
    pub seq_len: usize,
    /// Iterations (= updates) in all.
    pub iterations: usize,
    /// Iterations per environment segment (checkpoint and resume granularity).
    pub segment_iterations: usize,
    /// Passes over the rollout per iteration.
    pub epochs: usize,
    /// Minibatches per epoch (groups of sequences).
    pub minibatches: usize,
    /// Discount.
    pub gamma: f64,
    /// GAE lambda.
    pub gae_lambda: f64,
    /// Surrogate clip.
    pub clip: f64,
    /// Value clip (0: off).
    pub value_clip: f64,
    /// Value-loss weight.
    pub vf_coef: f64,
    /// Entropy bonus.
    pub ent_coef: f64,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Gradient-norm clip, per network.
    pub max_grad_norm: f64,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic learning rate.
    pub critic_lr: f64,
    /// AdamW decoupled weight decay (both networks).
    pub weight_decay: f64,
    /// Which variables the decay shrinks (actor and critic).
    pub decay_on: DecayOn,
    /// Learning-rate schedule of both networks.
    pub lr_schedule: LrSchedule,
    /// ReduceLROnPlateau on the iteration's mean episode return: factor, patience
    /// (iterations), relative threshold, floor.
    pub plateau_factor: f64,
    /// See `plateau_factor`.
    pub plateau_patience: usize,
    /// See `plateau_factor`.
    pub plateau_threshold: f64,
    /// See `plateau_factor`.
    pub min_lr: f64,
    /// End an iteration's update at the first minibatch whose approximate KL to the collecting
    /// policy exceeds this, that minibatch not applied (SB3's rule; 0: off).
    pub target_kl: f64,
    /// Iterations at the start that train the critic alone.
    pub critic_warmup: usize,
    /// Weight of the KL(pi || pi_IL) penalty (0: off).
    pub kl_to_il: f64,
    /// Scale rewards by the running std of the discounted return.
    pub norm_reward: bool,
    /// Clip of the scaled reward.
    pub reward_clip: f64,
    /// Keep updating the observation normaliser during PPO.
    pub update_obs_norm: bool,
    /// Each minibatch's policy re-run and backward in 1 part, or 2 on two CPU threads (the
    /// second half of the sequences on [`Models::replica`]); 2 sums in another order, so it is
    /// a parameter of the result. Not with the KL penalty (`kl_to_il > 0`).
    pub batch_parts: usize,
}

impl PpoParams {
    fn check(&self) -> Result<()> {
        ensure!(self.num_envs > 0 && self.rollout_steps > 0 && self.seq_len > 0, "num_envs, rollout_steps and seq_len must be positive");
        ensure!(self.rollout_steps % self.seq_len == 0, "seq_len {} must divide rollout_steps {}", self.seq_len, self.rollout_steps);
        ensure!(self.segment_iterations > 0 && self.epochs > 0 && self.minibatches > 0, "segment_iterations, epochs and minibatches must be positive");
        let seqs = self.num_envs * self.rollout_steps / self.seq_len;
        ensure!(self.minibatches <= seqs, "{} minibatches but only {seqs} sequences per rollout", self.minibatches);
        ensure!(matches!(self.batch_parts, 1 | 2), "batch_parts is 1 or 2, not {}", self.batch_parts);
        ensure!(self.batch_parts == 1 || self.kl_to_il == 0.0, "batch_parts: 2 does not split the KL penalty's reference; set kl_to_il: 0 or batch_parts: 1");
        ensure!(self.batch_parts == 1 || seqs / self.minibatches >= 2, "batch_parts: 2 needs at least 2 sequences per minibatch ({seqs} sequences in {} minibatches)", self.minibatches);
        Ok(())
    }
    fn coefs(&self) -> LossCoefs {
        LossCoefs {
            clip: self.clip,
            value_clip: (self.value_clip > 0.0).then_some(self.value_clip),
            vf: self.vf_coef,
            ent: self.ent_coef,
            kl_to_ref: self.kl_to_il,
            norm_adv: self.norm_adv,
        }
    }
}

/// The networks PPO trains: the policy (from its IL checkpoint), the critic, and the frozen IL
/// policy when the KL penalty is on.
pub struct Models<'a> {
    /// The actor.
    pub policy: &'a mut dyn Policy,
    /// The critic, over the policy's normalised observation.
    pub value: &'a mut ValueNet,
    /// The IL policy for `kl_to_il` (frozen; `None` when the penalty is off).
    pub reference: Option<&'a mut dyn Policy>,
    /// A second policy of the same configuration for `batch_parts: 2` (its weights are the
    /// policy's, shared before every minibatch: [`flypipe_nn::replica`]); `None` otherwise.
    pub replica: Option<&'a mut dyn Policy>,
}

/// Options beyond the parameters: checkpoints, resume, testing a kill.
#[derive(Debug, Default, Clone)]
pub struct TrainOptions<'a> {
    /// Folder of the per-segment checkpoints (`it{iteration:05}/policy.*`, `value.safetensors`).
    pub checkpoint_dir: Option<&'a Path>,
    /// Folder of the resume snapshot.
    pub resume_dir: Option<&'a Path>,
    /// What else identifies the run (its inputs' hashes, parameters); part of the snapshot key.
    pub resume_key: String,
    /// Return an error right after the snapshot of this segment (as a killed run would stop).
    pub stop_after_segment: Option<usize>,
}

/// What training produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// One row per iteration.
    pub updates: Vec<UpdateLog>,
    /// Every episode that ended during the rollouts.
    pub episodes: Vec<EpisodeLog>,
    /// The segment a resume started after.
    pub resumed_from: Option<usize>,
    /// Checkpoints written, by iteration.
    pub checkpoints: Vec<(usize, PathBuf)>,
}

/// One iteration's rollout.
struct Rollout {
    n: usize,
    t_len: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    logp: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_values: Vec<f32>,
    last_values: Vec<f32>,
    /// Policy state at each chunk's start (`[chunk][tensor]`, all environments).
    states: Vec<Vec<Tensor>>,
    /// The reference policy's, likewise.
    ref_states: Vec<Vec<Tensor>>,
}

impl Rollout {
    fn done(&self, t: usize, i: usize) -> bool {
        self.terminated[t * self.n + i] || self.truncated[t * self.n + i]
    }
}

/// The explicit state of `policy` for `n` environments (the cleared one when it has none yet).
fn current_state(policy: &dyn Policy, n: usize) -> Vec<Tensor> {
    let s = policy.state();
    if s.is_empty() { policy.initial_state(n) } else { s.iter().map(|t| t.detach().copy()).collect() }
}

fn to_vec(t: &Tensor) -> Result<Vec<f32>> {
    Ok(Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1))?)
}

fn obs_tensor(obs: &[f32], n: usize, od: usize) -> Tensor {
    Tensor::from_slice(obs).view([n as i64, od as i64])
}

fn all_finite(vars: &[Tensor]) -> bool {
    tch::no_grad(|| vars.iter().all(|v| v.isfinite().all().int64_value(&[]) != 0))
}

/// Trains `m.policy` and `m.value` with PPO. `make_env()` builds the environments, already
/// reset (their tasks and seeds a function of the run's inputs), once per process; a resume
/// then restores their running episodes from the snapshot. `on_update` sees every iteration's
/// row; `note` is told about resumes and ignored snapshots.
pub fn train<'e>(
    m: Models,
    p: &PpoParams,
    seed: u64,
    make_env: &mut dyn FnMut() -> Result<Box<dyn VecEnvironment + 'e>>,
    opts: &TrainOptions,
    on_update: &mut dyn FnMut(&UpdateLog),
    note: &mut dyn FnMut(&str),
) -> Result<Report> {
    p.check()?;
    let Models { policy, value, mut reference, mut replica } = m;
    ensure!(p.kl_to_il == 0.0 || reference.is_some(), "kl_to_il > 0 needs the IL policy as the reference");
    if p.batch_parts == 2 {
        let rep = replica.as_deref().ok_or_else(|| anyhow::anyhow!("batch_parts: 2 needs a replica of the policy (Models::replica)"))?;
        ensure!(rep.config() == policy.config(), "the replica's configuration differs from the policy's");
        ensure!(policy.device() == tch::Device::Cpu, "batch_parts: 2 splits the minibatch over CPU threads; the policy is on {:?}", policy.device());
        ensure!(reference.is_none(), "batch_parts: 2 does not split the reference policy's re-run");
    }
    let mut actor_opt = AdamW::with_decay(policy.var_store(), p.actor_lr, p.weight_decay, p.decay_on);
    let mut critic_opt = AdamW::with_decay(value.var_store(), p.critic_lr, p.weight_decay, p.decay_on);
    let actor_vars = policy.var_store().trainable_variables();
    let critic_vars = value.var_store().trainable_variables();
    let n_segments = p.iterations.div_ceil(p.segment_iterations);

    let key = resume_key(&opts.resume_key, policy, p, seed);
    let mut st = LoopState {
        segment: 0,
        iteration: 0,
        env_steps: 0,
        rng: Rng::new(seed ^ 0x9e37_79b9_7f4a_7c15),
        reward_norm: RewardNorm::new(p.num_envs, p.gamma, p.reward_clip),
        plateau: Plateau::new(p.plateau_factor, p.plateau_patience, p.plateau_threshold, p.min_lr),
        plateau_lr: 1.0,
        updates: Vec::new(),
        episodes: Vec::new(),
        checkpoints: Vec::new(),
        ep_ret: vec![0.0; p.num_envs],
    };
    let mut resumed_from = None;
    let mut running = None;
    if let Some(dir) = opts.resume_dir {
        match load_snapshot(dir, &key, &mut st, policy, value, &mut actor_opt, &mut critic_opt) {
            Ok(Some(r)) => {
                note(&format!("resuming after segment {} (iteration {}) from the snapshot in {}", st.segment, st.iteration, dir.display()));
                resumed_from = Some(st.segment);
                running = Some(r);
            }
            Ok(None) => {}
            Err(e) => note(&format!("ignoring the resume snapshot in {}: {e:#}", dir.display())),
        }
    }
    let coefs = p.coefs();
    let anneal = |lr0: f64, it: usize| match p.lr_schedule {
        LrSchedule::Linear => LinearAnneal { lr0, total_updates: p.iterations }.lr(it),
        _ => lr0,
    };

    let mut env = make_env().context("building the environments")?;
    ensure!(env.num_envs() == p.num_envs, "the environments are {}, num_envs is {}", env.num_envs(), p.num_envs);
    let (od, ad) = (env.obs_dim(), env.act_dim());
    ensure!(od == policy.config().obs_dim && ad == policy.config().act_dim, "the environment is {od} -> {ad}, the policy {} -> {}", policy.config().obs_dim, policy.config().act_dim);
    policy.reset();
    if let Some(r) = reference.as_deref_mut() {
        r.reset();
    }
    if let Some(r) = running {
        env.restore(&r.env).context("continuing the snapshot's episodes")?;
        if !r.policy.is_empty() {
            policy.set_state(r.policy);
        }
        if let (Some(rf), false) = (reference.as_deref_mut(), r.reference.is_empty()) {
            rf.set_state(r.reference);
        }
    }
    let mut obs = env.observe();

    for seg in st.segment..n_segments {

        for it in seg * p.segment_iterations..((seg + 1) * p.segment_iterations).min(p.iterations) {
            let t_iter = Instant::now();
            let update_no = it + 1;
            // ---- collection
            let (n, t_len) = (p.num_envs, p.rollout_steps);
            let Collected { ro, ended_rows, expert_sq, expert_n, raw_sum, t_phys, t_inf, live, live_ref } =
                collect(policy, value, reference.as_deref_mut(), env.as_mut(), &mut obs, &mut st, p, update_no, od, ad)?;

            // ---- update
            let t_up = Instant::now();
            let Updated { ret, frozen, actor_lr, critic_lr, sums, epochs_run, first_dev } =
                update(policy, value, reference.as_deref_mut(), replica.as_deref_mut(), &mut actor_opt, &mut critic_opt, &ro, &mut st, p, &coefs, &anneal, it, od, ad)?;
            policy.set_state(live);
            if let (Some(r), Some(s)) = (reference.as_deref_mut(), live_ref) {
                r.set_state(s);
            }
            if !all_finite(&actor_vars) || !all_finite(&critic_vars) {
                bail!("update {update_no}: a parameter became non-finite; the last good checkpoint is {}", last_good(&st));
            }
            if p.update_obs_norm {
                policy.obs_norm_mut().update(&ro.obs)?;
            }
            let t_update = t_up.elapsed().as_secs_f64();

            // ---- log
            let k = sums.count.max(1) as f64;
            let ne = ended_rows.len() as f64;
            let mean_of = |f: &dyn Fn(&EpisodeLog) -> f64| if ended_rows.is_empty() { f64::NAN } else { ended_rows.iter().map(f).sum::<f64>() / ne };
            let row = UpdateLog {
                iteration: update_no as f64,
                segment: seg as f64,
                env_steps: st.env_steps as f64,
                episodes: ne,
                mean_return: mean_of(&|e| e.ret),
                mean_length: mean_of(&|e| e.length as f64),
                success_rate: mean_of(&|e| if e.success { 1.0 } else { 0.0 }),
                angle_error_deg: mean_of(&|e| e.angle_error_deg),
                mean_step_reward: raw_sum / (n * t_len) as f64,
                expert_mse: if expert_n > 0 { expert_sq / expert_n as f64 } else { f64::NAN },
                policy_loss: if frozen { f64::NAN } else { sums.policy / k },
                value_loss: sums.value / k,
                entropy: if frozen { f64::NAN } else { sums.entropy / k },
                approx_kl: if frozen { f64::NAN } else { sums.approx_kl / k },
                clipfrac: if frozen { f64::NAN } else { sums.clipfrac / k },
                kl_to_il: if p.kl_to_il > 0.0 && !frozen { sums.kl_ref / k } else { f64::NAN },
                first_ratio_max_dev: first_dev,
                explained_variance: explained_variance(&ro.values, &ret),
                actor_lr: if frozen { 0.0 } else { actor_lr },
                critic_lr,
                actor_grad_norm: if frozen { f64::NAN } else { sums.actor_grad / k },
                critic_grad_norm: sums.critic_grad / k,
                epochs: epochs_run as f64,
                reward_std: st.reward_norm.std(),
                steps_per_s: (n * t_len) as f64 / t_iter.elapsed().as_secs_f64(),
                t_physics_s: t_phys,
                t_inference_s: t_inf,
                t_update_s: t_update,
            };
            if p.lr_schedule == LrSchedule::Plateau && !row.mean_return.is_nan() {
                // ReduceLROnPlateau in "min" mode on the negated return.
                st.plateau_lr = st.plateau.step(-row.mean_return, st.plateau_lr);
            }
            on_update(&row);
            st.updates.push(row);
            st.episodes.extend(ended_rows);
            st.iteration = update_no;
        }

        // ---- segment end: checkpoint, snapshot
        st.segment = seg + 1;
        if !all_finite(&actor_vars) || !all_finite(&critic_vars) {
            bail!("segment {seg}: non-finite parameters; no checkpoint written");
        }
        if let Some(dir) = opts.checkpoint_dir {
            let d = dir.join(format!("it{:05}", st.iteration));
            std::fs::create_dir_all(&d)?;
            checkpoint::save(&*policy, &d, "policy")?;
            value.save(&d.join("value.safetensors"))?;
            st.checkpoints.push((st.iteration, d));
        }
        if let Some(dir) = opts.resume_dir {
            let running = Running { env: env.carry()?, policy: policy.state().iter().map(|t| t.detach().copy()).collect(), reference: reference.as_deref().map(|r| r.state().iter().map(|t| t.detach().copy()).collect()).unwrap_or_default() };
            save_snapshot(dir, &key, &st, &running, policy, value, &actor_opt, &critic_opt).with_context(|| format!("writing the resume snapshot in {}", dir.display()))?;
        }
        if opts.stop_after_segment == Some(seg) {
            bail!("stopped after segment {seg} as asked (stop_after_segment)");
        }
    }
    Ok(Report { updates: st.updates, episodes: st.episodes, resumed_from, checkpoints: st.checkpoints })
}

/// What one iteration's collection made beside the rollout buffer.
struct Collected {
    ro: Rollout,
    ended_rows: Vec<EpisodeLog>,
    expert_sq: f64,
    expert_n: usize,
    raw_sum: f64,
    t_phys: f64,
    t_inf: f64,
    /// The recurrent states the rollout ended in (the update's re-runs overwrite them).
    live: Vec<Tensor>,
    live_ref: Option<Vec<Tensor>>,
}

/// One iteration's rollout: `num_envs` x `rollout_steps` steps with the policy in the loop
/// (see the module text), from `obs` on; `obs` ends as the next iteration's first observation.
#[allow(clippy::too_many_arguments)]
fn collect<'r, 'e>(
    policy: &mut dyn Policy,
    value: &ValueNet,
    mut reference: Option<&mut (dyn Policy + 'r)>,
    env: &mut (dyn VecEnvironment + 'e),
    obs: &mut Vec<f32>,
    st: &mut LoopState,
    p: &PpoParams,
    update_no: usize,
    od: usize,
    ad: usize,
) -> Result<Collected> {
    let (n, t_len) = (p.num_envs, p.rollout_steps);
    let mut ro = Rollout {
        n,
        t_len,
        obs: Vec::with_capacity(t_len * n * od),
        actions: Vec::with_capacity(t_len * n * ad),
        logp: Vec::with_capacity(t_len * n),
        values: Vec::with_capacity(t_len * n),
        rewards: Vec::with_capacity(t_len * n),
        terminated: Vec::with_capacity(t_len * n),
        truncated: Vec::with_capacity(t_len * n),
        final_values: vec![0.0; t_len * n],
        last_values: Vec::new(),
        states: Vec::new(),
        ref_states: Vec::new(),
    };
    let (mut t_phys, mut t_inf) = (0f64, 0f64);
    let (mut ended_rows, mut expert_sq, mut expert_n, mut raw_sum) = (Vec::new(), 0f64, 0usize, 0f64);
    for t in 0..t_len {
        if t % p.seq_len == 0 {
            ro.states.push(current_state(policy, n));
            if let Some(r) = reference.as_deref() {
                ro.ref_states.push(current_state(r, n));
            }
        }
        if let Some(k) = obs.iter().position(|x| !x.is_finite()) {
            bail!("update {update_no}: observation {} of environment {} is not finite; the last good checkpoint is {}", k % od, k / od, last_good(st));
        }
        let t0 = Instant::now();
        let x = obs_tensor(obs, n, od);
        let (a, logp, v, mean) = tch::no_grad(|| -> Result<_> {
            let g = policy.step(&x);
            if let Some(r) = reference.as_deref_mut() {
                r.step(&x);
            }
            let v = value.forward(&policy.obs_norm().normalize(&x));
            let a = g.sample(&mut st.rng);
            let logp = g.log_prob(&a);
            Ok((to_vec(&a)?, to_vec(&logp)?, to_vec(&v)?, to_vec(&g.mean)?))
        })?;
        t_inf += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let tr = env.step(&a)?;
        t_phys += t1.elapsed().as_secs_f64();
        if let Some(teacher) = &tr.teacher {
            expert_sq += mean.iter().zip(teacher).map(|(m, e)| ((m - e) as f64).powi(2)).sum::<f64>();
            expert_n += n;
        }
        let done: Vec<bool> = tr.terminated.iter().zip(&tr.truncated).map(|(a, b)| *a || *b).collect();
        for i in 0..n {
            st.ep_ret[i] += tr.reward[i] as f64;
            raw_sum += tr.reward[i] as f64;
            if let Some(e) = &tr.ended[i] {
                ended_rows.push(EpisodeLog { iteration: update_no, env: i, ret: st.ep_ret[i], length: e.length, success: e.success, angle_error_deg: e.angle_error_deg, reason: e.reason.clone() });
                st.ep_ret[i] = 0.0;
            }
            if tr.truncated[i] {
                let f = tr.final_obs[i].as_ref().context("a truncated episode without its final observation")?;
                let t2 = Instant::now();
                let fv = tch::no_grad(|| value.forward(&policy.obs_norm().normalize(&obs_tensor(f, 1, od))).double_value(&[0]));
                t_inf += t2.elapsed().as_secs_f64();
                ro.final_values[t * n + i] = fv as f32;
            }
        }
        let mut r = tr.reward.clone();
        if p.norm_reward {
            st.reward_norm.scale(&mut r, &done);
        }
        ro.obs.extend_from_slice(obs);
        ro.actions.extend_from_slice(&a);
        ro.logp.extend_from_slice(&logp);
        ro.values.extend_from_slice(&v);
        ro.rewards.extend_from_slice(&r);
        ro.terminated.extend_from_slice(&tr.terminated);
        ro.truncated.extend_from_slice(&tr.truncated);
        if done.iter().any(|&d| d) {
            policy.reset_where(&done);
            if let Some(r) = reference.as_deref_mut() {
                r.reset_where(&done);
            }
        }
        *obs = tr.obs;
    }
    ro.last_values = tch::no_grad(|| to_vec(&value.forward(&policy.obs_norm().normalize(&obs_tensor(obs, n, od)))))?;
    // The re-runs below overwrite the recurrent state: keep the live one for the next rollout.
    let live = current_state(policy, n);
    let live_ref = reference.as_deref().map(|r| current_state(r, n));
st.env_steps += n * t_len;
    Ok(Collected { ro, ended_rows, expert_sq, expert_n, raw_sum, t_phys, t_inf, live, live_ref })
}

/// What one iteration's update did, for its log row.
struct Updated {
    ret: Vec<f32>,
    frozen: bool,
    actor_lr: f64,
    critic_lr: f64,
    sums: Sums,
    epochs_run: usize,
    first_dev: f64,
}

/// One iteration's update: GAE, then `epochs` passes of shuffled minibatches through the
/// recurrent re-run and both optimisers, with the target-KL stop (see the module text).
#[allow(clippy::too_many_arguments)]
fn update<'r>(
    policy: &mut dyn Policy,
    value: &mut ValueNet,
    mut reference: Option<&mut (dyn Policy + 'r)>,
    mut replica: Option<&mut (dyn Policy + 'r)>,
    actor_opt: &mut AdamW,
    critic_opt: &mut AdamW,
    ro: &Rollout,
    st: &mut LoopState,
    p: &PpoParams,
    coefs: &LossCoefs,
    anneal: &dyn Fn(f64, usize) -> f64,
    it: usize,
    od: usize,
    ad: usize,
) -> Result<Updated> {
    let (n, t_len) = (p.num_envs, p.rollout_steps);
    let update_no = it + 1;
    let (adv, ret) = advantages(ro, p);
    let frozen = it < p.critic_warmup;
    let lr_scale = if p.lr_schedule == LrSchedule::Plateau { st.plateau_lr } else { 1.0 };
    let (actor_lr, critic_lr) = (anneal(p.actor_lr, it) * lr_scale, anneal(p.critic_lr, it) * lr_scale);
    actor_opt.set_lr(actor_lr);
    critic_opt.set_lr(critic_lr);
    let seqs: Vec<(usize, usize)> = (0..t_len / p.seq_len).flat_map(|c| (0..n).map(move |i| (i, c))).collect();
    let mut sums = Sums::default();
    let mut epochs_run = 0;
    let mut first_dev = f64::NAN;
    let mut kl_stop = false;
    for _epoch in 0..p.epochs {
        let mut order = seqs.clone();
        st.rng.shuffle(&mut order);
        let groups = split(&order, p.minibatches);
        epochs_run += 1;
        for mb in &groups {
            let mb_sums = match replica.as_deref_mut() {
                Some(rep) if p.batch_parts == 2 && !frozen => minibatch_in_two(policy, rep, value, ro, &adv, &ret, mb, p, coefs, od, ad)?,
                _ => minibatch(policy, value, reference.as_deref_mut(), ro, &adv, &ret, mb, p, coefs, frozen, od, ad)?,
            };
            let check = [mb_sums.policy, mb_sums.value, mb_sums.actor_grad, mb_sums.critic_grad];
            if check.iter().any(|x| !x.is_finite()) {
                bail!("update {update_no}: a non-finite loss or gradient (policy {}, value {}, grad norms {} / {}); the last good checkpoint is {}", mb_sums.policy, mb_sums.value, mb_sums.actor_grad, mb_sums.critic_grad, last_good(st));
            }
            if first_dev.is_nan() {
                first_dev = mb_sums.ratio_dev;
            }
            sums.add(&mb_sums);
            // Target KL (SB3's rule): a minibatch whose policy has already moved more
            // than target_kl from the collecting one is not applied, and the
            // iteration's update ends.
            if p.target_kl > 0.0 && !frozen && mb_sums.approx_kl > p.target_kl {
                actor_opt.zero_grad();
                critic_opt.zero_grad();
                kl_stop = true;
                break;
            }
            if !frozen {
                actor_opt.step()?;
            }
            critic_opt.step()?;
            actor_opt.zero_grad();
            critic_opt.zero_grad();
        }
        if kl_stop {
            break;
        }
    }
    Ok(Updated { ret, frozen, actor_lr, critic_lr, sums, epochs_run, first_dev })
}
/// The last checkpoint a failed run can go back to, for its error message.
fn last_good(st: &LoopState) -> String {
    match st.checkpoints.last() {
        Some((it, path)) => format!("{} (iteration {it})", path.display()),
        None => "the IL checkpoint (no PPO checkpoint yet)".to_string(),
    }
}

/// Sums over an iteration's minibatches.
#[derive(Default)]
struct Sums {
    count: usize,
    policy: f64,
    value: f64,
    entropy: f64,
    approx_kl: f64,
    clipfrac: f64,
    kl_ref: f64,
    actor_grad: f64,
    critic_grad: f64,
    ratio_dev: f64,
}

impl Sums {
    fn add(&mut self, o: &Sums) {
        self.count += 1;
        self.policy += o.policy;
        self.value += o.value;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clipfrac += o.clipfrac;
        self.kl_ref += o.kl_ref;
        self.actor_grad += o.actor_grad;
        self.critic_grad += o.critic_grad;
    }
}

/// `items` in `k` contiguous groups of near-equal size.
fn split<T: Clone>(items: &[T], k: usize) -> Vec<Vec<T>> {
    let (q, r) = (items.len() / k, items.len() % k);
    let mut out = Vec::with_capacity(k);
    let mut at = 0;
    for g in 0..k {
        let len = q + usize::from(g < r);
        out.push(items[at..at + len].to_vec());
        at += len;
    }
    out
}

/// GAE per environment; flat `[t * n + i]` advantages and returns.
fn advantages(ro: &Rollout, p: &PpoParams) -> (Vec<f32>, Vec<f32>) {
    let (n, t_len) = (ro.n, ro.t_len);
    let mut adv = vec![0f32; n * t_len];
    let mut ret = vec![0f32; n * t_len];
    for i in 0..n {
        let col = |v: &[f32]| (0..t_len).map(|t| v[t * n + i]).collect::<Vec<_>>();
        let colb = |v: &[bool]| (0..t_len).map(|t| v[t * n + i]).collect::<Vec<_>>();
        let (r, v, fv) = (col(&ro.rewards), col(&ro.values), col(&ro.final_values));
        let (te, tr) = (colb(&ro.terminated), colb(&ro.truncated));
        let (a, g) = gae(&Trajectory { rewards: &r, values: &v, terminated: &te, truncated: &tr, final_values: &fv, last_value: ro.last_values[i] }, p.gamma, p.gae_lambda);
        for t in 0..t_len {
            adv[t * n + i] = a[t];
            ret[t * n + i] = g[t];
        }
    }
    (adv, ret)
}

/// Rows `(t, i)` of a flat `[t * n + i] x width` buffer as a `[len, width]` tensor.
fn gather(buf: &[f32], width: usize, n: usize, rows: &[(usize, usize)]) -> Tensor {
    let mut out = Vec::with_capacity(rows.len() * width);
    for &(t, i) in rows {
        out.extend_from_slice(&buf[(t * n + i) * width..(t * n + i + 1) * width]);
    }
    Tensor::from_slice(&out).view([rows.len() as i64, width as i64])
}

/// The start states of sequences `mb` (`(env, chunk)`), concatenated along each tensor's
/// environment dimension.
fn start_state(pol: &dyn Policy, states: &[Vec<Tensor>], mb: &[(usize, usize)]) -> Vec<Tensor> {
    let dims = pol.state_batch_dims();
    if dims.is_empty() {
        return Vec::new();
    }
    let parts: Vec<Vec<Tensor>> = mb.iter().map(|&(i, c)| state::select(&states[c], &dims, &[i as i64])).collect();
    state::cat(&parts, &dims)
}

/// The rollout rows `(step, environment)` of the sequences `seqs`, step-major: `k * M + j` is
/// step `k` of sequence `j`.
fn seq_rows(seqs: &[(usize, usize)], seq_len: usize) -> Vec<(usize, usize)> {
    (0..seq_len).flat_map(|k| seqs.iter().map(move |&(i, ch)| (ch * seq_len + k, i))).collect()
}

/// `v` (one value per rollout step and environment, `n` environments) at `rows`, on the CPU.
fn pick_rows(v: &[f32], n: usize, rows: &[(usize, usize)]) -> Tensor {
    Tensor::from_slice(&rows.iter().map(|&(t, i)| v[t * n + i]).collect::<Vec<f32>>())
}

/// Per step `k` of the sequences `seqs`: which of them start a new episode there (their episode
/// ended at step `k - 1`), `None` where none does (always at `k = 0`).
fn chunk_resets(ro: &Rollout, seqs: &[(usize, usize)], seq_len: usize) -> Vec<Option<Vec<bool>>> {
    (0..seq_len)
        .map(|k| {
            let done: Vec<bool> = seqs.iter().map(|&(i, ch)| k > 0 && ro.done(ch * seq_len + k - 1, i)).collect();
            done.iter().any(|&d| d).then_some(done)
        })
        .collect()
}

/// The recurrent re-run of `m` sequences from the state already set: per step the resets, the
/// policy's step on the step's `m` rows of `obs`, the log-probability of the step's `actions`
/// and the entropy, and with a `reference` (its state set too) `KL(pi || pi_ref)`; both states
/// cleared after. Returns the log-probabilities, entropies and KLs in the rows' order.
fn rerun(
    policy: &mut dyn Policy,
    mut reference: Option<&mut (dyn Policy + '_)>,
    obs: &Tensor,
    actions: &Tensor,
    m: usize,
    resets: &[Option<Vec<bool>>],
) -> (Tensor, Tensor, Option<Tensor>) {
    let m = m as i64;
    let (mut logps, mut ents, mut kls) = (Vec::new(), Vec::new(), Vec::new());
    for (k, done) in resets.iter().enumerate() {
        if let Some(done) = done {
            policy.reset_where(done);
            if let Some(r) = reference.as_deref_mut() {
                r.reset_where(done);
            }
        }
        let x = obs.narrow(0, k as i64 * m, m);
        let g = policy.step(&x);
        logps.push(g.log_prob(&actions.narrow(0, k as i64 * m, m)));
        ents.push(g.entropy());
        if let Some(r) = reference.as_deref_mut() {
            let gr = tch::no_grad(|| r.step(&x));
            kls.push(flypipe_nn::gaussian::kl(&g.mean, &g.std, &gr.mean, &gr.std));
        }
    }
    policy.reset();
    if let Some(r) = reference.as_deref_mut() {
        r.reset();
    }
    (Tensor::cat(&logps, 0), Tensor::cat(&ents, 0), (!kls.is_empty()).then(|| Tensor::cat(&kls, 0)))
}

/// Re-runs the sequences `mb` (with gradient), computes the loss and the gradients (the caller
/// steps the optimisers). The rows are step-major: `k * M + j` is step `k` of sequence `j`.
#[allow(clippy::too_many_arguments)]
fn minibatch(
    policy: &mut dyn Policy,
    value: &ValueNet,
    mut reference: Option<&mut (dyn Policy + '_)>,
    ro: &Rollout,
    adv: &[f32],
    ret: &[f32],
    mb: &[(usize, usize)],
    p: &PpoParams,
    c: &LossCoefs,
    frozen: bool,
    od: usize,
    ad: usize,
) -> Result<Sums> {
    let n = ro.n;
    // The minibatch moves to the policy's device once (the rollout buffers are on the CPU).
    let dev = policy.device();
    let rows = seq_rows(mb, p.seq_len);
    let pick = |v: &[f32]| pick_rows(v, n, &rows).to_device(dev);
    let (old_logp, adv_t, ret_t, old_v) = (pick(&ro.logp), pick(adv), pick(ret), pick(&ro.values));
    let obs_all = gather(&ro.obs, od, n, &rows).to_device(dev);
    let actions = gather(&ro.actions, ad, n, &rows).to_device(dev);
    let v_new = value.forward(&policy.obs_norm().normalize(&obs_all));
    let mut out = Sums { count: 1, ..Default::default() };
    if frozen {
        let vl = value_loss(&v_new, &old_v, &ret_t, c.value_clip);
        out.value = vl.double_value(&[]);
        (vl * c.vf).backward();
        out.critic_grad = clip_grad_norm(&value.var_store().trainable_variables(), p.max_grad_norm);
        out.ratio_dev = f64::NAN;
        return Ok(out);
    }
    policy.set_state(start_state(policy, &ro.states, mb));
    if let Some(r) = reference.as_deref_mut() {
        r.set_state(start_state(r, &ro.ref_states, mb));
    }
    let (logp, ent, kl) = rerun(policy, reference, &obs_all, &actions, mb.len(), &chunk_resets(ro, mb, p.seq_len));
    let l = ppo_loss(&Batch { logp: &logp, old_logp: &old_logp, adv: &adv_t, entropy: &ent, value: &v_new, old_value: &old_v, returns: &ret_t, kl_ref: kl.as_ref() }, c);
    (&l.policy_total + &l.value_total).backward();
    out.actor_grad = clip_grad_norm(&policy.var_store().trainable_variables(), p.max_grad_norm);
    out.critic_grad = clip_grad_norm(&value.var_store().trainable_variables(), p.max_grad_norm);
    out.policy = l.policy;
    out.value = l.value;
    out.entropy = l.entropy;
    out.approx_kl = l.approx_kl;
    out.clipfrac = l.clipfrac;
    out.kl_ref = l.kl_ref;
    out.ratio_dev = l.ratio_max_dev;
    Ok(out)
}

/// One part of a minibatch for [`minibatch_in_two`]: its sequences' inputs, gathered on the
/// calling thread (the rollout's tensors stay there), step-major as in [`minibatch`].
struct Part {
    /// Sequences in the part.
    m: usize,
    obs: Tensor,
    actions: Tensor,
    old_logp: Tensor,
    adv: Tensor,
    /// The recurrent state at the sequences' starts.
    start: Vec<Tensor>,
    /// Per step, the sequences that start a new episode there ([`chunk_resets`]).
    resets: Vec<Option<Vec<bool>>>,
}

/// [`minibatch`] with the policy's re-run and backward in two parts on two CPU threads
/// (`batch_parts: 2`): the first half of the sequences on the policy, the second on `rep`, whose
/// weights are the policy's ([`flypipe_nn::replica`]). The advantages are normalised over the
/// whole minibatch and each part's loss is its share of the whole one's sums
/// ([`policy_part`]), so the parts' gradients add up to the one-part gradient up to rounding;
/// the replica's are added into the policy's before the clip. The critic's part is computed
/// whole, as in [`minibatch`]. Not with a frozen actor or a reference (the caller's choice).
#[allow(clippy::too_many_arguments)]
fn minibatch_in_two(
    policy: &mut dyn Policy,
    rep: &mut dyn Policy,
    value: &ValueNet,
    ro: &Rollout,
    adv: &[f32],
    ret: &[f32],
    mb: &[(usize, usize)],
    p: &PpoParams,
    c: &LossCoefs,
    od: usize,
    ad: usize,
) -> Result<Sums> {
    let n = ro.n;
    let rows = seq_rows(mb, p.seq_len);
    let (adv_all, ret_t, old_v) = (pick_rows(adv, n, &rows), pick_rows(ret, n, &rows), pick_rows(&ro.values, n, &rows));
    let obs_all = gather(&ro.obs, od, n, &rows);
    let v_new = value.forward(&policy.obs_norm().normalize(&obs_all));
    let vl = value_loss(&v_new, &old_v, &ret_t, c.value_clip);
    (&vl * c.vf).backward();
    let scale = advantage_scale(&adv_all, c);
    flypipe_nn::replica::share_parameters(policy, rep)?;
    let part = |pol: &dyn Policy, seqs: &[(usize, usize)]| -> Part {
        let rows = seq_rows(seqs, p.seq_len);
        Part {
            m: seqs.len(),
            obs: gather(&ro.obs, od, n, &rows),
            actions: gather(&ro.actions, ad, n, &rows),
            old_logp: pick_rows(&ro.logp, n, &rows),
            adv: pick_rows(adv, n, &rows),
            start: start_state(pol, &ro.states, seqs),
            resets: chunk_resets(ro, seqs, p.seq_len),
        }
    };
    let (first_seqs, second_seqs) = mb.split_at(mb.len().div_ceil(2));
    let (a_in, b_in) = (part(policy, first_seqs), part(rep, second_seqs));
    let all_rows = rows.len();
    // Re-runs a part's sequences, backpropagates its share of the loss; its L_pi and entropy
    // shares and its detached log-ratios (for the diagnostics).
    let run = |pol: &mut dyn Policy, x: Part, scale: Option<&(Tensor, Tensor)>| -> (f64, f64, Tensor) {
        pol.set_state(x.start);
        let (logp, ent, _) = rerun(pol, None, &x.obs, &x.actions, x.m, &x.resets);
        let (total, pg, e) = policy_part(&logp, &x.old_logp, &x.adv, &ent, scale, all_rows, c);
        total.backward();
        (pg, e, logp.detach() - &x.old_logp)
    };
    let run = &run;
    // (A tensor is Send but not Sync: the second thread gets its own handles on the scale.)
    let scale_b = scale.as_ref().map(|(m, s)| (m.shallow_clone(), s.shallow_clone()));
    let rep_t: &mut dyn Policy = &mut *rep;
    let (ra, rb) = std::thread::scope(|s| {
        let second = s.spawn(move || {
            tch::set_num_threads(1);
            run(rep_t, b_in, scale_b.as_ref())
        });
        let first = run(&mut *policy, a_in, scale.as_ref());
        (first, second.join())
    });
    let (pa, ea, lra) = ra;
    let (pb, eb, lrb) = rb.map_err(|_| anyhow::anyhow!("the second part's thread panicked"))?;
    flypipe_nn::replica::add_gradients(policy, rep)?;
    let stats = ratio_stats(&Tensor::cat(&[lra, lrb], 0), c.clip);
    Ok(Sums {
        count: 1,
        actor_grad: clip_grad_norm(&policy.var_store().trainable_variables(), p.max_grad_norm),
        critic_grad: clip_grad_norm(&value.var_store().trainable_variables(), p.max_grad_norm),
        policy: pa + pb,
        value: vl.double_value(&[]),
        entropy: ea + eb,
        approx_kl: stats.approx_kl,
        clipfrac: stats.clipfrac,
        kl_ref: f64::NAN,
        ratio_dev: stats.ratio_max_dev,
    })
}
