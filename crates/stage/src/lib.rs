//! The stage side of the flypipe protocol.
//!
//! The runner starts a stage binary with one environment variable, `FLYPIPE_JOB`, naming a JSON
//! file (a [`Job`]): the instance's resolved parameters, the output folders of its inputs, a fresh
//! empty output folder, and a scratch folder that survives a killed run (for resumable work).
//! The stage writes its files into [`Job::out_dir`] and a small metrics record with
//! [`Job::write_metrics`]; the runner hashes the folder and moves it into the cache. A stage
//! that exits non-zero leaves no cache entry.
//!
//! ```no_run
//! fn main() {
//!     flypipe_stage::run(|job| {
//!         let threshold: u32 = job.param("threshold")?;
//!         let graph_dir = job.input("connectome")?;
//!         std::fs::write(job.out_dir().join("out.txt"), format!("{threshold} {}", graph_dir.display()))?;
//!         job.write_metrics(&serde_json::json!({"data_source": "synthetic"}))
//!     })
//! }
//! ```

#![deny(missing_docs)]

use anyhow::{anyhow, bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Version of the job-file format; the runner and the stages must agree on it.
pub const JOB_FORMAT: u32 = 1;

/// Name of the environment variable that points a stage at its job file.
pub const JOB_ENV: &str = "FLYPIPE_JOB";

/// One upstream instance whose outputs this instance reads.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Input {
    /// Instance name, e.g. `il[model=flygm,seed=1]`.
    pub instance: String,
    /// Its matrix values (empty for a stage without a matrix).
    pub matrix: BTreeMap<String, serde_json::Value>,
    /// Absolute path of its (read-only) output folder in the cache.
    pub dir: PathBuf,
    /// blake3 content hash of its outputs.
    pub hash: String,
}

impl Input {
    /// Its matrix value `model` (`?` for an instance without one).
    pub fn model(&self) -> &str {
        self.matrix.get("model").and_then(|v| v.as_str()).unwrap_or("?")
    }

    /// Its matrix value `seed` (0 for an instance without one).
    pub fn seed(&self) -> u64 {
        self.matrix.get("seed").and_then(|v| v.as_u64()).unwrap_or(0)
    }

    /// Among `inputs`, the instance of `model` with the lowest seed (what a figure of "the first
    /// seed" draws).
    pub fn first_seed<'a>(inputs: &'a [Input], model: &str) -> Option<&'a Input> {
        inputs.iter().filter(|i| i.model() == model).min_by_key(|i| i.seed())
    }
}

/// Everything the runner tells one stage instance.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Job {
    /// Job-file format version ([`JOB_FORMAT`]).
    pub format: u32,
    /// Stage name from `pipeline.yaml`.
    pub stage: String,
    /// Instance name (stage name plus matrix values).
    pub instance: String,
    /// Profile the parameters were resolved for (`toy`, `demo`, `paper`).
    pub profile: String,
    /// This instance's matrix values.
    pub matrix: BTreeMap<String, serde_json::Value>,
    /// Resolved parameters (profile and `-S` overrides applied).
    pub params: BTreeMap<String, serde_json::Value>,
    /// Inputs by upstream stage name; a stage with a matrix can contribute several instances.
    pub inputs: BTreeMap<String, Vec<Input>>,
    /// Fresh, empty folder for this instance's outputs.
    pub out_dir: PathBuf,
    /// Where [`Job::write_metrics`] writes the metrics record (outside `out_dir`).
    pub metrics_path: PathBuf,
    /// Folder kept across killed runs of the same cache key, for checkpoints to resume from;
    /// removed once the instance completes.
    pub scratch_dir: PathBuf,
    /// Project root (where `pipeline.yaml` lives), for reading installed data such as `.venv`.
    pub project_dir: PathBuf,
    /// Environment facts (library versions, device) that entered the cache key.
    pub env: BTreeMap<String, String>,
    /// Worker threads the stage may use. Not part of the cache key: results must not depend on it.
    pub threads: usize,
}

impl Job {
    /// Reads the job named by `FLYPIPE_JOB`.
    pub fn from_env() -> Result<Job> {
        let path = std::env::var_os(JOB_ENV)
            .ok_or_else(|| anyhow!("{JOB_ENV} is not set: stages are started by `flypipe run`, not by hand"))?;
        Job::read(Path::new(&path))
    }

