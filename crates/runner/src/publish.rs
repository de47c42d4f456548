//! Publishing: after a run, the outputs of stages with `publish: FOLDER` are copied into that
//! folder of the project (`figures/`, `paper-tables/`), each file written atomically, with
//! `FOLDER/provenance.json` saying which instance, key and hash every file came from. Files a
//! stage published before and no longer produces are removed.

use crate::store::{write_atomic, Manifest, Store};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Where one published file came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Instance that made it.
    pub instance: String,
    /// Cache key of that instance.
    pub key: String,
    /// blake3 of the file.
    pub hash: String,
    /// The data source the stage reported in its metrics (e.g. `synthetic`, `flywire-v783`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_source: Option<String>,
}

/// Publishes `entries` (instance manifests of one stage) into `folder`. A stage with one
/// instance publishes its files directly; a matrix stage under one sub-folder per instance.
pub fn publish(store: &Store, folder: &Path, entries: &[&Manifest], single: bool) -> Result<usize> {
    std::fs::create_dir_all(folder).with_context(|| format!("creating {}", folder.display()))?;
    let prov_path = folder.join("provenance.json");
    let mut prov: BTreeMap<String, Provenance> = match std::fs::read(&prov_path) {
        Ok(b) => serde_json::from_slice(&b).unwrap_or_default(),
        Err(_) => BTreeMap::new(),
    };
    let mut written = 0;
    let stage = entries.first().map(|m| m.record.stage.clone()).unwrap_or_default();
    let mut fresh: BTreeMap<String, Provenance> = BTreeMap::new();
    for m in entries {
        let data_source = m.metrics.get("data_source").and_then(|v| v.as_str()).map(String::from);
        for f in &m.files {
            let rel = if single { f.path.clone() } else { format!("{}/{}", m.instance, f.path) };
            let dest = folder.join(&rel);
            let entry = Provenance { instance: m.instance.clone(), key: m.key.clone(), hash: f.hash.clone(), data_source: data_source.clone() };
            let up_to_date = prov.get(&rel) == Some(&entry) && dest.exists();
            if !up_to_date {
                let bytes = std::fs::read(store.entry_dir(&m.key).join("out").join(&f.path))?;
                write_atomic(&dest, &bytes)?;
                written += 1;
            }
            fresh.insert(rel, entry);
        }
    }
    // Files this stage published earlier that it no longer makes.
    let stale: Vec<String> = prov
        .iter()
        .filter(|(rel, p)| !fresh.contains_key(*rel) && p_stage(p) == stage)
        .map(|(rel, _)| rel.clone())
        .collect();
    for rel in stale {
        let _ = std::fs::remove_file(folder.join(&rel));
        prov.remove(&rel);
    }
    let changed = fresh.iter().any(|(k, v)| prov.get(k) != Some(v));
    prov.extend(fresh);
    if changed || !prov_path.exists() {
        let mut text = serde_json::to_string_pretty(&prov)?;
        text.push('\n');
        write_atomic(&prov_path, text.as_bytes())?;
    }
    Ok(written)
}

fn p_stage(p: &Provenance) -> &str {
    p.instance.split('[').next().unwrap_or(&p.instance)
}
