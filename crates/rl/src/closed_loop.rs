//! The one place where a policy meets the body outside training: run a policy (its
//! deterministic mean action) or the expert over a list of episodes (task + episode seed) on a
//! [`VecEnv`], `num_envs` episodes at a time, and return each episode's metrics, optionally
//! with per-step records. PPO's before/after checks and the evaluation stage use it.
//!
//! The `VecEnv` must run with [`flypipe_sim::vec_env::AutoReset::Off`] (an ended env waits);
//! the policy sees all `N` rows every step (rows of ended envs are ignored), its state cleared
//! at each batch's start.
//!
//! [`run_with`] can also keep, per episode, every observation the driver saw with the
//! expert's label for that state ([`Labelled`]: what DAgger aggregates), and mix the expert
//! in: at each step, with probability `expert_mix`, the expert's action is applied instead of
//! the policy's (the policy still sees every observation, so its state runs on).
//!
//! Besides the task's own metrics ([`EpisodeMetrics`], means over the steps survived), each
//! episode reports the same over the whole episode horizon (`episode_steps`; [`HorizonMetrics`],
//! defined in [`flypipe_sim::metrics`]): e.g. `horizon_angle_error_deg` counts every step after
//! a termination at the maximal 180 degrees, so that no failure scores better than walking.

use anyhow::{bail, ensure, Result};
use flypipe_nn::Policy;
use flypipe_sim::vec_env::{Task, VecEnv};
use flypipe_sim::metrics::HorizonMetrics;
use flypipe_sim::walk::{heading, EpisodeMetrics};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// A fixed list of closed-loop episodes: every task `episodes_per_task` times (IL's check and
/// report, PPO's evaluation).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeList {
    /// Episodes per task.
    pub episodes_per_task: usize,
    /// Seed of the episodes' starts.
    pub seed: u64,
}

/// Who acts.
pub enum Driver<'p> {
    /// A policy's mean action.
    Policy(&'p mut dyn Policy),
    /// The expert inside the environment (its teacher labels applied as the actions).
    Expert,
}

/// One episode's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeResult {
    /// What was asked.
    pub task: Task,
    /// Its episode seed (start-bank pick, rest phases).
    pub seed: u64,
    /// Sum of the task's rewards.
    pub ret: f64,
    /// The task's metrics over the steps survived.
    pub metrics: EpisodeMetrics,
    /// Heading error over the whole horizon, 180 degrees after a termination (module docs;
    /// = `horizon.angle_error_deg`).
    pub horizon_angle_error_deg: f64,
    /// Every metric over the whole horizon ([`flypipe_sim::metrics`]).
    pub horizon: HorizonMetrics,
    /// Mean squared distance of the actions to the expert's labels (summed over action
    /// dimensions; NaN without a teacher).
    pub expert_mse: f64,
}

/// One control step of one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepRecord {
    /// Index into the episode list.
    pub episode: usize,
    /// Control step, from 0.
    pub t: usize,
    /// Reward of the step.
    pub reward: f32,
    /// Thorax position after the step (mm).
    pub thorax: [f64; 3],
    /// Heading after the step (rad).
    pub heading: f64,
    /// Reference position and heading at that time.
    pub reference: [f64; 3],
    /// Actuated joint angles after the step (rad).
    pub joint_angles: Vec<f64>,
    /// The normalised action applied (clipped to [-1, 1]).
    pub action: Vec<f32>,
    /// The whole generalised position after the step (MuJoCo `qpos`: the free joint, then every
    /// joint), enough to render the body offscreen.
    pub qpos: Vec<f64>,
}

/// One episode's observations and the expert's labels for them (row-major, one row per
/// control step the episode ran).
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// Index into the episode list.
    pub episode: usize,
    /// What was asked.
    pub task: Task,
    /// Its episode seed.
    pub seed: u64,
    /// Observations before each step, `[steps * obs_dim]`.
    pub obs: Vec<f32>,
    /// The expert's mean action for each of those states, `[steps * act_dim]`.
    pub expert: Vec<f32>,
    /// The action applied (clipped), `[steps * act_dim]`.
    pub applied: Vec<f32>,
}

