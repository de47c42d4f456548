//! A fixed sparse matrix `W` (CSR, `i32` indices, `f32` values) and the product `W · H` with a
//! dense `H`, differentiable with respect to `H`.
//!
//! libtorch's own autograd for `mm(csr, dense)` computes the gradient as `W.t() · G`, where
//! `W.t()` is a CSC view; on CPU that product is many times slower than a CSR one. So
//! [`SparseMatrix`] keeps a second CSR matrix holding `W^T` (built once, O(nnz)) and
//! [`SparseMatrix::matmul`] runs through a libtorch custom autograd function (a small C++ shim,
//! `csrc/csr_matmul.cpp`, because `tch` does not expose custom autograd functions) whose
//! backward is `W^T · G` with that CSR copy. The gradient is exact (the same sums, in a
//! different order). No gradient flows to the values of `W`: the matrix is fixed. On the CPU
//! both products use the shim's own CSR kernel, one per instruction-set level with its register
//! width (`examples/sparse_bench.rs`, 2,000 neurons, 256 columns, 1 thread: forward + backward
//! 1.6x faster than libtorch's on AVX2, 2026-12-24; 3.5x on AVX-512 and 1.5-2x at v783 size,
//! measured before); its result does not depend on the thread count; elsewhere libtorch's.

use anyhow::{bail, ensure, Result};
use std::ffi::c_char;
use tch::{Device, Kind, Tensor};
use torch_sys::C_tensor;

extern "C" {
    fn flypipe_csr_matmul(
        h: *const C_tensor,
        w: *const C_tensor,
        wt: *const C_tensor,
        err: *mut *mut c_char,
    ) -> *mut C_tensor;
}

/// A fixed `n_rows x n_cols` sparse matrix `W` held twice as libtorch CSR tensors (`i32`
/// indices, `f32` values): `W` itself and its transpose `W^T`.
#[derive(Debug)]
pub struct SparseMatrix {
    n_rows: usize,
    n_cols: usize,
    nnz: usize,
    w: Tensor,
    wt: Tensor,
}

/// CSR arrays: row pointers (`n_rows + 1`), column indices and values (`nnz` each).
type Csr = (Vec<i32>, Vec<i32>, Vec<f32>);

/// Transpose CSR arrays with a counting sort; the columns of every output row come out sorted.
fn transpose_csr(n_rows: usize, n_cols: usize, row_ptr: &[i32], col: &[i32], val: &[f32]) -> Csr {
    let nnz = col.len();
    let mut t_ptr = vec![0i32; n_cols + 1];
    for &c in col {
        t_ptr[c as usize + 1] += 1;
    }
    for j in 0..n_cols {
        t_ptr[j + 1] += t_ptr[j];
    }
    let mut next: Vec<i32> = t_ptr[..n_cols].to_vec();
    let mut t_col = vec![0i32; nnz];
    let mut t_val = vec![0f32; nnz];
    for r in 0..n_rows {
        for k in row_ptr[r] as usize..row_ptr[r + 1] as usize {
            let c = col[k] as usize;
            let dst = next[c] as usize;
            t_col[dst] = r as i32;
            t_val[dst] = val[k];
            next[c] += 1;
        }
    }
    (t_ptr, t_col, t_val)
}

fn csr_tensor(n_rows: usize, n_cols: usize, ptr: &[i32], col: &[i32], val: &[f32]) -> Tensor {
    Tensor::sparse_csr_tensor_crow_col_value_size(
        &Tensor::from_slice(ptr),
        &Tensor::from_slice(col),
        &Tensor::from_slice(val),
        [n_rows as i64, n_cols as i64],
        (Kind::Float, Device::Cpu),
    )
}

