//! The content-addressed cache under `cache/`:
//!
//! ```text
//! cache/entries/KEY/            one complete instance result, immutable once there
//!     manifest.json             files (size, hash, mtime), key record, times, peak RSS, threads,
//!                               CPU time, hypervisor steal, metrics
//!     out/...                   the stage's output files (read-only)
//!     log.txt                   the stage's stdout and stderr
//! cache/tmp/KEY.PID.N/          an instance being built; becomes entries/KEY by one rename
//! cache/locks/KEY.lock          per-instance flock
//! cache/scratch/KEY/            survives a killed run (for stages that resume); removed on success
//! cache/failed/INSTANCE/        the last failed attempt's log and partial outputs
//! cache/quarantine/KEY.N/       entries whose bytes no longer matched their manifest
//! ```
//!
//! An entry exists only once it is complete: the stage writes into a temporary folder, the runner
//! hashes and fsyncs every file, writes the manifest, and renames the folder into `entries/`.
//! A lookup checks every file's size and modification time against the manifest and rehashes a
//! file whose stat changed; an entry that fails is moved to quarantine and never served.

use crate::hash::{self, FileHash};
use crate::key::KeyRecord;
use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Version of the manifest format.
pub const MANIFEST_FORMAT: u32 = 1;

/// One output file in a manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestFile {
    /// Path relative to `out/`.
    pub path: String,
    /// Size in bytes.
    pub size: u64,
    /// blake3 hex.
    pub hash: String,
    /// Modification time (ns since the epoch) when committed; a change triggers a rehash.
    pub mtime_ns: i128,
}

/// The record of one cache entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: u32,
    /// Instance name.
    pub instance: String,
    /// The cache key (the entry's folder name).
    pub key: String,
    /// The full key record.
    pub record: KeyRecord,
    /// Output content hash (see [`hash::tree_hash`]).
    pub output_hash: String,
    /// Output files.
    pub files: Vec<ManifestFile>,
    /// Start time, seconds since the epoch (UTC).
    pub started_unix: f64,
    /// End time, seconds since the epoch (UTC).
    pub finished_unix: f64,
    /// Wall time of the stage process in seconds.
    pub wall_s: f64,
    /// Peak resident set size of the stage process in bytes.
    pub peak_rss_bytes: u64,
    /// How the run went on the machine: threads granted, CPU time, hypervisor steal (absent in
    /// entries written before these were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resources: Option<Resources>,
    /// The stage's metrics record (`{}` if it wrote none).
    pub metrics: serde_json::Value,
    /// The stage's log, relative to the entry folder.
    pub log: String,
}

impl Manifest {
    /// "116.2 s, peak 463 MiB, 2 threads, CPU 205.9 s, 7% stolen by the hypervisor": how the
    /// run went (the steal only where it was at least 1%; the Slurm job and node where one built it).
    pub fn run_summary(&self) -> String {
        let mut s = format!("{:.1} s, peak {:.0} MiB", self.wall_s, self.peak_rss_bytes as f64 / 1048576.0);
        if let Some(r) = &self.resources {
            s.push_str(&format!(", {} thread{}, CPU {:.1} s", r.threads, if r.threads == 1 { "" } else { "s" }, r.cpu_s));
            if let Some(x) = r.steal_share.filter(|&x| x >= 0.01) {
                s.push_str(&format!(", {:.0}% stolen by the hypervisor", 100.0 * x));
            }
            if let Some(job) = &r.slurm_job {
                s.push_str(&format!(", Slurm job {job} on {}", r.host.as_deref().unwrap_or("?")));
            }
        }
        s
    }
}

/// What a stage run used, for reading its timings: none of it enters a key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resources {
    /// Worker threads the runner granted (`FLYPIPE_THREADS`).
    pub threads: usize,
    /// User + system CPU seconds of the stage process and its children.
    pub cpu_s: f64,
    /// Share of the machine's CPU time stolen by the hypervisor during the run, if known.
    pub steal_share: Option<f64>,
    /// The machine it ran on (absent in entries written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// The Slurm job that built it (`123` or `123_4`), when the slurm executor did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slurm_job: Option<String>,
}

