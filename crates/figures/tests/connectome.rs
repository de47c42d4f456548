//! Fig. 2: aggregation, loading, and the two drawings (same bytes twice, flow colours, shading).

use arrow_array::{ArrayRef, Float32Array, Int32Array, Int64Array, RecordBatch, StringArray};
use flypipe_figures::connectome::*;
use parquet::arrow::ArrowWriter;
use std::path::Path;
use std::sync::Arc;
use tiny_skia::Pixmap;

/// Six neurons: two left sensory (afferent), central at the centre (one `center`, one with an
/// empty side), central right, descending right (efferent).
fn six() -> (Neurons, Synapses) {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let neurons = Neurons {
        flow: vec![Flow::Afferent, Flow::Afferent, Flow::Intrinsic, Flow::Intrinsic, Flow::Efferent, Flow::Intrinsic],
        super_class: s(&["sensory", "sensory", "central", "central", "descending", "central"]),
        side: s(&["left", "left", "center", "right", "right", ""]),
    };
    // (pre, post, synapses)
    let c = [(0, 2, 10), (1, 2, 5), (2, 3, 7), (3, 4, 30), (5, 4, 2), (1, 0, 4), (2, 5, 1)];
    let synapses = Synapses { pre: c.iter().map(|e| e.0).collect(), post: c.iter().map(|e| e.1).collect(), synapses: c.iter().map(|e| e.2).collect() };
    (neurons, synapses)
}

fn group<'a>(g: &'a GroupGraph, sc: &str, c: Compartment) -> (usize, &'a Group) {
    g.groups.iter().enumerate().find(|(_, x)| x.super_class == sc && x.compartment == c).unwrap_or_else(|| panic!("no group {sc} {c:?}"))
}

fn pair(g: &GroupGraph, a: usize, b: usize) -> (u64, u64) {
    g.edges.iter().find(|e| e.pre == a && e.post == b).map_or((0, 0), |e| (e.synapses, e.connections))
}

fn check_six(g: &GroupGraph) {
    assert_eq!(g.groups.len(), 4, "{:?}", g.groups);
    let (sl, s) = group(g, "sensory", Compartment::Left);
    let (cc, c) = group(g, "central", Compartment::Centre);
    let (cr, r) = group(g, "central", Compartment::Right);
    let (dr, d) = group(g, "descending", Compartment::Right);
    assert_eq!([s.neurons, c.neurons, r.neurons, d.neurons], [2, 2, 1, 1]);
    assert_eq!([s.flow, c.flow, r.flow, d.flow], [Flow::Afferent, Flow::Intrinsic, Flow::Intrinsic, Flow::Efferent]);
    assert_eq!(pair(g, sl, cc), (15, 2));
    assert_eq!(pair(g, cc, cr), (7, 1));
    assert_eq!(pair(g, cr, dr), (30, 1));
    assert_eq!(pair(g, cc, dr), (2, 1));
    assert_eq!(pair(g, sl, sl), (4, 1), "self-loop of the sensory group");
    assert_eq!(pair(g, cc, cc), (1, 1), "self-loop of the central group");
    assert_eq!(g.edges.len(), 6);
    assert_eq!(g.edges.iter().map(|e| e.synapses).sum::<u64>(), 59);
}

#[test]
fn six_neurons_aggregate_into_four_groups() {
    let (n, s) = six();
    check_six(&aggregate(&n, &s).unwrap());
    let mut bad = s.clone();
    bad.post[0] = 6;
    assert!(aggregate(&n, &bad).unwrap_err().to_string().contains("6 neurons"));
}

#[test]
fn drawn_pairs_skip_self_loops_and_small_shares() {
    let (n, s) = six();
    let mut fig = SynapseGraph::new(aggregate(&n, &s).unwrap(), "");
    let syn: Vec<u64> = fig.drawn_edges().iter().map(|e| e.synapses).collect();
    assert_eq!(syn, [2, 7, 15, 30], "weakest first, no self-loop");
    let drawn = |f: &SynapseGraph| f.drawn_edges().iter().map(|e| e.synapses).collect::<Vec<_>>();
    // Central (centre) sends 7 + 2 (self-loop left out), descending receives 30 + 2: the pair
    // with 2 is 22% of an output and 6% of an input.
    fig.min_share = 0.2;
    assert_eq!(drawn(&fig), [2, 7, 15, 30]);
    fig.min_share = 0.25;
    assert_eq!(drawn(&fig), [7, 15, 30]);
    // The pair with 7 is 78% of central's output but all of central right's input.
    fig.min_share = 0.8;
    assert_eq!(drawn(&fig), [7, 15, 30]);
    fig.min_share = 1.01;
    assert!(drawn(&fig).is_empty());
    assert_eq!(s.above(7), [[0, 2], [3, 4]], "more than 7, not 7 itself");
    assert_eq!(LAYOUT_MIN_SYNAPSES, 25);
}