impl SparseMatrix {
    /// Build from CSR arrays: `row_ptr` (length `n_rows + 1`, non-decreasing, from 0 to
    /// `nnz`), column indices in `0..n_cols` and values (length `nnz` each). Duplicate
    /// entries are allowed (they add up).
    pub fn from_csr(
        n_rows: usize,
        n_cols: usize,
        row_ptr: &[i32],
        col_idx: &[i32],
        values: &[f32],
    ) -> Result<Self> {
        ensure!(
            n_rows < i32::MAX as usize && n_cols < i32::MAX as usize,
            "matrix too large for i32 indices"
        );
        ensure!(row_ptr.len() == n_rows + 1, "row_ptr has {} entries, expected {}", row_ptr.len(), n_rows + 1);
        ensure!(col_idx.len() == values.len(), "{} column indices but {} values", col_idx.len(), values.len());
        let nnz = col_idx.len();
        ensure!(row_ptr[0] == 0 && row_ptr[n_rows] as usize == nnz, "row_ptr must run from 0 to nnz = {nnz}");
        if let Some(r) = row_ptr.windows(2).position(|p| p[1] < p[0]) {
            bail!("row_ptr decreases at row {r}");
        }
        if let Some(k) = col_idx.iter().position(|&c| c < 0 || c as usize >= n_cols) {
            bail!("column index {} at position {k} is outside 0..{n_cols}", col_idx[k]);
        }
        let (t_ptr, t_col, t_val) = transpose_csr(n_rows, n_cols, row_ptr, col_idx, values);
        Ok(Self {
            n_rows,
            n_cols,
            nnz,
            w: csr_tensor(n_rows, n_cols, row_ptr, col_idx, values),
            wt: csr_tensor(n_cols, n_rows, &t_ptr, &t_col, &t_val),
        })
    }

    /// Build from coordinate triples `(row, col, value)` in any order; duplicates add up.
    pub fn from_coo(n_rows: usize, n_cols: usize, rows: &[i32], cols: &[i32], values: &[f32]) -> Result<Self> {
        ensure!(
            rows.len() == cols.len() && cols.len() == values.len(),
            "rows, cols and values differ in length"
        );
        if let Some(k) = rows.iter().position(|&r| r < 0 || r as usize >= n_rows) {
            bail!("row index {} at position {k} is outside 0..{n_rows}", rows[k]);
        }
        ensure!(n_cols < i32::MAX as usize, "matrix too large for i32 indices");
        // The transpose routine is a counting sort by column: run it on the matrix "read as
        // columns" (rows as CSR of W^T), i.e. sort the triples by row with a stable count.
        let mut ptr = vec![0i32; n_rows + 1];
        for &r in rows {
            ptr[r as usize + 1] += 1;
        }
        for i in 0..n_rows {
            ptr[i + 1] += ptr[i];
        }
        let mut next: Vec<i32> = ptr[..n_rows].to_vec();
        let mut col = vec![0i32; cols.len()];
        let mut val = vec![0f32; cols.len()];
        for k in 0..rows.len() {
            let dst = next[rows[k] as usize] as usize;
            col[dst] = cols[k];
            val[dst] = values[k];
            next[rows[k] as usize] += 1;
        }
        Self::from_csr(n_rows, n_cols, &ptr, &col, &val)
    }

    /// Number of rows of `W`.
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// Number of columns of `W`.
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// `W` as a libtorch CSR tensor.
    pub fn w(&self) -> &Tensor {
        &self.w
    }

    /// `W^T` as a libtorch CSR tensor.
    pub fn wt(&self) -> &Tensor {
        &self.wt
    }

    /// Another handle on the same matrix (the tensors shared, not copied).
    pub fn shallow_copy(&self) -> Self {
        Self { n_rows: self.n_rows, n_cols: self.n_cols, nnz: self.nnz, w: self.w.shallow_clone(), wt: self.wt.shallow_clone() }
    }

    /// A copy on `device` (both CSR tensors moved).
    pub fn to_device(&self, device: Device) -> Self {
        Self {
            n_rows: self.n_rows,
            n_cols: self.n_cols,
            nnz: self.nnz,
            w: self.w.to_device(device),
            wt: self.wt.to_device(device),
        }
    }

