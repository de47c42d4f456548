//! Flight, stage 2: the expert controller's envelope. Every (speed, yaw rate) of the grid over
//! `seeds` seeded starts, 0.6 s each: success rate, distance from the reference, heading and
//! height error, the speed reached. One line per command, Markdown.
//!
//! `cargo run --release -p flypipe-sim --example flight_envelope -- [seeds=8] [wing_mass=8e-6]
//! [tuck=ours] [speeds=0,100] [yaw_rates=0]` (`tuck=`: the legs' flight tuck, `ours`
//! (`flight::body::flight_tuck`) or a JSON list of {joint, deg}; default none, the tripod pose; `speeds`, `yaw_rates`: the grid)

use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::controller::Gains;
use flypipe_sim::flight::episode::run;
use flypipe_sim::flight::task::{FlightCommand, FlightTask};
use std::path::PathBuf;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let arg = |k: &str, d: f64| std::env::args().skip(1).find_map(|a| a.strip_prefix(&format!("{k}=")).map(|v| v.parse::<f64>().expect("a number"))).unwrap_or(d);
    let (seeds, wing_mass) = (arg("seeds", 8.0) as u64, arg("wing_mass", 8e-6));
    let gains: Gains = std::env::args().skip(1).find_map(|a| a.strip_prefix("gains=").map(|v| serde_json::from_str(v).expect("gains JSON"))).unwrap_or_default();
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))?;
    let leg_tuck = std::env::args()
        .skip(1)
        .find_map(|a| a.strip_prefix("tuck=").map(|v| if v == "ours" { flypipe_sim::flight::body::flight_tuck() } else { serde_json::from_str(v).expect("tuck JSON") }))
        .unwrap_or_default();
    let b = FlightBody::build(&dir, &FlightConfig { wing_mass, leg_tuck, ..FlightConfig::default() })?;
    let task: FlightTask = std::env::args().skip(1).find_map(|a| a.strip_prefix("task=").map(|v| serde_json::from_str(v).expect("task JSON"))).unwrap_or_default();
    let g = gains;
    println!("NeuroMechFly with MuJoCo fluid forces, our flight controller (not flybody); wing mass {wing_mass:e} g; {seeds} seeds per command, {} s episodes\n", task.duration);
    println!("| speed (mm/s) | yaw rate (rad/s) | success | distance mean / max (mm) | heading error (deg) | height error (mm) | speed, 2nd half (mm/s) | yaw rate flown (rad/s) | reward |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let t = Instant::now();
    let mut flown = 0.0;
    let list = |k: &str, d: &[f64]| -> Vec<f64> {
        std::env::args().skip(1).find_map(|a| a.strip_prefix(&format!("{k}=")).map(|v| v.split(',').map(|x| x.parse().expect("numbers")).collect())).unwrap_or_else(|| d.to_vec())
    };
    for speed in list("speeds", &[0.0, 100.0, 200.0, 300.0]) {
        for yaw_rate in list("yaw_rates", &[0.0, 2.0, -2.0, 5.0]) {
            let ms: Vec<_> = (0..seeds).map(|s| run(&b, &g, &task, FlightCommand { speed, yaw_rate }, 1000 + s)).collect::<anyhow::Result<_>>()?;
            flown += ms.iter().map(|m| m.flown).sum::<f64>();
            let ok = ms.iter().filter(|m| m.success).count();
            let mean = |f: &dyn Fn(&flypipe_sim::flight::task::FlightMetrics) -> f64| ms.iter().map(f).sum::<f64>() / ms.len() as f64;
            println!(
                "| {speed:.0} | {yaw_rate:+.1} | {ok}/{seeds} | {:.1} / {:.1} | {:.1} | {:.2} | {:.0} | {:+.2} | {:.2} |",
                mean(&|m| m.distance_mean),
                ms.iter().map(|m| m.distance_max).fold(0.0, f64::max),
                mean(&|m| m.heading_error_deg),
                mean(&|m| m.height_error),
                mean(&|m| m.speed_late),
                mean(&|m| m.yaw_rate),
                mean(&|m| m.reward_mean)
            );
        }
    }
    let s = t.elapsed().as_secs_f64();
    println!("\n{flown:.1} s flown in {s:.1} s wall: {:.2} wall s per simulated s (one thread)", s / flown);
    Ok(())
}
