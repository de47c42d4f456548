//! A synthetic stand-in for FlyWire v783, written in exactly the FlyWire file formats so the
//! same readers take it. Deterministic by seed; any size from a few hundred neurons to the full
//! 139,255.
//!
//! What it imitates (v783 numbers from `shared/notes/flywire.md`):
//! - super_class proportions (optic 55.7 %, central 23.3 %, sensory 12.2 %, ...), flow derived
//!   from super_class as in Codex (afferent = sensory + ascending; efferent = descending + motor +
//!   endocrine), the transmitter mix (ACh 65.1 %, Glu 17.8 %, GABA 13.8 %, 5-HT 1.5 %, DA 0.7 %,
//!   OA 0.2 %, none 0.9 %); every class and transmitter gets at least one neuron;
//! - heavy-tailed, correlated in/out degree: each neuron has a log-normal activity `a`
//!   (sigma 0.9) and in/out propensities `a * exp(0.5 Z)`; edges are drawn Chung–Lu style inside
//!   each super_class block pair (correlation of log propensities ~0.76);
//! - block structure: a super_class affinity matrix ([`AFFINITY`]) with optic -> optic,
//!   optic -> visual_projection -> central, sensory -> central, central -> descending -> motor
//!   paths, visual_centrifugal back to optic, and a small floor everywhere else;
//! - synapses per pair: `1 + floor(exp(mu + 0.5 (ln a_u + ln a_v) + 1.36 Z))`, heavy-tailed, with
//!   `mu` set so exactly 17.9 % of pairs have >= 5 synapses (v783: 2.70 M of 15.09 M), mean ~3.6;
//! - reciprocity: a pair inside one super_class gets its reverse with probability
//!   [`RECIPROCAL`];
//! - 1.12 rows per pair (a pair split over neuropils), per-row transmitter probabilities led by
//!   the presynaptic neuron's transmitter.
//!
//! `mean_degree` (distinct partners per neuron, no threshold; v783: 108.4) sets the pair count.

use crate::rng::Rng;
use anyhow::{bail, Context, Result};
use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use flate2::write::GzEncoder;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// super_class counts of v783, in [`crate::build::SUPER_CLASS_ORDER`].
pub const SUPER_CLASS_COUNTS: [(&str, u64); 9] = [
    ("sensory", 16_934),
    ("ascending", 2_362),
    ("optic", 77_505),
    ("central", 32_384),
    ("visual_projection", 8_057),
    ("visual_centrifugal", 524),
    ("descending", 1_303),
    ("motor", 106),
    ("endocrine", 80),
];

/// Codex `nt_type` counts of v783 (`""` = no prediction).
pub const NT_COUNTS: [(&str, u64); 7] =
    [("ACH", 90_692), ("GLUT", 24_854), ("GABA", 19_176), ("SER", 2_113), ("DA", 935), ("OCT", 235), ("", 1_250)];

/// Synapse-weighted block affinity `AFFINITY[pre][post]` between super_classes (same order as
/// [`SUPER_CLASS_COUNTS`]); expected pairs in a block pair are proportional to
/// `affinity * n_pre * n_post`. Our choice, shaped after the FlyWire flow diagram.
pub const AFFINITY: [[f64; 9]; 9] = [
    // sens  asc   optic central vproj vcent desc  motor endo
    [1.0, 0.5, 0.05, 3.0, 0.05, 0.05, 1.5, 0.8, 0.3],  // sensory
    [0.3, 0.5, 0.02, 3.0, 0.02, 0.02, 1.5, 0.8, 0.2],  // ascending
    [0.01, 0.01, 4.0, 0.05, 3.0, 1.0, 0.02, 0.01, 0.01], // optic
    [0.3, 0.3, 0.1, 3.0, 0.3, 1.0, 2.5, 1.2, 1.0],     // central
    [0.02, 0.05, 1.0, 3.0, 1.0, 0.5, 1.0, 0.1, 0.05],  // visual_projection
    [0.01, 0.01, 3.0, 0.5, 0.5, 0.2, 0.05, 0.01, 0.01], // visual_centrifugal
    [0.1, 0.3, 0.02, 0.5, 0.05, 0.05, 1.0, 6.0, 0.2],  // descending
    [0.02, 0.02, 0.01, 0.2, 0.01, 0.01, 0.1, 0.5, 0.05], // motor
    [0.05, 0.05, 0.01, 0.5, 0.01, 0.01, 0.1, 0.1, 0.5], // endocrine
];

