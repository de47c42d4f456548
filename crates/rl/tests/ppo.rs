//! The PPO loop on the memory task (tests/common): the re-run reproduces the rollout, a
//! killed run resumes to the same result, non-finite input stops it, and the recurrent FlyGM
//! beats a feed-forward MLP where memory is needed.

mod common;

use common::*;
use flypipe_nn::critic::ValueNet;
use flypipe_nn::{checkpoint, models, Policy};
use flypipe_rl::env::VecEnvironment;
use flypipe_rl::logs::UpdateLog;
use flypipe_rl::{train, Models, PpoParams, Report, TrainOptions};
use tch::Tensor;

fn build(flygm: bool, seed: u64) -> (Box<dyn Policy>, ValueNet) {
    let cfg = if flygm { flygm_cfg(MEM_OBS, 1) } else { mlp_cfg(MEM_OBS, 1) };
    let g = flygm.then(|| graph(40, 3));
    (models::build(&cfg, g, seed).unwrap(), ValueNet::new(MEM_OBS, &value_cfg(), seed).unwrap())
}

fn run(pol: &mut dyn Policy, value: &mut ValueNet, p: &PpoParams, seed: u64, opts: &TrainOptions) -> anyhow::Result<Report> {
    run_len(pol, value, p, seed, opts, 4)
}

/// [`run`] on memory episodes of `len` steps.
fn run_len(pol: &mut dyn Policy, value: &mut ValueNet, p: &PpoParams, seed: u64, opts: &TrainOptions, len: usize) -> anyhow::Result<Report> {
    let n = p.num_envs;
    let mut make = || -> anyhow::Result<Box<dyn VecEnvironment>> { Ok(Box::new(MemoryEnv::new(n, len, seed * 1000))) };
    train(Models { policy: pol, value, reference: None, replica: None }, p, seed, &mut make, opts, &mut |_| {}, &mut |_| {})
}

/// Mean reward per step of the deterministic policy over 64 fresh episodes.
fn evaluate(pol: &mut dyn Policy) -> f64 {
    let mut env = MemoryEnv::new(64, 4, 99);
    pol.reset();
    let mut sum = 0.0;
    tch::no_grad(|| {
        for _ in 0..4 {
            let obs = Tensor::from_slice(&env.observe()).view([64, MEM_OBS as i64]);
            let g = pol.step(&obs);
            let a = Vec::<f32>::try_from(g.mean.flatten(0, -1)).unwrap();
            let tr = env.step(&a).unwrap();
            sum += tr.reward.iter().map(|&r| r as f64).sum::<f64>();
        }
    });
    pol.reset();
    sum / (64.0 * 4.0)
}

fn timing_free(u: &UpdateLog) -> Vec<f64> {
    let mut r = u.to_row();
    let cols = UpdateLog::COLUMNS;
    for (k, c) in cols.iter().enumerate() {
        if matches!(*c, "steps_per_s" | "t_physics_s" | "t_inference_s" | "t_update_s") {
            r[k] = 0.0;
        }
    }
    r
}

/// Every iteration's first minibatch re-runs stored sequences (from stored chunk-start states,
/// with resets inside the chunks: episodes of 4 steps, chunks of 8 and 16 steps) before any
/// update of that iteration: the ratio must be 1 up to float rounding. The normaliser keeps
/// updating between iterations (update_obs_norm), so drift would show here.
#[test]
fn the_first_minibatch_reproduces_the_rollout() {
    for (flygm, seq_len) in [(true, 8), (true, 16), (false, 8)] {
        let (mut pol, mut value) = build(flygm, 0);
        let p = PpoParams { iterations: 4, seq_len, ..ppo_params(4) };
        let r = run(pol.as_mut(), &mut value, &p, 0, &TrainOptions::default()).unwrap();
        for u in &r.updates {
            assert!(u.first_ratio_max_dev < 1e-5, "flygm {flygm}, seq_len {seq_len}, iteration {}: |ratio - 1| up to {}", u.iteration, u.first_ratio_max_dev);
        }
    }
    // One minibatch over one chunk: the re-run batch is the rollout's batch reordered, and the
    // ratio is 1 to the last bit or nearly.
    let (mut pol, mut value) = build(true, 1);
    let p = PpoParams { iterations: 2, rollout_steps: 8, seq_len: 8, minibatches: 1, ..ppo_params(2) };
    let r = run(pol.as_mut(), &mut value, &p, 1, &TrainOptions::default()).unwrap();
    assert!(r.updates[0].first_ratio_max_dev < 1e-6, "{}", r.updates[0].first_ratio_max_dev);
}

