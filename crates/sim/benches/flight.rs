//! The flight expert's benchmark (issue 38; prints figures, `cargo bench -p flypipe-sim --bench
//! flight`): its success rate on its seeds (1000-1003) over the commands it is meant to fly
//! (straight at 0, 100, 200 and 300 mm/s; +-2 rad/s turns at 100 mm/s) and what it costs: wall
//! seconds per simulated second on one thread, with the CPU's vector instruction set. The whole
//! envelope, turns included: `cargo run --release -p flypipe-sim --example flight_envelope`.

use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::controller::Gains;
use flypipe_sim::flight::episode::run;
use flypipe_sim::flight::task::{FlightCommand, FlightTask};
use std::path::PathBuf;
use std::time::Instant;

/// The CPU's widest vector extension the project keys on (`avx512f`, `fma`, `default`).
fn vector_isa() -> &'static str {
    let flags = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let line = flags.lines().find(|l| l.starts_with("flags")).unwrap_or("");
    let has = |f: &str| line.split_whitespace().any(|x| x == f);
    if has("avx512f") {
        "avx512f"
    } else if has("fma") {
        "fma"
    } else {
        "default"
    }
}

fn main() -> anyhow::Result<()> {
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))?;
    let b = FlightBody::build(&dir, &FlightConfig::default())?;
    let (task, gains) = (FlightTask::default(), Gains::default());
    let commands = [(0.0, 0.0), (100.0, 0.0), (200.0, 0.0), (300.0, 0.0), (100.0, 2.0), (100.0, -2.0)];
    let seeds = 1000..1004u64;
    println!("flight expert (NeuroMechFly with MuJoCo fluid forces, our controller; not flybody), {} s episodes, seeds {seeds:?}, vector ISA {}", task.duration, vector_isa());
    let t = Instant::now();
    let (mut flown, mut ok_all, mut n_all) = (0.0, 0, 0);
    for (speed, yaw_rate) in commands {
        let ms = seeds.clone().map(|s| run(&b, &gains, &task, FlightCommand { speed, yaw_rate }, s)).collect::<anyhow::Result<Vec<_>>>()?;
        flown += ms.iter().map(|m| m.flown).sum::<f64>();
        let ok = ms.iter().filter(|m| m.success).count();
        (ok_all, n_all) = (ok_all + ok, n_all + ms.len());
        let heading = ms.iter().map(|m| m.heading_error_deg).sum::<f64>() / ms.len() as f64;
        println!("  {speed:5.0} mm/s {yaw_rate:+.1} rad/s: success {ok}/{}, mean heading error {heading:.1} deg", ms.len());
    }
    let s = t.elapsed().as_secs_f64();
    println!("  all: success {ok_all}/{n_all}; {flown:.1} s flown in {s:.1} s wall: {:.2} wall s per simulated s (one thread, {})", s / flown, vector_isa());
    Ok(())
}
