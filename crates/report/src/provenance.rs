//! Where each result came from: an upstream instance's cache manifest, as the runner wrote it
//! next to the outputs the stage reads (`cache/entries/KEY/manifest.json` beside
//! `cache/entries/KEY/out/`, see `crates/runner/src/store.rs`). Only the fields the report shows
//! are read; others are ignored, so an older manifest still reads.

use anyhow::{Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// An instance's key record: what its cache key hashes.
#[derive(Debug, Clone, Deserialize)]
pub struct KeyRecord {
    /// Stage name.
    pub stage: String,
    /// Matrix values.
    #[serde(default)]
    pub matrix: BTreeMap<String, serde_json::Value>,
    /// Code identity.
    pub code: Code,
    /// Canonical parameter values.
    #[serde(default)]
    pub params: BTreeMap<String, serde_json::Value>,
    /// Input instance name -> its output content hash.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// Environment facts (library versions, platform).
    #[serde(default)]
    pub env: BTreeMap<String, String>,
}

/// The code identity of a stage binary.
#[derive(Debug, Clone, Deserialize)]
pub struct Code {
    /// blake3 over the sources of every workspace crate the binary links, and the registry
    /// versions of the rest.
    pub hash: String,
}

/// Threads and CPU time of a run.
#[derive(Debug, Clone, Deserialize)]
pub struct Resources {
    /// Worker threads the runner granted.
    pub threads: usize,
    /// User + system CPU seconds.
    pub cpu_s: f64,
}

/// One upstream instance's record.
#[derive(Debug, Clone, Deserialize)]
pub struct Provenance {
    /// Instance name (`il[model=flygm,seed=0]`).
    pub instance: String,
    /// Cache key.
    pub key: String,
    /// The key record.
    pub record: KeyRecord,
    /// Content hash of its outputs.
    pub output_hash: String,
    /// Start of the stage process (seconds since the epoch, UTC).
    pub started_unix: f64,
    /// Its end (seconds since the epoch, UTC).
    pub finished_unix: f64,
    /// Its wall time (s).
    pub wall_s: f64,
    /// Peak resident set size in bytes.
    #[serde(default)]
    pub peak_rss_bytes: u64,
    /// Threads and CPU time (absent in older entries).
    #[serde(default)]
    pub resources: Option<Resources>,
    /// The stage's metrics record.
    #[serde(default)]
    pub metrics: serde_json::Value,
}

impl Provenance {
    /// The record of the instance whose outputs are in `out_dir` (the manifest in its parent).
    pub fn of_output_dir(out_dir: &Path) -> Result<Provenance> {
        let path = out_dir.parent().with_context(|| format!("{}: an output folder has a parent (the cache entry)", out_dir.display()))?.join("manifest.json");
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_slice(&bytes).with_context(|| format!("{}: not a cache manifest", path.display()))
    }

    /// A parameter by JSON pointer (`/flygm/channels`), if recorded.
    pub fn param(&self, pointer: &str) -> Option<&serde_json::Value> {
        let (head, rest) = pointer.trim_start_matches('/').split_once('/').map_or((pointer.trim_start_matches('/'), ""), |(h, r)| (h, r));
        let v = self.record.params.get(head)?;
        if rest.is_empty() { Some(v) } else { v.pointer(&format!("/{rest}")) }
    }

    /// The first 12 hex digits of the key, as the runner prints it.
    pub fn short_key(&self) -> &str {
        &self.key[..self.key.len().min(12)]
    }

    /// An HTML/Markdown anchor for this instance (`prov-il-model-flygm-seed-0`).
    pub fn anchor(&self) -> String {
        anchor(&self.instance)
    }
}

/// An anchor from an instance name: lower-case letters and digits, the rest as single dashes.
pub fn anchor(instance: &str) -> String {
    let mut s = String::from("prov-");
    for c in instance.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') {
            s.push('-');
        }
    }
    s.trim_end_matches('-').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_manifest_beside_the_outputs_and_looks_up_params() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("out")).unwrap();
        let m = serde_json::json!({
            "format": 1, "instance": "il[model=flygm,seed=0]", "key": "0123456789abcdef", "output_hash": "ff",
            "record": {"key_format": 1, "stage": "il", "matrix": {"model": "flygm"}, "code": {"hash": "cc", "parts": {}},
                       "params": {"flygm": {"channels": 32}}, "inputs": {"rollouts": "aa"}, "env": {"mujoco": "3.17.0"}},
            "files": [], "started_unix": 1.0, "finished_unix": 3.5, "wall_s": 2.5, "peak_rss_bytes": 10, "metrics": {}, "log": "log.txt"
        });
        std::fs::write(d.path().join("manifest.json"), m.to_string()).unwrap();
        let p = Provenance::of_output_dir(&d.path().join("out")).unwrap();
        assert_eq!((p.record.stage.as_str(), p.short_key(), p.wall_s), ("il", "0123456789ab", 2.5));
        assert_eq!(p.param("/flygm/channels"), Some(&serde_json::json!(32)));
        assert_eq!(p.param("flygm/rounds"), None);
        assert_eq!(p.anchor(), "prov-il-model-flygm-seed-0");
        let bad = tempfile::tempdir().unwrap();
        std::fs::create_dir(bad.path().join("out")).unwrap();
        std::fs::write(bad.path().join("manifest.json"), "{}").unwrap();
        let e = format!("{:#}", Provenance::of_output_dir(&bad.path().join("out")).unwrap_err());
        assert!(e.contains("manifest.json: not a cache manifest"), "{e}");
    }
}
