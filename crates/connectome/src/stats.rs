//! `stats.json` and the super_class x super_class matrix.

use crate::build::{Graph, Nodes, SuperclassMatrix};
use crate::csr::Csr;
use crate::sign::TRANSMITTERS;
use crate::tables::Flow;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;

/// Rounds to 6 significant digits (keeps `stats.json` readable and snapshot-stable).
pub fn round6(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// `{min, p50, p90, p99, max, mean}` of `v` (nearest-rank quantiles); `null` fields when empty.
pub fn summary(mut v: Vec<f64>) -> Value {
    if v.is_empty() {
        return json!({"count": 0});
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    json!({
        "count": v.len(), "min": round6(v[0]), "p50": round6(q(0.5)), "p90": round6(q(0.9)),
        "p99": round6(q(0.99)), "max": round6(v[v.len() - 1]), "mean": round6(mean),
    })
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    if a.len() < 2 {
        return 0.0;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

fn counts<'a>(it: impl Iterator<Item = &'a str>) -> Value {
    let mut m: BTreeMap<String, u64> = BTreeMap::new();
    for s in it {
        *m.entry(if s.is_empty() { "(none)".to_string() } else { s.to_string() }).or_default() += 1;
    }
    json!(m)
}

/// Neuron counts by flow, super_class, transmitter and sign.
pub fn node_stats(nodes: &Nodes) -> Value {
    let mut by_sign = BTreeMap::new();
    for (name, s) in [("excitatory", 1i8), ("inhibitory", -1), ("neither", 0)] {
        by_sign.insert(name, nodes.sign.iter().filter(|x| **x == s).count());
    }
    let mut by_t = Map::new();
    for t in TRANSMITTERS {
        let c = nodes.transmitter.iter().filter(|x| **x == t).count();
        if c > 0 {
            by_t.insert(t.to_string(), json!(c));
        }
    }
    json!({
        "neurons": nodes.len(),
        "neurons_by_flow": counts(nodes.flow.iter().map(|f| f.as_str())),
        "neurons_by_super_class": counts(nodes.super_class.iter().map(|s| s.as_str())),
        "neurons_by_transmitter": by_t,
        "neurons_by_sign": by_sign,
    })
}

/// Topology statistics of `w` (rows = post): degrees, density, reciprocity, in/out correlation.
pub fn topology_stats(w: &Csr, flow: &[Flow]) -> Value {
    let n = w.nrows;
    let mut indeg = vec![0f64; n];
    let mut outdeg = vec![0f64; n];
    for (v, d) in indeg.iter_mut().enumerate() {
        let (cols, _) = w.row(v);
        *d = cols.len() as f64;
        for &u in cols {
            outdeg[u as usize] += 1.0;
        }
    }
    let mut recip = 0u64;
    for v in 0..n {
        let (cols, _) = w.row(v);
        for &u in cols {
            let (back, _) = w.row(u as usize);
            if back.binary_search(&(v as i32)).is_ok() {
                recip += 1;
            }
        }
    }
    let m = w.nnz();
    let intr: Vec<usize> = (0..n).filter(|&i| flow[i] == Flow::Intrinsic).collect();
    let isolated = (0..n).filter(|&i| indeg[i] == 0.0 && outdeg[i] == 0.0).count();
    json!({
        "edges": m,
        "density": round6(if n > 1 { m as f64 / (n as f64 * (n as f64 - 1.0)) } else { 0.0 }),
        "reciprocity": round6(if m > 0 { recip as f64 / m as f64 } else { 0.0 }),
        "in_out_degree_pearson": round6(pearson(&indeg, &outdeg)),
        "in_out_degree_pearson_intrinsic": round6(pearson(
            &intr.iter().map(|&i| indeg[i]).collect::<Vec<_>>(),
            &intr.iter().map(|&i| outdeg[i]).collect::<Vec<_>>(),
        )),
        "neurons_isolated": isolated,
        "neurons_without_input": indeg.iter().filter(|d| **d == 0.0).count(),
        "neurons_without_output": outdeg.iter().filter(|d| **d == 0.0).count(),
        "efferent_without_input": (0..n).filter(|&i| flow[i] == Flow::Efferent && indeg[i] == 0.0).count(),
        "efferent_hops_from_afferent": crate::reach::hop_counts(&crate::reach::efferent_hops(w, flow)),
        "in_degree": summary(indeg),
        "out_degree": summary(outdeg),
    })
}

/// The full `stats.json` of a built graph. `source` is the upstream `source.json` (carries
/// `data_source`, version, seed); `params` the build parameters.
pub fn graph_stats(g: &Graph, source: &Value, params: &Value) -> Value {
    let mut out = Map::new();
    out.insert("data_source".into(), source.get("data_source").cloned().unwrap_or(json!("unknown")));
    out.insert("source".into(), source.clone());
    out.insert("params".into(), params.clone());
    out.insert("graph".into(), json!("connectome"));
    for (k, v) in node_stats(&g.nodes).as_object().unwrap() {
        out.insert(k.clone(), v.clone());
    }
    for (k, v) in topology_stats(&g.w, &g.nodes.flow).as_object().unwrap() {
        out.insert(k.clone(), v.clone());
    }
    let e = &g.edges;
    let sum = |v: &[u32]| v.iter().map(|&x| x as u64).sum::<u64>();
    let (pos, neg) = (e.signed.iter().filter(|s| **s > 0).count(), e.signed.iter().filter(|s| **s < 0).count());
    out.insert("edges_by_sign".into(), json!({"positive": pos, "negative": neg, "zero": e.len() - pos - neg}));
    out.insert(
        "synapses".into(),
        json!({"total": sum(&e.syn_total), "excitatory": sum(&e.syn_exc), "inhibitory": sum(&e.syn_inh),
               "neither": sum(&e.syn_total) - sum(&e.syn_exc) - sum(&e.syn_inh)}),
    );
    out.insert("synapses_per_edge".into(), summary(e.syn_total.iter().map(|&x| x as f64).collect()));
    let n = g.nodes.len();
    let mut strength_in = vec![0f64; n];
    let mut strength_out = vec![0f64; n];
    for j in 0..e.len() {
        strength_in[e.post[j] as usize] += e.syn_total[j] as f64;
        strength_out[e.pre[j] as usize] += e.syn_total[j] as f64;
    }
    out.insert("synapses_in_per_neuron".into(), summary(strength_in));
    out.insert("synapses_out_per_neuron".into(), summary(strength_out));
    out.insert("signed_count".into(), summary(e.signed.iter().map(|&x| x as f64).collect()));
    out.insert("weight".into(), summary(e.weight.iter().map(|&x| x as f64).collect()));
    let mut rep = serde_json::to_value(&g.report).unwrap();
    if let Some(s) = rep.get_mut("scaling") {
        for key in ["factor", "spectral_radius_before", "spectral_radius_after"] {
            if let Some(x) = s.get(key).and_then(|x| x.as_f64()) {
                s[key] = json!(round6(x));
            }
        }
    }
    out.insert("build".into(), rep);
    Value::Object(out)
}

/// The matrix as a wide CSV: first column the presynaptic super_class, one column per
/// postsynaptic super_class, cells = synapses in the input (no threshold), as in Figure 2a.
pub fn superclass_csv(sm: &SuperclassMatrix) -> String {
    let k = sm.labels.len();
    let mut s = String::from("pre\\post");
    for l in &sm.labels {
        s.push(',');
        s.push_str(l);
    }
    s.push('\n');
    for a in 0..k {
        s.push_str(&sm.labels[a]);
        for b in 0..k {
            s.push_str(&format!(",{}", sm.synapses_all[a * k + b]));
        }
        s.push('\n');
    }
    s
}
