//! Cost of one `VecEnv::step` (8 envs, expert-driven walking starts, teacher on) at 1 and 2
//! threads, under `Physics::fast()` (1e-4 s) and the same at a 2e-4 s physics step:
//! `cargo run --release -p flypipe-sim --example vec_env_step -- [STEPS]` (default 100).
//!
//! The drive map is the calibrate stage's toy grid (2 x 2 drives, 60 steps each) measured at
//! 1e-4 s; the 2e-4 s run reuses it (it only steers; the timing is what is measured here).
use flypipe_sim::calibrate::{measure, DriveMap, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{EpisodeConfig, StartKind};
use flypipe_sim::start_bank::{BankConfig, BankEpisodes, StartBank};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::vec_env::{AutoReset, Task, VecEnv};
use flypipe_sim::walk::{Command, WalkConfig};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use std::sync::Arc;

fn main() {
    let n_steps: usize = std::env::args().nth(1).map(|s| s.parse().expect("STEPS")).unwrap_or(100);
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let steps = PreprogrammedSteps::load(&dir).unwrap();
    let (ex, ep, gains) = (ExpertConfig::default(), EpisodeConfig::default(), TrackingGains::default());
    let walk = WalkConfig { episode_steps: 10_000, ..WalkConfig::default() };
    let fast = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).unwrap();
    let (ms, ds) = (vec![0.6, 1.2], vec![0.0, 0.6]);
    let cells: Vec<(f64, f64)> = ms.iter().flat_map(|&m| ds.iter().map(move |&d| (m, d))).collect();
    let pts = flypipe_sim::par::par_map(cells.len(), 2, |i| measure(&fast, &steps, &walk, &ex, &ep, cells[i].0, cells[i].1, 60, i as u64));
    let inverse = DriveMap::new(12.0, ms, ds, pts).unwrap().inverse();
    let cmd = Command { v: 10.0, psi: 0.0 };
    let n_envs = 8;
    for ts in [1e-4, 2e-4] {
        let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics { timestep: ts, ..Physics::fast() }).unwrap();
        let t = std::time::Instant::now();
        let bank = Arc::new(StartBank::build(&fly, &steps, &ex, &ep, &walk, &inverse, &gains, &[cmd], &BankConfig { per_command: n_envs, spacing: 7, seed: 0, episodes: BankEpisodes::One }, 2).unwrap());
        println!("timestep {ts}: bank of {} states built in {:.2} s", bank.len(), t.elapsed().as_secs_f64());
        for threads in [1, 2] {
            let mut v = VecEnv::new(&fly, steps.clone(), ex.clone(), inverse.clone(), gains.clone(), bank.clone(), walk.clone(), n_envs, threads, true, AutoReset::Off).unwrap();
            // Seeds 0..8 pick captures spread over the gait cycle (index from the seed).
            let tasks = vec![Task::new(cmd, StartKind::Walking); n_envs];
            v.reset_all(&tasks, &(0..n_envs as u64).collect::<Vec<_>>()).unwrap();
            let t = std::time::Instant::now();
            for _ in 0..n_steps {
                let a = v.teacher_actions().unwrap();
                v.step(&a).unwrap();
            }
            let s = t.elapsed().as_secs_f64();
            let active = (0..n_envs).filter(|&i| v.active(i)).count();
            println!(
                "  {threads} thread(s): {:.2} ms per VecEnv step ({n_envs} envs, {active} still active), {:.0} env control steps/s",
                s * 1e3 / n_steps as f64,
                (n_envs * n_steps) as f64 / s
            );
        }
    }
}
