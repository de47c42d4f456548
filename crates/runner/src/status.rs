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
