//! Stage `layout`: a ForceAtlas2 layout of the connectome (Figure 2b's positions).
//!
//! Input: the `connectome` stage's folder: `nodes.parquet` (`index` int32), `edges.parquet`
//! (`post`, `pre`, `syn_total` int32) and `stats.json` (`data_source`). The layout keeps the
//! (pre, post) pairs with more than `min_synapses` synapses, ignores their direction ((i, j)
//! and (j, i) become one edge weighing their summed `syn_total`) and places every neuron, those
//! without a kept connection too (gravity holds them), with [`flypipe_layout`] on the current
//! rayon pool; the result does not depend on its size.
//!
//! Outputs: `layout.parquet` (`index` int32, `x`, `y` float32, `degree` int32: distinct
//! partners in the kept graph; ZSTD) and `layout.json` (the parameters, counts, iterations,
//! final global speed, data source; the same bytes on every run, the timings go to the metrics).

#![deny(missing_docs)]

use anyhow::{bail, Context, Result};
use arrow_array::cast::AsArray;
use arrow_array::types::Int32Type;
use arrow_array::{Array, ArrayRef, Float32Array, Int32Array, RecordBatch};
use flypipe_layout::{layout, ForceAtlas2Params, Graph};
use flypipe_stage::{read_json, write_json};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::{ArrowWriter, ProjectionMask};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// The stage's parameters (`pipeline.yaml`, stage `layout`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutParams {
    /// Keep the pairs with more than this many synapses (`syn_total > min_synapses`); the
    /// paper's Figure 2b: "more than 25 synapses".
    pub min_synapses: u32,
    /// The layout's settings.
    pub forceatlas2: ForceAtlas2Params,
}

impl Default for LayoutParams {
    /// The paper's threshold (25) and [`ForceAtlas2Params::default`].
    fn default() -> Self {
        LayoutParams { min_synapses: 25, forceatlas2: ForceAtlas2Params::default() }
    }
}

/// Reads int32 columns `names` of a Parquet file, in that order. Errors name the file and the
/// column: absent, another type, or holding nulls.
pub fn read_int32_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<i32>>> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(f).with_context(|| format!("{}: not Parquet", path.display()))?;
    let present: Vec<String> = builder.schema().fields().iter().map(|f| f.name().clone()).collect();
    if let Some(missing) = names.iter().find(|n| !present.iter().any(|p| p == *n)) {
        bail!("{}: no column `{missing}` (columns: {})", path.display(), present.join(", "));
    }
    let mask = ProjectionMask::columns(builder.parquet_schema(), names.iter().copied());
    let reader = builder.with_projection(mask).build().with_context(|| format!("reading {}", path.display()))?;
    let mut out = vec![Vec::new(); names.len()];
    for batch in reader {
        let batch = batch.with_context(|| format!("reading {}", path.display()))?;
        for (name, values) in names.iter().zip(&mut out) {
            let col = batch.column_by_name(name).with_context(|| format!("{}: no column `{name}`", path.display()))?;
            let Some(ints) = col.as_primitive_opt::<Int32Type>() else {
                bail!("{}: column `{name}` is {}, expected Int32", path.display(), col.data_type());
            };
            if ints.null_count() > 0 {
                bail!("{}: column `{name}` has {} nulls", path.display(), ints.null_count());
            }
            values.extend_from_slice(ints.values());
        }
    }
    Ok(out)
}

/// The number of neurons in `nodes.parquet`, whose `index` column must hold each of `0..n`
/// once.
pub fn read_node_count(path: &Path) -> Result<usize> {
    let [index]: [Vec<i32>; 1] = read_int32_columns(path, &["index"])?.try_into().expect("one column asked for");
    let n = index.len();
    let mut seen = vec![false; n];
    for (row, &i) in index.iter().enumerate() {
        match usize::try_from(i).ok().filter(|&i| i < n) {
            Some(i) if !seen[i] => seen[i] = true,
            Some(_) => bail!("{}: column `index` row {row}: {i} appears twice", path.display()),
            None => bail!("{}: column `index` row {row}: {i} outside 0..{n}", path.display()),
        }
    }
    Ok(n)
}

