//! Imitation learning with DAgger rounds (paper Sec. 3.2; Ross et al. 2011): the training loop
//! of the `il` stage.
//!
//! Round 0 trains on the expert dataset ([`flypipe_nn::il::train_with`]), optionally checking the
//! policy in closed loop every `train.closed_loop_every` epochs. Each later round rolls the
//! current policy out on the walking world (with probability `beta` per step the expert acts:
//! DAgger's mixing), labels what it visits with the expert ([`crate::dagger`]), appends it to the
//! data and retrains for `dagger.epochs_per_round` epochs; from round 2 on, `dagger.focus` extra
//! roll-outs go to the tasks the last round failed. Every round resumes from its own snapshot in
//! the scratch folder, so a killed run continues to byte-identical outputs.

use crate::closed_loop::{self, Driver, EpisodeResult, RunOptions};
use crate::dagger::{self, DaggerParams};
use crate::report::{self, score};
use anyhow::{ensure, Result};
use flypipe_dataset::Dataset;
use flypipe_nn::il::{self, ClosedLoopScore, IlParams};
use flypipe_nn::Policy;
use flypipe_sim::vec_env::{AutoReset, Task};
use flypipe_sim::world::{BankConfig, World};
pub use crate::closed_loop::EpisodeList;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::Path;

/// The policy in the loop (`il.closed_loop`): validation during training, DAgger's roll-outs,
/// the final report.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopParams {
    /// Off: no walking world is built (e.g. a test dataset without `env.json`); then
    /// `train.closed_loop_every` must be 0 and `dagger.rounds` 0.
    pub enabled: bool,
    /// Environments stepped together.
    pub num_envs: usize,
    /// Walking starts from a bank of expert states.
    pub bank: BankConfig,
    /// The check every `train.closed_loop_every` epochs.
    pub check: EpisodeList,
    /// The final report (policy and expert on the same episodes).
    pub report: EpisodeList,
}

/// Where the rounds keep their resume snapshots, and for tests, where to stop.
pub struct Resume<'a> {
    /// The job's scratch folder (one `roundN/` per round inside).
    pub scratch: &'a Path,
    /// What identifies the run beyond the training parameters (its job: parameters, matrix
    /// values, input hashes, environment facts).
    pub key: String,
    /// Stop (with an error, as a killed run) right after this epoch's snapshot of the last round.
    pub stop_after_epoch: Option<usize>,
}

/// What the rounds made.
pub struct Rounds {
    /// Each round's training report (round 0 first).
    pub reports: Vec<il::Report>,
    /// Each DAgger round's roll-outs and what they added (JSON rows of `il.json`).
    pub rounds: Vec<Value>,
    /// The dataset with every round's aggregated episodes after the original rows.
    pub data: Dataset,
}

/// The closed-loop side of IL: the walking world (when enabled) and how to step it.
pub struct Loop<'a> {
    /// The walking world, as the rollouts were made; `None` when `closed_loop.enabled` is off.
    pub world: Option<&'a World>,
    /// `il.closed_loop`.
    pub params: &'a ClosedLoopParams,
    /// Threads stepping the environments.
    pub threads: usize,
    /// The last DAgger round's episodes (where its focused roll-outs go next).
    pub previous: std::cell::RefCell<Vec<EpisodeResult>>,
}

impl Loop<'_> {
    /// Runs `pol` over `list` (at most `num_envs` environments at once) and clears its state.
    pub fn run(&self, pol: &mut dyn Policy, list: &[(Task, u64)], opts: &RunOptions) -> Result<closed_loop::RunOutput> {
        let w = self.world.expect("closed loop enabled");
        let mut env = w.env(self.params.num_envs.min(list.len()).max(1), self.threads, AutoReset::Off)?;
        let out = closed_loop::run_with(Driver::Policy(pol), &mut env, list, opts)?;
        pol.reset();
        Ok(out)
    }

    /// The final report: the policy and the expert on `closed_loop.report`'s episodes.
    pub fn report(&self, pol: &mut dyn Policy) -> Result<Option<(Vec<EpisodeResult>, Vec<EpisodeResult>)>> {
        let Some(w) = self.world else { return Ok(None) };
        let list = World::eval_list(&w.tasks, self.params.report.episodes_per_task, self.params.report.seed);
        Ok(Some(report::run(w, pol, &list, self.params.num_envs, self.threads)?))
    }
}

