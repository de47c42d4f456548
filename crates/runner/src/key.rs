//! The cache key: a record of everything that determines an instance's outputs, and its blake3.
//!
//! The record holds the key-format version, the stage name and matrix values, the code identity,
//! the canonical parameter values, each input instance's *output content hash* (so an upstream
//! rerun that reproduces its bytes leaves consumers cached: early cutoff), and the environment
//! facts. It never holds thread counts, paths or timestamps. Upstream keys chain in through the
//! input hashes, which makes the cache a Merkle DAG. [`diff`] explains a changed key field by field.

use crate::code_id::CodeRecord;
use crate::value::Value;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the key algorithm; bump it when the record's meaning changes.
pub const KEY_FORMAT: u32 = 1;

/// Everything an instance's key is computed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyRecord {
    /// [`KEY_FORMAT`].
    pub key_format: u32,
    /// Stage name.
    pub stage: String,
    /// Matrix values.
    pub matrix: BTreeMap<String, serde_json::Value>,
    /// Code identity.
    pub code: CodeRecord,
    /// Canonical parameter values.
    pub params: BTreeMap<String, serde_json::Value>,
    /// Input instance name -> its output content hash.
    pub inputs: BTreeMap<String, String>,
    /// Environment facts.
    pub env: BTreeMap<String, String>,
}

impl KeyRecord {
    /// The key: blake3 over the record's canonical JSON (fields in fixed order, maps sorted).
    pub fn key(&self) -> String {
        let bytes = serde_json::to_vec(self).expect("a key record always serialises");
        blake3::hash(&bytes).to_hex().to_string()
    }
}

fn show(v: &serde_json::Value) -> String {
    Value::from_json(v).to_string()
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// What differs between the record of the last run (`old`) and now (`new`), one line per field:
/// `params.lr 1e-4 -> 3e-4`, `input connectome changed`, `code changed (pkg:flypipe-nn)`,
/// `env libtorch 2.12.0 -> 2.13.0`.
pub fn diff(old: &KeyRecord, new: &KeyRecord) -> Vec<String> {
    let mut out = Vec::new();
    if old.key_format != new.key_format {
        out.push(format!("key format {} -> {}", old.key_format, new.key_format));
    }
    if old.code.hash != new.code.hash {
        let mut changed: Vec<&str> = Vec::new();
        for (k, v) in &new.code.parts {
            if old.code.parts.get(k) != Some(v) {
                changed.push(k);
            }
        }
        for k in old.code.parts.keys() {
            if !new.code.parts.contains_key(k) {
                changed.push(k);
            }
        }
        out.push(if changed.is_empty() { "code changed".to_string() } else { format!("code changed ({})", changed.join(", ")) });
    }
    map_diff(&mut out, "params", &old.params, &new.params, show);
    for (k, v) in &new.inputs {
        match old.inputs.get(k) {
            Some(o) if o == v => {}
            Some(o) => out.push(format!("input {k} changed ({} -> {})", short(o), short(v))),
            None => out.push(format!("input {k} added")),
        }
    }
    for k in old.inputs.keys() {
        if !new.inputs.contains_key(k) {
            out.push(format!("input {k} removed"));
        }
    }
    map_diff(&mut out, "env", &old.env, &new.env, |s: &String| s.clone());
    out
}

fn map_diff<T: PartialEq>(out: &mut Vec<String>, what: &str, old: &BTreeMap<String, T>, new: &BTreeMap<String, T>, show: impl Fn(&T) -> String) {
    for (k, v) in new {
        match old.get(k) {
            Some(o) if o == v => {}
            Some(o) => out.push(format!("{what}.{k} {} -> {}", show(o), show(v))),
            None => out.push(format!("{what}.{k} added ({})", show(v))),
        }
    }
    for (k, o) in old {
        if !new.contains_key(k) {
            out.push(format!("{what}.{k} removed (was {})", show(o)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec() -> KeyRecord {
        KeyRecord {
            key_format: KEY_FORMAT,
            stage: "il".into(),
            matrix: [("seed".to_string(), 1.into())].into(),
            code: CodeRecord { hash: "c1".into(), parts: [("pkg:nn".to_string(), "a".to_string())].into() },
            params: [("lr".to_string(), serde_json::json!(1e-4))].into(),
            inputs: [("connectome".to_string(), "aaaa".to_string())].into(),
            env: [("libtorch".to_string(), "2.13.0".to_string())].into(),
        }
    }

    #[test]
    fn key_is_stable_and_sensitive() {
        let a = rec();
        assert_eq!(a.key(), rec().key());
        let mut b = rec();
        b.params.insert("lr".into(), serde_json::json!(3e-4));
        assert_ne!(a.key(), b.key());
        assert_eq!(diff(&a, &b), ["params.lr 1e-4 -> 3e-4"]);
    }

    #[test]
    fn diff_names_every_field() {
        let a = rec();
        let mut b = rec();
        b.code = CodeRecord { hash: "c2".into(), parts: [("pkg:nn".to_string(), "b".to_string())].into() };
        b.inputs.insert("connectome".into(), "bbbb".into());
        b.env.insert("libtorch".into(), "2.14.0".into());
        assert_eq!(diff(&a, &b), ["code changed (pkg:nn)", "input connectome changed (aaaa -> bbbb)", "env.libtorch 2.13.0 -> 2.14.0"]);
    }
}
