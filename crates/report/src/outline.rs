//! The report's sections in the paper's order, and which figures and tables belong to each.
//! A figure or table of the outline that this run did not produce is listed as missing (with
//! the stage that would make it), so the report never hides a gap; one the run produced that the
//! outline does not name goes to a last "Other results" section, so nothing is dropped.

use crate::{Figure, Study, TableItem};

/// One section of the outline.
#[derive(Debug, Clone, Copy)]
pub struct SectionSpec {
    /// HTML anchor.
    pub id: &'static str,
    /// Heading.
    pub title: &'static str,
    /// Where it is in the paper.
    pub paper: &'static str,
    /// What the paper shows there.
    pub what: &'static str,
    /// Figure stems, in order.
    pub figures: &'static [&'static str],
    /// Table names, in order.
    pub tables: &'static [&'static str],
}

/// The paper's results, in its order (Sec. 3-4, then the appendices).
pub const OUTLINE: &[SectionSpec] = &[
    SectionSpec {
        id: "connectome",
        title: "The fly-connectomic graph",
        paper: "Sec. 3.1, Fig. 2",
        what: "The whole-brain connectome as the controller's graph: the aggregated synapse graph by super_class and flow (Fig. 2a) and a force-directed layout of every neuron (Fig. 2b).",
        figures: &["fig2a_superclass_graph", "fig2b_layout"],
        tables: &[],
    },
    SectionSpec {
        id: "imitation",
        title: "Imitation learning across topologies",
        paper: "Sec. 4.1, Fig. 3; App. H",
        what: "Training curves of IL (total loss, action-mean MSE) for the connectome, the degree-preserving rewiring, the Erdos-Renyi graph and the MLP; the Eval KL to the expert at the end of IL and the average return after IL + PPO per model; each imitated policy in closed loop before PPO, next to the expert on the same episodes (a diagnostic the paper does not print).",
        figures: &["fig3a_il_total_loss", "fig3b_il_mu_mse"],
        tables: &["table_il_kl_return", "table_imitation"],
    },
    SectionSpec {
        id: "ppo",
        title: "Reinforcement fine-tuning",
        paper: "Sec. 3.2",
        what: "PPO after imitation, in closed loop: the mean episode return per iteration.",
        figures: &["fig3c_ppo_return"],
        tables: &[],
    },
    SectionSpec {
        id: "control",
        title: "Control performance across speed and yaw",
        paper: "Sec. 4.1, Table 1",
        what: "Angle error and survival on the four commands of Table 1 after IL + PPO (and, as a diagnostic the paper does not print, after IL alone), the expert as the reference row.",
        figures: &[],
        tables: &["table1_topologies", "table1_topologies_il"],
    },
    SectionSpec {
        id: "flight",
        title: "Flight",
        paper: "Sec. 4, Fig. 5b; App. \"Flight Task\"",
        what: "Straight flight at commanded speeds (the paper's 20 cm/s among them) on NeuroMechFly with MuJoCo fluid forces and our flight controller as the expert (not flybody's body or expert): each model after flight IL and after IL + PPO beside the expert on the same held-out starts, their paths, and the flying fly rendered along one held-out episode (paper Fig. 5b; the wings drawn as the fluid ellipsoids the forces act on).",
        figures: &["trajectories_flight", "snapshots_flight"],
        tables: &["table_flight"],
    },
    SectionSpec {
        id: "behaviour",
        title: "Walking, gait initiation and turning",
        paper: "Sec. 4.2, Figs. 4-5",
        what: "Top-down paths of the thorax against the reference for each evaluation condition (straight walking, turning, gait initiation from rest), and snapshots of the fly.",
        figures: &["trajectories_il", "trajectories_ppo", "snapshots_table1_v3_psi0", "snapshots_gait_initiation", "snapshots_turning_demo"],
        tables: &[],
    },
    SectionSpec {
        id: "representation",
        title: "Neural representation",
        paper: "Sec. 4.3, Figs. 6 and 8, App. E",
        what: "The composite episode (walk, slow down, the slowest walk the expert's drive reaches for the paper's pause, speed up, turn, walk) in rendered snapshots, and the reduced representation intensity of every neuron over it (PCA over channels, clipped and normalised, stratified by super_class, ordered by the Fiedler vector), for FlyGM and the Erdos-Renyi control, and the layout shaded by intensity at 200 ms.",
        figures: &["snapshots_composite", "fig6a_layout_intensity", "fig6c_representation_flygm", "fig8_representation_erdos_renyi"],
        tables: &[],
    },
    SectionSpec {
        id: "snn",
        title: "Spiking baseline",
        paper: "App. F",
        what: "The SNN baseline under the conditions of Table 1.",
        figures: &[],
        tables: &["table_snn"],
    },
    SectionSpec {
        id: "ablation",
        title: "Ablations of edge weights and descriptors",
        paper: "App. G",
        what: "FlyGM with and without synaptic weights and with shared or no per-neuron descriptors, under the conditions of Table 1.",
        figures: &[],
        tables: &["table_ablation"],
    },
    SectionSpec {
        id: "vision",
        title: "Binocular vision",
        paper: "Sec. 4 and App. B (the observation's eye images)",
        what: "FlyGM with and without the eye images under the conditions of Table 1 (our ablation; the paper reports vision on only). Made where the dataset has the eye images (rollouts.walk.vision.enabled) and il trains flygm_no_vision.",
        figures: &[],
        tables: &["table_vision"],
    },
    SectionSpec {
        id: "gnn",
        title: "Standard GNN baselines",
        paper: "App. H",
        what: "FlyGM against standard GNN layers on the same graph: Eval KL and average return.",
        figures: &[],
        tables: &["table_gnn"],
    },
    SectionSpec {
        id: "kinematics",
        title: "Joint kinematics",
        paper: "App. (Fig. 7)",
        what: "Coxa joint angles and actuator commands over several gait cycles, with phase lines at the left front coxa's troughs, for FlyGM and the expert.",
        figures: &["fig7_coxa_flygm", "fig7_coxa_expert"],
        tables: &[],
    },
];

