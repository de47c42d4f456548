//! Imitation learning: fit a policy's Gaussian to the expert's on the expert's own observations
//! (paper Sec. 3.2, App. A and E). Read top to bottom: the parameters, the loss, the data
//! (episode-wise split, sequences), the learning-rate schedule, the training loop, the logs.
//!
//! The loss per control step (paper Eq. in Sec. 3.2). The paper writes `(mu_t, sigma_t)` for
//! the policy being trained and `(mu_s, sigma_s)` for the expert ("source"); here `p` is the
//! policy (student) and `e` the expert:
//!
//! ```text
//! L = KL(N(mu_p, sigma_p^2) || N(mu_e, sigma_e^2))           (kl_direction = policy_expert, the paper's)
//!  or KL(N(mu_e, sigma_e^2) || N(mu_p, sigma_p^2))           (kl_direction = expert_policy: forward KL, mass-covering)
//!     + lambda(step) (||mu_p - mu_e||^2 + alpha ||log sigma_p - log sigma_e||^2)
//! lambda(step) = max(0, lambda0 (1 - step / lambda_steps))     (App. F: lambda0 = 10, lambda_steps = 100)
//! ```
//!
//! KL and the squared norms are summed over action dimensions and averaged over the steps of a
//! batch; `step` counts optimizer updates. Every model trains through the same loop: batches of
//! sequences of `seq_len` control steps cut from within episodes, the state cleared at each
//! sequence's start (App. F: "reset_net clears all LIF states at the start of each sequence"),
//! optionally warmed up on the `burn_in` steps before it without loss or gradient (fewer at the
//! start of an episode, whose state starts from zeros as in closed loop: a window's [`Window`]),
//! then unrolled with backpropagation through the whole sequence (truncated BPTT). Under
//! `order: carried` ([`WindowOrder::Carried`]) a window instead starts from the state the model
//! reached at the end of the window before it in the same episode. A feed-forward model simply
//! ignores the sequence structure.
//!
//! Deterministic on CPU for a fixed seed: parameters come from libtorch's generator seeded
//! once, the data order from a seeded SplitMix64 ([`Rng`]), and every reduction runs in a fixed
//! order. The kept weights are those of the epoch with the best validation score (`select_by`:
//! the KL, or the whole loss). A run can resume after a kill from a snapshot written at the end
//! of every epoch ([`train_with`], [`resume`]) and ends with the same bits as an uninterrupted
//! one.
//!
//! The machinery PPO shares lives in its own modules: the generator ([`crate::rng`]), the
//! plateau schedule ([`crate::schedule`]), the gradient clip ([`crate::optim::clip_grad_norm`]),
//! the Parquet writer ([`crate::logs`]) and the atomic snapshot files ([`crate::snapshot`]).

use crate::checkpoint;
use crate::logs::{bools, f64s, i64s, write_parquet};
use crate::optim::{clip_grad_norm, AdamW, DecayOn};
use crate::policy::{Gaussian, Policy};
use anyhow::{bail, ensure, Context, Result};
use flypipe_dataset::Dataset;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Kind, Tensor};

/// The data-order generator (SplitMix64), shared with PPO: [`crate::rng::Rng`].
pub use crate::rng::Rng;
/// The learning-rate scheduler (`ReduceLROnPlateau`): [`crate::schedule::Plateau`].
pub use crate::schedule::Plateau;

/// The IL stage's training parameters (defaults and provenance: `pipeline.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IlParams {
    /// Passes over the training sequences.
    pub epochs: usize,
    /// Sequences per update (the environment batch `B` of the model).
    pub batch_size: usize,
    /// Control steps per sequence (the truncated-BPTT length).
    pub seq_len: usize,
    /// Warm-up steps before each sequence (state only: no loss, no gradient).
    pub burn_in: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// AdamW decoupled weight decay.
    pub weight_decay: f64,
    /// Which variables the decay shrinks.
    pub decay_on: DecayOn,
    /// Clip the global gradient norm to this value.
    pub grad_clip: f64,
    /// Weight of the log-sigma MSE.
    pub alpha: f64,
    /// lambda(0).
    pub lambda0: f64,
    /// Updates over which lambda decays linearly to 0.
    pub lambda_steps: f64,
    /// ReduceLROnPlateau factor.
    pub plateau_factor: f64,
    /// ReduceLROnPlateau patience (epochs without improvement).
    pub plateau_patience: usize,
    /// ReduceLROnPlateau relative improvement threshold.
    pub plateau_threshold: f64,
    /// Learning-rate floor.
    pub min_lr: f64,
    /// Fraction of episodes held out for validation.
    pub val_fraction: f64,
    /// Seed of the episode split (the same for every model and seed, so all see the same data).
    pub split_seed: u64,
    /// Cap on training sequences per epoch (0 = all), drawn afresh each epoch.
    pub max_sequences_per_epoch: usize,
    /// Cap on validation sequences (0 = all): a fixed subset, drawn once with `split_seed`.
    pub max_val_sequences: usize,
    /// Which validation quantity picks the epoch whose weights are kept.
    pub select_by: SelectBy,
    /// The direction of the KL term.
    pub kl_direction: KlDirection,
    /// How the action dimensions are weighted in the loss.
    pub balance: Balance,
    /// Which episodes are held out for validation.
    pub split: SplitRule,
    /// Closed-loop validation every this many epochs (0: never; needs a
    /// [`TrainOptions::closed_loop`] check).
    pub closed_loop_every: usize,
    /// How training windows are ordered, and which state each starts from.
    #[serde(default)]
    pub order: WindowOrder,
    /// Polyak averaging of the weights (an exponential moving average, decay per update): after
    /// every update `avg <- ema * avg + (1 - ema) * w`, from the run's starting weights;
    /// validation, the closed-loop check, the kept epoch and the result are the average's,
    /// training goes on from the live weights. 0 (the default): off, the weights as trained.
    #[serde(default)]
    pub ema: f64,
    /// The batch's sequences in this many parts (1 or 2), each part's forward and backward on
    /// its own thread ([`TrainOptions::replica`] runs the second) and the gradients added in part
    /// order: the same update as one part in exact arithmetic, rounded differently, and the same
    /// bytes whatever the machine's core count (each part on one libtorch thread). 1 (absent in
    /// older configurations): one part, on the calling thread.
    #[serde(default = "one_part")]
    pub batch_parts: usize,
}

fn one_part() -> usize {
    1
}

/// The order of the training windows and the state each one starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WindowOrder {
    /// Windows shuffled across episodes; each starts from a cleared state (after its
    /// `burn_in` warm-up).
    #[default]
    Shuffled,
    /// Each of the batch's `batch_size` lanes walks one episode's windows in order, the state
    /// the model reached at the end of a window carried (detached) into the next, and takes
    /// the next episode of a shuffled queue, from a cleared state, when its episode ends
    /// (truncated BPTT over whole episodes, [`carried_plan`]); the state a window trains from
    /// is then the one the model itself reached on the preceding steps. Needs `burn_in: 0`.
    Carried,
}

/// One update of [`WindowOrder::Carried`]: a window per lane, and which lanes start a new
/// episode (their state is cleared before the window).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CarriedBatch {
    /// Per lane, the window it trains on.
    pub windows: Vec<Window>,
    /// Per lane, whether the window is its episode's first.
    pub fresh: Vec<bool>,
}

/// An epoch's updates under [`WindowOrder::Carried`]: `min(lanes, episodes)` lanes over the
/// episodes `spans` taken in the order `queue` (indices into `spans`), each episode tiled as
/// [`windows`] tiles it (episodes shorter than `seq_len` skipped). The epoch ends when a lane
/// needs another episode and the queue is empty; the windows the other lanes had left are not
/// trained on in that epoch (at most `lanes - 1` episode tails, reshuffled next epoch).
pub fn carried_plan(spans: &[(usize, usize)], queue: &[usize], seq_len: usize, lanes: usize) -> Vec<CarriedBatch> {
    let mut eps = queue.iter().map(|&i| spans[i]).filter(|&(_, len)| len >= seq_len);
    let n_lanes = lanes.min(queue.iter().filter(|&&i| spans[i].1 >= seq_len).count());
    // Per lane: (episode start, episode length, next offset).
    let mut cur: Vec<(usize, usize, usize)> = Vec::with_capacity(n_lanes);
    for _ in 0..n_lanes {
        let (a, len) = eps.next().expect("counted above");
        cur.push((a, len, 0));
    }
    let mut out = Vec::new();
    if n_lanes == 0 {
        return out;
    }
    loop {
        let mut fresh = vec![false; n_lanes];
        for (lane, c) in cur.iter_mut().enumerate() {
            if c.2 + seq_len > c.1 {
                let Some((a, len)) = eps.next() else { return out };
                *c = (a, len, 0);
            }
            fresh[lane] = c.2 == 0;
        }
        let windows = cur.iter().map(|c| Window { start: c.0 + c.2, burn: 0 }).collect();
        cur.iter_mut().for_each(|c| c.2 += seq_len);
        out.push(CarriedBatch { windows, fresh });
    }
}

/// How the loss weighs the action dimensions (the dataset's `act_layout` names the blocks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Balance {
    /// Every dimension weighs 1: the loss is summed over dimensions (the paper's one Gaussian).
    Sum,
    /// Every block of the action layout weighs the same in total: dimension d of block b gets
    /// `act_dim / (n_blocks * size_b)` (the weights still sum to `act_dim`), so 6 adhesion
    /// dimensions count as much as 42 joint targets, no more.
    Blocks,
}

