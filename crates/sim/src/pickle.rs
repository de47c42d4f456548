//! A minimal Python pickle reader for exactly what flygym's behaviour files contain.
//!
//! `single_steps_untethered.pkl` and `210902_pr_fly1.pkl` are protocol-4 pickles of dicts whose
//! values are dicts, lists of floats, strings, tuples, NumPy `float64` scalars and 1-D NumPy
//! arrays. This module runs the subset of the pickle machine those files use into a [`Value`]
//! tree (no code is executed: globals are kept as names) and decodes NumPy arrays and scalars
//! from their `_reconstruct` / `scalar` reductions. Any other opcode or object is a clear error
//! naming the opcode and byte offset.

use anyhow::{anyhow, bail, Context, Result};
use std::path::Path;

/// A decoded pickle value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Python `None`.
    None,
    /// A `bool`.
    Bool(bool),
    /// An `int` that fits 64 bits.
    Int(i64),
    /// A `float`.
    Float(f64),
    /// A `str`.
    Str(String),
    /// A `bytes` object.
    Bytes(Vec<u8>),
    /// A `list`.
    List(Vec<Value>),
    /// A `tuple`.
    Tuple(Vec<Value>),
    /// Key/value pairs in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A global reference `module.name` (never imported or called).
    Global(String, String),
    /// `callable(*args)` recorded, not evaluated.
    Reduce(Box<Value>, Box<Value>),
    /// `obj.__setstate__(state)` recorded, not evaluated.
    Build(Box<Value>, Box<Value>),
    /// The MARK sentinel (only on the stack while parsing).
    Mark,
}

impl Value {
    /// Looks `key` up in a dict with string keys.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items.iter().find(|(k, _)| matches!(k, Value::Str(s) if s == key)).map(|(_, v)| v),
            _ => None,
        }
    }

    /// Like [`Value::get`], with an error naming the key.
    pub fn req(&self, key: &str) -> Result<&Value> {
        self.get(key).ok_or_else(|| anyhow!("pickle: key {key:?} missing"))
    }

    /// String keys of a dict.
    pub fn keys(&self) -> Vec<&str> {
        match self {
            Value::Dict(items) => items.iter().filter_map(|(k, _)| if let Value::Str(s) = k { Some(s.as_str()) } else { None }).collect(),
            _ => vec![],
        }
    }

    /// A number: int, float, or a NumPy float64/int64 scalar.
    pub fn as_f64(&self) -> Result<f64> {
        match self {
            Value::Int(i) => Ok(*i as f64),
            Value::Float(f) => Ok(*f),
            Value::Reduce(..) => {
                let v = numpy_scalar(self)?;
                Ok(v)
            }
            other => bail!("pickle: expected a number, found {}", other.kind()),
        }
    }

    /// A 1-D float array: a list of numbers or a NumPy float64 array.
    pub fn as_f64_vec(&self) -> Result<Vec<f64>> {
        match self {
            Value::List(xs) | Value::Tuple(xs) => xs.iter().map(Value::as_f64).collect(),
            Value::Build(..) => numpy_array(self),
            other => bail!("pickle: expected a float array, found {}", other.kind()),
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Global(..) => "global",
            Value::Reduce(..) => "reduce",
            Value::Build(..) => "object",
            Value::Mark => "mark",
        }
    }
}

fn is_numpy_global(v: &Value, name: &str) -> bool {
    matches!(v, Value::Global(m, n) if (m == "numpy.core.multiarray" || m == "numpy._core.multiarray") && n == name)
}

/// The dtype string of a pickled `numpy.dtype(...)` object, e.g. `<f8`.
fn numpy_dtype(v: &Value) -> Result<String> {
    let (red, state) = match v {
        Value::Build(r, s) => (&**r, Some(&**s)),
        Value::Reduce(..) => (v, None),
        _ => bail!("pickle: expected a numpy dtype, found {}", v.kind()),
    };
    let Value::Reduce(f, args) = red else { bail!("pickle: malformed numpy dtype") };
    if !matches!(&**f, Value::Global(m, n) if m == "numpy" && n == "dtype") {
        bail!("pickle: expected numpy.dtype, found {f:?}");
    }
    let Value::Tuple(a) = &**args else { bail!("pickle: malformed numpy dtype args") };
    let Some(Value::Str(code)) = a.first() else { bail!("pickle: numpy dtype without a type code") };
    let order = match state {
        Some(Value::Tuple(s)) => match s.get(1) {
            Some(Value::Str(o)) => o.clone(),
            _ => "<".into(),
        },
        _ => "<".into(),
    };
    Ok(format!("{order}{code}"))
}

