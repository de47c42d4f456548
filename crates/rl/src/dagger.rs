//! DAgger (Ross, Gordon and Bagnell 2011): the states a policy visits in closed loop, labelled
//! with the expert's action there, added to the imitation data.
//!
//! A round rolls the current policy out ([`crate::closed_loop::run_with`] with labels; with
//! probability `beta` per step the expert's action is applied instead, DAgger's mixing), takes
//! every step the episode ran, terminated ones included (the states that lead to a fall are
//! the ones worth labelling), and appends them to the dataset as new training episodes. The
//! expert's labels come from the teacher walking alongside each environment: with walking
//! starts its CPG continues from the bank state, in phase with the body, and with the command
//! clock in the observation (`walk.clock_obs: command`) the teacher's phases are the clock's the
//! student sees, so a label always belongs to the phase shown; the tracking loop's feedback,
//! which sets the teacher's amplitudes, is not in the observation.
//!
//! The original dataset stays the first round: its episodes, splits and the filter
//! "successful episodes over 100 steps" are unchanged. Aggregated episodes follow it (ids after
//! the last), with `split = train` and `success = false`: they are the policy's roll-outs, not
//! expert episodes.

use crate::closed_loop::{EpisodeResult, Labelled};
use flypipe_sim::vec_env::Task;
use flypipe_sim::world::World;
use anyhow::{ensure, Result};
use flypipe_dataset::{Dataset, Episode};
use serde::{Deserialize, Serialize};

/// DAgger's parameters (`il.dagger` in `pipeline.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaggerParams {
    /// Rounds of roll-out + aggregation + retraining after the initial training (0: plain
    /// behaviour cloning).
    pub rounds: usize,
    /// Roll-outs per task per round.
    pub episodes_per_task: usize,
    /// Probability per step that the expert acts, in round 1; round r uses `beta * decay^(r-1)`.
    pub beta: f64,
    /// Per-round factor on `beta`.
    pub beta_decay: f64,
    /// Training epochs after each aggregation.
    pub epochs_per_round: usize,
    /// Shortest labelled episode kept (control steps; shorter ones cannot fill a window).
    pub min_steps: usize,
    /// Seed of the roll-outs' episode seeds and mixing draws.
    pub seed: u64,
    /// Which weights a round keeps.
    #[serde(default)]
    pub keep: Keep,
    /// Extra roll-outs per round from round 2 on, given to the tasks whose roll-outs failed in
    /// the round before, in proportion to their failures ([`focus_list`]); 0: none (also when
    /// the key is absent; `pipeline.yaml` sets 12). The count is the same for every model, so
    /// every model's DAgger budget is.
    #[serde(default)]
    pub focus: usize,
}

/// Which weights a DAgger round keeps (its candidates for `il.train.select_by`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Keep {
    /// The best epoch of the round's own training on the aggregated data: the weights from
    /// before the round are no candidate, so every round's data takes effect.
    #[default]
    Round,
    /// The best of the round's epochs and the weights it started from: a round whose held-out
    /// score (on the expert's own episodes) does not improve is discarded.
    Any,
}

impl DaggerParams {
    /// The mixing probability of round `r` (from 1).
    pub fn beta_of(&self, r: usize) -> f64 {
        (self.beta * self.beta_decay.powi(r.saturating_sub(1) as i32)).clamp(0.0, 1.0)
    }
}

