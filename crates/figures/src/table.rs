//! Numeric columns of the study's Parquet files (logs, episode rows, trajectories), as `f64`.

use anyhow::{bail, Context, Result};
use arrow_array::{Array, Float64Array, Int64Array, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::BTreeMap;
use std::path::Path;

/// A Parquet file's columns: numbers (`Float64`, `Int64`, `Boolean` as 0/1) and strings.
#[derive(Debug, Default)]
pub struct Columns {
    /// Numeric columns by name.
    pub num: BTreeMap<String, Vec<f64>>,
    /// String columns by name.
    pub text: BTreeMap<String, Vec<String>>,
}

impl Columns {
    /// Reads every column of `path`.
    pub fn read(path: &Path) -> Result<Columns> {
        let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f).with_context(|| format!("{}: not Parquet", path.display()))?.build()?;
        let mut c = Columns::default();
        for batch in reader {
            let batch = batch.with_context(|| format!("reading {}", path.display()))?;
            for (field, col) in batch.schema().fields().iter().zip(batch.columns()) {
                let name = field.name().clone();
                if let Some(a) = col.as_any().downcast_ref::<Float64Array>() {
                    c.num.entry(name).or_default().extend(a.values().iter().copied());
                } else if let Some(a) = col.as_any().downcast_ref::<Int64Array>() {
                    c.num.entry(name).or_default().extend(a.values().iter().map(|&v| v as f64));
                } else if let Some(a) = col.as_any().downcast_ref::<arrow_array::BooleanArray>() {
                    c.num.entry(name).or_default().extend((0..a.len()).map(|i| if a.value(i) { 1.0 } else { 0.0 }));
                } else if let Some(a) = col.as_any().downcast_ref::<StringArray>() {
                    c.text.entry(name).or_default().extend((0..a.len()).map(|i| a.value(i).to_string()));
                }
            }
        }
        Ok(c)
    }

    /// A numeric column, or an error naming the file's columns.
    pub fn get(&self, name: &str) -> Result<&[f64]> {
        match self.num.get(name) {
            Some(v) => Ok(v),
            None => bail!("no numeric column `{name}` (columns: {})", self.num.keys().cloned().collect::<Vec<_>>().join(", ")),
        }
    }

    /// A string column.
    pub fn text(&self, name: &str) -> Result<&[String]> {
        match self.text.get(name) {
            Some(v) => Ok(v),
            None => bail!("no string column `{name}`"),
        }
    }
}
