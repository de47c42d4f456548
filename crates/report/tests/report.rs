//! The report from a hand-made study: the paper's order, gaps named, nothing dropped, the
//! differences read from the configuration, and only the timing block changing with wall times.

use flypipe_report::build_info::BuildInfo;
use flypipe_report::experiments::{Definition, ExperimentResult};
use flypipe_report::markdown::without_timing;
use flypipe_report::provenance::Provenance;
use flypipe_report::{html, markdown, Figure, Report, Study, TableItem};
use flypipe_tables::{Better, Group, MetricRow, Table, Value};
use serde_json::json;

fn instance(name: &str, stage: &str, params: serde_json::Value, wall: f64) -> Provenance {
    serde_json::from_value(json!({
        "instance": name, "key": format!("{stage}0123456789abcdef"), "output_hash": "aa".repeat(32),
        "record": {"stage": stage, "matrix": {"model": "flygm", "seed": 0}, "code": {"hash": "cc".repeat(32)}, "params": params,
                   "inputs": {"rollouts": "bb".repeat(32)}, "env": {"flygym": "1.2.1", "mujoco": "3.17.0"}},
        "started_unix": 100.0, "finished_unix": 100.0 + wall, "wall_s": wall, "metrics": {"data_source": "neuromechfly-hybrid-cpg-expert"}
    }))
    .unwrap()
}

fn study(wall: f64) -> Study {
    let png = b"\x89PNG\r\n\x1a\nnot really".to_vec();
    let table = Table {
        name: "table1_topologies".into(),
        columns: vec!["v = 2".into()],
        column_better: vec![],
        groups: vec![Group { label: "FlyGM".into(), rows: vec![MetricRow { metric: "Angle err ↓".into(), cells: vec![Some(Value { mean: 12.5, std: None })], compare: None, better: Better::Lower, digits: 1 }] }],
        caption: "Table 1 <synthetic>".into(),
    };
    Study {
        profile: "toy".into(),
        instances: vec![
            instance("il[model=flygm,seed=0]", "il", json!({"flygm": {"channels": 8, "rounds": 4, "enc_dim": 8}, "mlp": {"hidden": [64]}, "train": {"lr": 0.003, "epochs": 8}}), wall),
            instance("figures", "figures", json!({}), 1.0),
        ],
        figures: vec![
            Figure { stem: "fig3a_il_total_loss".into(), what: "IL loss".into(), png: png.clone(), made_by: "figures".into() },
            Figure { stem: "extra_plot".into(), what: "something new".into(), png, made_by: "figures".into() },
        ],
        tables: vec![TableItem { table, made_by: "tables".into() }],
        connectome_stats: json!({"data_source": "synthetic", "neurons": 300, "edges": 1246}),
        calibration: json!({"speed_scale": 0.5, "yaw_scale": 0.25, "grid": [[1.0, 0.0], [1.5, 1.0]]}),
        build: BuildInfo { commit: Some("abc".into()), dirty: true, crates: vec![("tch".into(), "0.26.0".into())] },
        experiments: vec![],
    }
}

fn experiment(name: &str, found: &[&str], not_run: &[&str], metrics: &[&str]) -> ExperimentResult {
    let def: Definition = serde_json::from_value(json!({
        "name": name, "file": format!("experiments/{name}.yaml"), "question": format!("Does {name} <hold>?"), "profile": "demo",
        "finding": "docs/findings/x.md", "overrides": ["il.train: {lr: 0.001}"], "metrics": metrics, "command": format!("./flypipe -e {name} run"),
        "lock": if found.is_empty() { serde_json::Value::Null } else { json!(format!("pipeline.demo.{name}.lock")) },
        "instances": found.iter().chain(not_run).collect::<Vec<_>>(), "found": found, "missing": [], "not_run": not_run
    }))
    .unwrap();
    let instances = found
        .iter()
        .map(|n| {
            let mut p = instance(n, "il", json!({}), 5.0);
            p.metrics = json!({"closed_loop_survival": 0.9375, "updates": 11000, "fit_r2": {"joints": 0.97123}});
            p
        })
        .collect();
    ExperimentResult { def, instances }
}

