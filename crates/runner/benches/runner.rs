//! Runner benchmarks (`cargo bench -p flypipe`), printing their figures:
//! 1. a no-op `flypipe run all` over 200 cached instances (target < 0.3 s);
//! 2. hashing a 2 GiB output file with blake3, memory-mapped and multi-threaded
//!    (target >= 1 GB/s), next to single-threaded reading and `b3sum` if installed.
//!
//! Set `FLYPIPE_BENCH_HASH_GIB` to change the file size (default 2).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

const BIN: &str = env!("CARGO_BIN_EXE_flypipe");

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn noop_run() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixture/stage.py"), root.join("stage.py")).unwrap();
    // 10 stages in a chain, each over a 20-value matrix: 200 instances, 180 with an input.
    let mut y = String::from("version: 1\nstages:\n");
    for s in 0..10 {
        y.push_str(&format!("  s{s}:\n    cmd: [python3, stage.py]\n    code: [stage.py]\n    params: {{value: v{s}, lr: 1.0e-4, layers: [512, 512]}}\n    matrix: {{i: [{}]}}\n", (0..20).map(|i| i.to_string()).collect::<Vec<_>>().join(", ")));
        if s > 0 {
            y.push_str(&format!("    deps: [s{}]\n", s - 1));
        }
    }
    std::fs::write(root.join("pipeline.yaml"), y).unwrap();
    let t = Instant::now();
    let o = Command::new(BIN).current_dir(root).args(["run", "all", "-j", "2", "--plain"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("populate: 200 instances built in {:.1} s", t.elapsed().as_secs_f64());
    let mut times = Vec::new();
    for _ in 0..15 {
        let t = Instant::now();
        let o = Command::new(BIN).current_dir(root).args(["run", "all", "--plain"]).output().unwrap();
        times.push(t.elapsed().as_secs_f64());
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("0 ran, 200 cached"));
    }
    let mut st = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        Command::new(BIN).current_dir(root).arg("status").output().unwrap();
        st.push(t.elapsed().as_secs_f64());
    }
    println!(
        "no-op `flypipe run all`, 200 cached instances: median {:.3} s, min {:.3} s (target < 0.3 s); `status` median {:.3} s",
        median(times.clone()),
        times.iter().cloned().fold(f64::MAX, f64::min),
        median(st)
    );
}

fn hashing() {
    let gib: f64 = std::env::var("FLYPIPE_BENCH_HASH_GIB").ok().and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let bytes = (gib * (1u64 << 30) as f64) as u64;
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).unwrap();
    let path = dir.path().join("big.bin");
    {
        use std::io::Write;
        let mut f = std::io::BufWriter::with_capacity(1 << 22, std::fs::File::create(&path).unwrap());
        let mut block = vec![0u8; 1 << 22];
        let mut x: u64 = 0x9E3779B97F4A7C15;
        let mut written = 0;
        while written < bytes {
            for c in block.chunks_mut(8) {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                c.copy_from_slice(&x.to_le_bytes()[..c.len()]);
            }
            let n = block.len().min((bytes - written) as usize);
            f.write_all(&block[..n]).unwrap();
            written += n as u64;
        }
    }
    let gb = bytes as f64 / 1e9;
    // Warm the page cache once, as a just-written stage output is.
    let reference = flypipe::hash::hash_file(&path).unwrap();
    let mut t_mmap = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        assert_eq!(flypipe::hash::hash_file(&path).unwrap(), reference);
        t_mmap.push(t.elapsed().as_secs_f64());
    }
    let t = Instant::now();
    let mut h = blake3::Hasher::new();
    h.update_reader(std::fs::File::open(&path).unwrap()).unwrap();
    assert_eq!(h.finalize().to_hex().to_string(), reference);
    let t_single = t.elapsed().as_secs_f64();
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    println!(
        "blake3 of a {gib} GiB file ({cores} cores): mmap+rayon {:.2} GB/s (median of 3; target >= 1 GB/s), single-threaded read {:.2} GB/s",
        gb / median(t_mmap),
        gb / t_single
    );
    match Command::new("b3sum").arg("--version").output() {
        Ok(_) => {
            let mut tb = Vec::new();
            for _ in 0..3 {
                let t = Instant::now();
                let o = Command::new("b3sum").arg(&path).output().unwrap();
                tb.push(t.elapsed().as_secs_f64());
                assert!(String::from_utf8_lossy(&o.stdout).starts_with(&reference), "b3sum disagrees");
            }
            println!("b3sum on the same file: {:.2} GB/s (median of 3)", gb / median(tb));
        }
        Err(_) => println!("b3sum not installed (cargo install b3sum) — skipped"),
    }
}

fn main() {
    // `cargo test --benches` passes --bench-less arguments; run only under `cargo bench`.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    noop_run();
    hashing();
}
