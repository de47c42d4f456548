//! Resident memory while a trained flight policy flies (a diagnosis): loads `policy` from a
//! flight_il output folder onto its graph and flies three batches of `episodes` starts at
//! 200 mm/s, printing the process's RSS after each. `KEEP=1` first sets the stages' allocator
//! mode (`flypipe_nn::memory::keep_freed_memory`), under which a per-step allocation once grew
//! a FlyGM flight to 9 GB (docs/findings/flight.md).
//! `cargo run --release -p flypipe-rl --example flight_memory -- FLIGHT_IL_DIR CONNECTOME_DIR CONTROLS_DIR ROLLOUTS_DIR [episodes]`
//! (the folders: `./flypipe show STAGE`)

use flypipe_rl::flight::{self, FlightEpisodes};
use flypipe_sim::flight::spec::FlightSpec;

fn rss_mib() -> u64 {
    std::fs::read_to_string("/proc/self/status").ok().and_then(|s| s.lines().find(|l| l.starts_with("VmRSS")).and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<u64>().ok()))).unwrap_or(0) / 1024
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let (il, conn, ctrl, data) = (std::path::Path::new(&a[1]), std::path::Path::new(&a[2]), std::path::Path::new(&a[3]), std::path::Path::new(&a[4]));
    let n: usize = a.get(5).map(|s| s.parse()).transpose()?.unwrap_or(4);
    if std::env::var("KEEP").is_ok() {
        flypipe_nn::memory::keep_freed_memory();
    }
    tch::set_num_threads(1);
    let trained = flypipe_nn::checkpoint::Trained::open(il, "policy", conn, ctrl)?;
    let mut pol = trained.load(il, "policy")?;
    let spec = FlightSpec::read(data)?;
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let body = spec.build_body(&flypipe_sim::flygym_data_dir(&root)?)?;
    let cmds = [flypipe_sim::flight::task::FlightCommand { speed: 200.0, yaw_rate: 0.0 }];
    println!("loaded: {} MiB", rss_mib());
    for k in 0..3 {
        let list = FlightEpisodes { episodes_per_command: n, seed: 500_000_000 + 100 * k, num_envs: n }.list(&cmds);
        let t = std::time::Instant::now();
        flight::fly(&body, &spec, Some(pol.as_mut()), &list, n)?;
        println!("batch {k}: {} episodes in {:.1} s, RSS {} MiB", n, t.elapsed().as_secs_f64(), rss_mib());
    }
    Ok(())
}
