//! Stage `figures`: the paper's figures that the study's outputs support so far, each as PNG and
//! SVG (`flypipe_figures`; the same bytes on every run).
//!
//! Inputs: every `il` instance (`il_steps.parquet`, `il.json`), every `ppo` instance
//! (`ppo_updates.parquet`), every `eval` instance (`eval.json`, `trajectories.parquet`) and
//! `eval_expert` (its trajectories). Links neither libtorch nor MuJoCo.
//!
//! Outputs:
//! - `fig2a_superclass_graph`, `fig2b_layout`: Fig. 2, the aggregated synapse graph by
//!   (flow, super_class, hemisphere) and the `layout` stage's ForceAtlas2 positions with the
//!   connections over 25 synapses, coloured by flow;
//! - `fig3a_il_total_loss`, `fig3b_il_mu_mse`: Fig. 3, the IL curves across topologies (FlyGM,
//!   DP rewiring, Erdos-Renyi, MLP; per update, smoothed over 25 updates; mean and std over seeds);
//! - `fig3c_ppo_return`: the PPO curves beside them (mean episode return per iteration, every model);
//! - `trajectories_il`, `trajectories_ppo`: top-down thorax paths against the reference, one panel
//!   per evaluation condition (its first episode; the first seed), FlyGM, MLP and the expert;
//! - `fig7_coxa_flygm`, `fig7_coxa_expert`: Fig. 7, coxa angles and commands of the six legs over
//!   the first episode of the slow straight condition (FlyGM after IL + PPO, first seed; the
//!   expert), phase lines at the left front coxa's troughs;
//! - `fig6c_representation_flygm`, `fig8_representation_erdos_renyi`: Figs. 6c and 8, the reduced
//!   representation intensity of the sampled neurons over the episode `eval` recorded
//!   (`neuron_states.safetensors`; `flypipe_repr::analyse` with `params.representation`);
//! - `fig6a_layout_intensity`: Fig. 6a, the layout with FlyGM's neurons shaded by their
//!   representation intensity at 200 ms (or the episode's last step, if it ended before);
//! - `snapshots_{condition}`: strips of the fly rendered offscreen by the `snapshots` stage at
//!   evenly spaced moments of each listed condition's first episode (the expert and the listed
//!   policies; paper Figs. 4-6b);
//! - `trajectories_flight`: flight (issue 38) from the `flight_il` and `flight_ppo` instances:
//!   per commanded speed the first held-out episode of FlyGM and the MLP (first seed, after IL
//!   and after IL + PPO) and the expert, top-down and from the side (height), against the
//!   reference;
//! - `snapshots_flight`: Fig. 5b, the flying fly rendered by `flight_snapshots` along the first
//!   held-out episode of its straight-flight command (the expert and the listed
//!   policies);
//! - `figures.json`: what each figure shows and its data source.

use anyhow::{Context, Result};
use flypipe_figures::curves::{smooth, Chart, Curve};
use flypipe_figures::connectome::{aggregate, load_neurons, load_positions, load_synapses, ForceLayout, SynapseGraph, LAYOUT_MIN_SYNAPSES};
use flypipe_figures::gait::{Coxa, DOFS_PER_LEG, LEGS};
use flypipe_figures::representation::{read_states, Representation};
use flypipe_figures::snapshots::{Cell, Row as SnapRow, Strips};
use serde::Deserialize;
use flypipe_figures::style::{save, SIZE};
use flypipe_figures::table::Columns;
use flypipe_figures::trajectory::{Path2, Trajectories};
use flypipe_stage::{read_json, write_json, Input};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

/// Fig. 3's models, in the paper's legend order, with its labels.
const TOPOLOGIES: [(&str, &str); 4] = [("flygm", "FlyGM"), ("erdos_renyi", "ER-Random"), ("rewired", "Rewired"), ("mlp", "MLP")];

/// Models whose paths are drawn (the expert is added).
const PATH_MODELS: [(&str, &str); 2] = [("flygm", "FlyGM"), ("mlp", "MLP")];


