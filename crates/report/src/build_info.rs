//! The checkout a report was built from: the git commit (when the project is a git checkout)
//! and the resolved versions of the libraries that shape the results, read from `Cargo.lock`.
//!
//! The commit is not part of any cache key (each stage's key holds its own code identity, a
//! hash of its sources); the report states the commit it was built at.

use anyhow::{Context, Result};
use std::path::Path;
use std::process::Command;

/// Crates whose versions the report lists (the rest are in `Cargo.lock`).
pub const NOTABLE_CRATES: &[&str] = &["tch", "torch-sys", "mujoco-rs", "arrow-array", "parquet", "safetensors", "plotters", "tiny-skia", "faer", "rayon", "blake3", "serde-saphyr"];

/// Commit and library versions.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildInfo {
    /// `git rev-parse HEAD`, if the project is a git checkout.
    pub commit: Option<String>,
    /// Whether tracked files differed from that commit.
    pub dirty: bool,
    /// `(crate, version)` of [`NOTABLE_CRATES`] present in `Cargo.lock`.
    pub crates: Vec<(String, String)>,
}

impl BuildInfo {
    /// Reads the project at `root`.
    pub fn read(root: &Path) -> Result<BuildInfo> {
        let lock_path = root.join("Cargo.lock");
        let lock = std::fs::read_to_string(&lock_path).with_context(|| format!("reading {}", lock_path.display()))?;
        let git = |args: &[&str]| Command::new("git").arg("-C").arg(root).args(args).output().ok().filter(|o| o.status.success()).map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
        let commit = git(&["rev-parse", "HEAD"]);
        let dirty = commit.is_some() && git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Ok(BuildInfo { commit, dirty, crates: locked_versions(&lock, NOTABLE_CRATES) })
    }

    /// "abc123... (with uncommitted changes)" or "not a git checkout".
    pub fn commit_text(&self) -> String {
        match &self.commit {
            Some(c) if self.dirty => format!("{c} (with uncommitted changes)"),
            Some(c) => c.clone(),
            None => "not a git checkout".to_string(),
        }
    }
}

/// `(name, version)` of each of `names` in a `Cargo.lock`'s `[[package]]` entries, in `names`
/// order (a crate locked at two versions appears twice).
pub fn locked_versions(lock: &str, names: &[&str]) -> Vec<(String, String)> {
    let mut found = Vec::new();
    let mut name: Option<&str> = None;
    for line in lock.lines() {
        if line.starts_with("[[package]]") {
            name = None;
        } else if let Some(v) = line.strip_prefix("name = ") {
            name = Some(v.trim_matches('"'));
        } else if let (Some(n), Some(v)) = (name, line.strip_prefix("version = ")) {
            found.push((n.to_string(), v.trim_matches('"').to_string()));
            name = None;
        }
    }
    names.iter().flat_map(|n| found.iter().filter(move |(f, _)| f == n).cloned()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_come_from_the_lock_in_the_listed_order() {
        let lock = "version = 4\n\n[[package]]\nname = \"rayon\"\nversion = \"1.12.0\"\n\n[[package]]\nname = \"tch\"\nversion = \"0.26.0\"\nsource = \"x\"\n\n[[package]]\nname = \"other\"\nversion = \"9\"\n";
        assert_eq!(locked_versions(lock, &["tch", "rayon", "faer"]), vec![("tch".into(), "0.26.0".into()), ("rayon".into(), "1.12.0".into())]);
    }

    #[test]
    fn a_folder_outside_git_says_so() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("Cargo.lock"), "").unwrap();
        let b = BuildInfo::read(d.path()).unwrap();
        assert_eq!((b.commit_text(), b.dirty), ("not a git checkout".to_string(), false));
        assert!(BuildInfo::read(&d.path().join("missing")).is_err());
    }
}