/// Probability that a pair inside one super_class also gets its reverse pair (our choice, tuned so
/// the reciprocity of the thresholded graph comes out near v783's ~0.14).
pub const RECIPROCAL: f64 = 0.45;

/// Fraction of pairs with >= 5 synapses in v783 (2,700,513 / 15,091,983).
pub const FRACTION_AT_5: f64 = 2_700_513.0 / 15_091_983.0;

/// Home neuropils per super_class (`*` = paired, gets `_L` / `_R`).
const NEUROPILS: [&[&str]; 9] = [
    &["AL*", "AMMC*", "SAD", "GNG", "PRW", "LO*", "ME*"],
    &["GNG", "SAD", "WED*", "IPS*", "SPS*", "AMMC*"],
    &["ME*", "LO*", "LOP*", "LA*", "AME*"],
    &["SMP*", "SLP*", "SIP*", "CRE*", "LAL*", "AVLP*", "PVLP*", "PLP*", "WED*", "IB", "ICL*", "SCL*", "VES*", "MB_CA*", "MB_ML*", "MB_VL*", "LH*", "FB", "EB", "PB", "NO", "GNG", "SPS*", "IPS*"],
    &["PLP*", "PVLP*", "AOTU*", "LO*", "SPS*"],
    &["ME*", "LO*", "LOP*", "PLP*"],
    &["GNG", "SPS*", "IPS*", "VES*", "LAL*", "CAN*"],
    &["GNG", "PRW", "SAD"],
    &["PRW", "FLA*", "SMP*"],
];

const CLASSES: [&[&str]; 9] = [
    &["olfactory", "mechanosensory", "gustatory", "visual", "thermosensory", "hygrosensory"],
    &[""],
    &[""],
    &["", "", "Kenyon_Cell", "ALPN", "ALLN", "CX", "LHLN"],
    &[""],
    &[""],
    &[""],
    &[""],
    &[""],
];

/// Which files to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// The Codex CSV.gz tables (`connections.csv.gz`, `connections_no_threshold.csv.gz`).
    Csv,
    /// The Zenodo Feather file.
    Feather,
}

/// Feather record-batch compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatherCompression {
    /// Uncompressed.
    None,
    /// LZ4 frame (pyarrow's default for Feather v2).
    Lz4,
    /// ZSTD.
    Zstd,
}

/// Generator settings (the `synthetic` stage's parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticParams {
    /// Number of neurons (v783: 139,255).
    pub neurons: usize,
    /// Distinct connected partners per neuron, no threshold (v783: 108.4).
    pub mean_degree: f64,
    /// Seed.
    pub seed: u64,
    /// Connection files to write (the neuron tables are always written).
    pub formats: Vec<Format>,
    /// Compression of the Feather file.
    pub feather_compression: FeatherCompression,
}

impl Default for SyntheticParams {
    fn default() -> Self {
        SyntheticParams {
            neurons: 139_255,
            mean_degree: 15_091_983.0 / 139_255.0,
            seed: 0,
            formats: vec![Format::Csv, Format::Feather],
            feather_compression: FeatherCompression::Lz4,
        }
    }
}

/// One synthetic neuron.
#[derive(Debug, Clone, PartialEq)]
pub struct Neuron {
    /// Root id (18 digits, like FlyWire's).
    pub root_id: i64,
    /// Index into [`SUPER_CLASS_COUNTS`].
    pub super_class: usize,
    /// Index into [`NT_COUNTS`].
    pub nt: usize,
    /// `left`, `right` or `center`.
    pub side: &'static str,
    /// `class` column.
    pub class: &'static str,
    /// Home neuropil.
    pub neuropil: String,
    /// Log activity.
    pub log_a: f64,
}

/// A generated network: neurons ordered by root id, pairs sorted by (pre, post).
#[derive(Debug, Clone)]
pub struct Network {
    /// Neurons.
    pub neurons: Vec<Neuron>,
    /// `(pre, post)` neuron indices.
    pub pairs: Vec<(u32, u32)>,
    /// Synapses per pair (>= 1).
    pub counts: Vec<u32>,
}

