//! `pipeline.lock`: for every instance of the last run, its key, the key record (parameters,
//! code, environment, input hashes) and its output hashes. Commit it next to `pipeline.yaml`, as
//! `dvc.lock` is committed; `status` and `why` compare against it.

use crate::key::KeyRecord;
use crate::lock::InstanceLock;
use crate::store::{write_atomic, Manifest};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use crate::pipeline::Pipeline;
use std::path::{Path, PathBuf};

/// Version of the lock-file format.
pub const LOCK_FORMAT: u32 = 1;

/// One instance in `pipeline.lock`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockedInstance {
    /// Cache key.
    pub key: String,
    /// The key record.
    pub record: KeyRecord,
    /// Output content hash.
    pub output_hash: String,
    /// Output file -> blake3.
    pub outputs: BTreeMap<String, String>,
}

impl LockedInstance {
    /// The lock record for a committed or cached entry.
    pub fn from_manifest(m: &Manifest) -> LockedInstance {
        LockedInstance {
            key: m.key.clone(),
            record: m.record.clone(),
            output_hash: m.output_hash.clone(),
            outputs: m.files.iter().map(|f| (f.path.clone(), f.hash.clone())).collect(),
        }
    }
}

/// The whole lock file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LockFile {
    /// [`LOCK_FORMAT`].
    pub format: u32,
    /// Profile of the last run.
    pub profile: String,
    /// Instance name -> record.
    pub instances: BTreeMap<String, LockedInstance>,
}

impl LockFile {
    /// Reads `path`; an absent file is an empty lock.
    pub fn read(path: &Path) -> Result<LockFile> {
        match std::fs::read(path) {
            Ok(b) => serde_json::from_slice(&b).with_context(|| format!("{}: not a flypipe lock file (delete it to start afresh)", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(LockFile { format: LOCK_FORMAT, ..Default::default() }),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// Merges the instances resolved by a run into `path`, under a short lock so concurrent runs
    /// do not lose each other's records. Instances not in `keep` (no longer in the pipeline) are
    /// dropped. The file is rewritten only when its content changes.
    pub fn update(path: &Path, guard: &Path, profile: &str, resolved: &BTreeMap<String, LockedInstance>, keep: &[String]) -> Result<()> {
        let _lock = InstanceLock::acquire(guard).with_context(|| format!("locking {}", guard.display()))?;
        let old = LockFile::read(path)?;
        let mut new = old.clone();
        new.format = LOCK_FORMAT;
        new.profile = profile.to_string();
        new.instances.retain(|k, _| keep.contains(k));
        for (k, v) in resolved {
            new.instances.insert(k.clone(), v.clone());
        }
        if new != old || !path.exists() {
            let mut text = serde_json::to_string_pretty(&new)?;
            text.push('\n');
            write_atomic(path, text.as_bytes())?;
        }
        Ok(())
    }
}
/// The lock file of `pipeline`'s profile: each profile keeps its own record, so a toy run
/// leaves the committed record of the default profile alone; a named experiment keeps its own
/// (`pipeline.PROFILE.NAME.lock`).
pub fn file_name(pipeline: &Pipeline) -> String {
    if let Some(e) = &pipeline.experiment {
        return format!("pipeline.{}.{e}.lock", pipeline.profile);
    }
    if pipeline.default_profile.as_deref().is_none_or(|d| d == pipeline.profile) {
        "pipeline.lock".to_string()
    } else {
        format!("pipeline.{}.lock", pipeline.profile)
    }
}

/// Every profile's lock file in `root`: `pipeline.lock` and `pipeline.*.lock`.
pub fn all_files(root: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n == "pipeline.lock" || (n.starts_with("pipeline.") && n.ends_with(".lock"))))
        .collect();
    v.sort();
    v
}

