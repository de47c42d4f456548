//! Flight: the free body from the flight pose at rest, the tuned stroke open loop, its drift
//! every 10 ms (mean over the beat ending then is not taken: instantaneous), for flybody's and
//! NeuroMechFly's wing mass.
//!
//! `cargo run --release -p flypipe-sim --example flight_free`

use flypipe_sim::flight::body::{FlightBody, FlightConfig};
use flypipe_sim::flight::free::FreeFlight;
use flypipe_sim::flight::wingbeat::{Stroke, WingBeat, BEAT_HZ};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))?;
    for (wing_mass, held) in [(8e-6, 0), (8e-6, 4), (2.5e-6, 4)] {
        let b = FlightBody::build(&dir, &FlightConfig { wing_mass, ..FlightConfig::default() })?;
        let mut f = FreeFlight::new(&b, WingBeat::symmetric(Stroke::TUNED, BEAT_HZ));
        f.hold(held * 92)?;
        let s0 = f.state();
        println!("\nwing mass {wing_mass:e} g, open loop, tuned stroke, released after {held} held beats\n\n| t (ms) | dz (mm) | dx (mm) | pitch down (deg) | roll (deg) | heading (deg) |\n| --- | --- | --- | --- | --- | --- |");
        for _ in 1..=10 {
            f.step(200)?;
            let s = f.state();
            println!("| {:.0} | {:+.2} | {:+.2} | {:+.1} | {:+.1} | {:+.1} |", s.t * 1e3, s.com[2] - s0.com[2], s.com[0] - s0.com[0], s.pitch_down.to_degrees(), s.roll.to_degrees(), s.heading.to_degrees());
        }
    }
    Ok(())
}