/// Per model, the `(x, y)` series of each seed from `file` in that stage's instances.
fn runs(inputs: &[Input], file: &str, x: &str, y: &str, w: usize) -> Result<BTreeMap<String, Vec<(Vec<f64>, Vec<f64>)>>> {
    let mut out: BTreeMap<String, Vec<(Vec<f64>, Vec<f64>)>> = BTreeMap::new();
    let mut sorted: Vec<&Input> = inputs.iter().collect();
    sorted.sort_by_key(|i| (i.model().to_string(), i.seed()));
    for i in sorted {
        let path = i.dir.join(file);
        let c = Columns::read(&path)?;
        let (xs, ys) = (c.get(x).with_context(|| path.display().to_string())?, c.get(y).with_context(|| path.display().to_string())?);
        out.entry(i.model().to_string()).or_default().push((xs.to_vec(), if w > 1 { smooth(ys, w) } else { ys.to_vec() }));
    }
    Ok(out)
}

/// Per condition, the path of `checkpoint`'s first episode in a `trajectories.parquet`, and
/// whether it survived (from the same file: a path shorter than the horizon fell).
fn paths(file: &Path, checkpoint: &str, horizon: usize) -> Result<BTreeMap<String, (Vec<(f64, f64)>, Vec<(f64, f64)>, bool)>> {
    let c = Columns::read(file)?;
    let (ck, cond) = (c.text("checkpoint")?, c.text("condition")?);
    let (x, y, rx, ry) = (c.get("thorax_x_mm")?, c.get("thorax_y_mm")?, c.get("ref_x_mm")?, c.get("ref_y_mm")?);
    let mut out: BTreeMap<String, (Vec<(f64, f64)>, Vec<(f64, f64)>, bool)> = BTreeMap::new();
    for k in 0..ck.len() {
        if ck[k] != checkpoint {
            continue;
        }
        let e = out.entry(cond[k].clone()).or_default();
        e.0.push((x[k], y[k]));
        e.1.push((rx[k], ry[k]));
    }
    for e in out.values_mut() {
        e.2 = e.0.len() >= horizon;
    }
    Ok(out)
}

/// Lays out `snapshots.json`'s strips (stage `snapshots` or `flight_snapshots`), one figure per
/// condition, rows in the stage's order, its file stem and title from `name(condition)`; returns
/// each stem and what it shows.
fn snapshot_strips(dir: &Path, out: &Path, note: &str, name: impl Fn(&str) -> (String, String)) -> Result<Vec<(String, String)>> {
    let rec = read_json(&dir.join("snapshots.json"))?;
    let size = (rec["size"][0].as_u64().unwrap_or(0) as u32, rec["size"][1].as_u64().unwrap_or(0) as u32);
    let strips = rec["strips"].as_array().context("snapshots.json: no `strips`")?;
    let mut conditions: Vec<&str> = Vec::new();
    for s in strips {
        let c = s["condition"].as_str().context("snapshots.json: a strip without `condition`")?;
        if !conditions.contains(&c) {
            conditions.push(c);
        }
    }
    let dt_ms = rec["control_dt_s"].as_f64().context("snapshots.json: control_dt_s")? * 1000.0;
    let source = rec["data_source"].as_str().unwrap_or("not recorded");
    let mut made = Vec::new();
    for c in conditions {
        let mut t_ms = Vec::new();
        let mut rows = Vec::new();
        for s in strips.iter().filter(|s| s["condition"] == c) {
            let frames = s["frames"].as_array().context("snapshots.json: a strip without `frames`")?;
            t_ms = frames.iter().map(|f| f["t_ms"].as_f64().unwrap_or(0.0)).collect();
            let cells = frames
                .iter()
                .map(|f| match f["file"].as_str() {
                    Some(file) => flypipe_figures::snapshots::read_png_rgb(&dir.join(file)).map(|(width, height, rgb)| Cell::Frame { width, height, rgb }),
                    None => Ok(Cell::Ended),
                })
                .collect::<Result<Vec<_>>>()?;
            let survived = s["survived"].as_bool().unwrap_or(false);
            let ended_at_ms = (!survived).then(|| s["steps_run"].as_f64().unwrap_or(0.0) * dt_ms);
            rows.push(SnapRow { label: s["label"].as_str().unwrap_or("?").to_string(), ended_at_ms, cells });
        }
        let (stem, title) = name(c);
        let fig = Strips { title, t_ms, rows, note: format!("rendered offscreen (MuJoCo through EGL); {source}; {note}"), frame: size };
        save(&fig, out, &stem, fig.size())?;
        made.push((stem, format!("rendered snapshots of the fly at evenly spaced moments of the first episode of {c}: the expert and each listed policy")));
    }
    Ok(made)
}

/// The stage's parameters.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// App. E's analysis (Figs. 6 and 8).
    representation: flypipe_repr::Params,
}

