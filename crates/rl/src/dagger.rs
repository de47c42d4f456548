//! DAgger (Ross, Gordon and Bagnell 2011): the states a policy visits in closed loop, labelled
//! with the expert's action there, added to the imitation data.
//!
//! A round rolls the current policy out ([`crate::closed_loop::run_with`] with labels; with
//! probability `beta` per step the expert's action is applied instead, DAgger's mixing), takes
//! every step the episode ran, terminated ones included (the states that lead to a fall are
//! the ones worth labelling), and appends them to the dataset as new training episodes. The
//! expert's labels come from the teacher walking alongside each environment: with walking
//! starts its CPG continues from the bank state, in phase with the body, and with the CPG clock
//! in the observation (`walk.clock_obs`) the teacher's CPG is the clock the student sees, so a
//! label always belongs to the phase shown.
//!
//! The original dataset stays the first round: its episodes, splits and the filter
//! "successful episodes over 100 steps" are unchanged. Aggregated episodes follow it (ids after
//! the last), with `split = train` and `success = false`: they are the policy's roll-outs, not
//! expert episodes.

use crate::closed_loop::Labelled;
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

/// Appends the labelled episodes to `data` as training episodes (ids after the last one),
/// each step's teacher std `std` (the dataset's teacher sigma); episodes shorter than
/// `min_steps` are left out.
pub fn aggregate(data: &mut Dataset, labelled: &[Labelled], std: f32, min_steps: usize) -> Result<Added> {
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
            s.cmd_speed.push(l.task.cmd.v as f32);
            s.cmd_yaw_rate.push(l.task.cmd.psi as f32);
            s.start.push(l.task.start.as_str().to_string());
        }
        s.obs.extend_from_slice(&l.obs);
        s.expert_mean.extend_from_slice(&l.expert);
        s.expert_std.extend(std::iter::repeat_n(std, n * ad));
        s.action.extend_from_slice(&l.applied);
        data.episodes.push(Episode {
            episode: next,
            seed: l.seed as i64,
            cmd_speed: l.task.cmd.v as f32,
            cmd_yaw_rate: l.task.cmd.psi as f32,
            start: l.task.start.as_str().to_string(),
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
