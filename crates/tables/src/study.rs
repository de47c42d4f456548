//! The study's tables from the records the evaluation and IL stages write: `eval.json` per model
//! and seed (`eval` stage), the expert's `eval.json` (`eval_expert`) and `il.json` per model and
//! seed (`il`). Each table names in its caption the data source, the body, the grid (the paper's
//! commands and the scales that put them on this body), the profile and the seeds.

use crate::paper::{self, display_name, CONDITIONS};
use crate::render::{Better, Group, MetricRow, Table, Value};
use anyhow::{bail, Context, Result};
use serde_json::Value as Json;
use std::collections::BTreeSet;

/// Everything the tables are made from.
pub struct Records {
    /// `eval.json` of every `eval` instance.
    pub evals: Vec<Json>,
    /// `eval.json` of `eval_expert`.
    pub expert: Json,
    /// `il.json` of every `il` instance.
    pub ils: Vec<Json>,
    /// `flight_il.json` of every `flight_il` instance (none where flight did not run).
    pub flights: Vec<Json>,
    /// `flight_ppo.json` of every `flight_ppo` instance.
    pub flight_ppos: Vec<Json>,
    /// The profile the study ran under.
    pub profile: String,
}

fn f(v: &Json, what: &str) -> Result<f64> {
    v.as_f64().with_context(|| format!("{what}: not a number ({v})"))
}

impl Records {
    /// The summary key of each Table 1 column: the walking start at the paper's command,
    /// constant (not a schedule), and for a turn the pool of both directions
    /// (`{name}_both`, where the evaluation ran the mirror image), from the expert's record.
    fn columns(&self) -> Result<Vec<Option<String>>> {
        let conds = self.expert["conditions"].as_array().context("eval_expert eval.json: no `conditions`")?;
        Ok(CONDITIONS
            .iter()
            .map(|&(v, psi)| {
                let name = conds
                    .iter()
                    .find(|c| c["paper"][0].as_f64() == Some(v) && c["paper"][1].as_f64() == Some(psi) && c["start"] == "walking" && c.get("schedule").is_none_or(Json::is_null))
                    .and_then(|c| c["name"].as_str().map(str::to_string))?;
                let both = format!("{name}_both");
                Some(if self.expert["summary"].get(&both).is_some() { both } else { name })
            })
            .collect())
    }

    /// Column heads: the paper's command, then ours on this body (± where both turn
    /// directions are pooled).
    fn column_heads(&self, cols: &[Option<String>]) -> Result<Vec<String>> {
        let (kv, kp) = (f(&self.expert["grid"]["speed_scale"], "grid.speed_scale")?, f(&self.expert["grid"]["yaw_scale"], "grid.yaw_scale")?);
        Ok(CONDITIONS
            .iter()
            .zip(cols)
            .map(|(&(v, p), c)| {
                let pm = if c.as_deref().is_some_and(|c| c.ends_with("_both")) { "±" } else { "" };
                format!("v={v}, ψ={p} (ours {:.2}, {pm}{:.2})", v * kv, p * kp)
            })
            .collect())
    }

    fn evals_of(&self, model: &str) -> Vec<&Json> {
        self.evals.iter().filter(|e| e["model"] == model).collect()
    }

    /// Per column, a metric of one checkpoint over the model's seeds.
    fn over_seeds(&self, model: &str, checkpoint: &str, cols: &[Option<String>], metric: &dyn Fn(&Json) -> Result<f64>) -> Result<Vec<Option<Value>>> {
        let evals = self.evals_of(model);
        cols.iter()
            .map(|c| {
                let Some(c) = c else { return Ok(None) };
                let xs = evals.iter().map(|e| metric(&e["summary"][checkpoint][c]).with_context(|| format!("eval.json of {model} seed {}: {checkpoint}/{c}", e["seed"]))).collect::<Result<Vec<f64>>>()?;
                Ok(Value::over(&xs))
            })
            .collect()
    }

    fn expert_row(&self, cols: &[Option<String>], metric: &dyn Fn(&Json) -> Result<f64>) -> Result<Vec<Option<Value>>> {
        cols.iter().map(|c| c.as_ref().map(|c| metric(&self.expert["summary"][c]).map(|m| Value { mean: m, std: None })).transpose()).collect()
    }

