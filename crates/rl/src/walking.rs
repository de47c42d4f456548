//! The PPO loop's view ([`VecEnvironment`]) of the walking body's [`VecEnv`].

use crate::env::{EpisodeEnd, Transition, VecEnvironment};
use anyhow::Result;
use flypipe_sim::vec_env::VecEnv;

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
        let o = VecEnv::step(self, actions)?;
        let ended = o
            .ended
            .iter()
            .map(|e| {
                e.as_ref().map(|e| EpisodeEnd {
                    length: e.metrics.length,
                    success: e.metrics.success,
                    reason: e.metrics.end_reason.clone(),
                    angle_error_deg: e.metrics.angle_error_deg,
                })
            })
            .collect();
        Ok(Transition { obs: o.obs, reward: o.reward, terminated: o.terminated, truncated: o.truncated, final_obs: o.final_obs, ended, teacher: o.teacher })
    }
}
