//! N walking environments stepped together: what a learned policy (and PPO) drives.
//!
//! **Slots.** Each of the `n_envs` slots holds one [`WalkEnv`] episode, the expert that walks
//! alongside it (the teacher), its [`Task`] and episode seed. Slots start unset (inactive, obs
//! row 0); [`VecEnv::reset`] starts an episode from a [`StartBank`] state: the slot's own `Data`
//! is reused and the snapshot restored into it (no expert simulation; one replayed physics
//! step, see [`crate::start_bank`]); the reference starts at the restored thorax position and
//! heading.
//!
//! **Step.** [`VecEnv::step`] takes `[N * act_dim]` normalised actions, clipped to [-1, 1]
//! (the env receives the clipped values; a non-finite value is an error naming the env and
//! dimension, raised before any env moves). Every active env then advances in parallel on a
//! rayon pool of `threads` threads built once; a slot's work touches only that slot (and reads
//! the shared bank), so results are bit-identical for any thread count.
//!
//! **Teacher.** With `teacher` on, each step first asks the env's expert what it would do in
//! the CURRENT state (drive from [`Drive::Tracking`] on the env's reference, expert action
//! normalised with [`WalkEnv::normalise`]); that also advances the expert's CPG alongside the
//! body. [`StepOut::teacher`] holds these labels: the expert's mean action for the state each
//! action was applied in. [`VecEnv::teacher_actions`] computes the same labels ahead of the
//! step (once: the step then reuses them instead of asking again), so
//! `let a = v.teacher_actions()?; v.step(&a)?` is the expert driving the VecEnv exactly: the
//! applied action is the label (as f32) and `teacher == a`. The expert is only stepped when
//! `teacher` is on, or when the observation holds a CPG clock (`walk.clock_obs`): then the
//! clock is the teacher's ([`crate::walk::ClockObs`]: the command clock, which the tracking
//! loop's feedback does not reach, or the old feedback CPG) and advances every step.
//!
//! **Episode ends.** `terminated` = flip, too_low, too_far or physics; `truncated` = the time
//! limit only. `final_obs` holds the ended episode's last observation (before any reset; PPO
//! bootstraps from it at truncation), `ended` its task, seed and metrics. Then:
//! - [`AutoReset::Off`]: the env becomes inactive: no longer stepped (no physics cost), its obs
//!   row stays the final obs, reward 0, [`VecEnv::active`] false, teacher row 0;
//! - [`AutoReset::Sample`]: it is reset at once to a task drawn uniformly from `tasks`, with
//!   episode seed from the same draw; the draw uses the stream `Rng::stream(Rng::stream(seed,
//!   env).next_u64(), k)` (SplitMix64), k = number of episodes the slot has started so far, so
//!   it depends on neither the thread count nor the other envs. The obs row is then the new
//!   episode's first observation.

use crate::body::{Body, Data};
use crate::calibrate::{DriveInverse, TrackingGains};
use crate::expert::{ExpertConfig, HybridTurningController};
use crate::rng::Rng;
use crate::rollout::{Drive, StartKind};
use crate::start_bank::StartBank;
use crate::steps::PreprogrammedSteps;
use crate::walk::{obs_layout, Command, EndReason, EpisodeMetrics, Segment, WalkConfig, WalkEnv};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::sync::Arc;

/// What an episode is asked to do: a command and how it starts; optionally a command schedule
/// instead of the constant command.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Task {
    /// The command; under a schedule, its first segment's (what the start is drawn for).
    pub cmd: Command,
    /// How the episode starts.
    pub start: StartKind,
    /// A piecewise-constant command ([`crate::walk::Reference::scheduled`]); `None`: `cmd`
    /// throughout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<Segment>>,
    /// Which walking capture of the bank command starts the episode; `None`: one drawn from the
    /// episode seed ([`crate::start_bank`]). Ignored by rest starts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture: Option<usize>,
}

impl Task {
    /// A constant command.
    pub fn new(cmd: Command, start: StartKind) -> Task {
        Task { cmd, start, schedule: None, capture: None }
    }

    /// A command schedule (at least one segment; `cmd` is the first segment's).
    pub fn scheduled(segments: Vec<Segment>, start: StartKind) -> Task {
        assert!(!segments.is_empty(), "a schedule needs at least one segment");
        Task { cmd: segments[0].cmd, start, schedule: Some(segments), capture: None }
    }