/// Per-dimension loss weights for an action layout of block sizes `blocks` under `balance`.
pub fn dim_weights(blocks: &[usize], balance: Balance) -> Vec<f32> {
    let act_dim: usize = blocks.iter().sum();
    match balance {
        Balance::Sum => vec![1.0; act_dim],
        Balance::Blocks => blocks
            .iter()
            .flat_map(|&n| std::iter::repeat_n((act_dim as f64 / (blocks.len() * n) as f64) as f32, n))
            .collect(),
    }
}

/// Which episodes validate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitRule {
    /// A random `val_fraction` of the episodes (drawn with `split_seed`).
    Random,
    /// The dataset's own held-out episodes: every episode whose `split` is not `train` (held-out
    /// seeds and held-out commands; `val_fraction` is not used).
    Dataset,
}

/// What a closed-loop check of the policy measured (the caller runs it, e.g. the `il` stage
/// through `flypipe_rl::closed_loop`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopScore {
    /// Fraction of episodes that reached the time limit.
    pub survival: f64,
    /// Heading error over the whole horizon, a step after a termination counting 180 degrees.
    pub horizon_angle_error_deg: f64,
}

/// Which KL the IL loss minimises (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KlDirection {
    /// `KL(policy || expert)`, as the paper writes it (reverse KL: mode-seeking).
    PolicyExpert,
    /// `KL(expert || policy)` (forward KL: the policy covers the expert's spread).
    ExpertPolicy,
}

/// The validation quantity that picks the best epoch (the one whose weights training returns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectBy {
    /// The KL term (in the configured direction): what the paper's validation curves report;
    /// independent of the annealed `lambda`.
    Kl,
    /// The training objective `KL + lambda (MSE terms)`, with `lambda` of the epoch's last
    /// update (so early epochs, with a large `lambda`, score higher).
    Loss,
    /// The closed-loop check's horizon angle error (falls count 180 degrees), run every
    /// `closed_loop_every` epochs; only checked epochs are candidates.
    ClosedLoop,
}

impl SelectBy {
    /// The selection score of an epoch (lower is better; `None`: not a candidate).
    pub fn score(self, val: &Parts, closed_loop: Option<&ClosedLoopScore>) -> Option<f64> {
        match self {
            SelectBy::Kl => Some(val.kl),
            SelectBy::Loss => Some(val.loss),
            SelectBy::ClosedLoop => closed_loop.map(|c| c.horizon_angle_error_deg),
        }
    }
}

/// `lambda(step) = max(0, lambda0 (1 - step / lambda_steps))`.
pub fn lambda(p: &IlParams, step: usize) -> f64 {
    (p.lambda0 * (1.0 - step as f64 / p.lambda_steps)).max(0.0)
}

/// The loss of one batch of steps and its parts (scalars, means over the batch).
pub struct Loss {
    /// `kl + lambda (mu_mse + alpha log_std_mse)`, each term weighted per dimension
    /// ([`dim_weights`]).
    pub total: Tensor,
    /// The KL term in the configured direction, summed over action dimensions, unweighted
    /// (the paper's validation quantity, whatever the balance).
    pub kl: Tensor,
    /// `||mu_s - mu_t||^2`.
    pub mu_mse: Tensor,
    /// `||log sigma_s - log sigma_t||^2`.
    pub log_std_mse: Tensor,
}

/// The IL loss for a student Gaussian against the teacher's `mu_t`, `std_t` (`[B, act_dim]`),
/// unweighted (every dimension weighs 1).
pub fn il_loss(s: &Gaussian, mu_t: &Tensor, std_t: &Tensor, lambda: f64, alpha: f64, dir: KlDirection) -> Loss {
    il_loss_weighted(s, mu_t, std_t, lambda, alpha, dir, None)
}

/// [`il_loss`] with per-dimension weights `w` (`[act_dim]`, [`dim_weights`]) on every term of
/// the objective; the reported `kl`, `mu_mse` and `log_std_mse` stay unweighted sums.
pub fn il_loss_weighted(s: &Gaussian, mu_t: &Tensor, std_t: &Tensor, lambda: f64, alpha: f64, dir: KlDirection, w: Option<&Tensor>) -> Loss {
    let (ls, lt) = (s.std.log(), std_t.log());
    let d = mu_t - &s.mean;
    // Per dimension, [B, act_dim].
    let kl_d = match dir {
        KlDirection::ExpertPolicy => &ls - &lt + (std_t.square() + d.square()) / (s.std.square() * 2.0) - 0.5,
        KlDirection::PolicyExpert => &lt - &ls + (s.std.square() + d.square()) / (std_t.square() * 2.0) - 0.5,
    };
    let mse_d = d.square();
    let lse_d = (&ls - &lt).square();
    let red = |t: &Tensor| t.sum_dim_intlist(-1, false, Kind::Float).mean(Kind::Float);
    let (kl, mu_mse, log_std_mse) = (red(&kl_d), red(&mse_d), red(&lse_d));
    let total = match w {
        None => &kl + (&mu_mse + &log_std_mse * alpha) * lambda,
        Some(w) => red(&(&kl_d * w)) + (red(&(&mse_d * w)) + red(&(&lse_d * w)) * alpha) * lambda,
    };
    Loss { total, kl, mu_mse, log_std_mse }
}

/// Episode-wise split by `rule`: `(train, validation)` lists of `(first row, length)` spans.
pub fn split_by(data: &Dataset, rule: SplitRule, val_fraction: f64, seed: u64) -> Result<(Vec<(usize, usize)>, Vec<(usize, usize)>)> {
    match rule {
        SplitRule::Random => split_episodes(data, val_fraction, seed),
        SplitRule::Dataset => {
            let split: std::collections::HashMap<i32, &str> = data.episodes.iter().map(|e| (e.episode, e.split.as_str())).collect();
            let (mut train, mut val) = (Vec::new(), Vec::new());
            for (start, len) in data.steps.episode_spans() {
                let ep = data.steps.episode[start];
                match split.get(&ep) {
                    Some(&"train") => train.push((start, len)),
                    Some(_) => val.push((start, len)),
                    None => bail!("steps.parquet: episode {ep} (row {start}) is not in episodes.parquet"),
                }
            }
            ensure!(!train.is_empty() && !val.is_empty(), "split: dataset needs training and held-out episodes; the dataset has {} and {}", train.len(), val.len());
            Ok((train, val))
        }
    }
}

/// Random episode-wise split: `(train, validation)` lists of `(first row, length)` spans.
pub fn split_episodes(data: &Dataset, val_fraction: f64, seed: u64) -> Result<(Vec<(usize, usize)>, Vec<(usize, usize)>)> {
    let mut spans = data.steps.episode_spans();
    ensure!(spans.len() >= 2, "IL needs at least 2 episodes (one for validation), the dataset has {}", spans.len());
    Rng::new(seed).shuffle(&mut spans);
    let n_val = ((spans.len() as f64 * val_fraction).round() as usize).clamp(1, spans.len() - 1);
    let val = spans.split_off(spans.len() - n_val);
    Ok((spans, val))
}

/// One training or validation sequence: `seq_len` loss rows from `start`, after `burn` warm-up
/// rows before it (`burn_in`, or fewer where the episode starts less than `burn_in` rows
/// earlier: its state then starts from zeros at the episode's first row, as in closed loop).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Window {
    /// First loss row.
    pub start: usize,
    /// Warm-up rows just before `start`, inside the episode.
    pub burn: usize,
}

impl Window {
    /// The first row the window reads (its warm-up's first).
    pub fn first(&self) -> usize {
        self.start - self.burn
    }
}

/// Windows: each episode tiled from its first step with stride `seq_len` (every loss row
/// belongs to one window; a tail shorter than `seq_len` is left out), each warmed up on up to
/// `burn_in` rows before it within its episode.
pub fn windows(spans: &[(usize, usize)], seq_len: usize, burn_in: usize) -> Vec<Window> {
    let mut out = Vec::new();
    for &(start, len) in spans {
        let mut s = 0;
        while s + seq_len <= len {
            out.push(Window { start: start + s, burn: s.min(burn_in) });
            s += seq_len;
        }
    }
    out
}

/// The longest warm-up among `wins` (the batch is unrolled over it).
fn max_burn(wins: &[Window]) -> usize {
    wins.iter().map(|w| w.burn).max().unwrap_or(0)
}

/// `[pre + seq_len, B, dim]` rows of each window, aligned at its loss start: position `t` holds
/// row `start - pre + t`; positions before the window's warm-up repeat its first row (they are
/// stepped and then cleared, see [`warm_up`]).
fn gather(values: &[f32], dim: usize, wins: &[Window], pre: usize, seq_len: usize) -> Tensor {
    let (b, rows) = (wins.len(), pre + seq_len);
    let mut out = vec![0f32; rows * b * dim];
    for t in 0..rows {
        for (j, w) in wins.iter().enumerate() {
            let r = (w.start + t).saturating_sub(pre).max(w.first());
            out[(t * b + j) * dim..(t * b + j + 1) * dim].copy_from_slice(&values[r * dim..(r + 1) * dim]);
        }
    }
    Tensor::from_slice(&out).view([rows as i64, b as i64, dim as i64])
}

