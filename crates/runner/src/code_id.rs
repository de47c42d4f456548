//! A stage's code identity: what, when edited, must rerun the stage.
//!
//! For a `bin` stage it is derived from the cargo workspace: the package that owns the binary,
//! every workspace package it depends on (through `Cargo.lock`, transitively) with the content
//! of its sources (every file of its folder but `tests/`, `benches/`, `examples/`: `Cargo.toml`,
//! `build.rs`, `src/`, and e.g. the C++ a build script compiles), and the locked name, version
//! and checksum of every registry crate in that closure. Dev-dependencies are not in it (Cargo.lock
//! lists them beside the others; the package's `Cargo.toml` tells them apart): a test that uses
//! the runner does not make the runner part of a stage. Editing a library only the model uses
//! reruns the model's stages and nothing else; editing a test, a bench or an example does not
//! rerun anything. For a `cmd` stage it is the
//! content of the files listed in `code`.

use crate::hash::hash_file;
use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// The code part of a cache key.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CodeRecord {
    /// One hash over everything below.
    pub hash: String,
    /// Per part: `pkg:NAME` (a workspace package's sources), `file:PATH` (a listed file),
    /// `registry` (all locked registry crates of the closure together), `cmd` (the command line).
    pub parts: BTreeMap<String, String>,
}

impl CodeRecord {
    /// The record of `parts`, with its hash over them.
    pub fn from_parts(parts: BTreeMap<String, String>) -> CodeRecord {
        let mut h = blake3::Hasher::new();
        for (k, v) in &parts {
            h.update(k.as_bytes());
            h.update(b"=");
            h.update(v.as_bytes());
            h.update(b"\n");
        }
        CodeRecord { hash: h.finalize().to_hex().to_string(), parts }
    }
}

/// A workspace package as the runner sees it.
#[derive(Debug, Clone)]
struct Package {
    dir: PathBuf,
    bins: Vec<String>,
    /// Packages it depends on only for its tests, benches and examples.
    dev_only: BTreeSet<String>,
}

/// The package names in a manifest's dependency tables of `kind` (`dependencies`,
/// `dev-dependencies`, `build-dependencies`), platform-specific tables included; a renamed
/// dependency by its `package`.
fn dependency_names(t: &toml::Table, kind: &str) -> BTreeSet<String> {
    let mut tables: Vec<&toml::Table> = t.get(kind).and_then(|d| d.as_table()).into_iter().collect();
    if let Some(targets) = t.get("target").and_then(|x| x.as_table()) {
        tables.extend(targets.values().filter_map(|p| p.get(kind).and_then(|d| d.as_table())));
    }
    tables
        .into_iter()
        .flat_map(|d| d.iter().map(|(k, v)| v.get("package").and_then(|p| p.as_str()).unwrap_or(k).to_string()))
        .collect()
}

#[derive(Debug, Clone, Deserialize)]
struct LockFile {
    #[serde(default)]
    package: Vec<LockPackage>,
}

#[derive(Debug, Clone, Deserialize)]
struct LockPackage {
    name: String,
    version: String,
    #[serde(default)]
    source: Option<String>,
    #[serde(default)]
    checksum: Option<String>,
    #[serde(default)]
    dependencies: Vec<String>,
}

/// The cargo workspace: its packages and the locked dependency graph.
#[derive(Debug, Clone)]
pub struct Workspace {
    root: PathBuf,
    packages: HashMap<String, Package>,
    lock: Vec<LockPackage>,
}

/// The result of resolving a `bin` stage: its identity, the binary's path, and facts about it.
#[derive(Debug, Clone)]
pub struct BinIdentity {
    /// The code record.
    pub code: CodeRecord,
    /// `target/release/NAME`.
    pub binary: PathBuf,
    /// Registry crates in the closure (name -> version), for environment-fact rules.
    pub crates: BTreeMap<String, String>,
    /// Newest modification time among the closure's workspace source files.
    pub newest_source: Option<SystemTime>,
}