/// The target-KL stop acts within an epoch: with a tiny target every actor iteration ends at
/// its second minibatch (the first one's policy is the collecting one, KL 0, and is applied),
/// so one epoch is started; off, every epoch runs.
#[test]
fn the_target_kl_stop_ends_the_update_at_the_first_minibatch_past_it() {
    let (mut a, mut va) = build(false, 3);
    let tight = PpoParams { target_kl: 1e-12, ..ppo_params(3) };
    let r = run(a.as_mut(), &mut va, &tight, 3, &TrainOptions::default()).unwrap();
    assert!(r.updates.iter().all(|u| u.epochs == 1.0 && u.approx_kl > 1e-12), "{:?}", r.updates.iter().map(|u| (u.epochs, u.approx_kl)).collect::<Vec<_>>());
    let (mut b, mut vb) = build(false, 3);
    let off = PpoParams { target_kl: 0.0, ..ppo_params(3) };
    let r = run(b.as_mut(), &mut vb, &off, 3, &TrainOptions::default()).unwrap();
    assert!(r.updates.iter().all(|u| u.epochs == off.epochs as f64));
}

/// Episodes run on across segment boundaries: with 7-step episodes and 48 steps per segment,
/// every logged episode ends by its time limit at 7 steps and each environment completes
/// floor(96 / 7) = 13 of them in two segments (cut at the boundary, it would be 2 x 6).
#[test]
fn episodes_cross_segment_boundaries() {
    let p = PpoParams { iterations: 6, segment_iterations: 3, ..ppo_params(6) };
    let (mut a, mut va) = build(true, 5);
    let r = run_len(a.as_mut(), &mut va, &p, 5, &TrainOptions::default(), 7).unwrap();
    assert!(r.episodes.iter().all(|e| e.length == 7 && e.reason == "time_limit"), "an episode cut short");
    assert_eq!(r.episodes.len(), 13 * p.num_envs);
}

/// Killed after its first segment, in the middle of every environment's episode (7-step
/// episodes, 48 steps per segment), and rerun, the run ends where an uninterrupted one does:
/// the same logs (timings aside) and the same weights; the recurrent FlyGM's state and the
/// running episodes are carried through the snapshot.
#[test]
fn resume_after_a_stop_equals_the_straight_run() {
    let p = PpoParams { iterations: 6, segment_iterations: 3, ..ppo_params(6) };
    let (mut a, mut va) = build(true, 5);
    let straight = run_len(a.as_mut(), &mut va, &p, 5, &TrainOptions::default(), 7).unwrap();

    let dir = tempfile::tempdir().unwrap();
    let (mut b, mut vb) = build(true, 5);
    let opts = TrainOptions { resume_dir: Some(dir.path()), resume_key: "test".into(), stop_after_segment: Some(0), ..Default::default() };
    let err = run_len(b.as_mut(), &mut vb, &p, 5, &opts, 7).unwrap_err();
    assert!(format!("{err:#}").contains("stopped after segment 0"));
    // A fresh process: new models from the same seed, then the resume.
    let (mut c, mut vc) = build(true, 5);
    let opts = TrainOptions { stop_after_segment: None, ..opts };
    let resumed = run_len(c.as_mut(), &mut vc, &p, 5, &opts, 7).unwrap();
    assert_eq!(resumed.resumed_from, Some(1));
    assert_eq!(resumed.updates.len(), straight.updates.len());
    for (x, y) in straight.updates.iter().zip(&resumed.updates) {
        let (x, y) = (timing_free(x), timing_free(y));
        for k in 0..x.len() {
            assert!(x[k] == y[k] || (x[k].is_nan() && y[k].is_nan()), "column {}: {} vs {}", UpdateLog::COLUMNS[k], x[k], y[k]);
        }
    }
    // (NaN angle errors: this task has no heading, so compare bit patterns.)
    let bits = |r: &Report| r.episodes.iter().map(|e| (e.iteration, e.env, e.ret.to_bits(), e.length, e.angle_error_deg.to_bits(), e.reason.clone())).collect::<Vec<_>>();
    assert_eq!(bits(&straight), bits(&resumed));
    let (ta, tc) = (checkpoint::named_tensors(a.as_ref()), checkpoint::named_tensors(c.as_ref()));
    for ((ka, xa), (_, xc)) in ta.iter().zip(&tc) {
        assert!(xa.equal(xc), "{ka} differs after the resume");
    }
    let (wa, wc) = (va.named_tensors(), vc.named_tensors());
    for ((k, x), (_, y)) in wa.iter().zip(&wc) {
        assert!(x.equal(y), "{k} differs after the resume");
    }
    // A foreign snapshot (another key) is ignored, not used.
    let (mut d, mut vd) = build(true, 5);
    let mut notes = vec![];
    let n = p.num_envs;
    let mut make = || -> anyhow::Result<Box<dyn VecEnvironment>> { Ok(Box::new(MemoryEnv::new(n, 4, 5 * 1000))) };
    let opts = TrainOptions { resume_dir: Some(dir.path()), resume_key: "other".into(), ..Default::default() };
    let r = train(Models { policy: d.as_mut(), value: &mut vd, reference: None, replica: None }, &PpoParams { iterations: 1, ..p.clone() }, 5, &mut make, &opts, &mut |_| {}, &mut |m| notes.push(m.to_string())).unwrap();
    assert_eq!(r.resumed_from, None);
    assert!(notes.iter().any(|m| m.contains("ignoring")), "{notes:?}");
}

