//! Flight, stage 1: the flight body's mass and wings next to the fly's, then the mean wrench
//! over a wing beat (body held in place) at the tuned and at flybody's stroke, and its response
//! to each modulation, and the cost per simulated second. Prints Markdown tables.
//!
//! `cargo run --release -p flypipe-sim --example flight_forces [beats=8] [svg=PATH]`: with
//! `svg=`, also a plot of lift, thrust and pitch torque against each modulation around the
//! tuned stroke (`docs/findings/flight-modulations.svg`).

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
    if let Some(path) = std::env::args().skip(1).find_map(|a| a.strip_prefix("svg=").map(str::to_string)) {
        std::fs::write(&path, sweep_svg(&b, beats)?)?;
        println!("wrote {path}");
    }
    let t = Instant::now();
    let r = mean_wrench(&b, &WingBeat::symmetric(Stroke::TUNED, BEAT_HZ), 0, 44)?;
    let s = t.elapsed().as_secs_f64();
    let sim_s = r.steps as f64 * b.config.timestep;
    println!("cost: {} physics steps ({sim_s:.3} s simulated) in {s:.2} s wall: {:.2} wall s per simulated s, {:.0} steps/s (one thread, body held)", r.steps, s / sim_s, r.steps as f64 / s);
    Ok(())
}

/// Lift, thrust (/ weight) and pitch torque (/ weight, mm) against each modulation around the
/// tuned stroke, four panels, as a self-contained SVG (text in the viewer's sans-serif).
fn sweep_svg(b: &FlightBody, beats: usize) -> anyhow::Result<String> {
    let base = Stroke::TUNED;
    let ks: Vec<f64> = (0..9).map(|i| -1.0 + 0.25 * i as f64).collect();
    type Make = Box<dyn Fn(f64) -> WingBeat>;
    let panels: Vec<(&str, Vec<f64>, Make)> = vec![
        ("stroke amplitude (x)", ks.iter().map(|k| 1.0 + 0.2 * k).collect(), Box::new(move |x| WingBeat::symmetric(base.scaled(x), BEAT_HZ))),
        ("stroke offset (rad)", ks.iter().map(|k| 0.3 * k).collect(), Box::new(move |x| WingBeat::symmetric(Stroke { offset: base.offset + x, ..base }, BEAT_HZ))),
        ("rotation offset (rad)", ks.iter().map(|k| 0.3 * k).collect(), Box::new(move |x| WingBeat::symmetric(Stroke { pitch_offset: base.pitch_offset + x, ..base }, BEAT_HZ))),
        ("beat frequency (x)", ks.iter().map(|k| 1.0 + 0.05 * k).collect(), Box::new(move |x| WingBeat::symmetric(base, BEAT_HZ * x))),
    ];
    let (w, h, m) = (300.0, 240.0, 40.0);
    let (y0, y1) = (-0.6, 1.5);
    let mut svg = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n", w * 4.0, h + 70.0);
    svg += "<text x=\"10\" y=\"16\" font-size=\"13\">NeuroMechFly with MuJoCo fluid forces, our wing-beat generator (not flybody): the held mean wrench around the tuned stroke</text>\n";
    let colours = [("lift / W", "#1f77b4"), ("thrust / W", "#ff7f0e"), ("pitch torque / W (mm, + nose down)", "#2ca02c")];
    for (pi, (title, xs, make)) in panels.iter().enumerate() {
        let ox = pi as f64 * w;
        let (x0, x1) = (xs[0], xs[xs.len() - 1]);
        let px = |x: f64| ox + m + (x - x0) / (x1 - x0) * (w - 1.5 * m);
        let py = |y: f64| 30.0 + (y1 - y) / (y1 - y0) * (h - m);
        svg += &format!("<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"#888\"/>\n", px(x0), py(y1), px(x1) - px(x0), py(y0) - py(y1));
        for y in [-0.5, 0.0, 0.5, 1.0, 1.5] {
            svg += &format!("<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{y}</text>\n", px(x0), py(y), px(x1), py(y), px(x0) - 4.0, py(y) + 4.0);
        }
        for &x in [x0, xs[xs.len() / 2], x1].iter() {
            svg += &format!("<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{x:.2}</text>\n", px(x), py(y0) + 14.0);
        }
        svg += &format!("<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{title}</text>\n", (px(x0) + px(x1)) / 2.0, py(y0) + 30.0);
        let runs: Vec<_> = xs.iter().map(|&x| mean_wrench(b, &make(x), 4, beats)).collect::<anyhow::Result<_>>()?;
        for (ci, (_, colour)) in colours.iter().enumerate() {
            let pts: Vec<String> = xs.iter().zip(&runs).map(|(&x, r)| {
                let v = [r.wrench.lift, r.wrench.thrust, r.wrench.pitch][ci];
                format!("{:.1},{:.1}", px(x), py(v.clamp(y0, y1)))
            }).collect();
            svg += &format!("<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.8\" points=\"{}\"/>\n", pts.join(" "));
        }
    }
    for (i, (name, colour)) in colours.iter().enumerate() {
        let x = 60.0 + i as f64 * 220.0;
        svg += &format!("<line x1=\"{x}\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" stroke=\"{colour}\" stroke-width=\"2\"/><text x=\"{2}\" y=\"{3}\">{name}</text>\n", h + 55.0, x + 24.0, x + 30.0, h + 59.0);
    }
    svg += "</svg>\n";
    Ok(svg)
}
