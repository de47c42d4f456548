//! Rollout scaling, for checking the physics bench's 2-threads-vs-1 figure against the machine:
//! `rollout_scaling THREADS EPISODES [STEPS]` rolls EPISODES expert episodes out on THREADS
//! threads, stage-sized (walking starts after the default settle and warm-up, STEPS control
//! steps each, default 500, at `Physics::fast`, drive (1, 1)), and prints wall and CPU rates.
//! Run it as one process with 2 threads and as two pinned 1-thread processes at once
//! (`taskset -c 0 ... & taskset -c 1 ...`): if the two processes together are no faster than the
//! one 2-thread process, the shortfall from 2x is the machine's, not the threading's.
//!
//! `cargo run --release -p flypipe-sim --example rollout_scaling -- 2 8`
#[path = "../benches/common/cpu_time.rs"]
mod cpu_time;

use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{Command, WalkConfig};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: Option<usize>| -> usize {
        match args.get(i) {
            Some(a) => a.parse().unwrap_or_else(|_| panic!("argument {}: `{a}` is not a count", i + 1)),
            None => default.expect("usage: rollout_scaling THREADS EPISODES [STEPS]"),
        }
    };
    let (threads, n, steps_n) = (arg(0, None), arg(1, None), arg(2, Some(500)));
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).expect("flygym data (run ./flypipe setup)");
    let steps = PreprogrammedSteps::load(&dir).expect("preprogrammed steps");
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).expect("NeuroMechFly");
    let walk = WalkConfig { episode_steps: steps_n, max_distance: f64::INFINITY, ..WalkConfig::default() };
    let ep = EpisodeConfig::default();
    let (t, c0, s0) = (Instant::now(), cpu_time::cpu_s(), cpu_time::steal_ticks());
    let recs = flypipe_sim::par::par_map(n, threads, |i| {
        let cmd = Command { v: 10.0, psi: 0.0 };
        run_episode(&fly, &steps, &walk, &ExpertConfig::default(), &ep, cmd, Drive::Fixed([1.0, 1.0]), StartKind::Walking, i as u64)
    });
    let ctrl: usize = recs.iter().map(|r| r.metrics.length).sum();
    let (wall, cpu, stolen) = (t.elapsed().as_secs_f64(), cpu_time::cpu_s() - c0, cpu_time::stolen_since(s0));
    println!(
        "threads {threads}, episodes {n}, control steps {ctrl}: wall {wall:.2} s, CPU {cpu:.2} s; {:.1} control steps/s wall, {:.1} per CPU-second; {:.1}% of the machine's CPU time stolen meanwhile",
        ctrl as f64 / wall,
        ctrl as f64 / cpu,
        100.0 * stolen
    );
}