    /// Reads a job file.
    pub fn read(path: &Path) -> Result<Job> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading job file {}", path.display()))?;
        let job: Job = serde_json::from_str(&text).with_context(|| format!("parsing job file {}", path.display()))?;
        if job.format != JOB_FORMAT {
            bail!("job file {} has format {}, this stage understands {JOB_FORMAT}", path.display(), job.format);
        }
        Ok(job)
    }

    /// One parameter, converted to `T`; the error names the stage, the parameter and the value.
    pub fn param<T: DeserializeOwned>(&self, key: &str) -> Result<T> {
        let v = self
            .params
            .get(key)
            .ok_or_else(|| anyhow!("stage {}: parameter `{key}` is not set in pipeline.yaml", self.stage))?;
        serde_json::from_value(v.clone())
            .with_context(|| format!("stage {}: parameter `{key}` = {v} has the wrong type", self.stage))
    }

    /// All parameters as one struct (use `#[serde(deny_unknown_fields)]` to catch typos).
    pub fn params<T: DeserializeOwned>(&self) -> Result<T> {
        let map: serde_json::Map<String, serde_json::Value> =
            self.params.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        serde_json::from_value(serde_json::Value::Object(map))
            .with_context(|| format!("stage {}: parameters in pipeline.yaml", self.stage))
    }

    /// A matrix value of this instance, converted to `T`.
    pub fn matrix_value<T: DeserializeOwned>(&self, axis: &str) -> Result<T> {
        let v = self
            .matrix
            .get(axis)
            .ok_or_else(|| anyhow!("stage {}: instance {} has no matrix axis `{axis}`", self.stage, self.instance))?;
        serde_json::from_value(v.clone()).with_context(|| format!("stage {}: matrix axis `{axis}` = {v}", self.stage))
    }

    /// The output folder of the single instance of upstream stage `stage`.
    pub fn input(&self, stage: &str) -> Result<&Path> {
        match self.inputs(stage) {
            [one] => Ok(&one.dir),
            [] => bail!("stage {}: no input from stage `{stage}` (is it in `deps`?)", self.stage),
            many => bail!(
                "stage {}: stage `{stage}` contributes {} instances; use Job::inputs",
                self.stage,
                many.len()
            ),
        }
    }

    /// Every instance of upstream stage `stage` that feeds this instance.
    pub fn inputs(&self, stage: &str) -> &[Input] {
        self.inputs.get(stage).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The folder to write outputs into.
    pub fn out_dir(&self) -> &Path {
        &self.out_dir
    }

    /// Writes the instance's metrics record (a JSON object; include `data_source`).
    pub fn write_metrics(&self, metrics: &serde_json::Value) -> Result<()> {
        if !metrics.is_object() {
            bail!("stage {}: metrics must be a JSON object", self.stage);
        }
        let text = serde_json::to_string_pretty(metrics)?;
        std::fs::write(&self.metrics_path, text)
            .with_context(|| format!("writing metrics {}", self.metrics_path.display()))
    }
}

/// Runs a stage body: reads the job, calls `body`, prints any error with its causes and exits
/// with status 1 on failure. Stage binaries call this from `main`.
pub fn run(body: impl FnOnce(&Job) -> Result<()>) {
    let result = Job::from_env().and_then(|job| body(&job));
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> Job {
        Job {
            format: JOB_FORMAT,
            stage: "il".into(),
            instance: "il[seed=1]".into(),
            profile: "toy".into(),
            matrix: [("seed".to_string(), serde_json::json!(1))].into(),
            params: [("lr".to_string(), serde_json::json!(1e-4))].into(),
            inputs: [(
                "rollouts".to_string(),
                vec![Input { instance: "rollouts".into(), matrix: BTreeMap::new(), dir: "/c/r".into(), hash: "h".into() }],
            )]
            .into(),
            out_dir: "/tmp/out".into(),
            metrics_path: "/tmp/metrics.json".into(),
            scratch_dir: "/tmp/scratch".into(),
            project_dir: "/p".into(),
            env: BTreeMap::new(),
            threads: 1,
        }
    }

    #[test]
    fn typed_params_and_errors_name_the_parameter() {
        let j = job();
        assert_eq!(j.param::<f64>("lr").unwrap(), 1e-4);
        let e = format!("{:#}", j.param::<String>("lr").unwrap_err());
        assert!(e.contains("stage il: parameter `lr`"), "{e}");
        let e = format!("{:#}", j.param::<f64>("epochs").unwrap_err());
        assert!(e.contains("`epochs` is not set"), "{e}");
        assert_eq!(j.matrix_value::<u32>("seed").unwrap(), 1);
    }

    #[test]
    fn inputs_by_stage() {
        let j = job();
        assert_eq!(j.input("rollouts").unwrap(), Path::new("/c/r"));
        assert!(j.input("connectome").is_err());
        assert!(j.inputs("connectome").is_empty());
    }

    #[test]
    fn job_file_round_trip_and_format_check() {
        let dir = std::env::temp_dir().join(format!("flypipe-stage-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("job.json");
        let mut j = job();
        std::fs::write(&p, serde_json::to_string(&j).unwrap()).unwrap();
        assert_eq!(Job::read(&p).unwrap(), j);
        j.format = 99;
        std::fs::write(&p, serde_json::to_string(&j).unwrap()).unwrap();
        assert!(format!("{}", Job::read(&p).unwrap_err()).contains("format 99"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Reads a JSON file (an upstream stage's record); the error names the file.
pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Writes `v` as pretty JSON with a final newline; the error names the file.
pub fn write_json(path: &Path, v: &serde_json::Value) -> Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(v)? + "\n").with_context(|| format!("writing {}", path.display()))
}
