//! Time `W · H` forward + backward for a random fixed sparse W, with the custom W^T backward
//! (`SparseMatrix::matmul`) and with libtorch's own CSR autograd.
//!
//! `cargo run --release -p flypipe-nn --example sparse_bench -- [n] [nnz] [c] [reps] [threads]`
//! (defaults 100000 2000000 32 7 2).

use flypipe_nn::SparseMatrix;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("numeric argument")).collect();
    let arg = |i: usize, d: usize| args.get(i).copied().unwrap_or(d);
    let (n, nnz, c, reps, threads) = (arg(0, 100_000), arg(1, 2_000_000), arg(2, 32), arg(3, 7), arg(4, 2));
    tch::set_num_threads(threads as i32);
    tch::manual_seed(0);

    // Random COO triples (duplicates possible, they add up) from a fixed LCG.
    let mut s = 12345u64;
    let mut next = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 33) as usize
    };
    let rows: Vec<i32> = (0..nnz).map(|_| (next() % n) as i32).collect();
    let cols: Vec<i32> = (0..nnz).map(|_| (next() % n) as i32).collect();
    let vals: Vec<f32> = (0..nnz).map(|_| (next() % 2001) as f32 / 1000.0 - 1.0).collect();
    let t = Instant::now();
    let w = SparseMatrix::from_coo(n, n, &rows, &cols, &vals)?;
    println!("built W and W^T ({n} x {n}, {nnz} nnz) in {:.0} ms", t.elapsed().as_secs_f64() * 1e3);

    let h0 = Tensor::randn([n as i64, c as i64], (Kind::Float, Device::Cpu));
    let probe = Tensor::randn([n as i64, c as i64], (Kind::Float, Device::Cpu));
    let mut grads = vec![];
    for (name, custom) in [("custom W^T backward", true), ("libtorch CSR autograd", false)] {
        let (mut fw, mut bw, mut tot) = (vec![], vec![], vec![]);
        let mut g = None;
        for _ in 0..reps + 1 {
            let h = h0.copy().set_requires_grad(true);
            let t0 = Instant::now();
            let y = if custom { w.matmul(&h)? } else { w.matmul_libtorch_autograd(&h)? };
            let t1 = Instant::now();
            // L = sum(Y * probe), so dL/dY = probe (the mul/sum add ~1-2 ms to both ways).
            (&y * &probe).sum(Kind::Float).backward();
            let t2 = Instant::now();
            fw.push((t1 - t0).as_secs_f64() * 1e3);
            bw.push((t2 - t1).as_secs_f64() * 1e3);
            tot.push((t2 - t0).as_secs_f64() * 1e3);
            g = Some(h.grad());
        }
        // Drop the first (warm-up) run.
        let (fw, bw, tot) = (fw[1..].to_vec(), bw[1..].to_vec(), tot[1..].to_vec());
        println!(
            "{name:>24}: forward {:7.1} ms  backward {:7.1} ms  total {:7.1} ms  (median of {reps}, {threads} threads)",
            median(fw),
            median(bw),
            median(tot)
        );
        grads.push(g.unwrap());
    }
    let d = (&grads[0] - &grads[1]).abs().max().double_value(&[]);
    let scale = grads[1].abs().max().double_value(&[]);
    println!("max |grad_custom - grad_libtorch| = {d:.3e} (max |grad| = {scale:.3e})");
    Ok(())
}