    /// The same task started from walking capture `k` of the bank command.
    pub fn with_capture(self, k: usize) -> Task {
        Task { capture: Some(k), ..self }
    }
}

/// What happens to an env whose episode ended (module docs).
#[derive(Debug, Clone, PartialEq)]
pub enum AutoReset {
    /// The env becomes inactive until [`VecEnv::reset`].
    Off,
    /// Reset at once to a task drawn uniformly from `tasks` (per-env deterministic stream).
    Sample {
        /// The tasks drawn from.
        tasks: Vec<Task>,
        /// Seed of the per-env draws.
        seed: u64,
    },
}

/// An episode that ended during a step.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeEnd {
    /// What the episode was asked to do.
    pub task: Task,
    /// The episode's seed.
    pub seed: u64,
    /// Its metrics over the steps survived.
    pub metrics: EpisodeMetrics,
}

/// One env's running episode, as [`VecEnv::carry`] records it: enough for [`VecEnv::restore`]
/// to continue it in another process (PPO's resume across a segment boundary).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlotCarry {
    /// The episode's task; `None`: the env was never reset.
    pub task: Option<Task>,
    /// The episode seed.
    pub seed: u64,
    /// Episodes started in the env so far (the auto-reset stream's position).
    pub episodes: u64,
    /// Whether the env is stepped.
    pub active: bool,
    /// Control steps taken in the episode (rows of the carried actions).
    pub steps: usize,
}

/// Every env's running episode: the slots, the actions applied since each episode's start
/// (concatenated, `act_dim` per step) and the observation rows they led to.
#[derive(Debug, Clone, PartialEq)]
pub struct Carry {
    /// Per env.
    pub slots: Vec<SlotCarry>,
    /// Each active env's episode actions in env order, `sum(steps) * act_dim`.
    pub actions: Vec<f32>,
    /// The observation rows at the carry, `[N * obs_dim]` (checked after a replay).
    pub obs: Vec<f32>,
}

/// One step of `N` environments stepped together; per-env vectors have length N, row blocks N
/// rows. `E` says how an episode that ended went: [`EpisodeEnd`] here, the PPO loop's own
/// summary in `flypipe_rl::env` (the same struct, one definition).
#[derive(Debug, Clone)]
pub struct Transition<E> {
    /// `[N * obs_dim]` after the step; for an env that ended and was auto-reset, the first obs
    /// of its new episode.
    pub obs: Vec<f32>,
    /// Reward of the step (0 for inactive envs).
    pub reward: Vec<f32>,
    /// The episode ended by a failure (flip, too_low, too_far or physics): no bootstrap.
    pub terminated: Vec<bool>,
    /// The episode reached the time limit (bootstrap from `final_obs`).
    pub truncated: Vec<bool>,
    /// The last obs of an episode that ended this step, before any reset.
    pub final_obs: Vec<Option<Vec<f32>>>,
    /// How each episode that ended this step went.
    pub ended: Vec<Option<E>>,
    /// With `teacher` on, `[N * act_dim]`: the expert's mean action for the state each action
    /// was applied in; rows of inactive envs are 0.
    pub teacher: Option<Vec<f32>>,
}

impl<E> Transition<E> {
    /// The same step with each ended episode's summary mapped by `f`.
    pub fn map_ended<F>(self, f: impl Fn(E) -> F) -> Transition<F> {
        Transition {
            obs: self.obs,
            reward: self.reward,
            terminated: self.terminated,
            truncated: self.truncated,
            final_obs: self.final_obs,
            ended: self.ended.into_iter().map(|e| e.map(&f)).collect(),
            teacher: self.teacher,
        }
    }
}

/// The result of one [`VecEnv::step`]: task, seed and metrics of each episode that ended.
pub type StepOut = Transition<EpisodeEnd>;

/// One env slot.
struct Slot<'a> {
    env: Option<WalkEnv<'a>>,
    /// The slot's `Data` while no episode holds it.
    spare: Option<Data>,
    expert: Option<HybridTurningController>,
    task: Option<Task>,
    seed: u64,
    /// Episodes started in this slot.
    episodes: u64,
    active: bool,
    /// The teacher's label for the current state, once asked ([`VecEnv::teacher_actions`]).
    label: Option<Vec<f64>>,
    /// The actions applied in the current episode, as given to [`VecEnv::step`] (what a
    /// [`VecEnv::restore`] replays).
    actions: Vec<f32>,
}

