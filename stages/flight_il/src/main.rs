//! Stage `flight_il`: imitation learning (paper Sec. 3.2; App. "Flight Task": lr 1e-5) of one
//! model variant and seed from the flight expert's rollouts, then the policy flown in closed
//! loop next to the expert on held-out starts.
//!
//! Inputs: `flight_rollouts` (the dataset and `flight.json`: body, task, gains), `connectome`
//! and `controls` (the graph models' graphs). The matrix values `model` and `seed` pick the
//! instance; the architecture parameters are the walking `il` stage's (`${il.flygm}`, ...).
//!
//! What it does: trains on the dataset (`flypipe_nn::il`, resumable from the job's scratch
//! folder after a kill), keeps the best-validation epoch, runs `dagger.rounds` DAgger rounds on
//! flight (`flypipe_rl::imitation::train` with `flypipe_rl::flight::FlightLoop`: the policy
//! flies, the expert labels every step, the data grow, training goes on; `check`'s starts score
//! the rounds, and the epochs under `train.select_by: closed_loop`), then flies the policy (its mean
//! action) and the expert on the same `eval` episodes, whose seeds must not be among the
//! rollouts' (`flypipe_rl::flight`). The closed loop's score counts every step after a
//! termination at 180 degrees of heading error and the termination distance (a short flight
//! never scores better than a full one).
//!
//! Outputs: `policy.safetensors` + `policy.json`, `il_steps.parquet` and `il_epochs.parquet`
//! (training curves), `trajectories.parquet` (every evaluation episode of policy and expert,
//! step by step), `closed_loop.json` (per episode), `flight_il.json` (what was trained on what,
//! the closed-loop report per command).

use anyhow::{ensure, Context};
use flypipe_dataset::Dataset;
use flypipe_nn::device::DeviceSpec;
use flypipe_nn::il::{self, IlParams};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::models::{self, Variant};
use flypipe_nn::snn::SnnConfig;
use flypipe_nn::{checkpoint, Policy};
use flypipe_rl::dagger::DaggerParams;
use flypipe_rl::flight::{self, FlightEpisodes, FlightLoop};
use flypipe_rl::imitation::{self, Resume};
use flypipe_rl::job_setup;
use flypipe_rl::model_setup::{FlyGmParams, GnnParams, ModelParams, PolicyParams};
use flypipe_sim::flight::spec::FlightSpec;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

/// Environment variable for testing the resume: stop (exit non-zero, as a killed run) right
/// after the snapshot of this epoch.
const STOP_ENV: &str = "FLYPIPE_IL_STOP_AFTER_EPOCH";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// libtorch intra-op threads (in the cache key: results depend on it).
    torch_threads: usize,
    /// Where the model computes.
    device: DeviceSpec,
    policy: PolicyParams,
    flygm: FlyGmParams,
    mlp: MlpConfig,
    snn: SnnConfig,
    gnn: GnnParams,
    train: IlParams,
    /// DAgger rounds on flight (`flypipe_rl::flight::FlightLoop`).
    dagger: DaggerParams,
    /// The closed-loop evaluation (held-out starts).
    eval: FlightEpisodes,
    /// The closed-loop check during training (DAgger's round reports; the epoch choice under
    /// `train.select_by: closed_loop`): its own starts, apart from the evaluation's.
    check: FlightEpisodes,
}

