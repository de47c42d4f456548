//! Building the signed synapse graph from the FlyWire tables (paper Section 3.1).
//!
//! 1. Neurons: the rows of `classification.csv.gz`, ordered by root id; node index = position.
//!    Their transmitter comes from `neurons.csv.gz` (`nt_type`); a neuron missing there, or with
//!    an empty `nt_type`, has transmitter `unknown`.
//! 2. Connections: every row `(pre, post, neuropil, syn_count)` is kept as `(post, pre, count)`,
//!    sorted, and summed per `(pre, post)` pair over neuropils. Autapses (`pre == post`) are
//!    dropped and counted. A pair becomes an edge when its total is `>= threshold` (default 5:
//!    the FlyWire / Codex convention behind `connections.csv.gz`, also used by Pospisil et al.
//!    2024; it gives v783's 2.70 M edges; the paper does not state its threshold).
//! 3. Sign: `W_vu = N_exc(u, v) - N_inh(u, v)` with the sign of the presynaptic neuron's
//!    transmitter ([`crate::sign`]). Edges from modulatory (DA, 5-HT, OA) or unknown-transmitter
//!    neurons get weight 0; they are kept by default (`zero_weight_edges: keep`) so the topology
//!    (used by the unweighted ablation and the controls) is the full synapse graph.
//! 4. Neurons without a flow label become intrinsic by default (`unlabelled_flow: intrinsic`:
//!    they are neither sensory inputs nor motor outputs); `drop` removes them, `error` refuses.
//!    Neurons with no edge after thresholding are kept by default (`isolated: keep`), so the node
//!    set stays the proofread v783 set; `drop` removes them. Removing neurons renumbers the rest
//!    in the same order.
//! 5. Scaling ([`crate::scaling`]), then `W` and `W^T` as [`Csr`].

use crate::csr::Csr;
use crate::error::InputError;
use crate::scaling::{self, ScalingParams, ScalingReport};
use crate::sign::{canonical_transmitter, SignRule};
use crate::tables::{self, ConnectionRows, Flow, RootIndex};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The super_class order used in tables and matrices (afferent -> intrinsic -> efferent);
/// labels not listed here follow, sorted.
pub const SUPER_CLASS_ORDER: [&str; 9] = [
    "sensory", "ascending", "optic", "central", "visual_projection", "visual_centrifugal", "descending", "motor", "endocrine",
];

/// What to do with neurons whose `flow` is empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnlabelledFlow {
    /// Treat as intrinsic (default).
    Intrinsic,
    /// Remove the neuron and its edges.
    Drop,
    /// Refuse the input.
    Error,
}

/// Keep or drop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// Keep them.
    Keep,
    /// Remove them.
    Drop,
}

/// Build settings (the `connectome` stage's parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Minimum synapses per (pre, post) pair, summed over neuropils.
    pub threshold: u32,
    /// Transmitter sets.
    pub sign: SignRule,
    /// Neurons with no flow label.
    pub unlabelled_flow: UnlabelledFlow,
    /// Neurons with no edge after thresholding.
    pub isolated: Policy,
    /// Edges whose signed weight is 0 (modulatory / unknown presynaptic transmitter).
    pub zero_weight_edges: Policy,
    /// Scaling of `W`.
    pub scaling: ScalingParams,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            threshold: 5,
            sign: SignRule::default(),
            unlabelled_flow: UnlabelledFlow::Intrinsic,
            isolated: Policy::Keep,
            zero_weight_edges: Policy::Keep,
            scaling: ScalingParams::default(),
        }
    }
}

/// Where the connection rows come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ConnectionsFile {
    /// A Codex CSV(.gz); `prethresholded` for `connections.csv.gz` (pairs with >= 5 synapses only).
    Csv {
        /// The file.
        path: PathBuf,
        /// Whether it holds only pairs with >= 5 synapses.
        prethresholded: bool,
    },
    /// The Zenodo Feather file.
    Feather(PathBuf),
}

impl ConnectionsFile {
    /// The file's path.
    pub fn path(&self) -> &Path {
        match self {
            ConnectionsFile::Csv { path, .. } | ConnectionsFile::Feather(path) => path,
        }
    }
}

/// The three tables one build reads.
#[derive(Debug, Clone, PartialEq)]
pub struct InputFiles {
    /// `classification.csv.gz`.
    pub classification: PathBuf,
    /// `neurons.csv.gz`.
    pub neurons: PathBuf,
    /// The connections table.
    pub connections: ConnectionsFile,
}

