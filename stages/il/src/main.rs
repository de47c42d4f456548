//! Stage `il`: imitation learning (paper Sec. 3.2, App. A, E) of one model variant and seed.
//!
//! Inputs: `rollouts` (the expert dataset: `summary.json`, `steps.parquet`, `episodes.parquet`,
//! `env.json`), `connectome` (the graph folder), `controls` (`rewired/`, `erdos_renyi/`) and,
//! with `closed_loop.enabled`, `calibrate` (the drive map and action interface of the teacher).
//! The matrix values `model` (a name from `flypipe_nn::models::VARIANTS`) and `seed` pick the
//! instance.
//!
//! What it does: trains on the dataset (`flypipe_nn::il`), optionally checking the policy in
//! closed loop every `train.closed_loop_every` epochs (`train.select_by: closed_loop` keeps the
//! best-checked epoch); then `dagger.rounds` DAgger rounds (`flypipe_rl::dagger`: roll the
//! policy out, label what it visits with the expert, aggregate, retrain). At the end, with
//! `closed_loop.enabled`, the report: the policy and the expert on the same list of tasks and
//! starts (survival, angle error over the horizon and over the steps survived, position error,
//! speed and yaw-rate tracking, per command and per task: `flypipe_rl::report`), and the
//! held-out fit per action block (R^2 and RMSE, joint targets in radians), overall and per
//! held-out command and start, in one pass.
//!
//! Outputs: `policy.safetensors` + `policy.json` (the kept weights and the config to rebuild
//! them, `flypipe_nn::checkpoint`), `il_steps.parquet` and `il_epochs.parquet` (the training
//! curves of the paper's Figure 3, one `round` per DAgger round), `il.json` (what was trained
//! on what, the DAgger rounds, the fit and the closed-loop report), `closed_loop.json` (the
//! report's episodes).
//!
//! Resumable: at the end of every epoch the loop's whole state is written (atomically) to the
//! job's scratch folder, and a rerun of the same instance after a kill continues from it, with
//! byte-identical outputs (`flypipe_nn::il::train_with`). For tests,
//! `FLYPIPE_IL_STOP_AFTER_EPOCH=k` makes the run stop right after epoch k's snapshot.

use anyhow::{Context, Result};
use flypipe_dataset::Dataset;
use flypipe_rl::job_setup::{self, WorldInputs};
use flypipe_rl::closed_loop;
use flypipe_rl::dagger::DaggerParams;
use flypipe_rl::imitation::{self, ClosedLoopParams, Loop, Resume};
use flypipe_rl::report::{self, score};
use flypipe_nn::graph::ModelGraph;
use flypipe_rl::model_setup::{FlyGmParams, GnnParams, ModelParams, PolicyParams};
use flypipe_nn::il::{self, IlParams};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::models;
use flypipe_nn::models::Variant;
use flypipe_nn::device::DeviceSpec;
use flypipe_nn::{checkpoint, Policy};
use flypipe_nn::snn::SnnConfig;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

/// Environment variable for testing the resume: stop (exit non-zero, as a killed run) right
/// after the snapshot of this epoch.
const STOP_ENV: &str = "FLYPIPE_IL_STOP_AFTER_EPOCH";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// libtorch intra-op threads. A parameter (in the cache key), not the runner's
    /// `job.threads`: dense products reduce in a thread-count-dependent order, so the
    /// checkpoint bytes depend on it (measured: the MLP at 1 vs 2 threads).
    torch_threads: usize,
    /// Where the model computes: `cpu`, `cuda` or `cuda:N` (flypipe_nn::device). Physics and
    /// the dataset stay on the CPU.
    device: DeviceSpec,
    policy: PolicyParams,
    flygm: FlyGmParams,
    mlp: MlpConfig,
    snn: SnnConfig,
    gnn: GnnParams,
    train: IlParams,
    dagger: DaggerParams,
    closed_loop: ClosedLoopParams,
}