/// Figs. 6c and 7: which model makes which figure.
const REPRESENTATIONS: [(&str, &str, &str); 2] = [("flygm", "fig6c_representation_flygm", "FlyGM"), ("erdos_renyi", "fig8_representation_erdos_renyi", "Erdos-Renyi control")];

/// The condition Fig. 7 shows (paper: "stable walking"), and at most how many steps of it.
const COXA_CONDITION: &str = "table1_v2_psi0";
const COXA_MAX_STEPS: usize = 250;

/// Fig. 7's signals: the first episode of `condition` for `checkpoint` in a `trajectories.parquet`
/// (`None` if it has none), the first `max_steps` steps.
fn coxa(file: &Path, checkpoint: &str, condition: &str, control_dt_s: f64, max_steps: usize, title: String, note: String) -> Result<Option<Coxa>> {
    let c = Columns::read(file)?;
    let (ck, cond, ep, t) = (c.text("checkpoint")?, c.text("condition")?, c.get("episode")?, c.get("t")?);
    let rows: Vec<usize> = (0..ck.len()).filter(|&k| ck[k] == checkpoint && cond[k] == condition).collect();
    let Some(&first) = rows.first() else { return Ok(None) };
    let rows: Vec<usize> = rows.into_iter().filter(|&k| ep[k] == ep[first]).take(max_steps).collect();
    let mut angle = Vec::new();
    let mut command = Vec::new();
    for (l, leg) in LEGS.iter().enumerate() {
        let q = c.get(&format!("q_joint_{leg}Coxa")).with_context(|| file.display().to_string())?;
        let a = c.get(&format!("a_{}", l * DOFS_PER_LEG)).with_context(|| file.display().to_string())?;
        angle.push(rows.iter().map(|&k| q[k]).collect());
        command.push(rows.iter().map(|&k| a[k]).collect());
    }
    Ok(Some(Coxa { title, t_ms: rows.iter().map(|&k| (t[k] + 1.0) * control_dt_s * 1000.0).collect(), angle, command, note }))
}

/// Flight paths: per command, the first episode of `flyer` in a flight `trajectories.parquet`,
/// top-down (x, y) and from the side (x, z), with the reference's, and whether it flew the
/// whole `horizon`.
type FlightPaths = Vec<(f64, [Vec<(f64, f64)>; 4], bool)>;

fn flight_paths(file: &Path, flyer: &str, horizon: usize) -> Result<FlightPaths> {
    let c = Columns::read(file).with_context(|| format!("reading {}", file.display()))?;
    let (who, ep, speed) = (c.text("flyer")?, c.get("episode")?, c.get("speed_mm_s")?);
    let [x, y, z, rx, ry, rz] = ["x", "y", "z", "ref_x", "ref_y", "ref_z"].map(|n| c.get(n));
    let (x, y, z, rx, ry, rz) = (x?, y?, z?, rx?, ry?, rz?);
    // Per speed, the first episode seen; its rows only.
    let mut out: FlightPaths = Vec::new();
    let mut first: Vec<(f64, f64)> = Vec::new();
    for r in (0..who.len()).filter(|&r| who[r] == flyer) {
        let k = match first.iter().position(|f| f.0 == speed[r]) {
            Some(k) => k,
            None => {
                first.push((speed[r], ep[r]));
                out.push((speed[r], Default::default(), false));
                first.len() - 1
            }
        };
        if first[k].1 != ep[r] {
            continue;
        }
        let o = &mut out[k];
        o.1[0].push((x[r], y[r]));
        o.1[1].push((rx[r], ry[r]));
        o.1[2].push((x[r], z[r]));
        o.1[3].push((rx[r], rz[r]));
        o.2 = o.1[0].len() >= horizon;
    }
    Ok(out)
}

