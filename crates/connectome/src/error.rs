//! Input errors that say exactly where: file, row and column.

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem in one input table, located as precisely as the format allows.
///
/// `row` is the 1-based data row (the header is not counted; for CSV the file line is
/// `row + 1`); `None` means the problem is in the header / schema or the file as a whole.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct InputError {
    /// The file the problem is in.
    pub file: PathBuf,
    /// 1-based data row, if the problem is in one row.
    pub row: Option<u64>,
    /// Column name, if the problem is in one column.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl InputError {
    /// An error located at `row` (1-based data row) and `column` of `file`.
    pub fn at(file: &Path, row: Option<u64>, column: Option<&str>, message: impl Into<String>) -> InputError {
        InputError { file: file.to_path_buf(), row, column: column.map(str::to_string), message: message.into() }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.file.display())?;
        match self.row {
            Some(r) => write!(f, "row {r}")?,
            None => write!(f, "header")?,
        }
        if let Some(c) = &self.column {
            write!(f, ", column `{c}`")?;
        }
        write!(f, ": {}", self.message)
    }
}