fn main() {
    // Large tensors are freed and reallocated every step: reuse their pages (flypipe_nn::memory).
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let (name, seed) = job_setup::model_and_seed(job)?;
        let device = flypipe_nn::device::init_torch("il", p.torch_threads, p.device)?;
        let variant = Variant::parse(&name)?;
        let data_dir = job.input("rollouts")?;
        let data = Dataset::read(data_dir).with_context(|| format!("reading the expert dataset in {}", data_dir.display()))?;

        let models = ModelParams { policy: &p.policy, flygm: &p.flygm, mlp: &p.mlp, snn: &p.snn, gnn: &p.gnn };
        let cfg = models.config(variant, data.summary.obs_dim, data.summary.act_dim, blind_ranges(variant, &data.summary, data_dir)?);
        let (graph, graph_info, data_source) = models.graph(variant, job.input("connectome")?, job.input("controls")?, p.train.batch_size, p.train.seq_len, &data.summary.data_source)?;
        // With the batch in two parts, the second part's model (same config, same graph).
        let mut replica = match p.train.batch_parts {
            2 => Some(models::build(&cfg, graph.as_ref().map(ModelGraph::shallow_copy), seed)?),
            _ => None,
        };
        let mut pol = models::build(&cfg, graph, seed)?;
        pol.to_device(device);
        let n_params: i64 = pol.var_store().trainable_variables().iter().map(|t| t.numel() as i64).sum();
        eprintln!("il[{name}, seed {seed}]: {n_params} parameters, {} steps of {} episodes", data.steps.len(), data.episodes.len());
        if !graph_info["efferent_hops"].is_null() {
            eprintln!("il[{name}, seed {seed}]: efferent neurons by hops from the afferent set: {}", graph_info["efferent_hops"]);
        }

        // The walking world, as the rollouts were made.
        let cl = &p.closed_loop;
        let world = if cl.enabled {
            let w = WorldInputs::read(job)?.build(&cl.bank, job.threads.max(1))?;
            job_setup::ensure_fits(&w, cfg.obs_dim, cfg.act_dim, "dataset's policy")?;
            Some(w)
        } else {
            None
        };
        let cl_loop = Loop { world: world.as_ref(), params: cl, threads: job.threads.max(1), previous: Default::default() };

        // Resume: a snapshot in the scratch folder (kept by the runner across a killed run of
        // the same cache key) whose key also covers everything the job names; one per round.
        let resume = Resume { scratch: &job.scratch_dir, key: job_setup::resume_key(job)?, stop_after_epoch: job_setup::stop_after(STOP_ENV, "an epoch")? };
        let t0 = Instant::now();
        let original_val = il::validation_windows(&data, &p.train)?;
        let tag = format!("il[{name}, seed {seed}]");
        let replica = replica.as_mut().map(|r| -> &mut dyn Policy { r.as_mut() });
        let imitation::Rounds { reports, rounds, data } = imitation::train(pol.as_mut(), replica, data, &p.train, &p.dagger, &cl_loop, seed, &resume, &tag)?;
        let wall = t0.elapsed().as_secs_f64();
        let report = reports.last().expect("round 0 always runs").clone();

        // The held-out fit per action block: joint targets in radians, adhesion in levels.
        // DAgger appends its episodes after the original rows, so the original validation
        // windows still index the same rows of `data`: no second read of the dataset.
        let scale: Vec<f64> = match &world {
            Some(w) => w.cal.action.unit_scales(flypipe_sim::Body::layout(&w.fly).n_adhesion()),
            None => vec![1.0; cfg.act_dim],
        };
        let (fit_all, fit_by_command) = il::fit_by_command(pol.as_mut(), &data, &original_val, &p.train, &scale)?;
        let (fit, fit_rmse) = (fit_all.r2(), fit_all.rmse());

        // The closed-loop report: the policy and the expert on the same episodes.
        let closed = match cl_loop.report(pol.as_mut())? {
            Some((pr, er)) => {
                eprintln!("il[{name}, seed {seed}]: closed loop: {}", closed_loop::summary(&pr));
                eprintln!("il[{name}, seed {seed}]: expert on the same episodes: {}", closed_loop::summary(&er));
                Some((pr, er))
            }
            None => None,
        };

        let out = job.out_dir();
        checkpoint::save(pol.as_ref(), out, "policy")?;
        il::write_logs_rounds(out, &reports)?;
        let closed_json = match &closed {
            Some((pr, er)) => {
                std::fs::write(out.join("closed_loop.json"), serde_json::to_string_pretty(&json!({"policy": pr, "expert": er}))? + "\n")?;
                report::report_json(pr, er)
            }
            None => serde_json::Value::Null,
        };
        let first = &report.epochs[0].val;
        let best = &report.epochs[report.best_epoch].val;
        let last = report.epochs.last().expect("epoch 0 is always logged");
        let record = json!({
            "model": name, "seed": seed, "data_source": data_source, "device": p.device, "graph": graph_info,
            "parameters": n_params, "train_windows": report.windows.0, "val_windows": report.windows.1,
            "updates": reports.iter().map(|r| r.steps.len()).sum::<usize>(), "best_epoch": report.best_epoch, "train": serde_json::to_value(&p.train)?,
            // The kept epoch's validation numbers (the paper's "Eval KL", App. H: the KL to the expert at the end of IL).
            "val_best": {"loss": best.loss, "kl": best.kl, "mu_mse": best.mu_mse, "log_std_mse": best.log_std_mse},
            "dagger": {"params": p.dagger, "rounds": rounds}, "fit_r2": fit, "fit_rmse": fit_rmse, "fit_r2_by_command": fit_by_command, "closed_loop": closed_json,
        });
        std::fs::write(out.join("il.json"), serde_json::to_string_pretty(&record)? + "\n")?;
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "device": p.device, "parameters": n_params,
            "updates": last.updates, "best_epoch": report.best_epoch,
            "val_loss_initial": first.loss, "val_kl_initial": first.kl, "val_mu_mse_initial": first.mu_mse,
            "val_loss_best": best.loss, "val_kl_best": best.kl, "val_mu_mse_best": best.mu_mse,
            // The lambda-free part: mu MSE + alpha log-sigma MSE (the total changes with lambda(step) by definition).
            "val_mse_initial": first.mu_mse + p.train.alpha * first.log_std_mse,
            "val_mse_best": best.mu_mse + p.train.alpha * best.log_std_mse,
            "final_lr": last.lr, "train_wall_s": wall, "resumed_from_epoch": report.resumed_from,
            "updates_per_s": reports.iter().map(|r| r.steps.len()).sum::<usize>() as f64 / wall.max(1e-9),
            "fit_r2": fit,
            "closed_loop_survival": closed.as_ref().map(|(pr, _)| score(pr).survival),
            "closed_loop_horizon_angle_error_deg": closed.as_ref().map(|(pr, _)| score(pr).horizon_angle_error_deg),
            "expert_survival": closed.as_ref().map(|(_, er)| score(er).survival),
            "expert_horizon_angle_error_deg": closed.as_ref().map(|(_, er)| score(er).horizon_angle_error_deg),
        }))
    })
}

/// The observation ranges `variant` is blind to: the eye images for `flygm_no_vision` (the
/// dataset's `vision` block, which must exist), none otherwise.
fn blind_ranges(variant: Variant, summary: &flypipe_dataset::Summary, data_dir: &std::path::Path) -> Result<Vec<[usize; 2]>> {
    let Variant::Graph { vision: false, .. } = variant else { return Ok(vec![]) };
    let layout: Vec<(&str, usize)> = summary.obs_layout.iter().map(|f| (f.name.as_str(), f.size)).collect();
    if let Some(r) = flypipe_sim::walk::obs_block(&layout, "vision") {
        return Ok(vec![[r.start, r.end]]);
    }
    anyhow::bail!(
        "model flygm_no_vision is FlyGM blind to the eye images, but the dataset in {} has no `vision` observation block: make it with rollouts.params.walk.vision.enabled: true",
        data_dir.display()
    )
}