fn main() {
    flypipe_stage::run(|job| {
        let params: Params = job.params()?;
        let out = job.out_dir();
        let mut made = serde_json::Map::new();
        let mut sources = std::collections::BTreeSet::new();
        for i in job.inputs("il") {
            if let Some(s) = read_json(&i.dir.join("il.json"))?["data_source"].as_str() {
                sources.insert(s.to_string());
            }
        }
        let note = format!("profile {}", job.profile);

        // Fig. 2: the aggregated synapse graph and the force-directed layout.
        let connectome_dir = job.input("connectome")?;
        let stats = read_json(&connectome_dir.join("stats.json"))?;
        let graph_source = stats["data_source"].as_str().unwrap_or("not recorded").to_string();
        let neurons = load_neurons(connectome_dir)?;
        let synapses = load_synapses(connectome_dir)?;
        let graph_note = format!("{graph_source} connectome, {} neurons; {note}", neurons.len());
        SynapseGraph::new(aggregate(&neurons, &synapses)?, &graph_note).save(out, "fig2a_superclass_graph", (1400, 1000))?;
        made.insert("fig2a_superclass_graph".into(), json!({"what": format!("paper Fig. 2a: the aggregated synapse graph, groups by flow, super_class and hemisphere (node area: neurons; edge width and shade: synapses), {graph_source} connectome")}));
        let layout_in = job.inputs("layout").first().context("stage figures: deps must include layout")?;
        let positions = load_positions(&layout_in.dir.join("layout.parquet"))?;
        let kept = synapses.above(LAYOUT_MIN_SYNAPSES);
        let mut fig2b = ForceLayout::new(&positions, &neurons.flow, &kept);
        fig2b.note = format!("{graph_source} connectome; connections over {LAYOUT_MIN_SYNAPSES} synapses: {}; {note}", kept.len());
        fig2b.save(out, "fig2b_layout", 1600)?;
        made.insert("fig2b_layout".into(), json!({"what": format!("paper Fig. 2b: ForceAtlas2 layout of every neuron over its weighted connections (stage layout), the {} connections over {LAYOUT_MIN_SYNAPSES} synapses coloured by the presynaptic neuron's flow, {graph_source} connectome", kept.len())}));

        // Fig. 3: IL curves across topologies.
        for (stem, column, what) in [("fig3a_il_total_loss", "loss", "IL total loss"), ("fig3b_il_mu_mse", "mu_mse", "IL mu MSE")] {
            let by_model = runs(job.inputs("il"), "il_steps.parquet", "update", column, 25)?;
            let curves: Vec<Curve> = TOPOLOGIES.iter().filter_map(|(m, label)| by_model.get(*m).and_then(|r| Curve::over_runs(label, r))).collect();
            if curves.is_empty() {
                continue;
            }
            let chart = Chart { title: format!("{what} across topologies"), x_label: "update".into(), y_label: what.into(), log_y: true, curves, note: note.clone() };
            save(&chart, out, stem, SIZE)?;
            made.insert(stem.into(), json!({"what": format!("paper Fig. 3: {what} per update (moving mean over 25), mean and std over seeds"), "models": TOPOLOGIES.map(|t| t.0)}));
        }

        // PPO curves.
        let by_model = runs(job.inputs("ppo"), "ppo_updates.parquet", "env_steps", "mean_return", 1)?;
        let curves: Vec<Curve> = by_model.iter().filter_map(|(m, r)| Curve::over_runs(m, r)).collect();
        if !curves.is_empty() {
            let chart = Chart { title: "PPO: mean episode return".into(), x_label: "environment steps".into(), y_label: "return".into(), log_y: false, curves, note: note.clone() };
            save(&chart, out, "fig3c_ppo_return", SIZE)?;
            made.insert("fig3c_ppo_return".into(), json!({"what": "PPO after IL: mean return of the episodes ended in each iteration, mean and std over seeds"}));
        }

        // Trajectories: the first seed of each path model, and the expert.
        let expert_dir = job.input("eval_expert")?;
        let expert = read_json(&expert_dir.join("eval.json"))?;
        let horizon = expert["horizon_steps"].as_u64().unwrap_or(0) as usize;
        let expert_paths = paths(&expert_dir.join("trajectories.parquet"), "expert", horizon)?;
        for checkpoint in ["il", "ppo"] {
            let mut per_model = Vec::new();
            for (m, label) in PATH_MODELS {
                if let Some(i) = Input::first_seed(job.inputs("eval"), m) {
                    per_model.push((label.to_string(), paths(&i.dir.join("trajectories.parquet"), checkpoint, horizon)?));
                }
            }
            per_model.push(("Expert".to_string(), expert_paths.clone()));
            let conditions: Vec<String> = expert["conditions"].as_array().map(|a| a.iter().filter_map(|c| c["name"].as_str().map(str::to_string)).collect()).unwrap_or_default();
            let panels: Vec<(String, Vec<Path2>)> = conditions
                .iter()
                .filter(|c| !c.ends_with("_mirrored"))
                .map(|c| {
                    let ps = per_model
                        .iter()
                        .filter_map(|(label, m)| m.get(c).map(|(xy, r, s)| Path2 { label: label.clone(), xy: xy.clone(), reference: r.clone(), survived: *s }))
                        .collect();
                    (c.clone(), ps)
                })
                .collect();
            let stem = format!("trajectories_{checkpoint}");
            let fig = Trajectories { title: format!("Thorax paths after {} (grey: reference; x: termination; {note})", if checkpoint == "il" { "IL" } else { "IL + PPO" }), panels, axes: ("x (mm)".into(), "y (mm)".into()) };
            save(&fig, out, &stem, (1200, 800))?;
            made.insert(stem, json!({"what": "top-down thorax paths against the reference, first episode of each condition, first seed"}));
        }
        // Flight: the first held-out episode per command of FlyGM and the MLP (first seed) and the expert.
        let flights = job.inputs("flight_il");
        if let Some(first) = flights.iter().min_by_key(|i| i.seed()) {
            let rec = read_json(&first.dir.join("flight_il.json"))?;
            let horizon = rec["horizon_steps"].as_u64().context("flight_il.json has no horizon_steps")? as usize;
            let mut flyers: Vec<(String, FlightPaths)> = Vec::new();
            for (m, label) in PATH_MODELS {
                if let Some(i) = Input::first_seed(flights, m) {
                    flyers.push((format!("{label} after IL (seed {})", i.seed()), flight_paths(&i.dir.join("trajectories.parquet"), "policy", horizon)?));
                }
                if let Some(i) = Input::first_seed(job.inputs("flight_ppo"), m) {
                    flyers.push((format!("{label} after IL + PPO (seed {})", i.seed()), flight_paths(&i.dir.join("trajectories.parquet"), "policy", horizon)?));
                }
            }
            flyers.push(("Expert".into(), flight_paths(&first.dir.join("trajectories.parquet"), "expert", horizon)?));
            let mut panels: Vec<(String, Vec<Path2>)> = Vec::new();
            let speeds: Vec<f64> = flyers.last().map(|f| f.1.iter().map(|p| p.0).collect()).unwrap_or_default();
            for (view, (a, b)) in [("top view", (0, 1)), ("side view", (2, 3))] {
                for &v in &speeds {
                    let ps = flyers
                        .iter()
                        .filter_map(|(label, f)| f.iter().find(|p| p.0 == v).map(|p| Path2 { label: label.clone(), xy: p.1[a].clone(), reference: p.1[b].clone(), survived: p.2 }))
                        .collect();
                    panels.push((format!("{v:.0} mm/s, {view}"), ps));
                }
            }
            let fig = Trajectories {
                title: format!("Flight paths (grey: reference; x: more than 2 cm off, the end; NeuroMechFly with MuJoCo fluid forces, not flybody; {note})"),
                panels,
                axes: ("x (mm)".into(), "y (mm), top view; z (mm), side view".into()),
            };
            save(&fig, out, "trajectories_flight", (1200, 800))?;
            made.insert("trajectories_flight".into(), json!({"what": "flight: the centre of mass against the reference, first held-out episode per command, first seed, top-down and from the side", "data_source": rec["data_source"]}));
        }
        // Fig. 7: coxa kinematics of FlyGM (after IL + PPO, first seed) and the expert.
        let dt = expert["control_dt_s"].as_f64().context("eval_expert's eval.json has no control_dt_s")?;
        let flygm = Input::first_seed(job.inputs("eval"), "flygm");
        let mut drivers = vec![("expert", expert_dir.join("trajectories.parquet"), "expert", "Expert".to_string())];
        if let Some(i) = flygm {
            drivers.insert(0, ("flygm", i.dir.join("trajectories.parquet"), "ppo", format!("FlyGM after IL + PPO (seed {})", i.seed())));
        }
        for (name, file, checkpoint, who) in drivers {
            let title = format!("Coxa angles and commands: {who}, {COXA_CONDITION}");
            let fig_note = format!("first episode, phase lines at LF coxa troughs; {note}");
            if let Some(fig) = coxa(&file, checkpoint, COXA_CONDITION, dt, COXA_MAX_STEPS, title, fig_note)? {
                let stem = format!("fig7_coxa_{name}");
                save(&fig, out, &stem, (1000, 700))?;
                made.insert(stem, json!({"what": format!("paper Fig. 7: coxa joint angles and actuator commands of the six legs, {who}, first episode of {COXA_CONDITION} (first {} ms at most), phase lines at the left front coxa's troughs", (COXA_MAX_STEPS as f64 * dt * 1000.0).round())}));
            }
        }
        // Figs. 6c and 7: the neurons' reduced representation over the recorded episode.
        let nodes = connectome_dir.join("nodes.parquet");
        let super_class = Columns::read(&nodes)?.text("super_class").with_context(|| nodes.display().to_string())?.to_vec();
        for (m, stem, who) in REPRESENTATIONS {
            let Some(i) = job.inputs("eval").iter().filter(|i| i.model() == m && i.dir.join("neuron_states.safetensors").exists()).min_by_key(|i| i.seed()) else { continue };
            let facts = read_json(&i.dir.join("neuron_states.json"))?;
            let (states, [t, n, c]) = read_states(&i.dir.join("neuron_states.safetensors"))?;
            let analysis = flypipe_repr::analyse(&states, t, n, c, &super_class, &params.representation).with_context(|| format!("{}: the App. E analysis", i.instance))?;
            let dt_ms = facts["control_dt_s"].as_f64().context("neuron_states.json: control_dt_s")? * 1000.0;
            let condition = facts["condition"].as_str().unwrap_or("?");
            let ended = if facts["survived"].as_bool() == Some(true) { format!("{t} steps, no fall") } else { format!("fell after {t} steps") };
            let fig = Representation {
                title: format!("Representation intensity: {who} after IL + PPO (seed {}), {condition}", i.seed()),
                note: format!("PCA over {c} channels (explained variance {:.2}), 5-95th percentile clip, {} of {n} neurons by super_class, Fiedler order; {ended}; {note}", analysis.explained_variance, analysis.neurons.len()),
                analysis,
                dt_ms,
            };
            if m == "flygm" {
                // Fig. 6a: the layout shaded by every neuron's intensity at 200 ms. The analysis'
                // intensity covers every neuron (the sampling only picks the heatmap's rows).
                let at = ((0.2 / (dt_ms / 1000.0)).round() as usize).min(t) - 1;
                let shade: Vec<f32> = fig.analysis.intensity[at * n..(at + 1) * n].to_vec();
                let mut fig6a = ForceLayout::new(&positions, &neurons.flow, &kept);
                fig6a.intensity = Some(&shade);
                fig6a.note = format!("FlyGM after IL + PPO, {condition}, intensity at {:.0} ms; {note}", (at + 1) as f64 * dt_ms);
                fig6a.save(out, "fig6a_layout_intensity", 1600)?;
                made.insert("fig6a_layout_intensity".into(), json!({"what": format!("paper Fig. 6a: the layout of Fig. 2b with FlyGM's neurons coloured by flow and shaded by their representation intensity at {:.0} ms of {condition}", (at + 1) as f64 * dt_ms)}));
            }
            save(&fig, out, stem, (1100, 800))?;
            made.insert(stem.into(), json!({"what": format!("paper Fig. {}: reduced neural representation intensity (App. E) of {who} over the first episode of {condition} ({ended}), neurons grouped by super_class and ordered by the Fiedler vector", if m == "flygm" { "6c" } else { "7" })}));
        }
        // Snapshot strips: the frames the `snapshots` stage rendered, one figure per condition.
        if let Some(snap_in) = job.inputs("snapshots").first() {
            for (stem, what) in snapshot_strips(&snap_in.dir, out, &note, |c| (format!("snapshots_{c}"), format!("Snapshots: {c}, first episode")))? {
                made.insert(stem, json!({"what": what}));
            }
        }
        // Flight's strip (paper Fig. 5b), rendered by `flight_snapshots`.
        if let Some(snap_in) = job.inputs("flight_snapshots").first() {
            let speed = read_json(&snap_in.dir.join("snapshots.json"))?["speed_mm_s"].as_f64().context("flight_snapshots: snapshots.json has no speed_mm_s")?;
            let title = format!("Snapshots: straight flight at {speed:.0} mm/s, first held-out episode (NeuroMechFly with MuJoCo fluid forces; not flybody)");
            for (stem, what) in snapshot_strips(&snap_in.dir, out, &note, |_| ("snapshots_flight".to_string(), title.clone()))? {
                made.insert(stem, json!({"what": format!("paper Fig. 5b (flight; NeuroMechFly with MuJoCo fluid forces, the wings drawn as their fluid ellipsoids): {what}")}));
            }
        }
        write_json(&out.join("figures.json"), &json!({"figures": made, "data_sources": sources}))?;
        job.write_metrics(&json!({"data_source": sources.into_iter().collect::<Vec<_>>().join("; "), "figures": made.keys().collect::<Vec<_>>()}))
    })
}
