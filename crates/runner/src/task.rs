//! What a Slurm job runs on its node: `flypipe task SPEC` builds one instance into the shared
//! cache, exactly as the local executor would, and commits it there itself (one rename on the
//! shared filesystem, so the entry appears complete or not at all).
//!
//! The runner writes the spec (`cache/jobs/KEY.task.json`) and the instance's temporary folder
//! before it submits, and holds the instance lock until the job is resolved. A requeued or
//! preempted job starts again from the top: its partial outputs are cleared, its scratch state
//! (from which the stages resume) is kept. A failed stage leaves `outcome.json` in the temporary
//! folder for the runner to report.

use crate::env_facts::{host_cpu_isa, hostname};
use crate::exec::run_stage;
use crate::key::KeyRecord;
use crate::store::{remove_tree, write_atomic, Lookup, Store, TmpEntry};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Version of the spec format.
pub const TASK_FORMAT: u32 = 1;

/// Everything a job needs to build one instance.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskSpec {
    /// [`TASK_FORMAT`].
    pub format: u32,
    /// Instance name.
    pub instance: String,
    /// The cache root (`cache/`), on the shared filesystem.
    pub store: PathBuf,
    /// The instance's temporary folder (job file, log, outputs).
    pub tmp: TmpEntry,
    /// The stage's command line (absolute paths).
    pub argv: Vec<String>,
    /// Threads for the stage (the job's CPUs).
    pub threads: usize,
    /// The key record the entry is committed under.
    pub record: KeyRecord,
}

/// How a failed stage ended, left in the temporary folder for the runner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskOutcome {
    /// "exit status 3", "killed by signal 9", or why the stage was not started.
    pub describe: String,
    /// Wall time of the stage process, in seconds (0 when it did not start).
    pub wall_s: f64,
    /// The node it ran on.
    pub host: String,
}

/// `TMP/outcome.json`.
pub fn outcome_path(tmp: &TmpEntry) -> PathBuf {
    tmp.dir.join("outcome.json")
}

/// This job's id as squeue shows it: `ARRAY_TASK` (`123_4`) in an array, else `SLURM_JOB_ID`.
fn slurm_task_id() -> String {
    let var = |n: &str| std::env::var(n).ok().filter(|v| !v.is_empty());
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(a), Some(t)) => format!("{a}_{t}"),
        _ => var("SLURM_JOB_ID").unwrap_or_else(|| "?".into()),
    }
}

fn now_unix() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

fn log_line(tmp: &TmpEntry, msg: &str) {
    if let Ok(mut f) = std::fs::File::options().create(true).append(true).open(&tmp.log) {
        let _ = writeln!(f, "{msg}");
    }
}

/// Why this node must not build the instance: the key records the `cpu_isa` of the machine the
/// runner read `.flypipe/env.json` on, and a node running another clone of the CSR kernels
/// would give other bits under the same key.
pub fn node_mismatch(record: &KeyRecord, node_isa: &str, host: &str) -> Option<String> {
    let want = record.env.get("cpu_isa")?;
    (want != node_isa).then(|| {
        format!(
            "node {host} runs the `{node_isa}` clone of the CSR kernels, but this instance's key records cpu_isa `{want}` \
             (from .flypipe/env.json): results would differ in their last bits under the same key. \
             Send the stage to matching nodes (its `resources.extra`, e.g. [--constraint=...]) or run the setup on a node like them"
        )
    })
}

