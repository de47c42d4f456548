//! The runner's side of the slurm executor: submitting stale instances as jobs and waiting for
//! them.
//!
//! The ready instances of one stage go in one submission (a job array where
//! `executor.slurm.arrays`; they share the stage's resources), each under its instance lock,
//! with a task spec and a job record in `cache/jobs/`. The thread of a submission waits on the
//! shared `squeue` poll and resolves each task once it leaves Slurm's active states: an entry in
//! the cache (waited for up to `latency_wait_s`, for shared-filesystem latency) is a success;
//! otherwise the task's `outcome.json`, the job's final state and the stage's log make the
//! failure message, as for a local failure. NODE_FAIL resubmits with the failed node excluded.
//! A job whose runner died is adopted by the next run that needs its instance; the local
//! executor refuses to build over it.

use crate::executor::JobResources;
use crate::lock::{this_process, InstanceLock};
use crate::project::Project;
use crate::instance_build::{failure, lock_instance, now_unix, prepare};
use crate::slurm::{batch_script, interrupted, job_active, phase, sbatch_args, Phase, Row, Slurm};
use crate::store::{write_atomic, Lookup, Manifest, Store, TmpEntry};
use crate::task::{outcome_path, TaskOutcome, TaskSpec, TASK_FORMAT};
use crate::ui::{tail, Running, Ui};
use anyhow::{bail, Context, Result};
use flypipe_stage::Input;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// One instance to build.
pub struct Item {
    /// Instance index in the graph.
    pub i: usize,
    /// Its key record.
    pub record: crate::key::KeyRecord,
    /// Its resolved inputs.
    pub inputs: BTreeMap<String, Vec<Input>>,
    /// Rebuild even when cached.
    pub force: bool,
}

/// How a submission thread reports each instance: (index, manifest and whether it ran, or the
/// failure message).
pub type Report<'a> = &'a dyn Fn(usize, std::result::Result<(Manifest, bool), String>);

/// `cache/jobs/KEY.job.json`: the job building an instance, so that a later run can adopt it
/// when this runner is gone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// Slurm job id (`123` or `123_4`).
    pub job: String,
    /// Instance name.
    pub instance: String,
    /// "pid 4711 on login1": the runner that submitted it.
    pub runner: String,
    /// When it was submitted, seconds since the epoch.
    pub submitted_unix: f64,
}

/// `cache/jobs/KEY.task.json`: the spec the job runs.
pub fn spec_path(store: &Store, key: &str) -> PathBuf {
    store.root.join("jobs").join(format!("{key}.task.json"))
}

/// `cache/jobs/KEY.job.json`.
pub fn record_path(store: &Store, key: &str) -> PathBuf {
    store.root.join("jobs").join(format!("{key}.job.json"))
}

/// `cache/slurm/`: Slurm's own log of each job (`ID.out`), beside each stage's `log.txt`.
pub fn slurm_log_dir(store: &Store) -> PathBuf {
    store.root.join("slurm")
}

/// The job record of `key`, if a Slurm job was submitted for it and not yet resolved.
pub fn read_record(store: &Store, key: &str) -> Option<JobRecord> {
    serde_json::from_slice(&std::fs::read(record_path(store, key)).ok()?).ok()
}

fn clear_job(store: &Store, key: &str) {
    let _ = std::fs::remove_file(record_path(store, key));
    let _ = std::fs::remove_file(spec_path(store, key));
}

/// For the local executor, with the instance lock held: refuses to build over a Slurm job of an
/// earlier run that may still be writing this instance's temporary folder; forgets a record
/// whose job is over.
pub fn refuse_if_a_job_builds(project: &Project, key: &str, instance: &str) -> Result<()> {
    let Some(rec) = read_record(&project.store, key) else { return Ok(()) };
    if job_active(&rec.job) {
        bail!(
            "Slurm job {} (submitted by {}) is still building {instance}: wait for it, cancel it (`scancel {}`), or adopt it with `flypipe run --executor slurm`",
            rec.job,
            rec.runner,
            rec.job
        );
    }
    clear_job(&project.store, key);
    Ok(())
}

/// A task this thread waits for.
struct Tracked {
    i: usize,
    name: String,
    key: String,
    tmp: TmpEntry,
    job: String,
    /// When it was submitted (a listing older than this may not show it yet).
    since: Instant,
    exclude: Vec<String>,
    resubmits: u32,
    /// Start time of the current run (to see a requeue that happened between two polls).
    started: String,
    shown: Option<Running>,
    _lock: InstanceLock,
}

