//! The PPO objective (Schulman et al. 2017; the paper's Sec. 3.2 form), per minibatch:
//!
//! ```text
//! r      = exp(log pi(a|s) - log pi_old(a|s))
//! A^     = (A - mean A) / (std A + 1e-8)                 (per minibatch, when norm_adv)
//! L_pi   = mean(max(-A^ r, -A^ clip(r, 1 - eps, 1 + eps)))
//! L_V    = 0.5 mean((V - R)^2)                           or, with value clipping (CleanRL),
//!          0.5 mean(max((V - R)^2, (V_old + clip(V - V_old, +-eps_v) - R)^2))
//! L      = L_pi - c_e mean(H) + c_v L_V + c_kl mean(KL(pi || pi_IL))
//! ```
//!
//! Diagnostics (CleanRL's): `approx_kl = mean((r - 1) - log r)` (the low-variance k3
//! estimator), `clipfrac = mean(|r - 1| > eps)`.

use tch::{Kind, Tensor};

/// Coefficients of the objective.
#[derive(Debug, Clone, PartialEq)]
pub struct LossCoefs {
    /// Surrogate clip `eps`.
    pub clip: f64,
    /// Value clip `eps_v` (`None`: unclipped value loss).
    pub value_clip: Option<f64>,
    /// Value-loss weight `c_v`.
    pub vf: f64,
    /// Entropy bonus `c_e`.
    pub ent: f64,
    /// Weight of the KL penalty toward the IL policy `c_kl` (0: off).
    pub kl_to_ref: f64,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
}

/// The inputs of one minibatch, flat `[M]` tensors (`M` = sequences x steps).
pub struct Batch<'a> {
    /// New log-probabilities (with gradient).
    pub logp: &'a Tensor,
    /// Log-probabilities at collection time.
    pub old_logp: &'a Tensor,
    /// Advantages (GAE).
    pub adv: &'a Tensor,
    /// Policy entropy per step (with gradient).
    pub entropy: &'a Tensor,
    /// New values (with gradient).
    pub value: &'a Tensor,
    /// Values at collection time.
    pub old_value: &'a Tensor,
    /// Value targets.
    pub returns: &'a Tensor,
    /// `KL(pi || pi_IL)` per step, when the penalty is on.
    pub kl_ref: Option<&'a Tensor>,
}

/// The loss and its parts (parts as plain numbers).
pub struct Loss {
    /// Policy part: `L_pi - c_e H + c_kl KL` (with gradient).
    pub policy_total: Tensor,
    /// `c_v L_V` (with gradient).
    pub value_total: Tensor,
    /// `L_pi`.
    pub policy: f64,
    /// `L_V` (before `c_v`).
    pub value: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// `mean((r - 1) - log r)`.
    pub approx_kl: f64,
    /// Fraction of steps with `|r - 1| > eps`.
    pub clipfrac: f64,
    /// Mean `KL(pi || pi_IL)` (NaN when off).
    pub kl_ref: f64,
    /// Mean ratio (exactly 1 before the first update).
    pub ratio_mean: f64,
    /// Largest `|r - 1|`.
    pub ratio_max_dev: f64,
}

/// The value loss alone, `0.5 mean((V - R)^2)` (optionally clipped), before `c_v`.
pub fn value_loss(value: &Tensor, old_value: &Tensor, returns: &Tensor, value_clip: Option<f64>) -> Tensor {
    let unclipped = (value - returns).square();
    match value_clip {
        Some(eps) => {
            let clipped = old_value + (value - old_value).clamp(-eps, eps);
            unclipped.maximum(&(clipped - returns).square()).mean(Kind::Float) * 0.5
        }
        None => unclipped.mean(Kind::Float) * 0.5,
    }
}

/// The PPO loss of one minibatch.
pub fn ppo_loss(b: &Batch, c: &LossCoefs) -> Loss {
    let logratio = b.logp - b.old_logp;
    let ratio = logratio.exp();
    let adv = if c.norm_adv && b.adv.numel() > 1 {
        (b.adv - b.adv.mean(Kind::Float)) / (b.adv.std(true) + 1e-8)
    } else {
        b.adv.shallow_clone()
    };
    let pg1 = -&adv * &ratio;
    let pg2 = -&adv * ratio.clamp(1.0 - c.clip, 1.0 + c.clip);
    let pg = pg1.maximum(&pg2).mean(Kind::Float);
    let ent = b.entropy.mean(Kind::Float);
    let v = value_loss(b.value, b.old_value, b.returns, c.value_clip);
    let mut policy_total = &pg - &ent * c.ent;
    let kl_ref = match b.kl_ref {
        Some(k) if c.kl_to_ref > 0.0 => {
            let m = k.mean(Kind::Float);
            policy_total = policy_total + &m * c.kl_to_ref;
            m.double_value(&[])
        }
        _ => f64::NAN,
    };
    let RatioStats { approx_kl, clipfrac, ratio_mean, ratio_max_dev: dev } = ratio_stats(&logratio, c.clip);
    Loss {
        value_total: &v * c.vf,
        policy: pg.double_value(&[]),
        value: v.double_value(&[]),
        entropy: ent.double_value(&[]),
        policy_total,
        approx_kl,
        clipfrac,
        kl_ref,
        ratio_mean,
        ratio_max_dev: dev,
    }
}

/// The diagnostics of the ratios `r = exp(logratio)` of a minibatch.
pub struct RatioStats {
    /// `mean((r - 1) - log r)`.
    pub approx_kl: f64,
    /// `mean(|r - 1| > eps)`.
    pub clipfrac: f64,
    /// `mean(r)`.
    pub ratio_mean: f64,
    /// `max |r - 1|`.
    pub ratio_max_dev: f64,
}