fn write(path: &Path, cols: Vec<(&str, ArrayRef)>) {
    let batch = RecordBatch::try_from_iter(cols).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(path).unwrap(), batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

fn strs(v: &[&str]) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(v.iter()))
}

/// The six neurons as the connectome stage writes them, rows in a shuffled `index` order.
fn write_folder(dir: &Path) {
    let (n, s) = six();
    let order = [3usize, 0, 5, 1, 4, 2];
    let flow: Vec<&str> = order.iter().map(|&i| n.flow[i].as_str()).collect();
    let sc: Vec<&str> = order.iter().map(|&i| n.super_class[i].as_str()).collect();
    let side: Vec<&str> = order.iter().map(|&i| n.side[i].as_str()).collect();
    write(
        &dir.join("nodes.parquet"),
        vec![
            ("index", Arc::new(Int32Array::from_iter_values(order.iter().map(|&i| i as i32))) as ArrayRef),
            ("root_id", Arc::new(Int64Array::from_iter_values(order.iter().map(|&i| 720575940000 + i as i64)))),
            ("flow", strs(&flow)),
            ("super_class", strs(&sc)),
            ("class", strs(&["", "", "", "", "", ""])),
            ("side", strs(&side)),
        ],
    );
    let i32s = |v: &[u32]| Arc::new(Int32Array::from_iter_values(v.iter().map(|&x| x as i32))) as ArrayRef;
    write(&dir.join("edges.parquet"), vec![("post", i32s(&s.post)), ("pre", i32s(&s.pre)), ("syn_total", i32s(&s.synapses)), ("weight", Arc::new(Float32Array::from(vec![0.5f32; 7])))]);
    write(
        &dir.join("layout.parquet"),
        vec![
            ("index", Arc::new(Int32Array::from(vec![2, 0, 1, 5, 4, 3])) as ArrayRef),
            ("x", Arc::new(Float32Array::from(vec![2.0f32, 0.0, 1.0, 5.0, 4.0, 3.0]))),
            ("y", Arc::new(Float32Array::from(vec![-2.0f32, 0.0, -1.0, -5.0, -4.0, -3.0]))),
            ("degree", Arc::new(Int32Array::from(vec![1, 1, 1, 1, 1, 1]))),
        ],
    );
}

#[test]
fn a_connectome_folder_loads_in_index_order() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path());
    let (n, s) = six();
    assert_eq!(load_neurons(dir.path()).unwrap(), n);
    assert_eq!(load_synapses(dir.path()).unwrap(), s);
    let pos = load_positions(&dir.path().join("layout.parquet")).unwrap();
    assert_eq!(pos, (0..6).map(|i| [i as f32, -(i as f32)]).collect::<Vec<_>>());
    check_six(&aggregate(&load_neurons(dir.path()).unwrap(), &load_synapses(dir.path()).unwrap()).unwrap());
}

#[test]
fn loading_errors_name_the_file_and_the_column() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path());
    write(&dir.path().join("edges.parquet"), vec![("post", Arc::new(Int32Array::from(vec![0])) as ArrayRef), ("pre", Arc::new(Int32Array::from(vec![1])))]);
    let e = format!("{:#}", load_synapses(dir.path()).unwrap_err());
    assert!(e.contains("edges.parquet") && e.contains("syn_total"), "{e}");
    write(&dir.path().join("edges.parquet"), vec![("post", Arc::new(Int32Array::from(vec![0])) as ArrayRef), ("pre", Arc::new(Int32Array::from(vec![-1]))), ("syn_total", Arc::new(Int32Array::from(vec![3])))]);
    let e = format!("{:#}", load_synapses(dir.path()).unwrap_err());
    assert!(e.contains("edges.parquet") && e.contains("`pre`"), "{e}");
    write(&dir.path().join("nodes.parquet"), vec![("index", Arc::new(Int32Array::from(vec![0])) as ArrayRef), ("flow", strs(&["sideways"])), ("super_class", strs(&["optic"])), ("side", strs(&["left"]))]);
    let e = format!("{:#}", load_neurons(dir.path()).unwrap_err());
    assert!(e.contains("nodes.parquet") && e.contains("`flow`") && e.contains("sideways"), "{e}");
    write(&dir.path().join("nodes.parquet"), vec![("index", Arc::new(Int32Array::from(vec![0, 0])) as ArrayRef), ("flow", strs(&["afferent", "efferent"])), ("super_class", strs(&["a", "b"])), ("side", strs(&["left", "left"]))]);
    let e = format!("{:#}", load_neurons(dir.path()).unwrap_err());
    assert!(e.contains("nodes.parquet") && e.contains("`index`"), "{e}");
    write(&dir.path().join("layout.parquet"), vec![("index", Arc::new(Int32Array::from(vec![0])) as ArrayRef), ("x", strs(&["0.5"])), ("y", Arc::new(Float32Array::from(vec![0.0f32])))]);
    let e = format!("{:#}", load_positions(&dir.path().join("layout.parquet")).unwrap_err());
    assert!(e.contains("layout.parquet") && e.contains("`x`"), "{e}");
}

