//! Stage `ppo`: PPO after imitation (paper Sec. 3.2) for one IL instance (same `model` and
//! `seed` matrix values), in closed loop on the walking body.
//!
//! Inputs: `il` (the instance's `policy.safetensors` + `policy.json`), `connectome` and
//! `controls` (the graph a FlyGM variant runs on), `calibrate` (the command grid, the action
//! interface and the drive map the expert teacher inside the environment uses), `rollouts`
//! (`env.json`: the task set-up the IL data were made under, so the policy meets the same
//! observation, action and physics; `flypipe_sim::world`).
//!
//! What it does: builds the body and a bank of expert start states (walking starts cost no
//! warm-up per reset), evaluates the IL policy in closed loop (deterministic mean action, every
//! training task once: `eval_before.json`), trains with `flypipe_rl::ppo` (tasks = the
//! calibrated grid with mirrored turns x the starts, drawn at every reset), and evaluates the
//! result the same way (`eval_after.json`).
//!
//! Outputs: `policy.safetensors` + `policy.json` (the final weights), `value.safetensors`,
//! `ppo_updates.parquet` (one row per update: returns, losses, KL, clip fraction, explained
//! variance, learning rates; the wall-clock columns, steps per second and the physics /
//! inference / update split, go to the metrics' `timing_per_update`, since they differ
//! from run to run),
//! `ppo_episodes.parquet`, `checkpoints/itNNNNN/` (every segment), `eval_before.json`,
//! `eval_after.json`, `ppo.json`.
//!
//! Resumable: the snapshot and the checkpoints live in the job's scratch folder, which the
//! runner keeps across a killed run of the same key; a rerun continues after the last segment
//! with byte-identical outputs. For tests, `FLYPIPE_PPO_STOP_AFTER_SEGMENT=k` stops the run
//! right after segment k's snapshot.

use anyhow::{Context, Result};
use flypipe_nn::critic::{ValueConfig, ValueNet};
use flypipe_nn::device::DeviceSpec;
use flypipe_nn::{checkpoint, Policy};
use flypipe_rl::job_setup::{self, WorldInputs};
use flypipe_rl::closed_loop::EpisodeList;
use flypipe_rl::closed_loop::{self, Driver, EpisodeResult};
use flypipe_rl::env::VecEnvironment;
use flypipe_rl::ppo::{self, Models, PpoParams, TrainOptions};
use flypipe_sim::vec_env::{sample_task, AutoReset, Task};
use flypipe_sim::world::{BankConfig, World};
use flypipe_sim::Body;
use serde::Deserialize;
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// Test hook: stop (non-zero exit, as a killed run) right after this segment's snapshot.
const STOP_ENV: &str = "FLYPIPE_PPO_STOP_AFTER_SEGMENT";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    torch_threads: usize,
    /// Where the policy, the reference and the value network compute: `cpu`, `cuda` or
    /// `cuda:N` (flypipe_nn::device); physics stays on CPU threads.
    device: DeviceSpec,
    bank: BankConfig,
    value: ValueConfig,
    eval: EpisodeList,
    train: PpoParams,
}


fn eval_record(r: &[EpisodeResult]) -> serde_json::Value {
    json!({"summary": closed_loop::summary(r), "episodes": r})
}

fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type()?.is_dir() {
            copy_dir(&src, &dst)?;
        } else {
            std::fs::copy(&src, &dst).with_context(|| format!("copying {}", src.display()))?;
        }
    }
    Ok(())
}

use flypipe_stage::write_json;