impl Tracked {
    /// A task just submitted (or adopted) under `lock`.
    fn new(i: usize, name: String, key: String, tmp: TmpEntry, job: String, lock: InstanceLock) -> Tracked {
        Tracked { i, name, key, tmp, job, since: Instant::now(), exclude: Vec::new(), resubmits: 0, started: String::new(), shown: None, _lock: lock }
    }

    /// Shows the task as running on `nodes` (its log's last line follows on a terminal).
    fn show_running(&mut self, ui: &Ui, nodes: &str) {
        if let Some(s) = self.shown.take() {
            s.clear();
        }
        self.shown = Some(ui.start(&format!("{} (Slurm job {} on {nodes})", self.name, self.job), self.tmp.log.clone()));
    }
}

/// What a listing says of a job seen running before.
#[derive(Debug, PartialEq, Eq)]
enum Requeue {
    /// It waits to run again (requeued, preempted): the run shown is over.
    Waiting,
    /// It runs again since the last look (a start time other than the one seen running).
    StartedAgain,
}

/// Whether `row` shows a requeue of a job last seen running since `started` (empty: never seen
/// running), `shown` telling whether that run is still shown. The states in between two polls
/// may be any (RUNNING, COMPLETING, PENDING, RUNNING again), so this reads only what is listed
/// now against the last run seen, never the previous state: a job once seen COMPLETING on its
/// way back to the queue is still a requeue when it runs again.
fn requeue_sight(started: &str, shown: bool, row: &Row) -> Option<Requeue> {
    if started.is_empty() || !shown {
        return None;
    }
    match row.state.as_str() {
        "PENDING" | "REQUEUED" | "PREEMPTED" | "REQUEUE_HOLD" | "REQUEUE_FED" => Some(Requeue::Waiting),
        "RUNNING" if row.start != started => Some(Requeue::StartedAgain),
        _ => None,
    }
}

/// Records that `job` builds `key` (for adoption by a later run).
fn write_record(store: &Store, key: &str, job: &str, instance: &str) -> Result<()> {
    let rec = JobRecord { job: job.to_string(), instance: instance.to_string(), runner: this_process(), submitted_unix: now_unix() };
    write_atomic(&record_path(store, key), &serde_json::to_vec_pretty(&rec)?)
}

/// Submits the specs as one job (an array when `array`) with `res`, excluding `exclude`.
fn sbatch(project: &Project, slurm: &Slurm, res: &JobResources, stage: &str, specs: &[PathBuf], array: bool, exclude: &[String]) -> Result<Vec<String>> {
    let runner = std::env::current_exe().context("finding the flypipe binary the jobs run")?;
    let log_dir = crate::instance_build::abs(&slurm_log_dir(&project.store));
    std::fs::create_dir_all(&log_dir).context("creating cache/slurm")?;
    slurm.submit(&sbatch_args(res, &format!("flypipe:{stage}"), &log_dir, specs.len(), array, exclude), &batch_script(&runner, specs), specs.len(), array)
}

fn sleep_unless_interrupted(d: Duration) {
    let end = Instant::now() + d;
    while !interrupted() {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        std::thread::sleep(left.min(Duration::from_millis(200)));
    }
}

/// Builds `items` (ready instances of one stage) through Slurm; reports each instance once.
pub fn build_group(project: &Project, slurm: &Slurm, items: Vec<Item>, ui: &Ui, report: Report) {
    let Some(first) = items.first() else { return };
    let stage = &project.pipeline().stages[project.graph.instances[first.i].stage];
    let res = project.pipeline().resources(stage);
    let mut tracked = Vec::new();
    let mut fresh = Vec::new();
    for item in items {
        let name = project.graph.instances[item.i].name.clone();
        match claim(project, slurm, &item, &name, ui) {
            Ok(Claim::Cached(m)) => report(item.i, Ok((m, false))),
            Ok(Claim::Adopted(t)) => tracked.push(*t),
            Ok(Claim::Fresh(lock)) => fresh.push((item, name, lock)),
            Err(e) => report(item.i, Err(format!("{e:#}"))),
        }
    }
    if !fresh.is_empty() {
        let (submitted, failed) = submit(project, slurm, &res, &stage.name, fresh, ui);
        tracked.extend(submitted);
        for (i, msg) in failed {
            report(i, Err(msg));
        }
    }
    wait(project, slurm, &res, tracked, ui, report);
}

