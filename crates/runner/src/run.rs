//! `flypipe run`: bring the selected instances up to date.
//!
//! An instance is ready once every upstream instance is resolved (cached or run) and its output
//! hash is known; then its key is computed and looked up. A miss is built by a worker: take the
//! instance lock (waiting if another `flypipe run` is building the same key), look again, run the
//! stage into a temporary folder, commit. Independent instances run in parallel (`-j N`). After
//! the run, `pipeline.lock` is updated and published stages are copied out.

use crate::exec::run_stage;
use crate::executor::ExecutorKind;
use crate::slurm::{install_interrupt_handler, interrupted, Slurm};
use crate::instance_build::{abs, failure, lock_instance, now_unix, prepare};
use crate::slurm_run::{build_group, Item};
use crate::graph::Graph;
use crate::lockfile::{LockFile, LockedInstance};
use crate::project::Project;
use crate::publish::publish;
use crate::store::{remove_tree, Lookup, Manifest};
use crate::ui::Ui;
use anyhow::{bail, Context, Result};
use flypipe_stage::Input;
use std::collections::BTreeMap;
use std::sync::mpsc;

/// Options of `flypipe run`.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// `all`, or instance selectors (their dependents are included).
    pub targets: Vec<String>,
    /// Print what would run, run nothing.
    pub dry_run: bool,
    /// Selectors of instances to rerun even when cached.
    pub force: Vec<String>,
    /// Stop after this selector (run only it and what it needs).
    pub until: Option<String>,
    /// Instances at once (with the slurm executor: instances submitted and not yet resolved).
    pub jobs: usize,
    /// The executor, overriding `pipeline.yaml`'s `executor.kind`.
    pub executor: Option<ExecutorKind>,
}

/// What happened to each instance of the plan.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Found in the cache.
    Cached,
    /// Ran and committed.
    Ran,
    /// Would run (dry run).
    WouldRun,
    /// Failed, with the message.
    Failed(String),
    /// Not run because an upstream instance failed.
    Skipped(String),
}

/// The result of a run: instance name -> outcome, in graph order.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Outcomes in graph order.
    pub outcomes: Vec<(String, Outcome)>,
}

impl RunReport {
    /// Number of instances with an outcome matching `f`.
    pub fn count(&self, f: impl Fn(&Outcome) -> bool) -> usize {
        self.outcomes.iter().filter(|(_, o)| f(o)).count()
    }

    /// Names of the instances that ran.
    pub fn ran(&self) -> Vec<&str> {
        self.outcomes.iter().filter(|(_, o)| *o == Outcome::Ran).map(|(n, _)| n.as_str()).collect()
    }
}

/// Marks the instances a run covers: the targets with their dependents, cut by `until`, plus
/// whatever they need upstream.
pub fn plan(graph: &Graph, targets: &[String], until: Option<&str>) -> Result<Vec<bool>> {
    let n = graph.instances.len();
    let mut mark = if targets.is_empty() || targets.iter().any(|t| t == "all") {
        vec![true; n]
    } else {
        let mut roots = Vec::new();
        for t in targets {
            roots.extend(graph.select(t)?);
        }
        graph.with_dependents(&roots)
    };
    if let Some(u) = until {
        let upto = graph.with_dependencies(&graph.select(u)?);
        for i in 0..n {
            mark[i] &= upto[i];
        }
    }
    let roots: Vec<usize> = (0..n).filter(|&i| mark[i]).collect();
    Ok(graph.with_dependencies(&roots))
}

enum State {
    Pending,
    /// Looked up and missed; waits for a worker.
    Waiting(Box<crate::key::KeyRecord>),
    Running,
    Done(Box<Manifest>),
    DryRun,
    Failed,
    Skipped,
}

