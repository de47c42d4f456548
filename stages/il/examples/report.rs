//! Recomputes the closed-loop report of a finished `il` instance (its kept weights, the
//! expert on the same episodes) on as many episodes as asked, and prints it per task
//! (command x start) with the goal's ratios: more episodes than the stage's report when one
//! fall in a handful decides a ratio. Nothing in the cache is written.
//!
//! ```text
//! cargo run --release -p stage-il --example report -- IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS \
//!     [episodes=8] [seed=1000] [threads=2] [num_envs=8] [bank=8,10,0] [snapshot=DIR] [json=FILE]
//! ```
//!
//! The folders are the instance's and its inputs' output folders (`./flypipe show
//! 'il[model=mlp,seed=1]'` lists them). `seed` and `bank` (per command, spacing, seed) default
//! to `il.closed_loop.report.seed` and `il.closed_loop.bank`, so `episodes=2` repeats the
//! stage's own report and a larger count extends its episode list (the first episodes are the
//! same). `snapshot=DIR` runs instead the kept weights of a stopped or killed run's resume
//! snapshot (`DIR` holds `il_resume.json`, e.g. `cache/scratch/KEY/round3`); `IL_OUT` is then
//! any finished instance of the same model config (e.g. one of a single update), which
//! supplies the config and graph.

use anyhow::{bail, Context, Result};
use flypipe_nn::checkpoint::Trained;
use flypipe_rl::report;
use flypipe_sim::calibrate::Calibration;
use flypipe_sim::world::{BankConfig, EnvSpec, World};
use std::path::{Path, PathBuf};

fn main() -> Result<()> {
    let usage = "usage: report IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [episodes=N] [seed=S] [threads=T] [num_envs=N] [bank=PER,SPACING,SEED] [snapshot=DIR] [json=FILE]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dirs, opts): (Vec<&String>, Vec<&String>) = args.iter().partition(|a| !a.contains('='));
    let [il_out, rollouts, calibrate, connectome, controls] = dirs.as_slice() else { bail!("{usage}") };
    let (mut episodes, mut seed, mut threads, mut num_envs) = (8usize, 1000u64, 2usize, 8usize);
    let mut bank = BankConfig { per_command: 8, spacing: 10, seed: 0 };
    let (mut json_out, mut snapshot): (Option<PathBuf>, Option<PathBuf>) = (None, None);
    for o in opts {
        let (k, v) = o.split_once('=').expect("partitioned on '='");
        let bad = || format!("{o}: not a valid value for `{k}` ({usage})");
        match k {
            "episodes" => episodes = v.parse().with_context(bad)?,
            "seed" => seed = v.parse().with_context(bad)?,
            "threads" => threads = v.parse().with_context(bad)?,
            "num_envs" => num_envs = v.parse().with_context(bad)?,
            "bank" => {
                let n: Vec<u64> = v.split(',').map(|x| x.parse()).collect::<Result<_, _>>().with_context(bad)?;
                let [p, s, sd] = n.as_slice() else { bail!(bad()) };
                bank = BankConfig { per_command: *p as usize, spacing: *s as usize, seed: *sd };
            }
            "json" => json_out = Some(PathBuf::from(v)),
            "snapshot" => snapshot = Some(PathBuf::from(v)),
            _ => bail!("unknown option `{k}` ({usage})"),
        }
    }
    tch::set_num_threads(1);
    let il_out = Path::new(il_out.as_str());
    let trained = Trained::open(il_out, "policy", Path::new(connectome.as_str()), Path::new(controls.as_str()))?;
    let mut pol = trained.load(il_out, "policy")?;
    let weights = match &snapshot {
        Some(dir) => format!("{} in {}", flypipe_nn::il::resume::restore_kept(dir, pol.as_mut())?, dir.display()),
        None => "the instance's kept weights".to_string(),
    };
    let project = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let flygym = flypipe_sim::flygym_data_dir(&project)?;
    let world = World::build(&flygym, Calibration::read(Path::new(calibrate.as_str()))?, EnvSpec::read(Path::new(rollouts.as_str()))?, &bank, threads)?;
    let list = World::eval_list(&world.tasks, episodes, seed);
    let (pr, er) = report::run(&world, pol.as_mut(), &list, num_envs, threads)?;

    println!("{}: {weights}; {} episodes ({episodes} per task, seed {seed}), {}", il_out.display(), list.len(), trained.data_source("the policy and the expert on the same episodes")?);
    println!("{:>8} {:>7} {:>8} {:>3} | {:>6} {:>8} {:>8} | {:>6} {:>8} {:>8} | {:>6}", "start", "v cm/s", "psi", "n", "surv", "h.angle", "s.angle", "E surv", "E h.ang", "E s.ang", "ratio");
    for (p, e) in report::by_task(&pr).iter().zip(report::by_task(&er)) {
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:>8} {:>7.2} {:>8.2} {:>3} | {:>6.2} {:>8.1} {:>8.1} | {:>6.2} {:>8.1} {:>8.1} | {:>6.2}",
            p["start"].as_str().unwrap_or(""), f(p, "cmd_speed_cm_s"), f(p, "cmd_yaw_rate_rad_s"), p["episodes"],
            f(p, "survival_rate"), f(p, "horizon_angle_error_deg"), f(p, "survived_angle_error_deg"),
            f(&e, "survival_rate"), f(&e, "horizon_angle_error_deg"), f(&e, "survived_angle_error_deg"),
            f(p, "horizon_angle_error_deg") / f(&e, "horizon_angle_error_deg"),
        );
    }
    let mut full = report::report_json(&pr, &er);
    full["weights"] = serde_json::Value::String(weights);
    println!("goal: {}", full["goal"]);
    if let Some(path) = json_out {
        std::fs::write(&path, serde_json::to_string_pretty(&full)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
