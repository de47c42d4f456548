//! Dense symmetric eigendecomposition (faer, sequential) and the eigenvector sign convention
//! shared by the PCA and the Fiedler vector.

use anyhow::{anyhow, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, Par};

/// Eigenvalues (ascending) and eigenvectors (column `k` belongs to eigenvalue `k`) of the
/// symmetric `m x m` matrix `a` (row-major; only its lower triangle is read).
///
/// Runs faer's self-adjoint EVD with `Par::Seq` passed explicitly, so the result does not depend
/// on faer's global parallelism setting nor on the thread count: the same inputs give the same
/// bits on the same CPU (faer picks SIMD kernels at run time, so another instruction set may
/// differ in the last bits).
pub fn symmetric(a: &[f64], m: usize) -> Result<(Vec<f64>, Mat<f64>)> {
    assert_eq!(a.len(), m * m, "symmetric: matrix is not m x m");
    let mat = Mat::<f64>::from_fn(m, m, |i, j| a[i * m + j]);
    let mut u = Mat::<f64>::zeros(m, m);
    let mut s = faer::diag::Diag::<f64>::zeros(m);
    let par = Par::Seq;
    let mut buf = MemBuffer::new(evd::self_adjoint_evd_scratch::<f64>(
        m,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    evd::self_adjoint_evd(mat.as_ref(), s.as_mut(), Some(u.as_mut()), par, MemStack::new(&mut buf), Default::default())
        .map_err(|e| anyhow!("symmetric eigendecomposition ({m} x {m}) did not converge: {e:?}"))?;
    let values = s.column_vector().iter().copied().collect();
    Ok((values, u))
}

/// Column `k` of `u` as a vector.
pub fn column(u: &Mat<f64>, k: usize) -> Vec<f64> {
    (0..u.nrows()).map(|i| u[(i, k)]).collect()
}

/// The sign convention: flip `v` so that its entry of largest absolute value is positive; among
/// entries of equal absolute value the lowest index decides. An eigenvector is only defined up to
/// sign, so without this the PCA intensity or the neuron order could flip between solvers or
/// runs; `fix_sign(v)` and `fix_sign(-v)` give the same vector. A zero vector is left as is.
pub fn fix_sign(v: &mut [f64]) {
    let mut best = 0usize;
    for (i, x) in v.iter().enumerate() {
        if x.abs() > v[best].abs() {
            best = i;
        }
    }
    if v.get(best).is_some_and(|&x| x < 0.0) {
        for x in v.iter_mut() {
            *x = -*x;
        }
    }
}