/// When and how a stage ran, as [`Store::commit`] records it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunTiming {
    /// Start, seconds since the epoch (UTC).
    pub started_unix: f64,
    /// End, seconds since the epoch (UTC).
    pub finished_unix: f64,
    /// Wall time of the stage process in seconds.
    pub wall_s: f64,
    /// Peak resident set size in bytes.
    pub peak_rss_bytes: u64,
    /// Threads, CPU time, steal.
    pub resources: Resources,
}

/// What a lookup found.
#[derive(Debug)]
pub enum Lookup {
    /// A complete entry whose files match their manifest.
    Hit(Box<Manifest>),
    /// No entry.
    Miss,
    /// An entry whose bytes no longer match; it has been moved to a quarantine folder.
    Corrupt {
        /// What did not match.
        reason: String,
        /// The quarantine folder.
        moved_to: PathBuf,
    },
}

/// A folder being filled by a stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TmpEntry {
    /// The temporary entry folder.
    pub dir: PathBuf,
    /// Where the stage writes outputs (`dir/out`).
    pub out: PathBuf,
    /// The stage's log (`dir/log.txt`).
    pub log: PathBuf,
    /// The job file (`dir/job.json`).
    pub job: PathBuf,
    /// The metrics record (`dir/metrics.json`).
    pub metrics: PathBuf,
    /// The stage's working directory (`dir/work`); not part of the outputs.
    pub work: PathBuf,
}

