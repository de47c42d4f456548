//! `status` and `why`: for every instance, whether its cache entry is current, and if not, which
//! field of its key changed since the last run (`pipeline.lock`).

use crate::key::{diff, KeyRecord};
use crate::project::Project;
use crate::store::{Lookup, Manifest};
use anyhow::Result;
use std::collections::BTreeMap;

/// The state of one instance.
#[derive(Debug, Clone)]
pub enum Freshness {
    /// Its current key has a valid cache entry.
    Fresh(Box<Manifest>),
    /// It will run; the reasons, one per changed field.
    Stale(Vec<String>),
}

/// One instance's assessment.
#[derive(Debug, Clone)]
pub struct Assessment {
    /// Instance name.
    pub instance: String,
    /// Fresh or stale.
    pub freshness: Freshness,
    /// The current key, when all inputs are fresh (otherwise it depends on outputs not yet made).
    pub key: Option<String>,
}

/// Assesses every instance in graph order.
pub fn assess(project: &Project) -> Result<Vec<Assessment>> {
    let lock = project.lock_file()?;
    let g = &project.graph;
    let mut out: Vec<Assessment> = Vec::with_capacity(g.instances.len());
    for (i, inst) in g.instances.iter().enumerate() {
        let mut inputs = BTreeMap::new();
        let mut pending = Vec::new();
        for &d in &inst.deps {
            match &out[d].freshness {
                Freshness::Fresh(m) => {
                    inputs.insert(g.instances[d].name.clone(), m.output_hash.clone());
                }
                Freshness::Stale(_) => pending.push(g.instances[d].name.clone()),
            }
        }
        let record = match project.record(i, inputs) {
            Ok(r) => r,
            Err(e) => {
                out.push(Assessment { instance: inst.name.clone(), freshness: Freshness::Stale(vec![format!("error: {e:#}")]), key: None });
                continue;
            }
        };
        let locked = lock.instances.get(&inst.name);
        if pending.is_empty() {
            let key = record.key();
            let freshness = match project.store.lookup(&key)? {
                Lookup::Hit(m) => Freshness::Fresh(m),
                Lookup::Corrupt { reason, moved_to } => {
                    Freshness::Stale(vec![format!("cache entry was corrupt ({reason}); moved to {}", moved_to.display())])
                }
                Lookup::Miss => {
                    let mut r = reasons(locked.map(|l| (&l.key, &l.record)), &key, &record, &[]);
                    if let Some(q) = project.store.quarantined(&key) {
                        r.insert(0, format!("cache entry was corrupt and is in quarantine ({}; `flypipe verify` says which file)", q.display()));
                    }
                    if let Some(job) = crate::slurm_run::read_record(&project.store, &key) {
                        r.insert(0, format!("being built by Slurm job {} (submitted by {})", job.job, job.runner));
                    }
                    Freshness::Stale(r)
                }
            };
            out.push(Assessment { instance: inst.name.clone(), freshness, key: Some(key) });
        } else {
            let r = reasons(locked.map(|l| (&l.key, &l.record)), "", &record, &pending);
            out.push(Assessment { instance: inst.name.clone(), freshness: Freshness::Stale(r), key: None });
        }
    }
    Ok(out)
}

/// Why an instance is stale, compared with its record in the last run.
fn reasons(locked: Option<(&String, &KeyRecord)>, key: &str, now: &KeyRecord, pending: &[String]) -> Vec<String> {
    let Some((old_key, old)) = locked else {
        return vec!["never run".to_string()];
    };
    if pending.is_empty() && old_key == key {
        return vec!["cache entry missing (removed by gc or by hand)".to_string()];
    }
    let mut r: Vec<String> = diff(old, now);
    if !pending.is_empty() {
        // Inputs of stale upstreams are unknown until they rerun (they may reproduce their bytes).
        r.retain(|l| !pending.iter().any(|p| l.starts_with(&format!("input {p} "))));
        for p in pending {
            r.push(format!("input {p} is stale (reruns first; if its outputs come out identical this instance stays cached)"));
        }
    }
    if r.is_empty() {
        r.push("cache entry missing".to_string());
    }
    r
}

