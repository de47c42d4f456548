//! Environment facts: the resolved library versions and platform that change results, written by
//! `scripts/setup.sh` to `.flypipe/env.json`, and which of them enter which stage's key.
//!
//! A `bin` stage always depends on `rustc` and `platform`; on `libtorch` and `torch_variant` when
//! its code links `torch-sys`; on `mujoco` when it links `mujoco-rs`; and on whatever its `env:`
//! list names (e.g. `flygym` for the stages that read the body's files). A `cmd` stage depends on
//! what its `env:` list names. Thread counts, paths and times are never facts.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which facts a linked registry crate brings in.
pub const CRATE_FACTS: &[(&str, &[&str])] = &[("torch-sys", &["libtorch", "torch_variant"]), ("mujoco-rs", &["mujoco"])];

/// Facts every `bin` stage depends on.
pub const BIN_FACTS: &[&str] = &["rustc", "platform"];

/// The facts file, as written by setup.
#[derive(Debug, Clone, Default)]
pub struct EnvFacts {
    /// Where they were read from.
    pub path: PathBuf,
    /// Fact name -> value.
    pub facts: BTreeMap<String, String>,
}

impl EnvFacts {
    /// Reads `$FLYPIPE_ENV_FILE` or `root/.flypipe/env.json`; empty when the file is absent.
    pub fn load(root: &Path) -> Result<EnvFacts> {
        let path = std::env::var_os("FLYPIPE_ENV_FILE").map(PathBuf::from).unwrap_or_else(|| root.join(".flypipe/env.json"));
        if !path.exists() {
            return Ok(EnvFacts { path, facts: BTreeMap::new() });
        }
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let facts: BTreeMap<String, String> =
            serde_json::from_str(&text).with_context(|| format!("{}: expected a JSON object of strings", path.display()))?;
        Ok(EnvFacts { path, facts })
    }

    /// Picks the named facts; a missing one is an error that says how to get it.
    pub fn select(&self, stage: &str, names: &[String]) -> Result<BTreeMap<String, String>> {
        let mut out = BTreeMap::new();
        for n in names {
            match self.facts.get(n) {
                Some(v) => {
                    out.insert(n.clone(), v.clone());
                }
                None => bail!(
                    "stage `{stage}` depends on environment fact `{n}`, which {} does not record: run `./flypipe setup` (scripts/setup.sh)",
                    self.path.display()
                ),
            }
        }
        Ok(out)
    }
}

/// The fact names a stage depends on, from its kind, its linked crates and its `env:` list.
pub fn fact_names(is_bin: bool, crates: &BTreeMap<String, String>, declared: &[String]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    if is_bin {
        names.extend(BIN_FACTS.iter().map(|s| s.to_string()));
    }
    for (krate, facts) in CRATE_FACTS {
        if crates.contains_key(*krate) {
            names.extend(facts.iter().map(|s| s.to_string()));
        }
    }
    names.extend(declared.iter().cloned());
    names.sort();
    names.dedup();
    names
}
