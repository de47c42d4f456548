//! The three stage bodies as plain functions of (input folder, output folder, parameters), so
//! the stage binaries stay thin and the tests can run them without the runner.
//!
//! Every body computes everything in memory first and writes into `out` only once all inputs
//! have been read and checked: a bad input leaves `out` untouched.

use crate::build::{self, BuildParams, InputFiles, Policy, UnlabelledFlow};
use crate::controls;
use crate::output;
use crate::scaling::{Scaling, ScalingParams};
use crate::sign::SignRule;
use crate::stats;
use crate::synthetic::{self, SyntheticParams};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::Path;

/// Name of the file that says where the tables came from (written by `synthetic` and `fetch`).
pub const SOURCE_JSON: &str = "source.json";

/// Parameters of the `connectome` stage (see `pipeline.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectomeParams {
    /// Minimum synapses per (pre, post) pair over all neuropils.
    pub threshold: u32,
    /// Excitatory transmitters.
    pub excitatory: Vec<String>,
    /// Inhibitory transmitters.
    pub inhibitory: Vec<String>,
    /// `none`, `input_total` or `spectral_radius`.
    pub scaling: Scaling,
    /// Target spectral radius for `scaling: spectral_radius`.
    pub spectral_radius: f64,
    /// Power-iteration steps for the spectral radius estimate.
    pub power_iterations: usize,
    /// `intrinsic`, `drop` or `error`.
    pub unlabelled_flow: UnlabelledFlow,
    /// `keep` or `drop` neurons without edges.
    pub isolated: Policy,
    /// `keep` or `drop` edges of weight 0.
    pub zero_weight_edges: Policy,
    /// Which connections table: `auto`, `feather`, `csv`, `csv_thresholded`.
    pub edges: String,
}

impl Default for ConnectomeParams {
    fn default() -> Self {
        let b = BuildParams::default();
        ConnectomeParams {
            threshold: b.threshold,
            excitatory: b.sign.excitatory,
            inhibitory: b.sign.inhibitory,
            scaling: b.scaling.method,
            spectral_radius: b.scaling.target,
            power_iterations: b.scaling.iterations,
            unlabelled_flow: b.unlabelled_flow,
            isolated: b.isolated,
            zero_weight_edges: b.zero_weight_edges,
            edges: "auto".into(),
        }
    }
}

impl ConnectomeParams {
    /// As library build settings.
    pub fn build_params(&self) -> BuildParams {
        BuildParams {
            threshold: self.threshold,
            sign: SignRule { excitatory: self.excitatory.clone(), inhibitory: self.inhibitory.clone() },
            unlabelled_flow: self.unlabelled_flow,
            isolated: self.isolated,
            zero_weight_edges: self.zero_weight_edges,
            scaling: ScalingParams { method: self.scaling, target: self.spectral_radius, iterations: self.power_iterations },
        }
    }
}

/// Reads `source.json` of an input folder.
pub fn read_source(dir: &Path) -> Result<Value> {
    let p = dir.join(SOURCE_JSON);
    let text = std::fs::read_to_string(&p)
        .with_context(|| format!("{}: missing (the synthetic and fetch stages write it)", p.display()))?;
    let v: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    if v.get("data_source").and_then(|s| s.as_str()).is_none() {
        anyhow::bail!("{}: no `data_source`", p.display());
    }
    Ok(v)
}

/// The `synthetic` stage: writes the FlyWire-format files and `source.json` into `out`.
pub fn synthetic_stage(out: &Path, p: &SyntheticParams) -> Result<Value> {
    let net = synthetic::generate(p)?;
    let source = synthetic::write(out, &net, p)?;
    Ok(json!({
        "data_source": "synthetic",
        "neurons": source["neurons"], "pairs": source["pairs"], "pairs_at_5": source["pairs_at_5"],
        "rows": source["rows"], "synapses": source["synapses"], "seed": p.seed,
    }))
}

/// The `connectome` stage: builds from the tables in `input` and writes the graph folder.
/// Returns the metrics record.
pub fn connectome_stage(input: &Path, out: &Path, p: &ConnectomeParams) -> Result<Value> {
    let source = read_source(input)?;
    let files = InputFiles::locate(input, &p.edges)?;
    let g = build::build_from_files(&files, &p.build_params())?;
    let mut src = source.clone();
    src["connections_file"] = json!(files.connections.path().file_name().map(|f| f.to_string_lossy().to_string()));
    let st = stats::graph_stats(&g, &src, &serde_json::to_value(p)?);
    output::write_graph(out, &g, &st)?;
    Ok(json!({
        "data_source": st["data_source"], "neurons": st["neurons"], "edges": st["edges"],
        "synapses": st["synapses"]["total"], "spectral_radius": st["build"]["scaling"]["spectral_radius_after"],
    }))
}

/// Parameters of the `controls` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlsParams {
    /// Seed of both controls.
    pub seed: u64,
    /// Double-edge swaps per edge for the rewired control.
    pub swaps_per_edge: f64,
}

impl Default for ControlsParams {
    fn default() -> Self {
        ControlsParams { seed: 0, swaps_per_edge: 10.0 }
    }
}

/// The `controls` stage: reads the connectome folder `input`, writes `rewired/` and
/// `erdos_renyi/` under `out`, each with the connectome's node table and unit weights.
pub fn controls_stage(input: &Path, out: &Path, p: &ControlsParams) -> Result<Value> {
    let (w, _) = crate::csr::Csr::read_safetensors(&input.join("w.csr.safetensors"))?;
    let nodes_path = input.join("nodes.parquet");
    let nodes = output::read_nodes(&nodes_path)?;
    anyhow::ensure!(nodes.len() == w.nrows, "{}: {} nodes but W has {} rows", nodes_path.display(), nodes.len(), w.nrows);
    let cstats: Value = serde_json::from_str(&std::fs::read_to_string(input.join("stats.json"))?)?;
    let data_source = cstats.get("data_source").cloned().unwrap_or(json!("unknown"));
    let edges = controls::edges_of(&w);
    let swaps = (p.swaps_per_edge * edges.len() as f64).round() as u64;
    let (rewired, rep) = controls::rewire(&edges, swaps, p.seed);
    let er = controls::erdos_renyi(w.nrows, edges.len(), p.seed);
    let mut metrics = json!({"data_source": data_source});
    let mut outputs = Vec::new();
    for (name, e, extra) in [
        ("rewired", rewired, serde_json::to_value(&rep)?),
        ("erdos_renyi", er, json!({})),
    ] {
        let cw = controls::unit_csr(w.nrows, &e);
        let mut st = stats::node_stats(&nodes);
        for (k, v) in stats::topology_stats(&cw, &nodes.flow).as_object().unwrap() {
            st[k] = v.clone();
        }
        st["data_source"] = data_source.clone();
        st["graph"] = json!(name);
        st["seed"] = json!(p.seed);
        st["weights"] = json!("unit");
        st["source"] = cstats.get("source").cloned().unwrap_or(Value::Null);
        if name == "rewired" {
            st["rewiring"] = extra;
            let orig: std::collections::HashSet<(u32, u32)> = edges.iter().copied().collect();
            let kept = controls::edges_of(&cw).iter().filter(|x| orig.contains(x)).count();
            st["edges_shared_with_connectome"] = json!(kept);
        }
        metrics[name] = json!({"edges": cw.nnz()});
        outputs.push((name, cw, st));
    }
    for (name, cw, st) in &outputs {
        output::write_control(&out.join(name), &nodes_path, cw, st, name)?;
    }
    Ok(metrics)
}