/// File names as FlyWire publishes them.
pub mod names {
    /// Codex classification table.
    pub const CLASSIFICATION: &str = "classification.csv.gz";
    /// Codex neuron table (transmitter predictions).
    pub const NEURONS: &str = "neurons.csv.gz";
    /// Codex connections, pairs with >= 5 synapses.
    pub const CONNECTIONS: &str = "connections.csv.gz";
    /// Codex connections, all pairs.
    pub const CONNECTIONS_ALL: &str = "connections_no_threshold.csv.gz";
    /// Zenodo connections (Feather v2).
    pub const FEATHER: &str = "proofread_connections_783.feather";
}

impl InputFiles {
    /// Finds the tables in `dir`. `edges` picks the connections table: `feather`,
    /// `csv` (`connections_no_threshold.csv.gz`), `csv_thresholded` (`connections.csv.gz`), or
    /// `auto` (the first of those three that exists).
    pub fn locate(dir: &Path, edges: &str) -> Result<InputFiles> {
        let need = |name: &str| -> Result<PathBuf> {
            let p = dir.join(name);
            if !p.is_file() {
                bail!("{} is missing (expected the FlyWire v783 file `{name}` there)", p.display());
            }
            Ok(p)
        };
        let feather = || Ok(ConnectionsFile::Feather(need(names::FEATHER)?));
        let csv = || Ok(ConnectionsFile::Csv { path: need(names::CONNECTIONS_ALL)?, prethresholded: false });
        let csv5 = || Ok(ConnectionsFile::Csv { path: need(names::CONNECTIONS)?, prethresholded: true });
        let connections: Result<ConnectionsFile> = match edges {
            "feather" => feather(),
            "csv" => csv(),
            "csv_thresholded" => csv5(),
            "auto" => feather().or_else(|_| csv()).or_else(|_| csv5()).map_err(|_| {
                anyhow::anyhow!(
                    "{}: no connections table ({}, {} or {})",
                    dir.display(),
                    names::FEATHER,
                    names::CONNECTIONS_ALL,
                    names::CONNECTIONS
                )
            }),
            other => bail!("edges = {other:?}: expected auto, feather, csv or csv_thresholded"),
        };
        Ok(InputFiles { classification: need(names::CLASSIFICATION)?, neurons: need(names::NEURONS)?, connections: connections? })
    }
}

/// The node table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Nodes {
    /// FlyWire root id per node.
    pub root_id: Vec<i64>,
    /// Flow (after `unlabelled_flow` is applied, never `Unlabelled` unless kept as such).
    pub flow: Vec<Flow>,
    /// `super_class` as in the input.
    pub super_class: Vec<String>,
    /// `class` as in the input.
    pub class: Vec<String>,
    /// `side` as in the input.
    pub side: Vec<String>,
    /// Canonical transmitter label ([`crate::sign::TRANSMITTERS`]).
    pub transmitter: Vec<&'static str>,
    /// +1 / -1 / 0 from the sign rule.
    pub sign: Vec<i8>,
}

impl Nodes {
    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.root_id.len()
    }
    /// No nodes.
    pub fn is_empty(&self) -> bool {
        self.root_id.is_empty()
    }
}

/// The edge table, sorted by (post, pre) — the CSR order of `W`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Edges {
    /// Postsynaptic node index (row of `W`).
    pub post: Vec<u32>,
    /// Presynaptic node index (column of `W`).
    pub pre: Vec<u32>,
    /// `N_exc`: synapses counted as excitatory.
    pub syn_exc: Vec<u32>,
    /// `N_inh`: synapses counted as inhibitory.
    pub syn_inh: Vec<u32>,
    /// All synapses of the pair (any transmitter).
    pub syn_total: Vec<u32>,
    /// `N_exc - N_inh`, before scaling.
    pub signed: Vec<i32>,
    /// The entry of `W` after scaling.
    pub weight: Vec<f32>,
}

impl Edges {
    /// Number of edges.
    pub fn len(&self) -> usize {
        self.post.len()
    }
    /// No edges.
    pub fn is_empty(&self) -> bool {
        self.post.is_empty()
    }
}

