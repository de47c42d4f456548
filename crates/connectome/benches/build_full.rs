//! Full-size benchmark: build W, W^T, the node table and stats from a synthetic v783-size data
//! set in Feather form (~16.8 M rows), and print wall time per phase and peak RSS.
//!
//! `cargo bench -p flypipe-connectome --bench build_full`
//!
//! The data set is generated once (not timed) into `$CARGO_TARGET_TMPDIR/flypipe-full-<n>/`;
//! the build then runs in a child process so its peak RSS (`VmHWM`) is the build's alone.
//! `FLYPIPE_BENCH_CONTROLS=1` also times the controls stage on the result;
//! `FLYPIPE_BENCH_NEURONS` picks another size, `FLYPIPE_BENCH_EDGES=csv` reads
//! `connections_no_threshold.csv.gz` instead of the Feather file; `benches/aggregate_pandas.py` does the same
//! aggregation with pandas/pyarrow on the same files, for the ratio.

use flypipe_connectome::build::{self, InputFiles};
use flypipe_connectome::pipeline::ConnectomeParams;
use flypipe_connectome::synthetic::{self, FeatherCompression, Format, SyntheticParams};
use flypipe_connectome::{output, stats};
use std::path::PathBuf;
use std::time::Instant;

fn vm_hwm_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<f64>().ok())
        .map(|k| k / 1024.0)
        .unwrap_or(f64::NAN)
}

fn child(dir: PathBuf) -> anyhow::Result<()> {
    let p = ConnectomeParams::default();
    let bp = p.build_params();
    let edges = std::env::var("FLYPIPE_BENCH_EDGES").unwrap_or_else(|_| "feather".into());
    let files = InputFiles::locate(&dir, &edges)?;
    println!("connections file     {}", files.connections.path().display());
    let t0 = Instant::now();
    let (nodes, _) = build::read_nodes(&files, &bp.sign)?;
    let t_nodes = t0.elapsed().as_secs_f64();
    let rows = build::read_rows(&files, &nodes)?;
    let t_rows = t0.elapsed().as_secs_f64();
    let nrows = rows.rows_read;
    let g = build::build(nodes, rows, &bp)?;
    let t_build = t0.elapsed().as_secs_f64();
    let source = serde_json::json!({"data_source": "synthetic"});
    let st = stats::graph_stats(&g, &source, &serde_json::to_value(&p)?);
    let t_stats = t0.elapsed().as_secs_f64();
    let out = dir.join("bench-out");
    let _ = std::fs::remove_dir_all(&out);
    output::write_graph(&out, &g, &st)?;
    let t_write = t0.elapsed().as_secs_f64();
    println!("rows read            {nrows}");
    println!("neurons / edges      {} / {}", g.nodes.len(), g.w.nnz());
    println!("read node tables     {:7.2} s", t_nodes);
    println!("read connection rows {:7.2} s", t_rows - t_nodes);
    println!("aggregate+sign+scale {:7.2} s  (incl. {} power iterations)", t_build - t_rows, bp.scaling.iterations);
    println!("stats                {:7.2} s", t_stats - t_build);
    println!("build total (W, W^T, nodes, stats) {:7.2} s", t_stats);
    println!("write outputs        {:7.2} s", t_write - t_stats);
    println!("total incl. writing  {:7.2} s", t_write);
    println!("peak RSS (VmHWM)     {:7.0} MiB", vm_hwm_mib());
    if std::env::var("FLYPIPE_BENCH_CONTROLS").is_ok() {
        let t = Instant::now();
        let ctl = dir.join("bench-controls");
        let _ = std::fs::remove_dir_all(&ctl);
        let m = flypipe_connectome::pipeline::controls_stage(&out, &ctl, &Default::default())?;
        println!("controls (rewired 10 swaps/edge + ER, written) {:7.2} s  {m}", t.elapsed().as_secs_f64());
        println!("peak RSS (VmHWM)     {:7.0} MiB", vm_hwm_mib());
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    if let Ok(dir) = std::env::var("FLYPIPE_BENCH_CHILD") {
        return child(PathBuf::from(dir));
    }
    let n: usize = std::env::var("FLYPIPE_BENCH_NEURONS").ok().and_then(|s| s.parse().ok()).unwrap_or(139_255);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("flypipe-full-{n}"));
    if !dir.join("source.json").exists() {
        let p = SyntheticParams {
            neurons: n,
            formats: vec![Format::Feather, Format::Csv],
            feather_compression: FeatherCompression::Lz4,
            ..Default::default()
        };
        let t = Instant::now();
        let net = synthetic::generate(&p)?;
        let tg = t.elapsed().as_secs_f64();
        synthetic::write(&dir, &net, &p)?;
        println!("generated {} pairs in {tg:.1} s, wrote files in {:.1} s: {}", net.pairs.len(), t.elapsed().as_secs_f64() - tg, dir.display());
    }
    let t = Instant::now();
    let st = std::process::Command::new(std::env::current_exe()?).env("FLYPIPE_BENCH_CHILD", &dir).status()?;
    anyhow::ensure!(st.success(), "benchmark child failed");
    println!("child wall time      {:7.2} s", t.elapsed().as_secs_f64());
    Ok(())
}
