//! The expert as the reference row of the `ppo` stage's closed-loop check: the same tasks
//! (calibrated grid, mirrored turns, rest and walking starts), the same episode seeds
//! (`eval.seed` 1000) and the same start bank as `eval_before.json` / `eval_after.json` of the
//! demo profile, driven by the expert (`closed_loop::Driver::Expert`).
//!
//! `cargo run --release -p flypipe-rl --example expert_closed_loop -- CALIBRATE_OUT_DIR`
//! (the `calibrate` instance's `out/` folder: `./flypipe show calibrate`).

use flypipe_rl::closed_loop::{self, Driver};
use flypipe_sim::calibrate::{Calibration, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{EpisodeConfig, StartKind};
use flypipe_sim::start_bank::{BankConfig, BankEpisodes, StartBank};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::vec_env::{AutoReset, Task, VecEnv};
use flypipe_sim::walk::{Command, WalkConfig};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use std::sync::Arc;

fn main() -> anyhow::Result<()> {
    let cal_dir = std::env::args().nth(1).expect("usage: expert_closed_loop CALIBRATE_OUT_DIR");
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root)?;
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast())?;
    let steps = PreprogrammedSteps::load(&dir)?;
    let cal = Calibration::read(std::path::Path::new(&cal_dir))?;
    let inverse = cal.map().inverse();
    let expert = ExpertConfig { cpg_freq: cal.cpg_freq, ..ExpertConfig::default() };
    let (walk, ep, gains) = (WalkConfig::default(), EpisodeConfig::default(), TrackingGains::default());
    // pipeline.yaml ppo (demo): the grid with mirrored turns, starts rest and walking.
    let mut cmds: Vec<Command> = cal.grid.iter().map(|c| Command { v: c[0] * 10.0, psi: c[1] }).collect();
    cmds.extend(cal.grid.iter().filter(|c| c[1] != 0.0).map(|c| Command { v: c[0] * 10.0, psi: -c[1] }));
    let tasks: Vec<Task> = cmds.iter().flat_map(|&cmd| [StartKind::Rest, StartKind::Walking].map(|start| Task::new(cmd, start))).collect();
    let bank = Arc::new(StartBank::build(&fly, &steps, &expert, &ep, &walk, &inverse, &gains, &cmds, &BankConfig { per_command: 8, spacing: 10, seed: 0, episodes: BankEpisodes::One }, 2)?);
    let episodes: Vec<(Task, u64)> = tasks.iter().enumerate().map(|(i, t)| (t.clone(), 1000u64.wrapping_mul(1_000_003).wrapping_add(i as u64))).collect();
    let mut env = VecEnv::new(&fly, steps.clone(), expert.clone(), inverse.clone(), gains.clone(), bank, walk.clone(), 8, 2, true, AutoReset::Off)?;
    let (results, _) = closed_loop::run(Driver::Expert, &mut env, &episodes, false)?;
    for r in &results {
        println!(
            "v {:5.1} mm/s psi {:6.2} {:7}: return {:6.1}, length {:3}, {}, angle error {:5.1} deg over the steps survived, {:5.1} deg over the horizon, speed {:.2} cm/s",
            r.task.cmd.v, r.task.cmd.psi, r.task.start.as_str(), r.ret, r.metrics.length, r.metrics.end_reason, r.metrics.angle_error_deg, r.horizon_angle_error_deg, r.metrics.forward_speed_cm_s
        );
    }
    println!("expert: {}", closed_loop::summary(&results));
    Ok(())
}
