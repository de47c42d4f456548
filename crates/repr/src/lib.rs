//! The reduced neural representation analysis of the paper's Appendix E ("Details of Neural
//! Representation Analysis"): from the neuron states of one closed-loop episode, `T x N x C`
//! (f32, row-major `[t][n][c]`), to the heat map of Figure `repr_v2`: one intensity in [0, 1] per
//! time step and neuron, a stratified sample of neurons per super_class, and within each class
//! an order that puts similar time courses side by side.
//!
//! [`analyse`] runs the steps in this order:
//! 1. [`pca`]: one value per `(t, n)` by PCA over the channels, fitted on all `T * N` samples
//!    (f64 covariance summed in a fixed order, faer eigendecomposition, top component with its
//!    largest loading made positive).
//! 2. [`normalise`]: clip to the [5th, 95th] percentile of all `T * N` values (linear
//!    interpolation between order statistics, numpy's default), then min-max to [0, 1]; a
//!    constant input gives zeros.
//! 3. [`sampling`]: at most the paper's cap of neurons per super_class, drawn without
//!    replacement from a seeded SplitMix64 stream per class; labels outside the paper's nine get
//!    [`Params::default_cap`]; classes in the paper's listing order, then the rest
//!    alphabetically.
//! 4. [`order`]: within each class, the argsort of the Fiedler vector of the normalised Laplacian
//!    of `S = beta cos + (1 - beta) d` on the neurons' intensity time series (step 2's values, the
//!    ones the figure shows). The default is the paper's formula as written, with the normalised
//!    distance `d` added ([`Similarity::Literal`]); [`Similarity::Affinity`] uses `1 - d`.
//!
//! Everything runs on one thread, with faer called with `Par::Seq` and no hash-ordered
//! iteration, so the same input and [`Params`] give the same bytes on the same machine.
//! [`eigen`] holds the eigendecomposition and the sign rule; [`rng`] the generator.

#![deny(missing_docs)]

pub mod eigen;
pub mod normalise;
pub mod order;
pub mod pca;
pub mod rng;
pub mod sampling;

pub use order::Similarity;

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Parameters of [`analyse`]; every field has the paper's value (or our documented choice) as
/// its default, and unknown fields are refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Lower clip percentile, in [0, 100]. Paper App. E: "clipped to the 5th-95th percentile".
    pub clip_low: f64,
    /// Upper clip percentile, in [0, 100], `>= clip_low`. Paper App. E (95th).
    pub clip_high: f64,
    /// Neurons kept per super_class (FlyWire labels); the whole table is replaced when given.
    /// Paper App. E's thresholds ([`sampling::PAPER_CAPS`]).
    pub caps: BTreeMap<String, usize>,
    /// Cap of a class not in `caps` (0 leaves such classes out). Our choice: 120, the median of
    /// the paper's nine caps; FAFB v783 has no other class, so it only acts on other data.
    pub default_cap: usize,
    /// Weight of the cosine term of the similarity, in [0, 1]. Paper App. E: beta = 0.7.
    pub beta: f64,
    /// Second term of the similarity. Default `literal`: the paper's formula as written (adds
    /// the normalised distance); `affinity` adds `1 - d` instead (see [`order`]).
    pub similarity: Similarity,
    /// Seed of the downsampling. Our choice: 0 (the paper does not give one).
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Params {
        Params {
            clip_low: 5.0,
            clip_high: 95.0,
            caps: sampling::paper_caps(),
            default_cap: 120,
            beta: 0.7,
            similarity: Similarity::Literal,
            seed: 0,
        }
    }
}

