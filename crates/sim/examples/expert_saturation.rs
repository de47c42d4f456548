//! How close the expert rides to the edge of its drive map on a command and its mirror image:
//! `cargo run -p flypipe-sim --release --example expert_saturation -- CALIBRATION_JSON v psi
//! [episodes]` (v cm/s, psi rad/s; the grid's units). For psi and -psi it walks `episodes` rest starts (seeds
//! 0..) with the tracking loop (default gains) on the calibrated map, as the rollouts do, and
//! prints the mean yaw rate reached, the episodes' ends, the mean |delta| the loop asks for,
//! and the fraction of control steps at the map's largest |delta| (saturated: the loop cannot
//! ask for a sharper turn, so a lagging heading is not corrected).
use flypipe_sim::calibrate::{drive_of, tracked_command, Calibration, TrackingGains};
use flypipe_sim::expert::{ExpertConfig, HybridTurningController};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::spawn_holding_neutral;
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{heading, wrap, Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, Physics};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    assert!(args.len() >= 3, "usage: expert_saturation CALIBRATION_JSON v psi [episodes]");
    let cal: Calibration = serde_json::from_str(&std::fs::read_to_string(&args[0]).expect("calibration.json")).expect("parse calibration.json");
    let v: f64 = args[1].parse().unwrap();
    let psi: f64 = args[2].parse().unwrap();
    let episodes: u64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(4);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/lib/python3.11/site-packages/flygym/data");
    let fly = cal.body(&dir, &FlyConfig::default(), &Physics::fast()).expect("flygym data (./flypipe setup)");
    let steps = PreprogrammedSteps::load(&dir).expect("preprogrammed steps");
    let map = cal.map();
    let dmax = *map.deltas.last().unwrap();
    let inv = map.inverse();
    let g = TrackingGains::default();
    let cfg = ExpertConfig { cpg_freq: cal.cpg_freq, ..ExpertConfig::default() };
    for psi in [psi, -psi] {
        let cmd = Command { v: v * 10.0, psi };
        let (mut n, mut sat, mut dsum, mut yaw) = (0usize, 0usize, 0.0, 0.0);
        let mut ends = Vec::new();
        for seed in 0..episodes {
            let mut rng = Rng::new(seed);
            let mut data = spawn_holding_neutral(&fly, &steps);
            for _ in 0..1000 {
                data.step();
            }
            let mut expert = HybridTurningController::new(cfg.clone(), steps.clone(), &mut rng);
            let mut env = WalkEnv::new(&fly, WalkConfig::default(), data, cmd);
            let dt = env.control_dt();
            let l = fly.layout();
            let mut prev = heading(&env.data, &fly);
            let mut turned = 0.0;
            while env.done.is_none() {
                let p = env.data.site_xpos()[l.thorax_site];
                let h = heading(&env.data, &fly);
                let (rp, rh) = env.reference.at(env.time());
                let (dx, dy) = (rp[0] - p[0], rp[1] - p[1]);
                let (ex, ey) = (dx * h.cos() + dy * h.sin(), -dx * h.sin() + dy * h.cos());
                let (tv, tp) = tracked_command(v, psi, ex, ey, wrap(rh - h), &g);
                let (m, delta, _, _) = inv.invert(tv, tp);
                n += 1;
                dsum += delta.abs();
                if delta.abs() >= dmax - 1e-9 {
                    sat += 1;
                }
                let x = expert.step(&env.data, l, drive_of(m, delta), dt);
                let act = env.normalise(&x.joints, &x.adhesion);
                env.step(&act);
                let h = heading(&env.data, &fly);
                turned += wrap(h - prev);
                prev = h;
            }
            yaw += turned / env.time();
            ends.push(format!("{:?}@{}", env.done.unwrap(), (env.time() / dt).round()));
        }
        println!(
            "command ({v:.2} cm/s, {psi:+.2} rad/s): mean yaw {:+.2} rad/s, mean |delta| {:.3} (max {dmax}), saturated {:.3} of {n} steps, ends {:?}",
            yaw / episodes as f64,
            dsum / n as f64,
            sat as f64 / n as f64,
            ends
        );
    }
}
