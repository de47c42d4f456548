//! Parameter values: what `pipeline.yaml`, profiles and `-S` overrides hold, how an override is
//! checked against the declared default's type, and the canonical form that enters cache keys.

use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;

/// A parameter value. Maps keep sorted keys so the canonical form does not depend on file order.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `null` / `~`.
    Null,
    /// `true` / `false`.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// A sequence.
    List(Vec<Value>),
    /// A mapping.
    Map(BTreeMap<String, Value>),
}

impl Value {
    /// The name of this value's type, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Null => "null",
            Value::Bool(_) => "bool",
            Value::Int(_) => "integer",
            Value::Float(_) => "float",
            Value::Str(_) => "string",
            Value::List(_) => "list",
            Value::Map(_) => "mapping",
        }
    }

    /// The canonical JSON form (sorted keys, shortest round-trip floats) used in cache keys.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            Value::Null => serde_json::Value::Null,
            Value::Bool(b) => (*b).into(),
            Value::Int(i) => (*i).into(),
            Value::Float(f) => serde_json::Number::from_f64(*f).map(serde_json::Value::Number).unwrap_or_else(|| {
                // NaN and infinities have no JSON number; keep them distinguishable in keys.
                serde_json::Value::String(format!("{f}"))
            }),
            Value::Str(s) => s.clone().into(),
            Value::List(l) => l.iter().map(Value::to_json).collect(),
            Value::Map(m) => m.iter().map(|(k, v)| (k.clone(), v.to_json())).collect::<serde_json::Map<_, _>>().into(),
        }
    }

    /// Converts JSON back into a value (for `pipeline.lock` records).
    pub fn from_json(v: &serde_json::Value) -> Value {
        match v {
            serde_json::Value::Null => Value::Null,
            serde_json::Value::Bool(b) => Value::Bool(*b),
            serde_json::Value::Number(n) => n.as_i64().map(Value::Int).unwrap_or_else(|| Value::Float(n.as_f64().unwrap_or(f64::NAN))),
            serde_json::Value::String(s) => Value::Str(s.clone()),
            serde_json::Value::Array(a) => Value::List(a.iter().map(Value::from_json).collect()),
            serde_json::Value::Object(o) => Value::Map(o.iter().map(|(k, v)| (k.clone(), Value::from_json(v))).collect()),
        }
    }

    /// Checks `self` (an override) against `default`'s type and converts where that is lossless
    /// and expected: an integer where a float is declared becomes a float, anything where a string
    /// is declared stays as written. Returns a message on mismatch.
    pub fn coerce_to(self, default: &Value) -> Result<Value, String> {
        match (default, self) {
            (Value::Float(_), Value::Int(i)) => Ok(Value::Float(i as f64)),
            (Value::Float(_), v @ Value::Float(_)) => Ok(v),
            (Value::Int(_), v @ Value::Int(_)) => Ok(v),
            (Value::Bool(_), v @ Value::Bool(_)) => Ok(v),
            (Value::Str(_), v @ Value::Str(_)) => Ok(v),
            (Value::Str(_), Value::Int(i)) => Ok(Value::Str(i.to_string())),
            (Value::Str(_), Value::Float(f)) => Ok(Value::Str(fmt_float(f))),
            (Value::Str(_), Value::Bool(b)) => Ok(Value::Str(b.to_string())),
            (Value::Null, v) => Ok(v),
            (_, Value::Null) => Ok(Value::Null),
            (Value::List(d), Value::List(items)) if !d.is_empty() && d.iter().all(|x| matches!(x, Value::Map(_))) => {
                // A list of mappings (conditions, pillars): items may differ in their keys, so each
                // key is typed by the first default item that has it, and nothing is filled in.
                let mut out = Vec::new();
                for (i, item) in items.into_iter().enumerate() {
                    let Value::Map(m) = item else { return Err(format!("item {}: expected mapping, found {} {item}", i + 1, item.type_name())) };
                    let mut typed = BTreeMap::new();
                    for (k, v) in m {
                        let proto = d.iter().find_map(|p| match p { Value::Map(pm) => pm.get(&k), _ => None });
                        let Some(proto) = proto else {
                            let mut keys: Vec<&str> = d.iter().flat_map(|p| match p { Value::Map(pm) => pm.keys().map(String::as_str).collect(), _ => vec![] }).collect();
                            keys.sort_unstable();
                            keys.dedup();
                            return Err(format!("item {}: unknown key `{k}` (declared: {})", i + 1, keys.join(", ")));
                        };
                        typed.insert(k.clone(), v.coerce_to(proto).map_err(|e| format!("item {}: key `{k}`: {e}", i + 1))?);
                    }
                    out.push(Value::Map(typed));
                }
                Ok(Value::List(out))
            }
            (Value::List(d), Value::List(items)) => match d.first() {
                Some(proto) => items.into_iter().map(|v| v.coerce_to(proto)).collect::<Result<_, _>>().map(Value::List),
                None => Ok(Value::List(items)),
            },
            (Value::Map(d), Value::Map(m)) => {
                let mut out = BTreeMap::new();
                for (k, v) in m {
                    let v = match d.get(&k) {
                        Some(proto) => v.coerce_to(proto).map_err(|e| format!("key `{k}`: {e}"))?,
                        None => return Err(format!("unknown key `{k}` (declared: {})", d.keys().cloned().collect::<Vec<_>>().join(", "))),
                    };
                    out.insert(k, v);
                }
                let mut merged = d.clone();
                merged.extend(out);
                Ok(Value::Map(merged))
            }
            (d, v) => Err(format!("expected {} (like the default {d}), found {} {v}", d.type_name(), v.type_name())),
        }
    }

    /// Parses a command-line value (`-S stage.key=VALUE`) as a YAML scalar or flow collection.
    pub fn parse_cli(text: &str) -> Result<Value, String> {
        serde_saphyr::from_str::<Value>(text).map_err(|e| format!("cannot parse `{text}`: {}", first_line(&e.to_string())))
    }
}

fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or(s)
}

/// Formats a float the way a scientist writes it: `1e-4`, `0.5`, `3`, `2.5e6`.
pub fn fmt_float(f: f64) -> String {
    if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) {
        format!("{f:e}")
    } else {
        let s = format!("{f}");
        if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") { s } else { format!("{s}.0") }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Null => write!(f, "null"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write!(f, "{}", fmt_float(*x)),
            Value::Str(s) => write!(f, "{s}"),
            Value::List(l) => {
                write!(f, "[")?;
                for (i, v) in l.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{v}")?;
                }
                write!(f, "]")
            }
            Value::Map(m) => {
                write!(f, "{{")?;
                for (i, (k, v)) in m.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{k}: {v}")?;
                }
                write!(f, "}}")
            }
        }
    }
}

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Value, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Value;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a parameter value")
            }
            fn visit_unit<E>(self) -> Result<Value, E> {
                Ok(Value::Null)
            }
            fn visit_none<E>(self) -> Result<Value, E> {
                Ok(Value::Null)
            }
            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
                Value::deserialize(d)
            }
            fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
                Ok(Value::Bool(b))
            }
            fn visit_i64<E>(self, i: i64) -> Result<Value, E> {
                Ok(Value::Int(i))
            }
            fn visit_u64<E: de::Error>(self, u: u64) -> Result<Value, E> {
                i64::try_from(u).map(Value::Int).map_err(|_| E::custom("integer too large"))
            }
            fn visit_f64<E>(self, f: f64) -> Result<Value, E> {
                Ok(Value::Float(f))
            }
            fn visit_str<E>(self, s: &str) -> Result<Value, E> {
                Ok(Value::Str(s.to_string()))
            }
            fn visit_string<E>(self, s: String) -> Result<Value, E> {
                Ok(Value::Str(s))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element()? {
                    v.push(x);
                }
                Ok(Value::List(v))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
                let mut m = BTreeMap::new();
                while let Some((k, v)) = map.next_entry::<String, Value>()? {
                    m.insert(k, v);
                }
                Ok(Value::Map(m))
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coercion_follows_the_default() {
        assert_eq!(Value::Int(3).coerce_to(&Value::Float(0.1)), Ok(Value::Float(3.0)));
        assert!(Value::Str("abc".into()).coerce_to(&Value::Float(0.1)).is_err());
        assert!(Value::Float(0.5).coerce_to(&Value::Int(1)).is_err());
        assert_eq!(Value::Int(5).coerce_to(&Value::Str("x".into())), Ok(Value::Str("5".into())));
        let l = Value::List(vec![Value::Int(1), Value::Int(2)]);
        assert_eq!(l.coerce_to(&Value::List(vec![Value::Float(0.0)])), Ok(Value::List(vec![Value::Float(1.0), Value::Float(2.0)])));
    }

    #[test]
    fn list_items_that_are_mappings_keep_their_own_keys() {
        let d = Value::parse_cli("[{name: a, v: 2, psi: 0}, {name: c, schedule: [[0.16, 3, 0]]}]").unwrap();
        let o = Value::parse_cli("[{name: x, schedule: [[1, 2, 3]]}, {name: z, v: 3}]").unwrap();
        assert_eq!(o.coerce_to(&d).unwrap(), Value::parse_cli("[{name: x, schedule: [[1.0, 2.0, 3.0]]}, {name: z, v: 3}]").unwrap(), "no key of another item filled in");
        let bad = Value::parse_cli("[{name: x, speed: 1}]").unwrap();
        assert_eq!(bad.coerce_to(&d).unwrap_err(), "item 1: unknown key `speed` (declared: name, psi, schedule, v)");
        let bad = Value::parse_cli("[{name: x}, {v: fast}]").unwrap();
        assert_eq!(bad.coerce_to(&d).unwrap_err(), "item 2: key `v`: expected integer (like the default 2), found string fast");
    }

    #[test]
    fn cli_values_parse_as_yaml() {
        assert_eq!(Value::parse_cli("3e-4"), Ok(Value::Float(3e-4)));
        assert_eq!(Value::parse_cli("12"), Ok(Value::Int(12)));
        assert_eq!(Value::parse_cli("[1, 2]"), Ok(Value::List(vec![Value::Int(1), Value::Int(2)])));
        assert_eq!(Value::parse_cli("flygm"), Ok(Value::Str("flygm".into())));
    }

    #[test]
    fn floats_print_as_written() {
        assert_eq!(fmt_float(1e-4), "1e-4");
        assert_eq!(fmt_float(3e-4), "3e-4");
        assert_eq!(fmt_float(0.5), "0.5");
        assert_eq!(fmt_float(2.0), "2.0");
    }

    #[test]
    fn canonical_json_sorts_keys() {
        let v = Value::parse_cli("{b: 1, a: 2.5}").unwrap();
        assert_eq!(v.to_json().to_string(), r#"{"a":2.5,"b":1}"#);
    }
}