/// Runs the warm-up of a batch (`obs` from [`gather`] with `pre` = [`max_burn`]) without
/// gradient: from a cleared state, each window's state is cleared again just before its own
/// first row, so it enters its loss rows with exactly its `burn` rows of history; the state is
/// then detached. Returns with the policy ready for row `pre`.
fn warm_up(policy: &mut dyn Policy, obs: &Tensor, wins: &[Window], pre: usize) {
    policy.reset();
    let clear_at = |t: usize| -> Vec<bool> { wins.iter().map(|w| pre - w.burn == t).collect() };
    if pre == 0 {
        return;
    }
    tch::no_grad(|| {
        for t in 0..pre {
            let clear = clear_at(t);
            if t > 0 && clear.iter().any(|&c| c) {
                policy.reset_where(&clear);
            }
            policy.step(&obs.get(t as i64));
        }
    });
    policy.detach_state();
    let clear = clear_at(pre);
    if clear.iter().any(|&c| c) {
        policy.reset_where(&clear);
    }
}

/// Sums of the loss parts over a batch, as `f64`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Parts {
    /// Total loss.
    pub loss: f64,
    /// KL.
    pub kl: f64,
    /// mu MSE.
    pub mu_mse: f64,
    /// log-sigma MSE.
    pub log_std_mse: f64,
}

impl Parts {
    fn add(&mut self, o: Parts, w: f64) {
        self.loss += o.loss * w;
        self.kl += o.kl * w;
        self.mu_mse += o.mu_mse * w;
        self.log_std_mse += o.log_std_mse * w;
    }
}

/// Runs one batch of sequences through the policy and returns the mean loss over its
/// `seq_len` loss steps (with the autograd graph when not under `no_grad`). The batch moves to
/// the policy's device once; `w` must be there already. The parts are read back once per batch
/// (one device synchronisation, not four per step).
///
/// With `carried` (per lane: the window starts its episode), the state is not cleared but
/// carried from the previous batch, cleared only in those lanes ([`WindowOrder::Carried`]).
fn sequence_loss(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], p: &IlParams, lam: f64, w: &Tensor, carried: Option<&[bool]>) -> Result<(Tensor, Parts)> {
    let (od, ad) = (data.summary.obs_dim, data.summary.act_dim);
    let dev = policy.device();
    let pre = max_burn(wins);
    let obs = gather(&data.steps.obs, od, wins, pre, p.seq_len).to_device(dev);
    let mu = gather(&data.steps.expert_mean, ad, wins, pre, p.seq_len).to_device(dev);
    let sd = gather(&data.steps.expert_std, ad, wins, pre, p.seq_len).to_device(dev);
    match carried {
        Some(fresh) => {
            if fresh.iter().any(|&f| f) {
                policy.reset_where(fresh);
            }
        }
        None => warm_up(policy, &obs, wins, pre),
    }
    let mut total = Tensor::zeros([], (Kind::Float, dev));
    let mut per_step = Vec::with_capacity(p.seq_len);
    for t in pre..pre + p.seq_len {
        let g = policy.step(&obs.get(t as i64));
        let l = il_loss_weighted(&g, &mu.get(t as i64), &sd.get(t as i64), lam, p.alpha, p.kl_direction, Some(w));
        per_step.push(Tensor::stack(&[l.total.detach(), l.kl.detach(), l.mu_mse.detach(), l.log_std_mse.detach()], 0));
        total = total + l.total;
    }
    let values = Vec::<f64>::try_from(Tensor::stack(&per_step, 0).to_kind(Kind::Double).flatten(0, -1))?;
    let mut parts = Parts::default();
    for v in values.chunks_exact(4) {
        parts.add(Parts { loss: v[0], kl: v[1], mu_mse: v[2], log_std_mse: v[3] }, 1.0 / p.seq_len as f64);
    }
    Ok((total / p.seq_len as f64, parts))
}

/// One update's forward and backward with the batch in two parts: the first
/// `ceil(len / 2)` windows on `policy` (this thread), the rest on `rep` (another thread, one
/// libtorch thread), each part's loss weighted by its share of the batch; then `rep`'s gradients
/// are added to `policy`'s, in that order. `rep`'s parameters share `policy`'s storage and its
/// normaliser is `policy`'s (both set here first). A batch of one window runs on `policy` alone.
#[allow(clippy::too_many_arguments)]
fn two_part_backward(policy: &mut dyn Policy, rep: &mut dyn Policy, data: &Dataset, batch: &[Window], p: &IlParams, lam: f64, w: &Tensor, carried: Option<&[bool]>) -> Result<Parts> {
    crate::replica::share_parameters(policy, rep)?;
    let n = batch.len();
    let na = n.div_ceil(2);
    let (wa, wb) = batch.split_at(na);
    let (ca, cb) = match carried {
        Some(c) => (Some(&c[..na]), Some(&c[na..])),
        None => (None, None),
    };
    // (A tensor is Send but not Sync: the second thread gets its own handle on the weights.)
    let part = |pol: &mut dyn Policy, wins: &[Window], c: Option<&[bool]>, w: &Tensor| -> Result<Parts> {
        let (loss, parts) = sequence_loss(pol, data, wins, p, lam, w, c)?;
        (loss * (wins.len() as f64 / n as f64)).backward();
        Ok(parts)
    };
    if wb.is_empty() {
        return part(policy, wa, ca, w);
    }
    let part = &part;
    let w2 = w.shallow_clone();
    let rep_t: &mut dyn Policy = &mut *rep;
    let (ra, rb) = std::thread::scope(|s| {
        let second = s.spawn(move || {
            tch::set_num_threads(1);
            part(rep_t, wb, cb, &w2)
        });
        let first = part(policy, wa, ca, w);
        (first, second.join())
    });
    let (pa, pb) = (ra?, rb.map_err(|_| anyhow::anyhow!("the second part's thread panicked"))??);
    // The replica's gradients into the policy's, then cleared for its next part.
    crate::replica::add_gradients(policy, rep)?;
    let mut parts = Parts::default();
    parts.add(pa, na as f64 / n as f64);
    parts.add(pb, (n - na) as f64 / n as f64);
    Ok(parts)
}

/// The per-dimension loss weights of `data`'s action layout under `p.balance`, as a tensor.
pub fn loss_weights(data: &Dataset, p: &IlParams) -> Result<Tensor> {
    let blocks: Vec<usize> = data.summary.act_layout.iter().map(|b| b.size).collect();
    ensure!(blocks.iter().sum::<usize>() == data.summary.act_dim, "the action layout adds up to {}, act_dim is {}", blocks.iter().sum::<usize>(), data.summary.act_dim);
    Ok(Tensor::from_slice(&dim_weights(&blocks, p.balance)))
}

/// Mean loss over every validation window, batched like training, without gradient.
pub fn evaluate(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], p: &IlParams, lam: f64) -> Result<Parts> {
    let w = loss_weights(data, p)?.to_device(policy.device());
    let mut sum = Parts::default();
    tch::no_grad(|| -> Result<()> {
        for chunk in wins.chunks(p.batch_size) {
            let (_, parts) = sequence_loss(policy, data, chunk, p, lam, &w, None)?;
            sum.add(parts, chunk.len() as f64 / wins.len() as f64);
        }
        Ok(())
    })?;
    policy.reset();
    Ok(sum)
}

/// One action block's held-out fit ([`fit_by_block`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BlockFit {
    /// 1 - SSE / SST over the block's dimensions and steps, SST about each dimension's mean
    /// over those steps (NaN where the expert's action does not vary there).
    pub r2: f64,
    /// sqrt(SSE / (steps x dimensions)): the error of one dimension at one step, in the scaled
    /// units (rad for joint targets). R^2 alone misleads across commands: a slow gait's
    /// smaller excursions lower it at the same error.
    pub rmse: f64,
}

/// The fit of one group of windows ([`fit_by_group`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupFit {
    /// Loss steps measured.
    pub steps: usize,
    /// Per action block, in the layout's order: `(block name, fit)`.
    pub blocks: Vec<(String, BlockFit)>,
}

impl GroupFit {
    /// R^2 per block, by name (il.json's `fit_r2`).
    pub fn r2(&self) -> std::collections::BTreeMap<String, f64> {
        self.blocks.iter().map(|(k, b)| (k.clone(), b.r2)).collect()
    }

    /// RMSE per block, by name (il.json's `fit_rmse`).
    pub fn rmse(&self) -> std::collections::BTreeMap<String, f64> {
        self.blocks.iter().map(|(k, b)| (k.clone(), b.rmse)).collect()
    }
}

/// Per action dimension, the sums a fit is made of: steps, sum and sum of squares of the
/// expert's mean, and the squared error of the policy's; groups add up exactly.
#[derive(Debug, Clone)]
struct FitSums {
    n: usize,
    y: Vec<f64>,
    y2: Vec<f64>,
    sse: Vec<f64>,
}

impl FitSums {
    fn new(dims: usize) -> Self {
        FitSums { n: 0, y: vec![0.0; dims], y2: vec![0.0; dims], sse: vec![0.0; dims] }
    }

    /// Adds one step: the expert's mean `y` and the policy's `yh`.
    fn add_step(&mut self, y: &[f32], yh: &[f32]) {
        self.n += 1;
        for d in 0..y.len() {
            let (y, yh) = (y[d] as f64, yh[d] as f64);
            self.y[d] += y;
            self.y2[d] += y * y;
            self.sse[d] += (y - yh) * (y - yh);
        }
    }

    fn merge(&mut self, o: &FitSums) {
        self.n += o.n;
        for d in 0..self.y.len() {
            self.y[d] += o.y[d];
            self.y2[d] += o.y2[d];
            self.sse[d] += o.sse[d];
        }
    }

