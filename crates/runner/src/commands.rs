//! The commands besides `run`: `dag`, `verify`, `gc`, `show`.

use crate::lock::InstanceLock;
use crate::project::Project;
use crate::status::{assess, Freshness};
use crate::store::{remove_tree, tree_size};
use anyhow::Result;
use std::collections::BTreeSet;
use std::fmt::Write;

/// `flypipe dag`: the stage graph as text, or as Graphviz DOT.
pub fn dag(project: &Project, dot: bool) -> String {
    let p = project.pipeline();
    let count = |si: usize| project.graph.of_stage(si).count();
    let mut s = String::new();
    if dot {
        s.push_str("digraph flypipe {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n");
        for (si, st) in p.stages.iter().enumerate() {
            let axes: Vec<&str> = st.matrix.iter().map(|(a, _)| a.as_str()).collect();
            let inst = if axes.is_empty() { String::new() } else { format!("\\n{} instances ({})", count(si), axes.join(" x ")) };
            let _ = writeln!(s, "  \"{}\" [label=\"{}{inst}\"];", st.name, st.name);
        }
        for st in &p.stages {
            for d in &st.deps {
                let _ = writeln!(s, "  \"{d}\" -> \"{}\";", st.name);
            }
        }
        s.push_str("}\n");
    } else {
        let _ = writeln!(s, "profile {} ({} stages, {} instances)", p.profile, p.stages.len(), project.graph.instances.len());
        let mut order: Vec<usize> = Vec::new();
        for inst in &project.graph.instances {
            if !order.contains(&inst.stage) {
                order.push(inst.stage);
            }
        }
        for si in order {
            let st = &p.stages[si];
            let axes: Vec<String> = st.matrix.iter().map(|(a, v)| format!("{a}:{}", v.len())).collect();
            let inst = if axes.is_empty() { String::new() } else { format!(" [{} = {}]", axes.join(" x "), count(si)) };
            let deps = if st.deps.is_empty() { String::new() } else { format!("  <- {}", st.deps.join(", ")) };
            let _ = writeln!(s, "{}{inst}{deps}", st.name);
            if !st.desc.is_empty() {
                let _ = writeln!(s, "    {}", st.desc);
            }
        }
    }
    s
}

/// `flypipe verify`: rehashes every entry; corrupt ones are quarantined. Returns report lines
/// and the number of corrupt entries.
pub fn verify(project: &Project) -> Result<(Vec<String>, usize)> {
    let store = &project.store;
    let mut lines = Vec::new();
    let (mut ok, mut bad, mut bytes) = (0usize, 0usize, 0u64);
    for key in store.keys()? {
        let problem = match store.read_manifest(&key) {
            Ok(Some(m)) if m.key != key || m.record.key() != key => Some("manifest does not match its key".to_string()),
            Ok(Some(m)) => {
                bytes += m.files.iter().map(|f| f.size).sum::<u64>();
                store.check(&m, true).map(|r| format!("{} ({r})", m.instance))
            }
            Ok(None) => Some("no manifest".to_string()),
            Err(e) => Some(format!("{e:#}")),
        };
        match problem {
            None => ok += 1,
            Some(p) => {
                bad += 1;
                let moved = store.quarantine(&key)?;
                lines.push(format!("CORRUPT {key}: {p}; moved to {}", moved.display()));
            }
        }
    }
    lines.push(format!("verified {} entries ({:.1} MB): {ok} ok, {bad} corrupt", ok + bad, bytes as f64 / 1e6));
    Ok((lines, bad))
}

