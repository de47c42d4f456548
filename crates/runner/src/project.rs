//! A project opened for one command: the pipeline for a profile, its instance graph, the cache,
//! the environment facts, and each stage's code identity (computed once per invocation).

use crate::code_id::{cmd_identity, CodeRecord, Workspace};
use crate::env_facts::{fact_names, EnvFacts};
use crate::graph::Graph;
use crate::key::{KeyRecord, KEY_FORMAT};
use crate::lockfile::LockFile;
use crate::pipeline::{Exec, Pipeline};
use crate::experiment_inputs::ExperimentInputs;
use crate::store::Store;
use anyhow::{anyhow, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A stage's resolved code identity, command line and environment facts.
#[derive(Debug, Clone)]
pub struct StageCode {
    /// Code part of the key.
    pub code: CodeRecord,
    /// The command to start (absolute binary path for `bin` stages).
    pub argv: Vec<String>,
    /// Environment facts that enter the key.
    pub env: BTreeMap<String, String>,
    /// Why the stage cannot be started as it is (missing or outdated binary), if so.
    pub not_runnable: Option<String>,
}

/// An opened project.
pub struct Project {
    /// Project root.
    pub root: PathBuf,
    /// The instance graph (holding the pipeline).
    pub graph: Graph,
    /// The cache.
    pub store: Store,
    /// The profile's record of its last run: `pipeline.lock` for the default profile (or a file
    /// without profiles), `pipeline.PROFILE.lock` for any other ([`crate::lockfile::file_name`]).
    pub lock_path: PathBuf,
    env: EnvFacts,
    workspace: OnceLock<Result<Option<Workspace>, String>>,
    code: Vec<OnceLock<Result<StageCode, String>>>,
    experiments: OnceLock<Result<ExperimentInputs, String>>,
}

impl Project {
    /// Opens the project whose pipeline file is `file`.
    pub fn open(file: &Path, profile: Option<&str>, overrides: &[String]) -> Result<Project> {
        Project::open_with(file, profile, None, overrides)
    }

    /// [`Project::open`] with a named experiment overlaid on the profile.
    pub fn open_with(file: &Path, profile: Option<&str>, experiment: Option<&crate::experiment::Experiment>, overrides: &[String]) -> Result<Project> {
        let pipeline = Pipeline::load_with(file, profile, experiment, overrides)?;
        let root = pipeline.root.clone();
        let env = EnvFacts::load(&root)?;
        let n = pipeline.stages.len();
        Ok(Project {
            store: Store::new(root.join("cache")),
            lock_path: root.join(crate::lockfile::file_name(&pipeline)),
            graph: Graph::new(pipeline),
            env,
            workspace: OnceLock::new(),
            code: (0..n).map(|_| OnceLock::new()).collect(),
            experiments: OnceLock::new(),
            root,
        })
    }

    /// The pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.graph.pipeline
    }

    /// The lock file of the last run.
    pub fn lock_file(&self) -> Result<LockFile> {
        LockFile::read(&self.lock_path)
    }

    /// Path of the short lock that guards `pipeline.lock` updates.
    pub fn lock_guard(&self) -> PathBuf {
        self.store.root.join("locks").join("pipeline.lock.lock")
    }

    fn workspace(&self) -> Result<Option<&Workspace>> {
        match self.workspace.get_or_init(|| Workspace::load(&self.root).map_err(|e| format!("{e:#}"))) {
            Ok(w) => Ok(w.as_ref()),
            Err(e) => Err(anyhow!("{e}")),
        }
    }

    /// The code identity of stage `si` (cached for this invocation).
    pub fn stage_code(&self, si: usize) -> Result<&StageCode> {
        self.code[si].get_or_init(|| self.compute_code(si).map_err(|e| format!("{e:#}"))).as_ref().map_err(|e| anyhow!("{e}"))
    }

    fn compute_code(&self, si: usize) -> Result<StageCode> {
        let stage = &self.pipeline().stages[si];
        let ctx = |e: anyhow::Error| anyhow!("stage `{}`: {e:#}", stage.name);
        match &stage.exec {
            Exec::Bin(bin) => {
                let ws = self.workspace()?.ok_or_else(|| anyhow!("stage `{}`: `bin: {bin}` needs a cargo workspace at {}", stage.name, self.root.display()))?;
                let id = ws.bin_identity(bin).map_err(ctx)?;
                let mut code = id.code;
                if !stage.code.is_empty() {
                    let extra = cmd_identity(&self.root, &[], &stage.code).map_err(ctx)?;
                    let mut parts = code.parts;
                    parts.extend(extra.parts.into_iter().filter(|(k, _)| k != "cmd"));
                    code = CodeRecord::from_parts(parts);
                }
                let not_runnable = match std::fs::metadata(&id.binary).and_then(|m| m.modified()) {
                    Err(_) => Some(format!("binary {} is missing: build it with `cargo build --release --bin {bin}` (./flypipe builds everything)", id.binary.display())),
                    Ok(t) if id.newest_source.is_some_and(|s| s > t) => {
                        Some(format!("binary {} is older than its sources: rebuild with `cargo build --release --bin {bin}` (./flypipe builds everything)", id.binary.display()))
                    }
                    Ok(_) => None,
                };
                let env = self.env.select(&stage.name, &fact_names(true, &id.crates, &stage.env))?;
                Ok(StageCode { code, argv: vec![id.binary.display().to_string()], env, not_runnable })
            }
            Exec::Cmd(argv) => {
                let code = cmd_identity(&self.root, argv, &stage.code).map_err(ctx)?;
                let env = self.env.select(&stage.name, &fact_names(false, &BTreeMap::new(), &stage.env))?;
                Ok(StageCode { code, argv: argv.clone(), env, not_runnable: None })
            }
        }
    }

    /// The named experiments and their instances in the cache, read once per invocation (for a
    /// stage with `experiments: true`).
    pub fn experiment_inputs(&self) -> Result<&ExperimentInputs> {
        self.experiments
            .get_or_init(|| crate::experiment_inputs::collect(&self.pipeline().file, &self.store).map_err(|e| format!("{e:#}")))
            .as_ref()
            .map_err(|e| anyhow!("reading the named experiments: {e}"))
    }

    /// The key record of instance `ii` given its inputs' output hashes (instance name -> hash).
    /// A stage with `experiments: true` also gets the experiments' definitions and found
    /// instances ([`crate::experiment_inputs`]).
    pub fn record(&self, ii: usize, mut inputs: BTreeMap<String, String>) -> Result<KeyRecord> {
        let inst = &self.graph.instances[ii];
        let stage = &self.pipeline().stages[inst.stage];
        let sc = self.stage_code(inst.stage)?;
        let mut params: BTreeMap<String, serde_json::Value> = stage.params.iter().map(|(k, v)| (k.clone(), v.to_json())).collect();
        if stage.experiments {
            let x = self.experiment_inputs()?;
            params.insert(crate::experiment_inputs::PARAM.to_string(), x.param.clone());
            inputs.extend(x.found.iter().map(|f| (f.input_name(), f.manifest.output_hash.clone())));
        }
        Ok(KeyRecord {
            key_format: KEY_FORMAT,
            stage: stage.name.clone(),
            matrix: inst.matrix.iter().map(|(a, v)| (a.clone(), v.to_json())).collect(),
            code: sc.code.clone(),
            params,
            inputs,
            env: sc.env.clone(),
        })
    }
}