fn decode_f64s(dtype: &str, bytes: &[u8]) -> Result<Vec<f64>> {
    match dtype {
        "<f8" | "|f8" | "=f8" => Ok(bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()),
        "<f4" | "=f4" => Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64).collect()),
        "<i8" | "=i8" => Ok(bytes.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64).collect()),
        other => bail!("pickle: unsupported numpy dtype {other}"),
    }
}

/// Decodes `numpy.core.multiarray.scalar(dtype, bytes)`.
fn numpy_scalar(v: &Value) -> Result<f64> {
    let Value::Reduce(f, args) = v else { bail!("pickle: not a numpy scalar") };
    if !is_numpy_global(f, "scalar") {
        bail!("pickle: expected numpy scalar, found {f:?}");
    }
    let Value::Tuple(a) = &**args else { bail!("pickle: malformed numpy scalar") };
    let (Some(dt), Some(Value::Bytes(b))) = (a.first(), a.get(1)) else { bail!("pickle: malformed numpy scalar") };
    let xs = decode_f64s(&numpy_dtype(dt)?, b)?;
    xs.first().copied().ok_or_else(|| anyhow!("pickle: empty numpy scalar"))
}

/// Decodes a pickled 1-D `numpy.ndarray` (`_reconstruct` + `__setstate__`).
fn numpy_array(v: &Value) -> Result<Vec<f64>> {
    let Value::Build(red, state) = v else { bail!("pickle: not a numpy array") };
    let Value::Reduce(f, _) = &**red else { bail!("pickle: not a numpy array") };
    if !is_numpy_global(f, "_reconstruct") {
        bail!("pickle: expected numpy.core.multiarray._reconstruct, found {f:?}");
    }
    let Value::Tuple(s) = &**state else { bail!("pickle: malformed ndarray state") };
    if s.len() != 5 {
        bail!("pickle: ndarray state has {} fields, expected 5", s.len());
    }
    let Value::Tuple(shape) = &s[1] else { bail!("pickle: ndarray shape is not a tuple") };
    let n: i64 = shape.iter().map(|d| if let Value::Int(i) = d { *i } else { -1 }).product();
    if shape.len() != 1 || n < 0 {
        bail!("pickle: only 1-D arrays are supported, shape {shape:?}");
    }
    let Value::Bytes(data) = &s[4] else { bail!("pickle: ndarray data is not bytes") };
    let xs = decode_f64s(&numpy_dtype(&s[2])?, data)?;
    if xs.len() != n as usize {
        bail!("pickle: ndarray has {} values, shape says {n}", xs.len());
    }
    Ok(xs)
}

/// Reads a pickle file.
pub fn read_file(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&bytes).with_context(|| format!("decoding pickle {}", path.display()))
}

