//! Recomputes the closed-loop report of a finished `il` instance (its kept weights, the
//! expert on the same episodes) on as many episodes as asked, and prints it per task
//! (command x start) with the goal's ratios: more episodes than the stage's report when one
//! fall in a handful decides a ratio. Nothing in the cache is written.
//!
//! ```text
//! cargo run --release -p stage-il --example report -- IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS \
//!     [episodes=8] [seed=1000] [threads=2] [num_envs=8] [bank=8,10,0] [snapshot=DIR] [json=FILE]
//!     [clock=NAME] [expert=skip]
//! ```
//!
//! The folders are the instance's and its inputs' output folders (`./flypipe show
//! 'il[model=mlp,seed=1]'` lists them). `seed` and `bank` (per command, spacing, seed) default
//! to `il.closed_loop.report.seed` and `il.closed_loop.bank`, so `episodes=2` repeats the
//! stage's own report and a larger count extends its episode list (the first episodes are the
//! same). `snapshot=DIR` runs instead the kept weights of a stopped or killed run's resume
//! snapshot (`DIR` holds `il_resume.json`, e.g. `cache/scratch/KEY/round3`); `IL_OUT` is then
//! any finished instance of the same model config (e.g. one of a single update), which
//! supplies the config and graph. `clock=NAME` replaces the dataset's `walk.clock_obs` for this
//! run (a test-time ablation: `feedback_mean` or `feedback_open_loop` on a policy trained with
//! `feedback`; the teacher's phase source must stay the same, checked). `expert=skip` runs the
//! policy alone (the expert on the same episodes is the instance's own report when `episodes`
//! and `seed` are the stage's: `scripts/experiments/closed-loop-table --expert il.json` pairs
//! them) and writes only the policy's parts.

use anyhow::{bail, Context, Result};
use flypipe_nn::checkpoint::Trained;
use flypipe_rl::report;
use flypipe_sim::calibrate::Calibration;
use flypipe_sim::world::{BankConfig, EnvSpec, World};
use std::path::{Path, PathBuf};

fn main() -> Result<()> {
    let usage = "usage: report IL_OUT ROLLOUTS CALIBRATE CONNECTOME CONTROLS [episodes=N] [seed=S] [threads=T] [num_envs=N] [bank=PER,SPACING,SEED] [snapshot=DIR] [json=FILE] [clock=NAME] [expert=skip]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dirs, opts): (Vec<&String>, Vec<&String>) = args.iter().partition(|a| !a.contains('='));
    let [il_out, rollouts, calibrate, connectome, controls] = dirs.as_slice() else { bail!("{usage}") };
    let (mut episodes, mut seed, mut threads, mut num_envs) = (8usize, 1000u64, 2usize, 8usize);
    let mut bank = BankConfig { per_command: 8, spacing: 10, seed: 0, episodes: Default::default() };
    let (mut json_out, mut snapshot): (Option<PathBuf>, Option<PathBuf>) = (None, None);
    let mut clock: Option<flypipe_sim::walk::ClockObs> = None;
    let mut with_expert = true;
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
                bank = BankConfig { per_command: *p as usize, spacing: *s as usize, seed: *sd, episodes: Default::default() };
            }
            "json" => json_out = Some(PathBuf::from(v)),
            "snapshot" => snapshot = Some(PathBuf::from(v)),
            "expert" if v == "skip" => with_expert = false,
            "clock" => clock = Some(serde_json::from_value(serde_json::Value::String(v.to_string())).with_context(bad)?),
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
    let mut spec = EnvSpec::read(Path::new(rollouts.as_str()))?;
    if let Some(c) = clock {
        if c.teacher_phase() != spec.walk.clock_obs.teacher_phase() {
            bail!("clock={}: its teacher ({:?}) is not the dataset's ({:?} under clock_obs {})", c.as_str(), c.teacher_phase(), spec.walk.clock_obs.teacher_phase(), spec.walk.clock_obs.as_str());
        }
        spec.walk.clock_obs = c;
    }
    let clock_used = spec.walk.clock_obs;
    let world = World::build(&flygym, Calibration::read(Path::new(calibrate.as_str()))?, spec, &bank, threads)?;
    let list = World::eval_list(&world.tasks, episodes, seed);
    if !with_expert {
        let n = num_envs.min(list.len()).max(1);
        let pr = flypipe_rl::closed_loop::run(flypipe_rl::closed_loop::Driver::Policy(pol.as_mut()), &mut world.env(n, threads, flypipe_sim::vec_env::AutoReset::Off)?, &list, false)?.0;
        println!("{}: {weights}; clock_obs {}; {} episodes ({episodes} per task, seed {seed}), the policy alone, {}", il_out.display(), clock_used.as_str(), list.len(), trained.data_source("the policy")?);
        for p in report::by_task(&pr) {
            println!("{:>8} {:>7.2} {:>8.2} {:>3} | surv {:>6.2} h.angle {:>8.1} s.angle {:>8.1}", p["start"].as_str().unwrap_or(""), p["cmd_speed_cm_s"].as_f64().unwrap_or(f64::NAN), p["cmd_yaw_rate_rad_s"].as_f64().unwrap_or(f64::NAN), p["episodes"], p["survival_rate"].as_f64().unwrap_or(f64::NAN), p["horizon_angle_error_deg"].as_f64().unwrap_or(f64::NAN), p["survived_angle_error_deg"].as_f64().unwrap_or(f64::NAN));
        }
        let full = serde_json::json!({
            "policy": flypipe_rl::closed_loop::summary(&pr), "policy_by_command": report::by_command(&pr), "policy_by_task": report::by_task(&pr),
            "weights": weights, "clock_obs": clock_used.as_str(), "episodes_per_task": episodes, "seed": seed,
        });
        if let Some(path) = json_out {
            std::fs::write(&path, serde_json::to_string_pretty(&full)? + "\n").with_context(|| format!("writing {}", path.display()))?;
        }
        return Ok(());
    }
    let (pr, er) = report::run(&world, pol.as_mut(), &list, num_envs, threads)?;

    println!("{}: {weights}; clock_obs {}; {} episodes ({episodes} per task, seed {seed}), {}", il_out.display(), clock_used.as_str(), list.len(), trained.data_source("the policy and the expert on the same episodes")?);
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
    full["clock_obs"] = serde_json::Value::String(clock_used.as_str().to_string());
    println!("goal: {}", full["goal"]);
    if let Some(path) = json_out {
        std::fs::write(&path, serde_json::to_string_pretty(&full)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
