//! Compressed sparse row storage for `W` and `W^T`, and its on-disk form.
//!
//! `W` has one row per postsynaptic neuron `v` and one column per presynaptic neuron `u`
//! (`M = W H` sums each neuron's presynaptic partners); `W^T` is the same matrix transposed
//! (rows = presynaptic), which the model uses for a fast backward pass.
//!
//! On disk each matrix is one [safetensors](https://github.com/huggingface/safetensors) file,
//! written by hand (8-byte little-endian header length, a JSON header padded with spaces to a
//! multiple of 8, then the raw little-endian arrays):
//!
//! | tensor | dtype | shape |
//! | --- | --- | --- |
//! | `indptr` | I64 | `[nrows + 1]` |
//! | `indices` | I32 | `[nnz]` (column of each entry, ascending within a row) |
//! | `values` | F32 | `[nnz]` |
//! | `shape` | I64 | `[2]` = `[nrows, ncols]` |
//!
//! plus string `__metadata__` (`format: csr`, `rows`, `cols`, and whatever the writer adds).
//! Python: `d = safetensors.numpy.load_file(p); scipy.sparse.csr_matrix((d["values"],
//! d["indices"], d["indptr"]), shape=tuple(d["shape"]))`.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// A CSR matrix with `i64` row pointers, `i32` column indices and `f32` values.
#[derive(Debug, Clone, PartialEq)]
pub struct Csr {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// Row `r` holds entries `indptr[r]..indptr[r + 1]`.
    pub indptr: Vec<i64>,
    /// Column index of each entry.
    pub indices: Vec<i32>,
    /// Value of each entry.
    pub values: Vec<f32>,
}

impl Csr {
    /// Builds from entries already sorted by (row, col).
    pub fn from_sorted(nrows: usize, ncols: usize, rows: &[u32], cols: &[u32], values: &[f32]) -> Csr {
        assert!(rows.len() == cols.len() && cols.len() == values.len());
        let mut indptr = vec![0i64; nrows + 1];
        for &r in rows {
            indptr[r as usize + 1] += 1;
        }
        for r in 0..nrows {
            indptr[r + 1] += indptr[r];
        }
        debug_assert!(rows.windows(2).all(|w| w[0] <= w[1]));
        Csr { nrows, ncols, indptr, indices: cols.iter().map(|&c| c as i32).collect(), values: values.to_vec() }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.indices.len()
    }

    /// Columns and values of row `r`.
    pub fn row(&self, r: usize) -> (&[i32], &[f32]) {
        let (a, b) = (self.indptr[r] as usize, self.indptr[r + 1] as usize);
        (&self.indices[a..b], &self.values[a..b])
    }

    /// The transpose, in CSR form (a counting sort; columns stay ascending within each row).
    pub fn transpose(&self) -> Csr {
        let mut indptr = vec![0i64; self.ncols + 1];
        for &c in &self.indices {
            indptr[c as usize + 1] += 1;
        }
        for c in 0..self.ncols {
            indptr[c + 1] += indptr[c];
        }
        let mut next: Vec<i64> = indptr[..self.ncols].to_vec();
        let mut indices = vec![0i32; self.nnz()];
        let mut values = vec![0f32; self.nnz()];
        for r in 0..self.nrows {
            let (cols, vals) = self.row(r);
            for (&c, &v) in cols.iter().zip(vals) {
                let k = next[c as usize] as usize;
                indices[k] = r as i32;
                values[k] = v;
                next[c as usize] += 1;
            }
        }
        Csr { nrows: self.ncols, ncols: self.nrows, indptr, indices, values }
    }