/// Runs the plan. Returns the report; failures are in it (the caller sets the exit status).
pub fn run(project: &Project, opts: &RunOptions, ui: &Ui) -> Result<RunReport> {
    let graph = &project.graph;
    let n = graph.instances.len();
    let in_plan = plan(graph, &opts.targets, opts.until.as_deref())?;
    let mut forced = vec![false; n];
    for f in &opts.force {
        for i in graph.select(f)? {
            if !in_plan[i] {
                bail!("--force {f}: {} is not part of this run", graph.instances[i].name);
            }
            forced[i] = true;
        }
    }
    if !opts.dry_run {
        // The guard of the lock-file update exists before any stage writes, so that recording
        // what did complete needs no new space on a disk the stages filled.
        let guard = project.lock_guard();
        if let Some(dir) = guard.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::OpenOptions::new().create(true).append(true).open(&guard).with_context(|| format!("creating {}", guard.display()))?;
    }
    let jobs = opts.jobs.max(1);
    let kind = opts.executor.unwrap_or(project.pipeline().executor.kind);
    let slurm = match kind {
        ExecutorKind::Slurm if !opts.dry_run => {
            let s = Slurm::connect(project.pipeline().executor.slurm.clone())?;
            // Ctrl-C, SIGTERM, SIGHUP: cancel this run's jobs, then leave.
            install_interrupt_handler();
            Some(s)
        }
        _ => None,
    };
    let slurm = slurm.as_ref();
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    // Threads follow the work: an instance gets the cores the running ones leave, shared with
    // the others that start with it (a lone instance gets every core; -j 2 on 2 cores with many
    // ready instances gives each 1).
    let mut in_use = 0usize;
    let mut threads_of = vec![0usize; n];
    let mut state: Vec<State> = (0..n).map(|_| State::Pending).collect();
    let mut outcome: Vec<Option<Outcome>> = vec![None; n];
    let (tx, rx) = mpsc::channel::<(usize, Result<(Manifest, bool), String>)>();

    std::thread::scope(|scope| -> Result<()> {
        let mut running = 0usize;
        loop {
            let mut progressed = false;
            for i in 0..n {
                if !in_plan[i] || !matches!(state[i], State::Pending) {
                    continue;
                }
                let inst = &graph.instances[i];
                if let Some(&bad) = inst.deps.iter().find(|&&d| matches!(state[d], State::Failed | State::Skipped)) {
                    state[i] = State::Skipped;
                    outcome[i] = Some(Outcome::Skipped(format!("upstream {} did not complete", graph.instances[bad].name)));
                    ui.line(&format!("skip    {} (upstream {} did not complete)", inst.name, graph.instances[bad].name));
                    progressed = true;
                    continue;
                }
                if inst.deps.iter().any(|&d| matches!(state[d], State::DryRun)) {
                    state[i] = State::DryRun;
                    outcome[i] = Some(Outcome::WouldRun);
                    ui.line(&format!("would run {} (after its inputs are rebuilt)", inst.name));
                    progressed = true;
                    continue;
                }
                if !inst.deps.iter().all(|&d| matches!(state[d], State::Done(_))) {
                    continue;
                }
                let record = match inputs_record(project, &state, i) {
                    Ok(r) => r,
                    Err(e) => {
                        ui.line(&format!("FAILED  {}: {e:#}", inst.name));
                        state[i] = State::Failed;
                        outcome[i] = Some(Outcome::Failed(format!("{e:#}")));
                        progressed = true;
                        continue;
                    }
                };
                let key = record.key();
                if !forced[i] {
                    match project.store.lookup(&key)? {
                        Lookup::Hit(m) => {
                            ui.line(&format!("cached  {}", inst.name));
                            state[i] = State::Done(m);
                            outcome[i] = Some(Outcome::Cached);
                            progressed = true;
                            continue;
                        }
                        Lookup::Corrupt { reason, moved_to } => {
                            ui.line(&format!("corrupt {}: {reason}; entry moved to {} and rebuilt", inst.name, moved_to.display()));
                        }
                        Lookup::Miss => {}
                    }
                }
                if opts.dry_run {
                    progressed = true;
                    ui.line(&format!("would run {}{}", inst.name, if forced[i] { " (forced)" } else { "" }));
                    state[i] = State::DryRun;
                    outcome[i] = Some(Outcome::WouldRun);
                    continue;
                }
                state[i] = State::Waiting(Box::new(record));
                progressed = true;
            }
            // Slurm: submit the waiting instances, one submission per stage.
            if let Some(sl) = slurm.filter(|_| !interrupted()) {
                let mut groups: BTreeMap<usize, Vec<Item>> = BTreeMap::new();
                for i in 0..n {
                    if running >= jobs {
                        break;
                    }
                    if !matches!(state[i], State::Waiting(_)) {
                        continue;
                    }
                    let State::Waiting(record) = std::mem::replace(&mut state[i], State::Running) else { unreachable!() };
                    running += 1;
                    let inputs = job_inputs(project, &state, i);
                    groups.entry(graph.instances[i].stage).or_default().push(Item { i, record: *record, inputs, force: forced[i] });
                }
                for (_, items) in groups {
                    let tx = tx.clone();
                    scope.spawn(move || build_group(project, sl, items, ui, &|i, r| {
                        let _ = tx.send((i, r));
                    }));
                }
            }
            // Locally: start waiting instances, in graph order, while workers are free.
            if slurm.is_none() {
                for i in 0..n {
                    if running >= jobs {
                        break;
                    }
                    if !matches!(state[i], State::Waiting(_)) {
                        continue;
                    }
                    let waiting = state.iter().filter(|s| matches!(s, State::Waiting(_))).count();
                    let threads = share_of_cores(cores, in_use, jobs - running, waiting);
                    let State::Waiting(record) = std::mem::replace(&mut state[i], State::Running) else { unreachable!() };
                    running += 1;
                    in_use += threads;
                    threads_of[i] = threads;
                    let tx = tx.clone();
                    let force = forced[i];
                    let job_inputs = job_inputs(project, &state, i);
                    scope.spawn(move || {
                        let r = build(project, i, &record, job_inputs, force, threads, ui).map_err(|e| format!("{e:#}"));
                        let _ = tx.send((i, r));
                    });
                }
            }
            if running == 0 {
                if progressed && !interrupted() {
                    continue;
                }
                break;
            }
            let (i, r) = rx.recv().expect("workers hold a sender");
            running -= 1;
            in_use -= threads_of[i];
            match r {
                Ok((m, ran)) => {
                    state[i] = State::Done(Box::new(m));
                    outcome[i] = Some(if ran { Outcome::Ran } else { Outcome::Cached });
                }
                Err(e) => {
                    ui.line(&format!("FAILED  {}: {e}", graph.instances[i].name));
                    state[i] = State::Failed;
                    outcome[i] = Some(Outcome::Failed(e));
                }
            }
        }
        Ok(())
    })?;

    // Record and publish what this run resolved.
    let mut resolved = BTreeMap::new();
    for i in 0..n {
        if let State::Done(m) = &state[i] {
            resolved.insert(graph.instances[i].name.clone(), LockedInstance::from_manifest(m));
        }
    }
    if !opts.dry_run {
        let keep: Vec<String> = graph.instances.iter().map(|i| i.name.clone()).collect();
        LockFile::update(&project.lock_path, &project.lock_guard(), &project.pipeline().profile, &resolved, &keep)?;
        for (si, stage) in project.pipeline().stages.iter().enumerate() {
            let Some(folder) = &stage.publish else { continue };
            let all: Vec<usize> = graph.of_stage(si).collect();
            let done: Vec<&Manifest> = all.iter().filter_map(|&i| if let State::Done(m) = &state[i] { Some(&**m) } else { None }).collect();
            if !done.is_empty() && done.len() == all.len() {
                // A named experiment publishes beside the profile's outputs, never over them
                // (as it keeps its own lock file): FOLDER/experiments/NAME/.
                let shown = match &project.pipeline().experiment {
                    Some(name) => format!("{folder}/{}/{name}", crate::experiment::DIR),
                    None => folder.to_string(),
                };
                let wrote = publish(&project.store, &project.root.join(&shown), &done, all.len() == 1)
                    .with_context(|| format!("publishing {} into {shown}/", stage.name))?;
                if wrote > 0 {
                    ui.line(&format!("publish {} -> {shown}/ ({wrote} files)", stage.name));
                }
            }
        }
    }
    if interrupted() {
        bail!("interrupted: this run's Slurm jobs were cancelled (a rerun picks up what finished)");
    }
    let outcomes = (0..n).filter(|&i| in_plan[i]).map(|i| (graph.instances[i].name.clone(), outcome[i].clone().unwrap_or(Outcome::Skipped("not reached".into())))).collect();
    Ok(RunReport { outcomes })
}

