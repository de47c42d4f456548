//! The stage over a small connectome folder written here: outputs, determinism, errors.

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int32Type};
use arrow_array::{ArrayRef, Int32Array, Int64Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use serde_json::json;
use stage_layout::{layout_stage, LayoutParams};
use std::path::Path;
use std::sync::Arc;

fn write_parquet(path: &Path, cols: Vec<(&str, ArrayRef)>) {
    let batch = RecordBatch::try_from_iter(cols).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(path).unwrap(), batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

fn ints(v: &[i32]) -> ArrayRef {
    Arc::new(Int32Array::from(v.to_vec()))
}

/// Six neurons (stored in shuffled index order); pairs (post, pre, syn_total): 0 <-> 1 both ways
/// above the threshold, 1 -> 2 above, 2 -> 3 at it (dropped), 4 -> 4 a self-loop; 5 unconnected.
fn connectome(dir: &Path) {
    write_parquet(
        &dir.join("nodes.parquet"),
        vec![
            ("index", ints(&[3, 0, 1, 2, 5, 4])),
            ("root_id", Arc::new(Int64Array::from(vec![13, 10, 11, 12, 15, 14]))),
        ],
    );
    write_parquet(
        &dir.join("edges.parquet"),
        vec![
            ("post", ints(&[0, 1, 2, 3, 4])),
            ("pre", ints(&[1, 0, 1, 2, 4])),
            ("syn_total", ints(&[30, 40, 26, 25, 100])),
            ("weight", Arc::new(arrow_array::Float32Array::from(vec![1.0; 5]))),
        ],
    );
    std::fs::write(dir.join("stats.json"), json!({"data_source": "synthetic", "edges": 5}).to_string()).unwrap();
}

fn params() -> LayoutParams {
    let mut p = LayoutParams::default();
    p.forceatlas2.iterations = 50;
    p
}

fn read_layout(path: &Path) -> (Vec<i32>, Vec<f32>, Vec<f32>, Vec<i32>) {
    let reader = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(path).unwrap()).unwrap().build().unwrap();
    let (mut index, mut x, mut y, mut degree) = (vec![], vec![], vec![], vec![]);
    for b in reader {
        let b = b.unwrap();
        index.extend(b.column_by_name("index").unwrap().as_primitive::<Int32Type>().values().iter());
        x.extend(b.column_by_name("x").unwrap().as_primitive::<Float32Type>().values().iter());
        y.extend(b.column_by_name("y").unwrap().as_primitive::<Float32Type>().values().iter());
        degree.extend(b.column_by_name("degree").unwrap().as_primitive::<Int32Type>().values().iter());
    }
    (index, x, y, degree)
}

#[test]
fn lays_out_every_neuron_over_the_kept_undirected_graph() {
    let input = tempfile::tempdir().unwrap();
    connectome(input.path());
    let out = tempfile::tempdir().unwrap();
    let metrics = layout_stage(input.path(), out.path(), &params()).unwrap();

    let (index, x, y, degree) = read_layout(&out.path().join("layout.parquet"));
    assert_eq!(index, [0, 1, 2, 3, 4, 5]);
    assert_eq!(degree, [1, 2, 1, 0, 0, 0], "0-1 merged, 1-2 kept, 2-3 at the threshold dropped, the self-loop dropped");
    assert!(x.iter().chain(&y).all(|v| v.is_finite()));

    let record = flypipe_stage::read_json(&out.path().join("layout.json")).unwrap();
    assert_eq!(record["data_source"], "synthetic");
    assert_eq!(record["nodes"], 6);
    assert_eq!(record["pairs_kept"], 4, "rows above the threshold, the self-loop among them");
    assert_eq!(record["edges"], 2);
    assert_eq!(record["isolated_nodes"], 3);
    assert_eq!(record["iterations"], 50);
    assert!(record["final_global_speed"].as_f64().unwrap() > 0.0);
    assert!(record.get("seconds_per_iteration").is_none(), "timings would make layout.json differ between runs");
    assert_eq!(record["params"], serde_json::to_value(params()).unwrap());
    assert_eq!(metrics["data_source"], "synthetic");
    assert_eq!(metrics["edges"], 2);
}

#[test]
fn same_bytes_on_one_and_two_threads() {
    let input = tempfile::tempdir().unwrap();
    connectome(input.path());
    let bytes = |threads: usize| {
        let out = tempfile::tempdir().unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| layout_stage(input.path(), out.path(), &params())).unwrap();
        std::fs::read(out.path().join("layout.parquet")).unwrap()
    };
    assert_eq!(bytes(1), bytes(2));
}

#[test]
fn errors_name_the_file_and_the_column() {
    let input = tempfile::tempdir().unwrap();
    connectome(input.path());
    let out = tempfile::tempdir().unwrap();
    let err = |dir: &Path| format!("{:#}", layout_stage(dir, out.path(), &params()).unwrap_err());

    write_parquet(&input.path().join("edges.parquet"), vec![("post", ints(&[0])), ("pre", ints(&[1]))]);
    let e = err(input.path());
    assert!(e.contains("edges.parquet: no column `syn_total` (columns: post, pre)"), "{e}");

    write_parquet(
        &input.path().join("edges.parquet"),
        vec![("post", ints(&[0])), ("pre", ints(&[1])), ("syn_total", Arc::new(Int64Array::from(vec![30])))],
    );
    let e = err(input.path());
    assert!(e.contains("edges.parquet: column `syn_total` is Int64, expected Int32"), "{e}");

    write_parquet(
        &input.path().join("edges.parquet"),
        vec![("post", ints(&[0])), ("pre", ints(&[6])), ("syn_total", ints(&[30]))],
    );
    let e = err(input.path());
    assert!(e.contains("edges.parquet: column `pre` row 0: 6 outside the 6 neurons"), "{e}");

    write_parquet(&input.path().join("nodes.parquet"), vec![("index", ints(&[0, 1, 1]))]);
    let e = err(input.path());
    assert!(e.contains("nodes.parquet: column `index` row 2: 1 appears twice"), "{e}");

    std::fs::write(input.path().join("stats.json"), "{}").unwrap();
    let e = err(input.path());
    assert!(e.contains("stats.json: no `data_source` string"), "{e}");
}

#[test]
fn the_documented_defaults_read_as_the_code_defaults() {
    // The block proposed for pipeline.yaml, as the runner passes it (JSON).
    let yaml_block = json!({
        "min_synapses": 25,
        "forceatlas2": {
            "iterations": 400, "theta": 1.2, "scaling_ratio": 2.0, "gravity": 1.0, "strong_gravity": false,
            "edge_weight_influence": 1.0, "jitter_tolerance": 1.0, "lin_log": false, "seed": 0
        }
    });
    let p: LayoutParams = serde_json::from_value(yaml_block.clone()).unwrap();
    assert_eq!(p, LayoutParams::default());
    let mut typo = yaml_block;
    typo["min_synapse"] = 25.into();
    assert!(serde_json::from_value::<LayoutParams>(typo).is_err());
}
