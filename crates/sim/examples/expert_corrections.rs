//! How much of the expert's action is its hidden correction state, per leg, under a drive and
//! its mirror image: `cargo run -p flypipe-sim --release --example expert_corrections -- dL dR
//! [steps] [episodes]`. For each side of the mirror pair (dL, dR) and (dR, dL) it walks
//! `episodes` rest starts (the same seeds) under the constant drive with the demo's physics
//! (no no-slip pass) and prints the yaw rate and, per leg (LF LM LH RF RM RH), the fraction of
//! control steps with a non-zero net correction and the mean |correction| (the retraction and
//! stumbling rules' state times the phase gain, flygym's units). A mirror-symmetric controller
//! on a mirror-symmetric body gives the same rows with the legs swapped.
use flypipe_sim::expert::{ExpertConfig, HybridTurningController};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::spawn_holding_neutral;
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{heading, wrap, Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};

fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().expect("numbers: dL dR [steps] [episodes]")).collect();
    assert!(a.len() >= 2, "usage: expert_corrections dL dR [steps] [episodes]");
    let steps_n = a.get(2).copied().unwrap_or(500.0) as usize;
    let episodes = a.get(3).copied().unwrap_or(4.0) as u64;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/lib/python3.11/site-packages/flygym/data");
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).expect("flygym data (./flypipe setup)");
    let steps = PreprogrammedSteps::load(&dir).expect("preprogrammed steps");
    let walk = WalkConfig { episode_steps: steps_n, max_distance: 1e9, ..WalkConfig::default() };
    for drive in [[a[0], a[1]], [a[1], a[0]]] {
        let mut active = [0usize; 6];
        let mut sum = [0.0f64; 6];
        let mut n = 0usize;
        let mut yaw = 0.0;
        let mut ends = Vec::new();
        for seed in 0..episodes {
            let mut rng = Rng::new(seed);
            let mut data = spawn_holding_neutral(&fly, &steps);
            for _ in 0..1000 {
                data.step();
            }
            let mut expert = HybridTurningController::new(ExpertConfig::default(), steps.clone(), &mut rng);
            let mut env = WalkEnv::new(&fly, walk.clone(), data, Command { v: 0.0, psi: 0.0 });
            let dt = env.control_dt();
            let mut prev = heading(&env.data, &fly);
            let mut turned = 0.0;
            let l = fly.layout();
            while env.done.is_none() {
                let x = expert.step(&env.data, l, drive, dt);
                for i in 0..6 {
                    if x.corrections[i] != 0.0 {
                        active[i] += 1;
                    }
                    sum[i] += x.corrections[i].abs();
                }
                n += 1;
                let act = env.normalise(&x.joints, &x.adhesion);
                env.step(&act);
                let h = heading(&env.data, &fly);
                turned += wrap(h - prev);
                prev = h;
            }
            yaw += turned / env.time();
            ends.push(format!("{:?}", env.done));
        }
        println!("drive ({:.2}, {:.2}): mean yaw rate {:+.2} rad/s over {episodes} episodes, ends {:?}", drive[0], drive[1], yaw / episodes as f64, ends);
        println!("  leg            LF     LM     LH     RF     RM     RH");
        println!("  active  {}", active.iter().map(|&k| format!("{:6.3}", k as f64 / n as f64)).collect::<Vec<_>>().join(" "));
        println!("  mean|c| {}", sum.iter().map(|&s| format!("{:6.2}", s / n as f64)).collect::<Vec<_>>().join(" "));
    }
}