fn inputs_record(project: &Project, state: &[State], i: usize) -> Result<crate::key::KeyRecord> {
    let inputs = project.graph.instances[i]
        .deps
        .iter()
        .map(|&d| match &state[d] {
            State::Done(m) => (project.graph.instances[d].name.clone(), m.output_hash.clone()),
            _ => unreachable!("inputs are resolved before a record is made"),
        })
        .collect();
    project.record(i, inputs)
}

fn job_inputs(project: &Project, state: &[State], i: usize) -> BTreeMap<String, Vec<Input>> {
    let g = &project.graph;
    let mut map: BTreeMap<String, Vec<Input>> = BTreeMap::new();
    for &d in &g.instances[i].deps {
        let State::Done(m) = &state[d] else { continue };
        let up = &g.instances[d];
        let dir = std::path::absolute(project.store.entry_dir(&m.key).join("out")).unwrap_or_else(|_| project.store.entry_dir(&m.key).join("out"));
        map.entry(g.pipeline.stages[up.stage].name.clone()).or_default().push(Input {
            instance: up.name.clone(),
            matrix: up.matrix.iter().map(|(a, v)| (a.clone(), v.to_json())).collect(),
            dir,
            hash: m.output_hash.clone(),
        });
    }
    if g.pipeline.stages[g.instances[i].stage].experiments {
        // record() has read them already, so this cannot fail here.
        if let Ok(x) = project.experiment_inputs() {
            for f in &x.found {
                let dir = abs(&project.store.entry_dir(&f.manifest.key).join("out"));
                map.entry(format!("{}{}", crate::experiment_inputs::INPUT_PREFIX, f.experiment)).or_default().push(Input {
                    instance: f.manifest.instance.clone(),
                    matrix: f.manifest.record.matrix.clone(),
                    dir,
                    hash: f.manifest.output_hash.clone(),
                });
            }
        }
    }
    map
}

