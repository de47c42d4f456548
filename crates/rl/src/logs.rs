//! The PPO loop's logs: one row per update and one per finished episode, as Parquet
//! (`ppo_updates.parquet`, `ppo_episodes.parquet`) and as `f64` matrices for the resume
//! snapshot. Column order is the struct's field order.

use anyhow::{ensure, Result};
use arrow_array::{ArrayRef, StringArray};
use std::path::Path;
use std::sync::Arc;

/// Declares a log row of `f64` fields with its column names and conversions to and from a row.
macro_rules! log_row {
    ($(#[$m:meta])* $name:ident { $($(#[$fm:meta])* $f:ident),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        pub struct $name { $($(#[$fm])* pub $f: f64),* }
        impl $name {
            /// Column names, in field order.
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($f)),*];
            /// The fields in column order.
            pub fn to_row(&self) -> Vec<f64> { vec![$(self.$f),*] }
            /// The inverse of [`Self::to_row`].
            pub fn from_row(r: &[f64]) -> Self {
                let mut it = r.iter().copied();
                $name { $($f: it.next().unwrap_or(f64::NAN)),* }
            }
        }
    };
}

log_row! {
    /// One PPO update (iteration: collect `num_envs x rollout_steps`, then the epochs).
    UpdateLog {
        /// Iteration, from 1.
        iteration,
        /// Environment segment (envs are reset and a checkpoint written between segments).
        segment,
        /// Environment steps so far (all environments).
        env_steps,
        /// Episodes that ended in this iteration's rollout.
        episodes,
        /// Their mean undiscounted return (raw rewards; NaN when none ended).
        mean_return,
        /// Their mean length in control steps.
        mean_length,
        /// Fraction that reached the time limit.
        success_rate,
        /// Their mean heading error over the steps survived (degrees).
        angle_error_deg,
        /// Mean raw reward per step of the rollout (every step, ended or not).
        mean_step_reward,
        /// Mean squared distance of the policy's mean action to the expert's (summed over action dimensions).
        expert_mse,
        /// Clipped-surrogate loss (mean over minibatches).
        policy_loss,
        /// Value loss (before vf_coef).
        value_loss,
        /// Mean policy entropy.
        entropy,
        /// Mean approximate KL between the new and the collecting policy.
        approx_kl,
        /// Mean fraction of clipped ratios.
        clipfrac,
        /// Mean KL(pi || pi_IL) (NaN when the penalty is off).
        kl_to_il,
        /// Largest |ratio - 1| on the first minibatch (0 up to rounding: a check on the re-run).
        first_ratio_max_dev,
        /// 1 - Var(R - V) / Var(R) over the rollout.
        explained_variance,
        /// Actor learning rate (0 while the actor is frozen for the critic warm-up).
        actor_lr,
        /// Critic learning rate.
        critic_lr,
        /// Mean actor gradient norm before clipping.
        actor_grad_norm,
        /// Mean critic gradient norm before clipping.
        critic_grad_norm,
        /// Epochs run (fewer than `epochs` after a target-KL stop).
        epochs,
        /// Running std of the discounted return (the reward scale).
        reward_std,
        /// Environment steps per second over the iteration.
        steps_per_s,
        /// Seconds in the environments (physics and the expert).
        t_physics_s,
        /// Seconds in the policy and value forward passes during collection.
        t_inference_s,
        /// Seconds in GAE and the epochs of updates.
        t_update_s,
    }
}

/// One finished episode of the PPO rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLog {
    /// Iteration it ended in.
    pub iteration: usize,
    /// Environment slot.
    pub env: usize,
    /// Undiscounted return (raw rewards).
    pub ret: f64,
    /// Control steps.
    pub length: usize,
    /// Reached the time limit.
    pub success: bool,
    /// Mean heading error over the steps survived (degrees).
    pub angle_error_deg: f64,
    /// Why it ended.
    pub reason: String,
}

fn f64_col(v: impl Iterator<Item = f64>) -> ArrayRef {
    flypipe_nn::logs::f64s(v)
}

/// The wall-clock columns of [`UpdateLog`]: they differ from run to run, so they stay out of the
/// Parquet outputs (whose bytes a seed and a config determine) and go to the stage's metrics.
pub const TIMING_COLUMNS: [&str; 4] = ["steps_per_s", "t_physics_s", "t_inference_s", "t_update_s"];

/// The timing columns per update, as JSON arrays by column name (for the stage's metrics).
pub fn timing_json(updates: &[UpdateLog]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (k, &name) in UpdateLog::COLUMNS.iter().enumerate() {
        if TIMING_COLUMNS.contains(&name) {
            m.insert(name.to_string(), serde_json::json!(updates.iter().map(|u| u.to_row()[k]).collect::<Vec<_>>()));
        }
    }
    serde_json::Value::Object(m)
}