/// Read-only context shared by the slots during a step.
struct Ctx<'c, 'a> {
    body: &'a dyn Body,
    bank: &'c StartBank,
    walk: &'c WalkConfig,
    inverse: &'c DriveInverse,
    gains: &'c TrackingGains,
    auto_reset: &'c AutoReset,
    teacher: bool,
}

/// Per-env result of a step.
#[derive(Default)]
struct EnvStep {
    reward: f32,
    terminated: bool,
    truncated: bool,
    final_obs: Option<Vec<f32>>,
    ended: Option<EpisodeEnd>,
}

impl<'a> Slot<'a> {
    /// Starts an episode of `task` from the bank in this slot.
    fn start(&mut self, ctx: &Ctx<'_, 'a>, task: Task, seed: u64) -> Result<()> {
        let st = ctx.bank.pick(task.cmd, task.start, seed, task.capture)?;
        let mut data = match self.env.take() {
            Some(e) => e.data,
            None => self.spare.take().expect("a slot holds its Data in its env or as spare"),
        };
        if let Err(e) = st.physics.restore(&mut data) {
            self.spare = Some(data);
            self.active = false;
            return Err(e);
        }
        let mut env = match &task.schedule {
            Some(segments) => WalkEnv::scheduled(ctx.body, ctx.walk.clone(), data, segments),
            None => WalkEnv::new(ctx.body, ctx.walk.clone(), data, task.cmd),
        };
        env.set_clock(&st.expert);
        self.env = Some(env);
        self.expert = Some(st.expert);
        self.task = Some(task);
        self.seed = seed;
        self.episodes += 1;
        self.active = true;
        self.label = None;
        self.actions.clear();
        Ok(())
    }

    /// The teacher's label for the current state (computed once per state).
    fn label(&mut self, ctx: &Ctx) -> &[f64] {
        if self.label.is_none() {
            let env = self.env.as_ref().expect("active slot has an env");
            let ex = self.expert.as_mut().expect("active slot has an expert");
            let a = Drive::Tracking(ctx.inverse, ctx.gains).step_expert(ex, env);
            self.label = Some(env.normalise(&a.joints, &a.adhesion));
        }
        self.label.as_deref().unwrap()
    }

    /// One step of an active slot: teacher label into `teacher_row`, the clipped action, the
    /// new obs into `obs_row`; an ended episode is handled per `ctx.auto_reset`.
    fn step(&mut self, ctx: &Ctx<'_, 'a>, index: usize, action: &[f32], obs_row: &mut [f32], teacher_row: &mut [f32]) -> Result<EnvStep> {
        if ctx.teacher || ctx.walk.clock_obs.enabled() {
            // With the clock in the observation the expert's CPG is the clock: it advances
            // every step, teacher or not.
            let l = self.label(ctx);
            for (t, &x) in teacher_row.iter_mut().zip(l) {
                *t = x as f32;
            }
        }
        self.label = None;
        self.actions.extend_from_slice(action);
        let act: Vec<f64> = action.iter().map(|&a| (a as f64).clamp(-1.0, 1.0)).collect();
        let env = self.env.as_mut().expect("active slot has an env");
        let mut out = EnvStep { reward: env.step(&act) as f32, ..EnvStep::default() };
        env.set_clock(self.expert.as_ref().expect("active slot has an expert"));
        let obs = env.observe();
        obs_row.copy_from_slice(&obs);
        let Some(reason) = env.done else { return Ok(out) };
        out.terminated = reason != EndReason::TimeLimit;
        out.truncated = reason == EndReason::TimeLimit;
        out.ended = Some(EpisodeEnd { task: self.task.clone().expect("active slot has a task"), seed: self.seed, metrics: env.metrics() });
        out.final_obs = Some(obs);
        match ctx.auto_reset {
            AutoReset::Off => self.active = false,
            AutoReset::Sample { tasks, seed } => {
                let (task, s) = sample_task(tasks, *seed, index, self.episodes);
                self.start(ctx, task, s).with_context(|| format!("auto-reset of env {index}"))?;
                obs_row.copy_from_slice(&self.env.as_ref().unwrap().observe());
            }
        }
        Ok(out)
    }
}

