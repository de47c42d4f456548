//! The graph a FlyGM model runs on: the fixed operator `W` (rows = postsynaptic, cols =
//! presynaptic, so `M = W H` sums each neuron's presynaptic partners), the afferent and efferent
//! index sets `V_a`, `V_e`, and each neuron's `super_class` (for shared descriptors).
//!
//! [`ModelGraph::read`] loads a graph folder as the `connectome` stage writes it (and the
//! `controls` stage writes for `rewired/` and `erdos_renyi/`): `w.csr.safetensors` and
//! `nodes.parquet` (see `flypipe_connectome::output`). The edge-weight variant is applied
//! here: [`Weights::Unweighted`] keeps the sparsity pattern and sets every stored entry to 1
//! (paper App. G, "sets all edges to unit strength").

use crate::fnv;
use crate::sparse::SparseMatrix;
use anyhow::{ensure, Context, Result};
use flypipe_connectome::csr::Csr;
use flypipe_connectome::tables::Flow;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The graph folder a FlyGM variant runs on, relative to the connectome and controls stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Topology {
    /// The `connectome` stage's graph.
    Connectome,
    /// `controls/rewired/`: degree-preserving rewiring (unit weights).
    Rewired,
    /// `controls/erdos_renyi/`: matched node and edge counts (unit weights).
    ErdosRenyi,
}

/// Edge weights of `W` (paper App. G).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weights {
    /// The stored values (signed, scaled synapse counts for the connectome).
    Weighted,
    /// Every stored entry set to 1, the pattern unchanged.
    Unweighted,
}

/// How the operator `W` is scaled before a model runs on it (after the weight variant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum OperatorScale {
    /// The values as the graph folder stores them (unit weights for the controls and the
    /// unweighted variants).
    #[default]
    AsStored,
    /// `W <- W * target / rho(W)`, `rho` estimated by `iterations` power-iteration steps
    /// (`flypipe_connectome::scaling::spectral_radius`): the connectome stage's rule, applied to
    /// every graph so that wiring, not gain, differs between variants.
    SpectralRadius {
        /// The spectral radius after scaling.
        target: f64,
        /// Power-iteration steps of the estimate.
        iterations: usize,
        /// What is done to each row before the global factor (default: nothing).
        #[serde(default)]
        rows: RowNorm,
    },
}

/// A per-row rule applied to `W` before [`OperatorScale::SpectralRadius`]'s global factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RowNorm {
    /// Rows as they are: `M[v]` is the sum over `v`'s presynaptic partners (the paper's
    /// injective sum aggregation).
    #[default]
    AsStored,
    /// Each row divided by its number of stored entries (the neuron's in-degree), so `M[v]` is
    /// the mean of its weighted inputs; rows without entries stay empty.
    InDegree,
}

/// Divides each row of the CSR values by its number of stored entries (in place).
pub fn divide_rows_by_in_degree(indptr: &[i64], values: &mut [f32]) {
    for r in indptr.windows(2) {
        let (a, b) = (r[0] as usize, r[1] as usize);
        if b - a > 1 {
            let f = 1.0 / (b - a) as f32;
            values[a..b].iter_mut().for_each(|v| *v *= f);
        }
    }
}

/// A graph ready for the model.
#[derive(Debug)]
pub struct ModelGraph {
    /// The fixed sparse operator (and its transpose for the backward pass).
    pub w: SparseMatrix,
    /// Indices of the afferent neurons `V_a`, ascending.
    pub afferent: Vec<i64>,
    /// Indices of the efferent neurons `V_e`, ascending.
    pub efferent: Vec<i64>,
    /// Per neuron, the index of its super_class in `super_classes`.
    pub super_class: Vec<i64>,
    /// The distinct super_class labels, sorted.
    pub super_classes: Vec<String>,
    /// A fingerprint of `W` as used (pattern and values after the weight variant) and of the
    /// partition; a checkpoint records it so that it is never loaded onto another graph.
    pub fingerprint: String,
    /// Spectral radius of `W` after the weight variant and any [`RowNorm`], before the global
    /// factor of [`OperatorScale`] (estimated;
    /// NaN where the rule did not need it).
    pub radius_before: f64,
    /// Spectral radius of `W` as the model uses it (estimated; NaN where not measured).
    pub radius_after: f64,
}

