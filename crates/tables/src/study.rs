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
    /// The profile the study ran under.
    pub profile: String,
}

fn f(v: &Json, what: &str) -> Result<f64> {
    v.as_f64().with_context(|| format!("{what}: not a number ({v})"))
}

impl Records {
    /// The resolved condition name of each Table 1 column (the walking start at the paper's
    /// command, constant (not a schedule), not mirrored), from the expert's record.
    fn columns(&self) -> Result<Vec<Option<String>>> {
        let conds = self.expert["conditions"].as_array().context("eval_expert eval.json: no `conditions`")?;
        Ok(CONDITIONS
            .iter()
            .map(|&(v, psi)| {
                conds
                    .iter()
                    .find(|c| c["paper"][0].as_f64() == Some(v) && c["paper"][1].as_f64() == Some(psi) && c["start"] == "walking" && c.get("schedule").is_none_or(Json::is_null))
                    .and_then(|c| c["name"].as_str().map(str::to_string))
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
        if s.is_empty() { "none".to_string() } else { s.iter().map(u64::to_string).collect::<Vec<_>>().join(", ") }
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
             Ours: mean ± sample std over seeds {} of each seed's mean over {episodes} episodes per condition (walking starts, deterministic mean action). \
             Data: {}; body: {}; profile: {}. Paper rows: the paper's own numbers (FlyWire v783, the flybody fly, the unscaled grid).",
            scaled.join(", "),
            if missing > 0 { format!("; {missing} column(s) not in eval_expert.spec") } else { String::new() },
            steps as f64 * dt,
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
        let mut groups = Vec::new();
        for &m in models {
            let ran = !self.evals_of(m).is_empty();
            let cells = |metric: &dyn Fn(&Json) -> Result<f64>| -> Result<Vec<Option<Value>>> { if ran { self.over_seeds(m, checkpoint, &cols, metric) } else { Ok(vec![None; cols.len()]) } };
            let mut rows = vec![
                MetricRow { metric: "Angle err (deg) ↓".into(), cells: cells(&angle)?, compare: Some("angle".into()), better: Better::Lower, digits: 2 },
                MetricRow { metric: "Survival ↑".into(), cells: cells(&survival)?, compare: Some("survival".into()), better: Better::Higher, digits: 2 },
                MetricRow { metric: "Angle err, survived steps (deg)".into(), cells: cells(&survived)?, compare: None, better: Better::Neither, digits: 2 },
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
        let columns = CONDITIONS.iter().map(|&(v, p)| format!("v={v}, ψ={p}")).collect();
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
            "Eval KL: KL(policy ‖ expert) summed over action dimensions on the held-out validation windows, at the kept IL epoch. Avg. return: the mean closed-loop return (sum of the DeepMimic-style reward over the horizon) over every evaluation episode ({episodes} per condition), after IL + PPO and after IL alone; mean ± sample std over seeds {}. \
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
        Ok(tables)
    }
}
