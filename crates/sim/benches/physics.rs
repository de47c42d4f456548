//! Benchmarks of issue 4 (prints figures; `cargo bench -p flypipe-sim`):
//! 1. physics steps/s on one core: a plain `mj_step` loop on the NeuroMechFly model vs the
//!    walking task driven by the expert (observation, expert, action mapping included);
//!    and, when `FLYPIPE_FLYGYM_PYTHON` names a Python with flygym 1.2.1, flygym's own step rate
//!    measured in the same run (`benches/flygym_step.py`);
//! 2. rollout throughput (expert episodes) on 2 threads vs 1, next to bare `mj_step` loops on 2
//!    threads vs 1 (what the machine gives), with the work done per CPU-second and the share of
//!    CPU time the hypervisor stole in each round.
use flypipe_sim::calibrate::{drive_of, CalibPoint, DriveMap, TrackingGains};
use flypipe_sim::expert::{ExpertConfig, HybridTurningController};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::time::Instant;

#[path = "common/cpu_time.rs"]
mod cpu_time;
use cpu_time::{cpu_s, steal_ticks, stolen_since};

/// flygym 1.2.1's own step rates (standing, walking) from `benches/flygym_step.py`, run by the
/// Python named in `FLYPIPE_FLYGYM_PYTHON` (a throwaway venv with `flygym==1.2.1` installed with
/// its dependencies); measured once per bench run, at its first use; `None` when unset or when
/// it fails (the failure is printed).
fn flygym_rate() -> Option<(f64, f64)> {
    static RATE: std::sync::OnceLock<Option<(f64, f64)>> = std::sync::OnceLock::new();
    *RATE.get_or_init(measure_flygym)
}

