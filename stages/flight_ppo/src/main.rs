//! Stage `flight_ppo`: PPO (paper Sec. 3.2; App. "Flight Task": learning rate 1e-5) on flight
//! after flight IL, for one `flight_il` instance (same `model` and `seed`).
//!
//! Inputs: `flight_il` (the instance's `policy.safetensors` + `policy.json`), `connectome` and
//! `controls` (a FlyGM's graph), `flight_rollouts` (`flight.json`: body, task, expert; the
//! commands are the dataset's).
//!
//! What it does: flies the IL policy on the held-out `eval` starts, trains with
//! `flypipe_rl::ppo` on `flypipe_rl::flight_env::FlightVecEnv` (episodes run on across segments
//! and end by termination or the 0.6 s horizon only; the reward is the flight task's), and
//! flies the result on the same starts, the expert beside it.
//!
//! Outputs: `policy.safetensors` + `policy.json`, `value.safetensors`, `ppo_updates.parquet`,
//! `ppo_episodes.parquet`, `trajectories.parquet` (after PPO and the expert), `closed_loop.json`,
//! `flight_ppo.json` (the closed-loop report per command before and after, the expert's).
//!
//! Resumable as the walking `ppo` stage (snapshot and checkpoints in the job's scratch folder;
//! `FLYPIPE_PPO_STOP_AFTER_SEGMENT=k` stops right after segment k's snapshot, for tests).

use anyhow::{bail, Result};
use flypipe_nn::critic::{ValueConfig, ValueNet};
use flypipe_nn::device::DeviceSpec;
use flypipe_nn::{checkpoint, Policy};
use flypipe_rl::env::VecEnvironment;
use flypipe_rl::flight::{self, FlightEpisodes};
use flypipe_rl::flight_env::FlightVecEnv;
use flypipe_rl::job_setup;
use flypipe_rl::ppo::{self, Models, PpoParams, TrainOptions};
use flypipe_sim::flight::spec::FlightSpec;
use flypipe_stage::write_json;
use serde::Deserialize;
use serde_json::json;
use std::time::Instant;

/// Test hook: stop (non-zero exit, as a killed run) right after this segment's snapshot.
const STOP_ENV: &str = "FLYPIPE_PPO_STOP_AFTER_SEGMENT";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    torch_threads: usize,
    device: DeviceSpec,
    value: ValueConfig,
    /// The held-out starts flown before and after (as `flight_il.eval`).
    eval: FlightEpisodes,
    /// The training episodes' seed, plus the instance's seed (env `i`'s `k`-th episode:
    /// `(episode_seed + seed) * 1_000_003 + k N + i`).
    episode_seed: u64,
    train: PpoParams,
}

