//! The report's section per named experiment (`experiments/NAME.yaml`): its question, its
//! overrides, a table of its instances' metrics as its last run left them in the cache, and for
//! one not run yet (or whose entries are gone) the command that runs it. The runner hands the
//! definitions to the report as the parameter `experiments` and the instances it found as the
//! inputs `experiment:NAME` (`crates/runner/src/experiment_inputs.rs`).

use crate::provenance::Provenance;
use serde::Deserialize;

/// One experiment as the runner describes it.
#[derive(Debug, Clone, Deserialize)]
pub struct Definition {
    /// Its name (`mlp-walking`).
    pub name: String,
    /// Its file (`experiments/mlp-walking.yaml`).
    pub file: String,
    /// The question it answers.
    pub question: String,
    /// The profile it runs on.
    pub profile: String,
    /// Where its answer is written up.
    #[serde(default)]
    pub finding: Option<String>,
    /// Its overrides, `STAGE.KEY: VALUE` each.
    #[serde(default)]
    pub overrides: Vec<String>,
    /// The metrics to tabulate (dotted paths; empty: every scalar metric).
    #[serde(default)]
    pub metrics: Vec<String>,
    /// The command that runs it.
    pub command: String,
    /// Its lock file, if it has run.
    #[serde(default)]
    pub lock: Option<String>,
    /// The instances it is about.
    #[serde(default)]
    pub instances: Vec<String>,
    /// Those whose last run is in the cache.
    #[serde(default)]
    pub found: Vec<String>,
    /// Those its lock records but the cache no longer holds.
    #[serde(default)]
    pub missing: Vec<String>,
    /// Those its lock does not record.
    #[serde(default)]
    pub not_run: Vec<String>,
}

/// An experiment with the records of its instances found in the cache.
#[derive(Debug, Clone)]
pub struct ExperimentResult {
    /// Its definition.
    pub def: Definition,
    /// Its instances' records, in the definition's order.
    pub instances: Vec<Provenance>,
}

impl ExperimentResult {
    /// The table's metric columns: the definition's, or every scalar metric any instance has
    /// (one level of nesting, dotted), in first-seen order.
    pub fn columns(&self) -> Vec<String> {
        if !self.def.metrics.is_empty() {
            return self.def.metrics.clone();
        }
        let mut cols: Vec<String> = Vec::new();
        for p in &self.instances {
            for c in scalar_paths(&p.metrics) {
                if !cols.contains(&c) {
                    cols.push(c);
                }
            }
        }
        cols
    }

    /// The rows: instance name, short key, then one cell per column (`—` where absent).
    pub fn rows(&self) -> Vec<Vec<String>> {
        let cols = self.columns();
        self.instances
            .iter()
            .map(|p| {
                let mut row = vec![p.instance.clone(), p.short_key().to_string()];
                row.extend(cols.iter().map(|c| metric(&p.metrics, c).map_or_else(|| "—".to_string(), cell)));
                row
            })
            .collect()
    }

    /// What state its last run is in, one sentence.
    pub fn status(&self) -> String {
        let d = &self.def;
        let n = d.instances.len();
        let mut parts = vec![format!("{} of {} instance{} in the cache", d.found.len(), n, if n == 1 { "" } else { "s" })];
        if let Some(l) = &d.lock {
            parts[0] += &format!(" (its last run: `{l}`)");
        }
        if !d.missing.is_empty() {
            parts.push(format!("recorded but no longer cached: {}", d.missing.join(", ")));
        }
        if !d.not_run.is_empty() {
            parts.push(format!("not run yet: {}", d.not_run.join(", ")));
        }
        let mut s = parts.join("; ") + ".";
        if d.found.len() < n {
            s += &format!(" Run it with `{}`.", d.command);
        }
        s
    }

    /// An HTML/Markdown anchor (`experiment-mlp-walking`).
    pub fn anchor(&self) -> String {
        format!("experiment-{}", self.def.name)
    }
}

/// The dotted paths of the scalar values (numbers, strings, booleans) of a metrics record, one
/// level of nesting deep.
pub fn scalar_paths(v: &serde_json::Value) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(m) = v.as_object() {
        for (k, x) in m {
            match x {
                serde_json::Value::Object(inner) => out.extend(inner.iter().filter(|(_, y)| is_scalar(y)).map(|(k2, _)| format!("{k}.{k2}"))),
                y if is_scalar(y) => out.push(k.clone()),
                _ => {}
            }
        }
    }
    out
}

fn is_scalar(v: &serde_json::Value) -> bool {
    v.is_number() || v.is_string() || v.is_boolean()
}

/// A metric by dotted path.
pub fn metric<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(v, |x, k| x.get(k)).filter(|x| !x.is_null())
}

/// A metric value as a table cell: integers as written, other numbers to 4 significant digits.
pub fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) if n.is_i64() || n.is_u64() => n.to_string(),
        serde_json::Value::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if x == 0.0 || !x.is_finite() {
                return format!("{x}");
            }
            let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
            if x.abs() >= 1e6 || x.abs() < 1e-3 { format!("{x:.3e}") } else { format!("{x:.digits$}") }
        }
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn cells_paths_and_status() {
        assert_eq!([cell(&json!(12)), cell(&json!(0.123456)), cell(&json!(33.19722)), cell(&json!(2.5e-5)), cell(&json!("flygm"))], ["12", "0.1235", "33.20", "2.500e-5", "flygm"]);
        let m = json!({"a": 1, "fit": {"joints": 0.9, "list": [1]}, "s": "x", "skip": [1, 2], "n": null});
        assert_eq!(scalar_paths(&m), ["a", "fit.joints", "s"]);
        assert_eq!(metric(&m, "fit.joints"), Some(&json!(0.9)));
        assert_eq!(metric(&m, "fit.none"), None);
        assert_eq!(metric(&m, "n"), None);
        let def: Definition = serde_json::from_value(json!({
            "name": "x", "file": "experiments/x.yaml", "question": "q?", "profile": "demo", "command": "./flypipe -e x run",
            "instances": ["il[seed=0]", "il[seed=1]"], "found": [], "missing": ["il[seed=1]"], "not_run": ["il[seed=0]"], "lock": "pipeline.demo.x.lock"
        }))
        .unwrap();
        let r = ExperimentResult { def, instances: vec![] };
        assert_eq!(
            r.status(),
            "0 of 2 instances in the cache (its last run: `pipeline.demo.x.lock`); recorded but no longer cached: il[seed=1]; not run yet: il[seed=0]. Run it with `./flypipe -e x run`."
        );
        assert!(r.rows().is_empty() && r.columns().is_empty());
    }
}
