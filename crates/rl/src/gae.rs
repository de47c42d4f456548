//! Generalised advantage estimation (Schulman et al. 2016) with terminations and truncations
//! kept apart.
//!
//! Per environment, backwards over a rollout of `T` steps (`delta_t` the TD error):
//!
//! ```text
//! terminated_t:  delta_t = r_t - V(s_t)                          A_t = delta_t          (no future)
//! truncated_t:   delta_t = r_t + gamma V(s_final) - V(s_t)       A_t = delta_t          (bootstrap from the episode's last observation)
//! otherwise:     delta_t = r_t + gamma V(s_{t+1}) - V(s_t)       A_t = delta_t + gamma lambda A_{t+1}
//! ```
//!
//! with `V(s_T)` the value of the observation after the rollout's last step. A step that ends an
//! episode never takes the next episode's advantage (the environment reset it). The returns
//! (value targets) are `A_t + V(s_t)`. This is Stable-Baselines3's treatment of time limits;
//! CleanRL's `done = terminated or truncated` does not bootstrap at a time limit (its issues
//! #198, #457).

/// One environment's rollout, step-major: `rewards[t]`, `values[t] = V(s_t)`, the end flags of
/// step `t`, `final_values[t] = V(last observation)` where step `t` was truncated (ignored
/// elsewhere), and `last_value = V(s_T)`.
pub struct Trajectory<'a> {
    /// Rewards per step.
    pub rewards: &'a [f32],
    /// `V(s_t)` per step.
    pub values: &'a [f32],
    /// The episode ended by a termination at step `t`.
    pub terminated: &'a [bool],
    /// The episode ended by the time limit at step `t`.
    pub truncated: &'a [bool],
    /// `V(final observation)` at truncated steps.
    pub final_values: &'a [f32],
    /// `V(s_T)`.
    pub last_value: f32,
}

/// Advantages and returns of one trajectory (`f64` accumulation, `f32` out).
pub fn gae(tr: &Trajectory, gamma: f64, lambda: f64) -> (Vec<f32>, Vec<f32>) {
    let t_len = tr.rewards.len();
    assert!(
        tr.values.len() == t_len && tr.terminated.len() == t_len && tr.truncated.len() == t_len && tr.final_values.len() == t_len,
        "gae: every per-step slice must have the rollout's length"
    );
    let mut adv = vec![0f32; t_len];
    let mut next_adv = 0f64;
    for t in (0..t_len).rev() {
        let v = tr.values[t] as f64;
        let r = tr.rewards[t] as f64;
        let a = if tr.terminated[t] {
            r - v
        } else if tr.truncated[t] {
            r + gamma * tr.final_values[t] as f64 - v
        } else {
            let next_v = if t + 1 < t_len { tr.values[t + 1] as f64 } else { tr.last_value as f64 };
            r + gamma * next_v - v + gamma * lambda * next_adv
        };
        adv[t] = a as f32;
        next_adv = a;
    }
    let ret = adv.iter().zip(tr.values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed: gamma 0.9, lambda 0.8; steps 0-1 end by termination at 1, steps 2-3 by a
    /// truncation at 3 (final value 10), steps 4-5 run on past the rollout (last value 2).
    #[test]
    fn termination_truncation_and_bootstrap_by_hand() {
        let rewards = [1.0, 2.0, 0.5, 1.0, 0.0, 1.0];
        let values = [3.0, 4.0, 1.0, 2.0, 5.0, 6.0];
        let terminated = [false, true, false, false, false, false];
        let truncated = [false, false, false, true, false, false];
        let final_values = [0.0, 0.0, 0.0, 10.0, 0.0, 0.0];
        let tr = Trajectory { rewards: &rewards, values: &values, terminated: &terminated, truncated: &truncated, final_values: &final_values, last_value: 2.0 };
        let (adv, ret) = gae(&tr, 0.9, 0.8);
        let (g, l) = (0.9f64, 0.8f64);
        // t = 5: r + g V_T - V = 1 + 1.8 - 6
        let a5 = 1.0 + g * 2.0 - 6.0;
        // t = 4: 0 + g 6 - 5 + g l a5
        let a4 = g * 6.0 - 5.0 + g * l * a5;
        // t = 3: truncated: 1 + g 10 - 2 (not a4)
        let a3 = 1.0 + g * 10.0 - 2.0;
        // t = 2: 0.5 + g 2 - 1 + g l a3
        let a2 = 0.5 + g * 2.0 - 1.0 + g * l * a3;
        // t = 1: terminated: 2 - 4
        let a1 = 2.0 - 4.0;
        // t = 0: 1 + g 4 - 3 + g l a1
        let a0 = 1.0 + g * 4.0 - 3.0 + g * l * a1;
        let want = [a0, a1, a2, a3, a4, a5];
        for t in 0..6 {
            assert!((adv[t] as f64 - want[t]).abs() < 1e-5, "t = {t}: {} vs {}", adv[t], want[t]);
            assert!((ret[t] as f64 - (want[t] + values[t] as f64)).abs() < 1e-5);
        }
    }

    /// lambda = 1 with no ends: advantages are discounted reward sums plus the bootstrap minus V.
    #[test]
    fn lambda_one_is_the_monte_carlo_return() {
        let rewards = [1.0f32; 4];
        let values = [0.5f32, -1.0, 2.0, 0.0];
        let f = [false; 4];
        let tr = Trajectory { rewards: &rewards, values: &values, terminated: &f, truncated: &f, final_values: &[0.0; 4], last_value: 3.0 };
        let (_, ret) = gae(&tr, 0.5, 1.0);
        // R_0 = 1 + .5 + .25 + .125 + .0625 * 3
        assert!((ret[0] as f64 - (1.875 + 0.1875)).abs() < 1e-6);
        assert!((ret[3] as f64 - (1.0 + 1.5)).abs() < 1e-6);
    }

    /// The infinite-horizon check (SB3's test_gae idea): a constant reward of 1 cut by time
    /// limits only. Fitting V to the GAE returns repeatedly converges to 1 / (1 - gamma) only
    /// because truncations bootstrap; treating them as terminations would converge lower.
    #[test]
    fn truncation_bootstrap_reaches_the_infinite_horizon_value() {
        let gamma = 0.9;
        let t_len = 5;
        let mut v = 0f32;
        for _ in 0..300 {
            let values = vec![v; t_len];
            let mut truncated = vec![false; t_len];
            truncated[t_len - 1] = true;
            let tr = Trajectory { rewards: &vec![1.0; t_len], values: &values, terminated: &vec![false; t_len], truncated: &truncated, final_values: &vec![v; t_len], last_value: v };
            let (_, ret) = gae(&tr, gamma, 0.95);
            v = ret.iter().sum::<f32>() / t_len as f32;
        }
        assert!((v as f64 - 1.0 / (1.0 - gamma)).abs() < 1e-3, "V = {v}");
    }
}
