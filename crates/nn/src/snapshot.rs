//! Resume snapshots: the whole state of a training loop written at a safe point (IL: the end
//! of an epoch; PPO: the end of an update), so that a killed run continues from it to the same
//! bits. The loops decide what goes in; this module only stores it, atomically, and refuses to
//! hand back anything damaged or foreign.
//!
//! A snapshot called `name` in a folder is two files:
//!
//! | file | content |
//! | --- | --- |
//! | `{name}.json` | `format`, `key`, the loop's `meta` (any JSON; floats that must round-trip as bit patterns, [`f64_bits`]), the tensor file's name (`tensors`), length (`tensors_len`) and FNV-1a hash (`tensors_fnv`) |
//! | `{name}_e{generation:05}.safetensors` | the loop's named tensors |
//!
//! [`save`] writes the tensor file (temporary file, fsync, rename), then the JSON likewise, then
//! removes older tensor files of that name. A kill at any point therefore leaves either the
//! previous or the new snapshot whole. [`load`] checks the format, the key (the caller's hash
//! of everything that identifies the run) and the tensor file's length and hash before it
//! returns anything, so a caller never restores part of a snapshot.

use crate::fnv;
use anyhow::{ensure, Context, Result};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use tch::Tensor;

/// Writes a file atomically: `write` fills `{path}.tmp` in the same folder, which is fsynced
/// and renamed onto `path` (then the folder is fsynced, best effort). A reader sees the old
/// file or the whole new one, never a part.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let file = path.file_name().with_context(|| format!("{} names no file", path.display()))?;
    let tmp = path.with_file_name(format!("{}.tmp", file.to_string_lossy()));
    write(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::File::open(&tmp)?.sync_all().with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// The tensor file of generation `generation`.
fn tensor_file(name: &str, generation: usize) -> String {
    format!("{name}_e{generation:05}.safetensors")
}

/// Whether `file` is a tensor file of snapshot `name` (any generation).
fn is_tensor_file(name: &str, file: &str) -> bool {
    file.strip_prefix(name)
        .and_then(|r| r.strip_prefix("_e"))
        .and_then(|r| r.strip_suffix(".safetensors"))
        .is_some_and(|g| !g.is_empty() && g.bytes().all(|b| b.is_ascii_digit()))
}

/// Writes snapshot `name` into `dir` (created if missing): `tensors` as
/// `{name}_e{generation:05}.safetensors`, then `{name}.json` with `format`, `key`, `meta` and
/// the tensor file's name, length and FNV-1a hash; then removes the older tensor files of
/// `name`. Tensor names must be unique (safetensors).
pub fn save(dir: &Path, name: &str, format: &str, key: &str, meta: Value, tensors: Vec<(String, Tensor)>, generation: usize) -> Result<()> {
    ensure!(!name.is_empty() && !name.contains('/'), "bad snapshot name `{name}`");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let file = tensor_file(name, generation);
    let tp = dir.join(&file);
    write_atomically(&tp, |tmp| Ok(Tensor::write_safetensors(&tensors, tmp)?))?;
    let bytes = std::fs::read(&tp).with_context(|| format!("reading back {}", tp.display()))?;
    let doc = json!({
        "format": format, "key": key, "meta": meta,
        "tensors": file, "tensors_len": bytes.len(), "tensors_fnv": format!("{:016x}", fnv::of(&bytes)),
    });
    write_atomically(&dir.join(format!("{name}.json")), |tmp| Ok(std::fs::write(tmp, serde_json::to_string_pretty(&doc)? + "\n")?))?;
    for entry in std::fs::read_dir(dir)? {
        let f = entry?.file_name().to_string_lossy().into_owned();
        if is_tensor_file(name, &f) && f != file {
            let _ = std::fs::remove_file(dir.join(f));
        }
    }
    Ok(())
}

/// Reads snapshot `name` in `dir`: `Ok(None)` if `{name}.json` does not exist; an error if the
/// JSON is unreadable, of another `format` or `key`, or its tensor file is missing or differs
/// in length or hash from what the JSON records; else `(meta, tensors by name)`.
pub fn load(dir: &Path, name: &str, format: &str, key: &str) -> Result<Option<(Value, BTreeMap<String, Tensor>)>> {
    read(dir, name, format, Some(key))
}

/// [`load`] without the key check (`key: None`): for reading a snapshot the caller did not
/// write, e.g. to measure a stopped run's weights.
pub fn read(dir: &Path, name: &str, format: &str, key: Option<&str>) -> Result<Option<(Value, BTreeMap<String, Tensor>)>> {
    let jp = dir.join(format!("{name}.json"));
    if !jp.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&jp).with_context(|| format!("reading {}", jp.display()))?;
    let doc: Value = serde_json::from_str(&text).with_context(|| format!("{} is not JSON", jp.display()))?;
    ensure!(doc["format"] == format, "{}: format {} is not {format}", jp.display(), doc["format"]);
    let got_key = doc["key"].as_str().unwrap_or("");
    if let Some(key) = key {
        ensure!(got_key == key, "it belongs to another run or configuration (key {got_key}, this run's {key})");
    }
    let file = doc["tensors"].as_str().context("no tensor file named")?;
    ensure!(is_tensor_file(name, file), "bad tensor file name {file}");
    let tp = dir.join(file);
    let bytes = std::fs::read(&tp).with_context(|| format!("reading {}", tp.display()))?;
    ensure!(
        doc["tensors_len"].as_u64() == Some(bytes.len() as u64) && doc["tensors_fnv"].as_str() == Some(format!("{:016x}", fnv::of(&bytes)).as_str()),
        "{} is damaged (length or hash differs from {})",
        tp.display(),
        jp.display()
    );
    let tensors: BTreeMap<String, Tensor> = Tensor::read_safetensors(&tp).with_context(|| format!("reading {}", tp.display()))?.into_iter().collect();
    Ok(Some((doc["meta"].clone(), tensors)))
}

/// `x`'s bit pattern as 16 hex digits: a float that survives JSON exactly (NaN and the
/// infinities included).
pub fn f64_bits(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

/// The float written by [`f64_bits`]; `what` names it in the error.
pub fn from_bits(v: &Value, what: &str) -> Result<f64> {
    let s = v.as_str().with_context(|| format!("{what} is not a string"))?;
    ensure!(s.len() == 16, "{what}: {s} is not 16 hex digits");
    Ok(f64::from_bits(u64::from_str_radix(s, 16).with_context(|| format!("{what}: {s}"))?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensor_file_names_are_recognised_exactly() {
        assert!(is_tensor_file("il_resume", &tensor_file("il_resume", 3)));
        assert!(!is_tensor_file("il_resume", "il_resume_extra.safetensors"));
        assert!(!is_tensor_file("il", "il_resume_e00001.safetensors"));
        assert!(!is_tensor_file("ppo_resume", "il_resume_e00001.safetensors"));
    }

    #[test]
    fn bits_round_trip_every_float() {
        for x in [0.0, -0.0, 1.5e-300, f64::INFINITY, f64::NEG_INFINITY, std::f64::consts::PI] {
            assert_eq!(from_bits(&Value::String(f64_bits(x)), "x").unwrap().to_bits(), x.to_bits());
        }
        assert!(from_bits(&Value::String(f64_bits(f64::NAN)), "x").unwrap().is_nan());
        assert!(from_bits(&json!(1.0), "x").is_err());
        assert!(from_bits(&json!("zz"), "x").is_err());
    }
}
