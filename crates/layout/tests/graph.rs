//! Building the undirected CSR graph and reading the parameters.

use flypipe_layout::{ForceAtlas2Params, Graph};

#[test]
fn both_directions_merge_into_one_edge_with_summed_weight() {
    let g = Graph::from_edges(4, [(2, 0, 3.0), (0, 2, 4.0), (1, 1, 9.0), (3, 0, 1.0), (0, 2, 0.5)]).unwrap();
    assert_eq!(g.node_count(), 4);
    assert_eq!(g.edge_count(), 2, "(0, 2) once, (0, 3) once, the self-loop dropped");
    assert_eq!(g.neighbors(0), &[2, 3]);
    assert_eq!(g.weights(0), &[7.5, 1.0]);
    assert_eq!(g.neighbors(2), &[0]);
    assert_eq!(g.weights(2), &[7.5]);
    assert_eq!((0..4).map(|i| g.degree(i)).collect::<Vec<_>>(), [2, 0, 1, 1]);
    assert_eq!(g.offsets(), &[0, 2, 2, 3, 4]);
}

#[test]
fn rows_are_sorted() {
    let g = Graph::from_edges(6, [(5, 2, 1.0), (2, 0, 1.0), (2, 4, 1.0), (3, 2, 1.0), (1, 2, 1.0)]).unwrap();
    assert_eq!(g.neighbors(2), &[0, 1, 3, 4, 5]);
}

#[test]
fn bad_edges_are_errors() {
    let e = Graph::from_edges(3, [(0, 1, 1.0), (0, 3, 1.0)]).unwrap_err().to_string();
    assert!(e.contains("edge 1 (0, 3): endpoint outside 0..3"), "{e}");
    for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(Graph::from_edges(3, [(0, 1, w)]).is_err(), "weight {w}");
    }
}

#[test]
fn params_read_from_json_reject_unknown_fields() {
    let json = serde_json::to_value(ForceAtlas2Params::default()).unwrap();
    let back: ForceAtlas2Params = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(back, ForceAtlas2Params::default());
    let mut typo = json;
    typo["thetaa"] = 1.0.into();
    let e = serde_json::from_value::<ForceAtlas2Params>(typo).unwrap_err().to_string();
    assert!(e.contains("unknown field `thetaa`"), "{e}");
}
