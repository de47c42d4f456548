//! Checkpoints: the weights as one safetensors file, the config as JSON beside it.
//!
//! | file | content |
//! | --- | --- |
//! | `{stem}.safetensors` | every parameter by its path (`encoder.weight`, `f_psi.0.bias`, `eta`, `head.mean.weight`, ...; F32) and the RunningNorm statistics `obs_norm.mean`, `obs_norm.var`, `obs_norm.count` (F64) |
//! | `{stem}.json` | `format`, the [`PolicyConfig`] (`config`), the graph fingerprint (FlyGM), and each tensor's shape |
//!
//! Python: `safetensors.numpy.load_file("policy.safetensors")` gives the same arrays. The file is
//! a pure function of the tensors (names sorted by the writer), so the same weights give the
//! same bytes; the stage's determinism test hashes it.

use crate::graph::ModelGraph;
use crate::policy::{Policy, PolicyConfig};
use crate::models::build;
use anyhow::{bail, ensure, Context, Result};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tch::Tensor;

/// Format tag in `{stem}.json`.
pub const FORMAT: &str = "flypipe-policy/1";

/// The two file paths of a checkpoint.
pub fn paths(dir: &Path, stem: &str) -> (PathBuf, PathBuf) {
    (dir.join(format!("{stem}.safetensors")), dir.join(format!("{stem}.json")))
}

/// All tensors of a policy, by name, sorted.
pub fn named_tensors(p: &dyn Policy) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = p.var_store().variables().into_iter().map(|(k, t)| (k, t.detach())).collect();
    v.extend(p.obs_norm().tensors("obs_norm"));
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Writes `{stem}.safetensors` and `{stem}.json` into `dir`.
pub fn save(p: &dyn Policy, dir: &Path, stem: &str) -> Result<()> {
    let (wp, cp) = paths(dir, stem);
    let tensors = named_tensors(p);
    let shapes: BTreeMap<&str, Vec<i64>> = tensors.iter().map(|(k, t)| (k.as_str(), t.size())).collect();
    Tensor::write_safetensors(&tensors, &wp).with_context(|| format!("writing {}", wp.display()))?;
    let meta = json!({
        "format": FORMAT,
        "config": p.config(),
        "graph_fingerprint": p.graph_fingerprint(),
        "tensors": shapes,
    });
    std::fs::write(&cp, serde_json::to_string_pretty(&meta)? + "\n").with_context(|| format!("writing {}", cp.display()))
}

/// Reads `{stem}.json`'s config.
pub fn read_config(dir: &Path, stem: &str) -> Result<PolicyConfig> {
    let (_, cp) = paths(dir, stem);
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cp).with_context(|| format!("reading {}", cp.display()))?)?;
    ensure!(meta["format"] == FORMAT, "{}: format {} is not {FORMAT}", cp.display(), meta["format"]);
    serde_json::from_value(meta["config"].clone()).with_context(|| format!("{}: config", cp.display()))
}

/// Rebuilds the policy a checkpoint holds; a FlyGM checkpoint needs the same graph it was
/// trained on (checked by fingerprint).
pub fn load(dir: &Path, stem: &str, graph: Option<ModelGraph>) -> Result<Box<dyn Policy>> {
    let (wp, cp) = paths(dir, stem);
    let cfg = read_config(dir, stem)?;
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cp)?)?;
    let mut p = build(&cfg, graph, 0)?;
    if let Some(want) = meta["graph_fingerprint"].as_str() {
        let got = p.graph_fingerprint().unwrap_or_default();
        ensure!(got == want, "{}: trained on graph {want}, given graph {got}", cp.display());
    }
    let stored: BTreeMap<String, Tensor> =
        Tensor::read_safetensors(&wp).with_context(|| format!("reading {}", wp.display()))?.into_iter().collect();
    let vars = p.var_store().variables();
    tch::no_grad(|| -> Result<()> {
        for (name, var) in &vars {
            let Some(t) = stored.get(name) else { bail!("{}: no tensor `{name}`", wp.display()) };
            ensure!(t.size() == var.size(), "{}: `{name}` has shape {:?}, the model {:?}", wp.display(), t.size(), var.size());
            var.shallow_clone().copy_(t);
        }
        Ok(())
    })?;
    let get = |k: &str| stored.get(k).with_context(|| format!("{}: no tensor `{k}`", wp.display()));
    p.obs_norm_mut().load(get("obs_norm.mean")?, get("obs_norm.var")?, get("obs_norm.count")?)?;
    ensure!(stored.len() == vars.len() + 3, "{}: {} tensors, the model has {}", wp.display(), stored.len(), vars.len() + 3);
    Ok(p)
}

