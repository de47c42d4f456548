//! RunningNorm: observation normalisation with an online estimate of the mean and variance
//! (paper App. A, "Input Normalization": "maintaining running estimates of mean and variance ...
//! updated during training"). Every model starts with one; its statistics are part of the
//! checkpoint.
//!
//! The estimate is the exact parallel (Chan et al.) merge of batch moments, accumulated in
//! `f64` on the Rust side, so it is independent of how the data were batched up to rounding,
//! and deterministic. `normalize` computes `clamp((x - mean) / sqrt(var + eps), -clip, clip)`.

use anyhow::{ensure, Result};
use tch::{Kind, Tensor};

/// Online mean / variance of the observation vector, and the normalisation it implies.
#[derive(Debug)]
pub struct RunningNorm {
    mean: Vec<f64>,
    var: Vec<f64>,
    count: f64,
    eps: f64,
    clip: f64,
    // f32 copies for the forward pass, on `device`, refreshed after every update.
    mean_t: Tensor,
    inv_std_t: Tensor,
    device: tch::Device,
}

impl RunningNorm {
    /// A fresh estimate for `dim` features: mean 0, variance 1, count 0.
    pub fn new(dim: usize, eps: f64, clip: f64) -> Self {
        let mut n = RunningNorm {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 0.0,
            eps,
            clip,
            mean_t: Tensor::new(),
            inv_std_t: Tensor::new(),
            device: tch::Device::Cpu,
        };
        n.refresh();
        n
    }

    fn refresh(&mut self) {
        self.mean_t = Tensor::from_slice(&self.mean.iter().map(|&m| m as f32).collect::<Vec<_>>()).to_device(self.device);
        let inv: Vec<f32> = self.var.iter().map(|&v| (1.0 / (v + self.eps).sqrt()) as f32).collect();
        self.inv_std_t = Tensor::from_slice(&inv).to_device(self.device);
    }

    /// Keeps the forward-pass copies on `device` (the statistics stay in `f64` on the CPU).
    pub fn to_device(&mut self, device: tch::Device) {
        self.device = device;
        self.refresh();
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Observations seen so far.
    pub fn count(&self) -> f64 {
        self.count
    }

    /// Merges a batch `[rows, dim]` of raw observations (row-major) into the estimate.
    pub fn update(&mut self, rows: &[f32]) -> Result<()> {
        let d = self.dim();
        ensure!(d > 0 && rows.len() % d == 0, "RunningNorm: {} values is not a multiple of dim {d}", rows.len());
        let n = (rows.len() / d) as f64;
        if n == 0.0 {
            return Ok(());
        }
        let mut bm = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            for (m, &x) in bm.iter_mut().zip(r) {
                *m += x as f64;
            }
        }
        bm.iter_mut().for_each(|m| *m /= n);
        let mut bv = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            for ((v, &m), &x) in bv.iter_mut().zip(&bm).zip(r) {
                let dx = x as f64 - m;
                *v += dx * dx;
            }
        }
        bv.iter_mut().for_each(|v| *v /= n);
        if self.count == 0.0 {
            self.mean = bm;
            self.var = bv;
        } else {
            let tot = self.count + n;
            for j in 0..d {
                let delta = bm[j] - self.mean[j];
                let m2 = self.var[j] * self.count + bv[j] * n + delta * delta * self.count * n / tot;
                self.mean[j] += delta * n / tot;
                self.var[j] = m2 / tot;
            }
        }
        self.count += n;
        self.refresh();
        Ok(())
    }

    /// `clamp((x - mean) / sqrt(var + eps), -clip, clip)` for `x` of shape `[.., dim]`, on
    /// the normaliser's device (`x` is moved there when it is elsewhere).
    pub fn normalize(&self, x: &Tensor) -> Tensor {
        ((x.to_device(self.device) - &self.mean_t) * &self.inv_std_t).clamp(-self.clip, self.clip)
    }

    /// The state as named `f64` tensors for a checkpoint: `{prefix}.mean`, `.var`, `.count`.
    pub fn tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        vec![
            (format!("{prefix}.mean"), Tensor::from_slice(&self.mean)),
            (format!("{prefix}.var"), Tensor::from_slice(&self.var)),
            (format!("{prefix}.count"), Tensor::from_slice(&[self.count])),
        ]
    }

    /// Restores the state written by [`RunningNorm::tensors`].
    pub fn load(&mut self, mean: &Tensor, var: &Tensor, count: &Tensor) -> Result<()> {
        let to = |t: &Tensor| -> Result<Vec<f64>> { Ok(Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1))?) };
        let (m, v, c) = (to(mean)?, to(var)?, to(count)?);
        ensure!(m.len() == self.dim() && v.len() == self.dim() && c.len() == 1, "RunningNorm: checkpoint shapes do not match dim {}", self.dim());
        self.mean = m;
        self.var = v;
        self.count = c[0];
        self.refresh();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_batches_equal_one_batch() {
        let data: Vec<f32> = (0..60).map(|i| ((i * 37) % 11) as f32 * 0.5 - 2.0).collect();
        let mut a = RunningNorm::new(3, 1e-8, 10.0);
        a.update(&data).unwrap();
        let mut b = RunningNorm::new(3, 1e-8, 10.0);
        b.update(&data[..21]).unwrap();
        b.update(&data[21..]).unwrap();
        for j in 0..3 {
            assert!((a.mean[j] - b.mean[j]).abs() < 1e-12 && (a.var[j] - b.var[j]).abs() < 1e-12);
        }
        // Against a direct computation for feature 0.
        let col: Vec<f64> = data.chunks(3).map(|r| r[0] as f64).collect();
        let m = col.iter().sum::<f64>() / col.len() as f64;
        let v = col.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / col.len() as f64;
        assert!((a.mean[0] - m).abs() < 1e-12 && (a.var[0] - v).abs() < 1e-12);
        let x = Tensor::from_slice(&data[..3]).view([1, 3]);
        let y = Vec::<f32>::try_from(a.normalize(&x).flatten(0, -1)).unwrap();
        assert!((y[0] as f64 - (data[0] as f64 - m) / v.sqrt()).abs() < 1e-5);
    }
}