    fn seeds(&self, models: &[&str]) -> String {
        let s: BTreeSet<u64> = self.evals.iter().filter(|e| models.iter().any(|m| e["model"] == *m)).filter_map(|e| e["seed"].as_u64()).collect();
        spread_over(&s)
    }

    /// Where the models' inputs came from: the graph models' connectome (synthetic or FlyWire)
    /// and which models use none.
    fn sources(&self, models: &[&str]) -> String {
        let mut graphs: BTreeSet<&str> = BTreeSet::new();
        let mut without: BTreeSet<&str> = BTreeSet::new();
        for e in self.evals.iter().filter(|e| models.iter().any(|m| e["model"] == *m)) {
            let first = e["data_source"].as_str().unwrap_or("unknown").split(';').next().unwrap_or("unknown");
            if first == "no connectome" {
                without.insert(e["model"].as_str().unwrap_or("?"));
            } else {
                graphs.insert(first);
            }
        }
        let mut parts = Vec::new();
        if !graphs.is_empty() {
            parts.push(format!("{} for the graph models", graphs.into_iter().collect::<Vec<_>>().join(", ")));
        }
        if !without.is_empty() {
            parts.push(format!("no connectome for {}", without.iter().map(|m| display_name(m)).collect::<Vec<_>>().join(", ")));
        }
        if parts.is_empty() { "no model run".to_string() } else { parts.join("; ") }
    }

    /// The caption's fixed part: grid, metric definitions, seeds, data, body, profile.
    fn provenance(&self, models: &[&str], cols: &[Option<String>]) -> Result<String> {
        let (kv, kp) = (f(&self.expert["grid"]["speed_scale"], "grid.speed_scale")?, f(&self.expert["grid"]["yaw_scale"], "grid.yaw_scale")?);
        let scaled: Vec<String> = CONDITIONS.iter().map(|&(v, p)| format!("({:.2}, {:.2})", v * kv, p * kp)).collect();
        let missing = cols.iter().filter(|c| c.is_none()).count();
        let steps = self.expert["horizon_steps"].as_u64().unwrap_or(0);
        let dt = self.expert["control_dt_s"].as_f64().unwrap_or(f64::NAN);
        let episodes = self.expert["episodes_per_condition"].as_u64().unwrap_or(0);
        Ok(format!(
            "Columns: the paper's commands (v cm/s, ψ rad/s), run on this body scaled by (v × {kv:.3}, ψ × {kp:.3}) = {} (the scaled grid of calibration.json){}. \
             Angle error over the whole {:.2} s horizon ({steps} control steps), every step after a termination counted at 180 degrees, so a fall never scores better than walking; \
             survival: the share of episodes reaching the horizon; the survived-steps mean is the second angle row. \
             Ours: each seed's mean over {episodes} episodes per condition{}, each from its own walking start{} (deterministic mean action), and the spread of those episodes (std, mean over seeds); {}. \
             Data: {}; body: {}; profile: {}. Paper rows: the paper's own numbers (FlyWire v783, the flybody fly, the unscaled grid).",
            scaled.join(", "),
            if missing > 0 { format!("; {missing} column(s) not in eval_expert.spec") } else { String::new() },
            steps as f64 * dt,
            if cols.iter().flatten().any(|c| c.ends_with("_both")) { format!(" ({} on a turn: both directions pooled)", 2 * episodes) } else { String::new() },
            if self.expert.get("held_out").is_some() { " held out from training (expert episodes no rollouts, IL or PPO episode used)" } else { "" },
            self.seeds(models),
            self.sources(models),
            self.expert["body"].as_str().unwrap_or("unknown"),
            self.profile,
        ))
    }