/// The extra roll-outs of a round under [`DaggerParams::focus`]: `extra` episodes over
/// `tasks`, each task's share proportional to its failed (terminated) roll-outs in `previous`
/// (largest remainder, ties to the earlier task); when none failed, spread evenly in task
/// order. Episode seeds continue [`World::eval_list`]'s numbering after
/// the round's `base` episodes, so none repeats a seed of the round's base list.
pub fn focus_list(tasks: &[Task], previous: &[EpisodeResult], extra: usize, seed: u64, base: usize) -> Vec<(Task, u64)> {
    if tasks.is_empty() || extra == 0 {
        return Vec::new();
    }
    let failed: Vec<usize> = tasks.iter().map(|t| previous.iter().filter(|e| e.task == *t && !e.metrics.success).count()).collect();
    let total: usize = failed.iter().sum();
    let share: Vec<usize> = if total == 0 {
        (0..tasks.len()).map(|i| extra / tasks.len() + usize::from(i < extra % tasks.len())).collect()
    } else {
        let mut s: Vec<usize> = failed.iter().map(|&f| f * extra / total).collect();
        let mut rest: Vec<usize> = (0..tasks.len()).collect();
        // Largest remainder first; a stable sort keeps ties in task order.
        rest.sort_by_key(|&i| std::cmp::Reverse(failed[i] * extra % total));
        let left = extra - s.iter().sum::<usize>();
        for &i in rest.iter().take(left) {
            s[i] += 1;
        }
        s
    };
    let mut out = Vec::with_capacity(extra);
    for (t, &n) in tasks.iter().zip(&share) {
        for _ in 0..n {
            out.push((t.clone(), World::episode_seed(seed, base + out.len())));
        }
    }
    out
}

/// What one aggregation added.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Added {
    /// Episodes appended.
    pub episodes: usize,
    /// Steps appended.
    pub steps: usize,
    /// Labelled episodes left out as shorter than `min_steps`.
    pub too_short: usize,
}

/// One labelled roll-out as the dataset stores it (walking's [`Labelled`], or flight's).
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// Index into the round's episode list (for error messages).
    pub episode: usize,
    /// Its episode seed.
    pub seed: u64,
    /// Commanded speed (mm/s) and yaw rate (rad/s).
    pub cmd: (f32, f32),
    /// Its start (`rest`, `walking`, `air`).
    pub start: String,
    /// Observations before each step, `[steps * obs_dim]`.
    pub obs: Vec<f32>,
    /// The expert's mean action for each of those states, `[steps * act_dim]`.
    pub expert: Vec<f32>,
    /// The action applied (clipped), `[steps * act_dim]`.
    pub applied: Vec<f32>,
}

impl Rollout {
    /// A walking roll-out's.
    pub fn of(l: &Labelled) -> Rollout {
        Rollout { episode: l.episode, seed: l.seed, cmd: (l.task.cmd.v as f32, l.task.cmd.psi as f32), start: l.task.start.as_str().to_string(), obs: l.obs.clone(), expert: l.expert.clone(), applied: l.applied.clone() }
    }
}

/// Appends the labelled walking episodes to `data` ([`aggregate_rollouts`]).
pub fn aggregate(data: &mut Dataset, labelled: &[Labelled], std: f32, min_steps: usize) -> Result<Added> {
    aggregate_rollouts(data, &labelled.iter().map(Rollout::of).collect::<Vec<_>>(), std, min_steps)
}

/// Appends the labelled roll-outs to `data` as training episodes (ids after the last one),
/// each step's teacher std `std` (the dataset's teacher sigma); roll-outs shorter than
/// `min_steps` are left out.
pub fn aggregate_rollouts(data: &mut Dataset, labelled: &[Rollout], std: f32, min_steps: usize) -> Result<Added> {
    let (od, ad) = (data.summary.obs_dim, data.summary.act_dim);
    let mut next = data.episodes.iter().map(|e| e.episode).max().unwrap_or(-1) + 1;
    let mut added = Added { episodes: 0, steps: 0, too_short: 0 };
    for l in labelled {
        let n = l.obs.len() / od;
        ensure!(l.obs.len() == n * od && l.expert.len() == n * ad && l.applied.len() == n * ad, "labelled episode {}: {} obs values and {} labels for obs {od} and act {ad}", l.episode, l.obs.len(), l.expert.len());
        if n < min_steps.max(1) {
            added.too_short += 1;
            continue;
        }
        let s = &mut data.steps;
        for t in 0..n {
            s.episode.push(next);
            s.step.push(t as i32);
            s.reward.push(0.0);
            s.cmd_speed.push(l.cmd.0);
            s.cmd_yaw_rate.push(l.cmd.1);
            s.start.push(l.start.clone());
        }
        s.obs.extend_from_slice(&l.obs);
        s.expert_mean.extend_from_slice(&l.expert);
        s.expert_std.extend(std::iter::repeat_n(std, n * ad));
        s.action.extend_from_slice(&l.applied);
        data.episodes.push(Episode {
            episode: next,
            seed: l.seed as i64,
            cmd_speed: l.cmd.0,
            cmd_yaw_rate: l.cmd.1,
            start: l.start.clone(),
            length: n as i32,
            success: false,
            kept: true,
            drop_reason: String::new(),
            angle_error_deg: f32::NAN,
            position_error_mm: f32::NAN,
            forward_speed_mm_s: f32::NAN,
            yaw_rate_rad_s: f32::NAN,
            episode_return: f32::NAN,
            split: "train".into(),
        });
        next += 1;
        added.episodes += 1;
        added.steps += n;
    }
    data.summary.steps = data.steps.len();
    data.summary.episodes_kept += added.episodes;
    Ok(added)
}

