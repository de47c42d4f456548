//! What every executor does around one instance's stage process: take the instance lock,
//! prepare a fresh temporary entry with its job file and command line, and keep a failed
//! attempt with its log. The local executor (`run.rs`) and the Slurm executor (`slurm_run.rs`)
//! both build on these.

use crate::lock::{holder, InstanceLock};
use crate::project::Project;
use crate::store::TmpEntry;
use crate::ui::{tail, Ui};
use anyhow::{bail, Result};
use flypipe_stage::{Input, Job, JOB_FORMAT};
use std::collections::BTreeMap;
use std::time::{SystemTime, UNIX_EPOCH};

/// Seconds since the epoch (0 if the clock is before it).
pub(crate) fn now_unix() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// Takes the instance lock of `key`, waiting (with a line saying for whom) while another run
/// holds it.
pub(crate) fn lock_instance(project: &Project, key: &str, instance: &str, ui: &Ui) -> Result<InstanceLock> {
    let lock_path = project.store.lock_path(key);
    Ok(match InstanceLock::try_acquire(&lock_path)? {
        Some(l) => l,
        None => {
            let who = holder(&lock_path).unwrap_or_else(|| "another run".into());
            ui.line(&format!("wait    {instance} ({who} is building it)"));
            InstanceLock::acquire(&lock_path)?
        }
    })
}

/// A fresh temporary entry for instance `i` with its job file written, and the stage's command
/// line (arguments naming a file of the project made absolute: the stage runs in its own folder).
/// Call with the instance lock held.
pub(crate) fn prepare(project: &Project, i: usize, record: &crate::key::KeyRecord, inputs: BTreeMap<String, Vec<Input>>, threads: usize) -> Result<(TmpEntry, Vec<String>)> {
    let inst = &project.graph.instances[i];
    let stage = &project.pipeline().stages[inst.stage];
    let store = &project.store;
    let key = record.key();
    let sc = project.stage_code(inst.stage)?;
    if let Some(why) = &sc.not_runnable {
        bail!("{why}");
    }
    let tmp = store.new_tmp(&key)?;
    let scratch = store.scratch_dir(&key);
    std::fs::create_dir_all(&scratch)?;
    let job = Job {
        format: JOB_FORMAT,
        stage: stage.name.clone(),
        instance: inst.name.clone(),
        profile: project.pipeline().profile.clone(),
        matrix: record.matrix.clone(),
        params: record.params.clone(),
        inputs,
        out_dir: abs(&tmp.out),
        metrics_path: abs(&tmp.metrics),
        scratch_dir: abs(&scratch),
        project_dir: abs(&project.root),
        env: record.env.clone(),
        threads,
    };
    std::fs::write(&tmp.job, serde_json::to_vec_pretty(&job)?)?;
    let argv: Vec<String> = sc
        .argv
        .iter()
        .map(|a| {
            let p = project.root.join(a);
            if !a.starts_with('/') && !a.starts_with('-') && p.exists() { abs(&p).display().to_string() } else { a.clone() }
        })
        .collect();
    let tmp = TmpEntry { dir: abs(&tmp.dir), out: abs(&tmp.out), log: abs(&tmp.log), job: abs(&tmp.job), metrics: abs(&tmp.metrics), work: abs(&tmp.work) };
    Ok((tmp, argv))
}

/// An absolute form of `p` (unchanged where that fails).
pub(crate) fn abs(p: &std::path::Path) -> std::path::PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Keeps a failed attempt under `cache/failed/` and returns the message: what happened, where
/// the log is, and its last lines.
pub(crate) fn failure(project: &Project, tmp: TmpEntry, instance: &str, what: &str) -> Result<String> {
    let log_tail = tail(&tmp.log, 15);
    let kept = project.store.keep_failed(tmp, instance)?;
    let mut msg = format!("{what}; log: {}", kept.join("log.txt").display());
    for l in &log_tail {
        msg.push_str("\n    | ");
        msg.push_str(l);
    }
    Ok(msg)
}