impl Workspace {
    /// Reads `root/Cargo.toml` and `root/Cargo.lock`; `Ok(None)` when there is no workspace.
    pub fn load(root: &Path) -> Result<Option<Workspace>> {
        let manifest = root.join("Cargo.toml");
        if !manifest.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&manifest).with_context(|| format!("reading {}", manifest.display()))?;
        let top: toml::Table = toml::from_str(&text).with_context(|| format!("parsing {}", manifest.display()))?;
        let members: Vec<String> = top
            .get("workspace")
            .and_then(|w| w.get("members"))
            .and_then(|m| m.as_array())
            .map(|a| a.iter().filter_map(|v| v.as_str().map(String::from)).collect())
            .unwrap_or_default();
        let mut dirs = Vec::new();
        for m in &members {
            match m.strip_suffix("/*") {
                Some(parent) => {
                    let p = root.join(parent);
                    if let Ok(rd) = std::fs::read_dir(&p) {
                        for e in rd.flatten() {
                            if e.path().join("Cargo.toml").exists() {
                                dirs.push(e.path());
                            }
                        }
                    }
                }
                None => dirs.push(root.join(m)),
            }
        }
        let mut packages = HashMap::new();
        for dir in dirs {
            let path = dir.join("Cargo.toml");
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            let t: toml::Table = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
            let name = t
                .get("package")
                .and_then(|p| p.get("name"))
                .and_then(|n| n.as_str())
                .ok_or_else(|| anyhow!("{}: no [package] name", path.display()))?
                .to_string();
            let mut bins: Vec<String> = t
                .get("bin")
                .and_then(|b| b.as_array())
                .map(|a| a.iter().filter_map(|b| b.get("name").and_then(|n| n.as_str()).map(String::from)).collect())
                .unwrap_or_default();
            if bins.is_empty() && dir.join("src/main.rs").exists() {
                bins.push(name.clone());
            }
            let linked: BTreeSet<String> = dependency_names(&t, "dependencies").union(&dependency_names(&t, "build-dependencies")).cloned().collect();
            let dev_only = dependency_names(&t, "dev-dependencies").difference(&linked).cloned().collect();
            packages.insert(name, Package { dir, bins, dev_only });
        }
        let lock_path = root.join("Cargo.lock");
        let lock = if lock_path.exists() {
            let text = std::fs::read_to_string(&lock_path).with_context(|| format!("reading {}", lock_path.display()))?;
            toml::from_str::<LockFile>(&text).with_context(|| format!("parsing {}", lock_path.display()))?.package
        } else {
            Vec::new()
        };
        Ok(Some(Workspace { root: root.to_path_buf(), packages, lock }))
    }

    /// The code identity of the workspace binary `bin`.
    pub fn bin_identity(&self, bin: &str) -> Result<BinIdentity> {
        let Some((pkg_name, _)) = self.packages.iter().find(|(_, p)| p.bins.iter().any(|b| b == bin)) else {
            let mut all: Vec<&str> = self.packages.values().flat_map(|p| p.bins.iter().map(String::as_str)).collect();
            all.sort();
            bail!("no workspace package has a binary `{bin}` (binaries: {})", all.join(", "));
        };
        if self.lock.is_empty() {
            bail!("{}: missing or empty; run `cargo generate-lockfile` (./flypipe builds it)", self.root.join("Cargo.lock").display());
        }
        let by_name: HashMap<&str, Vec<&LockPackage>> = self.lock.iter().fold(HashMap::new(), |mut m, p| {
            m.entry(p.name.as_str()).or_default().push(p);
            m
        });
        let resolve = |dep: &str| -> Option<&LockPackage> {
            let mut it = dep.split(' ');
            let name = it.next()?;
            let version = it.next();
            let cands = by_name.get(name)?;
            match version {
                Some(v) => cands.iter().copied().find(|p| p.version == v),
                None => cands.first().copied(),
            }
        };
        let root_pkg = resolve(pkg_name).ok_or_else(|| anyhow!("package `{pkg_name}` is not in Cargo.lock; rebuild"))?;
        let mut seen: BTreeSet<(String, String)> = BTreeSet::new();
        let mut stack = vec![root_pkg];
        let mut workspace_pkgs = Vec::new();
        let mut registry = BTreeMap::new();
        let mut registry_hasher = blake3::Hasher::new();
        let mut closure = Vec::new();
        while let Some(p) = stack.pop() {
            if !seen.insert((p.name.clone(), p.version.clone())) {
                continue;
            }
            closure.push(p);
            let dev_only = self.packages.get(&p.name).filter(|_| p.source.is_none()).map(|w| &w.dev_only);
            for d in &p.dependencies {
                if dev_only.is_some_and(|dev| dev.contains(d.split(' ').next().unwrap_or(d))) {
                    continue;
                }
                if let Some(q) = resolve(d) {
                    stack.push(q);
                }
            }
        }
        closure.sort_by(|a, b| (&a.name, &a.version).cmp(&(&b.name, &b.version)));
        for p in closure {
            if p.source.is_none() && self.packages.contains_key(&p.name) {
                workspace_pkgs.push(p.name.clone());
            } else {
                registry.insert(p.name.clone(), p.version.clone());
                registry_hasher.update(format!("{} {} {}\n", p.name, p.version, p.checksum.as_deref().unwrap_or("-")).as_bytes());
            }
        }
        let mut parts = BTreeMap::new();
        let mut newest = None;
        for name in &workspace_pkgs {
            let pkg = &self.packages[name];
            let (h, t) = hash_package_sources(&pkg.dir)?;
            newest = newest.max(t);
            parts.insert(format!("pkg:{name}"), h);
        }
        parts.insert("registry".into(), registry_hasher.finalize().to_hex().to_string());
        Ok(BinIdentity {
            code: CodeRecord::from_parts(parts),
            binary: self.root.join("target/release").join(bin),
            crates: registry,
            newest_source: newest,
        })
    }
}

