//! Benchmarks of issue 4 (prints figures; `cargo bench -p flypipe-sim`):
//! 1. physics steps/s on one core: a plain `mj_step` loop on the NeuroMechFly model vs the
//!    walking task driven by the expert (observation, expert, action mapping included);
//! 2. rollout throughput (expert episodes) on 2 threads vs 1.
use flypipe_sim::expert::{ExpertConfig, HybridTurningController};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::time::Instant;

/// CPU seconds used by this process so far (utime + stime from /proc/self/stat, 100 Hz ticks).
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let t = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let steps = PreprogrammedSteps::load(&dir).unwrap();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average at start: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    for (name, ph) in [("file settings", Physics::from_file()), ("Physics::fast (noslip 0)", Physics::fast())] {
        let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &ph).unwrap();
        bench(name, &fly, &steps);
    }
}

fn bench(name: &str, fly: &NeuroMechFly, steps: &PreprogrammedSteps) {
    let fly = fly;
    let l = fly.layout().clone();
    let n_ctrl = 250; // 0.5 s, 5000 physics steps
    // Warm state: walk 0.1 s first so both loops step a walking fly.
    let walk = WalkConfig { episode_steps: usize::MAX, max_distance: f64::INFINITY, ..WalkConfig::default() };
    let mut rng = Rng::new(0);
    let mut ex = HybridTurningController::new(ExpertConfig::default(), steps.clone(), &mut rng);
    let mut env = WalkEnv::new(fly, walk.clone(), fly.spawn(), Command { v: 10.0, psi: 0.0 });
    let dt = env.control_dt();
    for _ in 0..50 {
        let a = ex.step(&env.data, &l, [1.0, 1.0], dt);
        let act = env.normalise(&a.joints, &a.adhesion);
        env.step(&act);
    }
    // Best of 3 interleaved rounds (the machine is shared).
    let (mut plain_sps, mut task_sps) = (0.0f64, 0.0f64);
    for _ in 0..3 {
        // 1a. Plain loop from the task's current state, its controls held: mj_step only.
        let mut plain = flypipe_sim::Data::new(fly.model().clone());
        plain.copy_state_from_data(&env.data, mujoco_rs::prelude::MjtState::mjSTATE_INTEGRATION as u32).expect("copy state");
        let t = Instant::now();
        for _ in 0..n_ctrl * env.n_substeps {
            plain.step();
        }
        plain_sps = plain_sps.max((n_ctrl * env.n_substeps) as f64 / t.elapsed().as_secs_f64());
        // 1b. The task: expert + observation + action mapping + the same number of physics steps.
        let t = Instant::now();
        for _ in 0..n_ctrl {
            let _o = env.observe();
            let a = ex.step(&env.data, &l, [1.0, 1.0], dt);
            let act = env.normalise(&a.joints, &a.adhesion);
            env.step(&act);
        }
        task_sps = task_sps.max((n_ctrl * env.n_substeps) as f64 / t.elapsed().as_secs_f64());
    }
    println!("[{name}] physics steps/s, one core: plain mj_step loop {plain_sps:.0}; walking task + expert {task_sps:.0} ({:.1}% of plain; flygym 1.2.1 Simulation.step ~765/s per notes: {:.2}x)", 100.0 * task_sps / plain_sps, task_sps / 765.0);
    // 2. Rollout throughput.
    let w = WalkConfig { episode_steps: 100, max_distance: f64::INFINITY, ..WalkConfig::default() };
    let ep = EpisodeConfig { settle_s: 0.02, warmup_s: 0.0, action_noise: 0.0 };
    let n_eps = 4;
    let mut rate = [0.0; 2];
    for (k, threads) in [1usize, 2].iter().enumerate() {
        let t = Instant::now();
        let c0 = cpu_s();
        let recs = flypipe_sim::par::par_map(n_eps, *threads, |i| {
            run_episode(fly, steps, &w, &ExpertConfig::default(), &ep, Command { v: 10.0, psi: 0.0 }, Drive::Fixed([1.0, 1.0]), StartKind::Rest, i as u64)
        });
        let ctrl: usize = recs.iter().map(|r| r.metrics.length).sum();
        rate[k] = ctrl as f64 / t.elapsed().as_secs_f64();
        let per_cpu = ctrl as f64 / (cpu_s() - c0).max(1e-9);
        println!("[{name}] rollouts, {threads} thread(s): {n_eps} episodes, {ctrl} control steps, {:.1} control steps/s wall, {per_cpu:.1} per CPU-second", rate[k]);
    }
    println!("[{name}] rollout speed-up 2 threads vs 1: {:.2}x", rate[1] / rate[0]);
}