/// Splits `n` into parts proportional to `weights` (largest remainder); parts below `min` are
/// raised to it, taking from the largest part (when `n` allows).
pub fn apportion(n: u64, weights: &[u64], min: u64) -> Vec<u64> {
    let total: u64 = weights.iter().sum();
    let exact: Vec<f64> = weights.iter().map(|&w| n as f64 * w as f64 / total as f64).collect();
    let mut out: Vec<u64> = exact.iter().map(|x| x.floor() as u64).collect();
    let mut left = n - out.iter().sum::<u64>();
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())).then(a.cmp(&b)));
    for &i in order.iter().cycle() {
        if left == 0 {
            break;
        }
        out[i] += 1;
        left -= 1;
    }
    if n >= min * weights.len() as u64 {
        for i in 0..out.len() {
            while out[i] < min {
                let big = (0..out.len()).max_by_key(|&j| (out[j], std::cmp::Reverse(j))).unwrap();
                out[big] -= 1;
                out[i] += 1;
            }
        }
    }
    out
}

fn flow_of(sc: usize) -> &'static str {
    match SUPER_CLASS_COUNTS[sc].0 {
        "sensory" | "ascending" => "afferent",
        "descending" | "motor" | "endocrine" => "efferent",
        _ => "intrinsic",
    }
}

/// Samples an index with probability proportional to the weights behind `cum` (cumulative sums).
#[inline]
fn pick(cum: &[f64], rng: &mut Rng) -> usize {
    let x = rng.f64() * cum[cum.len() - 1];
    cum.partition_point(|&c| c <= x).min(cum.len() - 1)
}

