//! Writing a graph folder: Parquet tables, CSR safetensors, `stats.json`.
//!
//! | file | content |
//! | --- | --- |
//! | `nodes.parquet` | `index` int32, `root_id` int64, `flow` utf8 (afferent/intrinsic/efferent), `super_class`, `class`, `side`, `transmitter` utf8 (canonical label), `sign` int8 (+1/-1/0) |
//! | `edges.parquet` | `post` int32, `pre` int32, `syn_exc` int32, `syn_inh` int32, `syn_total` int32, `signed_count` int32 (`N_exc - N_inh`), `weight` float32 (entry of the scaled `W`); sorted by (post, pre) |
//! | `w.csr.safetensors` | `W`, rows = post, cols = pre ([`crate::csr`]) |
//! | `wt.csr.safetensors` | `W^T`, rows = pre, cols = post |
//! | `superclass_matrix.parquet` | `pre_super_class`, `post_super_class` utf8, `pairs_all`, `synapses_all` (input, no threshold), `edges`, `synapses`, `synapses_exc`, `synapses_inh` (graph) int64 |
//! | `superclass_matrix.csv` | wide: presynaptic rows x postsynaptic columns, synapses in the input |
//! | `stats.json` | [`crate::stats::graph_stats`] |
//!
//! Control graphs ([`crate::controls`]) write `nodes.parquet` (the same bytes as the
//! connectome's), `edges.parquet` with `post`, `pre` int32 and `weight` float32 (all 1), both
//! safetensors and `stats.json`.

use crate::build::{Graph, Nodes, SuperclassMatrix};
use crate::csr::Csr;
use anyhow::{Context, Result};
use arrow_array::{ArrayRef, Float32Array, Int32Array, Int64Array, Int8Array, RecordBatch, StringArray};
use arrow_schema::{Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// Writes one table as Parquet (ZSTD level 1, row groups of 1 M rows).
pub fn write_parquet(path: &Path, cols: Vec<(&str, ArrayRef)>) -> Result<()> {
    let fields: Vec<Field> = cols.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), false)).collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols.into_iter().map(|(_, a)| a).collect())?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(1)?))
        .set_max_row_group_row_count(Some(1 << 20))
        .build();
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = ArrowWriter::try_new(f, schema, Some(props))?;
    w.write(&batch)?;
    w.close()?;
    Ok(())
}

fn i32s(v: &[u32]) -> ArrayRef {
    Arc::new(Int32Array::from_iter_values(v.iter().map(|&x| x as i32)))
}

fn strs(v: &[String]) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(v.iter()))
}

/// Writes `nodes.parquet`.
pub fn write_nodes(path: &Path, nodes: &Nodes) -> Result<()> {
    let n = nodes.len();
    write_parquet(
        path,
        vec![
            ("index", Arc::new(Int32Array::from_iter_values(0..n as i32)) as ArrayRef),
            ("root_id", Arc::new(Int64Array::from(nodes.root_id.clone()))),
            ("flow", Arc::new(StringArray::from_iter_values(nodes.flow.iter().map(|f| f.as_str())))),
            ("super_class", strs(&nodes.super_class)),
            ("class", strs(&nodes.class)),
            ("side", strs(&nodes.side)),
            ("transmitter", Arc::new(StringArray::from_iter_values(nodes.transmitter.iter()))),
            ("sign", Arc::new(Int8Array::from(nodes.sign.clone()))),
        ],
    )
}

/// Writes `superclass_matrix.parquet` (long form) and `superclass_matrix.csv` (wide).
pub fn write_superclass(dir: &Path, sm: &SuperclassMatrix) -> Result<()> {
    let k = sm.labels.len();
    let (mut pre, mut post) = (Vec::new(), Vec::new());
    for a in 0..k {
        for b in 0..k {
            pre.push(sm.labels[a].clone());
            post.push(sm.labels[b].clone());
        }
    }
    let i64s = |v: &[u64]| Arc::new(Int64Array::from_iter_values(v.iter().map(|&x| x as i64))) as ArrayRef;
    write_parquet(
        &dir.join("superclass_matrix.parquet"),
        vec![
            ("pre_super_class", strs(&pre)),
            ("post_super_class", strs(&post)),
            ("pairs_all", i64s(&sm.pairs_all)),
            ("synapses_all", i64s(&sm.synapses_all)),
            ("edges", i64s(&sm.edges)),
            ("synapses", i64s(&sm.synapses)),
            ("synapses_exc", i64s(&sm.synapses_exc)),
            ("synapses_inh", i64s(&sm.synapses_inh)),
        ],
    )?;
    std::fs::write(dir.join("superclass_matrix.csv"), crate::stats::superclass_csv(sm))?;
    Ok(())
}