/// Synapses and pairs between super_classes (the paper's Figure 2a data).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SuperclassMatrix {
    /// Labels, in [`SUPER_CLASS_ORDER`] then sorted; an empty label is `(none)`.
    pub labels: Vec<String>,
    /// `[pre * k + post]`: connected pairs in the input, no threshold.
    pub pairs_all: Vec<u64>,
    /// Synapses in the input, no threshold.
    pub synapses_all: Vec<u64>,
    /// Edges of the graph (after threshold and node policies).
    pub edges: Vec<u64>,
    /// Synapses on graph edges.
    pub synapses: Vec<u64>,
    /// Excitatory synapses on graph edges.
    pub synapses_exc: Vec<u64>,
    /// Inhibitory synapses on graph edges.
    pub synapses_inh: Vec<u64>,
}

/// Counts of what the build read, merged and left out.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct BuildReport {
    /// Connection rows read.
    pub rows_read: u64,
    /// Rows with zero synapses (ignored).
    pub rows_zero: u64,
    /// Autapse rows (dropped).
    pub self_loop_rows: u64,
    /// Synapses in autapse rows.
    pub self_loop_synapses: u64,
    /// Distinct connected (pre, post) pairs, no threshold.
    pub pairs_all: u64,
    /// Synapses over all pairs, no threshold.
    pub synapses_all: u64,
    /// Pairs below the threshold.
    pub pairs_below_threshold: u64,
    /// Synapses on pairs below the threshold.
    pub synapses_below_threshold: u64,
    /// Whether the connections table was already thresholded at 5 by FlyWire.
    pub input_prethresholded: bool,
    /// Zero-weight edges removed (`zero_weight_edges: drop`).
    pub zero_weight_edges_dropped: u64,
    /// Neurons with no flow label in the input.
    pub neurons_unlabelled_flow: u64,
    /// Neurons removed for having no flow label.
    pub neurons_dropped_unlabelled: u64,
    /// Neurons removed for having no edge.
    pub neurons_dropped_isolated: u64,
    /// Edges removed with removed neurons.
    pub edges_dropped_with_neurons: u64,
    /// Neurons with no row in the neuron table.
    pub neurons_missing_in_neuron_table: u64,
    /// What scaling did.
    pub scaling: Option<ScalingReport>,
}

/// A built graph.
#[derive(Debug, Clone)]
pub struct Graph {
    /// Node table.
    pub nodes: Nodes,
    /// Edge table, (post, pre) order.
    pub edges: Edges,
    /// `W` (rows = post).
    pub w: Csr,
    /// `W^T` (rows = pre).
    pub wt: Csr,
    /// super_class x super_class counts.
    pub superclass: SuperclassMatrix,
    /// Build counts.
    pub report: BuildReport,
}

/// Node labels from the two neuron tables, ordered by root id.
pub fn read_nodes(files: &InputFiles, rule: &SignRule) -> Result<(Nodes, u64), InputError> {
    let mut cls = tables::read_classification(&files.classification)?;
    let nts = tables::read_neurons(&files.neurons)?;
    cls.sort_by_key(|r| r.root_id);
    let ids: Vec<i64> = cls.iter().map(|r| r.root_id).collect();
    let index = RootIndex::new(&ids);
    let mut transmitter = vec!["unknown"; cls.len()];
    let mut have = vec![false; cls.len()];
    for (i, r) in nts.iter().enumerate() {
        let k = index.get(r.root_id).ok_or_else(|| {
            InputError::at(
                &files.neurons,
                Some(i as u64 + 1),
                Some("root_id"),
                format!("neuron {} is not in the classification table", r.root_id),
            )
        })? as usize;
        transmitter[k] = canonical_transmitter(&r.nt_type);
        have[k] = true;
    }
    let missing = have.iter().filter(|h| !**h).count() as u64;
    let nodes = Nodes {
        root_id: ids,
        flow: cls.iter().map(|r| r.flow).collect(),
        super_class: cls.iter().map(|r| r.super_class.clone()).collect(),
        class: cls.iter().map(|r| r.class.clone()).collect(),
        side: cls.iter().map(|r| r.side.clone()).collect(),
        sign: transmitter.iter().map(|t| rule.sign(t)).collect(),
        transmitter,
    };
    Ok((nodes, missing))
}

/// Reads the connection rows of `files` for the neurons of `nodes`.
pub fn read_rows(files: &InputFiles, nodes: &Nodes) -> Result<ConnectionRows, InputError> {
    let index = RootIndex::new(&nodes.root_id);
    match &files.connections {
        ConnectionsFile::Csv { path, .. } => tables::read_connections_csv(path, &index),
        ConnectionsFile::Feather(path) => tables::read_connections_feather(path, &index),
    }
}