impl ModelGraph {
    /// Another handle on the same graph (the operator's tensors shared, not copied): for a
    /// second model on the same graph, e.g. IL's replica ([`crate::il::TrainOptions::replica`]).
    pub fn shallow_copy(&self) -> Self {
        Self {
            w: self.w.shallow_copy(),
            afferent: self.afferent.clone(),
            efferent: self.efferent.clone(),
            super_class: self.super_class.clone(),
            super_classes: self.super_classes.clone(),
            fingerprint: self.fingerprint.clone(),
            radius_before: self.radius_before,
            radius_after: self.radius_after,
        }
    }

    /// Reads `dir/w.csr.safetensors` and `dir/nodes.parquet`, values as stored.
    pub fn read(dir: &Path, weights: Weights) -> Result<Self> {
        Self::read_with(dir, weights, &OperatorScale::AsStored)
    }

    /// [`ModelGraph::read`], then scales `W` by `scale`.
    pub fn read_with(dir: &Path, weights: Weights, scale: &OperatorScale) -> Result<Self> {
        let wp = dir.join("w.csr.safetensors");
        let (w, _) = Csr::read_safetensors(&wp).with_context(|| format!("reading {}", wp.display()))?;
        let np = dir.join("nodes.parquet");
        let nodes = flypipe_connectome::output::read_nodes(&np).with_context(|| format!("reading {}", np.display()))?;
        ensure!(nodes.len() == w.nrows && w.nrows == w.ncols, "{}: {} nodes but W is {} x {}", dir.display(), nodes.len(), w.nrows, w.ncols);
        Self::from_parts_with(&w, &nodes.flow, &nodes.super_class, weights, scale).with_context(|| format!("graph {}", dir.display()))
    }

    /// Builds from a square CSR matrix and the node partition, values as stored.
    pub fn from_parts(w: &Csr, flow: &[Flow], super_class: &[String], weights: Weights) -> Result<Self> {
        Self::from_parts_with(w, flow, super_class, weights, &OperatorScale::AsStored)
    }

