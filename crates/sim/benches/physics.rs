//! Benchmarks of issue 4 (prints figures; `cargo bench -p flypipe-sim`):
//! 1. physics steps/s on one core: a plain `mj_step` loop on the NeuroMechFly model vs the
//!    walking task driven by the expert (observation, expert, action mapping included);
//! 2. rollout throughput (expert episodes) on 2 threads vs 1.
use flypipe_sim::calibrate::{drive_of, CalibPoint, DriveMap, TrackingGains};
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
    // The drive comes from the tracking loop through a drive map's inverse, as in the rollouts
    // stage. The map is a stand-in (speed 1.5 m cm/s, yaw 5 delta rad/s, on the calibrate
    // stage's default 3 x 3 grid); inverting it costs what inverting a measured one does.
    let (ms, ds) = (vec![0.4, 0.8, 1.2], vec![0.0, 0.4, 0.8]);
    let pts = ms.iter().flat_map(|&m| ds.iter().map(move |&d| CalibPoint { m, delta: d, drive: drive_of(m, d), speed_cm_s: 1.5 * m, yaw_rate_rad_s: 5.0 * d, ok: true })).collect();
    let inverse = DriveMap::new(12.0, ms, ds, pts).unwrap().inverse();
    let gains = TrackingGains::default();
    let drive = Drive::Tracking(&inverse, &gains);
    for _ in 0..50 {
        let a = ex.step(&env.data, &l, [1.0, 1.0], dt);
        let act = env.normalise(&a.joints, &a.adhesion);
        env.step(&act);
    }
    // Both loops start from one saved state and are interleaved control step by control step, so
    // a load change on the shared machine hits both alike: the task takes a step (observation,
    // expert, action mapping, physics, health checks, metrics), then the plain loop replays the
    // controls the task applied with bare `mj_step`s. Both compute the same trajectory (checked
    // below), so the difference is the task's own cost. Best of 3 rounds.
    let (mut plain_sps, mut task_sps) = (0.0f64, 0.0f64);
    let integration = mujoco_rs::prelude::MjtState::mjSTATE_INTEGRATION as u32;
    for _ in 0..3 {
        let mut plain = flypipe_sim::Data::new(fly.model().clone());
        plain.copy_state_from_data(&env.data, integration).expect("copy state");
        let (mut t_task, mut t_plain) = (0.0f64, 0.0f64);
        for _ in 0..n_ctrl {
            let t = Instant::now();
            let _o = std::hint::black_box(env.observe());
            let dr = drive.drive(&env);
            let a = ex.step(&env.data, &l, dr, dt);
            let act = env.normalise(&a.joints, &a.adhesion);
            env.step(&act);
            t_task += t.elapsed().as_secs_f64();
            let t = Instant::now();
            plain.ctrl_mut().copy_from_slice(env.data.ctrl());
            for _ in 0..env.n_substeps {
                plain.step();
            }
            t_plain += t.elapsed().as_secs_f64();
        }
        let diff = plain.qpos().iter().zip(env.data.qpos()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(diff == 0.0, "plain replay diverged from the task (max |dqpos| {diff})");
        task_sps = task_sps.max((n_ctrl * env.n_substeps) as f64 / t_task);
        plain_sps = plain_sps.max((n_ctrl * env.n_substeps) as f64 / t_plain);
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
            run_episode(fly, steps, &w, &ExpertConfig::default(), &ep, Command { v: 10.0, psi: 0.0 }, drive, StartKind::Rest, i as u64)
        });
        let ctrl: usize = recs.iter().map(|r| r.metrics.length).sum();
        rate[k] = ctrl as f64 / t.elapsed().as_secs_f64();
        let per_cpu = ctrl as f64 / (cpu_s() - c0).max(1e-9);
        println!("[{name}] rollouts, {threads} thread(s): {n_eps} episodes, {ctrl} control steps, {:.1} control steps/s wall, {per_cpu:.1} per CPU-second", rate[k]);
    }
    println!("[{name}] rollout speed-up 2 threads vs 1: {:.2}x", rate[1] / rate[0]);
}
