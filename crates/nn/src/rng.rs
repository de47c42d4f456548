//! The crate's own random numbers, independent of libtorch's process-global generator: the IL
//! data order, and PPO's action noise and minibatch order. One `u64` of state, so a training
//! run can snapshot it exactly ([`Rng::state`], [`Rng::from_state`]) and a resumed run draws
//! the same numbers.
//!
//! The generator is SplitMix64 (the workspace's one step, `flypipe_rng::splitmix64`):
//! `next_u64` adds the golden-ratio increment to the state and mixes it. Derived draws:
//!
//! - [`Rng::uniform`]: the top 53 bits as `k / 2^53`, in `[0, 1)`;
//! - [`Rng::normal`]: the basic (trigonometric) Box-Muller transform, one normal from two
//!   uniforms, `sqrt(-2 ln(1 - u1)) cos(2 pi u2)`; the sine half is not kept, so the state
//!   stays one `u64` and each normal costs exactly two `next_u64` calls;
//! - [`Rng::normal_tensor`]: [`Rng::normal`] drawn in row-major order into an `f32` tensor.

use flypipe_rng::SplitMix64;
use tch::Tensor;

/// SplitMix64: the data-order and noise generator.
#[derive(Debug, Clone)]
pub struct Rng(SplitMix64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed))
    }

    /// The generator whose [`Rng::state`] is `state` (continues exactly where that one was).
    pub fn from_state(state: u64) -> Self {
        Rng(SplitMix64::new(state))
    }

    /// The whole state, for a snapshot.
    pub fn state(&self) -> u64 {
        self.0.state()
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[0, 1)`: the top 53 bits of [`Rng::next_u64`] as `k / 2^53`
    /// (`SplitMix64::uniform`).
    pub fn uniform(&mut self) -> f64 {
        self.0.uniform()
    }

    /// Standard normal by the basic Box-Muller transform: `u1`, `u2` from [`Rng::uniform`],
    /// `sqrt(-2 ln(1 - u1)) cos(2 pi u2)` (`1 - u1` lies in `(0, 1]`, so the log is finite).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform();
        let u2 = self.uniform();
        flypipe_rng::box_muller(1.0 - u1, u2)
    }

    /// An `f32` tensor of `shape` filled with [`Rng::normal`] draws in row-major order.
    pub fn normal_tensor(&mut self, shape: &[i64]) -> Tensor {
        let n: i64 = shape.iter().product();
        let v: Vec<f32> = (0..n.max(0)).map(|_| self.normal() as f32).collect();
        Tensor::from_slice(&v).view(shape)
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = (self.next_u64() % (i as u64 + 1)) as usize;
            v.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_is_the_top_53_bits_and_covers_the_unit_interval() {
        let mut a = Rng::new(11);
        let mut b = Rng::new(11);
        let mut sum = 0.0;
        let n = 100_000;
        for _ in 0..n {
            let u = a.uniform();
            assert_eq!(u, (b.next_u64() >> 11) as f64 * (1.0 / 9007199254740992.0));
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        // Mean 1/2, standard error sqrt(1/12 / n) ~ 0.0009.
        assert!((sum / n as f64 - 0.5).abs() < 0.005, "mean {}", sum / n as f64);
    }

    #[test]
    fn normal_has_unit_moments_and_the_state_resumes_it() {
        let mut r = Rng::new(3);
        let n = 200_000;
        let (mut s1, mut s2, mut s4, mut below) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..n {
            let z = r.normal();
            s1 += z;
            s2 += z * z;
            s4 += z * z * z * z;
            below += (z < -1.0) as usize;
        }
        let n = n as f64;
        assert!((s1 / n).abs() < 0.01, "mean {}", s1 / n);
        assert!((s2 / n - 1.0).abs() < 0.02, "variance {}", s2 / n);
        assert!((s4 / n - 3.0).abs() < 0.1, "fourth moment {} (a normal's is 3)", s4 / n);
        assert!((below as f64 / n - 0.158655).abs() < 0.005, "P(z < -1) = {}", below as f64 / n);
        // A generator rebuilt from the state continues the same sequence.
        let mut c = Rng::from_state(r.state());
        assert_eq!((0..5).map(|_| r.normal()).collect::<Vec<_>>(), (0..5).map(|_| c.normal()).collect::<Vec<_>>());
    }

    #[test]
    fn normal_tensor_fills_row_major() {
        let t = Rng::new(5).normal_tensor(&[2, 3]);
        assert_eq!(t.size(), vec![2, 3]);
        assert_eq!(t.kind(), tch::Kind::Float);
        let mut r = Rng::new(5);
        let want: Vec<f32> = (0..6).map(|_| r.normal() as f32).collect();
        assert_eq!(Vec::<f32>::try_from(t.flatten(0, -1)).unwrap(), want);
        assert_eq!(t.double_value(&[1, 0]), want[3] as f64);
    }
}