fn hashes(dir: &Path, stem: &str) -> [blake3::Hash; 2] {
    ["png", "svg"].map(|ext| blake3::hash(&std::fs::read(dir.join(format!("{stem}.{ext}"))).unwrap()))
}

/// A ring of `n` neurons, flows in turn, each sending to the next three.
fn ring(n: usize) -> (Vec<[f32; 2]>, Vec<Flow>, Vec<[u32; 2]>) {
    let pos = (0..n).map(|i| i as f32 / n as f32 * std::f32::consts::TAU).map(|a| [a.cos(), a.sin()]).collect();
    let flow = (0..n).map(|i| [Flow::Afferent, Flow::Intrinsic, Flow::Intrinsic, Flow::Efferent][i % 4]).collect();
    let edges = (0..n).flat_map(|i| (1..4).map(move |k| [i as u32, ((i * 7 + k * 13) % n) as u32])).collect();
    (pos, flow, edges)
}

#[test]
fn both_figures_have_the_same_bytes_twice() {
    let (n, s) = six();
    let a = SynapseGraph::new(aggregate(&n, &s).unwrap(), "six neurons");
    let (pos, flow, edges) = ring(400);
    let b = ForceLayout::new(&pos, &flow, &edges);
    let runs = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
    for d in &runs {
        a.save(d.path(), "a", (900, 700)).unwrap();
        b.save(d.path(), "b", 600).unwrap();
    }
    for stem in ["a", "b"] {
        assert_eq!(hashes(runs[0].path(), stem), hashes(runs[1].path(), stem), "{stem}: bytes differ between two runs");
    }
    let svg_a = std::fs::read_to_string(runs[0].path().join("a.svg")).unwrap();
    for label in ["left hemibrain", "right hemibrain", "sensory", "descending", "six neurons", "<polygon"] {
        assert!(svg_a.contains(label), "Fig. 2a SVG lacks {label:?}");
    }
    // Four pairs drawn: four curves with four arrowheads.
    assert_eq!(svg_a.matches("<polygon").count(), 4);
    let svg_b = std::fs::read_to_string(runs[0].path().join("b.svg")).unwrap();
    assert!(svg_b.contains("data:image/png;base64,iVBORw0KGgo"), "Fig. 2b SVG lacks the embedded PNG");
    assert!(svg_b.contains("afferent (100 neurons)") && svg_b.contains("1,200 connections"), "Fig. 2b legend");
    let png_a = Pixmap::load_png(runs[0].path().join("a.png")).unwrap();
    assert_eq!((png_a.width(), png_a.height()), (900, 700));
    let inked = png_a.pixels().iter().filter(|p| p.red() < 200 || p.green() < 200 || p.blue() < 200).count();
    assert!(inked > 2000, "Fig. 2a looks blank: {inked} dark pixels");
}

/// The pixel with the most ink on a line of pixels, as the deficit from white.
fn darkest(pm: &Pixmap, pts: impl Iterator<Item = (u32, u32)>) -> [f32; 3] {
    pts.map(|(x, y)| pm.pixel(x, y).unwrap()).map(|p| [255.0 - p.red() as f32, 255.0 - p.green() as f32, 255.0 - p.blue() as f32]).max_by(|a, b| a.iter().sum::<f32>().total_cmp(&b.iter().sum())).unwrap()
}

/// Whether the deficit from white points the way `rgb`'s does (a colour over white at some opacity).
fn tinted(d: [f32; 3], rgb: [u8; 3]) -> bool {
    let c = rgb.map(|v| 255.0 - v as f32);
    let (nd, nc) = (d.iter().map(|v| v * v).sum::<f32>().sqrt(), c.iter().map(|v| v * v).sum::<f32>().sqrt());
    nd > 40.0 && (0..3).all(|i| (d[i] / nd - c[i] / nc).abs() < 0.08)
}

