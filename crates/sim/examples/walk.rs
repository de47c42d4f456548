//! Prints an expert walk's metrics: `cargo run -p flypipe-sim --release --example walk -- dL dR steps`.
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{Command, WalkConfig};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let dir = std::path::Path::new("/work/main/.venv/lib/python3.11/site-packages/flygym/data");
    let fly = NeuroMechFly::build(dir, &FlyConfig::default(), &Physics::from_file()).unwrap();
    let steps = PreprogrammedSteps::load(dir).unwrap();
    let walk = WalkConfig { episode_steps: a.get(2).copied().unwrap_or(250.0) as usize, max_distance: 1e9, ..WalkConfig::default() };
    let t = std::time::Instant::now();
    let rec = run_episode(&fly, &steps, &walk, &ExpertConfig::default(), &EpisodeConfig::default(), Command { v: 0.0, psi: 0.0 }, Drive::Fixed([a[0], a[1]]), StartKind::Rest, 1);
    println!("{:?} in {:.1}s", rec.metrics, t.elapsed().as_secs_f64());
}
