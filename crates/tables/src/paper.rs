//! The paper's own numbers (mean, std over its runs), transcribed from
//! `shared/paper/flygm-paper.tex`, for the tables to print beside ours. Angle error in degrees,
//! columns in the order of [`CONDITIONS`].

/// The four Table 1 conditions: (v cm/s, psi rad/s).
pub const CONDITIONS: [(f64, f64); 4] = [(2.0, 0.0), (3.0, 0.0), (3.0, 4.0), (3.0, 7.0)];

/// One row: model key (`flypipe_nn::models::VARIANTS`) and (mean, std) per condition.
pub type Row = (&'static str, [(f64, f64); 4]);

/// Table 1 (Sec. 4.1, "tab:topology_reduction"): after IL + PPO.
pub const TABLE1: [Row; 4] = [
    ("flygm", [(4.96, 0.09), (5.57, 0.06), (6.36, 0.33), (8.29, 0.21)]),
    ("rewired", [(7.84, 0.08), (7.77, 0.08), (9.72, 0.12), (13.55, 0.69)]),
    ("erdos_renyi", [(12.11, 0.23), (11.33, 0.27), (17.45, 0.26), (125.36, 8.96)]),
    ("mlp", [(6.76, 0.13), (7.18, 0.05), (8.85, 0.24), (13.90, 0.45)]),
];

/// App. F ("tab:snn_perf").
pub const SNN: [Row; 1] = [("snn", [(94.87, 20.14), (108.17, 17.83), (133.17, 0.00), (125.73, 0.00)])];

/// App. G ("tab:flygm_ablation").
pub const ABLATION: [Row; 6] = [
    ("flygm", [(4.96, 0.09), (5.57, 0.06), (6.36, 0.33), (8.29, 0.21)]),
    ("flygm_unweighted", [(4.91, 0.13), (5.90, 0.10), (6.93, 0.12), (11.00, 0.27)]),
    ("flygm_no_desc", [(5.26, 0.12), (6.02, 0.11), (7.03, 0.08), (9.17, 0.17)]),
    ("flygm_no_desc_unweighted", [(5.00, 0.05), (6.59, 0.13), (8.52, 0.13), (13.23, 0.20)]),
    ("flygm_shared_desc", [(4.25, 0.21), (5.59, 0.22), (6.01, 0.17), (9.10, 0.38)]),
    ("flygm_shared_desc_unweighted", [(4.75, 0.09), (6.61, 0.08), (8.65, 0.16), (13.43, 0.67)]),
];

/// App. H ("tab:gnn"): model, node dimension, depth, Eval KL, average reward (single numbers).
pub const GNN: [(&str, u32, u32, f64, f64); 6] = [
    ("GCN", 16, 4, 7.93, 43.13),
    ("EdgeCNN", 4, 2, 5.54, 90.48),
    ("GAT", 8, 2, 3.43, 132.65),
    ("GraphSAGE", 16, 4, 3.31, 125.55),
    ("PNA", 4, 2, 2.89, 145.33),
    ("FlyGM", 32, 4, 2.34, 334.34),
];

/// The row of [`GNN`] for a model key (`gcn`, `edgecnn`, `gat`, `sage`, `pna`, `flygm`).
pub fn gnn_row(model: &str) -> Option<usize> {
    ["gcn", "edgecnn", "gat", "sage", "pna", "flygm"].iter().position(|&k| k == model)
}

/// The paper's display name of a model key.
pub fn display_name(model: &str) -> &str {
    match model {
        "flygm" => "FlyGM",
        "flygm_unweighted" => "FlyGM, unweighted",
        "flygm_shared_desc" => "FlyGM, shared desc",
        "flygm_shared_desc_unweighted" => "FlyGM, shared desc + unweighted",
        "flygm_no_desc" => "FlyGM, no desc",
        "flygm_no_desc_unweighted" => "FlyGM, no desc + unweighted",
        "flygm_no_vision" => "FlyGM, no vision",
        "rewired" => "DP Rewiring",
        "erdos_renyi" => "Erdős–Rényi",
        "mlp" => "MLP",
        "snn" => "SNN",
        "gcn" => "GCN",
        "edgecnn" => "EdgeCNN",
        "gat" => "GAT",
        "sage" => "GraphSAGE",
        "pna" => "PNA",
        "expert" => "Expert (reference)",
        other => other,
    }
}