/// What a DAgger round rolled out: the labelled episodes, their score and the round's row of
/// the stage's record.
pub struct RoundRollouts {
    /// The roll-outs, every step labelled with the expert's action.
    pub labelled: Vec<dagger::Rollout>,
    /// Their closed-loop score.
    pub score: ClosedLoopScore,
    /// Roll-outs run (the focused ones included).
    pub count: usize,
    /// The world's own detail for the record (per task, focused roll-outs, ...).
    pub detail: serde_json::Map<String, Value>,
}

/// The closed loop IL trains against: a world that can check a policy and roll it out with
/// the expert labelling every step (the walking world, [`Loop`]; flight,
/// `crate::flight::FlightLoop`).
pub trait ClosedLoop {
    /// Whether a world is there (`false`: plain behaviour cloning, no check, no DAgger).
    fn enabled(&self) -> bool;
    /// The score of `pol` on the world's check episodes.
    fn check(&self, pol: &mut dyn Policy) -> Result<ClosedLoopScore>;
    /// Round `round`'s roll-outs (from 1): `pol` acting, the expert instead with probability
    /// `beta` per step, every step labelled.
    fn roll(&self, pol: &mut dyn Policy, round: usize, beta: f64, dagger: &DaggerParams) -> Result<RoundRollouts>;
    /// The teacher's std that aggregated steps carry (the dataset's).
    fn action_std(&self) -> f32;
}

impl ClosedLoop for Loop<'_> {
    fn enabled(&self) -> bool {
        self.world.is_some()
    }

    fn check(&self, pol: &mut dyn Policy) -> Result<ClosedLoopScore> {
        let w = self.world.expect("closed loop enabled");
        let list = World::eval_list(&w.tasks, self.params.check.episodes_per_task, self.params.check.seed);
        Ok(score(&self.run(pol, &list, &RunOptions::default())?.results))
    }

    fn roll(&self, pol: &mut dyn Policy, round: usize, beta: f64, dagger: &DaggerParams) -> Result<RoundRollouts> {
        let w = self.world.expect("dagger needs the closed loop (checked)");
        let round_seed = dagger.seed.wrapping_add(round as u64 * 7919);
        let mut list = World::eval_list(&w.tasks, dagger.episodes_per_task, round_seed);
        // From round 2 on, `focus` extra roll-outs where the last round's failed.
        let previous = self.previous.borrow();
        let extra = if round > 1 { dagger::focus_list(&w.tasks, &previous, dagger.focus, round_seed, list.len()) } else { Vec::new() };
        drop(previous);
        list.extend(extra.iter().cloned());
        let out = self.run(pol, &list, &RunOptions { label: true, expert_mix: beta, mix_seed: dagger.seed ^ round as u64, ..RunOptions::default() })?;
        let labelled = out.labelled.iter().map(dagger::Rollout::of).collect();
        let sc = score(&out.results);
        let mut detail = serde_json::Map::new();
        detail.insert("rollouts_by_task".into(), json!(report::by_task(&out.results)));
        detail.insert("focused".into(), json!(extra.len()));
        *self.previous.borrow_mut() = out.results;
        Ok(RoundRollouts { labelled, score: sc, count: list.len(), detail })
    }

    fn action_std(&self) -> f32 {
        self.world.expect("closed loop enabled").spec.action_std as f32
    }
}