/// An environment that returns a NaN observation stops the run with the update and the last
/// good checkpoint named.
#[test]
fn a_non_finite_observation_stops_the_run() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static STEPS: AtomicUsize = AtomicUsize::new(0);
    struct Bad(MemoryEnv);
    impl VecEnvironment for Bad {
        fn num_envs(&self) -> usize {
            self.0.num_envs()
        }
        fn obs_dim(&self) -> usize {
            self.0.obs_dim()
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn observe(&self) -> Vec<f32> {
            self.0.observe()
        }
        fn step(&mut self, a: &[f32]) -> anyhow::Result<flypipe_rl::Transition> {
            let k = STEPS.fetch_add(1, Ordering::SeqCst) + 1;
            let mut t = self.0.step(a)?;
            if k == 40 {
                t.obs[4] = f32::NAN;
            }
            Ok(t)
        }
        fn carry(&self) -> anyhow::Result<flypipe_rl::env::EnvCarry> {
            self.0.carry()
        }
        fn restore(&mut self, c: &flypipe_rl::env::EnvCarry) -> anyhow::Result<()> {
            self.0.restore(c)
        }
    }
    let (mut pol, mut value) = build(false, 0);
    let p = PpoParams { segment_iterations: 1, ..ppo_params(4) };
    let dir = tempfile::tempdir().unwrap();
    let mut make = || -> anyhow::Result<Box<dyn VecEnvironment>> { Ok(Box::new(Bad(MemoryEnv::new(16, 4, 0)))) };
    let opts = TrainOptions { checkpoint_dir: Some(dir.path()), ..Default::default() };
    // 16 steps per iteration, one iteration per segment (a checkpoint after each): the 40th
    // step overall is in iteration 3, after the checkpoint of iteration 2.
    let err = train(Models { policy: pol.as_mut(), value: &mut value, reference: None, replica: None }, &p, 0, &mut make, &opts, &mut |_| {}, &mut |_| {}).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("update 3") && msg.contains("not finite") && msg.contains("it00002"), "{msg}");
}

/// sb3-contrib's memory test, here: after the same PPO budget the recurrent FlyGM scores
/// clearly above a feed-forward MLP, which cannot beat "always 0" (reward -1 per step).
#[test]
fn recurrent_flygm_beats_a_feed_forward_model_on_the_memory_task() {
    let p = ppo_params(60);
    let mut scores = vec![];
    for flygm in [true, false] {
        let (mut pol, mut value) = build(flygm, 0);
        let before = evaluate(pol.as_mut());
        run(pol.as_mut(), &mut value, &p, 0, &TrainOptions::default()).unwrap();
        let after = evaluate(pol.as_mut());
        eprintln!("flygm {flygm}: mean reward per step {before:.3} -> {after:.3}");
        scores.push(after);
    }
    let (flygm, mlp) = (scores[0], scores[1]);
    // The best a feed-forward policy can do is -0.75 per step (0 at t = 0, then -1 x 3).
    assert!(mlp < -0.7, "the MLP cannot remember, yet scored {mlp}");
    assert!(flygm > mlp + 0.3, "FlyGM {flygm} vs MLP {mlp}");
}