fn main() {
    flypipe_nn::memory::keep_freed_memory();
    flypipe_stage::run(|job| {
        let p: Params = job.params()?;
        let (name, seed) = job_setup::model_and_seed(job)?;
        let device = flypipe_nn::device::init_torch("flight_ppo", p.torch_threads, p.device)?;
        let tag = format!("flight_ppo[{name}, seed {seed}]");
        let (il_dir, trained) = job_setup::trained_from(job, "flight_il")?;
        let cfg = trained.config.clone();
        let mut pol = trained.load_on(&il_dir, "policy", device)?;
        let mut reference: Option<Box<dyn Policy>> = if p.train.kl_to_il > 0.0 { Some(trained.load_on(&il_dir, "policy", device)?) } else { None };
        // With each minibatch in two parts, the second part's copy (its weights shared with pol's).
        let mut replica: Option<Box<dyn Policy>> = if p.train.batch_parts == 2 { Some(trained.load_on(&il_dir, "policy", device)?) } else { None };
        let mut value = ValueNet::new(cfg.obs_dim, &p.value, seed)?;
        value.to_device(device);

        let data_dir = job.input("flight_rollouts")?;
        let spec = FlightSpec::read(data_dir)?;
        let body = spec.build_body(&flypipe_sim::flygym_data_dir(&job.project_dir)?)?;
        let data_source = trained.data_source(flypipe_sim::flight::spec::DATA_SOURCE)?;
        let episodes = flypipe_dataset::read_episodes(&data_dir.join("episodes.parquet"))?;
        let tasks = flight::commands(&episodes);
        // Held out: neither the rollouts' nor PPO's episodes share a seed with the evaluation.
        let list = p.eval.list(&tasks);
        let used: std::collections::BTreeSet<u64> = episodes.iter().map(|e| e.seed as u64).collect();
        let episode_seed = p.episode_seed.wrapping_add(seed);
        let (lo, hi) = (episode_seed.wrapping_mul(1_000_003), episode_seed.wrapping_mul(1_000_003).wrapping_add(1 << 32));
        if let Some((_, s)) = list.iter().find(|(_, s)| used.contains(s) || (lo..hi).contains(s)) {
            bail!("flight_ppo.params.eval.seed: episode seed {s} is also a rollouts or a PPO training seed; move eval.seed or episode_seed");
        }
        let num_envs = p.eval.num_envs.max(1);
        let before = flight::fly(&body, &spec, Some(pol.as_mut()), &list, num_envs)?;
        let sb = flight::score(&before);
        eprintln!("{tag}: IL policy: success {:.2}, horizon heading error {:.1} deg", sb.survival, sb.horizon_angle_error_deg);

        let scratch = &job.scratch_dir;
        let ckpt_dir = scratch.join("checkpoints");
        let resume_key = job_setup::resume_key(job)?;
        let stop_after_segment = job_setup::stop_after(STOP_ENV, "a segment")?;
        let opts = TrainOptions { checkpoint_dir: Some(&ckpt_dir), resume_dir: Some(scratch), resume_key, stop_after_segment };
        let mut make_env = || -> Result<Box<dyn VecEnvironment + '_>> { Ok(Box::new(FlightVecEnv::new(&body, &spec, tasks.clone(), p.train.num_envs, episode_seed)?)) };
        let t1 = Instant::now();
        let report = ppo::train(
            Models { policy: pol.as_mut(), value: &mut value, reference: reference.as_mut().map(|b| b.as_mut() as &mut dyn Policy), replica: replica.as_mut().map(|b| b.as_mut() as &mut dyn Policy) },
            &p.train,
            seed,
            &mut make_env,
            &opts,
            &mut |u| {
                eprintln!(
                    "update {:4}  steps {:7}  episodes {:3}  return {:8.3}  length {:6.1}  pi {:8.4}  v {:8.4}  kl {:.4}  clip {:.3}  ev {:6.3}  {:5.0} steps/s",
                    u.iteration, u.env_steps, u.episodes, u.mean_return, u.mean_length, u.policy_loss, u.value_loss, u.approx_kl, u.clipfrac, u.explained_variance, u.steps_per_s
                )
            },
            &mut |m| eprintln!("{tag}: {m}"),
        )?;
        let train_s = t1.elapsed().as_secs_f64();
        let after = flight::fly(&body, &spec, Some(pol.as_mut()), &list, num_envs)?;
        let expert = flight::fly(&body, &spec, None, &list, num_envs)?;
        let (sa, se) = (flight::score(&after), flight::score(&expert));
        eprintln!("{tag}: after PPO: success {:.2}, horizon heading error {:.1} deg; the expert: {:.2}, {:.1} deg", sa.survival, sa.horizon_angle_error_deg, se.survival, se.horizon_angle_error_deg);

        let out = job.out_dir();
        checkpoint::save(pol.as_ref(), out, "policy")?;
        value.save(&out.join("value.safetensors"))?;
        flypipe_rl::logs::write(out, &report.updates, &report.episodes)?;
        flight::write_trajectories(&out.join("trajectories.parquet"), &[("policy", &after), ("expert", &expert)])?;
        write_json(&out.join("closed_loop.json"), &json!({"before": before, "policy": after, "expert": expert}))?;
        let env_steps = report.updates.last().map(|u| u.env_steps).unwrap_or(0.0);
        let horizon_distance = |r: &[flight::FlightRun]| r.iter().map(|r| r.horizon_distance_mm).sum::<f64>() / r.len().max(1) as f64;
        write_json(&out.join("flight_ppo.json"), &json!({
            "model": name, "seed": seed, "data_source": data_source, "device": p.device, "train": p.train, "value": p.value, "eval": p.eval,
            "env_steps": env_steps, "updates": report.updates.len(), "horizon_steps": spec.task.steps(spec.body.timestep).2,
            "closed_loop": {"before": flight::by_command(&before), "policy": flight::by_command(&after), "expert": flight::by_command(&expert)},
        }))?;
        job.write_metrics(&json!({
            "data_source": data_source, "model": name, "seed": seed, "device": p.device, "env_steps": env_steps, "updates": report.updates.len(),
            "resumed_from_segment": report.resumed_from, "train_wall_s": train_s, "steps_per_s": env_steps / train_s.max(1e-9),
            "success_before": sb.survival, "success_after": sa.survival, "expert_success": se.survival,
            "horizon_heading_error_before_deg": sb.horizon_angle_error_deg, "horizon_heading_error_after_deg": sa.horizon_angle_error_deg,
            "horizon_distance_before_mm": horizon_distance(&before), "horizon_distance_after_mm": horizon_distance(&after),
            "timing_per_update": flypipe_rl::logs::timing_json(&report.updates),
        }))
    })
}