/// Runs the pickle machine over `b`.
pub fn parse(b: &[u8]) -> Result<Value> {
    let mut stack: Vec<Value> = Vec::new();
    let mut memo: Vec<Value> = Vec::new();
    let mut i = 0usize;
    let take = |i: &mut usize, n: usize| -> Result<&[u8]> {
        let s = b.get(*i..*i + n).ok_or_else(|| anyhow!("truncated at byte {}", *i))?;
        *i += n;
        Ok(s)
    };
    let pop_mark = |stack: &mut Vec<Value>| -> Result<Vec<Value>> {
        let pos = stack.iter().rposition(|v| matches!(v, Value::Mark)).ok_or_else(|| anyhow!("MARK missing"))?;
        let items = stack.split_off(pos + 1);
        stack.pop();
        Ok(items)
    };
    loop {
        let at = i;
        let op = *take(&mut i, 1)?.first().unwrap();
        let pop = |stack: &mut Vec<Value>| stack.pop().ok_or_else(|| anyhow!("stack underflow at byte {at}"));
        match op {
            0x80 => {
                let p = take(&mut i, 1)?[0];
                if p > 5 {
                    bail!("unsupported pickle protocol {p}");
                }
            }
            0x95 => {
                take(&mut i, 8)?;
            } // FRAME
            b'}' => stack.push(Value::Dict(vec![])),
            b']' => stack.push(Value::List(vec![])),
            b')' => stack.push(Value::Tuple(vec![])),
            b'(' => stack.push(Value::Mark),
            b'N' => stack.push(Value::None),
            0x88 => stack.push(Value::Bool(true)),
            0x89 => stack.push(Value::Bool(false)),
            b'G' => {
                let v = f64::from_be_bytes(take(&mut i, 8)?.try_into().unwrap());
                stack.push(Value::Float(v));
            }
            b'J' => stack.push(Value::Int(i32::from_le_bytes(take(&mut i, 4)?.try_into().unwrap()) as i64)),
            b'K' => stack.push(Value::Int(take(&mut i, 1)?[0] as i64)),
            b'M' => stack.push(Value::Int(u16::from_le_bytes(take(&mut i, 2)?.try_into().unwrap()) as i64)),
            0x8c => {
                let n = take(&mut i, 1)?[0] as usize;
                stack.push(Value::Str(String::from_utf8(take(&mut i, n)?.to_vec())?));
            }
            b'X' => {
                let n = u32::from_le_bytes(take(&mut i, 4)?.try_into().unwrap()) as usize;
                stack.push(Value::Str(String::from_utf8(take(&mut i, n)?.to_vec())?));
            }
            b'C' => {
                let n = take(&mut i, 1)?[0] as usize;
                stack.push(Value::Bytes(take(&mut i, n)?.to_vec()));
            }
            b'B' => {
                let n = u32::from_le_bytes(take(&mut i, 4)?.try_into().unwrap()) as usize;
                stack.push(Value::Bytes(take(&mut i, n)?.to_vec()));
            }
            0x94 => memo.push(stack.last().cloned().ok_or_else(|| anyhow!("MEMOIZE on empty stack"))?),
            b'h' => {
                let k = take(&mut i, 1)?[0] as usize;
                stack.push(memo.get(k).cloned().ok_or_else(|| anyhow!("BINGET {k}: no such memo entry"))?);
            }
            b'j' => {
                let k = u32::from_le_bytes(take(&mut i, 4)?.try_into().unwrap()) as usize;
                stack.push(memo.get(k).cloned().ok_or_else(|| anyhow!("LONG_BINGET {k}: no such memo entry"))?);
            }
            b'q' | b'r' => {
                let k = if op == b'q' { take(&mut i, 1)?[0] as usize } else { u32::from_le_bytes(take(&mut i, 4)?.try_into().unwrap()) as usize };
                let v = stack.last().cloned().ok_or_else(|| anyhow!("BINPUT on empty stack"))?;
                if memo.len() <= k {
                    memo.resize(k + 1, Value::None);
                }
                memo[k] = v;
            }
            0x93 => {
                let name = pop(&mut stack)?;
                let module = pop(&mut stack)?;
                match (module, name) {
                    (Value::Str(m), Value::Str(n)) => stack.push(Value::Global(m, n)),
                    _ => bail!("STACK_GLOBAL at byte {at}: module/name are not strings"),
                }
            }
            b'R' => {
                let args = pop(&mut stack)?;
                let f = pop(&mut stack)?;
                stack.push(Value::Reduce(Box::new(f), Box::new(args)));
            }
            b'b' => {
                let state = pop(&mut stack)?;
                let obj = pop(&mut stack)?;
                stack.push(Value::Build(Box::new(obj), Box::new(state)));
            }
            b't' => {
                let items = pop_mark(&mut stack)?;
                stack.push(Value::Tuple(items));
            }
            0x85 | 0x86 | 0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    bail!("stack underflow at byte {at}");
                }
                let items = stack.split_off(stack.len() - n);
                stack.push(Value::Tuple(items));
            }
            b'u' | b's' => {
                let items = if op == b'u' {
                    pop_mark(&mut stack)?
                } else {
                    let v = pop(&mut stack)?;
                    let k = pop(&mut stack)?;
                    vec![k, v]
                };
                if items.len() % 2 != 0 {
                    bail!("SETITEMS at byte {at}: odd number of items");
                }
                let Some(Value::Dict(d)) = stack.last_mut() else { bail!("SETITEMS at byte {at}: no dict below") };
                let mut it = items.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
            }
            b'e' | b'a' => {
                let items = if op == b'e' { pop_mark(&mut stack)? } else { vec![pop(&mut stack)?] };
                let Some(Value::List(l)) = stack.last_mut() else { bail!("APPENDS at byte {at}: no list below") };
                l.extend(items);
            }
            b'.' => return stack.pop().ok_or_else(|| anyhow!("STOP on empty stack")),
            other => bail!("unsupported pickle opcode 0x{other:02x} ({:?}) at byte {at}", other as char),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_hand_made_pickles() {
        // pickle.dumps({'a': [1.5, 2], 'b': (True, None)}, protocol=4)
        let b = b"\x80\x04\x95 \x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x01a\x94]\x94(G?\xf8\x00\x00\x00\x00\x00\x00K\x02e\x8c\x01b\x94\x88N\x86\x94u.";
        let v = parse(b).unwrap();
        assert_eq!(v.req("a").unwrap().as_f64_vec().unwrap(), vec![1.5, 2.0]);
        assert_eq!(v.get("b"), Some(&Value::Tuple(vec![Value::Bool(true), Value::None])));
        assert!(v.get("c").is_none());
        // Unknown opcode: clear error.
        let e = format!("{:#}", parse(b"\x80\x04c").unwrap_err());
        assert!(e.contains("opcode 0x63"), "{e}");
        // Truncated.
        assert!(parse(b"\x80\x04G\x00").is_err());
    }
}