impl Params {
    /// Checks the ranges of the numeric fields; errors name the field.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (0.0..=100.0).contains(&self.clip_low),
            "params.clip_low: {} is not a percentile in [0, 100]",
            self.clip_low
        );
        ensure!(
            (0.0..=100.0).contains(&self.clip_high),
            "params.clip_high: {} is not a percentile in [0, 100]",
            self.clip_high
        );
        ensure!(
            self.clip_low <= self.clip_high,
            "params.clip_low: {} is above params.clip_high {}",
            self.clip_low,
            self.clip_high
        );
        ensure!((0.0..=1.0).contains(&self.beta), "params.beta: {} is not in [0, 1]", self.beta);
        Ok(())
    }
}

/// One class's block of [`Analysis::neurons`], for the figure's labels.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassSpan {
    /// super_class label ([`sampling::NONE_LABEL`] for an empty one).
    pub name: String,
    /// Position of the class's first neuron in [`Analysis::neurons`].
    pub start: usize,
    /// Neurons of the class in the sample.
    pub len: usize,
    /// Neurons of the class in the input.
    pub total: usize,
}

/// The result of [`analyse`].
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    /// Time steps.
    pub t: usize,
    /// Neurons in the input.
    pub n: usize,
    /// Normalised intensity of every neuron, `T x N` row-major (`[t][n]`), in [0, 1].
    pub intensity: Vec<f32>,
    /// The sampled neurons (indices into the input) in display order: grouped by class in
    /// [`Analysis::classes`]' order, each class in its Fiedler order.
    pub neurons: Vec<usize>,
    /// The classes' blocks of `neurons`, in order.
    pub classes: Vec<ClassSpan>,
    /// Explained-variance ratio of the PCA component.
    pub explained_variance: f64,
    /// The PCA values at the clip percentiles (they map to 0 and 1).
    pub clip: normalise::Clip,
}

/// Runs the whole analysis (see the crate doc) on `states` (`t x n x c`, row-major) with one
/// `super_class` label per neuron. Errors name the argument or field: a length that does not
/// match the shape, a zero dimension, a non-finite value, a parameter out of range, or a `caps`
/// key that is neither one of the paper's classes nor a label in `super_class`.
pub fn analyse<S: AsRef<str>>(
    states: &[f32],
    t: usize,
    n: usize,
    c: usize,
    super_class: &[S],
    params: &Params,
) -> Result<Analysis> {
    ensure!(t > 0 && n > 0 && c > 0, "shape: t, n and c must be > 0 (got t={t}, n={n}, c={c})");
    let expected = t.checked_mul(n).and_then(|x| x.checked_mul(c));
    ensure!(
        Some(states.len()) == expected,
        "states: length {} != t * n * c = {t} * {n} * {c}",
        states.len()
    );
    ensure!(super_class.len() == n, "super_class: {} labels for n = {n} neurons", super_class.len());
    params.validate()?;
    for key in params.caps.keys() {
        ensure!(
            sampling::PAPER_ORDER.contains(&key.as_str())
                || super_class.iter().any(|l| sampling::class_name(l.as_ref()) == key),
            "params.caps: `{key}` is neither one of the paper's super_classes ({}) nor a label in super_class",
            sampling::PAPER_ORDER.join(", ")
        );
    }

    let (mut intensity, pca) = pca::reduce(states, t * n, c)?;
    let clip = normalise::clip_min_max(&mut intensity, params.clip_low, params.clip_high)?;

    let mut neurons = Vec::new();
    let mut classes = Vec::new();
    for class in sampling::stratified(super_class, &params.caps, params.default_cap, params.seed) {
        let m = class.indices.len();
        let mut series = Vec::with_capacity(m * t);
        for &i in &class.indices {
            series.extend((0..t).map(|step| intensity[step * n + i]));
        }
        let perm = order::spectral_order(&series, m, t, params.beta, params.similarity)?;
        classes.push(ClassSpan { name: class.name, start: neurons.len(), len: m, total: class.total });
        neurons.extend(perm.into_iter().map(|p| class.indices[p]));
    }
    Ok(Analysis {
        t,
        n,
        intensity,
        neurons,
        classes,
        explained_variance: pca.explained_variance_ratio,
        clip,
    })
}