/// The cache rooted at a folder.
#[derive(Debug, Clone)]
pub struct Store {
    /// `cache/`.
    pub root: PathBuf,
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn mtime_ns(m: &fs::Metadata) -> i128 {
    m.mtime() as i128 * 1_000_000_000 + m.mtime_nsec() as i128
}

/// fsyncs a file or folder.
fn sync_path(p: &Path) -> std::io::Result<()> {
    File::open(p)?.sync_all()
}

/// Writes `bytes` to `path` atomically: a temporary sibling, fsync, rename, fsync of the folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let parent = path.parent().ok_or_else(|| anyhow!("{}: no parent folder", path.display()))?;
    fs::create_dir_all(parent)?;
    let tmp = parent.join(format!(
        ".{}.tmp.{}.{}",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("file"),
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    {
        let mut f = File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
        std::io::Write::write_all(&mut f, bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))?;
    sync_path(parent)?;
    Ok(())
}

impl Store {
    /// The store under `root` (created on first write).
    pub fn new(root: impl Into<PathBuf>) -> Store {
        Store { root: root.into() }
    }

    /// `cache/entries/KEY`.
    pub fn entry_dir(&self, key: &str) -> PathBuf {
        self.root.join("entries").join(key)
    }

    /// `cache/locks/KEY.lock`.
    pub fn lock_path(&self, key: &str) -> PathBuf {
        self.root.join("locks").join(format!("{key}.lock"))
    }

    /// `cache/scratch/KEY`.
    pub fn scratch_dir(&self, key: &str) -> PathBuf {
        self.root.join("scratch").join(key)
    }

    /// `cache/failed/INSTANCE` (instance name made file-safe).
    pub fn failed_dir(&self, instance: &str) -> PathBuf {
        let safe: String = instance.chars().map(|c| if c.is_ascii_alphanumeric() || "-_=,.".contains(c) { c } else { '_' }).collect();
        self.root.join("failed").join(safe)
    }

    /// Reads an entry's manifest without checking its files.
    pub fn read_manifest(&self, key: &str) -> Result<Option<Manifest>> {
        let p = self.entry_dir(key).join("manifest.json");
        match fs::read(&p) {
            Ok(bytes) => Ok(Some(serde_json::from_slice(&bytes).with_context(|| format!("{}: unreadable manifest", p.display()))?)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
        }
    }

    /// Checks an entry's files: `full` rehashes everything, otherwise only files whose size or
    /// modification time differ from the manifest. Returns the first problem found.
    pub fn check(&self, m: &Manifest, full: bool) -> Option<String> {
        let out = self.entry_dir(&m.key).join("out");
        let listed = match hash::list_files(&out) {
            Ok(l) => l,
            Err(e) => return Some(format!("cannot list outputs: {e}")),
        };
        if listed.len() != m.files.len() {
            return Some(format!("{} files on disk, manifest lists {}", listed.len(), m.files.len()));
        }
        for (f, (rel, path)) in m.files.iter().zip(&listed) {
            if &f.path != rel {
                return Some(format!("file {rel} is not in the manifest"));
            }
            let meta = match fs::metadata(path) {
                Ok(meta) => meta,
                Err(e) => return Some(format!("{}: {e}", f.path)),
            };
            if meta.len() != f.size {
                return Some(format!("{}: size {} != {} in the manifest", f.path, meta.len(), f.size));
            }
            if full || mtime_ns(&meta) != f.mtime_ns {
                match hash::hash_file(path) {
                    Ok(h) if h == f.hash => {}
                    Ok(_) => return Some(format!("{}: content hash no longer matches the manifest", f.path)),
                    Err(e) => return Some(format!("{}: {e}", f.path)),
                }
            }
        }
        None
    }

    /// Finds a usable entry for `key`; a corrupt one is quarantined.
    pub fn lookup(&self, key: &str) -> Result<Lookup> {
        let Some(m) = self.read_manifest(key)? else { return Ok(Lookup::Miss) };
        match self.check(&m, false) {
            None => Ok(Lookup::Hit(Box::new(m))),
            Some(reason) => Ok(Lookup::Corrupt { moved_to: self.quarantine(key)?, reason }),
        }
    }

    /// The latest quarantine folder of `key` (`cache/quarantine/KEY.N`), if it was ever moved there.
    pub fn quarantined(&self, key: &str) -> Option<PathBuf> {
        let q = self.root.join("quarantine");
        (0..).map(|n| q.join(format!("{key}.{n}"))).take_while(|d| d.exists()).last()
    }

    /// Moves an entry to `cache/quarantine/` (where `verify` and lookups put corrupt entries).
    pub fn quarantine(&self, key: &str) -> Result<PathBuf> {
        let q = self.root.join("quarantine");
        fs::create_dir_all(&q)?;
        let mut n = 0;
        let dest = loop {
            let d = q.join(format!("{key}.{n}"));
            if !d.exists() {
                break d;
            }
            n += 1;
        };
        fs::rename(self.entry_dir(key), &dest).with_context(|| format!("quarantining entry {key}"))?;
        Ok(dest)
    }

    /// A fresh temporary entry folder for `key`. Call with the instance lock held: the folders an
    /// earlier, killed build of `key` left (`tmp/KEY.*`, `tmp/replaced.KEY.*`) are removed first,
    /// since no live run can own them while the lock is ours.
    pub fn new_tmp(&self, key: &str) -> Result<TmpEntry> {
        let tmp_root = self.root.join("tmp");
        if let Ok(rd) = fs::read_dir(&tmp_root) {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with(&format!("{key}.")) || name.starts_with(&format!("replaced.{key}.")) {
                    fs::remove_dir_all(e.path()).with_context(|| format!("removing the dead temporary folder {}", e.path().display()))?;
                }
            }
        }
        let dir = tmp_root.join(format!("{key}.{}.{}", std::process::id(), TMP_COUNTER.fetch_add(1, Ordering::Relaxed)));
        if dir.exists() {
            fs::remove_dir_all(&dir)?;
        }
        let t = TmpEntry { out: dir.join("out"), log: dir.join("log.txt"), job: dir.join("job.json"), metrics: dir.join("metrics.json"), work: dir.join("work"), dir };
        fs::create_dir_all(&t.out).with_context(|| format!("creating {}", t.out.display()))?;
        fs::create_dir_all(&t.work)?;
        Ok(t)
    }

    /// Turns a finished temporary folder into the entry for `record`: hashes and fsyncs the
    /// outputs, makes them read-only, writes the manifest and renames the folder into place
    /// (replacing an existing entry, for `--force`). Call with the instance lock held.
    pub fn commit(&self, tmp: TmpEntry, instance: &str, record: &KeyRecord, timing: RunTiming) -> Result<Manifest> {
        let key = record.key();
        let _ = fs::remove_dir_all(&tmp.work);
        let files: Vec<FileHash> = hash::hash_tree(&tmp.out).with_context(|| format!("hashing outputs of {instance}"))?;
        let mut mfiles = Vec::with_capacity(files.len());
        for f in &files {
            let p = tmp.out.join(&f.path);
            let file = File::open(&p)?;
            file.sync_all()?;
            let mut perm = file.metadata()?.permissions();
            perm.set_mode(perm.mode() & 0o555);
            fs::set_permissions(&p, perm)?;
            let meta = fs::metadata(&p)?;
            mfiles.push(ManifestFile { path: f.path.clone(), size: f.size, hash: f.hash.clone(), mtime_ns: mtime_ns(&meta) });
        }
        // Folders too, so the names of the files survive a crash.
        for (rel, _) in hash::list_files(&tmp.out)? {
            let mut p = tmp.out.join(&rel);
            while p.pop() && p.starts_with(&tmp.out) {
                sync_path(&p)?;
            }
        }
        let metrics = match fs::read(&tmp.metrics) {
            Ok(b) => serde_json::from_slice(&b).with_context(|| format!("{instance}: metrics.json is not valid JSON"))?,
            Err(_) => serde_json::json!({}),
        };
        let RunTiming { started_unix, finished_unix, wall_s, peak_rss_bytes, resources } = timing;
        let manifest = Manifest {
            format: MANIFEST_FORMAT,
            instance: instance.to_string(),
            key: key.clone(),
            record: record.clone(),
            output_hash: hash::tree_hash(&files),
            files: mfiles,
            started_unix,
            finished_unix,
            wall_s,
            peak_rss_bytes,
            resources: Some(resources),
            metrics,
            log: "log.txt".into(),
        };
        let _ = fs::remove_file(&tmp.job);
        let _ = fs::remove_file(&tmp.metrics);
        write_atomic(&tmp.dir.join("manifest.json"), &serde_json::to_vec_pretty(&manifest)?)?;
        if let Ok(f) = File::open(&tmp.log) {
            f.sync_all()?;
        }
        sync_path(&tmp.dir)?;
        let entries = self.root.join("entries");
        fs::create_dir_all(&entries)?;
        let dest = self.entry_dir(&key);
        if dest.exists() {
            let trash = self.root.join("tmp").join(format!("replaced.{key}.{}", TMP_COUNTER.fetch_add(1, Ordering::Relaxed)));
            fs::rename(&dest, &trash)?;
            fs::rename(&tmp.dir, &dest)?;
            remove_tree(&trash)?;
        } else {
            fs::rename(&tmp.dir, &dest).with_context(|| format!("moving {} into the cache", tmp.dir.display()))?;
        }
        sync_path(&entries)?;
        let _ = fs::remove_dir_all(self.scratch_dir(&key));
        Ok(manifest)
    }

    /// Keeps a failed attempt's folder (log and partial outputs) under `cache/failed/INSTANCE`,
    /// replacing the previous failure of that instance. Returns where it went.
    pub fn keep_failed(&self, tmp: TmpEntry, instance: &str) -> Result<PathBuf> {
        let dest = self.failed_dir(instance);
        if dest.exists() {
            remove_tree(&dest)?;
        }
        fs::create_dir_all(dest.parent().expect("under failed/"))?;
        fs::rename(&tmp.dir, &dest)?;
        Ok(dest)
    }

    /// Keys of every entry.
    pub fn keys(&self) -> Result<Vec<String>> {
        let dir = self.root.join("entries");
        let mut keys = Vec::new();
        if let Ok(rd) = fs::read_dir(&dir) {
            for e in rd {
                keys.push(e?.file_name().to_string_lossy().into_owned());
            }
        }
        keys.sort();
        Ok(keys)
    }
}

/// Removes a folder tree, making read-only files writable first where needed.
pub fn remove_tree(p: &Path) -> Result<()> {
    if !p.exists() {
        return Ok(());
    }
    fs::remove_dir_all(p).or_else(|_| {
        for (rel, _) in hash::list_files(p).unwrap_or_default() {
            let f = p.join(rel);
            if let Ok(m) = fs::metadata(&f) {
                let mut perm = m.permissions();
                perm.set_mode(perm.mode() | 0o200);
                let _ = fs::set_permissions(&f, perm);
            }
        }
        fs::remove_dir_all(p)
    })
    .with_context(|| format!("removing {}", p.display()))
}

/// Total size of the files under a folder.
pub fn tree_size(p: &Path) -> u64 {
    hash::list_files(p).map(|l| l.iter().filter_map(|(_, f)| fs::metadata(f).ok()).map(|m| m.len()).sum()).unwrap_or(0)
}