#[test]
fn each_named_experiment_has_its_results_or_its_command() {
    let mut s = study(10.0);
    s.experiments = vec![experiment("ran", &["il[model=mlp,seed=0]"], &["il[model=mlp,seed=1]"], &["closed_loop_survival", "fit_r2.joints", "absent"]), experiment("fresh", &[], &["il[model=mlp,seed=0]"], &[])];
    let r = Report::new(&s);
    let md = markdown::render(&r);
    assert!(md.contains("## Named experiments"), "{md}");
    assert!(md.contains("### `ran`: Does ran <hold>?"), "{md}");
    assert!(md.contains("| Instance | Key | closed_loop_survival | fit_r2.joints | absent |"), "{md}");
    assert!(md.contains("| il[model=mlp,seed=0] | il0123456789 | 0.9375 | 0.9712 | — |"), "{md}");
    assert!(md.contains("1 of 2 instances in the cache (its last run: `pipeline.demo.ran.lock`); not run yet: il[model=mlp,seed=1]. Run it with `./flypipe -e ran run`."), "{md}");
    assert!(md.contains("0 of 1 instance in the cache; not run yet: il[model=mlp,seed=0]. Run it with `./flypipe -e fresh run`."), "{md}");
    assert!(md.contains("Overrides: `il.train: {lr: 0.001}`."), "{md}");
    let h = html::render(&r);
    assert!(h.contains("<section id=\"experiments\">") && h.contains("<a href=\"#experiments\">"), "the page has the section and its link");
    assert!(h.contains("<h3 id=\"experiment-ran\"><code>ran</code>: Does ran &lt;hold&gt;?</h3>"), "escaped");
    assert!(h.contains("<td>0.9375</td>"));
    // Without a metrics list, every scalar metric is a column; no experiments, no section.
    let all = experiment("all", &["il[model=mlp,seed=0]"], &[], &[]);
    assert_eq!(all.columns(), ["closed_loop_survival", "fit_r2.joints", "updates"]);
    assert!(!markdown::render(&Report::new(&study(10.0))).contains("Named experiments"));
}

#[test]
fn sections_follow_the_paper_and_name_their_gaps() {
    let s = study(10.0);
    let r = Report::new(&s);
    let ids: Vec<&str> = r.sections.iter().map(|s| s.spec.id).collect();
    assert_eq!(&ids[..4], ["connectome", "imitation", "ppo", "control"]);
    assert_eq!(ids.last(), Some(&"other"), "a figure outside the outline is kept");
    let connectome = &r.sections[0];
    assert_eq!(connectome.missing, ["figure fig2a_superclass_graph", "figure fig2b_layout"]);
    assert!(connectome.facts[0].contains("synthetic; 300 neurons, 1,246 edges"), "{:?}", connectome.facts);
    let control = r.sections.iter().find(|s| s.spec.id == "control").unwrap();
    assert_eq!((control.tables.len(), control.missing.clone()), (1, vec!["table table1_topologies_il".to_string()]));
}

