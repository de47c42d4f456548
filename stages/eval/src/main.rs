//! Stage `eval`: one trained model and seed (the `il` and `ppo` instances with the same `model`
//! and `seed`), each checkpoint in closed loop on the study's evaluation conditions
//! (`flypipe_rl::evaluation`: the paper's Table 1 commands, the turning demonstration, gait
//! initiation from rest and the composite command schedule, scaled onto this body's grid), the
//! policy's deterministic mean action.
//!
//! Inputs: `il` and `ppo` (`policy.safetensors` + `policy.json` each), `connectome` and
//! `controls` (the graph a FlyGM variant runs on), `calibrate` (grid scales, action interface,
//! drive map), `rollouts` (`env.json`: the task set-up the policy was trained under) and
//! `eval_expert` (the evaluation's definition, conditions, start bank and episode list, and the
//! expert's reference row on those very episodes).
//!
//! Outputs: `episodes.parquet` (one row per checkpoint and episode: survival, the horizon
//! metrics, the survived-steps metrics; `flypipe_rl::evaluation::write_episodes`),
//! `trajectories.parquet` (the first episode of each condition and checkpoint, step by step:
//! thorax and reference, joint angles, commands, MuJoCo's qpos) and
//! `eval.json` (the resolved conditions, and per checkpoint and condition the mean and std over
//! episodes, with the expert's beside them), and for the models `states.models` lists,
//! `neuron_states.safetensors` + `neuron_states.json` (the neurons' states over the first episode of
//! `states.condition` after IL + PPO; `flypipe_rl::neuron_states`).

use anyhow::{ensure, Context};
use flypipe_nn::device::DeviceSpec;
use flypipe_rl::job_setup::{self, WorldInputs};
use flypipe_rl::evaluation::{self, EvalSpec, Row};
use flypipe_rl::neuron_states;
use flypipe_sim::world::BankConfig;
use flypipe_sim::Body;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    torch_threads: usize,
    /// Where the policies compute: `cpu`, `cuda` or `cuda:N` (flypipe_nn::device); physics
    /// stays on CPU threads.
    device: DeviceSpec,
    num_envs: usize,
    states: StatesParams,
}

/// Which instances record their neurons' states, over which condition's first episode.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StatesParams {
    models: Vec<String>,
    condition: String,
    max_steps: usize,
}



use flypipe_stage::{read_json, write_json};

