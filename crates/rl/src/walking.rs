//! The PPO loop's view ([`VecEnvironment`]) of the walking body's [`VecEnv`].

use crate::env::{EnvCarry, EpisodeEnd, Transition, VecEnvironment};
use anyhow::{ensure, Context, Result};
use flypipe_sim::vec_env::{Carry, SlotCarry, VecEnv};

impl VecEnvironment for VecEnv<'_> {
    fn num_envs(&self) -> usize {
        VecEnv::num_envs(self)
    }
    fn obs_dim(&self) -> usize {
        VecEnv::obs_dim(self)
    }
    fn act_dim(&self) -> usize {
        VecEnv::act_dim(self)
    }
    fn observe(&self) -> Vec<f32> {
        self.observe_all()
    }
    fn step(&mut self, actions: &[f32]) -> Result<Transition> {
        Ok(VecEnv::step(self, actions)?.map_ended(|e| EpisodeEnd {
            length: e.metrics.length,
            success: e.metrics.success,
            reason: e.metrics.end_reason,
            angle_error_deg: e.metrics.angle_error_deg,
        }))
    }
    /// `meta`: the slots ([`SlotCarry`]); `data`: the observation rows, then the actions.
    fn carry(&self) -> Result<EnvCarry> {
        let c = VecEnv::carry(self);
        let mut data = c.obs;
        data.extend(c.actions);
        Ok(EnvCarry { meta: serde_json::json!({"slots": c.slots}), data })
    }
    fn restore(&mut self, carry: &EnvCarry) -> Result<()> {
        let slots: Vec<SlotCarry> = serde_json::from_value(carry.meta["slots"].clone()).context("the carried environment's slots")?;
        let n_obs = slots.len() * VecEnv::obs_dim(self);
        ensure!(carry.data.len() >= n_obs, "the carried environment holds {} numbers, fewer than its {n_obs} observation values", carry.data.len());
        VecEnv::restore(self, &Carry { slots, obs: carry.data[..n_obs].to_vec(), actions: carry.data[n_obs..].to_vec() })
    }
}
