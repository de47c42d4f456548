//! Valid ranges of numeric parameters: a stage's `ranges:` block in `pipeline.yaml`, one interval
//! per parameter path, checked on load for the file's values, every profile, experiment and `-S`
//! override, so that `-S 'il.train={lr: -1}'` is refused before anything runs.
//!
//! ```yaml
//! ranges:
//!   train.lr: (0, inf)          # open or closed ends, `inf` / `-inf`
//!   train.ema: "[0, 1)"         # a flow sequence needs quotes in YAML when it starts with `[`
//!   mlp.hidden: "[1, inf)"      # through a list: every element
//!   seed: "[0, inf)"            # a matrix axis by its name
//!   caps: "[1, inf)"            # a mapping: every number in it
//! ```
//! NaN and infinities lie in no range. A parameter written as a `${STAGE.KEY}` reference takes
//! the ranges of what it names. Ranges never enter cache keys.

use crate::value::Value;
use std::fmt;

/// An interval of the real line with open or closed ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Range {
    lo: f64,
    lo_closed: bool,
    hi: f64,
    hi_closed: bool,
}

impl Range {
    /// Parses `[a, b]`, `(a, b)`, `[a, b)` or `(a, b]`, where an end may be `inf` or `-inf`
    /// (always open).
    pub fn parse(text: &str) -> Result<Range, String> {
        let bad = |why: &str| format!("range `{text}`: {why} (write it like `[0, 1]`, `(0, inf)` or `[1, inf)`)");
        let t = text.trim();
        let lo_closed = match t.chars().next() {
            Some('[') => true,
            Some('(') => false,
            _ => return Err(bad("it must start with `[` or `(`")),
        };
        let hi_closed = match t.chars().last() {
            Some(']') => true,
            Some(')') => false,
            _ => return Err(bad("it must end with `]` or `)`")),
        };
        let inner = &t[1..t.len() - 1];
        let (a, b) = inner.split_once(',').ok_or_else(|| bad("it needs two ends separated by a comma"))?;
        let end = |s: &str| -> Result<f64, String> {
            match s.trim() {
                "inf" | "+inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                n => n.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| bad(&format!("`{}` is not a number", n))),
            }
        };
        let (lo, hi) = (end(a)?, end(b)?);
        if (lo_closed && lo.is_infinite()) || (hi_closed && hi.is_infinite()) {
            return Err(bad("an infinite end is open"));
        }
        if lo > hi || (lo == hi && !(lo_closed && hi_closed)) {
            return Err(bad("it is empty"));
        }
        Ok(Range { lo, lo_closed, hi, hi_closed })
    }

    /// Whether `x` lies in the range (never for NaN or an infinity).
    pub fn contains(&self, x: f64) -> bool {
        x.is_finite()
            && (if self.lo_closed { x >= self.lo } else { x > self.lo })
            && (if self.hi_closed { x <= self.hi } else { x < self.hi })
    }

    /// A value just outside the range, integral where `integer` (for tests that try one).
    pub fn outside(&self, integer: bool) -> f64 {
        let step = if integer { 1.0 } else { self.lo.abs().max(self.hi.abs()).min(1.0).max(1e-3) };
        if self.lo.is_finite() {
            let x = if self.lo_closed { self.lo - step } else { self.lo };
            if integer { x.floor() } else { x }
        } else if self.hi.is_finite() {
            let x = if self.hi_closed { self.hi + step } else { self.hi };
            if integer { x.ceil() } else { x }
        } else {
            f64::NAN
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let end = |x: f64| if x.is_infinite() { if x > 0.0 { "inf".to_string() } else { "-inf".to_string() } } else { format!("{x}") };
        write!(f, "{}{}, {}{}", if self.lo_closed { '[' } else { '(' }, end(self.lo), end(self.hi), if self.hi_closed { ']' } else { ')' })
    }
}

/// What [`check`] found at a path.
#[derive(Debug, Clone, PartialEq)]
pub enum Violation {
    /// The path names nothing.
    Missing,
    /// The path names a value that is not a number (nor a list of numbers).
    NotNumeric(String),
    /// A number outside the range.
    Outside(String),
}

/// Checks every number at `path` (dotted, into mappings; a list applies the rest of the path to
/// each element; a mapping at the path's end, each of its values) of `v` against `range`. `${...}` references and nulls pass (references are
/// checked once resolved). A key absent from a mapping inside a list passes (an optional field).
pub fn check(v: &Value, path: &[&str], range: &Range) -> Result<(), Violation> {
    check_at(v, path, range, false)
}

fn check_at(v: &Value, path: &[&str], range: &Range, in_list: bool) -> Result<(), Violation> {
    match (v, path.split_first()) {
        (Value::List(items), _) => items.iter().try_for_each(|x| check_at(x, path, range, true)),
        (Value::Map(m), Some((head, rest))) => match m.get(*head) {
            Some(x) => check_at(x, rest, range, in_list),
            None if in_list => Ok(()),
            None => Err(Violation::Missing),
        },
        (Value::Map(m), None) => m.values().try_for_each(|x| check_at(x, &[], range, in_list)),
        (Value::Null, _) => Ok(()),
        (Value::Str(s), _) if s.starts_with("${") => Ok(()),
        (Value::Int(i), None) if range.contains(*i as f64) => Ok(()),
        (Value::Float(x), None) if range.contains(*x) => Ok(()),
        (n @ (Value::Int(_) | Value::Float(_)), None) => Err(Violation::Outside(n.to_string())),
        (other, None) => Err(Violation::NotNumeric(format!("{} {other}", other.type_name()))),
        (_, Some(_)) => Err(Violation::Missing),
    }
}

/// The dotted paths of every number in `v` (lists transparent, each path once), for a check that
/// every numeric parameter declares a range (see [`covers`]).
pub fn numeric_paths(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Int(_) | Value::Float(_) => {
            if !out.iter().any(|p| p == prefix) {
                out.push(prefix.to_string());
            }
        }
        Value::List(items) => items.iter().for_each(|x| numeric_paths(x, prefix, out)),
        Value::Map(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                numeric_paths(x, &p, out);
            }
        }
        _ => {}
    }
}