fn main() {
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let (name, seed) = job_setup::model_and_seed(job)?;
        let device = flypipe_nn::device::init_torch("eval", p.torch_threads, p.device)?;

        let (il_dir, trained) = job_setup::trained_il(job)?;
        let il_dir = il_dir.as_path();
        let cfg = trained.config.clone();
        let data_source = trained.data_source("neuromechfly body, closed loop")?;

        let inputs = WorldInputs::read(job)?;
        // The evaluation's definition and the expert's reference row: eval_expert's.
        let expert_dir = job.input("eval_expert")?;
        let expert_path = expert_dir.join("eval.json");
        let expert = read_json(&expert_path)?;
        let spec: EvalSpec = serde_json::from_value(expert["spec"].clone()).with_context(|| format!("{}: field spec", expert_path.display()))?;
        let bank: BankConfig = serde_json::from_value(expert["bank"].clone()).with_context(|| format!("{}: field bank", expert_path.display()))?;
        let resolved = spec.resolve(&inputs.cal)?;
        let plan = spec.plan(&resolved);
        ensure!(expert["plan"] == evaluation::plan_json(&plan), "{}: its plan is not the one its spec gives on this calibration", expert_path.display());

        let threads = job.threads.max(1);
        let t0 = Instant::now();
        let world = inputs.build(&bank, threads)?;
        job_setup::ensure_fits(&world, cfg.obs_dim, cfg.act_dim, "policy")?;
        let bank_s = t0.elapsed().as_secs_f64();

        let mut results = Vec::new();
        let mut timing = serde_json::Map::new();
        let mut after_ppo = None;
        for (label, dir) in [("il", il_dir), ("ppo", job.input("ppo")?)] {
            let t = Instant::now();
            let mut pol = trained.load_on(dir, "policy", device).with_context(|| format!("the {label} policy"))?;
            let (r, steps) = evaluation::run_policy(&world, pol.as_mut(), &plan, p.num_envs, threads)?;
            pol.reset();
            let s = evaluation::summarize(&plan, &r);
            eprintln!("eval[{name}, seed {seed}] {label}: survival {:.2}, angle error {:.1} deg over the horizon ({:.1} over the steps survived)", s["all"].survival_rate, s["all"].angle_error_deg.mean, s["all"].survived_angle_error_deg.mean);
            timing.insert(label.to_string(), json!(t.elapsed().as_secs_f64()));
            results.push((label, r, s, steps));
            after_ppo = Some(pol);
        }

        let out = job.out_dir();
        // The neurons' states after IL + PPO over one episode (App. E), for the listed models.
        let mut states_record = serde_json::Value::Null;
        if p.states.models.contains(&name) {
            let planned = plan.iter().find(|pl| pl.condition == p.states.condition).with_context(|| format!("eval: states.condition {} is not an evaluation condition", p.states.condition))?;
            let mut pol = after_ppo.expect("the ppo policy was evaluated last");
            if let Some(st) = neuron_states::record(&world, pol.as_mut(), planned, p.states.max_steps, threads)? {
                st.write(&out.join("neuron_states.safetensors"))?;
                states_record = json!({"checkpoint": "ppo", "condition": planned.condition, "seed": planned.seed, "steps": st.steps, "neurons": st.neurons, "channels": st.channels,
                    // survived: no fall within the recorded steps
                    "survived": st.steps >= p.states.max_steps.min(world.spec.walk.episode_steps), "control_dt_s": world.spec.walk.control_dt, "data_source": data_source,
                    "layout": "states [T, N, C] F16; N in the connectome's nodes.parquet order"});
                write_json(&out.join("neuron_states.json"), &states_record)?;
            }
        }
        let rows: Vec<Row> = results
            .iter()
            .flat_map(|(label, r, _, _)| plan.iter().zip(r).map(move |(pl, res)| Row { checkpoint: label, planned: pl.clone(), result: res }))
            .collect();
        evaluation::write_episodes(&out.join("episodes.parquet"), &rows)?;
        let runs: Vec<(&str, &[flypipe_rl::closed_loop::StepRecord])> = results.iter().map(|(l, _, _, st)| (*l, st.as_slice())).collect();
        evaluation::write_trajectories(&out.join("trajectories.parquet"), &plan, &world.fly.layout().joint_names, &runs)?;
        let summary: serde_json::Map<String, serde_json::Value> = results.iter().map(|(l, _, s, _)| (l.to_string(), json!(s))).collect();
        write_json(
            &out.join("eval.json"),
            &json!({
                "model": name, "seed": seed, "data_source": data_source, "device": p.device, "body": world.fly.name(),
                "grid": {"speed_scale": world.cal.speed_scale, "yaw_scale": world.cal.yaw_scale},
                "horizon_steps": world.spec.walk.episode_steps, "control_dt_s": world.spec.walk.control_dt,
                "conditions": resolved, "episodes_per_condition": spec.episodes,
                "summary": summary, "expert": expert["summary"], "neuron_states": states_record,
            }),
        )?;
        let all = |l: &str| results.iter().find(|r| r.0 == l).map(|r| r.2["all"].clone()).expect("both checkpoints ran");
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "device": p.device, "episodes": plan.len(),
            "il_survival": all("il").survival_rate, "ppo_survival": all("ppo").survival_rate,
            "il_angle_error_deg": all("il").angle_error_deg.mean, "ppo_angle_error_deg": all("ppo").angle_error_deg.mean,
            "expert_survival": expert["summary"]["all"]["survival_rate"], "expert_angle_error_deg": expert["summary"]["all"]["angle_error_deg"]["mean"],
            "start_bank_s": bank_s, "wall_s": timing,
        }))
    })
}