/// A deep copy of every tensor of the policy (parameters and normaliser), by name: what
/// [`restore`] puts back.
pub fn copy_tensors(p: &dyn Policy) -> Vec<(String, Tensor)> {
    named_tensors(p).into_iter().map(|(k, t)| (k, t.copy())).collect()
}

/// Puts tensors named as [`named_tensors`] names them back into the policy's parameters and
/// normaliser (every name must be present).
pub fn restore(p: &mut dyn Policy, tensors: &[(String, Tensor)]) -> Result<()> {
    let vars = p.var_store().variables();
    let get = |k: &str| tensors.iter().find(|(n, _)| n == k).map(|(_, t)| t).with_context(|| format!("no tensor {k}"));
    tch::no_grad(|| -> Result<()> {
        for (k, v) in &vars {
            v.shallow_clone().copy_(get(k)?);
        }
        Ok(())
    })?;
    let (m, v, c) = (get("obs_norm.mean")?.shallow_clone(), get("obs_norm.var")?.shallow_clone(), get("obs_norm.count")?.shallow_clone());
    p.obs_norm_mut().load(&m, &v, &c)
}

/// A trained policy as a later stage finds it: the config of the checkpoint `{stem}` in a
/// training stage's output folder, and the graph folder a FlyGM variant runs on (from the
/// `connectome` and `controls` stages' outputs). Loads that checkpoint, or another with the same
/// config (e.g. PPO's after IL's), onto a freshly read graph.
pub struct Trained {
    /// The checkpoint's config.
    pub config: PolicyConfig,
    graph: Option<(PathBuf, crate::graph::Weights, crate::graph::OperatorScale)>,
}

impl Trained {
    /// Reads `{stem}.json` in `dir`; `connectome` and `controls` are those stages' output folders.
    pub fn open(dir: &Path, stem: &str, connectome: &Path, controls: &Path) -> Result<Trained> {
        let config = read_config(dir, stem)?;
        let graph = match &config.model {
            crate::policy::ModelConfig::Flygm(g) => Some((crate::graph::folder(g.topology, connectome, controls), g.weights, g.operator.clone())),
            // A GNN reads the graph's edges only (unit weights, as stored).
            crate::policy::ModelConfig::Gnn(g) => Some((crate::graph::folder(g.topology, connectome, controls), crate::graph::Weights::Unweighted, crate::graph::OperatorScale::AsStored)),
            _ => None,
        };
        Ok(Trained { config, graph })
    }

    /// Where the model's inputs come from, for every output's `data_source`: the graph's own
    /// label (synthetic or FlyWire) or "no connectome", then `suffix`.
    pub fn data_source(&self, suffix: &str) -> Result<String> {
        Ok(match &self.graph {
            Some((dir, _, _)) => format!("{} connectome; {suffix}", crate::graph::data_source(dir)?),
            None => format!("no connectome; {suffix}"),
        })
    }

    /// The checkpoint `{stem}` in `dir` on this model's graph (read afresh), on the CPU.
    pub fn load(&self, dir: &Path, stem: &str) -> Result<Box<dyn Policy>> {
        let graph = self.graph.as_ref().map(|(d, w, op)| ModelGraph::read_with(d, *w, op)).transpose()?;
        load(dir, stem, graph).with_context(|| format!("loading the checkpoint {stem} in {}", dir.display()))
    }

    /// [`Trained::load`], then moved to `device`.
    pub fn load_on(&self, dir: &Path, stem: &str, device: tch::Device) -> Result<Box<dyn Policy>> {
        let mut p = self.load(dir, stem)?;
        p.to_device(device);
        Ok(p)
    }
}