#[test]
fn differences_come_from_the_configuration() {
    let s = study(10.0);
    let r = Report::new(&s);
    let get = |a: &str| r.differences.iter().find(|d| d.aspect == a).unwrap_or_else(|| panic!("no {a}"));
    assert!(!get("Connectome").same && get("Connectome").ours.contains("never FlyWire"));
    assert!(!get("Connectome").ours.contains("unreachable"), "stats without the hop counts: no claim");
    // Efferent neurons without an input path are named; none unreachable: nothing is said.
    for (hops, said) in [(json!({"1": 13, "2": 3, "unreachable": 5}), Some("5 of its 21 efferent neurons are unreachable")), (json!({"1": 17, "2": 4, "unreachable": 0}), None)] {
        let mut s = study(10.0);
        s.connectome_stats["efferent_hops_from_afferent"] = hops;
        let r = Report::new(&s);
        let ours = &r.differences.iter().find(|d| d.aspect == "Connectome").unwrap().ours;
        match said {
            Some(t) => assert!(ours.contains(t), "{ours}"),
            None => assert!(!ours.contains("unreachable"), "{ours}"),
        }
    }
    assert_eq!(get("FlyGM size").ours, "8 channels, 4 rounds, d_enc = 8");
    // The graph operator: the paper's sum unless the configuration divides by the in-degree.
    assert!(get("Graph operator").same && get("Graph operator").ours.contains("sums"), "{:?}", get("Graph operator").ours);
    let mut s = study(10.0);
    let il = s.instances.iter_mut().find(|p| p.record.stage == "il").unwrap();
    il.record.params = serde_json::from_value(json!({"flygm": {"channels": 8, "operator": {"rows": "in_degree"}}})).unwrap();
    let r2 = Report::new(&s);
    let op = r2.differences.iter().find(|d| d.aspect == "Graph operator").unwrap();
    assert!(!op.same && op.ours.contains("in-degree"), "{:?}", op.ours);
    assert!(get("Command grid").ours.contains("v x 0.500, psi x 0.250) = (1.00, 0.00), (1.50, 1.00)"), "{}", get("Command grid").ours);
    assert!(get("Body and simulator").ours.contains("flygym 1.2.1 in MuJoCo 3.17.0"));
    assert_eq!(get("Sensory input").ours, "not recorded", "no rollouts instance, no claim about vision");
    // The eye images, on and off, as the rollouts instance ran them.
    let mut s = study(10.0);
    let vision = |on: bool| json!({"walk": {"vision": {"enabled": on, "render_px": 32, "out_px": 16}}});
    s.instances.push(instance("rollouts", "rollouts", vision(true), 1.0));
    let r = Report::new(&s);
    let seen = &r.differences.iter().find(|d| d.aspect == "Sensory input").unwrap().ours;
    assert!(seen.contains("binocular vision") && seen.contains("32 x 32 RGB per eye") && seen.contains("16 x 16 gray"), "{seen}");
    s.instances.last_mut().unwrap().record.params = serde_json::from_value(vision(false)).unwrap();
    let r = Report::new(&s);
    assert!(r.differences.iter().find(|d| d.aspect == "Sensory input").unwrap().ours.contains("vision off"));
    // The clock row says which clock the observation held, and calls the feedback clock a leak.
    let clock_row = |s: &Study| Report::new(s).differences.iter().find(|d| d.aspect == "Clock in the observation").map(|d| (d.ours.clone(), d.same)).unwrap();
    assert!(clock_row(&s).0.contains("walk.clock_obs: off") && clock_row(&s).1, "{:?}", clock_row(&s));
    for (c, words) in [("command", "open-loop drive alone"), ("feedback", "handed part of their steering")] {
        s.instances.last_mut().unwrap().record.params = serde_json::from_value(json!({"walk": {"clock_obs": c, "vision": {"enabled": false}}})).unwrap();
        let (ours, same) = clock_row(&s);
        assert!(ours.contains(&format!("walk.clock_obs: {c}")) && ours.contains(words) && !same, "{c}: {ours}");
    }
}

#[test]
fn html_is_self_contained_and_only_timings_vary() {
    let (a, b) = (study(10.0), study(99.0));
    let (ra, rb) = (Report::new(&a), Report::new(&b));
    let (ha, hb) = (html::render(&ra), html::render(&rb));
    assert!(ha.contains("<img alt=\"IL loss\" src=\"data:image/png;base64,iVBORw0KGgpub3QgcmVhbGx5\""), "figures are inlined");
    assert!(ha.contains("Table 1 &lt;synthetic&gt;") && !ha.contains("<synthetic>"), "text is escaped");
    assert!(ha.contains("abc (with uncommitted changes)"));
    assert!(!ha.contains("http://") && !ha.contains("https://"));
    assert_ne!(ha, hb);
    assert_eq!(without_timing(&ha), without_timing(&hb));
    let (ma, mb) = (markdown::render(&ra), markdown::render(&rb));
    assert!(ma.contains("![IL loss](figures/fig3a_il_total_loss.png)") && ma.contains("| il | 1 | 10.0 s |"), "{ma}");
    assert_eq!(without_timing(&ma), without_timing(&mb));
}

/// The flight row says whether the legs are retracted, from `flight_rollouts.body.leg_tuck`.
#[test]
fn the_flight_row_reads_the_legs_from_the_configuration() {
    let row = |tuck: serde_json::Value| {
        let mut s = study(1.0);
        s.instances.push(instance("flight_rollouts", "flight_rollouts", json!({"body": {"leg_tuck": tuck}, "task": {"duration": 0.6, "control_step": 0.0002}, "commands": []}), 1.0));
        let d = flypipe_report::differs::differences(&s);
        d.into_iter().find(|d| d.aspect == "Flight body and expert").expect("a flight row").ours
    };
    let tripod = row(json!([]));
    assert!(tripod.contains("legs rigid in flygym's tripod pose, not retracted") && tripod.contains("0.6 s episodes"), "{tripod}");
    let tuck = row(json!([{"joint": "joint_LFTibia", "deg": 140.0}, {"joint": "joint_RFTibia", "deg": 140.0}]));
    assert!(tuck.contains("legs rigid in a flight tuck (2 joint angles set)") && !tuck.contains("not retracted"), "{tuck}");
}
