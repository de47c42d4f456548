//! Smoke tests of the libtorch install: a CSR x dense product with autograd, checked against a
//! dense reference. A broken libtorch (missing library, wrong version, no rpath) fails here.

use flypipe_nn::SparseMatrix;
use tch::{Kind, Tensor};

/// A deterministic random sparse matrix (about `density` of entries set), as COO triples.
fn random_coo(n_rows: usize, n_cols: usize, density: f64, seed: u64) -> (Vec<i32>, Vec<i32>, Vec<f32>) {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut r, mut c, mut v) = (vec![], vec![], vec![]);
    for i in 0..n_rows {
        for j in 0..n_cols {
            if next() < density {
                r.push(i as i32);
                c.push(j as i32);
                v.push((next() * 2.0 - 1.0) as f32);
            }
        }
    }
    (r, c, v)
}

fn dense_of(n_rows: usize, n_cols: usize, r: &[i32], c: &[i32], v: &[f32]) -> Tensor {
    let mut d = vec![0f32; n_rows * n_cols];
    for k in 0..r.len() {
        d[r[k] as usize * n_cols + c[k] as usize] += v[k];
    }
    Tensor::from_slice(&d).view([n_rows as i64, n_cols as i64])
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

#[test]
fn csr_matmul_forward_and_backward_match_dense() {
    tch::manual_seed(7);
    let (n_rows, n_cols, c) = (60, 45, 5);
    let (r, col, v) = random_coo(n_rows, n_cols, 0.1, 42);
    let w = SparseMatrix::from_coo(n_rows, n_cols, &r, &col, &v).unwrap();
    assert_eq!(w.nnz(), r.len());
    let wd = dense_of(n_rows, n_cols, &r, &col, &v);

    // The CSR tensors hold exactly W and W^T.
    assert_eq!(max_abs_diff(&w.w().to_dense(None, false), &wd), 0.0);
    assert_eq!(max_abs_diff(&w.wt().to_dense(None, false), &wd.tr()), 0.0);

    let h0 = Tensor::randn([n_cols as i64, c], (Kind::Float, tch::Device::Cpu));
    let probe = Tensor::randn([n_rows as i64, c], (Kind::Float, tch::Device::Cpu));

    // Dense reference: y = Wd H, L = sum(y * probe), dL/dH = Wd^T probe.
    let h_ref = h0.copy().set_requires_grad(true);
    let y_ref = wd.mm(&h_ref);
    (&y_ref * &probe).sum(Kind::Float).backward();
    let g_ref = h_ref.grad();
    assert!(max_abs_diff(&g_ref, &wd.tr().mm(&probe)) < 1e-5);

    for (name, custom) in [("custom W^T backward", true), ("libtorch CSR autograd", false)] {
        let h = h0.copy().set_requires_grad(true);
        let y = if custom { w.matmul(&h).unwrap() } else { w.matmul_libtorch_autograd(&h).unwrap() };
        assert_eq!(y.size(), vec![n_rows as i64, c]);
        assert!(y.requires_grad(), "{name}: output is not part of the autograd graph");
        let fwd = max_abs_diff(&y, &y_ref);
        assert!(fwd < 1e-5, "{name}: forward differs from dense by {fwd}");
        (&y * &probe).sum(Kind::Float).backward();
        let bwd = max_abs_diff(&h.grad(), &g_ref);
        assert!(bwd < 1e-5, "{name}: gradient w.r.t. H differs from dense by {bwd}");
    }
}

#[test]
fn custom_backward_handles_expanded_gradients_and_chains() {
    // sum() hands backward an expanded (stride-0) gradient; a second product chains two
    // custom nodes, as stacked message-passing steps do.
    let (n, c) = (30, 4);
    let (r, col, v) = random_coo(n, n, 0.2, 3);
    let w = SparseMatrix::from_coo(n, n, &r, &col, &v).unwrap();
    let wd = dense_of(n, n, &r, &col, &v);
    let h0 = Tensor::randn([n as i64, c], (Kind::Float, tch::Device::Cpu));

    let h = h0.copy().set_requires_grad(true);
    w.matmul(&w.matmul(&h).unwrap().tanh()).unwrap().sum(Kind::Float).backward();
    let h_ref = h0.copy().set_requires_grad(true);
    wd.mm(&wd.mm(&h_ref).tanh()).sum(Kind::Float).backward();
    let d = max_abs_diff(&h.grad(), &h_ref.grad());
    assert!(d < 1e-5, "chained gradient differs from dense by {d}");
}

#[test]
fn rejects_bad_input() {
    assert!(SparseMatrix::from_csr(2, 2, &[0, 1], &[0], &[1.0]).is_err(), "short row_ptr");
    assert!(SparseMatrix::from_csr(2, 2, &[0, 1, 1], &[2], &[1.0]).is_err(), "column out of range");
    assert!(SparseMatrix::from_csr(2, 2, &[0, 2, 1], &[0], &[1.0]).is_err(), "bad row_ptr");
    let w = SparseMatrix::from_csr(2, 3, &[0, 1, 2], &[0, 2], &[1.0, 2.0]).unwrap();
    let wrong = Tensor::zeros([2, 4], (Kind::Float, tch::Device::Cpu));
    assert!(w.matmul(&wrong).is_err());
    let y = w.matmul(&Tensor::ones([3, 1], (Kind::Float, tch::Device::Cpu))).unwrap();
    assert_eq!(Vec::<f32>::try_from(y.view([-1])).unwrap(), vec![1.0, 2.0]);
}

#[test]
fn csr_kernel_matches_dense_at_every_column_count_and_precision() {
    // The kernel walks columns in chunks of 8, 2 and 1 64-byte vectors, then a 32- and a
    // 16-byte vector, then single values: these widths hit every path and their mixtures.
    let (n_rows, n_cols) = (70, 50);
    let (r, col, v) = random_coo(n_rows, n_cols, 0.12, 11);
    let w = SparseMatrix::from_coo(n_rows, n_cols, &r, &col, &v).unwrap();
    let wd = dense_of(n_rows, n_cols, &r, &col, &v);
    for kind in [Kind::Float, Kind::Double] {
        let (wk, wdk) = if kind == Kind::Float { (SparseMatrix::from_coo(n_rows, n_cols, &r, &col, &v).unwrap(), wd.shallow_clone()) } else { (w.to_kind(Kind::Double), wd.to_kind(Kind::Double)) };
        for f in [1i64, 3, 4, 7, 8, 15, 16, 17, 31, 32, 33, 40, 63, 64, 100, 128, 129, 256, 300] {
            let h = Tensor::randn([n_cols as i64, f], (kind, tch::Device::Cpu)).set_requires_grad(true);
            let y = wk.matmul(&h).unwrap();
            let tol = if kind == Kind::Float { 1e-5 } else { 1e-12 };
            let d = max_abs_diff(&y, &wdk.mm(&h.detach()));
            assert!(d < tol, "{kind:?} F={f}: forward differs from dense by {d}");
            let probe = Tensor::randn([n_rows as i64, f], (kind, tch::Device::Cpu));
            (&y * &probe).sum(kind).backward();
            let d = max_abs_diff(&h.grad(), &wdk.tr().mm(&probe));
            assert!(d < tol, "{kind:?} F={f}: gradient differs from dense by {d}");
        }
    }
}

#[test]
fn csr_kernel_does_not_depend_on_the_thread_count() {
    // Rows are never split between threads: 1 and 2 libtorch threads give the same bits.
    let n = 3000;
    let (r, col, v) = random_coo(n, n, 0.004, 5);
    let w = SparseMatrix::from_coo(n, n, &r, &col, &v).unwrap();
    let h = Tensor::randn([n as i64, 64], (Kind::Float, tch::Device::Cpu));
    let before = tch::get_num_threads();
    tch::set_num_threads(1);
    let a = w.matmul(&h).unwrap();
    tch::set_num_threads(2);
    let b = w.matmul(&h).unwrap();
    tch::set_num_threads(before);
    assert_eq!(max_abs_diff(&a, &b), 0.0);
    assert!(max_abs_diff(&a, &dense_of(n, n, &r, &col, &v).mm(&h)) < 1e-4);
}
