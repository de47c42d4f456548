//! The project's own `pipeline.yaml`: every numeric parameter of every stage declares a valid
//! range, in every profile and named experiment; every value the file, its profiles and its
//! experiments set lies inside; and one value outside each declared range is refused on load
//! with the field it names.

use flypipe::experiment::Experiment;
use flypipe::pipeline::{Pipeline, Stage};
use flypipe::range;
use flypipe::value::Value;
use std::path::{Path, PathBuf};

fn project() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load(profile: Option<&str>, experiment: Option<&Experiment>, overrides: &[String]) -> Result<Pipeline, String> {
    Pipeline::load_with(&project().join("pipeline.yaml"), profile, experiment, overrides).map_err(|e| e.to_string())
}

/// Every profile, then every experiment on its own profile.
fn every_configuration() -> Vec<(String, Pipeline)> {
    let base = load(None, None, &[]).expect("pipeline.yaml loads");
    let mut out: Vec<(String, Pipeline)> = base.profiles.iter().map(|p| (format!("profile {p}"), load(Some(p), None, &[]).expect(p))).collect();
    let names = flypipe::experiment::list_names(&project()).expect("experiments/");
    assert!(!names.is_empty(), "the project declares experiments");
    for n in names {
        let e = Experiment::load(&project(), &n).unwrap_or_else(|e| panic!("{n}: {e}"));
        out.push((format!("experiment {n}"), load(None, Some(&e), &[]).unwrap_or_else(|m| panic!("{n}: {m}"))));
    }
    out
}

fn numeric_paths(stage: &Stage) -> Vec<String> {
    let mut paths = Vec::new();
    for (k, v) in &stage.params {
        range::numeric_paths(v, k, &mut paths);
    }
    for (axis, values) in &stage.matrix {
        if values.iter().any(|v| matches!(v, Value::Int(_))) {
            paths.push(axis.clone());
        }
    }
    paths
}

#[test]
fn every_numeric_parameter_declares_a_range() {
    let mut missing = Vec::new();
    let mut counted = 0;
    for (what, p) in every_configuration() {
        for s in &p.stages {
            for path in numeric_paths(s) {
                counted += 1;
                if !s.ranges.iter().any(|r| range::covers(&r.path, &path)) {
                    missing.push(format!("{what}: {}.{path}", s.name));
                }
            }
        }
    }
    eprintln!("{counted} numeric parameters over {} configurations (profiles and experiments), {} without a range", every_configuration().len(), missing.len());
    assert!(counted > 500, "{counted} numeric parameters over the configurations");
    assert!(missing.is_empty(), "numeric parameters without a range in pipeline.yaml's `ranges:`:\n{}", missing.join("\n"));
}

/// `v` with the first number at `path` (lists: their first element that has it) replaced by `x`;
/// `None` if there is none.
fn replace_first(v: &Value, path: &[&str], x: f64) -> Option<Value> {
    match (v, path.split_first()) {
        (Value::List(items), _) => {
            for (i, it) in items.iter().enumerate() {
                if let Some(new) = replace_first(it, path, x) {
                    let mut items = items.clone();
                    items[i] = new;
                    return Some(Value::List(items));
                }
            }
            None
        }
        (Value::Map(m), Some((head, rest))) => {
            let new = replace_first(m.get(*head)?, rest, x)?;
            let mut m = m.clone();
            m.insert(head.to_string(), new);
            Some(Value::Map(m))
        }
        (Value::Map(m), None) => {
            for (k, it) in m {
                if let Some(new) = replace_first(it, &[], x) {
                    let mut m = m.clone();
                    m.insert(k.clone(), new);
                    return Some(Value::Map(m));
                }
            }
            None
        }
        (Value::Int(_), None) => Some(Value::Int(x as i64)),
        (Value::Float(_), None) => Some(Value::Float(x)),
        _ => None,
    }
}

fn first_number(v: &Value) -> Option<&Value> {
    match v {
        Value::Int(_) | Value::Float(_) => Some(v),
        Value::List(l) => l.iter().find_map(first_number),
        Value::Map(m) => m.values().find_map(first_number),
        _ => None,
    }
}

fn at<'a>(v: &'a Value, path: &[&str]) -> Option<&'a Value> {
    match (v, path.split_first()) {
        (_, None) => Some(v),
        (Value::Map(m), Some((h, rest))) => at(m.get(*h)?, rest),
        (Value::List(l), _) => l.iter().find_map(|x| at(x, path)),
        _ => None,
    }
}

#[test]
fn a_value_outside_each_declared_range_is_refused_with_its_field() {
    let mut tried = 0;
    let mut unbounded = 0;
    let mut empty = Vec::new();
    for profile in ["toy", "demo", "paper"] {
        let p = load(Some(profile), None, &[]).unwrap();
        for s in &p.stages {
            for r in &s.ranges {
                let parts: Vec<&str> = r.path.split('.').collect();
                let (key, current) = match s.matrix.iter().find(|(a, _)| *a == r.path) {
                    Some((_, values)) => (format!("{}.matrix.{}", s.name, r.path), Value::List(values.clone())),
                    None => (format!("{}.{}", s.name, parts[0]), s.params[parts[0]].clone()),
                };
                let sub = if s.matrix.iter().any(|(a, _)| *a == r.path) { &[][..] } else { &parts[1..] };
                // A list that is empty in this profile (the flight body's `leg_tuck`) holds no
                // number to move out of range: tried below with an item of its own.
                if matches!(at(&current, &sub[..sub.len().saturating_sub(1)]), Some(Value::List(l)) if l.is_empty()) {
                    empty.push(format!("{}.{}", s.name, r.path));
                    continue;
                }
                let number = at(&current, sub).and_then(first_number).unwrap_or_else(|| panic!("{profile}: {key}: `{}` holds no number", r.path));
                let bad = r.range.outside(matches!(number, Value::Int(_)));
                let field = format!("`{}.{}`", s.name, r.path);
                if bad.is_nan() {
                    // (-inf, inf): only NaN and infinities lie outside, and YAML values refuse them.
                    unbounded += 1;
                    let e = load(Some(profile), None, &[format!("{key}=.inf")]).expect_err(&field);
                    assert!(e.contains("non-finite"), "{profile}: {field}: {e}");
                    continue;
                }
                let value = replace_first(&current, sub, bad).unwrap();
                let o = format!("{key}={}", value.to_json());
                let e = load(Some(profile), None, std::slice::from_ref(&o)).expect_err(&o);
                assert!(e.starts_with("-S: ") && e.contains(&format!("{field}: ")) && e.contains(&format!("outside its range {}", r.range)), "{profile}: {o}: {e}");
                tried += 1;
            }
        }
    }
    eprintln!("{tried} out-of-range values refused, {unbounded} unbounded ranges (infinity refused by YAML), empty in some profile: {empty:?}");
    assert!(tried > 450, "{tried}");
    empty.sort();
    empty.dedup();
    assert_eq!(empty, ["flight_rollouts.body.leg_tuck.deg"], "ranges over a list that is empty: each needs its own out-of-range case here");
    let o = "flight_rollouts.body.leg_tuck=[{joint: joint_LFTibia, deg: 500.0}]".to_string();
    let e = load(Some("demo"), None, std::slice::from_ref(&o)).expect_err(&o);
    assert!(e.contains("`flight_rollouts.body.leg_tuck.deg`: 500.0 is outside its range [-360, 360]"), "{e}");
}
