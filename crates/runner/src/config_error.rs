//! Errors in a configuration file (`pipeline.yaml`, `experiments/NAME.yaml`, a `-S` override)
//! with the place they were written: file, line and column.

use serde_saphyr::Spanned;
use std::fmt;

/// A line and column in `pipeline.yaml` (1-based; 0 = unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Span {
    /// 1-based line.
    pub line: u64,
    /// 1-based column.
    pub col: u64,
}

impl<T> From<&Spanned<T>> for Span {
    fn from(s: &Spanned<T>) -> Span {
        Span { line: s.referenced.line(), col: s.referenced.column() }
    }
}

/// An error in the pipeline file, or in an override that refers to it.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file (or `-S` for a command-line override).
    pub file: String,
    /// Where in it, when known.
    pub span: Option<Span>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.span {
            Some(s) if s.line > 0 => write!(f, "{}:{}:{}: {}", self.file, s.line, s.col, self.message),
            _ => write!(f, "{}: {}", self.file, self.message),
        }
    }
}

impl std::error::Error for ConfigError {}

/// The message of a YAML parse error without the parser's own position and snippet (we print
/// file:line:col ourselves).
pub(crate) fn yaml_message(e: &serde_saphyr::Error) -> String {
    // serde-saphyr renders a source snippet after the first line; the first line is the message.
    let s = e.to_string();
    let first = s.lines().find(|l| !l.trim().is_empty()).unwrap_or(&s).trim();
    let first = first.strip_prefix("error: ").unwrap_or(first);
    // ... and may start with its own "line L column C: "; we print file:line:col ourselves.
    let first = match first.strip_prefix("line ").and_then(|r| r.split_once(": ")) {
        Some((pos, msg)) if pos.split(" column ").all(|n| n.chars().all(|c| c.is_ascii_digit())) => msg,
        _ => first,
    };
    // Drop a trailing " at line X, column Y" if the renderer added one: we print our own.
    match first.find(" at line ") {
        Some(i) => first[..i].to_string(),
        None => first.to_string(),
    }
}