/// Writes `w.csr.safetensors` and `wt.csr.safetensors`.
pub fn write_csr_pair(dir: &Path, w: &Csr, wt: &Csr, meta: &BTreeMap<String, String>) -> Result<()> {
    let mut m = meta.clone();
    m.insert("rows".into(), "post".into());
    m.insert("cols".into(), "pre".into());
    w.write_safetensors(&dir.join("w.csr.safetensors"), &m)?;
    m.insert("rows".into(), "pre".into());
    m.insert("cols".into(), "post".into());
    wt.write_safetensors(&dir.join("wt.csr.safetensors"), &m)?;
    Ok(())
}

/// Writes `stats.json` (pretty, trailing newline).
pub fn write_json(path: &Path, v: &Value) -> Result<()> {
    let mut s = serde_json::to_string_pretty(v)?;
    s.push('\n');
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

/// Writes a built graph's whole folder (see the module doc). `stats` is the finished
/// `stats.json`; the safetensors metadata gets its `data_source`.
pub fn write_graph(dir: &Path, g: &Graph, stats: &Value) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    write_nodes(&dir.join("nodes.parquet"), &g.nodes)?;
    let e = &g.edges;
    write_parquet(
        &dir.join("edges.parquet"),
        vec![
            ("post", i32s(&e.post)),
            ("pre", i32s(&e.pre)),
            ("syn_exc", i32s(&e.syn_exc)),
            ("syn_inh", i32s(&e.syn_inh)),
            ("syn_total", i32s(&e.syn_total)),
            ("signed_count", Arc::new(Int32Array::from(e.signed.clone()))),
            ("weight", Arc::new(Float32Array::from(e.weight.clone()))),
        ],
    )?;
    let meta = meta_of(stats, "connectome");
    write_csr_pair(dir, &g.w, &g.wt, &meta)?;
    write_superclass(dir, &g.superclass)?;
    write_json(&dir.join("stats.json"), stats)
}

/// Safetensors metadata: `graph` kind and `data_source`.
pub fn meta_of(stats: &Value, graph: &str) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("graph".into(), graph.into());
    if let Some(s) = stats.get("data_source").and_then(|v| v.as_str()) {
        m.insert("data_source".into(), s.into());
    }
    m
}

/// Writes a unit-weighted control graph folder: `nodes.parquet` copied from `nodes_src`, `edges.parquet`
/// (post, pre, weight), both safetensors, `stats.json`.
pub fn write_control(dir: &Path, nodes_src: &Path, w: &Csr, stats: &Value, graph: &str) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::copy(nodes_src, dir.join("nodes.parquet")).with_context(|| format!("copying {}", nodes_src.display()))?;
    let mut post = Vec::with_capacity(w.nnz());
    for r in 0..w.nrows {
        post.extend(std::iter::repeat_n(r as i32, (w.indptr[r + 1] - w.indptr[r]) as usize));
    }
    write_parquet(
        &dir.join("edges.parquet"),
        vec![
            ("post", Arc::new(Int32Array::from(post)) as ArrayRef),
            ("pre", Arc::new(Int32Array::from(w.indices.clone()))),
            ("weight", Arc::new(Float32Array::from(w.values.clone()))),
        ],
    )?;
    write_csr_pair(dir, w, &w.transpose(), &meta_of(stats, graph))?;
    write_json(&dir.join("stats.json"), stats)
}

/// Reads `nodes.parquet` back (used by the controls stage and tests).
pub fn read_nodes(path: &Path) -> Result<Nodes> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Int64Type, Int8Type};
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)?.build()?;
    let mut n = Nodes::default();
    for b in reader {
        let b = b?;
        let col = |name: &str| b.column_by_name(name).with_context(|| format!("{}: no column {name}", path.display()));
        n.root_id.extend(col("root_id")?.as_primitive::<Int64Type>().values().iter());
        for s in col("flow")?.as_string::<i32>().iter() {
            n.flow.push(crate::tables::Flow::parse(s.unwrap_or("")).context("bad flow")?);
        }
        n.super_class.extend(col("super_class")?.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string()));
        n.class.extend(col("class")?.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string()));
        n.side.extend(col("side")?.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string()));
        for s in col("transmitter")?.as_string::<i32>().iter() {
            n.transmitter.push(crate::sign::canonical_transmitter(s.unwrap_or("")));
        }
        n.sign.extend(col("sign")?.as_primitive::<Int8Type>().values().iter());
    }
    Ok(n)
}
