//! Stage `eval_expert`: the expert (the hybrid turning controller with its tracking loop, the
//! teacher inside the environment) in closed loop on the study's evaluation conditions
//! (`flypipe_rl::evaluation`): the reference row of every table, run once. Its parameters are
//! the evaluation's one definition: the `eval` stage reads `spec` and `bank` from its
//! `eval.json`, so every policy runs the very episodes the expert ran.
//!
//! Inputs: `calibrate` (grid scales, drive map), `rollouts` (`env.json`; `episodes.parquet`,
//! whose seeds the held-out bank must avoid: `flypipe_rl::evaluation::check_bank`).
//!
//! Outputs: `episodes.parquet` (checkpoint `expert`; the columns of `eval`'s),
//! `trajectories.parquet` (the first episode of each condition, step by step) and `eval.json`
//! (the spec, the resolved conditions, the plan, the bank and the summary per condition).

use flypipe_rl::job_setup::WorldInputs;
use flypipe_rl::closed_loop::Driver;
use flypipe_rl::evaluation::{self, EvalSpec, Row};
use flypipe_sim::world::BankConfig;
use flypipe_sim::Body;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    num_envs: usize,
    bank: BankConfig,
    spec: EvalSpec,
}

fn main() {
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let inputs = WorldInputs::read(job)?;
        let resolved = p.spec.resolve(&inputs.cal)?;
        let plan = p.spec.plan(&resolved);
        let threads = job.threads.max(1);
        let t0 = Instant::now();
        let world = inputs.build(&p.bank, threads)?;
        // Held out: no start replays a rollouts episode's, and every episode of a condition
        // starts from its own state.
        let dataset_seeds: Vec<u64> = flypipe_dataset::read_episodes(&job.input("rollouts")?.join("episodes.parquet"))?.iter().map(|e| e.seed as u64).collect();
        let bank_seeds = world.bank.source_seeds();
        evaluation::check_bank(&p.spec, &p.bank, &plan, &bank_seeds, &dataset_seeds)?;
        let (r, steps) = evaluation::run(&world, Driver::Expert, &plan, p.num_envs, threads)?;
        let s = evaluation::summarize(&plan, &r);
        eprintln!("eval_expert: survival {:.2}, angle error {:.1} deg over the horizon", s["all"].survival_rate, s["all"].angle_error_deg.mean);
        let out = job.out_dir();
        let rows: Vec<Row> = plan.iter().zip(&r).map(|(pl, res)| Row { checkpoint: "expert", planned: pl.clone(), result: res }).collect();
        evaluation::write_episodes(&out.join("episodes.parquet"), &rows)?;
        evaluation::write_trajectories(&out.join("trajectories.parquet"), &plan, &world.fly.layout().joint_names, &[("expert", &steps)])?;
        let record = json!({
            "data_source": "expert (no connectome); neuromechfly body, closed loop", "body": world.fly.name(),
            "grid": {"speed_scale": world.cal.speed_scale, "yaw_scale": world.cal.yaw_scale},
            "horizon_steps": world.spec.walk.episode_steps, "control_dt_s": world.spec.walk.control_dt,
            "conditions": resolved, "episodes_per_condition": p.spec.episodes,
            "spec": p.spec, "plan": evaluation::plan_json(&plan), "bank": p.bank, "summary": s,
            "held_out": {"bank_episode_seeds": bank_seeds, "checked_against_rollouts_episodes": dataset_seeds.len()},
        });
        flypipe_stage::write_json(&out.join("eval.json"), &record)?;
        job.write_metrics(&json!({
            "data_source": record["data_source"], "episodes": plan.len(),
            "survival": s["all"].survival_rate, "angle_error_deg": s["all"].angle_error_deg.mean,
            "wall_s": t0.elapsed().as_secs_f64(),
        }))
    })
}
