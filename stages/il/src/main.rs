//! Stage `il`: imitation learning (paper Sec. 3.2, App. A, E) of one model variant and seed.
//!
//! Inputs: `rollouts` (the expert dataset: `summary.json`, `steps.parquet`, `episodes.parquet`),
//! `connectome` (the graph folder) and `controls` (`rewired/`, `erdos_renyi/`). The matrix
//! values `model` (a name from `flypipe_nn::policy::VARIANTS`) and `seed` pick the instance.
//!
//! Outputs: `policy.safetensors` + `policy.json` (the best-validation weights and the config to
//! rebuild them, `flypipe_nn::checkpoint`), `il_steps.parquet` and `il_epochs.parquet` (the
//! training curves of the paper's Figure 3), `il.json` (what was trained on what).
//!
//! Resumable: at the end of every epoch the loop's whole state is written (atomically) to the
//! job's scratch folder, and a rerun of the same instance after a kill continues from it, with
//! byte-identical outputs (`flypipe_nn::il::train_with`). For tests,
//! `FLYPIPE_IL_STOP_AFTER_EPOCH=k` makes the run stop right after epoch k's snapshot.

use anyhow::Context;
use flypipe_dataset::Dataset;
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, Update};
use flypipe_nn::graph::{ModelGraph, OperatorScale};
use flypipe_nn::il::{self, IlParams};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::policy::{self, ModelConfig, PolicyConfig, Variant};
use flypipe_nn::checkpoint;
use flypipe_nn::snn::SnnConfig;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

/// Environment variable for testing the resume: stop (exit non-zero, as a killed run) right
/// after the snapshot of this epoch.
const STOP_ENV: &str = "FLYPIPE_IL_STOP_AFTER_EPOCH";

/// FlyGM's architecture; the variant adds topology, weights and descriptors.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FlyGmParams {
    channels: usize,
    rounds: usize,
    enc_dim: usize,
    descriptor_dim: usize,
    psi_hidden: Vec<usize>,
    psi_output: PsiOutput,
    update: Update,
    inject: Inject,
    dec_hidden: Vec<usize>,
    init: LayerInit,
    operator: OperatorScale,
}

/// Shared by every model.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyParams {
    norm_clip: f64,
    norm_eps: f64,
    min_std: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// libtorch intra-op threads. A parameter (in the cache key), not the runner's
    /// `job.threads`: dense products reduce in a thread-count-dependent order, so the
    /// checkpoint bytes depend on it (measured: the MLP at 1 vs 2 threads).
    torch_threads: usize,
    policy: PolicyParams,
    flygm: FlyGmParams,
    mlp: MlpConfig,
    snn: SnnConfig,
    train: IlParams,
}