/// The kept graph of `edges.parquet`: pairs with `syn_total > min_synapses`, undirected, weighted
/// by summed `syn_total`, over neurons `0..n`. Also returns how many (pre, post) rows passed the
/// threshold (self-loops among them, which the graph drops).
pub fn read_graph(path: &Path, n: usize, min_synapses: u32) -> Result<(Graph, usize)> {
    let [post, pre, syn]: [Vec<i32>; 3] =
        read_int32_columns(path, &["post", "pre", "syn_total"])?.try_into().expect("three columns asked for");
    let mut kept = Vec::new();
    for row in 0..syn.len() {
        if i64::from(syn[row]) <= i64::from(min_synapses) {
            continue;
        }
        let node = |name: &str, v: i32| match u32::try_from(v).ok().filter(|&v| (v as usize) < n) {
            Some(v) => Ok(v),
            None => {
                bail!("{}: column `{name}` row {row}: {v} outside the {n} neurons of nodes.parquet", path.display())
            }
        };
        kept.push((node("pre", pre[row])?, node("post", post[row])?, f64::from(syn[row])));
    }
    let rows = kept.len();
    let graph = Graph::from_edges(n, kept).with_context(|| format!("{}: the kept edges", path.display()))?;
    Ok((graph, rows))
}

/// Writes `layout.parquet`: `index` (0..n), `x`, `y` (float32) and `degree` in the kept graph.
pub fn write_layout(path: &Path, positions: &[[f64; 2]], graph: &Graph) -> Result<()> {
    let n = positions.len();
    let cols: Vec<(&str, ArrayRef, bool)> = vec![
        ("index", Arc::new(Int32Array::from_iter_values(0..n as i32)), false),
        ("x", Arc::new(Float32Array::from_iter_values(positions.iter().map(|p| p[0] as f32))), false),
        ("y", Arc::new(Float32Array::from_iter_values(positions.iter().map(|p| p[1] as f32))), false),
        ("degree", Arc::new(Int32Array::from_iter_values((0..n).map(|i| graph.degree(i) as i32))), false),
    ];
    let batch = RecordBatch::try_from_iter_with_nullable(cols)?;
    let props = WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::try_new(1)?)).build();
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = ArrowWriter::try_new(f, batch.schema(), Some(props))?;
    w.write(&batch).with_context(|| format!("writing {}", path.display()))?;
    w.close().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The stage: reads the connectome folder `input`, lays it out on the current rayon pool
/// (progress on stderr every ~10% of the iterations), writes `layout.parquet` and `layout.json`
/// into `out` and returns the metrics record.
pub fn layout_stage(input: &Path, out: &Path, params: &LayoutParams) -> Result<Value> {
    let stats_path = input.join("stats.json");
    let stats = read_json(&stats_path)?;
    let data_source = stats["data_source"]
        .as_str()
        .with_context(|| format!("{}: no `data_source` string", stats_path.display()))?
        .to_string();
    let n = read_node_count(&input.join("nodes.parquet"))?;
    let (graph, rows_kept) = read_graph(&input.join("edges.parquet"), n, params.min_synapses)?;
    let isolated = (0..n).filter(|&i| graph.degree(i) == 0).count();
    eprintln!(
        "layout: {n} neurons, {rows_kept} pairs with more than {} synapses -> {} undirected edges ({isolated} neurons without one); {} threads",
        params.min_synapses,
        graph.edge_count(),
        rayon::current_num_threads()
    );

    let fa2 = &params.forceatlas2;
    let report_every = (fa2.iterations / 10).max(1);
    let start = Instant::now();
    let result = layout(&graph, fa2, |done, total| {
        if done % report_every == 0 || done == total {
            eprintln!("layout: iteration {done}/{total}, {:.1} s", start.elapsed().as_secs_f64());
        }
    })?;
    let wall = start.elapsed().as_secs_f64();
    let per_iteration = if result.iterations > 0 { wall / result.iterations as f64 } else { 0.0 };

    write_layout(&out.join("layout.parquet"), &result.positions, &graph)?;
    let summary = json!({
        "data_source": data_source,
        "nodes": n,
        "pairs_kept": rows_kept,
        "edges": graph.edge_count(),
        "isolated_nodes": isolated,
        "iterations": result.iterations,
        "final_global_speed": result.global_speed,
    });
    let mut record = summary.clone();
    record["params"] = serde_json::to_value(params)?;
    write_json(&out.join("layout.json"), &record)?;
    let mut metrics = summary;
    // Timings go to the metrics only: layout.json is the same on every run.
    metrics["wall_seconds"] = wall.into();
    metrics["seconds_per_iteration"] = per_iteration.into();
    metrics["threads"] = rayon::current_num_threads().into();
    Ok(metrics)
}