#[test]
fn layout_edges_take_the_presynaptic_flow_colour() {
    // A square: afferent (bottom left) -> efferent (bottom right) -> intrinsic (top right).
    let pos = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]];
    let flow = [Flow::Afferent, Flow::Efferent, Flow::Intrinsic, Flow::Intrinsic];
    let edges = [[0, 1], [1, 3]];
    let mut fig = ForceLayout::new(&pos, &flow, &edges);
    fig.edge_alpha = Some(1.0);
    let d = tempfile::tempdir().unwrap();
    fig.save(d.path(), "b", 1000).unwrap();
    let pm = Pixmap::load_png(d.path().join("b.png")).unwrap();
    let inked = pm.pixels().iter().filter(|p| p.red() < 250 || p.green() < 250 || p.blue() < 250).count();
    assert!(inked > 3000, "the raster looks blank: {inked} pixels");
    // Fitted into 92% of the square: the bottom edge at y = 960, the right one at x = 960.
    let bottom = darkest(&pm, (940..980).map(|y| (500, y)));
    assert!(tinted(bottom, Flow::Afferent.rgb()), "afferent edge pixel deficit {bottom:?}");
    let right = darkest(&pm, (940..980).map(|x| (x, 500)));
    assert!(tinted(right, Flow::Efferent.rgb()), "efferent edge pixel deficit {right:?}");
    // No edge between the two left nodes.
    assert!(darkest(&pm, (20..60).map(|x| (x, 500))).iter().sum::<f32>() < 1.0);
}

#[test]
fn intensity_shades_the_dots() {
    let pos = [[0.0, 0.0], [10.0, 0.0]];
    let flow = [Flow::Intrinsic, Flow::Intrinsic];
    let run = |intensity: Option<&[f32]>| {
        let mut fig = ForceLayout::new(&pos, &flow, &[]);
        fig.intensity = intensity;
        let d = tempfile::tempdir().unwrap();
        fig.save(d.path(), "b", 500).unwrap();
        (hashes(d.path(), "b"), Pixmap::load_png(d.path().join("b.png")).unwrap())
    };
    let (plain, pm0) = run(None);
    let (low_high, pm1) = run(Some(&[0.0, 1.0]));
    let (high_low, _) = run(Some(&[1.0, 0.0]));
    assert_ne!(plain, low_high);
    assert_ne!(low_high, high_low);
    // Nodes at x = 20 and x = 480 (92% of the square), y = 250.
    let px = |pm: &Pixmap, x| pm.pixel(x, 250).unwrap();
    let (lo, hi) = (px(&pm1, 20), px(&pm1, 480));
    assert_eq!([lo.red(), lo.green(), lo.blue()], shade(Flow::Intrinsic, 0.0));
    assert_eq!([hi.red(), hi.green(), hi.blue()], shade(Flow::Intrinsic, 1.0));
    let p = px(&pm0, 20);
    assert_eq!([p.red(), p.green(), p.blue()], Flow::Intrinsic.rgb());
    let sum = |c: [u8; 3]| c.iter().map(|&v| v as u32).sum::<u32>();
    assert!(sum(shade(Flow::Intrinsic, 0.0)) > sum(Flow::Intrinsic.rgb()) && sum(Flow::Intrinsic.rgb()) > sum(shade(Flow::Intrinsic, 1.0)));
    let bad = [0.5, 1.5];
    let mut fig = ForceLayout::new(&pos, &flow, &[]);
    fig.intensity = Some(&bad);
    assert!(fig.save(tempfile::tempdir().unwrap().path(), "b", 200).unwrap_err().to_string().contains("intensity 1.5"));
}

#[test]
fn far_out_neurons_do_not_shrink_the_rest_of_the_layout() {
    // A ring of 400 around the origin, radius 1, and three neurons hundreds away.
    let (mut pos, mut flow, edges) = ring(400);
    pos.extend([[1000.0, -1000.0], [-1000.0, 0.0], [0.0, -700.0]]);
    flow.extend([Flow::Intrinsic; 3]);
    let out = view_outliers(&pos);
    assert_eq!(out.iter().filter(|o| **o).count(), 3);
    assert!(out[400] && out[401] && out[402]);
    assert!(view_outliers(&pos[..400]).iter().all(|o| !o), "a ring has no outlier");
    let mut fig = ForceLayout::new(&pos, &flow, &edges);
    fig.edge_alpha = Some(1.0);
    let d = tempfile::tempdir().unwrap();
    fig.save(d.path(), "b", 1000).unwrap();
    let svg = std::fs::read_to_string(d.path().join("b.svg")).unwrap();
    assert!(svg.contains("3 neurons lie outside the view"), "the legend says what is not in view");
    // The ring still fills 92% of the square: its rightmost neuron (1, 0) at x = 960, y = 500.
    let pm = Pixmap::load_png(d.path().join("b.png")).unwrap();
    assert!(darkest(&pm, (950..970).map(|x| (x, 500))).iter().sum::<f32>() > 100.0, "nothing drawn where the ring's edge should be");
    // The one at (1000, -1000) is drawn in the view's corner (1, -1): x = y = 960.
    assert!(darkest(&pm, (940..980).map(|x| (x, 960))).iter().sum::<f32>() > 100.0, "the outlier is not at the corner");
}