fn main() {
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let (name, seed) = job_setup::model_and_seed(job)?;
        let device = flypipe_nn::device::init_torch("ppo", p.torch_threads, p.device)?;

        // The IL policy, on its graph.
        let (il_dir, trained) = job_setup::trained_il(job)?;
        let il_dir = il_dir.as_path();
        let cfg = trained.config.clone();
        let data_source = trained.data_source("neuromechfly body, closed loop")?;
        let mut pol = trained.load_on(il_dir, "policy", device)?;
        let mut reference: Option<Box<dyn Policy>> = if p.train.kl_to_il > 0.0 { Some(trained.load_on(il_dir, "policy", device)?) } else { None };
        // With each minibatch in two parts, the second part's copy (its weights shared with pol's).
        let mut replica: Option<Box<dyn Policy>> = if p.train.batch_parts == 2 { Some(trained.load_on(il_dir, "policy", device)?) } else { None };
        let mut value = ValueNet::new(cfg.obs_dim, &p.value, seed)?;
        value.to_device(device);

        // The body, the teacher and the start bank, as the IL data were made.
        let threads = job.threads.max(1);
        let t0 = Instant::now();
        let world = WorldInputs::read(job)?.build(&p.bank, threads)?;
        let bank_s = t0.elapsed().as_secs_f64();
        let tasks = world.tasks.clone();
        job_setup::ensure_fits(&world, cfg.obs_dim, cfg.act_dim, "IL policy")?;
        let new_env = |n: usize, auto: AutoReset| world.env(n, threads, auto);

        // Closed-loop check of a policy: every task `episodes_per_task` times, fixed seeds.
        let eval_list = World::eval_list(&tasks, p.eval.episodes_per_task, p.eval.seed);
        let evaluate = |pol: &mut dyn Policy| -> Result<Vec<EpisodeResult>> {
            let mut env = new_env(p.train.num_envs.min(eval_list.len()).max(1), AutoReset::Off)?;
            Ok(closed_loop::run(Driver::Policy(pol), &mut env, &eval_list, false)?.0)
        };
        let before = evaluate(pol.as_mut())?;
        eprintln!("ppo[{name}, seed {seed}]: IL policy in closed loop: {}", closed_loop::summary(&before));

        // Training.
        let scratch = &job.scratch_dir;
        let ckpt_dir = scratch.join("checkpoints");
        let resume_key = job_setup::resume_key(job)?;
        let stop_after_segment = job_setup::stop_after(STOP_ENV, "a segment")?;
        let opts = TrainOptions { checkpoint_dir: Some(&ckpt_dir), resume_dir: Some(scratch), resume_key, stop_after_segment };
        let n = p.train.num_envs;
        let train_seed = seed.wrapping_mul(0x9e37_79b9).wrapping_add(17);
        let mut make_env = || -> Result<Box<dyn VecEnvironment + '_>> {
            // Env i's first episode is draw 0 of its stream, later ones (auto-resets) follow;
            // the episodes run on across segments (a resume replays them from the snapshot).
            let mut env = new_env(n, AutoReset::Sample { tasks: tasks.clone(), seed: train_seed })?;
            let first: Vec<(Task, u64)> = (0..n).map(|i| sample_task(&tasks, train_seed ^ 0xa5a5, i, 0)).collect();
            env.reset_all(&first.iter().map(|f| f.0.clone()).collect::<Vec<_>>(), &first.iter().map(|f| f.1).collect::<Vec<_>>())?;
            Ok(Box::new(env))
        };
        let t1 = Instant::now();
        let report = ppo::train(
            Models { policy: pol.as_mut(), value: &mut value, reference: reference.as_mut().map(|b| b.as_mut() as &mut dyn Policy), replica: replica.as_mut().map(|b| b.as_mut() as &mut dyn Policy) },
            &p.train,
            seed,
            &mut make_env,
            &opts,
            &mut |u| {
                eprintln!(
                    "update {:4}  steps {:7}  episodes {:3}  return {:8.3}  length {:6.1}  angle {:6.2}  pi {:8.4}  v {:8.4}  kl {:.4}  clip {:.3}  ev {:6.3}  {:5.0} steps/s (physics {:.1} s, inference {:.1} s, update {:.1} s)",
                    u.iteration, u.env_steps, u.episodes, u.mean_return, u.mean_length, u.angle_error_deg, u.policy_loss, u.value_loss, u.approx_kl, u.clipfrac, u.explained_variance, u.steps_per_s, u.t_physics_s, u.t_inference_s, u.t_update_s
                )
            },
            &mut |m| eprintln!("ppo[{name}, seed {seed}]: {m}"),
        )?;
        let train_s = t1.elapsed().as_secs_f64();
        let after = evaluate(pol.as_mut())?;
        eprintln!("ppo[{name}, seed {seed}]: after PPO in closed loop: {}", closed_loop::summary(&after));

        let out = job.out_dir();
        checkpoint::save(pol.as_ref(), out, "policy")?;
        value.save(&out.join("value.safetensors"))?;
        flypipe_rl::logs::write(out, &report.updates, &report.episodes)?;
        if ckpt_dir.exists() {
            copy_dir(&ckpt_dir, &out.join("checkpoints"))?;
        }
        write_json(&out.join("eval_before.json"), &eval_record(&before))?;
        write_json(&out.join("eval_after.json"), &eval_record(&after))?;
        let (sb, sa) = (closed_loop::summary(&before), closed_loop::summary(&after));
        let env_steps = report.updates.last().map(|u| u.env_steps).unwrap_or(0.0);
        let sum = |f: fn(&flypipe_rl::logs::UpdateLog) -> f64| report.updates.iter().map(f).sum::<f64>();
        let record = json!({
            "model": name, "seed": seed, "data_source": data_source, "device": p.device, "body": world.fly.name(),
            "tasks": tasks, "train": p.train, "value": p.value, "env_steps": env_steps,
            "start_bank": {"states": world.bank.len(), "per_command": p.bank.per_command, "spacing": p.bank.spacing},
            "eval_before": sb, "eval_after": sa,
        });
        write_json(&out.join("ppo.json"), &record)?;
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "device": p.device, "env_steps": env_steps,
            "horizon_steps": world.spec.walk.episode_steps,
            "updates": report.updates.len(), "resumed_from_segment": report.resumed_from,
            "return_before": sb["mean_return"], "return_after": sa["mean_return"],
            "survival_before": sb["survival_rate"], "survival_after": sa["survival_rate"],
            "horizon_angle_error_before_deg": sb["horizon_angle_error_deg"], "horizon_angle_error_after_deg": sa["horizon_angle_error_deg"],
            "train_wall_s": train_s, "start_bank_s": bank_s, "steps_per_s": env_steps / train_s.max(1e-9),
            "t_physics_s": sum(|u| u.t_physics_s), "t_inference_s": sum(|u| u.t_inference_s), "t_update_s": sum(|u| u.t_update_s),
            // Per update; kept out of ppo_updates.parquet so that its bytes are reproducible.
            "timing_per_update": flypipe_rl::logs::timing_json(&report.updates),
        }))
    })
}