fn measure_flygym() -> Option<(f64, f64)> {
    let py = std::env::var_os("FLYPIPE_FLYGYM_PYTHON")?;
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/flygym_step.py");
    let out = std::process::Command::new(py).arg(&script).arg("5000").env("MUJOCO_GL", "egl").current_dir(std::env::temp_dir()).output();
    let parsed = out.as_ref().ok().and_then(|o| {
        let line = String::from_utf8_lossy(&o.stdout).lines().last()?.to_string();
        let v: serde_json::Value = serde_json::from_str(&line).ok()?;
        Some((v["standing"].as_f64()?, v["walking"].as_f64()?))
    });
    if parsed.is_none() {
        match out {
            Ok(o) => eprintln!("flygym bench failed: {}", String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")),
            Err(e) => eprintln!("flygym bench could not start: {e}"),
        }
    }
    parsed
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
    let pts = ms.iter().flat_map(|&m| ds.iter().map(move |&d| CalibPoint { m, delta: d, drive: drive_of(m, d), speed_cm_s: 1.5 * m, yaw_rate_rad_s: 5.0 * d, ok: true, repeats: 1, speed_sd_cm_s: 0.0, yaw_rate_sd_rad_s: 0.0 })).collect();
    let inverse = DriveMap::new(12.0, ms, ds, pts).unwrap().inverse();
    let gains = TrackingGains::default();
    let drive = Drive::Tracking(&inverse, &gains);
    for _ in 0..50 {
        let a = ex.step(&env.data, &l, [1.0, 1.0], [1.0, 1.0], dt);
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
            let a = drive.step_expert(&mut ex, &env);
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
    println!("[{name}] physics steps/s, one core: plain mj_step loop {plain_sps:.0}; walking task + expert {task_sps:.0} ({:.1}% of plain)", 100.0 * task_sps / plain_sps);
    match flygym_rate() {
        Some((standing, walking)) => println!(
            "[{name}] flygym 1.2.1 on this machine in this run (its own stack, mujoco 3.2.7, its default physics = the file settings): HybridTurningController.step walking {walking:.0}/s, Simulation.step standing {standing:.0}/s; flypipe's task + expert is {:.2}x its walking rate ({:.2}x the notes' ~765/s)",
            task_sps / walking, task_sps / 765.0
        ),
        None => println!("[{name}] flygym not measured (set FLYPIPE_FLYGYM_PYTHON); against the notes' ~765/s: {:.2}x", task_sps / 765.0),
    }
    // 2. Rollout throughput, 1 thread against 2. Rounds alternate 1, 2, 1, 2, ... so a load
    // change on the shared machine hits both alike; each round's 2-thread rate is compared with
    // the mean of the 1-thread rounds around it, and the median ratio is reported. Next to it:
    // the work done per CPU-second (what the threading itself costs), the share of the machine's
    // CPU time the hypervisor stole (what the shared host took away: a 2-thread round that loses
    // a quarter of the machine cannot reach 1.8x), and the same comparison for bare `mj_step`
    // loops, one `Data` per thread (what the machine gives two independent MuJoCo loops).
    let w = WalkConfig { episode_steps: 100, max_distance: f64::INFINITY, ..WalkConfig::default() };
    let ep = EpisodeConfig { settle_s: 0.02, warmup_s: 0.0, action_noise: 0.0 };
    let n_eps = 6;
    let rounds = 5;
    let rollouts = |threads: usize| {
        let t = Instant::now();
        let (c0, s0) = (cpu_s(), steal_ticks());
        let recs = flypipe_sim::par::par_map(n_eps, threads, |i| {
            run_episode(fly, steps, &w, &ExpertConfig::default(), &ep, Command { v: 10.0, psi: 0.0 }, drive, StartKind::Rest, i as u64)
        });
        let ctrl: usize = recs.iter().map(|r| r.metrics.length).sum();
        let wall = t.elapsed().as_secs_f64();
        (ctrl as f64 / wall, ctrl as f64 / (cpu_s() - c0).max(1e-9), stolen_since(s0))
    };
    let ceiling = |threads: usize| {
        let n_phys = 1500;
        let t = Instant::now();
        let (c0, s0) = (cpu_s(), steal_ticks());
        flypipe_sim::par::par_map(2 * threads, threads, |_| {
            let mut d = flypipe_sim::Data::new(fly.model().clone());
            d.copy_state_from_data(&env.data, integration).expect("copy state");
            for _ in 0..n_phys {
                d.step();
            }
        });
        let n = (2 * threads * n_phys) as f64;
        (n / t.elapsed().as_secs_f64(), n / (cpu_s() - c0).max(1e-9), stolen_since(s0))
    };
    type Measure<'a> = &'a dyn Fn(usize) -> (f64, f64, f64);
    for (what, unit, f) in [("bare mj_step loops", "physics steps/s", &ceiling as Measure), ("expert rollouts", "control steps/s", &rollouts as Measure)] {
        let mut one = vec![f(1)];
        let (mut two, mut ratios) = (Vec::new(), Vec::new());
        for r in 0..rounds {
            two.push(f(2));
            one.push(f(1));
            ratios.push(two[r].0 / (0.5 * (one[r].0 + one[r + 1].0)));
        }
        let mut sorted = ratios.clone();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let wall = |x: &[(f64, f64, f64)]| x.iter().map(|v| format!("{:.1}", v.0)).collect::<Vec<_>>().join(", ");
        let per_cpu = |x: &[(f64, f64, f64)]| x.iter().map(|v| v.1).sum::<f64>() / x.len() as f64;
        let steal = |x: &[(f64, f64, f64)]| x.iter().map(|v| format!("{:.0}%", 100.0 * v.2)).collect::<Vec<_>>().join(", ");
        println!(
            "[{name}] {what}, {unit} wall: 1 thread {}; 2 threads {}; per CPU-second (mean) 1 thread {:.1}, 2 threads {:.1} ({:.1}%); share of the machine's CPU time stolen by the hypervisor: 1-thread rounds {}, 2-thread rounds {}; speed-up 2 vs 1 by round {} (median {:.2}x)",
            wall(&one), wall(&two), per_cpu(&one), per_cpu(&two), 100.0 * per_cpu(&two) / per_cpu(&one), steal(&one), steal(&two),
            ratios.iter().map(|r| format!("{r:.2}x")).collect::<Vec<_>>().join(", "), sorted[sorted.len() / 2]
        );
    }
}