/// One epoch's log line.
pub fn print_epoch(e: &il::EpochLog) {
    let cl = e.closed_loop.map(|c| format!("  closed loop: survival {:.2}, angle {:6.1} deg", c.survival, c.horizon_angle_error_deg)).unwrap_or_default();
    eprintln!(
        "epoch {:3}  updates {:6}  lr {:.2e}  train loss {:9.4}  val loss {:9.4}  val KL {:8.4}  val mu MSE {:8.5}{cl}{}",
        e.epoch, e.updates, e.lr, e.train.loss, e.val.loss, e.val.kl, e.val.mu_mse, if e.best { "  best" } else { "" }
    );
}

/// Trains `pol` on `data`, then `dagger.rounds` DAgger rounds (see the module text) against
/// `cl`. `replica` is the second model of `train.batch_parts: 2`. `tag` names the instance in
/// log lines.
#[allow(clippy::too_many_arguments)]
pub fn train(
    pol: &mut dyn Policy,
    mut replica: Option<&mut dyn Policy>,
    data: Dataset,
    train: &IlParams,
    dagger: &DaggerParams,
    cl: &dyn ClosedLoop,
    seed: u64,
    resume: &Resume,
    tag: &str,
) -> Result<Rounds> {
    ensure!(cl.enabled() || (train.closed_loop_every == 0 && dagger.rounds == 0), "the closed loop is off: train.closed_loop_every and dagger.rounds must be 0");
    let mut check = |pol: &mut dyn Policy| -> Result<ClosedLoopScore> { cl.check(pol) };
    let mut data = data;
    let mut reports: Vec<il::Report> = Vec::new();
    let mut rounds = Vec::new();
    for round in 0..=dagger.rounds {
        let mut tp = train.clone();
        if round > 0 {
            // Roll the current policy out, label what it visits, aggregate.
            let beta = dagger.beta_of(round);
            let r = cl.roll(pol, round, beta, dagger)?;
            let added = dagger::aggregate_rollouts(&mut data, &r.labelled, cl.action_std(), dagger.min_steps.max(tp.seq_len))?;
            let sc = r.score;
            let focused = r.detail.get("focused").and_then(Value::as_u64).unwrap_or(0);
            eprintln!(
                "{tag}: DAgger round {round}: beta {beta:.2}, {} roll-outs ({focused} focused) survive {:.2} (angle {:.1} deg); added {} episodes, {} steps",
                r.count, sc.survival, sc.horizon_angle_error_deg, added.episodes, added.steps
            );
            let mut row = serde_json::Map::new();
            row.insert("round".into(), json!(round));
            row.insert("beta".into(), json!(beta));
            row.insert("rollouts".into(), json!(sc));
            row.extend(r.detail);
            row.insert("added".into(), json!(added));
            row.insert("dataset_steps".into(), json!(data.steps.len()));
            rounds.push(Value::Object(row));
            tp.epochs = dagger.epochs_per_round;
        }
        let resume_dir = resume.scratch.join(format!("round{round}"));
        std::fs::create_dir_all(&resume_dir)?;
        let update_offset = reports.iter().map(|r| r.steps.len()).sum();
        let mut opts = il::TrainOptions {
            resume_dir: Some(&resume_dir),
            resume_key: format!("{}/round{round}", resume.key),
            stop_after_epoch: if round == dagger.rounds { resume.stop_after_epoch } else { None },
            closed_loop: if train.closed_loop_every > 0 { Some(&mut check) } else { None },
            update_offset,
            exclude_start: round > 0 && dagger.keep == dagger::Keep::Round,
            // (A `&mut dyn Policy` of the options' lifetime, not the caller's.)
            replica: replica.as_mut().map(|r| -> &mut dyn Policy { &mut **r }),
        };
        let report = il::train_with(pol, &data, &tp, seed.wrapping_add(round as u64), &mut opts, print_epoch, |msg| eprintln!("{tag}: {msg}"))?;
        reports.push(report);
    }
    Ok(Rounds { reports, rounds, data })
}
