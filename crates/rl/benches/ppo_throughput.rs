//! PPO throughput on the walking body: environment steps per second of `flypipe_rl::ppo::train`
//! with the demo profile's loop sizes (8 environments x 64 steps per iteration, chunks of 16,
//! 4 epochs x 4 minibatches), for the demo-size FlyGM (synthetic 2,000-neuron graph, C = 32,
//! K = 4) and the MLP (4 x 512), with the environments stepped on 1 and on 2 threads
//! (libtorch on one thread, as the stage runs it), alternating `FLYPIPE_BENCH_ROUNDS` times
//! (default 2); FlyGM at each `batch_parts` of `FLYPIPE_BENCH_PARTS` (default `1,2`: each
//! minibatch's policy re-run and backward in one part or in two on two threads), the MLP at 1. It
//! prints, per run, steps/s and the split physics / inference / update, the load average and the
//! share of the machine's CPU time the hypervisor stole.
//!
//! `cargo bench -p flypipe-rl --bench ppo_throughput`
//!
//! The policies are freshly initialised (no IL), so their episodes are short and the body
//! flails: the physics share is higher than with a trained policy (the stage's metrics,
//! `timing_per_update`, give the figures for trained ones). The drive map of the teacher is
//! the calibrate stage's toy grid.

use flypipe_connectome::pipeline::{self, ConnectomeParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_nn::critic::{ValueConfig, ValueNet};
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, Update};
use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::models;
use flypipe_nn::policy::{Descriptors, ModelConfig, PolicyConfig, Topology};
use flypipe_nn::schedule::LrSchedule;
use flypipe_rl::env::VecEnvironment;
use flypipe_rl::{train, Models, PpoParams, TrainOptions};
use flypipe_sim::calibrate::{measure, DriveMap, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{EpisodeConfig, StartKind};
use flypipe_sim::start_bank::{BankConfig, BankEpisodes, StartBank};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::vec_env::{sample_task, AutoReset, Task, VecEnv};
use flypipe_sim::walk::{obs_layout, Command, WalkConfig};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;
use std::sync::Arc;

/// `(total, steal)` jiffies of all CPUs from /proc/stat.
fn cpu_jiffies() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let f: Vec<u64> = s.lines().next().unwrap_or("").split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect();
    (f.iter().sum(), f.get(7).copied().unwrap_or(0))
}

fn policy_cfg(model: &str, obs: usize, act: usize) -> PolicyConfig {
    let m = match model {
        "flygm" => ModelConfig::Flygm(FlyGmConfig {
            channels: 32,
            rounds: 4,
            enc_dim: 32,
            descriptors: Descriptors::PerNeuron,
            descriptor_dim: 16,
            psi_hidden: vec![32],
            psi_output: PsiOutput::Tanh,
            psi_weights: flypipe_nn::flygm::PsiWeights::Tied,
            update: Update::Replace,
            inject: Inject::Once,
            dec_hidden: vec![256],
            init: LayerInit::He,
            weights: Weights::Weighted,
            topology: Topology::Connectome,
            operator: flypipe_nn::graph::OperatorScale::AsStored,
        }),
        _ => ModelConfig::Mlp(MlpConfig { hidden: vec![512; 4] }),
    };
    PolicyConfig { obs_dim: obs, act_dim: act, norm_clip: 10.0, norm_eps: 1e-8, min_std: 1e-3, blind: vec![], model: m }
}

/// The demo profile's loop sizes (pipeline.yaml `ppo.train`), two iterations, no warm-up.
fn params() -> PpoParams {
    PpoParams {
        num_envs: 8,
        rollout_steps: 64,
        seq_len: 16,
        iterations: 2,
        segment_iterations: 2,
        epochs: 4,
        minibatches: 4,
        gamma: 0.99,
        gae_lambda: 0.95,
        clip: 0.2,
        value_clip: 0.0,
        vf_coef: 0.5,
        ent_coef: 0.0,
        norm_adv: true,
        max_grad_norm: 0.5,
        actor_lr: 1e-4,
        critic_lr: 1e-3,
        weight_decay: 0.0,
        decay_on: flypipe_nn::optim::DecayOn::Weights,
        lr_schedule: LrSchedule::Constant,
        plateau_factor: 0.5,
        plateau_patience: 5,
        plateau_threshold: 1e-4,
        min_lr: 0.0,
        target_kl: 0.0,
        critic_warmup: 0,
        kl_to_il: 0.0,
        norm_reward: true,
        reward_clip: 10.0,
        update_obs_norm: true,
        batch_parts: 1,
    }
}

