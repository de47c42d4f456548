//! Percentile clipping and min-max scaling to [0, 1] (paper App. E: "clipped to the 5th-95th
//! percentile range and min-max normalized to \[0,1\]").
//!
//! Percentile method: linear interpolation between order statistics, numpy's default
//! (`method="linear"`): for `n` values sorted ascending `v_0 <= ... <= v_{n-1}` and `p` in
//! [0, 100], the position is `h = (n - 1) p / 100` and the percentile
//! `v_floor(h) + (h - floor(h)) (v_floor(h)+1 - v_floor(h))`, computed in f64.
//! The percentiles are taken over all values at once (every time step and neuron together).

use anyhow::{bail, ensure, Result};

/// The clip range actually used, in the units of the input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clip {
    /// The low percentile's value (maps to 0).
    pub low: f64,
    /// The high percentile's value (maps to 1).
    pub high: f64,
}

/// The `p`-th percentile of `values` (linear interpolation, see the module doc). Errors on an
/// empty input, a non-finite value, or `p` outside [0, 100].
pub fn percentile(values: &[f32], p: f64) -> Result<f64> {
    let [v] = percentiles(values, [p])?;
    Ok(v)
}

/// Several percentiles of `values` from one copy of the data (linear interpolation; each
/// needs two order statistics, found by selection in O(n) rather than a full sort).
pub fn percentiles<const K: usize>(values: &[f32], ps: [f64; K]) -> Result<[f64; K]> {
    ensure!(!values.is_empty(), "percentile of an empty input");
    for p in ps {
        ensure!((0.0..=100.0).contains(&p), "percentile {p} is not in [0, 100]");
    }
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        bail!("value {} at index {i} is not finite", values[i]);
    }
    let mut work = values.to_vec();
    let n = work.len();
    let mut out = [0.0f64; K];
    for (o, p) in out.iter_mut().zip(ps) {
        let h = (n - 1) as f64 * p / 100.0;
        let lo = (h.floor() as usize).min(n - 1);
        let frac = h - lo as f64;
        let (_, &mut a, rest) = work.select_nth_unstable_by(lo, f32::total_cmp);
        let a = a as f64;
        // v_{lo+1} is the smallest value after position lo.
        let b = rest.iter().copied().min_by(f32::total_cmp).map_or(a, |b| b as f64);
        *o = if frac == 0.0 { a } else { (a + frac * (b - a)).clamp(a, b) };
    }
    Ok(out)
}

/// Clips `values` in place to the `[low_p, high_p]` percentile range, then scales linearly so the
/// low percentile's value maps to exactly 0 and the high one's to exactly 1 (both are attained:
/// some value lies at or below the low percentile and some at or above the high one). If the two
/// percentiles are equal (e.g. a constant input) every value becomes 0, never NaN. Arithmetic is
/// in f64, the result stored as f32. Returns the clip range used.
pub fn clip_min_max(values: &mut [f32], low_p: f64, high_p: f64) -> Result<Clip> {
    ensure!(low_p <= high_p, "clip percentiles: low {low_p} > high {high_p}");
    let [low, high] = percentiles(values, [low_p, high_p])?;
    let span = high - low;
    for v in values.iter_mut() {
        *v = if span > 0.0 { ((*v as f64).clamp(low, high) - low) / span } else { 0.0 } as f32;
    }
    Ok(Clip { low, high })
}
