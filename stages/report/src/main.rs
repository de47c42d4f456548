//! Stage `report`: the study's literate report (`flypipe_report`).
//!
//! Inputs: every instance of the study's stages (their cache manifests give the provenance:
//! key, parameters, input hashes, code identity, environment, wall time), `figures`
//! (`figures.json` and the PNGs), `tables` (`tables.json`), `connectome` (`stats.json`) and
//! `calibrate` (`calibration.json`); with `experiments: true` in `pipeline.yaml`, the named
//! experiments (parameter `experiments`) and their instances found in the cache (inputs
//! `experiment:NAME`). Links neither libtorch nor MuJoCo.
//!
//! Outputs: `report.html` (self-contained: figures inlined, no network), `report.md` with
//! `figures/STEM.png` beside it, and `report.json` (what each section holds and lacks, the
//! differences from the paper). Everything but the run-time block is the same on every run with
//! the same inputs.

use anyhow::Context;
use flypipe_report::build_info::BuildInfo;
use flypipe_report::experiments::{Definition, ExperimentResult};
use flypipe_report::provenance::Provenance;
use flypipe_report::{html, markdown, Figure, Report, Study, TableItem};
use flypipe_stage::{read_json, write_json};
use flypipe_tables::Table;
use serde_json::json;

/// The study's stages, in pipeline order: the provenance section lists their instances so;
/// any other stage the report depends on follows them (by name), then `figures`.
const STAGES: [&str; 16] = [
    "fetch", "synthetic", "connectome", "controls", "layout", "calibrate", "rollouts", "il", "ppo", "eval_expert", "eval", "flight_rollouts", "flight_il", "flight_ppo", "snapshots", "tables",
];

fn main() {
    flypipe_stage::run(|job| {
        let others = job.inputs.keys().map(String::as_str).filter(|k| !STAGES.contains(k) && *k != "figures" && !k.starts_with("experiment:"));
        let mut instances = Vec::new();
        for stage in STAGES.iter().copied().chain(others).chain(["figures"]) {
            for i in job.inputs(stage) {
                instances.push(Provenance::of_output_dir(&i.dir)?);
            }
        }
        let figures_in = &job.inputs("figures").first().context("stage report: deps must include figures")?;
        let listed = read_json(&figures_in.dir.join("figures.json"))?;
        let mut figures = Vec::new();
        for (stem, what) in listed["figures"].as_object().with_context(|| format!("{}: no `figures` object", figures_in.dir.join("figures.json").display()))? {
            let path = figures_in.dir.join(format!("{stem}.png"));
            let png = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            figures.push(Figure { stem: stem.clone(), what: what["what"].as_str().unwrap_or(stem).to_string(), png, made_by: figures_in.instance.clone() });
        }
        let tables_in = &job.inputs("tables").first().context("stage report: deps must include tables")?;
        let tables_path = tables_in.dir.join("tables.json");
        let tables: Vec<Table> = serde_json::from_value(read_json(&tables_path)?).with_context(|| format!("{}: not a list of tables", tables_path.display()))?;
        let defs: Vec<Definition> = match job.params.get("experiments") {
            Some(v) => serde_json::from_value(v.clone()).context("parameter `experiments`: not the runner's list of experiments")?,
            None => Vec::new(),
        };
        let mut experiments = Vec::new();
        for def in defs {
            let inputs = job.inputs(&format!("experiment:{}", def.name));
            let mut found = Vec::new();
            for name in &def.found {
                let i = inputs.iter().find(|i| &i.instance == name).with_context(|| format!("experiment `{}`: no input for its instance {name}", def.name))?;
                found.push(Provenance::of_output_dir(&i.dir)?);
            }
            experiments.push(ExperimentResult { def, instances: found });
        }
        let study = Study {
            profile: job.profile.clone(),
            instances,
            figures,
            tables: tables.into_iter().map(|table| TableItem { table, made_by: tables_in.instance.clone() }).collect(),
            connectome_stats: read_json(&job.input("connectome")?.join("stats.json"))?,
            calibration: read_json(&job.input("calibrate")?.join("calibration.json"))?,
            build: BuildInfo::read(&job.project_dir)?,
            experiments,
        };
        let report = Report::new(&study);
        let out = job.out_dir();
        std::fs::write(out.join("report.html"), html::render(&report)).context("writing report.html")?;
        std::fs::write(out.join("report.md"), markdown::render(&report)).context("writing report.md")?;
        std::fs::create_dir_all(out.join("figures")).context("creating figures/")?;
        for f in &study.figures {
            std::fs::write(out.join("figures").join(format!("{}.png", f.stem)), &f.png).with_context(|| format!("writing figures/{}.png", f.stem))?;
        }
        let sections: Vec<_> = report
            .sections
            .iter()
            .map(|s| json!({"id": s.spec.id, "title": s.spec.title, "paper": s.spec.paper, "figures": s.figures.iter().map(|f| &f.stem).collect::<Vec<_>>(), "tables": s.tables.iter().map(|t| &t.table.name).collect::<Vec<_>>(), "missing": s.missing}))
            .collect();
        let differences: Vec<_> = report.differences.iter().map(|d| json!({"aspect": d.aspect, "paper": d.paper, "ours": d.ours, "same": d.same})).collect();
        let experiments: Vec<_> = study.experiments.iter().map(|e| json!({"name": e.def.name, "question": e.def.question, "status": e.status(), "found": e.def.found, "columns": e.columns(), "rows": e.rows()})).collect();
        write_json(
            &out.join("report.json"),
            &json!({"title": report.title(), "profile": study.profile, "data_source": study.data_source(), "commit": study.build.commit_text(), "sections": sections, "experiments": experiments, "differences": differences}),
        )?;
        let missing: Vec<&String> = report.sections.iter().flat_map(|s| &s.missing).collect();
        job.write_metrics(&json!({
            "data_source": study.data_source(),
            "figures": study.figures.len(),
            "tables": study.tables.len(),
            "missing": missing,
            "study_wall_s": report.timing.total_s,
        }))
    })
}
