//! Learning-rate schedules shared by the training loops: IL reduces on a validation plateau
//! ([`Plateau`], PyTorch's `ReduceLROnPlateau`); PPO anneals linearly to zero over its updates
//! ([`LinearAnneal`], CleanRL's `anneal_lr`) or keeps the rate constant. [`LrSchedule`] names
//! the choice in a stage's parameters.

use serde::{Deserialize, Serialize};

/// Which learning-rate schedule a training loop uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The initial rate throughout.
    Constant,
    /// [`LinearAnneal`]: linearly from the initial rate towards 0 over the run's updates.
    Linear,
    /// [`Plateau`]: reduce by a factor when the monitored loss stops improving.
    Plateau,
}

/// PyTorch's `ReduceLROnPlateau(mode="min", threshold_mode="rel", cooldown=0)`.
#[derive(Debug, Clone)]
pub struct Plateau {
    factor: f64,
    patience: usize,
    threshold: f64,
    min_lr: f64,
    best: f64,
    bad: usize,
}

impl Plateau {
    /// A scheduler that has seen nothing yet (best `+inf`, no bad epochs).
    pub fn new(factor: f64, patience: usize, threshold: f64, min_lr: f64) -> Self {
        Plateau { factor, patience, threshold, min_lr, best: f64::INFINITY, bad: 0 }
    }

    /// The running state `(best, bad)`: the best (lowest) loss seen so far, and the epochs
    /// since the last improvement (reset to 0 when the rate is reduced). For a snapshot.
    pub fn state(&self) -> (f64, usize) {
        (self.best, self.bad)
    }

    /// `base`'s settings (factor, patience, threshold, floor) with the running state
    /// `(best, bad)` of [`Plateau::state`]: the scheduler of a snapshot, continuing exactly.
    pub fn from_state(base: Plateau, best: f64, bad: usize) -> Self {
        Plateau { best, bad, ..base }
    }

    /// Feeds one epoch's validation loss; returns the (possibly reduced) learning rate.
    pub fn step(&mut self, val: f64, lr: f64) -> f64 {
        if val < self.best * (1.0 - self.threshold) {
            self.best = val;
            self.bad = 0;
        } else {
            self.bad += 1;
        }
        if self.bad > self.patience {
            self.bad = 0;
            return (lr * self.factor).max(self.min_lr);
        }
        lr
    }
}

/// Linear annealing of the learning rate over `total_updates` updates.
///
/// Convention: `update` counts from 0 (the first update uses `lr(0) = lr0`) and
/// `lr(update) = lr0 (1 - update / total_updates)`, so the last update (`total_updates - 1`)
/// uses `lr0 / total_updates`, never 0. This is CleanRL's `frac = 1 - (update - 1) /
/// num_updates; lr = frac * lr0` with its 1-based `update` = ours + 1. Past the end the rate
/// stays at 0; with `total_updates = 0` there is nothing to anneal and the rate is `lr0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinearAnneal {
    /// The initial learning rate.
    pub lr0: f64,
    /// Updates over which the rate falls to 0.
    pub total_updates: usize,
}

impl LinearAnneal {
    /// The learning rate of update `update` (from 0).
    pub fn lr(&self, update: usize) -> f64 {
        if self.total_updates == 0 {
            return self.lr0;
        }
        self.lr0 * (1.0 - update as f64 / self.total_updates as f64).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plateau_halves_after_patience_bad_epochs() {
        let mut s = Plateau::new(0.5, 2, 1e-4, 1e-6);
        let mut lr = 1.0;
        for v in [1.0, 0.9, 0.9, 0.9] {
            lr = s.step(v, lr);
        }
        assert_eq!(lr, 1.0);
        assert_eq!(s.state(), (0.9, 2));
        // A scheduler restored from that state continues identically; a fresh one does not.
        let (best, bad) = s.state();
        let mut r = Plateau::from_state(Plateau::new(0.5, 2, 1e-4, 1e-6), best, bad);
        let mut fresh = Plateau::new(0.5, 2, 1e-4, 1e-6);
        lr = s.step(0.95, lr);
        assert_eq!(lr, 0.5);
        assert_eq!(r.step(0.95, 1.0), 0.5);
        assert_eq!(fresh.step(0.95, 1.0), 1.0);
        assert_eq!(r.state(), s.state());
    }

    #[test]
    fn linear_anneal_is_cleanrl_with_updates_from_zero() {
        let a = LinearAnneal { lr0: 3e-4, total_updates: 4 };
        assert_eq!(a.lr(0), 3e-4);
        for u in 0..4 {
            // CleanRL: update_1 = u + 1 in 1..=4, frac = 1 - (update_1 - 1) / 4.
            let frac = 1.0 - ((u + 1) as f64 - 1.0) / 4.0;
            assert_eq!(a.lr(u), frac * 3e-4, "update {u}");
        }
        assert!((a.lr(2) - 1.5e-4).abs() < 1e-18);
        assert!((a.lr(3) - 0.75e-4).abs() < 1e-18 && a.lr(3) > 0.0);
        assert_eq!(a.lr(4), 0.0);
        assert_eq!(a.lr(9), 0.0);
        assert_eq!(LinearAnneal { lr0: 1e-3, total_updates: 0 }.lr(5), 1e-3);
    }

    #[test]
    fn schedule_names_are_snake_case() {
        assert_eq!(serde_json::to_string(&LrSchedule::Linear).unwrap(), "\"linear\"");
        let p: LrSchedule = serde_json::from_str("\"plateau\"").unwrap();
        assert_eq!(p, LrSchedule::Plateau);
        assert!(serde_json::from_str::<LrSchedule>("\"Constant\"").is_err());
    }
}