/// Builds the instance `spec_path` describes; returns the process exit code (0: committed).
pub fn run_task(spec_path: &Path) -> Result<i32> {
    let text = std::fs::read(spec_path).with_context(|| format!("reading the task spec {}", spec_path.display()))?;
    let spec: TaskSpec = serde_json::from_slice(&text).with_context(|| format!("{}: not a flypipe task spec", spec_path.display()))?;
    anyhow::ensure!(spec.format == TASK_FORMAT, "{}: task format {} (this flypipe reads {TASK_FORMAT})", spec_path.display(), spec.format);
    let store = Store::new(&spec.store);
    let key = spec.record.key();
    let host = hostname();
    let job = slurm_task_id();
    let restarts = std::env::var("SLURM_RESTART_COUNT").unwrap_or_else(|_| "0".into());
    // A job requeued after it committed has nothing left to do.
    if let Lookup::Hit(_) = store.lookup(&key)? {
        return Ok(0);
    }
    let tmp = spec.tmp.clone();
    anyhow::ensure!(tmp.dir.exists(), "{}: the instance's temporary folder is gone (did a later run take the instance over?)", tmp.dir.display());
    log_line(&tmp, &format!("flypipe task: {} on {host}, Slurm job {job}, restart {restarts}", spec.instance));
    let fail = |describe: String, wall_s: f64| -> Result<i32> {
        log_line(&tmp, &format!("flypipe task: {describe}"));
        let o = TaskOutcome { describe, wall_s, host: host.clone() };
        write_atomic(&outcome_path(&tmp), &serde_json::to_vec_pretty(&o)?)?;
        Ok(1)
    };
    if let Some(why) = node_mismatch(&spec.record, &host_cpu_isa(), &host) {
        return fail(why, 0.0);
    }
    // Start clean: a restart must not see the outputs of the attempt before it.
    for d in [&tmp.out, &tmp.work] {
        remove_tree(d)?;
        std::fs::create_dir_all(d)?;
    }
    let _ = std::fs::remove_file(&tmp.metrics);
    let _ = std::fs::remove_file(outcome_path(&tmp));
    let started = now_unix();
    let o = match run_stage(&spec.argv, &tmp.job, &tmp.work, &tmp.log, spec.threads) {
        Ok(o) => o,
        Err(e) => return fail(format!("cannot start the stage: {e}"), 0.0),
    };
    let finished = now_unix();
    if !o.success() {
        return fail(o.describe(), o.wall_s);
    }
    let timing = o.timing(started, finished, spec.threads, Some(slurm_task_id()));
    store.commit(tmp, &spec.instance, &spec.record, timing).with_context(|| format!("committing {} into {}", spec.instance, spec.store.display()))?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::code_id::CodeRecord;
    use std::collections::BTreeMap;

    fn record(env: &[(&str, &str)]) -> KeyRecord {
        KeyRecord {
            key_format: crate::key::KEY_FORMAT,
            stage: "s".into(),
            matrix: BTreeMap::new(),
            code: CodeRecord::from_parts(BTreeMap::from([("cmd".to_string(), "x".to_string())])),
            params: BTreeMap::new(),
            inputs: BTreeMap::new(),
            env: env.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
        }
    }

    #[test]
    fn a_node_with_another_kernel_clone_is_refused() {
        assert_eq!(node_mismatch(&record(&[("cpu_isa", "fma")]), "fma", "n1"), None);
        assert_eq!(node_mismatch(&record(&[]), "avx512f", "n1"), None, "a stage that does not depend on cpu_isa runs anywhere");
        let why = node_mismatch(&record(&[("cpu_isa", "fma")]), "avx512f", "n7").unwrap();
        assert!(why.starts_with("node n7 runs the `avx512f` clone of the CSR kernels, but this instance's key records cpu_isa `fma`"), "{why}");
    }

    /// The job side end to end, without Slurm: a stage that fails leaves an outcome; one that
    /// succeeds is committed, and the spec run again (a requeue after the commit) does nothing.
    #[test]
    fn builds_commits_and_reports() {
        let d = tempfile::tempdir().unwrap();
        let store = Store::new(d.path().join("cache"));
        let rec = record(&[]);
        let key = rec.key();
        let spec_for = |argv: &[&str]| {
            let tmp = store.new_tmp(&key).unwrap();
            std::fs::write(&tmp.job, "{}").unwrap();
            TaskSpec { format: TASK_FORMAT, instance: "s".into(), store: store.root.clone(), tmp, argv: argv.iter().map(|s| s.to_string()).collect(), threads: 1, record: rec.clone() }
        };
        let write = |spec: &TaskSpec| {
            let p = d.path().join("spec.json");
            std::fs::write(&p, serde_json::to_vec(spec).unwrap()).unwrap();
            p
        };
        let bad = spec_for(&["sh", "-c", "echo partial > \"$(dirname $FLYPIPE_JOB)/out/x\"; exit 3"]);
        assert_eq!(run_task(&write(&bad)).unwrap(), 1);
        let o: TaskOutcome = serde_json::from_slice(&std::fs::read(outcome_path(&bad.tmp)).unwrap()).unwrap();
        assert_eq!(o.describe, "exit status 3");
        assert!(matches!(store.lookup(&key).unwrap(), Lookup::Miss));
        // The retry (a requeue) starts from a clean out/: the partial file is gone.
        let good = TaskSpec { argv: ["sh", "-c", "d=$(dirname $FLYPIPE_JOB)/out; ls $d; echo 42 > $d/y"].iter().map(|s| s.to_string()).collect(), ..bad.clone() };
        assert_eq!(run_task(&write(&good)).unwrap(), 0);
        let Lookup::Hit(m) = store.lookup(&key).unwrap() else { panic!("not committed") };
        assert_eq!(m.files.iter().map(|f| f.path.as_str()).collect::<Vec<_>>(), ["y"]);
        assert!(!std::fs::read_to_string(store.entry_dir(&key).join("log.txt")).unwrap().contains("\nx\n"), "the retry saw the failed attempt's output");
        assert_eq!(run_task(&write(&good)).unwrap(), 0, "a requeue after the commit does nothing");
    }
}