/// A section with what this run made for it.
#[derive(Debug, Clone)]
pub struct Section<'a> {
    /// The outline entry (for "Other results", a synthetic one).
    pub spec: SectionSpec,
    /// Figures present, in outline order.
    pub figures: Vec<&'a Figure>,
    /// Tables present, in outline order.
    pub tables: Vec<&'a TableItem>,
    /// Outline items this run did not produce (`Fig. stem` / `table name`).
    pub missing: Vec<String>,
    /// Facts from the study's records shown under the heading (e.g. the graph's size).
    pub facts: Vec<String>,
}

const OTHER: SectionSpec = SectionSpec { id: "other", title: "Other results", paper: "not in the paper's outline", what: "Figures and tables this run made that the outline above does not place.", figures: &[], tables: &[] };

/// The outline filled from `study`.
pub fn sections(study: &Study) -> Vec<Section<'_>> {
    let mut out = Vec::new();
    for spec in OUTLINE {
        let figures: Vec<&Figure> = spec.figures.iter().filter_map(|s| study.figures.iter().find(|f| f.stem == *s)).collect();
        let tables: Vec<&TableItem> = spec.tables.iter().filter_map(|n| study.tables.iter().find(|t| t.table.name == *n)).collect();
        let mut missing: Vec<String> = spec.figures.iter().filter(|s| !study.figures.iter().any(|f| f.stem == **s)).map(|s| format!("figure {s}")).collect();
        missing.extend(spec.tables.iter().filter(|n| !study.tables.iter().any(|t| t.table.name == **n)).map(|n| format!("table {n}")));
        let facts = if spec.id == "connectome" { connectome_facts(study) } else { Vec::new() };
        out.push(Section { spec: *spec, figures, tables, missing, facts });
    }
    let placed = |stem: &str| OUTLINE.iter().any(|s| s.figures.contains(&stem) || s.tables.contains(&stem));
    let figures: Vec<&Figure> = study.figures.iter().filter(|f| !placed(&f.stem)).collect();
    let tables: Vec<&TableItem> = study.tables.iter().filter(|t| !placed(&t.table.name)).collect();
    if !figures.is_empty() || !tables.is_empty() {
        out.push(Section { spec: OTHER, figures, tables, missing: Vec::new(), facts: Vec::new() });
    }
    out
}

/// The graph's size and source from the connectome stage's `stats.json`.
fn connectome_facts(study: &Study) -> Vec<String> {
    let s = &study.connectome_stats;
    let n = |k: &str| s[k].as_u64().map_or("not recorded".to_string(), thousands);
    let mut facts = vec![format!("Data source: {}; {} neurons, {} edges.", study.data_source(), n("neurons"), n("edges"))];
    if let Some(flow) = s["neurons_by_flow"].as_object() {
        let parts: Vec<String> = flow.iter().map(|(k, v)| format!("{k} {}", v.as_u64().map_or("?".to_string(), thousands))).collect();
        facts.push(format!("Neurons by flow: {}.", parts.join(", ")));
    }
    if let Some(v) = s["source"]["version"].as_str() {
        facts.push(format!("Source tables: {v}."));
    }
    facts
}

/// `139255` -> `139,255`.
pub fn thousands(n: u64) -> String {
    let d = n.to_string();
    let mut s = String::new();
    for (i, c) in d.chars().enumerate() {
        if i > 0 && (d.len() - i) % 3 == 0 {
            s.push(',');
        }
        s.push(c);
    }
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn thousands_groups_digits() {
        assert_eq!((super::thousands(7), super::thousands(1246), super::thousands(139255)), ("7".into(), "1,246".into(), "139,255".into()));
    }
}
