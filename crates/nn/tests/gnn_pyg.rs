//! The standard GNN layers (App. H) against PyTorch Geometric 2.8.0 itself: every layer's output
//! and its input gradient under a fixed read-out, on a 4-node directed graph with a self-loop and
//! a node without incoming edges, for two environments at once. The numbers come from
//! `tests/fixtures/pyg_gnn.py` (run once; see its header), in float64.

use flypipe_nn::gnn::{EdgeConv, GatConv, GcnConv, GnnGraph, PnaConv, SageConv};
use serde_json::Value;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

fn fixture() -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pyg_gnn.json");
    serde_json::from_slice(&std::fs::read(&p).expect("tests/fixtures/pyg_gnn.json")).expect("fixture JSON")
}

/// A nested JSON list of numbers as a float64 tensor.
fn tensor(v: &Value) -> Tensor {
    fn shape(v: &Value, s: &mut Vec<i64>) {
        if let Value::Array(a) = v {
            s.push(a.len() as i64);
            if let Some(first) = a.first() {
                shape(first, s);
            }
        }
    }
    fn flat(v: &Value, out: &mut Vec<f64>) {
        match v {
            Value::Array(a) => a.iter().for_each(|x| flat(x, out)),
            x => out.push(x.as_f64().expect("a number")),
        }
    }
    let (mut s, mut d) = (Vec::new(), Vec::new());
    shape(v, &mut s);
    flat(v, &mut d);
    Tensor::from_slice(&d).view(s.as_slice())
}

/// The fixture's graph: CSR with targets as rows.
fn graph(f: &Value) -> GnnGraph {
    let ei = f["edge_index"].as_array().unwrap();
    let (src, dst): (Vec<i64>, Vec<i64>) = (ei[0].as_array().unwrap().iter().map(|x| x.as_i64().unwrap()).collect(), ei[1].as_array().unwrap().iter().map(|x| x.as_i64().unwrap()).collect());
    let n = 4usize;
    let mut rows: Vec<Vec<i32>> = vec![Vec::new(); n];
    for (s, d) in src.iter().zip(&dst) {
        rows[*d as usize].push(*s as i32);
    }
    let mut ptr = vec![0i32];
    let mut col = Vec::new();
    for r in &rows {
        col.extend(r);
        ptr.push(col.len() as i32);
    }
    GnnGraph::from_csr(n, &ptr, &col).unwrap().to_kind(Kind::Double)
}

/// Copies the fixture's PyG parameters into the store's variables of the same names (PNA's
/// degree statistics are buffers of PyG's, a field of [`GnnGraph`] here: checked separately).
fn load(vs: &VarStore, params: &Value) {
    let vars = vs.variables();
    let params: Vec<(&String, &Value)> = params.as_object().unwrap().iter().filter(|(k, _)| !k.starts_with("aggr_module.")).collect();
    let names: Vec<&String> = params.iter().map(|(k, _)| *k).collect();
    assert_eq!(vars.len(), names.len(), "parameters: ours {:?}, PyG's {names:?}", vars.keys().collect::<Vec<_>>());
    tch::no_grad(|| {
        for (name, v) in params {
            let mut t = vars.get(name).unwrap_or_else(|| panic!("PyG parameter {name} has no counterpart (ours: {:?})", vars.keys().collect::<Vec<_>>())).shallow_clone();
            let src = tensor(v);
            assert_eq!(t.size(), src.size(), "{name}");
            t.copy_(&src);
        }
    });
}

/// GCN's normalisation coefficients are stored in f32 (as the connectome's `W` is), so its
/// output agrees to ~1e-8; every other layer's operators are exact in f32 (1/degree of small
/// integers, or none) and agree to float64 rounding.
fn tolerance(name: &str) -> f64 {
    if name == "gcn" { 1e-7 } else { 1e-10 }
}

fn check(name: &str, forward: impl Fn(&GnnGraph, &Tensor) -> Tensor, vs: &VarStore) {
    let f = fixture();
    let g = graph(&f);
    let l = &f["layers"][name];
    load(vs, &l["params"]);
    let x = tensor(&f["x"]).set_requires_grad(true);
    let y = forward(&g, &x);
    let want = tensor(&l["y"]);
    assert_eq!(y.size(), want.size(), "{name}");
    let err = (&y - &want).abs().max().double_value(&[]);
    assert!(err < tolerance(name), "{name}: output differs from PyG by {err:e}\nours {y}\nPyG {want}");
    (&y * tensor(&f["readout"])).sum(Kind::Double).backward();
    let gx = x.grad();
    let err = (&gx - tensor(&l["grad_x"])).abs().max().double_value(&[]);
    assert!(err < tolerance(name), "{name}: input gradient differs from PyG by {err:e}");
}

#[test]
fn gcn_matches_pyg() {
    let mut vs = VarStore::new(Device::Cpu);
    let l = GcnConv::new(&vs.root(), 3, 2);
    vs.double();
    check("gcn", |g, x| l.forward(g, x), &vs);
}

#[test]
fn sage_matches_pyg() {
    let mut vs = VarStore::new(Device::Cpu);
    let l = SageConv::new(&vs.root(), 3, 2);
    vs.double();
    check("sage", |g, x| l.forward(g, x), &vs);
}

#[test]
fn gat_matches_pyg() {
    let mut vs = VarStore::new(Device::Cpu);
    let l = GatConv::new(&vs.root(), 3, 2);
    vs.double();
    check("gat", |g, x| l.forward(g, x), &vs);
}

#[test]
fn edgeconv_matches_pyg() {
    let mut vs = VarStore::new(Device::Cpu);
    let l = EdgeConv::new(&vs.root(), 3, 2);
    vs.double();
    check("edgeconv", |g, x| l.forward(g, x), &vs);
}

#[test]
fn pna_matches_pyg() {
    let mut vs = VarStore::new(Device::Cpu);
    let l = PnaConv::new(&vs.root(), 3, 2);
    vs.double();
    check("pna", |g, x| l.forward(g, x), &vs);
}

/// The degrees the fixture's PNA was built from (PyG's histogram) give flypipe's delta.
#[test]
fn pna_delta_is_pygs() {
    let f = fixture();
    let g = graph(&f);
    let hist: Vec<f64> = f["deg_hist"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let total: f64 = hist.iter().sum();
    let delta = hist.iter().enumerate().map(|(d, c)| c * ((d + 1) as f64).ln()).sum::<f64>() / total;
    assert!((g.pna_delta - delta).abs() < 1e-12, "{} vs {delta}", g.pna_delta);
    let pyg = tensor(&f["layers"]["pna"]["params"]["aggr_module.avg_deg_log"]).view([-1]).double_value(&[0]);
    assert!((g.pna_delta - pyg).abs() < 1e-12, "PyG's avg_deg_log {pyg}, ours {}", g.pna_delta);
}