/// Options of [`run_with`].
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Keep per-step records ([`StepRecord`]).
    pub record: bool,
    /// Keep every episode's observations with the expert's labels ([`Labelled`]).
    pub label: bool,
    /// Probability per step that the expert's action is applied instead of the policy's.
    pub expert_mix: f64,
    /// Seed of the mixing draws (episode `k` draws from stream `k`).
    pub mix_seed: u64,
}

/// What [`run_with`] returns.
#[derive(Debug, Clone, Default)]
pub struct RunOutput {
    /// Per episode, in list order.
    pub results: Vec<EpisodeResult>,
    /// Per-step records, with `record`.
    pub steps: Vec<StepRecord>,
    /// Per episode, with `label`.
    pub labelled: Vec<Labelled>,
}

/// Runs `driver` over `episodes` on `env` (module docs); `record` keeps per-step records.
pub fn run(driver: Driver, env: &mut VecEnv, episodes: &[(Task, u64)], record: bool) -> Result<(Vec<EpisodeResult>, Vec<StepRecord>)> {
    let out = run_with(driver, env, episodes, &RunOptions { record, ..RunOptions::default() })?;
    Ok((out.results, out.steps))
}

/// [`run`] with labels and expert mixing ([`RunOptions`]).
pub fn run_with(mut driver: Driver, env: &mut VecEnv, episodes: &[(Task, u64)], opts: &RunOptions) -> Result<RunOutput> {
    let record = opts.record;
    let (n, od, ad) = (env.num_envs(), env.obs_dim(), env.act_dim());
    ensure!((0.0..=1.0).contains(&opts.expert_mix), "expert_mix {} is not a probability", opts.expert_mix);
    ensure!(env.teacher() || (!opts.label && opts.expert_mix == 0.0), "labels and expert mixing need the environment's teacher");
    if let Driver::Policy(p) = &driver {
        ensure!(p.config().obs_dim == od && p.config().act_dim == ad, "the policy is {} -> {}, the body {od} -> {ad}", p.config().obs_dim, p.config().act_dim);
    }
    if matches!(driver, Driver::Expert) {
        ensure!(env.teacher(), "the expert drives through the environment's teacher: build the VecEnv with teacher on");
    }
    let mut results: Vec<Option<EpisodeResult>> = vec![None; episodes.len()];
    let mut labelled: Vec<Option<Labelled>> = vec![None; episodes.len()];
    let mut steps = Vec::new();
    for (b, batch) in episodes.chunks(n).enumerate() {
        let base = b * n;
        for (i, (task, seed)) in batch.iter().enumerate() {
            env.reset(i, task.clone(), *seed)?;
        }
        if let Driver::Policy(p) = &mut driver {
            p.reset();
        }
        let mut ret = vec![0f64; batch.len()];
        let mut sq = vec![0f64; batch.len()];
        let mut t = vec![0usize; batch.len()];
        let mut mix: Vec<flypipe_sim::rng::Rng> = (0..batch.len()).map(|i| flypipe_sim::rng::Rng::stream(opts.mix_seed, (base + i) as u64)).collect();
        let mut lab: Vec<Labelled> = batch.iter().enumerate().map(|(i, (task, seed))| Labelled { episode: base + i, task: task.clone(), seed: *seed, obs: vec![], expert: vec![], applied: vec![] }).collect();
        while (0..batch.len()).any(|i| env.active(i)) {
            let stepped: Vec<bool> = (0..batch.len()).map(|i| env.active(i)).collect();
            let obs_now = if opts.label { env.observe_all() } else { Vec::new() };
            let mut actions: Vec<f32> = match &mut driver {
                Driver::Policy(p) => {
                    let obs = Tensor::from_slice(&env.observe_all()).view([n as i64, od as i64]);
                    let g = tch::no_grad(|| p.step(&obs));
                    Vec::<f32>::try_from(g.mean.flatten(0, -1))?
                }
                Driver::Expert => env.teacher_actions()?,
            };
            if opts.expert_mix > 0.0 && matches!(driver, Driver::Policy(_)) {
                let teacher = env.teacher_actions()?;
                for i in 0..batch.len() {
                    if stepped[i] && mix[i].uniform() < opts.expert_mix {
                        actions[i * ad..(i + 1) * ad].copy_from_slice(&teacher[i * ad..(i + 1) * ad]);
                    }
                }
            }
            let o = env.step(&actions)?;
            if opts.label {
                let teacher = o.teacher.as_ref().expect("the teacher is on (checked)");
                for i in (0..batch.len()).filter(|&i| stepped[i]) {
                    lab[i].obs.extend_from_slice(&obs_now[i * od..(i + 1) * od]);
                    lab[i].expert.extend_from_slice(&teacher[i * ad..(i + 1) * ad]);
                    lab[i].applied.extend(actions[i * ad..(i + 1) * ad].iter().map(|a| a.clamp(-1.0, 1.0)));
                }
            }
            for i in 0..batch.len() {
                if !stepped[i] {
                    continue;
                }
                ret[i] += o.reward[i] as f64;
                if let Some(teacher) = &o.teacher {
                    sq[i] += (0..ad).map(|k| ((actions[i * ad + k].clamp(-1.0, 1.0) - teacher[i * ad + k]) as f64).powi(2)).sum::<f64>();
                }
                if record {
                    let w = env.env(i);
                    let l = w.body.layout();
                    let p = w.data.site_xpos()[l.thorax_site];
                    let (rp, rh) = w.reference.at(w.time());
                    steps.push(StepRecord {
                        episode: base + i,
                        t: t[i],
                        reward: o.reward[i],
                        thorax: [p[0], p[1], p[2]],
                        heading: heading(&w.data, w.body),
                        reference: [rp[0], rp[1], rh],
                        joint_angles: l.joint_qpos.iter().map(|&q| w.data.qpos()[q]).collect(),
                        action: actions[i * ad..(i + 1) * ad].iter().map(|a| a.clamp(-1.0, 1.0)).collect(),
                        qpos: w.data.qpos().to_vec(),
                    });
                }
                t[i] += 1;
                if let Some(e) = &o.ended[i] {
                    if env.active(i) {
                        bail!("closed_loop::run needs a VecEnv with AutoReset::Off (env {i} was reset after its episode ended)");
                    }
                    let m = e.metrics.clone();
                    let w = env.env(i);
                    let cfg = &w.cfg;
                    // The command over the horizon: the task's own, or a schedule's mean.
                    let c = w.reference.mean_command(cfg.episode_steps as f64 * w.control_dt());
                    let horizon = HorizonMetrics::new(&m, cfg.episode_steps, c.v / 10.0, c.psi, cfg.max_distance);
                    results[base + i] = Some(EpisodeResult {
                        task: e.task.clone(),
                        seed: e.seed,
                        ret: ret[i],
                        horizon_angle_error_deg: horizon.angle_error_deg,
                        horizon,
                        expert_mse: if o.teacher.is_some() { sq[i] / m.length.max(1) as f64 } else { f64::NAN },
                        metrics: m,
                    });
                    if opts.label {
                        labelled[base + i] = Some(std::mem::replace(&mut lab[i], Labelled { episode: 0, task: e.task.clone(), seed: 0, obs: vec![], expert: vec![], applied: vec![] }));
                    }
                }
            }
        }
    }
    Ok(RunOutput {
        results: results.into_iter().map(|r| r.expect("every episode ends")).collect(),
        steps,
        labelled: labelled.into_iter().flatten().collect(),
    })
}

/// Means over episodes: `(return, success rate, horizon angle error, angle error over the
/// steps survived, length)`.
pub fn summary(r: &[EpisodeResult]) -> serde_json::Value {
    let n = r.len().max(1) as f64;
    let mean = |f: &dyn Fn(&EpisodeResult) -> f64| r.iter().map(f).sum::<f64>() / n;
    serde_json::json!({
        "episodes": r.len(),
        "mean_return": mean(&|e| e.ret),
        "survival_rate": mean(&|e| if e.metrics.success { 1.0 } else { 0.0 }),
        "horizon_angle_error_deg": mean(&|e| e.horizon_angle_error_deg),
        "survived_angle_error_deg": mean(&|e| e.metrics.angle_error_deg),
        "mean_length": mean(&|e| e.metrics.length as f64),
        "forward_speed_cm_s": mean(&|e| e.metrics.forward_speed_cm_s),
        "expert_mse": mean(&|e| e.expert_mse),
    })
}