    /// The fit per block of `layout`, dimension `d` scaled by `scale[d]`.
    fn fit(&self, layout: &[flypipe_dataset::ObsField], scale: &[f64]) -> GroupFit {
        let n = self.n as f64;
        let mut blocks = Vec::with_capacity(layout.len());
        let mut d0 = 0;
        for b in layout {
            let (mut sse, mut sst) = (0.0f64, 0.0f64);
            for d in d0..d0 + b.size {
                let s2 = scale[d] * scale[d];
                sse += s2 * self.sse[d];
                // Sum of squares about the mean; >= 0 up to rounding.
                sst += s2 * (self.y2[d] - self.y[d] * self.y[d] / n).max(0.0);
            }
            let r2 = if sst > 0.0 { 1.0 - sse / sst } else { f64::NAN };
            blocks.push((b.name.clone(), BlockFit { r2, rmse: (sse / (n * b.size as f64)).sqrt() }));
            d0 += b.size;
        }
        GroupFit { steps: self.n, blocks }
    }
}

/// The held-out fit per action block of the policy's mean against the expert's on the windows
/// `wins` (unrolled as in validation, without burn-in loss): per block, R^2 and RMSE over its
/// dimensions and steps ([`BlockFit`]), each dimension scaled by `scale[d]` (the body's
/// physical units per normalised unit, e.g. rad for joint targets: `ActionInterface::unit_scales`
/// in `flypipe-sim`): R^2 is the share of the expert's variation the policy reproduces (0: no
/// better than the mean action).
pub fn fit_by_block(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], p: &IlParams, scale: &[f64]) -> Result<Vec<(String, BlockFit)>> {
    let mut groups = fit_by_group(policy, data, wins, &vec![0; wins.len()], p, scale)?;
    Ok(groups.remove(0).blocks)
}

/// [`fit_by_block`] for groups of windows in one pass: `group[i]` numbers window `i`'s group
/// (`0..n`, every number used), and the result holds, per group in order, its fit, each
/// group's SST about its own means (so a group of one command measures how much of the
/// expert's gait at that command the policy reproduces).
pub fn fit_by_group(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], group: &[usize], p: &IlParams, scale: &[f64]) -> Result<Vec<GroupFit>> {
    let sums = fit_sums(policy, data, wins, group, p, scale)?;
    Ok(sums.iter().map(|s| s.fit(&data.summary.act_layout, scale)).collect())
}

/// The per-group sums of [`fit_by_group`], after checking its inputs.
fn fit_sums(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], group: &[usize], p: &IlParams, scale: &[f64]) -> Result<Vec<FitSums>> {
    let ad = data.summary.act_dim;
    ensure!(scale.len() == ad, "{} scales for {ad} action dimensions", scale.len());
    ensure!(group.len() == wins.len(), "{} group numbers for {} windows", group.len(), wins.len());
    ensure!(!wins.is_empty(), "no window to measure the fit on");
    let n_groups = group.iter().max().map_or(0, |g| g + 1);
    let od = data.summary.obs_dim;
    let mut sums = vec![FitSums::new(ad); n_groups];
    tch::no_grad(|| -> Result<()> {
        for (ci, chunk) in wins.chunks(p.batch_size).enumerate() {
            let pre = max_burn(chunk);
            let obs = gather(&data.steps.obs, od, chunk, pre, p.seq_len);
            let mu = gather(&data.steps.expert_mean, ad, chunk, pre, p.seq_len);
            warm_up(policy, &obs, chunk, pre);
            for t in pre..pre + p.seq_len {
                let g = policy.step(&obs.get(t as i64));
                let (yh, y) = (Vec::<f32>::try_from(g.mean.flatten(0, -1))?, Vec::<f32>::try_from(mu.get(t as i64).flatten(0, -1))?);
                for b in 0..chunk.len() {
                    let r = b * ad..(b + 1) * ad;
                    sums[group[ci * p.batch_size + b]].add_step(&y[r.clone()], &yh[r]);
                }
            }
        }
        Ok(())
    })?;
    policy.reset();
    if let Some(k) = sums.iter().position(|s| s.n == 0) {
        bail!("no step to measure the fit on (group {k} of {n_groups} has no window)");
    }
    Ok(sums)
}

/// The held-out fit of one command and start ([`fit_by_command`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CommandFit {
    /// The episodes' held-out split (`val_seed`, `val_command`; [`flypipe_dataset::SPLITS`]).
    pub split: String,
    /// Commanded speed (cm/s).
    pub v_cm_s: f64,
    /// Commanded yaw rate (rad/s).
    pub psi_rad_s: f64,
    /// `rest` or `walking`.
    pub start: String,
    /// Episodes whose windows are in the group.
    pub episodes: usize,
    /// Loss steps measured.
    pub steps: usize,
    /// R^2 per action block, as [`fit_by_block`].
    pub r2: std::collections::BTreeMap<String, f64>,
    /// RMSE per action block ([`BlockFit::rmse`]; rad for the joint targets).
    pub rmse: std::collections::BTreeMap<String, f64>,
}

/// The held-out fit over all of `wins` ([`fit_by_block`]) and per command and start: the
/// windows grouped by their episode's (split, commanded speed and yaw rate, start), in that
/// order, each group's fit about its own means: how much of the expert's gait at that command
/// the policy reproduces on the expert's own states, the open-loop side of a closed-loop miss.
/// One pass over the windows gives both (the overall sums are the groups' sums).
pub fn fit_by_command(policy: &mut dyn Policy, data: &Dataset, wins: &[Window], p: &IlParams, scale: &[f64]) -> Result<(GroupFit, Vec<CommandFit>)> {
    ensure!(!wins.is_empty(), "no window to measure the fit on");
    let by_id: std::collections::HashMap<i32, &flypipe_dataset::Episode> = data.episodes.iter().map(|e| (e.episode, e)).collect();
    // Commands keyed by their exact f32 bits' decimal image (mm/s and rad/s x 1e4, rounded).
    type Key = (String, i64, i64, String);
    let mut keyed: Vec<(Key, i32)> = Vec::with_capacity(wins.len());
    for w in wins {
        let id = data.steps.episode[w.start];
        let e = by_id.get(&id).with_context(|| format!("steps.parquet: episode {id} (row {}) is not in episodes.parquet", w.start))?;
        keyed.push(((e.split.clone(), (e.cmd_speed as f64 * 1e4).round() as i64, (e.cmd_yaw_rate as f64 * 1e4).round() as i64, e.start.clone()), id));
    }
    let mut keys: Vec<Key> = keyed.iter().map(|(k, _)| k.clone()).collect();
    keys.sort();
    keys.dedup();
    let mut episodes = vec![std::collections::BTreeSet::<i32>::new(); keys.len()];
    let group: Vec<usize> = keyed
        .iter()
        .map(|(k, id)| {
            let g = keys.binary_search(k).expect("every key was collected");
            episodes[g].insert(*id);
            g
        })
        .collect();
    let sums = fit_sums(policy, data, wins, &group, p, scale)?;
    let layout = &data.summary.act_layout;
    let mut all = FitSums::new(data.summary.act_dim);
    sums.iter().for_each(|s| all.merge(s));
    let by_command = keys
        .into_iter()
        .zip(&sums)
        .zip(episodes)
        .map(|(((split, v, psi, start), s), eps)| {
            let f = s.fit(layout, scale);
            CommandFit {
                split,
                // episodes.parquet holds mm/s: cm/s here, as in the closed-loop report.
                v_cm_s: v as f64 / 1e5,
                psi_rad_s: psi as f64 / 1e4,
                start,
                episodes: eps.len(),
                steps: f.steps,
                r2: f.r2(),
                rmse: f.rmse(),
            }
        })
        .collect();
    Ok((all.fit(layout, scale), by_command))
}

/// The validation windows [`train_with`] uses for `data` under `p` (the split, the window
/// tiling and the `max_val_sequences` subset).
pub fn validation_windows(data: &Dataset, p: &IlParams) -> Result<Vec<Window>> {
    let (_, val_spans) = split_by(data, p.split, p.val_fraction, p.split_seed)?;
    let mut val_w = windows(&val_spans, p.seq_len, p.burn_in);
    if p.max_val_sequences > 0 && val_w.len() > p.max_val_sequences {
        Rng::new(p.split_seed ^ 0x0a11_da7a).shuffle(&mut val_w);
        val_w.truncate(p.max_val_sequences);
        val_w.sort_unstable();
    }
    Ok(val_w)
}

/// One row of the per-update log.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLog {
    /// Update number, from 1.
    pub update: usize,
    /// Epoch, from 1.
    pub epoch: usize,
    /// Learning rate used.
    pub lr: f64,
    /// lambda used.
    pub lambda: f64,
    /// Loss parts of the batch.
    pub parts: Parts,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

/// One row of the per-epoch log (epoch 0: the untrained model's validation loss).
#[derive(Debug, Clone, PartialEq)]
pub struct EpochLog {
    /// Epoch, from 0.
    pub epoch: usize,
    /// Updates so far.
    pub updates: usize,
    /// Learning rate at the end of the epoch (after the scheduler).
    pub lr: f64,
    /// Mean training loss parts over the epoch's updates (NaN for epoch 0).
    pub train: Parts,
    /// Validation loss parts (lambda of the last update).
    pub val: Parts,
    /// The closed-loop check of this epoch, when one ran (`closed_loop_every`).
    pub closed_loop: Option<ClosedLoopScore>,
    /// Whether this epoch's validation score ([`IlParams::select_by`]) is the best so far
    /// (its weights are kept).
    pub best: bool,
}