/// Reads, validates and builds; nothing is written.
pub fn build_from_files(files: &InputFiles, p: &BuildParams) -> Result<Graph> {
    p.sign.validate()?;
    if let ConnectionsFile::Csv { prethresholded: true, path } = &files.connections {
        if p.threshold < 5 {
            bail!(
                "threshold {} is below 5, but {} holds only pairs with >= 5 synapses: use {} or the Feather file",
                p.threshold,
                path.display(),
                names::CONNECTIONS_ALL
            );
        }
    }
    let (nodes, missing) = read_nodes(files, &p.sign)?;
    let rows = read_rows(files, &nodes)?;
    let mut g = build(nodes, rows, p)?;
    g.report.neurons_missing_in_neuron_table = missing;
    g.report.input_prethresholded = matches!(files.connections, ConnectionsFile::Csv { prethresholded: true, .. });
    Ok(g)
}

fn label_order(labels: &[String]) -> Vec<String> {
    let mut extra: Vec<String> = labels
        .iter()
        .map(|s| if s.is_empty() { "(none)".to_string() } else { s.clone() })
        .filter(|s| !SUPER_CLASS_ORDER.contains(&s.as_str()))
        .collect();
    extra.sort();
    extra.dedup();
    let present: std::collections::BTreeSet<&str> = labels.iter().map(|s| s.as_str()).collect();
    let mut out: Vec<String> =
        SUPER_CLASS_ORDER.iter().filter(|s| present.contains(**s)).map(|s| s.to_string()).collect();
    out.extend(extra);
    out
}

fn label_index(nodes: &Nodes) -> (Vec<String>, Vec<u16>) {
    let labels = label_order(&nodes.super_class);
    let idx = nodes
        .super_class
        .iter()
        .map(|s| {
            let s = if s.is_empty() { "(none)" } else { s.as_str() };
            labels.iter().position(|l| l == s).unwrap() as u16
        })
        .collect();
    (labels, idx)
}