/// [`run`] with a replica for `batch_parts: 2` (built from another seed, so that weights it
/// did not take from the policy would show).
fn run_parts<'a>(pol: &'a mut dyn Policy, value: &'a mut ValueNet, rep: Option<&'a mut dyn Policy>, p: &PpoParams, seed: u64) -> anyhow::Result<Report> {
    let n = p.num_envs;
    let mut make = || -> anyhow::Result<Box<dyn VecEnvironment>> { Ok(Box::new(MemoryEnv::new(n, 4, seed * 1000))) };
    train(Models { policy: pol, value, reference: None, replica: rep }, p, seed, &mut make, &TrainOptions::default(), &mut |_| {}, &mut |_| {})
}

/// The largest absolute difference between two policies' parameters (same names).
fn max_param_diff(a: &dyn Policy, b: &dyn Policy) -> f64 {
    let vb = b.var_store().variables();
    a.var_store().variables().iter().map(|(k, t)| (t - &vb[k]).abs().max().double_value(&[])).fold(0.0, f64::max)
}

/// Each minibatch's policy re-run and backward in two parts on two threads (`batch_parts: 2`)
/// is the one-part minibatch rounded differently: on one update of one minibatch (16 FlyGM
/// sequences with resets inside them, advantages normalised over the whole minibatch) the
/// losses, the KL estimate and the gradient norm agree within 1e-5 and the updated weights
/// within 1e-6; over three iterations of four epochs the re-run still reproduces each rollout
/// (ratio 1) and two runs in two parts give the same bytes. Bad set-ups are refused by name.
#[test]
fn two_batch_parts_are_one_batch_rounded_differently() {
    let one = PpoParams { iterations: 1, epochs: 1, minibatches: 1, rollout_steps: 8, ..ppo_params(1) };
    let two = PpoParams { batch_parts: 2, ..one.clone() };
    let (mut a, mut va) = build(true, 0);
    let ra = run_parts(a.as_mut(), &mut va, None, &one, 0).unwrap();
    let (mut b, mut vb) = build(true, 0);
    let (mut rep, _) = build(true, 99);
    let rb = run_parts(b.as_mut(), &mut vb, Some(rep.as_mut()), &two, 0).unwrap();
    let (ua, ub) = (&ra.updates[0], &rb.updates[0]);
    for (name, x, y) in [("policy_loss", ua.policy_loss, ub.policy_loss), ("value_loss", ua.value_loss, ub.value_loss), ("entropy", ua.entropy, ub.entropy), ("approx_kl", ua.approx_kl, ub.approx_kl), ("actor_grad_norm", ua.actor_grad_norm, ub.actor_grad_norm), ("critic_grad_norm", ua.critic_grad_norm, ub.critic_grad_norm)] {
        assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{name}: one part {x}, two parts {y}");
    }
    assert!(ua.actor_grad_norm > 0.0, "the actor was updated");
    let d = max_param_diff(a.as_ref(), b.as_ref());
    assert!(d < 1e-6, "the weights after one update differ by {d}");
    let (c0, _) = build(true, 0);
    assert!(max_param_diff(a.as_ref(), c0.as_ref()) > 1e-5, "the update moved the weights");

    let long = PpoParams { batch_parts: 2, ..ppo_params(3) };
    let mut ends = Vec::new();
    for _ in 0..2 {
        let (mut b, mut vb) = build(true, 0);
        let (mut rep, _) = build(true, 99);
        let r = run_parts(b.as_mut(), &mut vb, Some(rep.as_mut()), &long, 0).unwrap();
        for u in &r.updates {
            assert!(u.first_ratio_max_dev < 1e-5, "iteration {}: |ratio - 1| up to {}", u.iteration, u.first_ratio_max_dev);
        }
        ends.push(b);
    }
    assert_eq!(max_param_diff(ends[0].as_ref(), ends[1].as_ref()), 0.0, "two runs in two parts differ");

    let (mut b, mut vb) = build(true, 0);
    let err = run_parts(b.as_mut(), &mut vb, None, &two, 0).unwrap_err();
    assert!(format!("{err:#}").contains("needs a replica"), "{err:#}");
    let err = run_parts(b.as_mut(), &mut vb, None, &PpoParams { batch_parts: 3, ..one.clone() }, 0).unwrap_err();
    assert!(format!("{err:#}").contains("batch_parts is 1 or 2"), "{err:#}");
    let (mut rep, _) = build(true, 99);
    let err = run_parts(b.as_mut(), &mut vb, Some(rep.as_mut()), &PpoParams { kl_to_il: 0.1, ..two.clone() }, 0).unwrap_err();
    assert!(format!("{err:#}").contains("kl_to_il"), "{err:#}");
}
