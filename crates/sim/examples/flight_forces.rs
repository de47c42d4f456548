//! Flight, stage 1: the flight body's mass and wings next to the fly's, then the mean wrench
//! over a wing beat (body held in place) at the tuned and at flybody's stroke, and its response
//! to each modulation, and the cost per simulated second. Prints Markdown tables.
//!
//! `cargo run --release -p flypipe-sim --example flight_forces [beats=8]`

use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::forces::{mean_wrench, HeldRun};
use flypipe_sim::flight::wingbeat::{Stroke, WingBeat, BEAT_HZ};
use std::path::PathBuf;
use std::time::Instant;

fn row(name: &str, r: &HeldRun) {
    let w = r.wrench;
    println!("| {name} | {:+.3} | {:+.3} | {:+.3} | {:+.3} | {:+.3} | {:+.3} | {:.3} |", w.lift, w.thrust, w.side, w.roll, w.pitch, w.yaw, r.overrun);
}

fn main() -> anyhow::Result<()> {
    let beats: usize = std::env::args().skip(1).find_map(|a| a.strip_prefix("beats=").map(|v| v.parse().expect("beats=N"))).unwrap_or(8);
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))?;
    let b = FlightBody::build(&dir, &FlightConfig::default())?;
    println!("NeuroMechFly with MuJoCo fluid forces, our wing-beat generator (not flybody).\n");
    println!("| quantity | this body | the fly (textbook) |\n| --- | --- | --- |");
    println!("| mass | {:.4e} g | ~1e-3 g |", b.mass());
    println!("| weight m g | {:.3} g mm/s^2 | ~10 g mm/s^2 (10 uN) |", b.weight());
    for (side, (m, i, com)) in ["left", "right"].iter().zip(b.wings()) {
        println!("| {side} wing mass, principal inertia about its CoM, CoM from hinge | {m:.1e} g, ({:.2e}, {:.2e}, {:.2e}) g mm^2, {com:.3} mm | ~2-3e-6 g, wing ~2.5 mm long |", i[0], i[1], i[2]);
    }
    println!("\nMean over {beats} beats after 4, body held at 47.5 deg pitch, {BEAT_HZ} Hz; forces / weight, torques / weight (mm; pitch + nose down, yaw + nose left); overrun: rad past a joint range.\n");
    let head = "| stroke | lift | thrust | side | roll | pitch | yaw | overrun |\n| --- | --- | --- | --- | --- | --- | --- | --- |";
    for (title, base) in [("tuned", Stroke::TUNED), ("flybody's template", Stroke::FLYBODY)] {
        println!("**Around the {title}**\n\n{head}");
        let run = |beat: WingBeat| mean_wrench(&b, &beat, 4, beats);
        let sym = |s: Stroke| WingBeat::symmetric(s, BEAT_HZ);
        row("nominal", &run(sym(base))?);
        for k in [0.8, 1.2] {
            row(&format!("amplitude x{k}"), &run(sym(base.scaled(k)))?);
        }
        for d in [-0.2, 0.2] {
            row(&format!("stroke offset {d:+}"), &run(sym(Stroke { offset: base.offset + d, ..base }))?);
            row(&format!("deviation offset {d:+}"), &run(sym(Stroke { dev_offset: base.dev_offset + d, ..base }))?);
            row(&format!("rotation offset {d:+}"), &run(sym(Stroke { pitch_offset: base.pitch_offset + d, ..base }))?);
        }
        for k in [0.0, 2.0] {
            row(&format!("deviation x{k}"), &run(sym(Stroke { dev_amp: base.dev_amp * k, ..base }))?);
        }
        for k in [0.95, 1.05] {
            row(&format!("frequency x{k}"), &run(WingBeat::symmetric(base, BEAT_HZ * k))?);
        }
        row("amplitude L x1.1, R x0.9", &run(WingBeat { left: base.scaled(1.1), right: base.scaled(0.9), ..sym(base) })?);
        row("stroke offset L +0.1, R -0.1", &run(WingBeat { left: Stroke { offset: base.offset + 0.1, ..base }, right: Stroke { offset: base.offset - 0.1, ..base }, ..sym(base) })?);
        println!();
    }
    let t = Instant::now();
    let r = mean_wrench(&b, &WingBeat::symmetric(Stroke::TUNED, BEAT_HZ), 0, 44)?;
    let s = t.elapsed().as_secs_f64();
    let sim_s = r.steps as f64 * b.config.timestep;
    println!("cost: {} physics steps ({sim_s:.3} s simulated) in {s:.2} s wall: {:.2} wall s per simulated s, {:.0} steps/s (one thread, body held)", r.steps, s / sim_s, r.steps as f64 / s);
    Ok(())
}