fn main() -> anyhow::Result<()> {
    flypipe_nn::memory::keep_freed_memory();
    tch::set_num_threads(1);
    let rounds: usize = std::env::var("FLYPIPE_BENCH_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root)?;
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast())?;
    let steps = PreprogrammedSteps::load(&dir)?;
    let (ex, ep, gains, walk) = (ExpertConfig::default(), EpisodeConfig::default(), TrackingGains::default(), WalkConfig::default());
    // The teacher's drive map: the calibrate stage's toy grid.
    let (ms, ds) = (vec![0.6, 1.2], vec![0.0, 0.6]);
    let cells: Vec<(f64, f64)> = ms.iter().flat_map(|&m| ds.iter().map(move |&d| (m, d))).collect();
    let pts = flypipe_sim::par::par_map(cells.len(), 2, |i| measure(&fly, &steps, &walk, &ex, &ep, cells[i].0, cells[i].1, 60, i as u64));
    let inverse = DriveMap::new(12.0, ms, ds, pts)?.inverse();
    let cmds = [Command { v: 10.0, psi: 0.0 }, Command { v: 8.0, psi: 1.5 }];
    let bank = Arc::new(StartBank::build(&fly, &steps, &ex, &ep, &walk, &inverse, &gains, &cmds, &BankConfig { per_command: 8, spacing: 10, seed: 0, episodes: BankEpisodes::One }, 2)?);
    let tasks: Vec<Task> = cmds.iter().flat_map(|&cmd| [StartKind::Rest, StartKind::Walking].map(|start| Task::new(cmd, start))).collect();
    let l = fly.layout();
    let (obs, act) = (obs_layout(&walk, l.n_joints(), l.n_adhesion()).iter().map(|b| b.1).sum::<usize>(), l.n_action());

    // The demo graph (synthetic, 2,000 neurons), built once into the bench's folder.
    let groot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("flypipe-rl-graph-2000");
    let gdir = groot.join("connectome");
    if !gdir.join("w.csr.safetensors").exists() {
        let p = SyntheticParams { neurons: 2000, formats: vec![Format::Feather], feather_compression: FeatherCompression::Lz4, ..Default::default() };
        pipeline::synthetic_stage(&groot.join("synthetic"), &p)?;
        pipeline::connectome_stage(&groot.join("synthetic"), &gdir, &ConnectomeParams::default())?;
    }
    println!("PPO throughput: 8 envs x 64 steps per iteration, 2 iterations per run, libtorch 1 thread; obs {obs}, act {act}; FlyGM on a SYNTHETIC stand-in graph (2,000 neurons, not FlyWire), fresh (untrained) policies");
    let parts_list: Vec<usize> = std::env::var("FLYPIPE_BENCH_PARTS").ok().map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect()).unwrap_or_else(|| vec![1, 2]);
    // FlyGM at each batch_parts (its update is half an iteration); the MLP at 1 (its update is ~1 s).
    let runs: Vec<(&str, usize)> = parts_list.iter().map(|&k| ("flygm", k)).chain([("mlp", 1)]).collect();
    for (model, parts) in runs {
        for round in 0..rounds {
            for threads in [1usize, 2] {
                let graph = (model == "flygm").then(|| ModelGraph::read(&gdir, Weights::Weighted)).transpose()?;
                let cfg = policy_cfg(model, obs, act);
                let mut replica = (parts == 2).then(|| models::build(&cfg, graph.as_ref().map(ModelGraph::shallow_copy), 1)).transpose()?;
                let mut pol = models::build(&cfg, graph, 0)?;
                let mut value = ValueNet::new(obs, &ValueConfig { hidden: vec![512, 512, 256], layer_norm: true }, 0)?;
                let p = PpoParams { batch_parts: parts, ..params() };
                let mut make_env = || -> anyhow::Result<Box<dyn VecEnvironment + '_>> {
                    let seed = 7;
                    let mut v = VecEnv::new(&fly, steps.clone(), ex.clone(), inverse.clone(), gains.clone(), bank.clone(), walk.clone(), p.num_envs, threads, true, AutoReset::Sample { tasks: tasks.clone(), seed })?;
                    let first: Vec<(Task, u64)> = (0..p.num_envs).map(|i| sample_task(&tasks, seed ^ 1, i, 0)).collect();
                    v.reset_all(&first.iter().map(|f| f.0.clone()).collect::<Vec<_>>(), &first.iter().map(|f| f.1).collect::<Vec<_>>())?;
                    Ok(Box::new(v))
                };
                let (c0, s0) = cpu_jiffies();
                let t = std::time::Instant::now();
                let r = train(Models { policy: pol.as_mut(), value: &mut value, reference: None, replica: replica.as_mut().map(|r| r.as_mut() as &mut dyn flypipe_nn::Policy) }, &p, 0, &mut make_env, &TrainOptions::default(), &mut |_| {}, &mut |_| {})?;
                let wall = t.elapsed().as_secs_f64();
                let (c1, s1) = cpu_jiffies();
                let steal = (s1 - s0) as f64 / (c1 - c0).max(1) as f64;
                let sum = |f: fn(&flypipe_rl::logs::UpdateLog) -> f64| r.updates.iter().map(f).sum::<f64>();
                let steps_done = r.updates.last().map(|u| u.env_steps).unwrap_or(0.0);
                let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
                println!(
                    "{model:5} parts {parts} round {round} env threads {threads}: {:6.1} env steps/s  (physics {:5.1} s, inference {:4.1} s, update {:5.1} s of {:5.1} s; {} episodes ended; load {}, steal {:.0}%)",
                    steps_done / wall,
                    sum(|u| u.t_physics_s),
                    sum(|u| u.t_inference_s),
                    sum(|u| u.t_update_s),
                    wall,
                    r.episodes.len(),
                    load.split_whitespace().next().unwrap_or("?"),
                    steal * 100.0
                );
            }
        }
    }
    Ok(())
}