/// Threads for an instance that starts now: the cores the running instances do not use
/// (`cores - in_use`), split evenly among the instances that can start together (`free_slots`
/// workers, `waiting` ready instances, this one included); at least 1.
pub fn share_of_cores(cores: usize, in_use: usize, free_slots: usize, waiting: usize) -> usize {
    let together = free_slots.min(waiting).max(1);
    (cores.saturating_sub(in_use) / together).max(1)
}

/// Builds one instance under its lock on this machine. Returns the manifest and whether the stage
/// actually ran.
fn build(project: &Project, i: usize, record: &crate::key::KeyRecord, inputs: BTreeMap<String, Vec<Input>>, force: bool, threads: usize, ui: &Ui) -> Result<(Manifest, bool)> {
    let inst = &project.graph.instances[i];
    let key = record.key();
    let store = &project.store;
    let _lock = lock_instance(project, &key, &inst.name, ui)?;
    if !force {
        if let Lookup::Hit(m) = store.lookup(&key)? {
            ui.line(&format!("cached  {} (built by a concurrent run)", inst.name));
            return Ok((*m, false));
        }
    }
    crate::slurm_run::refuse_if_a_job_builds(project, &key, &inst.name)?;
    let (tmp, argv) = prepare(project, i, record, inputs, threads)?;
    let shown = ui.start(&inst.name, tmp.log.clone());
    let started = now_unix();
    let result = run_stage(&argv, &tmp.job, &tmp.work, &tmp.log, threads);
    let finished = now_unix();
    match result {
        Ok(o) if o.success() => {
            match store.commit(tmp, &inst.name, record, o.timing(started, finished, threads, None)) {
                Ok(m) => {
                    shown.done(ui, &format!("done    {} ({})", inst.name, m.run_summary()));
                    Ok((m, true))
                }
                Err(e) => {
                    shown.clear();
                    Err(e)
                }
            }
        }
        Ok(o) => {
            let msg = failure(project, tmp, &inst.name, &format!("{} after {:.1} s", o.describe(), o.wall_s))?;
            shown.clear();
            bail!("{msg}")
        }
        Err(e) => {
            let _ = remove_tree(&tmp.dir);
            shown.clear();
            Err(e.into())
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn threads_follow_the_work() {
        use super::share_of_cores;
        assert_eq!(share_of_cores(2, 0, 2, 1), 2, "a lone instance gets every core");
        assert_eq!(share_of_cores(2, 0, 2, 16), 1, "two at once share them");
        assert_eq!(share_of_cores(2, 1, 1, 15), 1, "the second gets what the first leaves");
        assert_eq!(share_of_cores(2, 2, 1, 1), 1, "at least one");
        assert_eq!(share_of_cores(16, 0, 4, 3), 5);
    }
}