#[cfg(test)]
mod focus_tests {
    use super::*;
    use flypipe_sim::metrics::HorizonMetrics;
    use flypipe_sim::rollout::StartKind;
    use flypipe_sim::walk::{Command, EpisodeMetrics};

    fn tasks() -> Vec<Task> {
        [0.0, 3.0, 6.0].iter().map(|&psi| Task::new(Command { v: 20.0, psi }, StartKind::Rest)).collect()
    }

    fn results(fails: &[usize]) -> Vec<EpisodeResult> {
        let mut out = Vec::new();
        for (t, &f) in tasks().iter().zip(fails) {
            for k in 0..3 {
                out.push(EpisodeResult {
                    task: t.clone(),
                    seed: k,
                    ret: 0.0,
                    metrics: EpisodeMetrics { success: (k as usize) >= f, ..EpisodeMetrics::default() },
                    horizon_angle_error_deg: 0.0,
                    horizon: HorizonMetrics::default(),
                    expert_mse: 0.0,
                });
            }
        }
        out
    }

    fn counts(list: &[(Task, u64)]) -> Vec<usize> {
        tasks().iter().map(|t| list.iter().filter(|(u, _)| u == t).count()).collect()
    }

    #[test]
    fn extra_rollouts_follow_the_failures() {
        let ts = tasks();
        // Failures 0, 2, 1 of 3: 6 extras split 0, 4, 2; 7 split 0, 5, 2 (remainders 2/3 > 1/3).
        assert_eq!(counts(&focus_list(&ts, &results(&[0, 2, 1]), 6, 9, 12)), vec![0, 4, 2]);
        assert_eq!(counts(&focus_list(&ts, &results(&[0, 2, 1]), 7, 9, 12)), vec![0, 5, 2]);
        // Equal failures, an odd count: the tie goes to the earlier task.
        assert_eq!(counts(&focus_list(&ts, &results(&[1, 0, 1]), 3, 9, 12)), vec![2, 0, 1]);
        // Nothing failed: spread evenly, in task order.
        assert_eq!(counts(&focus_list(&ts, &results(&[0, 0, 0]), 4, 9, 12)), vec![2, 1, 1]);
        assert!(focus_list(&ts, &results(&[3, 3, 3]), 0, 9, 12).is_empty());
        // Seeds continue after the round's 12 base episodes and never repeat.
        let l = focus_list(&ts, &results(&[0, 2, 1]), 6, 9, 12);
        let seeds: Vec<u64> = l.iter().map(|x| x.1).collect();
        assert_eq!(seeds, (12..18).map(|i| 9u64.wrapping_mul(1_000_003) + i).collect::<Vec<_>>());
        let base: Vec<u64> = flypipe_sim::world::World::eval_list(&ts, 4, 9).iter().map(|x| x.1).collect();
        assert!(seeds.iter().all(|s| !base.contains(s)));
    }
}