fn main() {
    // Large tensors are freed and reallocated every step: reuse their pages (flypipe_nn::memory).
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let name: String = job.matrix_value("model")?;
        let seed: u64 = job.matrix_value("seed")?;
        tch::set_num_threads(p.torch_threads.max(1) as i32);
        let variant = Variant::parse(&name)?;
        let data_dir = job.input("rollouts")?;
        let data = Dataset::read(data_dir).with_context(|| format!("reading the expert dataset in {}", data_dir.display()))?;

        let model = match variant {
            Variant::Graph { topology, weights, descriptors } => ModelConfig::Flygm(FlyGmConfig {
                channels: p.flygm.channels,
                rounds: p.flygm.rounds,
                enc_dim: p.flygm.enc_dim,
                descriptors,
                descriptor_dim: p.flygm.descriptor_dim,
                psi_hidden: p.flygm.psi_hidden.clone(),
                psi_output: p.flygm.psi_output,
                update: p.flygm.update,
                inject: p.flygm.inject,
                dec_hidden: p.flygm.dec_hidden.clone(),
                init: p.flygm.init,
                weights,
                topology,
                operator: p.flygm.operator.clone(),
            }),
            Variant::Mlp => ModelConfig::Mlp(p.mlp.clone()),
            Variant::Snn => ModelConfig::Snn(p.snn.clone()),
        };
        let cfg = PolicyConfig {
            obs_dim: data.summary.obs_dim,
            act_dim: data.summary.act_dim,
            norm_clip: p.policy.norm_clip,
            norm_eps: p.policy.norm_eps,
            min_std: p.policy.min_std,
            model,
        };
        let (graph, graph_info, data_source) = match variant {
            Variant::Graph { topology, weights, .. } => {
                let dir = flypipe_nn::graph::folder(topology, job.input("connectome")?, job.input("controls")?);
                let g = ModelGraph::read_with(&dir, weights, &p.flygm.operator)?;
                let src = flypipe_nn::graph::data_source(&dir)?;
                let info = json!({
                    "topology": topology, "weights": weights, "neurons": g.n(), "edges": g.w.nnz(),
                    "afferent": g.afferent.len(), "efferent": g.efferent.len(), "super_classes": g.super_classes.len(),
                    "fingerprint": g.fingerprint, "operator": p.flygm.operator, "radius_before": g.radius_before, "radius_after": g.radius_after,
                });
                let ds = format!("{src} connectome ({}); {}", serde_json::to_value(topology)?.as_str().unwrap_or(""), data.summary.data_source);
                (Some(g), info, ds)
            }
            _ => (None, serde_json::Value::Null, format!("{} (no connectome)", data.summary.data_source)),
        };
        let mut pol = policy::build(&cfg, graph, seed)?;
        let n_params: i64 = pol.var_store().trainable_variables().iter().map(|t| t.numel() as i64).sum();
        eprintln!("il[{name}, seed {seed}]: {n_params} parameters, {} steps of {} episodes", data.steps.len(), data.episodes.len());

        // Resume: a snapshot in the scratch folder (kept by the runner across a killed run of
        // the same cache key) whose key also covers everything the job names.
        let inputs: Vec<(&String, Vec<&str>)> = job.inputs.iter().map(|(k, v)| (k, v.iter().map(|i| i.hash.as_str()).collect())).collect();
        let resume_key = serde_json::to_string(&json!({"params": job.params, "matrix": job.matrix, "inputs": inputs, "env": job.env}))?;
        let stop_after_epoch = match std::env::var(STOP_ENV) {
            Ok(v) => Some(v.parse::<usize>().with_context(|| format!("{STOP_ENV}={v}: not an epoch number"))?),
            Err(_) => None,
        };
        let opts = il::TrainOptions { resume_dir: Some(&job.scratch_dir), resume_key, stop_after_epoch };
        let t0 = Instant::now();
        let report = il::train_with(
            pol.as_mut(),
            &data,
            &p.train,
            seed,
            &opts,
            |e| {
                eprintln!(
                    "epoch {:3}  updates {:6}  lr {:.2e}  train loss {:9.4}  val loss {:9.4}  val KL {:8.4}  val mu MSE {:8.5}{}",
                    e.epoch, e.updates, e.lr, e.train.loss, e.val.loss, e.val.kl, e.val.mu_mse, if e.best { "  best" } else { "" }
                );
            },
            |msg| eprintln!("il[{name}, seed {seed}]: {msg}"),
        )?;
        let wall = t0.elapsed().as_secs_f64();

        let out = job.out_dir();
        checkpoint::save(pol.as_ref(), out, "policy")?;
        il::write_logs(out, &report)?;
        let first = &report.epochs[0].val;
        let best = &report.epochs[report.best_epoch].val;
        let last = report.epochs.last().expect("epoch 0 is always logged");
        let record = json!({
            "model": name, "seed": seed, "data_source": data_source, "graph": graph_info,
            "parameters": n_params, "train_windows": report.windows.0, "val_windows": report.windows.1,
            "updates": last.updates, "best_epoch": report.best_epoch, "train": serde_json::to_value(&p.train)?,
        });
        std::fs::write(out.join("il.json"), serde_json::to_string_pretty(&record)? + "\n")?;
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "parameters": n_params,
            "updates": last.updates, "best_epoch": report.best_epoch,
            "val_loss_initial": first.loss, "val_kl_initial": first.kl, "val_mu_mse_initial": first.mu_mse,
            "val_loss_best": best.loss, "val_kl_best": best.kl, "val_mu_mse_best": best.mu_mse,
            // The lambda-free part: mu MSE + alpha log-sigma MSE (the total changes with lambda(step) by definition).
            "val_mse_initial": first.mu_mse + p.train.alpha * first.log_std_mse,
            "val_mse_best": best.mu_mse + p.train.alpha * best.log_std_mse,
            "final_lr": last.lr, "train_wall_s": wall, "resumed_from_epoch": report.resumed_from,
            "updates_per_s": last.updates as f64 / wall.max(1e-9),
        }))
    })
}