enum Claim {
    Cached(Manifest),
    Adopted(Box<Tracked>),
    Fresh(InstanceLock),
}

/// Takes the instance's lock; finds it cached, or a live job of an earlier run to adopt.
fn claim(project: &Project, slurm: &Slurm, item: &Item, name: &str, ui: &Ui) -> Result<Claim> {
    let store = &project.store;
    let key = item.record.key();
    let lock = lock_instance(project, &key, name, ui)?;
    if !item.force {
        if let Lookup::Hit(m) = store.lookup(&key)? {
            return Ok(Claim::Cached(*m));
        }
    }
    if let Some(rec) = read_record(store, &key) {
        // A listing is needed to tell a live job from a finished one (poll gives up with an
        // error after `squeue_retries` failures).
        let snap = loop {
            match slurm.poll()? {
                Some(s) => break s,
                None => std::thread::sleep(slurm.interval()),
            }
        };
        let row = snap.rows.get(&rec.job).cloned();
        let spec: Option<TaskSpec> = std::fs::read(spec_path(store, &key)).ok().and_then(|b| serde_json::from_slice(&b).ok());
        if let (Some(row), Some(spec)) = (row, spec) {
            if phase(&row.state) == Phase::Active {
                ui.line(&format!("adopt   {name} (Slurm job {} of {}, {})", rec.job, rec.runner, row.state));
                slurm.track(&rec.job);
                return Ok(Claim::Adopted(Box::new(Tracked::new(item.i, name.to_string(), key, spec.tmp, rec.job, lock))));
            }
        }
        clear_job(store, &key);
    }
    Ok(Claim::Fresh(lock))
}

type Fresh = Vec<(Item, String, InstanceLock)>;

/// Writes each instance's temporary folder and task spec, submits them together and records
/// the jobs. Returns the submitted tasks and the instances that failed, with their messages.
fn submit(project: &Project, slurm: &Slurm, res: &JobResources, stage: &str, fresh: Fresh, ui: &Ui) -> (Vec<Tracked>, Vec<(usize, String)>) {
    let store = &project.store;
    let mut failed = Vec::new();
    let mut ready = Vec::new();
    let mut specs = Vec::new();
    for (item, name, lock) in fresh {
        let key = item.record.key();
        let made = (|| -> Result<TmpEntry> {
            let (tmp, argv) = prepare(project, item.i, &item.record, item.inputs, res.cpus as usize)?;
            let spec = TaskSpec { format: TASK_FORMAT, instance: name.clone(), store: crate::instance_build::abs(&store.root), tmp: tmp.clone(), argv, threads: res.cpus as usize, record: item.record.clone() };
            write_atomic(&spec_path(store, &key), &serde_json::to_vec_pretty(&spec)?)?;
            Ok(tmp)
        })();
        match made {
            Ok(tmp) => {
                specs.push(crate::instance_build::abs(&spec_path(store, &key)));
                ready.push((item.i, name, key, tmp, lock));
            }
            Err(e) => failed.push((item.i, format!("{e:#}"))),
        }
    }
    if ready.is_empty() {
        return (Vec::new(), failed);
    }
    let array = slurm.settings.arrays && ready.len() > 1;
    let ids = match sbatch(project, slurm, res, stage, &specs, array, &[]) {
        Ok(ids) => ids,
        Err(e) => {
            for (i, _, key, tmp, _) in &ready {
                clear_job(store, key);
                let _ = crate::store::remove_tree(&tmp.dir);
                failed.push((*i, format!("submitting to Slurm: {e:#}")));
            }
            return (Vec::new(), failed);
        }
    };
    let mut out = Vec::new();
    for ((i, name, key, tmp, lock), job) in ready.into_iter().zip(ids) {
        if let Err(e) = write_record(store, &key, &job, &name) {
            ui.line(&format!("warning: cannot record Slurm job {job} of {name} (a later run cannot adopt it): {e:#}"));
        }
        ui.line(&format!("submit  {name} (Slurm job {job})"));
        out.push(Tracked::new(i, name, key, tmp, job, lock));
    }
    (out, failed)
}