    /// A per-condition table of `models` after `checkpoint`, with the paper's rows from `paper`.
    fn condition_table(&self, name: &str, what: &str, models: &[&str], checkpoint: &str, paper: &[paper::Row]) -> Result<Table> {
        let cols = self.columns()?;
        let angle = |s: &Json| f(&s["angle_error_deg"]["mean"], "angle_error_deg");
        let survived = |s: &Json| f(&s["survived_angle_error_deg"]["mean"], "survived_angle_error_deg");
        let survival = |s: &Json| f(&s["survival_rate"], "survival_rate");
        let spread = |s: &Json| f(&s["angle_error_deg"]["std"], "angle_error_deg.std");
        let mut groups = Vec::new();
        for &m in models {
            let ran = !self.evals_of(m).is_empty();
            let cells = |metric: &dyn Fn(&Json) -> Result<f64>| -> Result<Vec<Option<Value>>> { if ran { self.over_seeds(m, checkpoint, &cols, metric) } else { Ok(vec![None; cols.len()]) } };
            let mut rows = vec![
                MetricRow { metric: "Angle err (deg) ↓".into(), cells: cells(&angle)?, compare: Some("angle".into()), better: Better::Lower, digits: 2 },
                MetricRow { metric: "Survival ↑".into(), cells: cells(&survival)?, compare: Some("survival".into()), better: Better::Higher, digits: 2 },
                MetricRow { metric: "Angle err, survived steps (deg)".into(), cells: cells(&survived)?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Angle err, std over episodes (deg)".into(), cells: cells(&spread)?, compare: None, better: Better::Neither, digits: 2 },
            ];
            if let Some((_, p)) = paper.iter().find(|(k, _)| *k == m) {
                rows.push(MetricRow {
                    metric: "Angle err (deg), paper".into(),
                    cells: p.iter().map(|&(mean, std)| Some(Value { mean, std: Some(std) })).collect(),
                    compare: Some("paper".into()),
                    better: Better::Lower,
                    digits: 2,
                });
            }
            groups.push(Group { label: display_name(m).to_string(), rows });
        }
        groups.push(Group {
            label: display_name("expert").to_string(),
            rows: vec![
                MetricRow { metric: "Angle err (deg)".into(), cells: self.expert_row(&cols, &angle)?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Survival".into(), cells: self.expert_row(&cols, &survival)?, compare: None, better: Better::Neither, digits: 2 },
            ],
        });
        let columns = self.column_heads(&cols)?;
        Ok(Table { name: name.to_string(), columns, column_better: vec![], groups, caption: format!("{what} {}", self.provenance(models, &cols)?) })
    }

    /// App. H's two numbers per model: IL's Eval KL (the kept epoch's validation KL) and the
    /// mean closed-loop return after IL + PPO, over seeds; the paper's GNN rows beside them.
    fn kl_return_table(&self, name: &str, models: &[&str]) -> Result<Table> {
        let mut groups = Vec::new();
        for &m in models {
            let kls: Vec<f64> = self.ils.iter().filter(|r| r["model"] == m).map(|r| f(&r["val_best"]["kl"], "il.json val_best.kl")).collect::<Result<_>>()?;
            let ret = |ck: &str| -> Result<Option<Value>> {
                let xs: Vec<f64> = self.evals_of(m).iter().map(|e| f(&e["summary"][ck]["all"]["mean_return"], "eval.json mean_return")).collect::<Result<_>>()?;
                Ok(Value::over(&xs))
            };
            let mut rows = vec![MetricRow { metric: "ours".into(), cells: vec![Value::over(&kls), ret("ppo")?, ret("il")?], compare: Some("ours".into()), better: Better::Lower, digits: 2 }];
            if let Some(i) = paper::gnn_row(m) {
                let (_, _, _, kl, r) = paper::GNN[i];
                rows.push(MetricRow { metric: "paper".into(), cells: vec![Some(Value { mean: kl, std: None }), Some(Value { mean: r, std: None }), None], compare: None, better: Better::Neither, digits: 2 });
            }
            groups.push(Group { label: display_name(m).to_string(), rows });
        }
        // The paper's GNN rows this run did not train.
        let trained: Vec<usize> = models.iter().filter_map(|m| paper::gnn_row(m)).collect();
        for (_, (g, d, k, kl, r)) in paper::GNN.iter().enumerate().take(5).filter(|(i, _)| !trained.contains(i)) {
            groups.push(Group {
                label: format!("{g} (dim {d}, depth {k})"),
                rows: vec![MetricRow { metric: "paper".into(), cells: vec![Some(Value { mean: *kl, std: None }), Some(Value { mean: *r, std: None }), None], compare: None, better: Better::Neither, digits: 2 }],
            });
        }
        let episodes = self.expert["episodes_per_condition"].as_u64().unwrap_or(0);
        let caption = format!(
            "Eval KL: KL(policy ‖ expert) summed over action dimensions on the held-out validation windows, at the kept IL epoch. Avg. return: the mean closed-loop return (sum of the DeepMimic-style reward over the horizon) over every evaluation episode ({episodes} per condition), after IL + PPO and after IL alone; {}. \
             Data: {}; profile: {}. Paper rows: App. H (FlyWire v783, flybody, the paper's reward), not comparable in scale to ours; a GNN with a paper row only was not trained in this profile (il.matrix.model). Our GNNs: il.gnn's dimension and depth on this run's connectome edges.",
            self.seeds(models),
            self.sources(models),
            self.profile,
        );
        Ok(Table {
            name: name.into(),
            columns: vec!["Eval KL ↓".into(), "Avg. return ↑ (IL + PPO)".into(), "Avg. return ↑ (IL)".into()],
            column_better: vec![Better::Lower, Better::Higher, Better::Higher],
            groups,
            caption,
        })
    }

    /// The il records of `model` that carry a closed-loop report.
    fn reports_of(&self, model: &str) -> Vec<&Json> {
        self.ils.iter().filter(|r| r["model"] == model && r["closed_loop"].is_object()).collect()
    }

    /// The imitation goal (IL alone, before PPO): each model's closed-loop report from
    /// `il.json` (the policy's mean action and the expert on the same episodes, per grid
    /// command), over seeds; the expert's row from the same episodes. `None` when no il
    /// instance ran its report.
    fn imitation_table(&self, models: &[&str]) -> Result<Option<Table>> {
        let Some(first) = models.iter().find_map(|m| self.reports_of(m).first().copied()) else { return Ok(None) };
        let cmds: Vec<(f64, f64)> = first["closed_loop"]["policy_by_command"]
            .as_array()
            .context("il.json closed_loop: no policy_by_command")?
            .iter()
            .map(|c| Ok((f(&c["cmd_speed_cm_s"], "cmd_speed_cm_s")?, f(&c["cmd_yaw_rate_rad_s"], "cmd_yaw_rate_rad_s")?)))
            .collect::<Result<_>>()?;
        // One cell per command: `metric` of the command's entry in `list`, over `records`.
        let cells = |records: &[&Json], list: &str, start: Option<&str>, metric: &dyn Fn(&Json, &Json) -> Result<f64>| -> Result<Vec<Option<Value>>> {
            cmds.iter()
                .map(|&(v, psi)| {
                    let xs = records
                        .iter()
                        .filter_map(|r| {
                            let entry = r["closed_loop"][list].as_array()?.iter().find(|c| {
                                c["cmd_speed_cm_s"].as_f64() == Some(v) && c["cmd_yaw_rate_rad_s"].as_f64() == Some(psi) && start.is_none_or(|s| c["start"] == s)
                            })?;
                            let i = r["closed_loop"]["policy_by_command"].as_array()?.iter().position(|c| c["cmd_speed_cm_s"].as_f64() == Some(v) && c["cmd_yaw_rate_rad_s"].as_f64() == Some(psi))?;
                            Some(metric(entry, &r["closed_loop"]["expert_by_command"][i]))
                        })
                        .collect::<Result<Vec<f64>>>()?;
                    Ok(Value::over(&xs))
                })
                .collect()
        };
        let m = |key: &'static str| move |e: &Json, _: &Json| f(&e[key], key);
        let ratio = |p: &Json, e: &Json| Ok(f(&p["horizon_angle_error_deg"], "horizon_angle_error_deg")? / f(&e["horizon_angle_error_deg"], "expert horizon_angle_error_deg")?);
        let mut groups = Vec::new();
        for &model in models {
            let rs = self.reports_of(model);
            if rs.is_empty() {
                continue;
            }
            groups.push(Group {
                label: display_name(model).to_string(),
                rows: vec![
                    MetricRow { metric: "Survival ↑".into(), cells: cells(&rs, "policy_by_command", None, &m("survival_rate"))?, compare: Some("survival".into()), better: Better::Higher, digits: 2 },
                    MetricRow { metric: "Survival from rest ↑".into(), cells: cells(&rs, "policy_by_task", Some("rest"), &m("survival_rate"))?, compare: Some("rest".into()), better: Better::Higher, digits: 2 },
                    MetricRow { metric: "Angle err (deg) ↓".into(), cells: cells(&rs, "policy_by_command", None, &m("horizon_angle_error_deg"))?, compare: Some("angle".into()), better: Better::Lower, digits: 1 },
                    MetricRow { metric: "Angle err / expert's (goal ≤ 2)".into(), cells: cells(&rs, "policy_by_command", None, &ratio)?, compare: None, better: Better::Neither, digits: 2 },
                    MetricRow { metric: "Position err (mm)".into(), cells: cells(&rs, "policy_by_command", None, &m("position_error_mm"))?, compare: None, better: Better::Neither, digits: 2 },
                    MetricRow { metric: "Speed (cm/s)".into(), cells: cells(&rs, "policy_by_command", None, &m("forward_speed_cm_s"))?, compare: None, better: Better::Neither, digits: 2 },
                    MetricRow { metric: "Yaw rate (rad/s)".into(), cells: cells(&rs, "policy_by_command", None, &m("yaw_rate_rad_s"))?, compare: None, better: Better::Neither, digits: 2 },
                ],
            });
        }
        let one = [first];
        groups.push(Group {
            label: display_name("expert").to_string(),
            rows: vec![
                MetricRow { metric: "Survival".into(), cells: cells(&one, "expert_by_command", None, &m("survival_rate"))?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Survival from rest".into(), cells: cells(&one, "expert_by_task", Some("rest"), &m("survival_rate"))?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Angle err (deg)".into(), cells: cells(&one, "expert_by_command", None, &m("horizon_angle_error_deg"))?, compare: None, better: Better::Neither, digits: 1 },
                MetricRow { metric: "Position err (mm)".into(), cells: cells(&one, "expert_by_command", None, &m("position_error_mm"))?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Speed (cm/s)".into(), cells: cells(&one, "expert_by_command", None, &m("forward_speed_cm_s"))?, compare: None, better: Better::Neither, digits: 2 },
                MetricRow { metric: "Yaw rate (rad/s)".into(), cells: cells(&one, "expert_by_command", None, &m("yaw_rate_rad_s"))?, compare: None, better: Better::Neither, digits: 2 },
            ],
        });
        // The held-out fit and the goal, per model (over seeds), for the caption.
        let fit: Vec<String> = models
            .iter()
            .filter_map(|&model| {
                let rs = self.reports_of(model);
                let mean = |field: &str, k: &str| Value::over(&rs.iter().filter_map(|r| r[field][k].as_f64()).collect::<Vec<_>>()).map(|v| v.mean);
                let r2 = |k: &str| mean("fit_r2", k).map(|m| format!("{m:.3}")).unwrap_or_else(|| "n/a".into());
                // The joints' RMSE (rad) beside R²: il.json's `fit_rmse`, absent in older records.
                let rmse = mean("fit_rmse", "joints").map(|m| format!(" (RMSE {m:.3} rad)")).unwrap_or_default();
                let met = rs.iter().filter(|r| r["closed_loop"]["goal"]["met"] == true).count();
                (!rs.is_empty()).then(|| format!("{} R² joints {}{rmse} / adhesion {}, goal met in {met} of {} seed(s)", display_name(model), r2("joints"), r2("adhesion"), rs.len()))
            })
            .collect();
        let episodes = first["closed_loop"]["policy"]["episodes"].as_u64().unwrap_or(0);
        let seeds: BTreeSet<u64> = self.ils.iter().filter(|r| r["closed_loop"].is_object()).filter_map(|r| r["seed"].as_u64()).collect();
        // The graph models' connectome (synthetic or FlyWire) and the models without one.
        let (mut graphs, mut without) = (BTreeSet::new(), BTreeSet::new());
        for r in self.ils.iter().filter(|r| r["closed_loop"].is_object()) {
            let ds = r["data_source"].as_str().unwrap_or("unknown");
            if ds.contains("(no connectome)") {
                without.insert(display_name(r["model"].as_str().unwrap_or("?")));
            } else {
                graphs.insert(format!("{} connectome for the graph models", ds.split(" connectome").next().unwrap_or(ds)));
            }
        }
        let sources: Vec<String> = graphs.into_iter().chain((!without.is_empty()).then(|| format!("no connectome for {}", without.into_iter().collect::<Vec<_>>().join(", ")))).collect();
        let caption = format!(
            "Imitation alone (IL, before PPO), in closed loop: il.json's closing report, the policy's mean action and the expert on the same {episodes} episodes per instance (the grid commands, mirrored turns included, from rest and from walking starts; il.closed_loop.report). Columns: the grid commands (v cm/s, ψ rad/s) of calibration.json. Angle err over the whole horizon, every step after a termination counted at 180 degrees; the goal asks for ≥ 0.9 survival on the straight commands and an angle error within 2x the expert's on every command. Position err, speed and yaw rate: means over the steps survived. Runs: {}. Held-out fit (R² against the expert's variation and RMSE, joint targets in radians): {}. Data: {}; profile: {}.",
            spread_over(&seeds),
            fit.join("; "),
            sources.join("; "),
            self.profile,
        );
        Ok(Some(Table { name: "table_imitation".into(), columns: cmds.iter().map(|(v, p)| format!("v={v:.2}, ψ={p:.2}")).collect(), column_better: vec![], groups, caption }))
    }

    /// Every table the study's records support.
    pub fn tables(&self) -> Result<Vec<Table>> {
        if self.evals.is_empty() {
            bail!("tables: no eval record");
        }
        let topologies = ["flygm", "rewired", "erdos_renyi", "mlp"];
        let ablation = ["flygm", "flygm_unweighted", "flygm_no_desc", "flygm_no_desc_unweighted", "flygm_shared_desc", "flygm_shared_desc_unweighted"];
        let mut all: Vec<&str> = Vec::new();
        for e in &self.evals {
            if let Some(m) = e["model"].as_str() {
                if !all.contains(&m) {
                    all.push(m);
                }
            }
        }
        let mut tables = vec![
            self.condition_table("table1_topologies", "Table 1 (paper Sec. 4.1): control performance across speed and yaw conditions after IL + PPO, by graph topology.", &topologies, "ppo", &paper::TABLE1)?,
            self.condition_table("table1_topologies_il", "Table 1's conditions after IL alone (before PPO; the paper reports IL + PPO only).", &topologies, "il", &[])?,
            self.condition_table("table_snn", "The SNN baseline (paper App. F, Table 3) under Table 1's conditions after IL + PPO.", &["snn"], "ppo", &paper::SNN)?,
            self.condition_table("table_ablation", "Ablation of edge weights and intrinsic descriptors in FlyGM (paper App. G) after IL + PPO.", &ablation, "ppo", &paper::ABLATION)?,
            self.kl_return_table("table_il_kl_return", &all)?,
            // App. H's table: FlyGM and the standard GNNs this run trained, the paper's rows beside.
            self.kl_return_table("table_gnn", &all.iter().copied().filter(|m| paper::gnn_row(m).is_some()).collect::<Vec<_>>())?,
        ];
        // The imitation goal (issue 11), where the il instances ran their closed-loop report.
        let mut with_il: Vec<&str> = Vec::new();
        for r in &self.ils {
            if let Some(m) = r["model"].as_str() {
                if !with_il.contains(&m) {
                    with_il.push(m);
                }
            }
        }
        tables.extend(self.imitation_table(&with_il)?);
        // Our ablation of the observation's eye images, where the run trained the blind FlyGM.
        if all.contains(&"flygm_no_vision") {
            tables.push(self.condition_table(
                "table_vision",
                "FlyGM with and without binocular vision (the eye images of the paper's observation, Sec. 4 and App. B; an ablation the paper does not report) after IL + PPO: the same dataset, the blind model's eye inputs set to 0.",
                &["flygm", "flygm_no_vision"],
                "ppo",
                &[],
            )?);
        }
        tables.extend(crate::flight::flight_table(&self.flights, &self.flight_ppos, &self.profile)?);
        Ok(tables)
    }
}

/// How a caption states the spread of our rows: "mean ± sample std over seeds 0, 1, 2", or for
/// a single seed that its row is one run (no ± std), so a lone seed never reads as a spread.
fn spread_over(seeds: &BTreeSet<u64>) -> String {
    let list = seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ");
    match seeds.len() {
        0 => "no seed".to_string(),
        1 => format!("one run (seed {list}), so no ± std"),
        _ => format!("mean ± sample std over seeds {list}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// An il.json with a closed-loop report over two commands; `surv` per command, the turn's
    /// rest starts failing when `surv[1] < 1`.
    fn il(model: &str, seed: u64, surv: [f64; 2], angle: [f64; 2], met: bool) -> Json {
        let cmd = |i: usize, s: f64, a: f64| {
            let psi = [0.0, 3.0][i];
            json!({"cmd_speed_cm_s": 2.0, "cmd_yaw_rate_rad_s": psi, "survival_rate": s, "horizon_angle_error_deg": a, "position_error_mm": 0.5, "forward_speed_cm_s": 1.9, "yaw_rate_rad_s": psi})
        };
        let task = |i: usize, start: &str, s: f64| {
            let mut c = cmd(i, s, 0.0);
            c["start"] = json!(start);
            c
        };
        json!({
            "model": model, "seed": seed, "data_source": if model == "mlp" { "expert rollouts (no connectome)" } else { "synthetic connectome (connectome); expert rollouts" },
            "fit_r2": {"joints": 0.9, "adhesion": 0.95},
            "fit_rmse": {"joints": 0.02 + 0.01 * seed as f64, "adhesion": 0.1},
            "closed_loop": {
                "policy": {"episodes": 8},
                "policy_by_command": [cmd(0, surv[0], angle[0]), cmd(1, surv[1], angle[1])],
                "expert_by_command": [cmd(0, 1.0, 4.0), cmd(1, 1.0, 8.0)],
                "policy_by_task": [task(0, "rest", surv[0]), task(0, "walking", surv[0]), task(1, "rest", 2.0 * surv[1] - 1.0), task(1, "walking", 1.0)],
                "expert_by_task": [task(0, "rest", 1.0), task(0, "walking", 1.0), task(1, "rest", 1.0), task(1, "walking", 1.0)],
                "goal": {"met": met},
            },
        })
    }

    /// Table 1 reads a turn's pooled summary (`_both`) where the evaluation ran the mirror image,
    /// heads each column with the paper's command and ours, and adds the spread over episodes.
    #[test]
    fn table1_pools_both_turn_directions_and_names_the_scaled_commands() {
        let sum = |a: f64, sd: f64, surv: f64| json!({"angle_error_deg": {"mean": a, "std": sd}, "survived_angle_error_deg": {"mean": a, "std": 0.0}, "survival_rate": surv});
        let cond = |name: &str, v: f64, psi: f64| json!({"name": name, "paper": [v, psi], "start": "walking"});
        let expert = json!({
            "grid": {"speed_scale": 0.5, "yaw_scale": 0.25}, "horizon_steps": 500, "control_dt_s": 0.002, "episodes_per_condition": 8, "body": "neuromechfly",
            "held_out": {"bank_episode_seeds": [1]},
            "conditions": [cond("s2", 2.0, 0.0), cond("s3", 3.0, 0.0), cond("t4", 3.0, 4.0), cond("t4_mirrored", 3.0, -4.0), cond("t7", 3.0, 7.0)],
            "summary": {"s2": sum(5.0, 1.0, 1.0), "s3": sum(6.0, 1.0, 1.0), "t4": sum(7.0, 1.0, 1.0), "t4_mirrored": sum(9.0, 1.0, 1.0), "t4_both": sum(8.0, 1.5, 1.0), "t7": sum(10.0, 2.0, 0.5)},
        });
        let eval = |seed: u64, t4: f64| {
            json!({"model": "mlp", "seed": seed, "data_source": "no connectome", "summary": {"ppo": {"s2": sum(6.0, 2.0, 1.0), "s3": sum(7.0, 2.0, 1.0), "t4": sum(1.0, 0.0, 1.0), "t4_both": sum(t4, 3.0, 0.75), "t7": sum(20.0, 4.0, 0.5)}}})
        };
        let r = Records { evals: vec![eval(0, 10.0), eval(1, 14.0)], expert, ils: vec![], flights: vec![], flight_ppos: vec![], profile: "test".into() };
        let t = r.condition_table("t1", "Table 1.", &["mlp"], "ppo", &[]).unwrap();
        assert_eq!(t.columns, vec!["v=2, ψ=0 (ours 1.00, 0.00)", "v=3, ψ=0 (ours 1.50, 0.00)", "v=3, ψ=4 (ours 1.50, ±1.00)", "v=3, ψ=7 (ours 1.50, 1.75)"]);
        let row = |name: &str| t.groups[0].rows.iter().find(|r| r.metric.starts_with(name)).unwrap().cells.clone();
        // The pooled turn, not the left one alone: (10 + 14) / 2.
        assert_eq!(row("Angle err (deg)")[2].unwrap().mean, 12.0);
        assert_eq!(row("Survival")[2].unwrap().mean, 0.75);
        assert_eq!(row("Angle err, std over episodes")[2].unwrap().mean, 3.0);
        // A turn run one way only stays as it is.
        assert_eq!(row("Angle err (deg)")[3].unwrap().mean, 20.0);
        let expert_angle = t.groups[1].rows[0].cells.clone();
        assert_eq!(expert_angle[2].unwrap().mean, 8.0);
        assert!(t.caption.contains("(16 on a turn: both directions pooled)") && t.caption.contains("held out from training"), "{}", t.caption);
    }

    #[test]
    fn a_lone_seed_is_not_called_a_spread() {
        let set = |v: &[u64]| v.iter().copied().collect::<BTreeSet<u64>>();
        assert_eq!(spread_over(&set(&[])), "no seed");
        assert_eq!(spread_over(&set(&[0])), "one run (seed 0), so no ± std");
        assert_eq!(spread_over(&set(&[2, 0, 1])), "mean ± sample std over seeds 0, 1, 2");
    }

    #[test]
    fn the_imitation_table_reads_the_reports_per_command_and_start() {
        let r = Records {
            evals: vec![],
            expert: Json::Null,
            ils: vec![il("flygm", 0, [1.0, 0.5], [6.0, 40.0], false), il("flygm", 1, [1.0, 1.0], [4.0, 8.0], true), il("mlp", 0, [1.0, 1.0], [5.0, 12.0], true), json!({"model": "snn", "seed": 0, "closed_loop": null})],
            flights: vec![],
            flight_ppos: vec![],
            profile: "test".into(),
        };
        let t = r.imitation_table(&["flygm", "mlp", "snn"]).unwrap().expect("reports present");
        assert_eq!(t.columns, vec!["v=2.00, ψ=0.00", "v=2.00, ψ=3.00"]);
        // FlyGM over its two seeds, the MLP's one seed, no SNN (no report), the expert last.
        assert_eq!(t.groups.iter().map(|g| g.label.as_str()).collect::<Vec<_>>(), vec!["FlyGM", "MLP", "Expert (reference)"]);
        let row = |g: usize, name: &str| t.groups[g].rows.iter().find(|r| r.metric.starts_with(name)).unwrap().cells.clone();
        assert_eq!(row(0, "Survival ↑")[1].unwrap().mean, 0.75);
        assert_eq!(row(0, "Survival from rest")[1].unwrap().mean, 0.5);
        assert_eq!(row(0, "Survival from rest")[0].unwrap().mean, 1.0);
        // The ratio is per seed, then averaged: (40 / 8 + 8 / 8) / 2 = 3.
        assert_eq!(row(0, "Angle err / expert's")[1].unwrap().mean, 3.0);
        assert_eq!(row(1, "Angle err / expert's")[1].unwrap().mean, 1.5);
        assert!(row(1, "Angle err / expert's")[1].unwrap().std.is_none());
        assert_eq!(row(2, "Angle err")[1].unwrap().mean, 8.0);
        assert!(t.caption.contains("FlyGM R² joints 0.900 (RMSE 0.025 rad) / adhesion 0.950, goal met in 1 of 2 seed(s)"), "{}", t.caption);
        assert!(t.caption.contains("synthetic connectome for the graph models; no connectome for MLP"), "{}", t.caption);
        assert!(t.caption.contains("Runs: mean ± sample std over seeds 0, 1."), "{}", t.caption);
        assert!(t.markdown().contains("Survival from rest"));
        // Records without any report: no table.
        let none = Records { evals: vec![], expert: Json::Null, ils: vec![json!({"model": "mlp", "closed_loop": null})], flights: vec![], flight_ppos: vec![], profile: "test".into() };
        assert!(none.imitation_table(&["mlp"]).unwrap().is_none());
    }
}