/// What training produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// Per-update log.
    pub steps: Vec<StepLog>,
    /// Per-epoch log.
    pub epochs: Vec<EpochLog>,
    /// Epoch whose weights the policy holds at the end (best validation score).
    pub best_epoch: usize,
    /// Training and validation windows.
    pub windows: (usize, usize),
    /// The epoch a resume snapshot had reached, when training continued from one.
    pub resumed_from: Option<usize>,
}

/// A closed-loop check: runs the policy (its mean action) in closed loop and scores it.
pub type ClosedLoopCheck<'a> = &'a mut dyn FnMut(&mut dyn Policy) -> Result<ClosedLoopScore>;

/// Options of [`train_with`] beyond the training parameters: resuming across killed runs,
/// closed-loop validation, continuing the lambda schedule of an earlier run.
#[derive(Default)]
pub struct TrainOptions<'a> {
    /// Folder for the resume snapshot, written (atomically) at the end of every epoch and read
    /// at the start; `None`: no snapshot.
    pub resume_dir: Option<&'a Path>,
    /// What else identifies the run (e.g. its inputs' content hashes). The snapshot's key
    /// hashes this with the training parameters, the policy's config and graph, the seed, the
    /// dataset and libtorch's thread count; a snapshot with another key is ignored.
    pub resume_key: String,
    /// Return an error right after the snapshot of this epoch is written, as a killed run
    /// would stop (for testing the resume).
    pub stop_after_epoch: Option<usize>,
    /// The closed-loop check run at epoch 0 and every `closed_loop_every` epochs.
    pub closed_loop: Option<ClosedLoopCheck<'a>>,
    /// Updates done by earlier runs on this policy (a DAgger round continues the lambda
    /// schedule where the last round left it, instead of annealing the MSE term again).
    pub update_offset: usize,
    /// The starting weights are no candidate for the kept epoch: the result is the best epoch
    /// of this run's own training (a DAgger round whose aggregated data must take effect even
    /// when the held-out score, measured on expert-visited states, does not improve).
    pub exclude_start: bool,
    /// A second policy with the same configuration (and graph), for `batch_parts: 2`: it runs the
    /// second part of each batch on another thread, its parameters sharing the trained policy's
    /// storage (re-shared before every update) and its state its own lanes'.
    pub replica: Option<&'a mut dyn Policy>,
}

/// Trains `policy` on `data`; at the end the policy holds the weights (and normaliser) of the
/// epoch with the best validation score ([`IlParams::select_by`]). `seed` orders the data (the
/// parameters were drawn when the policy was built). `on_epoch` sees each epoch's row as it is
/// made (for logging). No resume snapshot: see [`train_with`].
pub fn train(policy: &mut dyn Policy, data: &Dataset, p: &IlParams, seed: u64, on_epoch: impl FnMut(&EpochLog)) -> Result<Report> {
    train_with(policy, data, p, seed, &mut TrainOptions::default(), on_epoch, |_| {})
}

/// The state of the loop between epochs: everything a resumed run needs besides the policy's
/// current weights and the optimizer's moments.
struct LoopState {
    /// Last completed epoch.
    epoch: usize,
    update: usize,
    lr: f64,
    sched: Plateau,
    rng: Rng,
    steps: Vec<StepLog>,
    epochs: Vec<EpochLog>,
    best_score: f64,
    best_epoch: usize,
    best: Vec<(String, Tensor)>,
    /// The averaged parameters (`IlParams::ema`), by name; empty when averaging is off.
    ema: Vec<(String, Tensor)>,
}