fn wait(project: &Project, slurm: &Slurm, res: &JobResources, mut tracked: Vec<Tracked>, ui: &Ui, report: Report) {
    let store = &project.store;
    while !tracked.is_empty() {
        if interrupted() {
            slurm.cancel_all();
            for t in tracked.drain(..) {
                clear_job(store, &t.key);
                if let Some(s) = t.shown {
                    s.clear();
                }
                report(t.i, Err(format!("interrupted: Slurm job {} cancelled", t.job)));
            }
            return;
        }
        sleep_unless_interrupted(slurm.interval());
        if interrupted() {
            continue;
        }
        let snap = match slurm.poll() {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => {
                for t in tracked.drain(..) {
                    slurm.forget(&t.job);
                    if let Some(s) = t.shown {
                        s.clear();
                    }
                    report(t.i, Err(format!("{e:#}; Slurm job {} may still be running: a rerun adopts it", t.job)));
                }
                return;
            }
        };
        let mut k = 0;
        while k < tracked.len() {
            let t = &mut tracked[k];
            let row = snap.rows.get(&t.job).cloned();
            let ph = match &row {
                Some(r) => phase(&r.state),
                // Not listed: over (and purged), unless the listing predates the submission.
                None if snap.taken > t.since => Phase::Ended,
                None => Phase::Active,
            };
            if let Some(r) = &row {
                let sight = requeue_sight(&t.started, t.shown.is_some(), r);
                match &sight {
                    Some(Requeue::Waiting) => {
                        if let Some(s) = t.shown.take() {
                            s.clear();
                        }
                        ui.line(&format!("requeue {} (Slurm job {} {}, {})", t.name, t.job, r.state, r.reason));
                    }
                    Some(Requeue::StartedAgain) => ui.line(&format!("requeue {} (Slurm job {} was requeued and started again)", t.name, t.job)),
                    None => {}
                }
                if r.state == "RUNNING" {
                    if t.shown.is_none() || sight.is_some() {
                        t.show_running(ui, &r.nodes);
                    }
                    t.started = r.start.clone();
                }
            }
            match ph {
                Phase::Active => k += 1,
                Phase::NodeFail if t.resubmits < slurm.settings.max_resubmits => {
                    let nodes = row.as_ref().map(|r| r.nodes.clone()).unwrap_or_default();
                    match resubmit(project, slurm, res, t, &nodes) {
                        Ok(()) => {
                            ui.line(&format!("resubmit {} (node {nodes} failed; Slurm job {}, excluding {})", t.name, t.job, t.exclude.join(",")));
                            k += 1;
                        }
                        Err(e) => {
                            let t = tracked.remove(k);
                            finish_failed(project, slurm, t, &format!("node {nodes} failed and resubmitting failed: {e:#}"), report);
                        }
                    }
                }
                _ => {
                    let t = tracked.remove(k);
                    resolve(project, slurm, t, row, ui, report);
                }
            }
        }
    }
}

fn resubmit(project: &Project, slurm: &Slurm, res: &JobResources, t: &mut Tracked, nodes: &str) -> Result<()> {
    let store = &project.store;
    if !nodes.is_empty() && !t.exclude.iter().any(|n| n == nodes) {
        t.exclude.push(nodes.to_string());
    }
    let spec = crate::instance_build::abs(&spec_path(store, &t.key));
    let stage = &project.graph.pipeline.stages[project.graph.instances[t.i].stage].name;
    let ids = sbatch(project, slurm, res, stage, &[spec], false, &t.exclude)?;
    slurm.forget(&t.job);
    t.job = ids[0].clone();
    t.since = Instant::now();
    t.resubmits += 1;
    t.started.clear();
    if let Some(s) = t.shown.take() {
        s.clear();
    }
    write_record(store, &t.key, &t.job, &t.name)
}

