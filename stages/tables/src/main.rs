//! Stage `tables`: the paper's tables from the study's records (`flypipe_tables`).
//!
//! Inputs: every `eval` instance (`eval.json`), `eval_expert` (`eval.json`: the conditions, the
//! grid and the reference row) and every `il` instance (`il.json`: the Eval KL). Links neither
//! libtorch nor MuJoCo: it reads JSON.
//!
//! Outputs: per table `NAME.md` and `NAME.tex` (Table 1 after IL + PPO and after IL alone, the
//! SNN table, the ablation table, Eval KL and average return per model), and `tables.json` (every
//! table's numbers and caption, for the report).

use anyhow::{Context, Result};
use flypipe_tables::Records;
use serde_json::json;


use flypipe_stage::{read_json, write_json};

fn main() {
    flypipe_stage::run(|job| {
        let evals = job.inputs("eval").iter().map(|i| read_json(&i.dir.join("eval.json"))).collect::<Result<Vec<_>>>()?;
        let ils = job.inputs("il").iter().map(|i| read_json(&i.dir.join("il.json"))).collect::<Result<Vec<_>>>()?;
        let expert = read_json(&job.input("eval_expert")?.join("eval.json"))?;
        let flights = job.inputs("flight_il").iter().map(|i| read_json(&i.dir.join("flight_il.json"))).collect::<Result<Vec<_>>>()?;
        let flight_ppos = job.inputs("flight_ppo").iter().map(|i| read_json(&i.dir.join("flight_ppo.json"))).collect::<Result<Vec<_>>>()?;
        let records = Records { evals, expert, ils, flights, flight_ppos, profile: job.profile.clone() };
        let tables = records.tables()?;
        let out = job.out_dir();
        for t in &tables {
            std::fs::write(out.join(format!("{}.md", t.name)), t.markdown()).with_context(|| format!("writing {}.md", t.name))?;
            std::fs::write(out.join(format!("{}.tex", t.name)), t.latex()).with_context(|| format!("writing {}.tex", t.name))?;
        }
        write_json(&out.join("tables.json"), &serde_json::to_value(&tables)?)?;
        let sources: std::collections::BTreeSet<&str> = records.evals.iter().filter_map(|e| e["data_source"].as_str()).collect();
        job.write_metrics(&json!({
            "data_source": sources.into_iter().collect::<Vec<_>>().join("; "),
            "tables": tables.iter().map(|t| t.name.clone()).collect::<Vec<_>>(),
        }))
    })
}