/// The policy's parameters by name, sorted (copies).
fn param_copies(policy: &dyn Policy) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = policy.var_store().variables().into_iter().map(|(k, t)| (k, t.detach().copy())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Copies `values` (by name) into the policy's parameters.
fn set_params(policy: &dyn Policy, values: &[(String, Tensor)]) -> Result<()> {
    let vars = policy.var_store().variables();
    tch::no_grad(|| -> Result<()> {
        for (k, t) in values {
            vars.get(k).with_context(|| format!("no parameter {k}"))?.shallow_clone().copy_(t);
        }
        Ok(())
    })
}

/// One step of the average: `avg <- d avg + (1 - d) w` for every parameter.
fn ema_step(avg: &mut [(String, Tensor)], policy: &dyn Policy, d: f64) -> Result<()> {
    let vars = policy.var_store().variables();
    tch::no_grad(|| -> Result<()> {
        for (k, a) in avg.iter_mut() {
            let w = vars.get(k.as_str()).with_context(|| format!("no parameter {k}"))?;
            let next = &*a * d + w * (1.0 - d);
            a.copy_(&next);
        }
        Ok(())
    })
}

/// [`train`] with options: with `opts.resume_dir`, a snapshot of the whole loop (weights with
/// the normaliser, AdamW's moments, the scheduler, the data-order generator, the best epoch's
/// weights and the logs) is written at the end of every epoch, and a run that finds a valid
/// snapshot of the same key continues after its epoch; the result is bit-identical to an
/// uninterrupted run. A snapshot that is unreadable, corrupt or of another key is ignored;
/// `note` is told why (and when a run resumes).
pub fn train_with(
    policy: &mut dyn Policy,
    data: &Dataset,
    p: &IlParams,
    seed: u64,
    opts: &mut TrainOptions,
    mut on_epoch: impl FnMut(&EpochLog),
    mut note: impl FnMut(&str),
) -> Result<Report> {
    ensure!(p.seq_len > 0 && p.batch_size > 0, "seq_len and batch_size must be positive");
    ensure!((0.0..=1.0).contains(&p.ema), "ema is a decay in [0, 1] (0: off), not {}", p.ema);
    ensure!(p.order == WindowOrder::Shuffled || p.burn_in == 0, "order: carried carries the state between windows; burn_in must be 0 (it is {})", p.burn_in);
    ensure!(policy.config().obs_dim == data.summary.obs_dim && policy.config().act_dim == data.summary.act_dim,
        "the policy is {} -> {}, the dataset {} -> {}", policy.config().obs_dim, policy.config().act_dim, data.summary.obs_dim, data.summary.act_dim);
    ensure!(p.select_by != SelectBy::ClosedLoop || (p.closed_loop_every > 0 && opts.closed_loop.is_some()), "select_by: closed_loop needs closed_loop_every > 0 and a closed-loop check");
    ensure!(matches!(p.batch_parts, 1 | 2), "batch_parts is 1 or 2, not {}", p.batch_parts);
    if p.batch_parts == 2 {
        let rep = opts.replica.as_deref().ok_or_else(|| anyhow::anyhow!("batch_parts: 2 needs a replica of the policy (TrainOptions::replica)"))?;
        ensure!(rep.config() == policy.config(), "the replica's configuration differs from the policy's");
        ensure!(policy.device() == tch::Device::Cpu, "batch_parts: 2 splits the batch over CPU threads; the policy is on {:?}", policy.device());
        ensure!(p.batch_size >= 2, "batch_parts: 2 needs batch_size >= 2");
    }
    let w = loss_weights(data, p)?.to_device(policy.device());
    let (train_spans, _) = split_by(data, p.split, p.val_fraction, p.split_seed)?;
    let train_w = windows(&train_spans, p.seq_len, p.burn_in);
    let val_w = validation_windows(data, p)?;
    ensure!(!train_w.is_empty() && !val_w.is_empty(), "no sequence of {} steps fits in the training or validation episodes", p.seq_len);

    let mut opt = AdamW::with_decay(policy.var_store(), p.lr, p.weight_decay, p.decay_on);
    let vars = policy.var_store().trainable_variables();
    let key = match opts.resume_dir {
        Some(_) => resume::key(&opts.resume_key, policy, data, p, seed)?,
        None => String::new(),
    };
    let restored = match opts.resume_dir {
        Some(dir) => match resume::load(dir, &key, p, policy, &mut opt) {
            Ok(Some(st)) => {
                note(&format!("resuming after epoch {} (update {}) from the snapshot in {}", st.epoch, st.update, dir.display()));
                Some(st)
            }
            Ok(None) => None,
            Err(e) => {
                note(&format!("ignoring the resume snapshot in {}: {e:#}", dir.display()));
                None
            }
        },
        None => None,
    };
    let resumed_from = restored.as_ref().map(|s| s.epoch);
    let mut st = match restored {
        Some(st) => {
            opt.set_lr(st.lr);
            st
        }
        None => {
            let val0 = evaluate(policy, data, &val_w, p, lambda(p, opts.update_offset))?;
            let cl0 = match (&mut opts.closed_loop, p.closed_loop_every) {
                (Some(check), n) if n > 0 => Some(check(policy).context("closed-loop check at epoch 0")?),
                _ => None,
            };
            let nan = Parts { loss: f64::NAN, kl: f64::NAN, mu_mse: f64::NAN, log_std_mse: f64::NAN };
            let e0 = EpochLog { epoch: 0, updates: 0, lr: p.lr, train: nan, val: val0, closed_loop: cl0, best: !opts.exclude_start };
            on_epoch(&e0);
            LoopState {
                epoch: 0,
                update: 0,
                lr: p.lr,
                sched: Plateau::new(p.plateau_factor, p.plateau_patience, p.plateau_threshold, p.min_lr),
                rng: Rng::new(seed ^ 0x5eed_da7a),
                steps: Vec::new(),
                epochs: vec![e0],
                best_score: if opts.exclude_start { f64::INFINITY } else { p.select_by.score(&val0, cl0.as_ref()).unwrap_or(f64::INFINITY) },
                best_epoch: 0,
                best: checkpoint::copy_tensors(policy),
                ema: if p.ema > 0.0 { param_copies(policy) } else { Vec::new() },
            }
        }
    };

    for epoch in st.epoch + 1..=p.epochs {
        let plan: Vec<(Vec<Window>, Option<Vec<bool>>)> = match p.order {
            WindowOrder::Shuffled => {
                let mut order = train_w.clone();
                st.rng.shuffle(&mut order);
                if p.max_sequences_per_epoch > 0 {
                    order.truncate(p.max_sequences_per_epoch);
                }
                order.chunks(p.batch_size).map(|b| (b.to_vec(), None)).collect()
            }
            WindowOrder::Carried => {
                let mut queue: Vec<usize> = (0..train_spans.len()).collect();
                st.rng.shuffle(&mut queue);
                let mut plan = carried_plan(&train_spans, &queue, p.seq_len, p.batch_size);
                if p.max_sequences_per_epoch > 0 {
                    plan.truncate(p.max_sequences_per_epoch.div_ceil(p.batch_size));
                }
                policy.reset();
                if let Some(rep) = opts.replica.as_deref_mut() {
                    rep.reset();
                }
                plan.into_iter().map(|b| (b.windows, Some(b.fresh))).collect()
            }
        };
        let mut train_sum = Parts::default();
        let mut n_batches = 0usize;
        for (batch, carried) in &plan {
            // RunningNorm: online, on the observations the model is about to train on.
            let od = data.summary.obs_dim;
            let mut seen = Vec::with_capacity(batch.len() * (p.burn_in + p.seq_len) * od);
            for w in batch {
                seen.extend_from_slice(&data.steps.obs[w.first() * od..(w.start + p.seq_len) * od]);
            }
            policy.obs_norm_mut().update(&seen)?;
            let lam = lambda(p, opts.update_offset + st.update);
            opt.zero_grad();
            let parts = match (p.batch_parts, opts.replica.as_deref_mut()) {
                (2, Some(rep)) => two_part_backward(policy, rep, data, batch, p, lam, &w, carried.as_deref())?,
                _ => {
                    let (loss, parts) = sequence_loss(policy, data, batch, p, lam, &w, carried.as_deref())?;
                    loss.backward();
                    parts
                }
            };
            if carried.is_some() {
                policy.detach_state();
                if let Some(rep) = opts.replica.as_deref_mut() {
                    rep.detach_state();
                }
            }
            let gn = clip_grad_norm(&vars, p.grad_clip);
            opt.step()?;
            if p.ema > 0.0 {
                ema_step(&mut st.ema, policy, p.ema)?;
            }
            st.update += 1;
            st.steps.push(StepLog { update: st.update, epoch, lr: st.lr, lambda: lam, parts, grad_norm: gn });
            train_sum.add(parts, 1.0);
            n_batches += 1;
        }
        policy.reset();
        if let Some(rep) = opts.replica.as_deref_mut() {
            rep.reset();
        }
        let mut train_mean = Parts::default();
        train_mean.add(train_sum, 1.0 / n_batches.max(1) as f64);
        // With averaging, the epoch is judged (and kept) by the average; training goes on from
        // the live weights.
        let live = if p.ema > 0.0 {
            let live = param_copies(policy);
            set_params(policy, &st.ema)?;
            Some(live)
        } else {
            None
        };
        let val = evaluate(policy, data, &val_w, p, lambda(p, opts.update_offset + st.update))?;
        ensure!(val.loss.is_finite(), "epoch {epoch}: validation loss is {}", val.loss);
        let cl = match (&mut opts.closed_loop, p.closed_loop_every) {
            (Some(check), n) if n > 0 && (epoch % n == 0 || epoch == p.epochs) => Some(check(policy).with_context(|| format!("closed-loop check at epoch {epoch}"))?),
            _ => None,
        };
        policy.reset();
        st.lr = st.sched.step(val.loss, st.lr);
        opt.set_lr(st.lr);
        let score = p.select_by.score(&val, cl.as_ref());
        let is_best = score.is_some_and(|x| x < st.best_score);
        if let Some(score) = score.filter(|_| is_best) {
            st.best_score = score;
            st.best_epoch = epoch;
            st.best = checkpoint::copy_tensors(policy);
        }
        if let Some(live) = live {
            set_params(policy, &live)?;
        }
        let e = EpochLog { epoch, updates: st.update, lr: st.lr, train: train_mean, val, closed_loop: cl, best: is_best };
        on_epoch(&e);
        st.epochs.push(e);
        st.epoch = epoch;
        if let Some(dir) = opts.resume_dir {
            resume::save(dir, &key, &st, policy, &opt).with_context(|| format!("writing the resume snapshot in {}", dir.display()))?;
        }
        if opts.stop_after_epoch == Some(epoch) {
            bail!("stopped after epoch {epoch} as asked (stop_after_epoch)");
        }
    }
    checkpoint::restore(policy, &st.best)?;
    Ok(Report { steps: st.steps, epochs: st.epochs, best_epoch: st.best_epoch, windows: (train_w.len(), val_w.len()), resumed_from })
}

/// Writes `il_steps.parquet` (update, epoch, lr, lambda, loss, kl, mu_mse, log_std_mse,
/// grad_norm) and `il_epochs.parquet` (epoch, updates, lr, train_* and val_* loss parts, the
/// closed-loop check's survival and horizon angle error (NaN where none ran), best)
/// into `dir`: the data of the paper's Figure 3.
pub fn write_logs(dir: &Path, r: &Report) -> Result<()> {
    write_logs_rounds(dir, std::slice::from_ref(r))
}

/// [`write_logs`] for consecutive training runs on one policy (DAgger rounds): the rows of
/// every run in order, with a `round` column (from 0) and `update` / `epoch` counted on
/// across runs (a round's epoch 0 is its validation before training, after aggregation).
pub fn write_logs_rounds(dir: &Path, reports: &[Report]) -> Result<()> {
    let (mut steps, mut epochs): (Vec<(usize, StepLog)>, Vec<(usize, EpochLog)>) = (Vec::new(), Vec::new());
    let (mut u0, mut e0) = (0, 0);
    for (round, r) in reports.iter().enumerate() {
        steps.extend(r.steps.iter().map(|x| (round, StepLog { update: x.update + u0, epoch: x.epoch + e0, ..x.clone() })));
        epochs.extend(r.epochs.iter().map(|x| (round, EpochLog { updates: x.updates + u0, epoch: x.epoch + e0, ..x.clone() })));
        u0 += r.steps.len();
        e0 += r.epochs.len().saturating_sub(1);
    }
    let s = &steps;
    write_parquet(
        &dir.join("il_steps.parquet"),
        vec![
            ("round", i64s(s.iter().map(|x| x.0))),
            ("update", i64s(s.iter().map(|x| x.1.update))),
            ("epoch", i64s(s.iter().map(|x| x.1.epoch))),
            ("lr", f64s(s.iter().map(|x| x.1.lr))),
            ("lambda", f64s(s.iter().map(|x| x.1.lambda))),
            ("loss", f64s(s.iter().map(|x| x.1.parts.loss))),
            ("kl", f64s(s.iter().map(|x| x.1.parts.kl))),
            ("mu_mse", f64s(s.iter().map(|x| x.1.parts.mu_mse))),
            ("log_std_mse", f64s(s.iter().map(|x| x.1.parts.log_std_mse))),
            ("grad_norm", f64s(s.iter().map(|x| x.1.grad_norm))),
        ],
    )?;
    let e = &epochs;
    write_parquet(
        &dir.join("il_epochs.parquet"),
        vec![
            ("round", i64s(e.iter().map(|x| x.0))),
            ("epoch", i64s(e.iter().map(|x| x.1.epoch))),
            ("updates", i64s(e.iter().map(|x| x.1.updates))),
            ("lr", f64s(e.iter().map(|x| x.1.lr))),
            ("train_loss", f64s(e.iter().map(|x| x.1.train.loss))),
            ("train_kl", f64s(e.iter().map(|x| x.1.train.kl))),
            ("train_mu_mse", f64s(e.iter().map(|x| x.1.train.mu_mse))),
            ("train_log_std_mse", f64s(e.iter().map(|x| x.1.train.log_std_mse))),
            ("val_loss", f64s(e.iter().map(|x| x.1.val.loss))),
            ("val_kl", f64s(e.iter().map(|x| x.1.val.kl))),
            ("val_mu_mse", f64s(e.iter().map(|x| x.1.val.mu_mse))),
            ("val_log_std_mse", f64s(e.iter().map(|x| x.1.val.log_std_mse))),
            ("closed_loop_survival", f64s(e.iter().map(|x| x.1.closed_loop.map_or(f64::NAN, |c| c.survival)))),
            ("closed_loop_horizon_angle_error_deg", f64s(e.iter().map(|x| x.1.closed_loop.map_or(f64::NAN, |c| c.horizon_angle_error_deg)))),
            ("best", bools(e.iter().map(|x| x.1.best))),
        ],
    )
}

/// The resume snapshot of [`train_with`], in its `resume_dir`: a [`crate::snapshot`] named
/// `il_resume`:
///
/// | file | content |
/// | --- | --- |
/// | `il_resume.json` | format, key; `meta`: the loop's scalars (epoch, update, learning rate, scheduler, data-order generator, best epoch and score; floats as their bit patterns); the tensor file's name, length and FNV-1a hash |
/// | `il_resume_e{epoch:05}.safetensors` | `policy/{name}` (current weights and normaliser), `best/{name}` (the best epoch's), `adamw/...` ([`AdamW::state_tensors`]), `log/steps` and `log/epochs` (`f64` rows of the logs; an epoch row ends with has-closed-loop, survival, angle error) |
///
/// [`crate::snapshot::save`] writes it atomically; a damaged or foreign one fails
/// [`crate::snapshot::load`]'s checks or this module's and is not used (nothing is restored).
pub mod resume {
    use super::{checkpoint, ClosedLoopScore, EpochLog, LoopState, Parts, Plateau, Rng, StepLog};
    use crate::fnv;
    use crate::optim::AdamW;
    use crate::policy::Policy;
    use crate::snapshot::{self, f64_bits, from_bits};
    use anyhow::{ensure, Context, Result};
    use flypipe_dataset::Dataset;
    use serde_json::json;
    use std::path::Path;
    use tch::{Kind, Tensor};

    /// Format tag of `il_resume.json`.
    pub const FORMAT: &str = "flypipe-il-resume/3";
    /// The snapshot's name (its files' stem).
    pub const NAME: &str = "il_resume";
    /// The JSON file's name.
    pub const JSON: &str = "il_resume.json";

    fn fnv_f32(h: &mut u64, v: &[f32]) {
        for x in v {
            fnv::update(h, &x.to_le_bytes());
        }
    }

    /// The snapshot key: a hash of `extra`, the training parameters, the policy's config and
    /// graph, the seed, libtorch's intra-op thread count, and the dataset's arrays.
    pub fn key(extra: &str, policy: &dyn Policy, data: &Dataset, p: &super::IlParams, seed: u64) -> Result<String> {
        let mut h = fnv::OFFSET;
        let head = json!({
            "format": FORMAT, "extra": extra, "params": p, "config": policy.config(),
            "graph": policy.graph_fingerprint(), "seed": seed, "torch_threads": tch::get_num_threads(),
            "obs_dim": data.summary.obs_dim, "act_dim": data.summary.act_dim, "steps": data.steps.len(),
        });
        fnv::update(&mut h, serde_json::to_string(&head)?.as_bytes());
        for e in &data.steps.episode {
            fnv::update(&mut h, &e.to_le_bytes());
        }
        fnv_f32(&mut h, &data.steps.obs);
        fnv_f32(&mut h, &data.steps.expert_mean);
        fnv_f32(&mut h, &data.steps.expert_std);
        Ok(format!("{h:016x}"))
    }

    /// Columns of `log/epochs`.
    const EPOCH_COLUMNS: i64 = 15;

    fn steps_tensor(s: &[StepLog]) -> Tensor {
        let mut v = Vec::with_capacity(s.len() * 9);
        for x in s {
            v.extend([x.update as f64, x.epoch as f64, x.lr, x.lambda, x.parts.loss, x.parts.kl, x.parts.mu_mse, x.parts.log_std_mse, x.grad_norm]);
        }
        Tensor::from_slice(&v).view([s.len() as i64, 9])
    }

    fn epochs_tensor(e: &[EpochLog]) -> Tensor {
        let mut v = Vec::with_capacity(e.len() * EPOCH_COLUMNS as usize);
        for x in e {
            v.extend([x.epoch as f64, x.updates as f64, x.lr, x.train.loss, x.train.kl, x.train.mu_mse, x.train.log_std_mse]);
            v.extend([x.val.loss, x.val.kl, x.val.mu_mse, x.val.log_std_mse, if x.best { 1.0 } else { 0.0 }]);
            let (has, c) = match x.closed_loop {
                Some(c) => (1.0, c),
                None => (0.0, ClosedLoopScore { survival: 0.0, horizon_angle_error_deg: 0.0 }),
            };
            v.extend([has, c.survival, c.horizon_angle_error_deg]);
        }
        Tensor::from_slice(&v).view([e.len() as i64, EPOCH_COLUMNS])
    }

    fn rows(t: &Tensor, width: i64, what: &str) -> Result<Vec<Vec<f64>>> {
        ensure!(t.kind() == Kind::Double && t.dim() == 2 && t.size()[1] == width, "{what}: {:?} {:?}, expected [n, {width}] f64", t.kind(), t.size());
        let v = Vec::<f64>::try_from(t.flatten(0, -1))?;
        Ok(v.chunks(width as usize).map(|c| c.to_vec()).collect())
    }

    fn parts(r: &[f64]) -> Parts {
        Parts { loss: r[0], kl: r[1], mu_mse: r[2], log_std_mse: r[3] }
    }

    /// Writes the snapshot of the loop after `st.epoch` (see the module doc).
    pub(super) fn save(dir: &Path, key: &str, st: &LoopState, policy: &dyn Policy, opt: &AdamW) -> Result<()> {
        let mut tensors: Vec<(String, Tensor)> = Vec::new();
        tensors.extend(checkpoint::named_tensors(policy).into_iter().map(|(k, t)| (format!("policy/{k}"), t)));
        tensors.extend(st.best.iter().map(|(k, t)| (format!("best/{k}"), t.shallow_clone())));
        tensors.extend(st.ema.iter().map(|(k, t)| (format!("ema/{k}"), t.shallow_clone())));
        tensors.extend(opt.state_tensors("adamw/"));
        tensors.push(("log/steps".into(), steps_tensor(&st.steps)));
        tensors.push(("log/epochs".into(), epochs_tensor(&st.epochs)));
        let meta = json!({
            "epoch": st.epoch, "update": st.update, "lr": f64_bits(st.lr),
            "plateau": {"best": f64_bits(st.sched.state().0), "bad": st.sched.state().1},
            "rng": format!("{:016x}", st.rng.state()), "best_epoch": st.best_epoch, "best_score": f64_bits(st.best_score),
        });
        snapshot::save(dir, NAME, FORMAT, key, meta, tensors, st.epoch)
    }

    /// Reads the snapshot in `dir`: `Ok(None)` if there is none; an error (and no change to
    /// `policy` or `opt`) if it is damaged, incomplete or of another key; else restores the
    /// policy's weights and normaliser and `opt`'s state and returns the loop state.
    pub(super) fn load(dir: &Path, key: &str, p: &super::IlParams, policy: &mut dyn Policy, opt: &mut AdamW) -> Result<Option<LoopState>> {
        let Some((meta, stored)) = snapshot::load(dir, NAME, FORMAT, key)? else { return Ok(None) };
        let Position { epoch, update, best_epoch } = Position::from_meta(&meta)?;

        // Check everything before changing anything.
        let current = checkpoint::named_tensors(policy);
        let now = matching(&stored, &current, "policy/")?;
        let best = matching(&stored, &current, "best/")?;
        let ema_names: Vec<String> = if p.ema > 0.0 { policy.var_store().variables().into_keys().collect() } else { Vec::new() };
        for k in &ema_names {
            ensure!(stored.contains_key(&format!("ema/{k}")), "no tensor ema/{k}");
        }
        let step_rows = rows(stored.get("log/steps").context("no log/steps")?, 9, "log/steps")?;
        let epoch_rows = rows(stored.get("log/epochs").context("no log/epochs")?, EPOCH_COLUMNS, "log/epochs")?;
        ensure!(epoch_rows.len() == epoch + 1 && step_rows.len() == update, "the logs ({} epochs, {} updates) do not match epoch {epoch}, update {update}", epoch_rows.len(), step_rows.len());
        let sched_best = from_bits(&meta["plateau"]["best"], "plateau.best")?;
        let sched_bad = meta["plateau"]["bad"].as_u64().context("no plateau.bad")? as usize;
        let rng = u64::from_str_radix(meta["rng"].as_str().context("no rng")?, 16).context("rng")?;
        let lr = from_bits(&meta["lr"], "lr")?;
        let best_score = from_bits(&meta["best_score"], "best_score")?;
        opt.load_state("adamw/", &|k| stored.get(k).map(|t| t.shallow_clone()))?;

        checkpoint::restore(policy, &now)?;
        let ema = ema_names.iter().map(|k| (k.clone(), stored[&format!("ema/{k}")].shallow_clone())).collect();
        let steps = step_rows
            .iter()
            .map(|r| StepLog { update: r[0] as usize, epoch: r[1] as usize, lr: r[2], lambda: r[3], parts: parts(&r[4..8]), grad_norm: r[8] })
            .collect();
        let epochs = epoch_rows
            .iter()
            .map(|r| EpochLog {
                epoch: r[0] as usize,
                updates: r[1] as usize,
                lr: r[2],
                train: parts(&r[3..7]),
                val: parts(&r[7..11]),
                best: r[11] != 0.0,
                closed_loop: (r[12] != 0.0).then_some(ClosedLoopScore { survival: r[13], horizon_angle_error_deg: r[14] }),
            })
            .collect();
        let sched = Plateau::from_state(Plateau::new(p.plateau_factor, p.plateau_patience, p.plateau_threshold, p.min_lr), sched_best, sched_bad);
        Ok(Some(LoopState { epoch, update, lr, sched, rng: Rng::from_state(rng), steps, epochs, best_score, best_epoch, best, ema }))
    }

    /// The stored tensor `{prefix}{name}` for each of the policy's tensors (`current`), after
    /// checking that each is there with the policy's shape and kind; nothing is changed.
    fn matching(stored: &std::collections::BTreeMap<String, Tensor>, current: &[(String, Tensor)], prefix: &str) -> Result<Vec<(String, Tensor)>> {
        current
            .iter()
            .map(|(k, t)| {
                let s = stored.get(&format!("{prefix}{k}")).with_context(|| format!("no tensor {prefix}{k}"))?;
                ensure!(s.size() == t.size() && s.kind() == t.kind(), "{prefix}{k}: {:?} {:?}, the policy's {:?} {:?}", s.size(), s.kind(), t.size(), t.kind());
                Ok((k.clone(), s.shallow_clone()))
            })
            .collect()
    }

    /// Where in its run a snapshot was written ([`restore_kept`]).
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Position {
        /// The last finished epoch.
        pub epoch: usize,
        /// Updates done by then.
        pub update: usize,
        /// The epoch whose weights are kept (`best/`).
        pub best_epoch: usize,
    }

    impl Position {
        /// The position a snapshot's JSON records (written by [`save`]).
        fn from_meta(meta: &serde_json::Value) -> Result<Self> {
            let int = |k: &str| meta[k].as_u64().map(|x| x as usize).with_context(|| format!("no {k}"));
            let pos = Position { epoch: int("epoch")?, update: int("update")?, best_epoch: int("best_epoch")? };
            ensure!(pos.best_epoch <= pos.epoch, "best epoch {} after epoch {}", pos.best_epoch, pos.epoch);
            Ok(pos)
        }
    }

    impl std::fmt::Display for Position {
        /// `the kept weights (epoch B) of a snapshot after epoch E, update U`.
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "the kept weights (epoch {}) of a snapshot after epoch {}, update {}", self.best_epoch, self.epoch, self.update)
        }
    }

    /// Writes the kept weights of the snapshot in `dir` (`best/`: what [`super::train_with`]
    /// would leave in the policy had it ended there) into `policy`, to measure a stopped or
    /// killed run. The key is not checked: the caller vouches that `policy` has the run's
    /// model config and graph. Every tensor's name, shape and kind must match, or nothing
    /// changes; the tensor file's length and hash are checked as for a resume.
    pub fn restore_kept(dir: &Path, policy: &mut dyn Policy) -> Result<Position> {
        let (meta, stored) = snapshot::read(dir, NAME, FORMAT, None)?.with_context(|| format!("no {JSON} in {}", dir.display()))?;
        let pos = Position::from_meta(&meta).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
        let current = checkpoint::named_tensors(policy);
        let best = matching(&stored, &current, "best/").map_err(|e| anyhow::anyhow!("{}: {e} (another model?)", dir.display()))?;
        let n_best = stored.keys().filter(|k| k.starts_with("best/")).count();
        ensure!(n_best == current.len(), "{}: {n_best} best/ tensors, the policy has {}", dir.display(), current.len());
        checkpoint::restore(policy, &best)?;
        Ok(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_schedule_is_appendix_e() {
        let p: IlParams = serde_json::from_value(serde_json::json!({
            "epochs": 1, "batch_size": 1, "seq_len": 1, "burn_in": 0, "lr": 1e-4, "weight_decay": 0.01, "decay_on": "weights", "grad_clip": 1.0,
            "alpha": 1.0, "lambda0": 10.0, "lambda_steps": 100.0, "plateau_factor": 0.5, "plateau_patience": 5,
            "plateau_threshold": 1e-4, "min_lr": 0.0, "val_fraction": 0.2, "split_seed": 0, "max_sequences_per_epoch": 0, "max_val_sequences": 0,
            "select_by": "kl", "kl_direction": "policy_expert", "balance": "sum", "split": "random", "closed_loop_every": 0
        }))
        .unwrap();
        assert_eq!(lambda(&p, 0), 10.0);
        assert!((lambda(&p, 50) - 5.0).abs() < 1e-12);
        assert_eq!(lambda(&p, 100), 0.0);
        assert_eq!(lambda(&p, 1000), 0.0);
    }

    #[test]
    fn kl_matches_the_closed_form_and_vanishes_at_the_teacher() {
        let mu_t = Tensor::from_slice(&[0.3f32, -1.0]).view([1, 2]);
        let sd_t = Tensor::from_slice(&[0.5f32, 2.0]).view([1, 2]);
        let s = Gaussian { mean: Tensor::from_slice(&[0.1f32, 0.0]).view([1, 2]), std: Tensor::from_slice(&[1.0f32, 1.0]).view([1, 2]) };
        let l = il_loss(&s, &mu_t, &sd_t, 2.0, 0.5, KlDirection::ExpertPolicy);
        // KL(N(ma, sa^2) || N(mb, sb^2)) in closed form.
        let kl = |ma: f64, sa: f64, mb: f64, sb: f64| (sb / sa).ln() + (sa * sa + (ma - mb) * (ma - mb)) / (2.0 * sb * sb) - 0.5;
        let want = kl(0.3, 0.5, 0.1, 1.0) + kl(-1.0, 2.0, 0.0, 1.0);
        assert!((l.kl.double_value(&[]) - want).abs() < 1e-6);
        // The paper's direction: KL(policy || expert); the two differ here.
        let rev = il_loss(&s, &mu_t, &sd_t, 2.0, 0.5, KlDirection::PolicyExpert);
        let want_rev = kl(0.1, 1.0, 0.3, 0.5) + kl(0.0, 1.0, -1.0, 2.0);
        assert!((rev.kl.double_value(&[]) - want_rev).abs() < 1e-6, "{} vs {want_rev}", rev.kl.double_value(&[]));
        assert!((want - want_rev).abs() > 0.25, "{want} vs {want_rev}: the directions must differ here");
        let mse = 0.2f64 * 0.2 + 1.0;
        let lmse = 0.5f64.ln().powi(2) + 2.0f64.ln().powi(2);
        assert!((l.total.double_value(&[]) - (want + 2.0 * (mse + 0.5 * lmse))).abs() < 1e-5);
        let same = Gaussian { mean: mu_t.copy(), std: sd_t.copy() };
        for dir in [KlDirection::PolicyExpert, KlDirection::ExpertPolicy] {
            assert!(il_loss(&same, &mu_t, &sd_t, 1.0, 1.0, dir).total.double_value(&[]).abs() < 1e-7);
        }
    }

    #[test]
    fn block_weights_balance_the_blocks_and_keep_the_scale() {
        assert_eq!(dim_weights(&[3, 1], Balance::Sum), vec![1.0; 4]);
        let w = dim_weights(&[42, 6], Balance::Blocks);
        assert_eq!(w.len(), 48);
        let (j, a): (f32, f32) = (w[..42].iter().sum(), w[42..].iter().sum());
        assert!((j - a).abs() < 1e-4 && (j + a - 48.0).abs() < 1e-3, "{j} {a}");
        // The weighted objective; the reported KL stays the plain sum.
        let mu_t = Tensor::from_slice(&[1.0f32, 0.0]).view([1, 2]);
        let sd = Tensor::from_slice(&[1.0f32, 1.0]).view([1, 2]);
        let s = Gaussian { mean: Tensor::zeros([1, 2], (Kind::Float, tch::Device::Cpu)), std: sd.copy() };
        let wt = Tensor::from_slice(&[3.0f32, 1.0]);
        let l = il_loss_weighted(&s, &mu_t, &sd, 0.0, 1.0, KlDirection::PolicyExpert, Some(&wt));
        assert!((l.kl.double_value(&[]) - 0.5).abs() < 1e-6);
        assert!((l.total.double_value(&[]) - 1.5).abs() < 1e-6);
    }

    #[test]
    fn windows_stay_inside_episodes() {
        let w = |start, burn| Window { start, burn };
        assert_eq!(windows(&[(0, 10), (10, 7)], 4, 0), vec![w(0, 0), w(4, 0), w(10, 0)]);
        // Warm-up clipped at the episode's start, never reaching into the previous episode.
        assert_eq!(windows(&[(0, 10), (10, 9)], 4, 6), vec![w(0, 0), w(4, 4), w(10, 0), w(14, 4)]);
        assert_eq!(windows(&[(0, 13)], 4, 2), vec![w(0, 0), w(4, 2), w(8, 2)]);
    }

    #[test]
    fn carried_lanes_walk_episodes_in_order() {
        let w = |start| Window { start, burn: 0 };
        // Episodes 0: rows 0..12 (3 windows), 1: 12..20 (2), 2: 20..23 (too short), 3: 23..31 (2).
        let spans = [(0, 12), (12, 8), (20, 3), (23, 8)];
        let plan = carried_plan(&spans, &[1, 0, 2, 3], 4, 2);
        let lanes: Vec<Vec<Window>> = plan.iter().map(|b| b.windows.clone()).collect();
        // Lane 0 walks episode 1, then episode 3 (2 is too short); lane 1 walks episode 0.
        // When lane 1 needs another episode the queue is empty: the epoch ends there, and
        // episode 3's second window (row 27) is left for a later epoch.
        assert_eq!(lanes, vec![vec![w(12), w(0)], vec![w(16), w(4)], vec![w(23), w(8)]]);
        let fresh: Vec<Vec<bool>> = plan.iter().map(|b| b.fresh.clone()).collect();
        assert_eq!(fresh, vec![vec![true, true], vec![false, false], vec![true, false]]);
        // One lane covers every window, in queue order.
        let one = carried_plan(&spans, &[3, 0, 1, 2], 4, 1);
        let starts: Vec<usize> = one.iter().map(|b| b.windows[0].start).collect();
        assert_eq!(starts, vec![23, 27, 0, 4, 8, 12, 16]);
        // More lanes than episodes: one lane per usable episode.
        assert!(carried_plan(&spans, &[0, 1, 2, 3], 4, 8).iter().all(|b| b.windows.len() == 3));
    }
}
