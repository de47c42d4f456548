//! What a stage with `experiments: true` (the report) reads of the named experiments: each
//! experiment's definition as the parameter [`PARAM`], and each of its instances that its last
//! run recorded (its lock file, `pipeline.PROFILE.NAME.lock`) and the cache still holds, as an
//! input `experiment:NAME`. Both enter the stage's key like any parameter and input (the input
//! under `experiment:NAME/INSTANCE`, by output hash), so running an experiment, evicting its
//! entries or editing its file reruns the report, and an unchanged project leaves it cached.
//!
//! The instances an experiment is about are the ones its `run` targets select in its own
//! pipeline (its profile with its overrides); with no `run`, its `until` stage's; with neither,
//! every instance.

use crate::experiment::{list_names, Experiment};
use crate::graph::Graph;
use crate::lockfile::LockFile;
use crate::pipeline::Pipeline;
use crate::store::{Lookup, Manifest, Store};
use anyhow::{Context, Result};
use serde_json::json;
use std::path::Path;

/// The parameter that holds the experiments' definitions.
pub const PARAM: &str = crate::pipeline::EXPERIMENTS_PARAM;

/// The prefix of the job-input names (`experiment:NAME`).
pub const INPUT_PREFIX: &str = "experiment:";

/// One experiment instance found in the cache.
#[derive(Debug, Clone)]
pub struct FoundInstance {
    /// The experiment's name.
    pub experiment: String,
    /// The cache entry's manifest (instance name, key, record, output hash).
    pub manifest: Manifest,
}

impl FoundInstance {
    /// Its name among the key record's inputs: `experiment:NAME/INSTANCE`.
    pub fn input_name(&self) -> String {
        format!("{INPUT_PREFIX}{}/{}", self.experiment, self.manifest.instance)
    }
}

/// Every experiment's definition (the parameter) and the instances found in the cache.
#[derive(Debug, Clone)]
pub struct ExperimentInputs {
    /// The value of [`PARAM`]: a list, one object per experiment (name, file, question, profile,
    /// finding, overrides, run, until, metrics, command, lock, instances, found, missing, not_run).
    pub param: serde_json::Value,
    /// The instances found, in experiment then instance order.
    pub found: Vec<FoundInstance>,
}

/// Reads every `experiments/*.yaml` of the project whose pipeline file is `pipeline_file`, and
/// looks up the instances of each one's last run in `store`.
pub fn collect(pipeline_file: &Path, store: &Store) -> Result<ExperimentInputs> {
    let root = pipeline_file.parent().unwrap_or(Path::new("."));
    let mut defs = Vec::new();
    let mut found = Vec::new();
    for name in list_names(root).with_context(|| format!("listing {}", root.join(crate::experiment::DIR).display()))? {
        let e = Experiment::load(root, &name)?;
        let pipeline = Pipeline::load_with(pipeline_file, e.profile.as_deref(), Some(&e), &[])?;
        let lock_name = crate::lockfile::file_name(&pipeline);
        let graph = Graph::new(pipeline);
        let instances = selected(&graph, &e).with_context(|| format!("{}: `run`", e.file))?;
        let lock_path = root.join(&lock_name);
        let lock = LockFile::read(&lock_path)?;
        let (mut here, mut missing, mut not_run) = (Vec::new(), Vec::new(), Vec::new());
        for inst in &instances {
            match lock.instances.get(inst) {
                None => not_run.push(inst.clone()),
                Some(l) => match store.lookup(&l.key)? {
                    Lookup::Hit(m) => {
                        here.push(inst.clone());
                        found.push(FoundInstance { experiment: name.clone(), manifest: *m });
                    }
                    _ => missing.push(inst.clone()),
                },
            }
        }
        defs.push(json!({
            "name": e.name,
            "file": e.file,
            "question": e.question,
            "profile": graph.pipeline.profile,
            "finding": e.finding,
            "overrides": e.overrides.iter().map(|(k, v, _)| format!("{k}: {v}")).collect::<Vec<_>>(),
            "run": e.run,
            "until": e.until,
            "metrics": e.metrics,
            "command": e.command(),
            "lock": if lock_path.exists() { Some(lock_name) } else { None },
            "instances": instances,
            "found": here,
            "missing": missing,
            "not_run": not_run,
        }));
    }
    Ok(ExperimentInputs { param: serde_json::Value::Array(defs), found })
}

/// The instance names an experiment is about, in graph order.
fn selected(graph: &Graph, e: &Experiment) -> Result<Vec<String>> {
    let mut pick = vec![false; graph.instances.len()];
    if !e.run.is_empty() {
        for t in &e.run {
            if t == "all" {
                pick.iter_mut().for_each(|p| *p = true);
            } else {
                for i in graph.select(t)? {
                    pick[i] = true;
                }
            }
        }
    } else if let Some(u) = &e.until {
        for i in graph.select(u)? {
            pick[i] = true;
        }
    } else {
        pick.iter_mut().for_each(|p| *p = true);
    }
    Ok(graph.instances.iter().zip(&pick).filter(|(_, &p)| p).map(|(i, _)| i.name.clone()).collect())
}