    /// [`ModelGraph::from_parts`], then scales `W` by `scale`.
    pub fn from_parts_with(w: &Csr, flow: &[Flow], super_class: &[String], weights: Weights, scale: &OperatorScale) -> Result<Self> {
        let n = w.nrows;
        ensure!(w.ncols == n && flow.len() == n && super_class.len() == n, "graph parts disagree in size");
        ensure!(w.nnz() < i32::MAX as usize, "W has too many entries for i32 row pointers");
        let row_ptr: Vec<i32> = w.indptr.iter().map(|&p| p as i32).collect();
        let mut values: Vec<f32> = match weights {
            Weights::Weighted => w.values.clone(),
            Weights::Unweighted => vec![1.0; w.nnz()],
        };
        let (mut radius_before, mut radius_after) = (f64::NAN, f64::NAN);
        if let OperatorScale::SpectralRadius { target, iterations, rows } = *scale {
            if rows == RowNorm::InDegree {
                divide_rows_by_in_degree(&w.indptr, &mut values);
            }
            let with = |v: &[f32]| Csr { values: v.to_vec(), ..w.clone() };
            radius_before = flypipe_connectome::scaling::spectral_radius(&with(&values), iterations);
            ensure!(radius_before.is_finite() && radius_before > 0.0, "W's spectral radius is {radius_before}: it cannot be scaled to {target}");
            let f = (target / radius_before) as f32;
            values.iter_mut().for_each(|v| *v *= f);
            radius_after = flypipe_connectome::scaling::spectral_radius(&with(&values), iterations);
        }
        let idx = |f: Flow| (0..n).filter(|&i| flow[i] == f).map(|i| i as i64).collect::<Vec<_>>();
        let (afferent, efferent) = (idx(Flow::Afferent), idx(Flow::Efferent));
        ensure!(!afferent.is_empty(), "the graph has no afferent neurons: observations could not enter");
        ensure!(!efferent.is_empty(), "the graph has no efferent neurons: no action could be read out");
        let labels: BTreeMap<&str, i64> = {
            let mut s: Vec<&str> = super_class.iter().map(String::as_str).collect();
            s.sort();
            s.dedup();
            s.into_iter().enumerate().map(|(i, l)| (l, i as i64)).collect()
        };
        let mut h = fnv::OFFSET;
        fnv::update(&mut h, &(n as u64).to_le_bytes());
        for p in &row_ptr {
            fnv::update(&mut h, &p.to_le_bytes());
        }
        for c in &w.indices {
            fnv::update(&mut h, &c.to_le_bytes());
        }
        for v in &values {
            fnv::update(&mut h, &v.to_le_bytes());
        }
        for f in flow {
            fnv::update(&mut h, &[*f as u8]);
        }
        Ok(ModelGraph {
            w: SparseMatrix::from_csr(n, n, &row_ptr, &w.indices, &values)?,
            afferent,
            efferent,
            super_class: super_class.iter().map(|s| labels[s.as_str()]).collect(),
            super_classes: labels.keys().map(|s| s.to_string()).collect(),
            fingerprint: format!("{h:016x}"),
            radius_before,
            radius_after,
        })
    }

    /// Number of neurons.
    pub fn n(&self) -> usize {
        self.w.n_rows()
    }
}

/// The graph folder a topology's model runs on, given the `connectome` and `controls` stages'
/// output folders: the connectome itself, `controls/rewired/` or `controls/erdos_renyi/`.
pub fn folder(t: Topology, connectome: &Path, controls: &Path) -> std::path::PathBuf {
    use crate::policy::Topology;
    match t {
        Topology::Connectome => connectome.to_path_buf(),
        Topology::Rewired => controls.join("rewired"),
        Topology::ErdosRenyi => controls.join("erdos_renyi"),
    }
}

/// A graph folder's `stats.json` (written by the `connectome` and `controls` stages).
pub fn stats(dir: &Path) -> Result<serde_json::Value> {
    let p = dir.join("stats.json");
    serde_json::from_str(&std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?).with_context(|| format!("parsing {}", p.display()))
}

/// The `data_source` recorded in a graph folder's `stats.json` (`synthetic ...` or FlyWire).
pub fn data_source(dir: &Path) -> Result<String> {
    Ok(stats(dir)?["data_source"].as_str().unwrap_or("unknown").to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operator_rows_default_to_as_stored_and_round_trip() {
        // A config written before `rows` existed (old checkpoints, old il.json) still reads.
        let old: OperatorScale = serde_json::from_str(r#"{"rule": "spectral_radius", "target": 0.99, "iterations": 200}"#).unwrap();
        assert_eq!(old, OperatorScale::SpectralRadius { target: 0.99, iterations: 200, rows: RowNorm::AsStored });
        let new = OperatorScale::SpectralRadius { target: 0.5, iterations: 10, rows: RowNorm::InDegree };
        let text = serde_json::to_string(&new).unwrap();
        assert!(text.contains(r#""rows":"in_degree""#), "{text}");
        assert_eq!(serde_json::from_str::<OperatorScale>(&text).unwrap(), new);
        assert!(serde_json::from_str::<OperatorScale>(r#"{"rule": "spectral_radius", "target": 0.99, "iterations": 200, "rows": "mean"}"#).is_err());
    }
}
