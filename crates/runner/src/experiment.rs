//! Named experiments: `experiments/NAME.yaml`, an overlay on a profile that a finding used (its
//! `-S` overrides and what to run), run by name (`flypipe -e NAME run`) and keyed and cached like
//! any run. Each experiment keeps its own lock file (`pipeline.PROFILE.NAME.lock`), so running it
//! leaves the profile's record alone.
//!
//! ```yaml
//! question: Does dividing each row of W by the in-degree let FlyGM fit like Erdos-Renyi?
//! profile: demo                 # optional: the pipeline's default profile
//! finding: docs/findings/degree-hypothesis.md   # optional: where the answer is written up
//! overrides:                    # applied after the profile, as -S would be
//!   il.flygm: {operator: {rows: in_degree}}
//!   il.matrix.model: [flygm, erdos_renyi]
//! run: [il]                     # what `flypipe -e NAME run` builds without targets
//! until: il                     # optional: stop after this stage (as run --until)
//! metrics: [val_kl_best, closed_loop_survival]  # optional: the report's columns (default: all)
//! ```
//!
//! The report stage shows each experiment with its results (see [`crate::experiment_inputs`]).
//!
//! Errors name the experiment file, the line and column, and the field, as for `pipeline.yaml`.

use crate::config_error::{yaml_message, ConfigError, Span};
use crate::value::Value;
use indexmap::IndexMap;
use serde::Deserialize;
use serde_saphyr::Spanned;
use std::path::{Path, PathBuf};

/// The folder of the experiment files, relative to the project root.
pub const DIR: &str = "experiments";

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExperiment {
    question: String,
    #[serde(default)]
    profile: Option<String>,
    #[serde(default)]
    finding: Option<String>,
    #[serde(default)]
    overrides: IndexMap<String, Spanned<Value>>,
    #[serde(default)]
    run: Vec<String>,
    #[serde(default)]
    until: Option<String>,
    #[serde(default)]
    metrics: Vec<String>,
}

/// One named experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Its name (the file's stem).
    pub name: String,
    /// Its file, as shown in errors (`experiments/NAME.yaml`).
    pub file: String,
    /// The question it answers.
    pub question: String,
    /// The profile it overlays (`None`: the pipeline's default).
    pub profile: Option<String>,
    /// Where its answer is written up.
    pub finding: Option<String>,
    /// `STAGE.KEY` -> value, in file order, with the value's place in the file.
    pub overrides: Vec<(String, Value, Span)>,
    /// What `run` builds when no target is given.
    pub run: Vec<String>,
    /// Stop after this stage.
    pub until: Option<String>,
    /// The metrics the report tabulates for its instances (dotted paths into each instance's
    /// metrics record; empty: every scalar metric).
    pub metrics: Vec<String>,
}

fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_')
}

impl Experiment {
    /// Reads `ROOT/experiments/NAME.yaml`.
    pub fn load(root: &Path, name: &str) -> Result<Experiment, ConfigError> {
        let file = format!("{DIR}/{name}.yaml");
        let err = |span: Option<Span>, message: String| ConfigError { file: file.clone(), span, message };
        if !valid_name(name) {
            return Err(err(None, format!("`{name}` is not an experiment name (lower-case letters, digits, - and _)")));
        }
        let path = root.join(&file);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            let known = list_names(root).unwrap_or_default();
            err(None, format!("cannot read: {e} (experiments: {})", if known.is_empty() { "none".into() } else { known.join(", ") }))
        })?;
        Self::parse(&text, name, &file)
    }

    /// Parses an experiment file's text; `file` names it in errors.
    pub fn parse(text: &str, name: &str, file: &str) -> Result<Experiment, ConfigError> {
        let err = |span: Option<Span>, message: String| ConfigError { file: file.to_string(), span, message };
        let raw: RawExperiment = serde_saphyr::from_str(text).map_err(|e| {
            let span = e.location().map(|l| Span { line: l.line(), col: l.column() });
            err(span, yaml_message(&e))
        })?;
        if raw.question.trim().is_empty() {
            return Err(err(None, "`question` is empty: say what the experiment asks".into()));
        }
        let mut overrides = Vec::new();
        for (k, v) in raw.overrides {
            let span = Span::from(&v);
            if !k.contains('.') {
                return Err(err(Some(span), format!("override `{k}`: expected STAGE.PARAM, STAGE.matrix.AXIS or STAGE.deps")));
            }
            overrides.push((k, v.value, span));
        }
        Ok(Experiment { name: name.to_string(), file: file.to_string(), question: raw.question.trim().to_string(), profile: raw.profile, finding: raw.finding, overrides, run: raw.run, until: raw.until, metrics: raw.metrics })
    }

    /// The command that runs it.
    pub fn command(&self) -> String {
        format!("./flypipe -e {} run", self.name)
    }
}

/// The names of the experiments under `ROOT/experiments/`, sorted.
pub fn list_names(root: &Path) -> std::io::Result<Vec<String>> {
    let dir: PathBuf = root.join(DIR);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut v: Vec<String> = std::fs::read_dir(dir)?
        .flatten()
        .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".yaml")).map(str::to_string))
        .collect();
    v.sort();
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_keeps_the_overrides_in_order() {
        let t = "question: does it?\nprofile: toy\noverrides:\n  a.n: 7\n  a.train: {lr: 0.5}\nrun: [a]\nuntil: a\n";
        let e = Experiment::parse(t, "x", "experiments/x.yaml").unwrap();
        assert_eq!(e.question, "does it?");
        assert_eq!(e.profile.as_deref(), Some("toy"));
        let keys: Vec<&str> = e.overrides.iter().map(|o| o.0.as_str()).collect();
        assert_eq!(keys, ["a.n", "a.train"]);
        assert_eq!(e.overrides[0].2, Span { line: 4, col: 8 });
        assert_eq!((e.run.clone(), e.until.as_deref()), (vec!["a".to_string()], Some("a")));
    }

    #[test]
    fn errors_name_the_file_line_and_field() {
        for (t, want) in [
            ("question: q\noverides: {}\n", "experiments/x.yaml:2:1: unknown field `overides`, expected one of question, profile, finding, overrides, run, until, metrics"),
            ("question: q\noverrides:\n  n: 3\n", "experiments/x.yaml:3:6: override `n`: expected STAGE.PARAM, STAGE.matrix.AXIS or STAGE.deps"),
            ("question: ' '\n", "experiments/x.yaml: `question` is empty: say what the experiment asks"),
        ] {
            assert_eq!(Experiment::parse(t, "x", "experiments/x.yaml").unwrap_err().to_string(), want);
        }
        let e = Experiment::load(Path::new("/nonexistent"), "Bad Name").unwrap_err();
        assert!(e.to_string().contains("is not an experiment name"), "{e}");
    }
}
