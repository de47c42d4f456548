//! Scaling of `W` for a stable recurrent operator.
//!
//! The paper does not say how `W` is scaled. Three choices:
//! - `none`: raw signed counts `N_exc - N_inh`.
//! - `input_total`: each row `v` divided by the total synapses onto `v` in the graph (all
//!   transmitters, as connectome-interpreter does); every row's absolute sum is then <= 1, so the
//!   spectral radius is <= 1.
//! - `spectral_radius` (the default): one global factor so that the spectral radius of `W` is
//!   `target` (0.99), as in Pospisil et al. 2024 ("effectome"), whose linear-dynamical view the
//!   paper follows in Section 3.1. It keeps the relative weights exactly.
//!
//! The spectral radius of a signed, non-symmetric `W` is estimated by power iteration from a
//! seeded random start: `rho ~ exp(mean log(|W x_k| / |x_k|))` over the second half of the
//! iterations, which converges to `rho` also when the dominant eigenvalues are a complex pair or
//! a `+-rho` pair (where plain Rayleigh quotients oscillate).

use crate::csr::Csr;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Which scaling to apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scaling {
    /// Raw signed synapse counts.
    None,
    /// Divide each row by the postsynaptic neuron's total input synapses.
    InputTotal,
    /// One global factor giving spectral radius `target`.
    SpectralRadius,
}

/// Scaling settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScalingParams {
    /// Method.
    pub method: Scaling,
    /// Target spectral radius for [`Scaling::SpectralRadius`].
    pub target: f64,
    /// Power-iteration steps.
    pub iterations: usize,
}

impl Default for ScalingParams {
    fn default() -> Self {
        ScalingParams { method: Scaling::SpectralRadius, target: 0.99, iterations: 200 }
    }
}

/// Estimates the spectral radius of square `w` by power iteration (see the module doc).
pub fn spectral_radius(w: &Csr, iterations: usize) -> f64 {
    assert_eq!(w.nrows, w.ncols);
    let n = w.nrows;
    if n == 0 || w.nnz() == 0 || iterations == 0 {
        return 0.0;
    }
    let mut rng = Rng::new(0x5eed_5eed);
    let mut x: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let nx = norm(&x);
    x.iter_mut().for_each(|a| *a /= nx);
    let mut y = vec![0.0; n];
    let burn = iterations / 2;
    let (mut acc, mut cnt) = (0.0, 0usize);
    for k in 0..iterations {
        w.matvec(&x, &mut y);
        let ny = norm(&y);
        if ny == 0.0 || !ny.is_finite() {
            return if ny == 0.0 { 0.0 } else { f64::INFINITY };
        }
        if k >= burn {
            acc += ny.ln();
            cnt += 1;
        }
        for (a, b) in x.iter_mut().zip(&y) {
            *a = b / ny;
        }
    }
    (acc / cnt as f64).exp()
}

/// What the scaling did, for `stats.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingReport {
    /// Method applied.
    pub method: Scaling,
    /// Global factor (spectral radius method), if one was applied.
    pub factor: Option<f64>,
    /// Estimated spectral radius before scaling.
    pub spectral_radius_before: f64,
    /// Estimated spectral radius after scaling.
    pub spectral_radius_after: f64,
    /// Power-iteration steps used for each estimate.
    pub iterations: usize,
}

/// Scales the values of `w` in place. `input_total[v]` is the total input synapses of row `v`
/// (used by [`Scaling::InputTotal`]).
pub fn apply(w: &mut Csr, input_total: &[u64], p: &ScalingParams) -> ScalingReport {
    let before = spectral_radius(w, p.iterations);
    let mut factor = None;
    match p.method {
        Scaling::None => {}
        Scaling::InputTotal => {
            for (r, &t) in input_total.iter().enumerate().take(w.nrows) {
                let (a, b) = (w.indptr[r] as usize, w.indptr[r + 1] as usize);
                if t > 0 {
                    for v in &mut w.values[a..b] {
                        *v = (*v as f64 / t as f64) as f32;
                    }
                }
            }
        }
        Scaling::SpectralRadius => {
            if before > 0.0 && before.is_finite() {
                let f = p.target / before;
                for v in &mut w.values {
                    *v = (*v as f64 * f) as f32;
                }
                factor = Some(f);
            }
        }
    }
    // A global factor scales the spectrum exactly: no second estimate needed.
    let after = match (p.method, factor) {
        (Scaling::InputTotal, _) => spectral_radius(w, p.iterations),
        (_, Some(f)) => before * f,
        _ => before,
    };
    ScalingReport { method: p.method, factor, spectral_radius_before: before, spectral_radius_after: after, iterations: p.iterations }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_iteration_on_known_spectra() {
        // Rotation by 90 degrees scaled by 2: eigenvalues +-2i.
        let rot = Csr::from_sorted(2, 2, &[0, 1], &[1, 0], &[-2.0, 2.0]);
        assert!((spectral_radius(&rot, 100) - 2.0).abs() < 1e-9);
        // Upper triangular with eigenvalues 3 and -1.
        let tri = Csr::from_sorted(2, 2, &[0, 0, 1], &[0, 1, 1], &[3.0, 5.0, -1.0]);
        assert!((spectral_radius(&tri, 200) - 3.0).abs() < 1e-6);
        // A +-1.5 pair: [[0, 1.5], [1.5, 0]].
        let pm = Csr::from_sorted(2, 2, &[0, 1], &[1, 0], &[1.5, 1.5]);
        assert!((spectral_radius(&pm, 50) - 1.5).abs() < 1e-9);
        // Nilpotent: 0.
        let nil = Csr::from_sorted(2, 2, &[0], &[1], &[4.0]);
        assert_eq!(spectral_radius(&nil, 50), 0.0);
    }

    #[test]
    fn scaling_methods() {
        let mut w = Csr::from_sorted(2, 2, &[0, 0, 1], &[0, 1, 1], &[3.0, 5.0, -1.0]);
        let r = apply(&mut w.clone(), &[8, 1], &ScalingParams { method: Scaling::None, target: 0.99, iterations: 200 });
        assert!(r.factor.is_none());
        let r = apply(&mut w, &[8, 1], &ScalingParams::default());
        assert!((r.spectral_radius_after - 0.99).abs() < 1e-5, "{r:?}");
        assert!((r.factor.unwrap() - 0.33).abs() < 1e-5);
        let mut w = Csr::from_sorted(2, 2, &[0, 0, 1], &[0, 1, 1], &[3.0, 5.0, -1.0]);
        apply(&mut w, &[10, 4], &ScalingParams { method: Scaling::InputTotal, target: 0.99, iterations: 50 });
        assert_eq!(w.values, vec![0.3, 0.5, -0.25]);
    }
}