/// `flypipe gc`: removes entries no profile's lock file (`pipeline.lock`, `pipeline.*.lock`)
/// references, dead temporary folders and quarantined entries (with `all`, also failed-run logs,
/// resumable scratch state and Slurm's own job logs).
pub fn gc(project: &Project, dry_run: bool, all: bool) -> Result<Vec<String>> {
    let store = &project.store;
    let mut locks = vec![project.lock_file()?];
    for path in crate::lockfile::all_files(&project.root) {
        locks.push(crate::lockfile::LockFile::read(&path)?);
    }
    let referenced: BTreeSet<&str> = locks.iter().flat_map(|l| l.instances.values().map(|i| i.key.as_str())).collect();
    let mut lines = Vec::new();
    let mut freed = 0u64;
    let mut remove = |path: std::path::PathBuf, what: &str, lines: &mut Vec<String>| -> Result<()> {
        let size = tree_size(&path);
        freed += size;
        lines.push(format!("{} {what} {} ({:.1} MB)", if dry_run { "would remove" } else { "remove" }, path.display(), size as f64 / 1e6));
        if !dry_run {
            remove_tree(&path)?;
        }
        Ok(())
    };
    for key in store.keys()? {
        if referenced.contains(key.as_str()) {
            continue;
        }
        // Skip an entry a running `flypipe run` holds.
        let Some(_l) = InstanceLock::try_acquire(&store.lock_path(&key))? else { continue };
        remove(store.entry_dir(&key), "entry", &mut lines)?;
    }
    let mut dirs = vec!["tmp", "quarantine"];
    if all {
        dirs.extend(["failed", "scratch", "slurm"]);
    }
    for d in dirs {
        let Ok(rd) = std::fs::read_dir(store.root.join(d)) else { continue };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let key = name.split('.').find(|p| p.len() == 64).unwrap_or("");
            if (d == "tmp" || d == "scratch") && !key.is_empty() {
                // A temporary folder whose instance lock is held belongs to a live run.
                if InstanceLock::try_acquire(&store.lock_path(key))?.is_none() {
                    continue;
                }
                // So does one a Slurm job of a dead runner may still be writing (a later run
                // adopts the job or clears its record).
                if crate::slurm_run::record_path(store, key).exists() {
                    continue;
                }
            }
            remove(e.path(), d, &mut lines)?;
        }
    }
    lines.push(format!("{} {:.1} MB", if dry_run { "would free" } else { "freed" }, freed as f64 / 1e6));
    Ok(lines)
}

/// `flypipe show SELECTOR`: where each instance's outputs are, with sizes, times and metrics.
pub fn show(project: &Project, selector: &str) -> Result<Vec<String>> {
    let a = assess(project)?;
    let mut out = Vec::new();
    for i in project.graph.select(selector)? {
        let x = &a[i];
        match &x.freshness {
            Freshness::Fresh(m) => {
                let dir = project.store.entry_dir(&m.key);
                out.push(format!("{}  (fresh, key {})", x.instance, &m.key[..16]));
                out.push(format!("  outputs  {}", dir.join("out").display()));
                out.push(format!("  log      {}", dir.join(&m.log).display()));
                out.push(format!("  ran      {}", m.run_summary()));
                for f in &m.files {
                    out.push(format!("  {:>12}  {}  {}", f.size, &f.hash[..12], f.path));
                }
                if m.metrics.as_object().is_some_and(|o| !o.is_empty()) {
                    out.push(format!("  metrics  {}", m.metrics));
                }
            }
            Freshness::Stale(r) => out.push(format!("{}  (not built for the current configuration: {})", x.instance, r[0])),
        }
    }
    Ok(out)
}

/// `experiments`: every `experiments/*.yaml` under `root` with its profile, question, overrides,
/// what it runs and whether it has run (its lock file), or the command that runs it.
pub fn experiments(root: &std::path::Path) -> Result<Vec<String>> {
    use crate::experiment::{list_names, Experiment};
    let names = list_names(root)?;
    if names.is_empty() {
        return Ok(vec![format!("no experiments (add {}/NAME.yaml: question, profile, overrides, run)", crate::experiment::DIR)]);
    }
    let mut out = Vec::new();
    for n in names {
        let e = Experiment::load(root, &n)?;
        let profile = e.profile.clone().unwrap_or_else(|| "(default)".into());
        out.push(format!("{n}  [profile {profile}]  {}", e.question));
        for (k, v, _) in &e.overrides {
            out.push(format!("    {k}: {v}"));
        }
        if !e.run.is_empty() {
            out.push(format!("    run: {}{}", e.run.join(" "), e.until.as_ref().map(|u| format!(" (until {u})")).unwrap_or_default()));
        }
        if let Some(f) = &e.finding {
            out.push(format!("    finding: {f}"));
        }
        let ran: Vec<String> = crate::lockfile::all_files(root)
            .into_iter()
            .filter_map(|p| p.file_name().and_then(|f| f.to_str()).map(str::to_string))
            .filter(|f| f.ends_with(&format!(".{n}.lock")))
            .collect();
        out.push(if ran.is_empty() { format!("    not run yet: {}", e.command()) } else { format!("    last run recorded in {}", ran.join(", ")) });
    }
    Ok(out)
}