/// Generates the network (no files).
pub fn generate(p: &SyntheticParams) -> Result<Network> {
    if p.neurons < 20 {
        bail!("synthetic: neurons = {} is too small (at least 20)", p.neurons);
    }
    if p.mean_degree.is_nan() || p.mean_degree <= 0.0 || p.mean_degree >= (p.neurons as f64 - 1.0) * 0.5 {
        bail!("synthetic: mean_degree = {} must be in (0, (neurons - 1) / 2)", p.mean_degree);
    }
    let n = p.neurons;
    let mut rng = Rng::derive(p.seed, 1);
    // Root ids: increasing, distinct, 18 digits.
    let mut root = 720_575_940_600_000_000i64;
    let root_ids: Vec<i64> = (0..n)
        .map(|_| {
            root += 1 + rng.below(40_000) as i64;
            root
        })
        .collect();
    // Labels in shuffled order.
    let sc_counts = apportion(n as u64, &SUPER_CLASS_COUNTS.map(|x| x.1), 1);
    let nt_counts = apportion(n as u64, &NT_COUNTS.map(|x| x.1), 1);
    let mut sc: Vec<usize> = sc_counts.iter().enumerate().flat_map(|(i, &c)| std::iter::repeat_n(i, c as usize)).collect();
    let mut nt: Vec<usize> = nt_counts.iter().enumerate().flat_map(|(i, &c)| std::iter::repeat_n(i, c as usize)).collect();
    rng.shuffle(&mut sc);
    rng.shuffle(&mut nt);
    let mut neurons = Vec::with_capacity(n);
    let mut out_w = vec![0f64; n];
    let mut in_w = vec![0f64; n];
    for i in 0..n {
        let s = sc[i];
        let side = match (SUPER_CLASS_COUNTS[s].0, rng.f64()) {
            ("central", x) if x < 0.1 => "center",
            (_, x) if x < 0.5 => "left",
            _ => "right",
        };
        let list = NEUROPILS[s];
        let np = list[rng.below(list.len() as u64) as usize];
        let neuropil = match np.strip_suffix('*') {
            Some(base) => format!("{base}_{}", if side == "left" { "L" } else { "R" }),
            None => np.to_string(),
        };
        let class = CLASSES[s][rng.below(CLASSES[s].len() as u64) as usize];
        let log_a = 0.9 * rng.normal();
        out_w[i] = (log_a + 0.8 * rng.normal()).exp();
        in_w[i] = (log_a + 0.8 * rng.normal()).exp();
        neurons.push(Neuron { root_id: root_ids[i], super_class: s, nt: nt[i], side, class, neuropil, log_a });
    }
    // Blocks.
    let k = SUPER_CLASS_COUNTS.len();
    let members: Vec<Vec<u32>> = (0..k).map(|s| (0..n as u32).filter(|&i| sc[i as usize] == s).collect()).collect();
    let cum = |w: &[f64], m: &[u32]| {
        let mut acc = 0.0;
        m.iter().map(|&i| {
            acc += w[i as usize];
            acc
        }).collect::<Vec<f64>>()
    };
    let cum_out: Vec<Vec<f64>> = members.iter().map(|m| cum(&out_w, m)).collect();
    let cum_in: Vec<Vec<f64>> = members.iter().map(|m| cum(&in_w, m)).collect();
    let target = (n as f64 * p.mean_degree).round();
    let mut weight = vec![0f64; k * k];
    for a in 0..k {
        for b in 0..k {
            weight[a * k + b] = AFFINITY[a][b] * members[a].len() as f64 * members[b].len() as f64;
        }
    }
    let wsum: f64 = weight.iter().sum();
    let mut keys: Vec<u64> = Vec::with_capacity(target as usize + 1024);
    for a in 0..k {
        for b in 0..k {
            let (na, nb) = (members[a].len() as f64, members[b].len() as f64);
            let cap = 0.25 * na * (nb - if a == b { 1.0 } else { 0.0 });
            let share = target * weight[a * k + b] / wsum / if a == b { 1.0 + RECIPROCAL } else { 1.0 };
            let want = share.min(cap).round() as usize;
            if want == 0 {
                continue;
            }
            let mut brng = Rng::derive(p.seed, 1000 + (a * k + b) as u64);
            let mut block: Vec<u64> = Vec::with_capacity(want);
            for _round in 0..12 {
                let deficit = want - block.len();
                if deficit == 0 {
                    break;
                }
                for _ in 0..deficit + deficit / 8 + 1 {
                    let u = members[a][pick(&cum_out[a], &mut brng)];
                    let v = members[b][pick(&cum_in[b], &mut brng)];
                    if u != v {
                        block.push(((u as u64) << 32) | v as u64);
                    }
                }
                block.sort_unstable();
                block.dedup();
                if block.len() > want {
                    // Drop a deterministic random subset of the excess.
                    brng.shuffle(&mut block);
                    block.truncate(want);
                    block.sort_unstable();
                }
            }
            keys.extend_from_slice(&block);
        }
    }
    // Reciprocal pairs inside a super_class.
    let mut rrng = Rng::derive(p.seed, 4);
    let mut rev = Vec::new();
    for &key in &keys {
        let (u, v) = ((key >> 32) as usize, (key & 0xffff_ffff) as usize);
        if sc[u] == sc[v] && rrng.chance(RECIPROCAL) {
            rev.push(((v as u64) << 32) | u as u64);
        }
    }
    keys.extend(rev);
    keys.sort_unstable();
    keys.dedup();
    // Synapse counts: latent z per pair, mu so that FRACTION_AT_5 of pairs reach 5.
    let mut crng = Rng::derive(p.seed, 2);
    let z: Vec<f32> = keys
        .iter()
        .map(|&key| {
            let (u, v) = ((key >> 32) as usize, (key & 0xffff_ffff) as usize);
            (0.5 * (neurons[u].log_a + neurons[v].log_a) + 1.36 * crng.normal()) as f32
        })
        .collect();
    let mut sorted = z.clone();
    let at = ((1.0 - FRACTION_AT_5) * sorted.len() as f64) as usize;
    let at = at.min(sorted.len().saturating_sub(1));
    let (_, q, _) = sorted.select_nth_unstable_by(at, |a, b| a.total_cmp(b));
    let mu = 4f64.ln() - *q as f64 + 1e-9;
    drop(sorted);
    let counts: Vec<u32> = z.iter().map(|&zi| 1 + ((mu + zi as f64).exp().floor().min(4999.0)) as u32).collect();
    let pairs = keys.iter().map(|&k| ((k >> 32) as u32, k as u32)).collect();
    Ok(Network { neurons, pairs, counts })
}