    /// `y = A x` in `f64`.
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        for (r, yr) in y.iter_mut().enumerate().take(self.nrows) {
            let (cols, vals) = self.row(r);
            *yr = cols.iter().zip(vals).map(|(&c, &v)| v as f64 * x[c as usize]).sum();
        }
    }

    /// Writes the safetensors file described in the module doc.
    pub fn write_safetensors(&self, path: &Path, metadata: &BTreeMap<String, String>) -> Result<()> {
        let shape = [self.nrows as i64, self.ncols as i64];
        let parts: [(&str, &str, usize, Vec<u8>); 4] = [
            ("indptr", "I64", self.indptr.len(), self.indptr.iter().flat_map(|v| v.to_le_bytes()).collect()),
            ("indices", "I32", self.indices.len(), self.indices.iter().flat_map(|v| v.to_le_bytes()).collect()),
            ("values", "F32", self.values.len(), self.values.iter().flat_map(|v| v.to_le_bytes()).collect()),
            ("shape", "I64", 2, shape.iter().flat_map(|v| v.to_le_bytes()).collect()),
        ];
        let mut header = serde_json::Map::new();
        let mut meta: BTreeMap<String, String> = metadata.clone();
        meta.insert("format".into(), "csr".into());
        header.insert("__metadata__".into(), serde_json::to_value(&meta)?);
        let mut off = 0usize;
        for (name, dtype, n, bytes) in &parts {
            header.insert(
                name.to_string(),
                serde_json::json!({"dtype": dtype, "shape": [n], "data_offsets": [off, off + bytes.len()]}),
            );
            off += bytes.len();
        }
        let mut h = serde_json::to_string(&header)?.into_bytes();
        while h.len() % 8 != 0 {
            h.push(b' ');
        }
        let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        w.write_all(&(h.len() as u64).to_le_bytes())?;
        w.write_all(&h)?;
        for (_, _, _, bytes) in &parts {
            w.write_all(bytes)?;
        }
        w.flush()?;
        Ok(())
    }

    /// Reads a file written by [`Csr::write_safetensors`]; returns the matrix and its metadata.
    pub fn read_safetensors(path: &Path) -> Result<(Csr, BTreeMap<String, String>)> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        if bytes.len() < 8 {
            bail!("{}: too short for safetensors", path.display());
        }
        let hlen = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + hlen])?;
        let data = &bytes[8 + hlen..];
        let get = |name: &str| -> Result<&[u8]> {
            let o = &header[name]["data_offsets"];
            let (a, b) = (o[0].as_u64().context("offset")? as usize, o[1].as_u64().context("offset")? as usize);
            data.get(a..b).with_context(|| format!("{}: tensor {name} out of bounds", path.display()))
        };
        let i64s = |b: &[u8]| b.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect::<Vec<_>>();
        let shape = i64s(get("shape")?);
        let csr = Csr {
            nrows: shape[0] as usize,
            ncols: shape[1] as usize,
            indptr: i64s(get("indptr")?),
            indices: get("indices")?.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect(),
            values: get("values")?.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(),
        };
        let meta = serde_json::from_value(header["__metadata__"].clone()).unwrap_or_default();
        Ok((csr, meta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Csr {
        // [[0, 2, 0], [1, 0, 3]]
        Csr::from_sorted(2, 3, &[0, 1, 1], &[1, 0, 2], &[2.0, 1.0, 3.0])
    }

    #[test]
    fn transpose_and_matvec() {
        let a = small();
        let t = a.transpose();
        assert_eq!(t.indptr, vec![0, 1, 2, 3]);
        assert_eq!(t.indices, vec![1, 0, 1]);
        assert_eq!(t.values, vec![1.0, 2.0, 3.0]);
        assert_eq!(t.transpose(), a);
        let mut y = vec![0.0; 2];
        a.matvec(&[1.0, 10.0, 100.0], &mut y);
        assert_eq!(y, vec![20.0, 301.0]);
    }

    #[test]
    fn safetensors_round_trip_and_layout() {
        let dir = std::env::temp_dir().join(format!("flypipe-csr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("w.csr.safetensors");
        let meta: BTreeMap<String, String> = [("rows".to_string(), "post".to_string())].into();
        small().write_safetensors(&p, &meta).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let hlen = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        assert_eq!(hlen % 8, 0);
        // 3 i64 indptr + 3 i32 + 3 f32 + 2 i64 shape
        assert_eq!(bytes.len(), 8 + hlen + 24 + 12 + 12 + 16);
        let (back, m) = Csr::read_safetensors(&p).unwrap();
        assert_eq!(back, small());
        assert_eq!(m["format"], "csr");
        assert_eq!(m["rows"], "post");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
