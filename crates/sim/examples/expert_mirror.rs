//! The expert on a drive or a command and on its mirror image, from rest starts (seeds 0..),
//! with the demo's physics (no no-slip pass):
//!
//! - `cargo run --release -p flypipe-sim --example expert_mirror -- corrections dL dR [steps]
//!   [episodes]`: under the constant drive (dL, dR) and (dR, dL) at 12 Hz, the mean yaw rate
//!   and, per leg (LF LM LH RF RM RH), the fraction of control steps with a non-zero net
//!   correction and the mean |correction| (the retraction and stumbling rules' hidden state
//!   times the phase gain, flygym's units);
//! - `... -- saturation CALIBRATION_JSON v psi [episodes]` (v cm/s, psi rad/s, the grid's
//!   units): on the command and its mirror with the tracking loop (default gains) on the
//!   calibrated map at its CPG frequency, as the rollouts walk it, the mean yaw rate, the mean
//!   |delta| the loop asks for and the fraction of control steps at the map's largest |delta|
//!   (saturated: the loop cannot ask for a sharper turn, so a lagging heading stays uncorrected).
//!
//! A mirror-symmetric body and controller give the same numbers with the sign of the yaw rate
//! (and the legs) swapped. Each line also lists the episodes' ends (reason and step).
use flypipe_sim::calibrate::{drive_of, Calibration, TrackingGains};
use flypipe_sim::expert::{ExpertAction, ExpertConfig, HybridTurningController};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::{spawn_holding_neutral, tracking_point};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{heading, wrap, Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

/// One rest-start episode (0.1 s settle): `drive` gives (d_L, d_R) in the current state,
/// `seen` receives every expert action. Returns (mean yaw rate rad/s, end "reason@step").
fn episode(fly: &NeuroMechFly, steps: &PreprogrammedSteps, cfg: &ExpertConfig, walk: &WalkConfig, cmd: Command, seed: u64, drive: &mut dyn FnMut(&WalkEnv) -> [f64; 2], seen: &mut dyn FnMut(&ExpertAction)) -> (f64, String) {
    let mut rng = Rng::new(seed);
    let mut data = spawn_holding_neutral(fly, steps);
    for _ in 0..1000 {
        data.step();
    }
    let mut expert = HybridTurningController::new(cfg.clone(), steps.clone(), &mut rng);
    let mut env = WalkEnv::new(fly, walk.clone(), data, cmd);
    let dt = env.control_dt();
    let mut prev = heading(&env.data, fly);
    let mut turned = 0.0;
    while env.done.is_none() {
        let d = drive(&env);
        let x = expert.step(&env.data, fly.layout(), d, d, dt);
        seen(&x);
        let act = env.normalise(&x.joints, &x.adhesion);
        env.step(&act);
        let h = heading(&env.data, fly);
        turned += wrap(h - prev);
        prev = h;
    }
    (turned / env.time(), format!("{:?}@{}", env.done.unwrap(), (env.time() / dt).round()))
}

fn num(a: &[String], i: usize, default: f64) -> f64 {
    a.get(i).map(|s| s.parse().expect("a number")).unwrap_or(default)
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: expert_mirror corrections dL dR [steps] [episodes] | saturation CALIBRATION_JSON v psi [episodes]";
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../.venv/lib/python3.11/site-packages/flygym/data");
    let steps = PreprogrammedSteps::load(&dir).expect("preprogrammed steps (./flypipe setup)");
    match a.first().map(String::as_str) {
        Some("corrections") if a.len() >= 3 => {
            let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).expect("flygym data");
            let walk = WalkConfig { episode_steps: num(&a, 3, 500.0) as usize, max_distance: 1e9, ..WalkConfig::default() };
            let episodes = num(&a, 4, 4.0) as u64;
            let (l, r) = (num(&a, 1, 0.0), num(&a, 2, 0.0));
            for d in [[l, r], [r, l]] {
                let (mut active, mut sum, mut n, mut yaw, mut ends) = ([0usize; 6], [0.0f64; 6], 0usize, 0.0, vec![]);
                for seed in 0..episodes {
                    let mut seen = |x: &ExpertAction| {
                        for i in 0..6 {
                            active[i] += (x.corrections[i] != 0.0) as usize;
                            sum[i] += x.corrections[i].abs();
                        }
                        n += 1;
                    };
                    let (y, end) = episode(&fly, &steps, &ExpertConfig::default(), &walk, Command { v: 0.0, psi: 0.0 }, seed, &mut |_| d, &mut seen);
                    yaw += y;
                    ends.push(end);
                }
                println!("drive ({:.2}, {:.2}): mean yaw rate {:+.2} rad/s over {episodes} episodes, ends {ends:?}", d[0], d[1], yaw / episodes as f64);
                println!("  leg            LF     LM     LH     RF     RM     RH");
                println!("  active  {}", active.iter().map(|&k| format!("{:6.3}", k as f64 / n as f64)).collect::<Vec<_>>().join(" "));
                println!("  mean|c| {}", sum.iter().map(|&s| format!("{:6.2}", s / n as f64)).collect::<Vec<_>>().join(" "));
            }
        }
        Some("saturation") if a.len() >= 4 => {
            let cal: Calibration = serde_json::from_str(&std::fs::read_to_string(&a[1]).expect("calibration.json")).expect("parse calibration.json");
            let fly = cal.body(&dir, &FlyConfig::default(), &Physics::fast()).expect("flygym data");
            let (v, psi, episodes) = (num(&a, 2, 0.0), num(&a, 3, 0.0), num(&a, 4, 4.0) as u64);
            let map = cal.map();
            let dmax = *map.deltas.last().unwrap();
            let inv = map.inverse();
            let g = TrackingGains::default();
            let cfg = ExpertConfig { cpg_freq: cal.cpg_freq, ..ExpertConfig::default() };
            for psi in [psi, -psi] {
                let (mut n, mut sat, mut dsum, mut yaw, mut ends) = (0usize, 0usize, 0.0, 0.0, vec![]);
                for seed in 0..episodes {
                    // The rollouts' tracking drive (Drive::Tracking), with its delta kept.
                    let mut drive = |env: &WalkEnv| {
                        let (m, delta) = tracking_point(&inv, &g, env);
                        n += 1;
                        dsum += delta.abs();
                        sat += (delta.abs() >= dmax - 1e-9) as usize;
                        drive_of(m, delta)
                    };
                    let (y, end) = episode(&fly, &steps, &cfg, &WalkConfig::default(), Command { v: v * 10.0, psi }, seed, &mut drive, &mut |_| {});
                    yaw += y;
                    ends.push(end);
                }
                println!(
                    "command ({v:.2} cm/s, {psi:+.2} rad/s): mean yaw {:+.2} rad/s, mean |delta| {:.3} (max {dmax}), saturated {:.3} of {n} steps, ends {ends:?}",
                    yaw / episodes as f64,
                    dsum / n as f64,
                    sat as f64 / n as f64
                );
            }
        }
        _ => panic!("{usage}"),
    }
}