/// Codex `nt_type` -> position in the Feather probability columns
/// (`gaba_avg ach_avg glut_avg oct_avg ser_avg da_avg`).
fn nt_slot(nt: usize) -> Option<usize> {
    match NT_COUNTS[nt].0 {
        "GABA" => Some(0),
        "ACH" => Some(1),
        "GLUT" => Some(2),
        "OCT" => Some(3),
        "SER" => Some(4),
        "DA" => Some(5),
        _ => None,
    }
}

const SLOT_NAMES: [&str; 6] = ["GABA", "ACH", "GLUT", "OCT", "SER", "DA"];

/// Six transmitter probabilities led by `slot` (or flat-ish when `None`).
fn nt_probs(slot: Option<usize>, rng: &mut Rng) -> [f64; 6] {
    let mut p = [0f64; 6];
    for x in p.iter_mut() {
        *x = rng.f64() + 0.05;
    }
    let rest: f64 = p.iter().sum();
    match slot {
        Some(s) => {
            let main = 0.55 + 0.4 * rng.f64();
            let others = rest - p[s];
            for (i, x) in p.iter_mut().enumerate() {
                *x = if i == s { main } else { *x / others * (1.0 - main) };
            }
        }
        None => p.iter_mut().for_each(|x| *x /= rest),
    }
    p.map(|x| (x * 1e4).round() / 1e4)
}

fn argmax(p: &[f64; 6]) -> usize {
    (0..6).fold(0, |b, i| if p[i] > p[b] { i } else { b })
}

fn gz(path: &Path) -> Result<GzEncoder<std::io::BufWriter<std::fs::File>>> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    Ok(GzEncoder::new(std::io::BufWriter::with_capacity(1 << 20, f), flate2::Compression::fast()))
}

