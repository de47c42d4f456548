//! The diagonal Gaussian every policy outputs, and what PPO needs of it: the log-density of an
//! action, the entropy, and a sample whose noise comes from the crate's own seeded [`Rng`]
//! (never libtorch's process-global generator), so a rollout is reproducible for a seed in any
//! thread. All three compute in the tensors' own dtype.
//!
//! ```text
//! log p(a) = sum_i [ -(a_i - mu_i)^2 / (2 sigma_i^2) - ln sigma_i - ln(2 pi) / 2 ]
//! H        = sum_i [ 1/2 + ln(2 pi) / 2 + ln sigma_i ]
//! ```

use crate::rng::Rng;
use tch::{Kind, Tensor};

/// `ln(2 pi) / 2`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// A diagonal Gaussian, `[B, act_dim]` each.
#[derive(Debug)]
pub struct Gaussian {
    /// Means.
    pub mean: Tensor,
    /// Standard deviations (positive).
    pub std: Tensor,
}

impl Gaussian {
    /// The log-density of actions `a` (`[B, act_dim]`), summed over action dimensions: `[B]`.
    /// Differentiable in `mean` and `std`.
    pub fn log_prob(&self, a: &Tensor) -> Tensor {
        let z = (a - &self.mean) / &self.std;
        let per_dim = z.square() * -0.5 - self.std.log() - HALF_LN_2PI;
        per_dim.sum_dim_intlist(-1, false, self.mean.kind())
    }

    /// The entropy, summed over action dimensions: `[B]`. Differentiable in `std`.
    pub fn entropy(&self) -> Tensor {
        (self.std.log() + (0.5 + HALF_LN_2PI)).sum_dim_intlist(-1, false, self.std.kind())
    }

    /// A draw `mean + std * eps`, `eps` standard normal from `rng` in row-major order
    /// ([`Rng::normal_tensor`]; for `f64` tensors the `f64` draws themselves, not rounded to
    /// `f32`). Detached, like torch's `Normal.sample()` (not `rsample`): actions are data.
    pub fn sample(&self, rng: &mut Rng) -> Tensor {
        let shape = self.mean.size();
        let kind = self.mean.kind();
        let eps = if kind == Kind::Double {
            let n: i64 = shape.iter().product();
            let v: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            Tensor::from_slice(&v).view(shape.as_slice())
        } else {
            rng.normal_tensor(&shape).to_kind(kind)
        };
        let eps = eps.to_device(self.mean.device());
        (self.mean.detach() + self.std.detach() * eps).detach()
    }
}

/// `KL(N(mu_a, sd_a^2) || N(mu_b, sd_b^2))` between diagonal Gaussians, summed over the last
/// dimension: `[B]` for `[B, dim]` inputs.
pub fn kl(mu_a: &Tensor, sd_a: &Tensor, mu_b: &Tensor, sd_b: &Tensor) -> Tensor {
    let d = mu_a - mu_b;
    (sd_b.log() - sd_a.log() + (sd_a.square() + d.square()) / (sd_b.square() * 2.0) - 0.5).sum_dim_intlist(-1, false, Kind::Float)
}