/// Writes `ppo_updates.parquet` (every [`UpdateLog`] column but [`TIMING_COLUMNS`]) and
/// `ppo_episodes.parquet` into `dir`.
pub fn write(dir: &Path, updates: &[UpdateLog], episodes: &[EpisodeLog]) -> Result<()> {
    let cols: Vec<(&str, ArrayRef)> = UpdateLog::COLUMNS
        .iter()
        .enumerate()
        .filter(|(_, name)| !TIMING_COLUMNS.contains(name))
        .map(|(k, &name)| {
            let col: ArrayRef = if matches!(name, "iteration" | "segment" | "env_steps" | "episodes" | "epochs") {
                flypipe_nn::logs::i64s(updates.iter().map(|u| u.to_row()[k] as usize))
            } else {
                f64_col(updates.iter().map(|u| u.to_row()[k]))
            };
            (name, col)
        })
        .collect();
    flypipe_nn::logs::write_parquet(&dir.join("ppo_updates.parquet"), cols)?;
    let e = episodes;
    flypipe_nn::logs::write_parquet(
        &dir.join("ppo_episodes.parquet"),
        vec![
            ("iteration", flypipe_nn::logs::i64s(e.iter().map(|x| x.iteration))),
            ("env", flypipe_nn::logs::i64s(e.iter().map(|x| x.env))),
            ("return", f64_col(e.iter().map(|x| x.ret))),
            ("length", flypipe_nn::logs::i64s(e.iter().map(|x| x.length))),
            ("success", flypipe_nn::logs::bools(e.iter().map(|x| x.success))),
            ("angle_error_deg", f64_col(e.iter().map(|x| x.angle_error_deg))),
            ("end_reason", Arc::new(StringArray::from(e.iter().map(|x| x.reason.as_str()).collect::<Vec<_>>())) as ArrayRef),
        ],
    )
}

/// The update log as an `[n, columns]` row-major `f64` matrix.
pub fn updates_matrix(u: &[UpdateLog]) -> (Vec<f64>, usize) {
    (u.iter().flat_map(|x| x.to_row()).collect(), UpdateLog::COLUMNS.len())
}

/// The inverse of [`updates_matrix`].
pub fn updates_from_matrix(v: &[f64]) -> Result<Vec<UpdateLog>> {
    let w = UpdateLog::COLUMNS.len();
    ensure!(v.len() % w == 0, "update log: {} numbers is not a multiple of {w} columns", v.len());
    Ok(v.chunks(w).map(UpdateLog::from_row).collect())
}

/// The episode log as numbers plus a table of the end reasons it uses (a reason is stored as
/// its index in the table).
pub fn episodes_matrix(e: &[EpisodeLog]) -> (Vec<f64>, Vec<String>) {
    let mut reasons: Vec<String> = Vec::new();
    let mut v = Vec::with_capacity(e.len() * 6);
    for x in e {
        let code = match reasons.iter().position(|r| *r == x.reason) {
            Some(k) => k,
            None => {
                reasons.push(x.reason.clone());
                reasons.len() - 1
            }
        };
        v.extend([x.iteration as f64, x.env as f64, x.ret, x.length as f64, if x.success { 1.0 } else { 0.0 }, x.angle_error_deg, code as f64]);
    }
    (v, reasons)
}

/// The inverse of [`episodes_matrix`].
pub fn episodes_from_matrix(v: &[f64], reasons: &[String]) -> Result<Vec<EpisodeLog>> {
    ensure!(v.len() % 7 == 0, "episode log: {} numbers is not a multiple of 7", v.len());
    v.chunks(7)
        .map(|r| {
            let reason = reasons.get(r[6] as usize).cloned();
            ensure!(reason.is_some(), "episode log: reason code {} outside the table", r[6]);
            Ok(EpisodeLog {
                iteration: r[0] as usize,
                env: r[1] as usize,
                ret: r[2],
                length: r[3] as usize,
                success: r[4] != 0.0,
                angle_error_deg: r[5],
                reason: reason.unwrap_or_default(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip() {
        let u = UpdateLog { iteration: 3.0, mean_return: f64::NAN, t_update_s: 1.5, ..Default::default() };
        let (m, w) = updates_matrix(&[u]);
        assert_eq!(w, UpdateLog::COLUMNS.len());
        let back = updates_from_matrix(&m).unwrap();
        assert_eq!(back[0].iteration, 3.0);
        assert!(back[0].mean_return.is_nan());
        let e = vec![
            EpisodeLog { iteration: 1, env: 0, ret: 2.5, length: 7, success: false, angle_error_deg: 3.0, reason: "too_far".into() },
            EpisodeLog { iteration: 2, env: 1, ret: 1.0, length: 9, success: true, angle_error_deg: 1.0, reason: "time_limit".into() },
        ];
        let (m, r) = episodes_matrix(&e);
        assert_eq!(episodes_from_matrix(&m, &r).unwrap(), e);
    }
}