/// Whether a range declared at `declared` applies to the number at `path` (the same path, or a
/// mapping above it).
pub fn covers(declared: &str, path: &str) -> bool {
    declared == path || path.strip_prefix(declared).is_some_and(|t| t.starts_with('.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_parse_and_contain() {
        let r = Range::parse("[0, 1)").unwrap();
        assert!(r.contains(0.0) && r.contains(0.999) && !r.contains(1.0) && !r.contains(-1e-9));
        let r = Range::parse("(0, inf)").unwrap();
        assert!(!r.contains(0.0) && r.contains(1e-30) && r.contains(1e300) && !r.contains(f64::INFINITY) && !r.contains(f64::NAN));
        assert!(Range::parse("(-inf, inf)").unwrap().contains(-5.0));
        assert_eq!(Range::parse(" [1,  inf) ").unwrap().to_string(), "[1, inf)");
        for bad in ["0, 1", "[0, 1", "[0; 1]", "[a, 1]", "[1, 0]", "(1, 1]", "[0, inf]", "[nan, 1]"] {
            assert!(Range::parse(bad).is_err(), "{bad}");
        }
        assert!(Range::parse("[2, 2]").unwrap().contains(2.0));
    }

    #[test]
    fn a_value_outside_is_outside() {
        for (t, int) in [("[1, inf)", true), ("[0, inf)", false), ("(0, inf)", false), ("[0, 1]", false), ("[0, 1)", false), ("(-inf, 0]", false), ("(-inf, 5]", true), ("[-90, 90]", true), ("(0, 1e-3]", false)] {
            let r = Range::parse(t).unwrap();
            let x = r.outside(int);
            assert!(!r.contains(x), "{t}: {x}");
            if int {
                assert_eq!(x, x.trunc(), "{t}");
            }
        }
    }

    #[test]
    fn checks_walk_mappings_and_lists() {
        let v = Value::parse_cli("{lr: 1e-3, hidden: [512, 0], grid: [{v: 1, psi: -2}, {v: 2}], kind: fast, op: {t: '${a.b}'}, caps: {a: 1, b: 0}}").unwrap();
        let pos = Range::parse("(0, inf)").unwrap();
        assert_eq!(check(&v, &["lr"], &pos), Ok(()));
        assert_eq!(check(&v, &["hidden"], &pos), Err(Violation::Outside("0".into())));
        assert_eq!(check(&v, &["grid", "v"], &pos), Ok(()));
        assert_eq!(check(&v, &["grid", "psi"], &pos), Err(Violation::Outside("-2".into())), "an optional field of list items");
        assert_eq!(check(&v, &["kind"], &pos), Err(Violation::NotNumeric("string fast".into())));
        assert_eq!(check(&v, &["nope"], &pos), Err(Violation::Missing));
        assert_eq!(check(&v, &["lr", "x"], &pos), Err(Violation::Missing));
        assert_eq!(check(&v, &["op", "t"], &pos), Ok(()), "a reference is checked once resolved");
        assert_eq!(check(&v, &["caps"], &pos), Err(Violation::Outside("0".into())), "every number of a mapping");
        assert_eq!(check(&v, &["grid"], &Range::parse("[-2, 2]").unwrap()), Ok(()));
        assert_eq!(check(&Value::Float(f64::NAN), &[], &pos), Err(Violation::Outside("NaN".into())));
        let mut paths = Vec::new();
        numeric_paths(&v, "", &mut paths);
        assert_eq!(paths, ["caps.a", "caps.b", "grid.psi", "grid.v", "hidden", "lr"]);
    }
}
