//! Reward scaling by the running standard deviation of the discounted return (gym's
//! `NormalizeReward`, as CleanRL's continuous PPO wraps its environments): per environment
//! `G <- gamma G (1 - done_prev) + r`; the variance of every `G` seen so far is tracked with
//! Welford/Chan's parallel update; the reward handed to GAE is `clip(r / sqrt(var + eps), +-clip)`.

use serde::{Deserialize, Serialize};

/// The running statistics and each environment's discounted return.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardNorm {
    gamma: f64,
    eps: f64,
    clip: f64,
    mean: f64,
    var: f64,
    count: f64,
    returns: Vec<f64>,
}

impl RewardNorm {
    /// A normaliser for `n_envs` environments (`count` starts at `eps`, as gym's `RunningMeanStd`).
    pub fn new(n_envs: usize, gamma: f64, clip: f64) -> Self {
        RewardNorm { gamma, eps: 1e-8, clip, mean: 0.0, var: 1.0, count: 1e-4, returns: vec![0.0; n_envs] }
    }

    /// Scales one step's rewards in place; `done[i]`: env `i`'s episode ended at this step (its
    /// return restarts on the next step).
    pub fn scale(&mut self, rewards: &mut [f32], done: &[bool]) {
        assert_eq!(rewards.len(), self.returns.len(), "one reward per environment");
        for (g, &r) in self.returns.iter_mut().zip(rewards.iter()) {
            *g = *g * self.gamma + r as f64;
        }
        self.update(&self.returns.clone());
        let sd = (self.var + self.eps).sqrt();
        for (r, (g, &d)) in rewards.iter_mut().zip(self.returns.iter_mut().zip(done)) {
            *r = ((*r as f64 / sd).clamp(-self.clip, self.clip)) as f32;
            if d {
                *g = 0.0;
            }
        }
    }

    /// The current standard deviation of the discounted return.
    pub fn std(&self) -> f64 {
        (self.var + self.eps).sqrt()
    }

    fn update(&mut self, batch: &[f64]) {
        let n = batch.len() as f64;
        let bm = batch.iter().sum::<f64>() / n;
        let bv = batch.iter().map(|x| (x - bm).powi(2)).sum::<f64>() / n;
        let delta = bm - self.mean;
        let tot = self.count + n;
        self.mean += delta * n / tot;
        let m2 = self.var * self.count + bv * n + delta * delta * self.count * n / tot;
        self.var = m2 / tot;
        self.count = tot;
    }

    /// The state as numbers (for the resume snapshot): `[mean, var, count, returns...]`.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = vec![self.mean, self.var, self.count];
        v.extend_from_slice(&self.returns);
        v
    }

    /// Restores [`RewardNorm::to_vec`].
    pub fn load_vec(&mut self, v: &[f64]) -> anyhow::Result<()> {
        anyhow::ensure!(v.len() == 3 + self.returns.len(), "reward normaliser: {} numbers for {} environments", v.len(), self.returns.len());
        self.mean = v[0];
        self.var = v[1];
        self.count = v[2];
        self.returns.copy_from_slice(&v[3..]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn divides_by_the_std_of_the_discounted_return() {
        let mut n = RewardNorm::new(1, 0.5, 100.0);
        let mut seen = vec![];
        let mut g = 0.0;
        for k in 0..200 {
            let r = if k % 3 == 0 { 2.0 } else { -1.0 };
            g = 0.5 * g + r;
            seen.push(g);
            let mut x = [r as f32];
            n.scale(&mut x, &[false]);
            // Population std of every G so far (plus the 1e-4 prior at mean 0, var 1).
            let m = seen.iter().sum::<f64>() / seen.len() as f64;
            let v = seen.iter().map(|y| (y - m).powi(2)).sum::<f64>() / seen.len() as f64;
            if k > 20 {
                assert!((x[0] as f64 - r / v.sqrt()).abs() < 1e-3 * (r / v.sqrt()).abs().max(1.0), "step {k}");
            }
        }
    }

    #[test]
    fn done_restarts_the_return_and_clip_applies() {
        let mut n = RewardNorm::new(2, 0.99, 0.5);
        let mut x = [1000.0f32, 0.0];
        n.scale(&mut x, &[true, false]);
        assert_eq!(x[0], 0.5);
        assert_eq!(n.to_vec()[3], 0.0);
        let s = n.to_vec();
        let mut m = RewardNorm::new(2, 0.99, 0.5);
        m.load_vec(&s).unwrap();
        assert_eq!(m, n);
    }
}
