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

/// This machine's `cpu_isa` fact, by the rule `scripts/setup.sh` uses: which clone of the CSR
/// kernels (`avx512f`, `fma`, `default`) the CPU runs. A Slurm task checks it against its key.
pub fn host_cpu_isa() -> String {
    let flags = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| {
        t.lines().find(|l| l.starts_with("flags")).and_then(|l| l.split_once(':')).map(|(_, f)| f.split_whitespace().map(str::to_string).collect::<Vec<_>>())
    });
    let flags = flags.unwrap_or_default();
    let has = |f: &str| flags.iter().any(|x| x == f);
    if has("avx512f") { "avx512f" } else if has("fma") { "fma" } else { "default" }.to_string()
}

/// This machine's short host name (for messages and lock files).
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into our buffer.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr() as *mut libc::c_char, buf.len()) };
    if r != 0 {
        return "unknown-host".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name = String::from_utf8_lossy(&buf[..end]).into_owned();
    name.split('.').next().unwrap_or(&name).to_string()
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