/// Writes the network as the FlyWire files into `dir` (`classification.csv.gz`,
/// `neurons.csv.gz`, and per `formats` the two Codex connection tables and/or
/// `proofread_connections_783.feather`) plus `source.json`; returns `source.json`'s content.
pub fn write(dir: &Path, net: &Network, p: &SyntheticParams) -> Result<Value> {
    use crate::build::names;
    std::fs::create_dir_all(dir)?;
    let mut rng = Rng::derive(p.seed, 3);
    // classification.csv.gz
    let mut w = gz(&dir.join(names::CLASSIFICATION))?;
    writeln!(w, "root_id,flow,super_class,class,sub_class,hemilineage,side,nerve")?;
    for nr in &net.neurons {
        let nerve = match SUPER_CLASS_COUNTS[nr.super_class].0 {
            "sensory" => "AN",
            "motor" => "PhN",
            "descending" => "CV",
            _ => "",
        };
        writeln!(
            w,
            "{},{},{},{},,,{},{}",
            nr.root_id,
            flow_of(nr.super_class),
            SUPER_CLASS_COUNTS[nr.super_class].0,
            nr.class,
            nr.side,
            nerve
        )?;
    }
    w.finish()?.flush()?;
    // neurons.csv.gz
    let mut w = gz(&dir.join(names::NEURONS))?;
    writeln!(w, "root_id,group,nt_type,nt_type_score,da_avg,ser_avg,gaba_avg,glut_avg,ach_avg,oct_avg")?;
    for nr in &net.neurons {
        let slot = nt_slot(nr.nt);
        let pr = nt_probs(slot, &mut rng);
        let score = match slot {
            Some(s) => format!("{:.2}", pr[s]),
            None => String::new(),
        };
        writeln!(
            w,
            "{},{}.{},{},{},{},{},{},{},{},{}",
            nr.root_id, nr.neuropil, nr.root_id % 997, NT_COUNTS[nr.nt].0, score, pr[5], pr[4], pr[0], pr[2], pr[1], pr[3]
        )?;
    }
    w.finish()?.flush()?;

    let csv = p.formats.contains(&Format::Csv);
    let feather = p.formats.contains(&Format::Feather);
    let mut w_all = if csv { Some(gz(&dir.join(names::CONNECTIONS_ALL))?) } else { None };
    let mut w_5 = if csv { Some(gz(&dir.join(names::CONNECTIONS))?) } else { None };
    for w in [w_all.as_mut(), w_5.as_mut()].into_iter().flatten() {
        writeln!(w, "pre_root_id,post_root_id,neuropil,syn_count,nt_type")?;
    }
    let schema = Arc::new(Schema::new(
        [
            Field::new("pre_pt_root_id", DataType::Int64, true),
            Field::new("post_pt_root_id", DataType::Int64, true),
            Field::new("neuropil", DataType::Utf8, true),
            Field::new("syn_count", DataType::Int64, true),
        ]
        .into_iter()
        .chain(["gaba_avg", "ach_avg", "glut_avg", "oct_avg", "ser_avg", "da_avg"].map(|n| Field::new(n, DataType::Float64, true)))
        .collect::<Vec<_>>(),
    ));
    let mut fw = if feather {
        let opts = arrow_ipc::writer::IpcWriteOptions::default().try_with_compression(match p.feather_compression {
            FeatherCompression::None => None,
            FeatherCompression::Lz4 => Some(arrow_ipc::CompressionType::LZ4_FRAME),
            FeatherCompression::Zstd => Some(arrow_ipc::CompressionType::ZSTD),
        })?;
        let f = std::fs::File::create(dir.join(names::FEATHER))?;
        Some(arrow_ipc::writer::FileWriter::try_new_with_options(std::io::BufWriter::with_capacity(1 << 20, f), &schema, opts)?)
    } else {
        None
    };
    const BATCH: usize = 1 << 17;
    let mut b_pre: Vec<i64> = Vec::with_capacity(BATCH);
    let mut b_post: Vec<i64> = Vec::with_capacity(BATCH);
    let mut b_np: Vec<String> = Vec::with_capacity(BATCH);
    let mut b_n: Vec<i64> = Vec::with_capacity(BATCH);
    let mut b_p: [Vec<f64>; 6] = Default::default();
    let flush = |fw: &mut Option<arrow_ipc::writer::FileWriter<_>>,
                 b_pre: &mut Vec<i64>,
                 b_post: &mut Vec<i64>,
                 b_np: &mut Vec<String>,
                 b_n: &mut Vec<i64>,
                 b_p: &mut [Vec<f64>; 6]|
     -> Result<()> {
        if let Some(fw) = fw.as_mut() {
            if !b_pre.is_empty() {
                let mut cols: Vec<ArrayRef> = vec![
                    Arc::new(Int64Array::from(std::mem::take(b_pre))),
                    Arc::new(Int64Array::from(std::mem::take(b_post))),
                    Arc::new(StringArray::from_iter_values(b_np.drain(..))),
                    Arc::new(Int64Array::from(std::mem::take(b_n))),
                ];
                for v in b_p.iter_mut() {
                    cols.push(Arc::new(Float64Array::from(std::mem::take(v))));
                }
                fw.write(&RecordBatch::try_new(schema.clone(), cols)?)?;
            }
        }
        Ok(())
    };
    let mut rows = 0u64;
    let mut line = Vec::with_capacity(128);
    for (j, &(u, v)) in net.pairs.iter().enumerate() {
        let c = net.counts[j];
        let (nu, nv) = (&net.neurons[u as usize], &net.neurons[v as usize]);
        // Split over 1-3 distinct neuropils: the post neuron's home first, then the pre's, then
        // another neuropil of the post neuron's super_class.
        let list = NEUROPILS[nv.super_class];
        let extra = list[rng.below(list.len() as u64) as usize];
        let extra = match extra.strip_suffix('*') {
            Some(base) => format!("{base}_{}", if nv.side == "left" { "L" } else { "R" }),
            None => extra.to_string(),
        };
        let mut names3: Vec<&str> = vec![nv.neuropil.as_str()];
        for cand in [nu.neuropil.as_str(), extra.as_str()] {
            if !names3.contains(&cand) {
                names3.push(cand);
            }
        }
        let mut k = 1;
        while k < names3.len() && (k as u32) < c && rng.chance(0.2) {
            k += 1;
        }
        let mut parts = [c, 0, 0];
        if k > 1 {
            let mut left = c - k as u32;
            parts = [1, 1, if k == 3 { 1 } else { 0 }];
            for x in parts.iter_mut().take(k).skip(1) {
                let t = (left as f64 * rng.f64() * 0.5).round() as u32;
                *x += t;
                left -= t;
            }
            parts[0] += left;
        }
        for (i, &np) in names3.iter().enumerate().take(k) {
            let pr = nt_probs(nt_slot(nu.nt), &mut rng);
            rows += 1;
            if csv {
                line.clear();
                writeln!(line, "{},{},{},{},{}", nu.root_id, nv.root_id, np, parts[i], SLOT_NAMES[argmax(&pr)])?;
                w_all.as_mut().unwrap().write_all(&line)?;
                if c >= 5 {
                    w_5.as_mut().unwrap().write_all(&line)?;
                }
            }
            if feather {
                b_pre.push(nu.root_id);
                b_post.push(nv.root_id);
                b_np.push(np.to_string());
                b_n.push(parts[i] as i64);
                for s in 0..6 {
                    b_p[s].push(pr[s]);
                }
                if b_pre.len() == BATCH {
                    flush(&mut fw, &mut b_pre, &mut b_post, &mut b_np, &mut b_n, &mut b_p)?;
                }
            }
        }
    }
    flush(&mut fw, &mut b_pre, &mut b_post, &mut b_np, &mut b_n, &mut b_p)?;
    if let Some(mut fw) = fw {
        fw.finish()?;
        fw.into_inner()?.flush()?;
    }
    for w in [w_all, w_5].into_iter().flatten() {
        w.finish()?.flush()?;
    }
    let synapses: u64 = net.counts.iter().map(|&c| c as u64).sum();
    let source = json!({
        "data_source": "synthetic",
        "version": "synthetic-v783-like/1",
        "generator": "flypipe-connectome::synthetic",
        "seed": p.seed,
        "neurons": net.neurons.len(),
        "mean_degree": p.mean_degree,
        "pairs": net.pairs.len(),
        "pairs_at_5": net.counts.iter().filter(|&&c| c >= 5).count(),
        "synapses": synapses,
        "rows": rows,
        "formats": p.formats,
        "feather_compression": p.feather_compression,
    });
    crate::output::write_json(&dir.join("source.json"), &source)?;
    Ok(source)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apportion_sums_and_minimum() {
        let c = apportion(300, &SUPER_CLASS_COUNTS.map(|x| x.1), 1);
        assert_eq!(c.iter().sum::<u64>(), 300);
        assert!(c.iter().all(|&x| x >= 1));
        let full = apportion(139_255, &SUPER_CLASS_COUNTS.map(|x| x.1), 1);
        assert_eq!(full, SUPER_CLASS_COUNTS.map(|x| x.1).to_vec(), "exact v783 counts at full size");
        let nt = apportion(139_255, &NT_COUNTS.map(|x| x.1), 1);
        assert_eq!(nt, NT_COUNTS.map(|x| x.1).to_vec());
    }

    #[test]
    fn shape_of_a_small_network() {
        let p = SyntheticParams { neurons: 3000, mean_degree: 40.0, ..Default::default() };
        let net = generate(&p).unwrap();
        let m = net.pairs.len() as f64;
        assert!((m / 3000.0 - 40.0).abs() < 4.0, "mean degree {}", m / 3000.0);
        let at5 = net.counts.iter().filter(|&&c| c >= 5).count() as f64 / m;
        assert!((at5 - FRACTION_AT_5).abs() < 0.005, "{at5}");
        let mean = net.counts.iter().map(|&c| c as f64).sum::<f64>() / m;
        assert!((2.5..5.0).contains(&mean), "mean synapses per pair {mean}");
        assert!(net.pairs.windows(2).all(|w| w[0] < w[1]), "sorted, no duplicates");
        assert!(net.pairs.iter().all(|(a, b)| a != b));
        // Deterministic by seed.
        let again = generate(&p).unwrap();
        assert_eq!(again.pairs, net.pairs);
        assert_eq!(again.counts, net.counts);
        let other = generate(&SyntheticParams { seed: 1, ..p }).unwrap();
        assert_ne!(other.pairs, net.pairs);
    }
}