/// Lines for `flypipe status`.
pub fn status_lines(a: &[Assessment]) -> Vec<String> {
    a.iter()
        .map(|x| match &x.freshness {
            Freshness::Fresh(_) => format!("fresh   {}", x.instance),
            Freshness::Stale(r) => {
                let extra = if r.len() > 1 { format!(" (+{} more)", r.len() - 1) } else { String::new() };
                format!("stale   {}: {}{extra}", x.instance, r[0])
            }
        })
        .collect()
}

/// How far the profile's lock file (the last run's record, `pipeline.lock` for the default
/// profile) is from this checkout: the instances it records whose stage code, parameters or
/// environment differ from what this checkout would build, and those no longer in the pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct LockAge {
    /// The lock file's name.
    pub file: String,
    /// Instances it records.
    pub recorded: usize,
    /// Of those, built by other code than this checkout's (its stage's code identity differs).
    pub other_code: Vec<String>,
    /// Built with the same code but other parameters or environment facts.
    pub other_config: Vec<String>,
    /// Recorded but not in the pipeline any more.
    pub gone: Vec<String>,
}

impl LockAge {
    /// The lock file's instances compared with `project`'s (nothing recorded: `None`).
    pub fn of(project: &Project) -> Result<Option<LockAge>> {
        let lock = project.lock_file()?;
        if lock.instances.is_empty() {
            return Ok(None);
        }
        let file = project.lock_path.file_name().and_then(|f| f.to_str()).unwrap_or("pipeline.lock").to_string();
        let mut age = LockAge { file, recorded: lock.instances.len(), other_code: vec![], other_config: vec![], gone: vec![] };
        for (name, locked) in &lock.instances {
            let Some(ii) = project.graph.instances.iter().position(|i| &i.name == name) else {
                age.gone.push(name.clone());
                continue;
            };
            let now = project.record(ii, locked.record.inputs.clone())?;
            if now.code.hash != locked.record.code.hash {
                age.other_code.push(name.clone());
            } else if now.params != locked.record.params || now.env != locked.record.env {
                age.other_config.push(name.clone());
            }
        }
        Ok(Some(age))
    }

    /// Instances the record no longer describes.
    pub fn outdated(&self) -> usize {
        self.other_code.len() + self.other_config.len() + self.gone.len()
    }

    /// The line `status` ends with when the record is out of date (`None` when it is not).
    pub fn line(&self) -> Option<String> {
        if self.outdated() == 0 {
            return None;
        }
        let mut parts = Vec::new();
        if !self.other_code.is_empty() {
            parts.push(format!("{} built by other code than this checkout's (first: {})", self.other_code.len(), self.other_code[0]));
        }
        if !self.other_config.is_empty() {
            parts.push(format!("{} with other parameters or environment (first: {})", self.other_config.len(), self.other_config[0]));
        }
        if !self.gone.is_empty() {
            parts.push(format!("{} no longer in the pipeline (first: {})", self.gone.len(), self.gone[0]));
        }
        Some(format!(
            "record  {} is out of date: {} of the {} instances it records: {}; `flypipe run all` renews it",
            self.file,
            self.outdated(),
            self.recorded,
            parts.join("; ")
        ))
    }
}

/// Lines for `flypipe why SELECTOR`.
pub fn why_lines(project: &Project, a: &[Assessment], selector: &str) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for i in project.graph.select(selector)? {
        let x = &a[i];
        match &x.freshness {
            Freshness::Fresh(m) => out.push(format!("{}: up to date (key {})", x.instance, &m.key[..16])),
            Freshness::Stale(r) => {
                out.push(format!("{}: will run because", x.instance));
                out.extend(r.iter().map(|l| format!("  {l}")));
            }
        }
    }
    Ok(out)
}
