//! End-to-end on the toy synthetic data: formats agree, outputs round-trip, snapshots hold.

mod common;
use common::*;
use flypipe_connectome::build::{self, InputFiles};
use flypipe_connectome::csr::Csr;
use flypipe_connectome::pipeline::{self, ConnectomeParams, ControlsParams};
use flypipe_connectome::synthetic::FeatherCompression;

fn build(dir: &std::path::Path, edges: &str) -> flypipe_connectome::Graph {
    let files = InputFiles::locate(dir, edges).unwrap();
    build::build_from_files(&files, &ConnectomeParams::default().build_params()).unwrap()
}

#[test]
fn csv_and_feather_inputs_give_identical_w() {
    let d = toy_dir(FeatherCompression::Lz4);
    let f = build(d.path(), "feather");
    let c = build(d.path(), "csv");
    let c5 = build(d.path(), "csv_thresholded");
    assert!(f.w.nnz() > 500, "toy graph has {} edges", f.w.nnz());
    for other in [&c, &c5] {
        assert_eq!(other.w, f.w);
        assert_eq!(other.wt, f.wt);
        assert_eq!(other.edges, f.edges);
        assert_eq!(other.nodes, f.nodes);
        assert_eq!(other.superclass.edges, f.superclass.edges);
    }
    // The no-threshold inputs agree on everything below the threshold too.
    assert_eq!(c.superclass, f.superclass);
    assert_eq!(c.report.pairs_all, f.report.pairs_all);
    // Same data, other Feather compressions.
    for comp in [FeatherCompression::Zstd, FeatherCompression::None] {
        let d2 = toy_dir(comp);
        let g = build(d2.path(), "feather");
        assert_eq!(g.w, f.w, "{comp:?}");
    }
    // W^T really is the transpose, and W = N_exc - N_inh before scaling.
    assert_eq!(f.wt.transpose(), f.w);
    for j in 0..f.edges.len() {
        assert_eq!(f.edges.signed[j], f.edges.syn_exc[j] as i32 - f.edges.syn_inh[j] as i32);
        let s = f.nodes.sign[f.edges.pre[j] as usize] as i32;
        assert_eq!(f.edges.signed[j], s * f.edges.syn_total[j] as i32);
        assert!(f.edges.syn_total[j] >= 5);
    }
}

#[test]
fn toy_stats_and_superclass_matrix_snapshots() {
    let d = toy_dir(FeatherCompression::Lz4);
    let out = TempDir::new("out");
    pipeline::connectome_stage(d.path(), out.path(), &ConnectomeParams::default()).unwrap();
    let stats = std::fs::read_to_string(out.path().join("stats.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&stats).unwrap();
    assert_eq!(v["data_source"], "synthetic");
    insta::assert_snapshot!("toy_stats_json", stats);
    insta::assert_snapshot!("toy_superclass_matrix_csv", std::fs::read_to_string(out.path().join("superclass_matrix.csv")).unwrap());
}

#[test]
fn connectome_outputs_round_trip() {
    let d = toy_dir(FeatherCompression::Lz4);
    let out = TempDir::new("out");
    let m = pipeline::connectome_stage(d.path(), out.path(), &ConnectomeParams::default()).unwrap();
    assert_eq!(m["data_source"], "synthetic");
    assert_eq!(
        listing(out.path()),
        ["edges.parquet", "nodes.parquet", "stats.json", "superclass_matrix.csv", "superclass_matrix.parquet", "w.csr.safetensors", "wt.csr.safetensors"]
    );
    let g = build(d.path(), "auto");
    let (w, meta) = Csr::read_safetensors(&out.path().join("w.csr.safetensors")).unwrap();
    assert_eq!(w, g.w);
    assert_eq!(meta["data_source"], "synthetic");
    assert_eq!((meta["rows"].as_str(), meta["cols"].as_str()), ("post", "pre"));
    let (wt, _) = Csr::read_safetensors(&out.path().join("wt.csr.safetensors")).unwrap();
    assert_eq!(wt, g.wt);
    let nodes = flypipe_connectome::output::read_nodes(&out.path().join("nodes.parquet")).unwrap();
    assert_eq!(nodes, g.nodes);
    // Default scaling: spectral radius 0.99.
    let rho = flypipe_connectome::scaling::spectral_radius(&w, 400);
    assert!((rho - 0.99).abs() < 0.01, "{rho}");
}

#[test]
fn controls_keep_degrees_counts_and_node_table() {
    let d = toy_dir(FeatherCompression::Lz4);
    let conn = TempDir::new("conn");
    pipeline::connectome_stage(d.path(), conn.path(), &ConnectomeParams::default()).unwrap();
    let out = TempDir::new("ctl");
    pipeline::controls_stage(conn.path(), out.path(), &ControlsParams::default()).unwrap();
    let (w, _) = Csr::read_safetensors(&conn.path().join("w.csr.safetensors")).unwrap();
    let deg = |m: &Csr| {
        let mut i = vec![0; m.nrows];
        let mut o = vec![0; m.nrows];
        for (r, ir) in i.iter_mut().enumerate() {
            let (cols, _) = m.row(r);
            *ir = cols.len();
            for &c in cols {
                o[c as usize] += 1;
            }
        }
        (i, o)
    };
    let nodes_bytes = std::fs::read(conn.path().join("nodes.parquet")).unwrap();
    for name in ["rewired", "erdos_renyi"] {
        let dir = out.path().join(name);
        assert_eq!(std::fs::read(dir.join("nodes.parquet")).unwrap(), nodes_bytes, "{name}: same node table");
        let (c, _) = Csr::read_safetensors(&dir.join("w.csr.safetensors")).unwrap();
        let (ct, _) = Csr::read_safetensors(&dir.join("wt.csr.safetensors")).unwrap();
        assert_eq!(ct, c.transpose());
        assert_eq!((c.nrows, c.nnz()), (w.nrows, w.nnz()), "{name}: same node and edge counts");
        assert!(c.values.iter().all(|v| *v == 1.0), "{name}: unit weights");
        for r in 0..c.nrows {
            let (cols, _) = c.row(r);
            assert!(cols.windows(2).all(|p| p[0] < p[1]), "{name}: duplicate edge in row {r}");
            assert!(!cols.contains(&(r as i32)), "{name}: self-loop at {r}");
        }
        let st: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
        assert_eq!(st["data_source"], "synthetic");
        if name == "rewired" {
            assert_eq!(deg(&c), deg(&w), "rewired: every in- and out-degree");
            assert!(st["edges_shared_with_connectome"].as_u64().unwrap() < w.nnz() as u64 / 2);
        }
    }
}