fn main() {
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let (name, seed) = job_setup::model_and_seed(job)?;
        let device = flypipe_nn::device::init_torch("flight_il", p.torch_threads, p.device)?;
        let variant = Variant::parse(&name)?;
        let data_dir = job.input("flight_rollouts")?;
        let data = Dataset::read(data_dir).with_context(|| format!("reading the flight dataset in {}", data_dir.display()))?;
        let spec = FlightSpec::read(data_dir)?;
        let body = spec.build_body(&flypipe_sim::flygym_data_dir(&job.project_dir)?)?;
        let tag = format!("flight_il[{name}, seed {seed}]");

        let models = ModelParams { policy: &p.policy, flygm: &p.flygm, mlp: &p.mlp, snn: &p.snn, gnn: &p.gnn };
        let cfg = models.config(variant, data.summary.obs_dim, data.summary.act_dim, vec![]);
        let (graph, graph_info, data_source) = models.graph(variant, job.input("connectome")?, job.input("controls")?, p.train.batch_size, p.train.seq_len, &data.summary.data_source)?;
        let mut replica = match p.train.batch_parts {
            2 => Some(models::build(&cfg, graph.as_ref().map(flypipe_nn::graph::ModelGraph::shallow_copy), seed)?),
            _ => None,
        };
        let mut pol = models::build(&cfg, graph, seed)?;
        pol.to_device(device);
        let n_params: i64 = pol.var_store().trainable_variables().iter().map(|t| t.numel() as i64).sum();
        eprintln!("{tag}: {n_params} parameters, {} steps of {} episodes", data.steps.len(), data.episodes.len());

        // Held-out starts: none of the evaluation's seeds made a training or validation episode.
        let commands = flight::commands(&data.episodes);
        let list = p.eval.list(&commands);
        let used: std::collections::BTreeSet<i64> = data.episodes.iter().map(|e| e.seed).collect();
        if let Some((_, s)) = list.iter().find(|(_, s)| used.contains(&(*s as i64))) {
            anyhow::bail!("flight_il.params.eval.seed: episode seed {s} also made a rollouts episode; move eval.seed past the rollouts' seeds");
        }
        let check = p.check.list(&commands);
        if let Some((_, s)) = check.iter().find(|(_, s)| used.contains(&(*s as i64)) || list.iter().any(|(_, e)| e == s)) {
            anyhow::bail!("flight_il.params.check.seed: episode seed {s} is also a rollouts or an evaluation episode; move check.seed");
        }
        let num_envs = p.eval.num_envs.max(1);
        let action_std = data.steps.expert_std.first().copied().unwrap_or(0.05);
        let cl = FlightLoop {
            body: &body,
            spec: &spec,
            commands: commands.clone(),
            check,
            num_envs: p.check.num_envs.max(1),
            action_std,
        };
        let resume = Resume { scratch: &job.scratch_dir, key: job_setup::resume_key(job)?, stop_after_epoch: job_setup::stop_after(STOP_ENV, "an epoch")? };
        let t0 = Instant::now();
        let replica = replica.as_mut().map(|r| -> &mut dyn Policy { r.as_mut() });
        let imitation::Rounds { reports, rounds, .. } = imitation::train(pol.as_mut(), replica, data, &p.train, &p.dagger, &cl, seed, &resume, &tag)?;
        let train_wall = t0.elapsed().as_secs_f64();
        let report = reports.last().expect("round 0 always runs").clone();
        let updates: usize = reports.iter().map(|r| r.steps.len()).sum();

        let t1 = Instant::now();
        let flown = flight::fly(&body, &spec, Some(pol.as_mut()), &list, num_envs)?;
        let expert = flight::fly(&body, &spec, None, &list, num_envs)?;
        let eval_wall = t1.elapsed().as_secs_f64();
        let (ps, es) = (flight::score(&flown), flight::score(&expert));
        eprintln!("{tag}: closed loop: success {:.2}, horizon heading error {:.1} deg; the expert on the same starts: {:.2}, {:.1} deg", ps.survival, ps.horizon_angle_error_deg, es.survival, es.horizon_angle_error_deg);
        ensure!(flown.len() == expert.len(), "the policy and the expert flew different lists");

        let out = job.out_dir();
        checkpoint::save(pol.as_ref(), out, "policy")?;
        il::write_logs_rounds(out, &reports)?;
        flight::write_trajectories(&out.join("trajectories.parquet"), &[("policy", &flown), ("expert", &expert)])?;
        std::fs::write(out.join("closed_loop.json"), serde_json::to_string_pretty(&json!({"policy": flown, "expert": expert}))? + "\n")?;
        let best = &report.epochs[report.best_epoch].val;
        let first = &report.epochs[0].val;
        let last = report.epochs.last().expect("epoch 0 is always logged");
        let horizon_distance = |r: &[flight::FlightRun]| r.iter().map(|r| r.horizon_distance_mm).sum::<f64>() / r.len().max(1) as f64;
        let record = json!({
            "model": name, "seed": seed, "data_source": data_source, "device": p.device, "graph": graph_info, "parameters": n_params,
            "train_windows": report.windows.0, "val_windows": report.windows.1, "updates": updates, "best_epoch": report.best_epoch,
            "train": serde_json::to_value(&p.train)?, "dagger": {"params": p.dagger, "rounds": rounds}, "eval": p.eval, "check": p.check, "horizon_steps": spec.task.steps(spec.body.timestep).2, "duration_s": spec.task.duration, "max_distance_mm": spec.task.max_distance,
            "val_best": {"loss": best.loss, "kl": best.kl, "mu_mse": best.mu_mse, "log_std_mse": best.log_std_mse},
            "closed_loop": {"policy": flight::by_command(&flown), "expert": flight::by_command(&expert)},
        });
        std::fs::write(out.join("flight_il.json"), serde_json::to_string_pretty(&record)? + "\n")?;
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "device": p.device, "parameters": n_params,
            "updates": last.updates, "best_epoch": report.best_epoch,
            "val_kl_initial": first.kl, "val_kl_best": best.kl, "val_mu_mse_initial": first.mu_mse, "val_mu_mse_best": best.mu_mse,
            "train_wall_s": train_wall, "eval_wall_s": eval_wall, "updates_per_s": updates as f64 / train_wall.max(1e-9),
            "closed_loop_success": ps.survival, "closed_loop_horizon_heading_error_deg": ps.horizon_angle_error_deg, "closed_loop_horizon_distance_mm": horizon_distance(&flown),
            "expert_success": es.survival, "expert_horizon_heading_error_deg": es.horizon_angle_error_deg, "expert_horizon_distance_mm": horizon_distance(&expert),
            "episodes": flown.len(),
        }))
    })
}
