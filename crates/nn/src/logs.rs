//! Training logs as Parquet, shared by the IL and PPO loops: one row group of non-nullable
//! columns, ZSTD level 1, written atomically ([`crate::snapshot::write_atomically`]). The file
//! is a pure function of the columns (the writer records no time or path), so the same log
//! gives the same bytes, which the stages' determinism tests compare.

use crate::snapshot::write_atomically;
use anyhow::{Context, Result};
use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{Field, Schema};
use std::path::Path;
use std::sync::Arc;

/// Writes `columns` (name, values; all of one length) as the Parquet file `path`: a temporary
/// file in the same folder, fsynced, renamed.
pub fn write_parquet(path: &Path, columns: Vec<(&str, ArrayRef)>) -> Result<()> {
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::properties::WriterProperties;
    let fields: Vec<Field> = columns.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), false)).collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), columns.into_iter().map(|(_, a)| a).collect()).with_context(|| format!("the columns of {}", path.display()))?;
    write_atomically(path, |tmp| {
        let f = std::fs::File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let props = WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::try_new(1)?)).build();
        let mut w = ArrowWriter::try_new(f, schema, Some(props))?;
        w.write(&batch)?;
        w.close()?;
        Ok(())
    })
}

/// A `Float64` column.
pub fn f64s(v: impl IntoIterator<Item = f64>) -> ArrayRef {
    Arc::new(Float64Array::from(v.into_iter().collect::<Vec<_>>()))
}

/// An `Int64` column from any integers (counts as `usize`, or `i64`).
///
/// # Panics
/// If a value does not fit in `i64`.
pub fn i64s<T: TryInto<i64>>(v: impl IntoIterator<Item = T>) -> ArrayRef
where
    T::Error: std::fmt::Debug,
{
    Arc::new(Int64Array::from(v.into_iter().map(|x| x.try_into().expect("log value does not fit in i64")).collect::<Vec<i64>>()))
}

/// A `Boolean` column.
pub fn bools(v: impl IntoIterator<Item = bool>) -> ArrayRef {
    Arc::new(BooleanArray::from(v.into_iter().collect::<Vec<_>>()))
}