/// Aggregates `rows` over neuropils, thresholds, signs, applies the node policies and scaling.
pub fn build(mut nodes: Nodes, mut rows: ConnectionRows, p: &BuildParams) -> Result<Graph> {
    let n = nodes.len();
    let mut report = BuildReport {
        rows_read: rows.rows_read,
        rows_zero: rows.rows_zero,
        self_loop_rows: rows.self_loop_rows,
        self_loop_synapses: rows.self_loop_synapses,
        ..Default::default()
    };
    report.neurons_unlabelled_flow = nodes.flow.iter().filter(|f| **f == Flow::Unlabelled).count() as u64;
    if report.neurons_unlabelled_flow > 0 && p.unlabelled_flow == UnlabelledFlow::Error {
        let i = nodes.flow.iter().position(|f| *f == Flow::Unlabelled).unwrap();
        bail!(
            "{} neurons have no flow label (first: root id {}); set unlabelled_flow to intrinsic or drop",
            report.neurons_unlabelled_flow,
            nodes.root_id[i]
        );
    }
    let (labels, sc) = label_index(&nodes);
    let k = labels.len();
    let mut sm = SuperclassMatrix {
        labels,
        pairs_all: vec![0; k * k],
        synapses_all: vec![0; k * k],
        edges: vec![0; k * k],
        synapses: vec![0; k * k],
        synapses_exc: vec![0; k * k],
        synapses_inh: vec![0; k * k],
    };

    // Aggregate: sort by (post, pre), sum runs.
    rows.rows.sort_unstable_by_key(|r| r.0);
    let mut e = Edges::default();
    let mut i = 0;
    let rr = &rows.rows;
    while i < rr.len() {
        let key = rr[i].0;
        let mut total: u64 = 0;
        while i < rr.len() && rr[i].0 == key {
            total += rr[i].1 as u64;
            i += 1;
        }
        let (post, pre) = ((key >> 32) as u32, key as u32);
        let cell = sc[pre as usize] as usize * k + sc[post as usize] as usize;
        sm.pairs_all[cell] += 1;
        sm.synapses_all[cell] += total;
        report.pairs_all += 1;
        report.synapses_all += total;
        if total < p.threshold as u64 {
            report.pairs_below_threshold += 1;
            report.synapses_below_threshold += total;
            continue;
        }
        let total = u32::try_from(total).context("synapse count of one pair exceeds u32")?;
        let s = nodes.sign[pre as usize];
        if s == 0 && p.zero_weight_edges == Policy::Drop {
            report.zero_weight_edges_dropped += 1;
            continue;
        }
        e.post.push(post);
        e.pre.push(pre);
        e.syn_total.push(total);
        e.syn_exc.push(if s > 0 { total } else { 0 });
        e.syn_inh.push(if s < 0 { total } else { 0 });
        e.signed.push(s as i32 * total as i32);
    }
    drop(rows);

    // Node policies.
    let mut keep = vec![true; n];
    if p.unlabelled_flow == UnlabelledFlow::Drop {
        for (k, f) in keep.iter_mut().zip(&nodes.flow) {
            if *f == Flow::Unlabelled {
                *k = false;
                report.neurons_dropped_unlabelled += 1;
            }
        }
    } else {
        for f in nodes.flow.iter_mut() {
            if *f == Flow::Unlabelled {
                *f = Flow::Intrinsic;
            }
        }
    }
    if p.isolated == Policy::Drop {
        let mut deg = vec![0u32; n];
        for j in 0..e.len() {
            if keep[e.post[j] as usize] && keep[e.pre[j] as usize] {
                deg[e.post[j] as usize] += 1;
                deg[e.pre[j] as usize] += 1;
            }
        }
        for v in 0..n {
            if keep[v] && deg[v] == 0 {
                keep[v] = false;
                report.neurons_dropped_isolated += 1;
            }
        }
    }
    if keep.iter().any(|k| !k) {
        let before = e.len();
        (nodes, e) = retain(nodes, e, &keep);
        report.edges_dropped_with_neurons = (before - e.len()) as u64;
    }
    let n = nodes.len();
    let (_, sc) = label_index(&nodes);
    let sc_old_labels = sm.labels.clone();
    let labels_now = label_order(&nodes.super_class);
    // Map current label indices into the matrix's label indices.
    let map: Vec<usize> = labels_now.iter().map(|l| sc_old_labels.iter().position(|o| o == l).unwrap()).collect();
    for j in 0..e.len() {
        let cell = map[sc[e.pre[j] as usize] as usize] * k + map[sc[e.post[j] as usize] as usize];
        sm.edges[cell] += 1;
        sm.synapses[cell] += e.syn_total[j] as u64;
        sm.synapses_exc[cell] += e.syn_exc[j] as u64;
        sm.synapses_inh[cell] += e.syn_inh[j] as u64;
    }

    // W, scaling, W^T.
    let raw: Vec<f32> = e.signed.iter().map(|&s| s as f32).collect();
    let mut w = Csr::from_sorted(n, n, &e.post, &e.pre, &raw);
    let mut input_total = vec![0u64; n];
    for j in 0..e.len() {
        input_total[e.post[j] as usize] += e.syn_total[j] as u64;
    }
    report.scaling = Some(scaling::apply(&mut w, &input_total, &p.scaling));
    e.weight = w.values.clone();
    let wt = w.transpose();
    Ok(Graph { nodes, edges: e, w, wt, superclass: sm, report })
}

/// Keeps the nodes with `keep[i]` and the edges between them, renumbering in order.
fn retain(nodes: Nodes, e: Edges, keep: &[bool]) -> (Nodes, Edges) {
    let mut new_index = vec![u32::MAX; keep.len()];
    let mut next = 0u32;
    for (i, &k) in keep.iter().enumerate() {
        if k {
            new_index[i] = next;
            next += 1;
        }
    }
    let pick = |v: &Vec<String>| v.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| x.clone()).collect::<Vec<_>>();
    let n2 = Nodes {
        root_id: nodes.root_id.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect(),
        flow: nodes.flow.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect(),
        super_class: pick(&nodes.super_class),
        class: pick(&nodes.class),
        side: pick(&nodes.side),
        transmitter: nodes.transmitter.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect(),
        sign: nodes.sign.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect(),
    };
    let mut e2 = Edges::default();
    for j in 0..e.len() {
        let (a, b) = (new_index[e.post[j] as usize], new_index[e.pre[j] as usize]);
        if a != u32::MAX && b != u32::MAX {
            e2.post.push(a);
            e2.pre.push(b);
            e2.syn_exc.push(e.syn_exc[j]);
            e2.syn_inh.push(e.syn_inh[j]);
            e2.syn_total.push(e.syn_total[j]);
            e2.signed.push(e.signed[j]);
        }
    }
    (n2, e2)
}