    /// A copy with values of `kind` (e.g. `Double` for a finite-difference gradient check).
    pub fn to_kind(&self, kind: Kind) -> Self {
        let conv = |t: &Tensor| {
            Tensor::sparse_csr_tensor_crow_col_value_size(
                &t.crow_indices(),
                &t.col_indices(),
                &t.values().to_kind(kind),
                t.size(),
                (kind, t.device()),
            )
        };
        Self { n_rows: self.n_rows, n_cols: self.n_cols, nnz: self.nnz, w: conv(&self.w), wt: conv(&self.wt) }
    }

    fn check_operand(&self, h: &Tensor) -> Result<()> {
        let size = h.size();
        ensure!(
            size.len() == 2 && size[0] as usize == self.n_cols,
            "dense operand has shape {size:?}, expected [{}, C]",
            self.n_cols
        );
        ensure!(h.kind() == self.w.kind(), "dense operand has kind {:?}, the matrix {:?}", h.kind(), self.w.kind());
        ensure!(
            h.device() == self.w.device(),
            "dense operand is on {:?}, the matrix on {:?}",
            h.device(),
            self.w.device()
        );
        Ok(())
    }

    /// `W · H` for a dense `H` of shape `[n_cols, C]` (`f32`, same device), differentiable
    /// with respect to `H`; the backward computes `W^T · G` with the precomputed CSR `W^T`.
    pub fn matmul(&self, h: &Tensor) -> Result<Tensor> {
        self.check_operand(h)?;
        let mut err: *mut c_char = std::ptr::null_mut();
        // SAFETY: the three pointers are live tch tensors (torch::Tensor*) borrowed for the
        // call; `from_shim` takes ownership of what the shim returns.
        unsafe {
            let out = flypipe_csr_matmul(h.as_ptr(), self.w.as_ptr(), self.wt.as_ptr(), &mut err);
            crate::shim::from_shim(out, err, "sparse matmul")
        }
    }

    /// `W · H` through libtorch's own autograd for `mm(csr, dense)` (backward through the CSC
    /// view `W.t()`); the reference for [`SparseMatrix::matmul`], and slower.
    pub fn matmul_libtorch_autograd(&self, h: &Tensor) -> Result<Tensor> {
        self.check_operand(h)?;
        Ok(self.w.f_mm(h)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_counting_sort() {
        // [[0, 1, 2], [3, 0, 0]]
        let (p, c, v) = transpose_csr(2, 3, &[0, 2, 3], &[1, 2, 0], &[1., 2., 3.]);
        assert_eq!(p, vec![0, 1, 2, 3]);
        assert_eq!(c, vec![1, 0, 0]);
        assert_eq!(v, vec![3., 1., 2.]);
    }

    #[test]
    fn backward_goes_through_the_stored_transpose() {
        // Swap a doctored W^T (times 2) in: the forward must not change, the gradient must
        // double. This shows the custom backward (not libtorch's) computes dL/dH.
        let mut m = SparseMatrix::from_csr(2, 3, &[0, 2, 3], &[1, 2, 0], &[1., 2., 3.]).unwrap();
        m.wt = &m.wt * 2.0;
        let h = Tensor::from_slice(&[1f32, 2., 3., 4., 5., 6.]).view([3, 2]).set_requires_grad(true);
        let y = m.matmul(&h).unwrap();
        let y_ref = m.w.to_dense(None, false).mm(&h.detach());
        assert_eq!((&y - &y_ref).abs().max().double_value(&[]), 0.0);
        y.sum(Kind::Float).backward();
        let want = m.w.to_dense(None, false).tr().mm(&Tensor::ones([2, 2], (Kind::Float, Device::Cpu))) * 2.0;
        assert_eq!((h.grad() - want).abs().max().double_value(&[]), 0.0);
    }
}