/// Folders of a package that no binary is built from: editing them reruns nothing.
const NOT_BUILT_FROM: [&str; 4] = ["tests", "benches", "examples", "target"];

/// Hashes a package's sources: every file in its folder (`Cargo.toml`, `build.rs`, `src/`, and
/// whatever else a build script compiles or embeds, e.g. `csrc/`), except hidden entries and
/// [`NOT_BUILT_FROM`].
fn hash_package_sources(dir: &Path) -> Result<(String, Option<SystemTime>)> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || NOT_BUILT_FROM.contains(&name.as_str()) {
            continue;
        }
        let p = e.path();
        if p.is_dir() {
            for (rel, f) in crate::hash::list_files(&p).with_context(|| format!("listing {}", p.display()))? {
                files.push((format!("{name}/{rel}"), f));
            }
        } else {
            files.push((name, p));
        }
    }
    files.sort();
    hash_listed(&files)
}

/// Hashes named files into one digest; returns it with the newest modification time.
fn hash_listed(files: &[(String, PathBuf)]) -> Result<(String, Option<SystemTime>)> {
    let mut h = blake3::Hasher::new();
    let mut newest = None;
    for (rel, p) in files {
        let fh = hash_file(p).with_context(|| format!("hashing {}", p.display()))?;
        newest = newest.max(std::fs::metadata(p).and_then(|m| m.modified()).ok());
        h.update(rel.as_bytes());
        h.update(b"\0");
        h.update(fh.as_bytes());
        h.update(b"\n");
    }
    Ok((h.finalize().to_hex().to_string(), newest))
}

/// The code identity of a `cmd` stage: the command line and the listed files (folders walked).
pub fn cmd_identity(root: &Path, cmd: &[String], code: &[String]) -> Result<CodeRecord> {
    let mut parts = BTreeMap::new();
    parts.insert("cmd".to_string(), crate::hash::hash_bytes(serde_json::to_string(cmd)?.as_bytes()));
    for c in code {
        let p = root.join(c);
        let files = if p.is_dir() {
            crate::hash::list_files(&p).with_context(|| format!("listing code folder {}", p.display()))?
        } else if p.is_file() {
            vec![(String::new(), p.clone())]
        } else {
            bail!("code path `{c}` does not exist ({})", p.display());
        };
        parts.insert(format!("file:{c}"), hash_listed(&files)?.0);
    }
    Ok(CodeRecord::from_parts(parts))
}