/// [`RatioStats`] of `logratio` (no gradient).
pub fn ratio_stats(logratio: &Tensor, clip: f64) -> RatioStats {
    tch::no_grad(|| {
        let ratio = logratio.exp();
        let approx = ((&ratio - 1.0) - logratio).mean(Kind::Float).double_value(&[]);
        let dev = (&ratio - 1.0).abs();
        let cf = dev.gt(clip).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
        RatioStats { approx_kl: approx, clipfrac: cf, ratio_mean: ratio.mean(Kind::Float).double_value(&[]), ratio_max_dev: dev.max().double_value(&[]) }
    })
}

/// The mean and std with which [`ppo_loss`] normalises a minibatch's advantages (`None`: it
/// does not), so that a minibatch computed in parts normalises every part alike.
pub fn advantage_scale(adv: &Tensor, c: &LossCoefs) -> Option<(Tensor, Tensor)> {
    (c.norm_adv && adv.numel() > 1).then(|| (adv.mean(Kind::Float), adv.std(true) + 1e-8))
}

/// One part of a minibatch's policy loss, for a minibatch computed in parts (`batch_parts: 2`):
/// `sum(max(-A^ r, -A^ clip(r))) / rows - c_e sum(H) / rows` over the part's rows, with the
/// whole minibatch's `rows` and advantage scale ([`advantage_scale`]), so that the parts' sums
/// are [`Loss::policy_total`] (no KL term: parts refuse the reference). Returns the part's
/// total (with gradient) and its `L_pi` and entropy shares.
pub fn policy_part(logp: &Tensor, old_logp: &Tensor, adv: &Tensor, entropy: &Tensor, scale: Option<&(Tensor, Tensor)>, rows: usize, c: &LossCoefs) -> (Tensor, f64, f64) {
    let ratio = (logp - old_logp).exp();
    let adv = match scale {
        Some((mean, std)) => (adv - mean) / std,
        None => adv.shallow_clone(),
    };
    let pg1 = -&adv * &ratio;
    let pg2 = -&adv * ratio.clamp(1.0 - c.clip, 1.0 + c.clip);
    let pg = pg1.maximum(&pg2).sum(Kind::Float) / rows as f64;
    let ent = entropy.sum(Kind::Float) / rows as f64;
    let total = &pg - &ent * c.ent;
    (total, pg.double_value(&[]), ent.double_value(&[]))
}

/// `1 - Var(R - V) / Var(R)` (CleanRL's explained variance; NaN when `Var(R)` is 0).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let n = returns.len() as f64;
    let mean = |x: &mut dyn Iterator<Item = f64>| x.sum::<f64>() / n;
    let mr = mean(&mut returns.iter().map(|&r| r as f64));
    let vr = mean(&mut returns.iter().map(|&r| (r as f64 - mr).powi(2)));
    let diff: Vec<f64> = returns.iter().zip(values).map(|(&r, &v)| r as f64 - v as f64).collect();
    let md = mean(&mut diff.iter().copied());
    let vd = mean(&mut diff.iter().map(|d| (d - md).powi(2)));
    if vr == 0.0 { f64::NAN } else { 1.0 - vd / vr }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    #[test]
    fn the_surrogate_clips_as_written() {
        // ratios e^0.5 (above 1 + eps) and e^-0.5 (below 1 - eps), positive and negative advantages.
        let logp = t(&[0.5, -0.5, 0.5, -0.5]);
        let old = t(&[0.0; 4]);
        let adv = t(&[1.0, 1.0, -1.0, -1.0]);
        let z = t(&[0.0; 4]);
        let c = LossCoefs { clip: 0.2, value_clip: None, vf: 0.5, ent: 0.0, kl_to_ref: 0.0, norm_adv: false };
        let l = ppo_loss(&Batch { logp: &logp, old_logp: &old, adv: &adv, entropy: &z, value: &z, old_value: &z, returns: &z, kl_ref: None }, &c);
        let (hi, lo) = (0.5f64.exp(), (-0.5f64).exp());
        // max(-A r, -A clip(r)): A=1,r=hi -> -1.2; A=1,r=lo -> -lo; A=-1,r=hi -> hi; A=-1,r=lo -> 0.8
        let want = (-1.2 - lo + hi + 0.8) / 4.0;
        assert!((l.policy - want).abs() < 1e-6, "{} vs {want}", l.policy);
        assert_eq!(l.clipfrac, 1.0);
        let approx = ((hi - 1.0 - 0.5) + (lo - 1.0 + 0.5)) / 2.0;
        assert!((l.approx_kl - approx).abs() < 1e-6);
    }

    #[test]
    fn value_clipping_takes_the_pessimistic_branch() {
        let v = t(&[2.0]);
        let old = t(&[0.0]);
        let ret = t(&[1.0]);
        // unclipped (2-1)^2 = 1; clipped: 0 + 0.2 - 1 -> 0.64; max -> 1; x 0.5
        assert!((value_loss(&v, &old, &ret, Some(0.2)).double_value(&[]) - 0.5).abs() < 1e-7);
        let v = t(&[0.5]);
        // unclipped 0.25; clipped 0.2 - 1 -> 0.64; max 0.64
        assert!((value_loss(&v, &old, &ret, Some(0.2)).double_value(&[]) - 0.32).abs() < 1e-7);
        assert!((value_loss(&v, &old, &ret, None).double_value(&[]) - 0.125).abs() < 1e-7);
    }

    #[test]
    fn explained_variance_of_perfect_and_useless_values() {
        let r = [1.0f32, 2.0, 3.0];
        assert!((explained_variance(&r, &r) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.0; 3], &r).abs() < 1e-12);
    }
}