/// The task and episode seed of env `index`'s episode number `k` under [`AutoReset::Sample`].
pub fn sample_task(tasks: &[Task], seed: u64, index: usize, k: u64) -> (Task, u64) {
    let mut r = Rng::stream(Rng::stream(seed, index as u64).next_u64(), k);
    let i = ((r.uniform() * tasks.len() as f64) as usize).min(tasks.len() - 1);
    (tasks[i].clone(), r.next_u64())
}

/// N walking environments stepped together (module docs).
pub struct VecEnv<'a> {
    body: &'a dyn Body,
    inverse: DriveInverse,
    gains: TrackingGains,
    bank: Arc<StartBank>,
    walk: WalkConfig,
    teacher: bool,
    auto_reset: AutoReset,
    pool: rayon::ThreadPool,
    slots: Vec<Slot<'a>>,
    obs_dim: usize,
    act_dim: usize,
    /// Current observation rows, `[N * obs_dim]`.
    obs: Vec<f32>,
}

impl<'a> VecEnv<'a> {
    /// `n_envs` unset envs on `body` with starts from `bank` (which must have been built on the
    /// same model with the same `steps`, `expert` and control step: checked). `inverse` and
    /// `gains` drive the teacher.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        body: &'a dyn Body,
        steps: PreprogrammedSteps,
        expert: ExpertConfig,
        inverse: DriveInverse,
        gains: TrackingGains,
        bank: Arc<StartBank>,
        walk: WalkConfig,
        n_envs: usize,
        threads: usize,
        teacher: bool,
        auto_reset: AutoReset,
    ) -> Result<Self> {
        if n_envs == 0 {
            bail!("a VecEnv needs at least one env");
        }
        bank.check_compatible(body, &expert, &steps, &walk)?;
        if let AutoReset::Sample { tasks, .. } = &auto_reset {
            if tasks.is_empty() {
                bail!("AutoReset::Sample needs at least one task");
            }
        }
        let l = body.layout();
        let obs_dim = obs_layout(&walk, l.n_joints(), l.n_adhesion()).iter().map(|b| b.1).sum();
        let act_dim = l.n_action();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.max(1)).build().context("building the VecEnv thread pool")?;
        let slots = (0..n_envs)
            .map(|_| Slot { env: None, spare: Some(body.spawn()), expert: None, task: None, seed: 0, episodes: 0, active: false, label: None, actions: Vec::new() })
            .collect();
        Ok(VecEnv { body, inverse, gains, bank, walk, teacher, auto_reset, pool, slots, obs_dim, act_dim, obs: vec![0.0; n_envs * obs_dim] })
    }

    /// The shared read-only context, the slots, the obs rows and the pool, borrowed apart.
    fn parts(&mut self) -> (Ctx<'_, 'a>, &mut Vec<Slot<'a>>, &mut Vec<f32>, &rayon::ThreadPool) {
        let VecEnv { body, inverse, gains, bank, walk, teacher, auto_reset, pool, slots, obs, .. } = self;
        (Ctx { body: *body, bank, walk, inverse, gains, auto_reset, teacher: *teacher }, slots, obs, pool)
    }

    /// Starts a new episode of `task` with episode seed `seed` in env `i` (any state before).
    pub fn reset(&mut self, i: usize, task: Task, seed: u64) -> Result<()> {
        if i >= self.slots.len() {
            bail!("env {i} out of range ({} envs)", self.slots.len());
        }
        let od = self.obs_dim;
        let (ctx, slots, obs, _) = self.parts();
        slots[i].start(&ctx, task, seed).with_context(|| format!("resetting env {i}"))?;
        obs[i * od..(i + 1) * od].copy_from_slice(&slots[i].env.as_ref().unwrap().observe());
        Ok(())
    }

    /// [`VecEnv::reset`] for every env: `tasks[i]`, `seeds[i]`.
    pub fn reset_all(&mut self, tasks: &[Task], seeds: &[u64]) -> Result<()> {
        if tasks.len() != self.slots.len() || seeds.len() != self.slots.len() {
            bail!("reset_all: {} tasks and {} seeds for {} envs", tasks.len(), seeds.len(), self.slots.len());
        }
        for i in 0..self.slots.len() {
            self.reset(i, tasks[i].clone(), seeds[i])?;
        }
        Ok(())
    }

    /// Number of envs N.
    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// Observation size per env.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action size per env.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Whether the teacher runs alongside the envs.
    pub fn teacher(&self) -> bool {
        self.teacher
    }

    /// The start bank.
    pub fn bank(&self) -> &Arc<StartBank> {
        &self.bank
    }

    /// Current observations, `[N * obs_dim]` row-major (unset envs: 0; inactive: final obs).
    pub fn observe_all(&self) -> Vec<f32> {
        self.obs.clone()
    }

    /// Env `i`'s current (or, when inactive, last) episode, for callers that record per-step
    /// body data. Panics if env `i` was never reset.
    pub fn env(&self, i: usize) -> &WalkEnv<'a> {
        self.slots[i].env.as_ref().unwrap_or_else(|| panic!("env {i} was never reset"))
    }

    /// Env `i`'s expert (teacher) state; `None` before its first reset.
    pub fn expert(&self, i: usize) -> Option<&HybridTurningController> {
        self.slots[i].expert.as_ref()
    }

    /// Task of env `i`'s current (or last) episode; `None` before its first reset.
    pub fn task(&self, i: usize) -> Option<&Task> {
        self.slots[i].task.as_ref()
    }

    /// Seed of env `i`'s current (or last) episode; `None` before its first reset.
    pub fn episode_seed(&self, i: usize) -> Option<u64> {
        self.slots[i].task.as_ref().map(|_| self.slots[i].seed)
    }

    /// Episodes started in env `i` so far (resets and auto-resets).
    pub fn episodes(&self, i: usize) -> u64 {
        self.slots[i].episodes
    }

    /// Whether env `i` is stepped (reset and its episode not ended, or auto-reset).
    pub fn active(&self, i: usize) -> bool {
        self.slots[i].active
    }

    /// Every env's running episode ([`Carry`]): what [`VecEnv::restore`] needs to continue the
    /// episodes in a VecEnv built the same way, in this or another process.
    pub fn carry(&self) -> Carry {
        let slots = self
            .slots
            .iter()
            .map(|s| SlotCarry { task: s.task.clone(), seed: s.seed, episodes: s.episodes, active: s.active, steps: if s.active { s.actions.len() / self.act_dim } else { 0 } })
            .collect();
        let actions = self.slots.iter().filter(|s| s.active).flat_map(|s| s.actions.iter().copied()).collect();
        Carry { slots, actions, obs: self.obs.clone() }
    }

    /// Continues the episodes of `carry` (from [`VecEnv::carry`] of a VecEnv on the same body,
    /// bank, tasks and auto-reset): each active env restarts its episode from the bank and
    /// replays the episode's actions alone, teacher and clock included, so its physics, expert
    /// and reference are where they were, bit for bit (MuJoCo is deterministic on one machine
    /// and build). Errors, leaving the envs in no defined state, when the carry does not fit
    /// this VecEnv, a replayed episode ends early, or an observation differs from the carried
    /// one (another build, machine or configuration).
    pub fn restore(&mut self, carry: &Carry) -> Result<()> {
        let (n, ad, od) = (self.slots.len(), self.act_dim, self.obs_dim);
        if carry.slots.len() != n || carry.obs.len() != n * od {
            bail!("restore: a carry of {} envs ({} obs values) for {n} envs of {od}", carry.slots.len(), carry.obs.len());
        }
        let total: usize = carry.slots.iter().filter(|c| c.active).map(|c| c.steps).sum();
        if carry.actions.len() != total * ad {
            bail!("restore: {} carried action values for {total} steps of {ad}", carry.actions.len());
        }
        let mut offset = 0;
        let (ctx, slots, obs, _) = self.parts();
        for (i, c) in carry.slots.iter().enumerate() {
            let slot = &mut slots[i];
            let row = &mut obs[i * od..(i + 1) * od];
            match (&c.task, c.active) {
                (Some(task), true) => {
                    slot.start(&ctx, task.clone(), c.seed).with_context(|| format!("restore: restarting env {i}"))?;
                    slot.episodes = c.episodes;
                    row.copy_from_slice(&slot.env.as_ref().expect("a started slot has an env").observe());
                    let mut labels = vec![0f32; if ctx.teacher { ad } else { 0 }];
                    for k in 0..c.steps {
                        let a = &carry.actions[offset + k * ad..offset + (k + 1) * ad];
                        let r = slot.step(&ctx, i, a, row, &mut labels)?;
                        if r.ended.is_some() {
                            bail!("restore: env {i}'s replayed episode ended at step {} of {} (not the carried environment)", k + 1, c.steps);
                        }
                    }
                    offset += c.steps * ad;
                }
                (_, false) => {
                    // Never reset, or ended under AutoReset::Off: not stepped until a reset.
                    slot.active = false;
                    slot.episodes = c.episodes;
                    row.copy_from_slice(&carry.obs[i * od..(i + 1) * od]);
                }
                (None, true) => bail!("restore: env {i} is active without a task"),
            }
        }
        if let Some(k) = (0..n * od).find(|&k| obs[k].to_bits() != carry.obs[k].to_bits()) {
            bail!("restore: env {}'s observation {} is {} after the replay, {} when carried (not the same environment)", k / od, k % od, obs[k], carry.obs[k]);
        }
        Ok(())
    }

    /// The teacher's labels for the current states, `[N * act_dim]` (inactive rows 0): computed
    /// once per state (advancing each expert's CPG by one control step); the next
    /// [`VecEnv::step`] reuses them. Errors when the teacher is off.
    pub fn teacher_actions(&mut self) -> Result<Vec<f32>> {
        if !self.teacher {
            bail!("teacher_actions: this VecEnv runs without a teacher");
        }
        let ad = self.act_dim;
        let mut out = vec![0.0f32; self.slots.len() * ad];
        let (ctx, slots, _, pool) = self.parts();
        pool.install(|| {
            slots.par_iter_mut().zip(out.par_chunks_mut(ad)).filter(|(s, _)| s.active).for_each(|(s, row)| {
                for (t, &x) in row.iter_mut().zip(s.label(&ctx)) {
                    *t = x as f32;
                }
            })
        });
        Ok(out)
    }

    /// Applies `actions` (`[N * act_dim]`, normalised; rows of inactive envs are ignored) to
    /// every active env for one control step (module docs).
    pub fn step(&mut self, actions: &[f32]) -> Result<StepOut> {
        let (n, ad, od) = (self.slots.len(), self.act_dim, self.obs_dim);
        if actions.len() != n * ad {
            bail!("step: {} actions for {n} envs x {ad}", actions.len());
        }
        for (i, s) in self.slots.iter().enumerate() {
            if s.active {
                if let Some(j) = actions[i * ad..(i + 1) * ad].iter().position(|a| !a.is_finite()) {
                    bail!("step: env {i} action dimension {j} is not finite ({})", actions[i * ad + j]);
                }
            }
        }
        let with_teacher = self.teacher;
        let mut teacher = vec![0.0f32; if with_teacher { n * ad } else { 0 }];
        // One teacher row per env; empty rows when the teacher is off.
        let mut rows: Vec<&mut [f32]> = if with_teacher { teacher.chunks_mut(ad).collect() } else { (0..n).map(|_| Default::default()).collect() };
        let (ctx, slots, obs, pool) = self.parts();
        let results: Vec<Result<EnvStep>> = pool.install(|| {
            slots
                .par_iter_mut()
                .zip(obs.par_chunks_mut(od))
                .zip(actions.par_chunks(ad))
                .zip(rows.par_iter_mut())
                .enumerate()
                .map(|(i, (((s, o), a), t))| if s.active { s.step(&ctx, i, a, o, t) } else { Ok(EnvStep::default()) })
                .collect()
        });
        drop(rows);
        let mut out = StepOut {
            obs: Vec::new(),
            reward: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_obs: Vec::with_capacity(n),
            ended: Vec::with_capacity(n),
            teacher: with_teacher.then_some(teacher),
        };
        for r in results {
            let r = r?;
            out.reward.push(r.reward);
            out.terminated.push(r.terminated);
            out.truncated.push(r.truncated);
            out.final_obs.push(r.final_obs);
            out.ended.push(r.ended);
        }
        out.obs = self.obs.clone();
        Ok(out)
    }
}