/// A task left Slurm's active states: find its entry (waiting out filesystem latency where
/// one is expected) or report how it failed.
fn resolve(project: &Project, slurm: &Slurm, t: Tracked, row: Option<Row>, ui: &Ui, report: Report) {
    let store = &project.store;
    // A job purged from squeue's listing: sacct knows how it ended, where there is accounting.
    let state = row.as_ref().map(|r| r.state.clone()).or_else(|| slurm.accounting_state(&t.job)).unwrap_or_default();
    // Completed (or gone without a trace): the entry is expected; FAILED: the outcome is.
    let expect_files = matches!(phase(&state), Phase::Completed) || state.is_empty() || state.starts_with("FAILED");
    let wait_for = if expect_files { Duration::from_secs_f64(slurm.settings.latency_wait_s) } else { Duration::ZERO };
    let start = Instant::now();
    loop {
        match store.lookup(&t.key) {
            Ok(Lookup::Hit(m)) => {
                clear_job(store, &t.key);
                slurm.forget(&t.job);
                // Slurm's own log of a job that went well is empty: drop it.
                let own = slurm_log_dir(store).join(format!("{}.out", t.job));
                if std::fs::metadata(&own).is_ok_and(|m| m.len() == 0) {
                    let _ = std::fs::remove_file(&own);
                }
                let msg = format!("done    {} ({})", t.name, m.run_summary());
                match t.shown {
                    Some(s) => s.done(ui, &msg),
                    None => ui.line(&msg),
                }
                report(t.i, Ok((*m, true)));
                return;
            }
            Ok(_) => {}
            Err(e) => {
                finish_failed(project, slurm, t, &format!("reading the cache entry: {e:#}"), report);
                return;
            }
        }
        if outcome_path(&t.tmp).exists() || start.elapsed() >= wait_for || interrupted() {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let outcome: Option<TaskOutcome> = std::fs::read(outcome_path(&t.tmp)).ok().and_then(|b| serde_json::from_slice(&b).ok());
    let what = match (&outcome, state.as_str()) {
        (Some(o), _) => format!("{} after {:.1} s on {} (Slurm job {})", o.describe, o.wall_s, o.host, t.job),
        (None, "COMPLETED") => format!(
            "Slurm job {} COMPLETED but its cache entry did not appear within {} s (raise executor.slurm.latency_wait_s for a slow shared filesystem)",
            t.job, slurm.settings.latency_wait_s
        ),
        (None, "") => format!("Slurm job {} left the queue without a result", t.job),
        (None, s) => {
            let reason = row.as_ref().map(|r| r.reason.as_str()).filter(|r| !r.is_empty() && *r != "None").map(|r| format!(", {r}")).unwrap_or_default();
            format!("Slurm job {} ended {s}{reason}", t.job)
        }
    };
    finish_failed(project, slurm, t, &what, report);
}

fn finish_failed(project: &Project, slurm: &Slurm, t: Tracked, what: &str, report: Report) {
    let store = &project.store;
    clear_job(store, &t.key);
    slurm.forget(&t.job);
    if let Some(s) = t.shown {
        s.clear();
    }
    let slurm_log = slurm_log_dir(store).join(format!("{}.out", t.job));
    let mut msg = if t.tmp.dir.exists() {
        failure(project, t.tmp, &t.name, what).unwrap_or_else(|e| format!("{what} (and keeping its folder failed: {e:#})"))
    } else {
        what.to_string()
    };
    let own = tail(&slurm_log, 5);
    if !own.is_empty() {
        msg.push_str(&format!("\n    Slurm's log {}:", slurm_log.display()));
        for l in own {
            msg.push_str("\n    | ");
            msg.push_str(&l);
        }
    }
    report(t.i, Err(msg));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(state: &str, start: &str) -> Row {
        Row { id: "7".into(), state: state.into(), reason: "None".into(), nodes: "vm".into(), start: start.into() }
    }

    #[test]
    fn a_requeue_is_seen_whatever_state_the_poll_between_caught() {
        let t0 = "2026-12-25T04:46:54";
        // Never seen running: nothing to call a requeue.
        assert_eq!(requeue_sight("", false, &row("PENDING", "N/A")), None);
        assert_eq!(requeue_sight("", false, &row("RUNNING", t0)), None);
        // The same run, listed again (or completing): no requeue.
        assert_eq!(requeue_sight(t0, true, &row("RUNNING", t0)), None);
        assert_eq!(requeue_sight(t0, true, &row("COMPLETING", t0)), None);
        // Back in the queue, whether the poll before saw it RUNNING or COMPLETING.
        for s in ["PENDING", "REQUEUED", "PREEMPTED", "REQUEUE_HOLD"] {
            assert_eq!(requeue_sight(t0, true, &row(s, "2026-12-25T04:46:56")), Some(Requeue::Waiting), "{s}");
        }
        // The wait already reported (shown cleared): running again is just running.
        assert_eq!(requeue_sight(t0, false, &row("PENDING", "N/A")), None);
        assert_eq!(requeue_sight(t0, false, &row("RUNNING", "2026-12-25T04:46:57")), None);
        // Requeued and started again between two polls (the poll caught it RUNNING, or
        // COMPLETING on the way out, and then RUNNING with another start).
        assert_eq!(requeue_sight(t0, true, &row("RUNNING", "2026-12-25T04:46:57")), Some(Requeue::StartedAgain));
    }
}
