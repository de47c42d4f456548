//! The start bank and the vector environment: bank states are run_episode's starts, the expert
//! drives the VecEnv, thread-count independence, terminated vs truncated, auto-reset, inactive
//! envs, and cheap, deterministic resets.
//!
//! One set-up (body, steps, a 2 x 2 drive map measured the way the `calibrate` stage does at
//! its toy size, and a small bank) is shared by every test.

use flypipe_sim::calibrate::{measure, DriveInverse, DriveMap, TrackingGains};
use flypipe_sim::expert::{ExpertConfig, PhaseSource};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::start_bank::{held_out_seed, BankConfig, BankEpisodes, StartBank};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::vec_env::{sample_task, AutoReset, StepOut, Task, VecEnv};
use flypipe_sim::walk::{ClockObs, Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

struct Setup {
    fly: NeuroMechFly,
    steps: PreprogrammedSteps,
    inverse: DriveInverse,
    bank: Arc<StartBank>,
}

const STRAIGHT: Command = Command { v: 10.0, psi: 0.0 };
const TURN: Command = Command { v: 8.0, psi: 1.5 };
const PER_COMMAND: usize = 3;
const SPACING: usize = 10;
const BANK_SEED: u64 = 11;

fn walk() -> WalkConfig {
    WalkConfig::default()
}

fn setup() -> &'static Setup {
    static S: OnceLock<Setup> = OnceLock::new();
    S.get_or_init(|| {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
        let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).unwrap();
        let steps = PreprogrammedSteps::load(&dir).unwrap();
        // The calibrate stage's toy grid: m in {0.6, 1.2}, delta in {0, 0.6}, 60 steps each.
        let (ms, ds) = (vec![0.6, 1.2], vec![0.0, 0.6]);
        let cells: Vec<(f64, f64)> = ms.iter().flat_map(|&m| ds.iter().map(move |&d| (m, d))).collect();
        let ep = EpisodeConfig::default();
        let points = flypipe_sim::par::par_map(cells.len(), 2, |i| {
            measure(&fly, &steps, &walk(), &ExpertConfig::default(), &ep, cells[i].0, cells[i].1, 60, i as u64)
        });
        let inverse = DriveMap::new(12.0, ms, ds, points).unwrap().inverse();
        let bank = StartBank::build(
            &fly, &steps, &ExpertConfig::default(), &ep, &walk(), &inverse, &TrackingGains::default(),
            &[STRAIGHT, TURN], &BankConfig { per_command: PER_COMMAND, spacing: SPACING, seed: BANK_SEED, episodes: BankEpisodes::One }, 2,
        )
        .unwrap();
        Setup { fly, steps, inverse, bank: Arc::new(bank) }
    })
}

fn venv(walk: WalkConfig, n: usize, threads: usize, teacher: bool, auto_reset: AutoReset) -> VecEnv<'static> {
    let s = setup();
    VecEnv::new(
        &s.fly, s.steps.clone(), ExpertConfig::default(), s.inverse.clone(), TrackingGains::default(),
        s.bank.clone(), walk, n, threads, teacher, auto_reset,
    )
    .unwrap()
}

fn row(v: &[f32], i: usize, dim: usize) -> &[f32] {
    &v[i * dim..(i + 1) * dim]
}

/// A seed whose walking pick is capture `k`.
fn seed_for_capture(k: usize) -> u64 {
    (0..).find(|&s| (Rng::new(s).next_u64() % PER_COMMAND as u64) as usize == k).unwrap()
}

/// Capture 0 of a bank command is run_episode's walking start at seed `BANK_SEED + command`, and
/// a rest pick is run_episode's rest start: the same first observation and the same first expert
/// label, bit for bit (the restore replays the last physics step, so derived quantities match).
#[test]
fn bank_starts_are_run_episodes_starts() {
    let s = setup();
    let ep = EpisodeConfig::default();
    let one = WalkConfig { episode_steps: 1, ..walk() };
    let gains = TrackingGains::default();
    let drive = Drive::Tracking(&s.inverse, &gains);
    let mut v = venv(walk(), 2, 1, true, AutoReset::Off);
    let k0 = seed_for_capture(0);
    v.reset(0, Task::new(TURN, StartKind::Walking), k0).unwrap();
    v.reset(1, Task::new(STRAIGHT, StartKind::Rest), 42).unwrap();
    let obs = v.observe_all();
    let labels = v.teacher_actions().unwrap();
    let (od, ad) = (v.obs_dim(), v.act_dim());
    let walking = run_episode(&s.fly, &s.steps, &one, &ExpertConfig::default(), &ep, TURN, drive, StartKind::Walking, BANK_SEED + 1);
    let rest = run_episode(&s.fly, &s.steps, &one, &ExpertConfig::default(), &ep, STRAIGHT, drive, StartKind::Rest, 42);
    assert_eq!(row(&obs, 0, od), &walking.obs[0][..], "walking start obs");
    assert_eq!(row(&labels, 0, ad), &walking.expert_mean[0][..], "walking start label");
    assert_eq!(row(&obs, 1, od), &rest.obs[0][..], "rest start obs");
    assert_eq!(row(&labels, 1, ad), &rest.expert_mean[0][..], "rest start label");
    assert_eq!(s.bank.len(), 2 * PER_COMMAND);
    assert_eq!(s.bank.commands(), &[STRAIGHT, TURN]);
    // Captures are SPACING control steps apart, at different gait phases.
    let (a, b) = (s.bank.entry(0, 0), s.bank.entry(0, 1));
    assert!((b.physics.time - a.physics.time - SPACING as f64 * 2e-3).abs() < 1e-9);
    assert_ne!(a.expert.cpg.phases, b.expert.cpg.phases);
    // Nearest command: |dv| cm/s + |dpsi| rad/s.
    assert_eq!(s.bank.nearest(Command { v: 9.0, psi: 0.2 }), 0);
    assert_eq!(s.bank.nearest(Command { v: 12.0, psi: 1.0 }), 1);
}

/// A held-out bank ([`BankEpisodes::PerState`]): every capture from its own expert episode,
/// seeded by `held_out_seed` (never a small training seed), capture 0 being run_episode's
/// walking start at that seed bit for bit; a task's `capture` index starts exactly that state,
/// distinct captures are distinct states, and an index beyond the bank is an error.
#[test]
fn a_held_out_bank_gives_each_start_its_own_expert_episode() {
    let s = setup();
    let cfg = BankConfig { per_command: 3, spacing: 4, seed: 7, episodes: BankEpisodes::PerState };
    let bank = Arc::new(
        StartBank::build(&s.fly, &s.steps, &ExpertConfig::default(), &EpisodeConfig::default(), &walk(), &s.inverse, &TrackingGains::default(), &[STRAIGHT, TURN], &cfg, 2).unwrap(),
    );
    let seeds = bank.source_seeds();
    assert_eq!(seeds.len(), 6);
    let mut uniq = seeds.clone();
    uniq.sort_unstable();
    uniq.dedup();
    assert_eq!(uniq.len(), 6, "one expert episode per capture: {seeds:?}");
    assert!(seeds.iter().all(|&x| x > 1 << 32), "hashed seeds, far from the training side's small ones: {seeds:?}");
    assert_eq!(seeds[3], held_out_seed(7, 3, 0), "capture 0 of command 1 is index 3, first try");
    // Capture 0 of TURN: run_episode's walking start at that seed.
    let gains = TrackingGains::default();
    let one = WalkConfig { episode_steps: 1, ..walk() };
    let walking = run_episode(&s.fly, &s.steps, &one, &ExpertConfig::default(), &EpisodeConfig::default(), TURN, Drive::Tracking(&s.inverse, &gains), StartKind::Walking, seeds[3]);
    let mut v = VecEnv::new(&s.fly, s.steps.clone(), ExpertConfig::default(), s.inverse.clone(), gains.clone(), bank.clone(), walk(), 3, 1, false, AutoReset::Off).unwrap();
    let od = v.obs_dim();
    let turn = Task::new(TURN, StartKind::Walking);
    let tasks: Vec<Task> = (0..3).map(|k| turn.clone().with_capture(k)).collect();
    v.reset_all(&tasks, &[5, 5, 5]).unwrap();
    let obs = v.observe_all();
    assert_eq!(row(&obs, 0, od), &walking.obs[0][..], "capture 0 = run_episode's walking start at its seed");
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        assert_ne!(row(&obs, i, od), row(&obs, j, od), "captures {i} and {j} start alike");
    }
    // Capture k at warm-up + k x spacing control steps.
    assert!((bank.entry(1, 2).physics.time - bank.entry(1, 0).physics.time - 8.0 * 2e-3).abs() < 1e-9);
    let err = v.reset(0, turn.with_capture(3), 5).unwrap_err();
    assert!(format!("{err:#}").contains("walking start 3 asked of a bank with 3 per command"), "{err:#}");
}

/// A VecEnv carried mid-episode and restored into a fresh one (as PPO's resume does across a
/// segment boundary) continues exactly: the same observations, rewards, ends and auto-resets,
/// bit for bit; a carry whose observation does not match the replay is refused.
#[test]
fn a_carried_vec_env_continues_its_episodes_bit_for_bit() {
    let tasks = vec![Task::new(STRAIGHT, StartKind::Walking), Task::new(TURN, StartKind::Rest)];
    let auto = AutoReset::Sample { tasks: tasks.clone(), seed: 3 };
    let w = WalkConfig { episode_steps: 30, ..walk() };
    let mut a = venv(w.clone(), 2, 2, true, auto.clone());
    a.reset_all(&tasks, &[1, 2]).unwrap();
    let ad = a.act_dim();
    let action = |t: usize| -> Vec<f32> { (0..2 * ad).map(|k| (((t * 31 + k * 7) % 13) as f32 / 13.0 - 0.5) * 0.2).collect() };
    for t in 0..45 {
        a.step(&action(t)).unwrap();
    }
    let carry = a.carry();
    assert!(carry.slots.iter().all(|c| c.active && c.episodes >= 2), "every env in its second episode or later: {:?}", carry.slots);
    assert!(carry.slots.iter().any(|c| c.steps > 0), "{:?}", carry.slots);
    let mut b = venv(w.clone(), 2, 1, true, auto.clone());
    b.restore(&carry).unwrap();
    assert_eq!(b.observe_all(), a.observe_all());
    for t in 45..80 {
        let (x, y) = (a.step(&action(t)).unwrap(), b.step(&action(t)).unwrap());
        assert_eq!(x.obs, y.obs, "step {t}");
        assert_eq!((x.reward, x.terminated, x.truncated), (y.reward, y.terminated, y.truncated), "step {t}");
        assert_eq!(x.teacher, y.teacher, "step {t}");
    }
    assert_eq!((b.episodes(0), b.episodes(1)), (a.episodes(0), a.episodes(1)), "the auto-reset stream went on from the carried count");
    assert!(a.episodes(0) >= 3, "an auto-reset after the restore");
    let mut bad = a.carry();
    bad.obs[5] += 1.0;
    let mut c = venv(w, 2, 1, true, auto);
    let err = c.restore(&bad).unwrap_err().to_string();
    assert!(err.contains("env 0's observation 5"), "{err}");
}

/// The expert drives the VecEnv (its labels fed back as the actions): walking starts survive a
/// 0.4 s episode and walk forward; the applied actions are the labels.
#[test]
fn expert_drives_walking_starts_forward() {
    let w = WalkConfig { episode_steps: 200, ..walk() };
    let mut v = venv(w, 2, 2, true, AutoReset::Off);
    let task = Task::new(STRAIGHT, StartKind::Walking);
    v.reset_all(&[task.clone(), task.clone()], &[seed_for_capture(0), seed_for_capture(2)]).unwrap();
    let mut ends = vec![None, None];
    let mut steps = 0;
    while (0..2).any(|i| v.active(i)) {
        let a = v.teacher_actions().unwrap();
        let out = v.step(&a).unwrap();
        assert_eq!(out.teacher.as_deref(), Some(&a[..]), "the labels are for the states the actions were applied in");
        for i in 0..2 {
            if let Some(e) = out.ended[i].clone() {
                ends[i] = Some((e, out.terminated[i], out.truncated[i]));
            }
        }
        steps += 1;
        assert!(steps <= 200);
    }
    for (i, e) in ends.into_iter().enumerate() {
        let (e, term, trunc) = e.expect("episode ended");
        println!("env {i}: {:?}", e.metrics);
        assert!(e.metrics.success && trunc && !term, "env {i}: {:?}", e.metrics);
        assert_eq!(e.metrics.length, 200);
        assert!(e.metrics.forward_speed_cm_s > 0.5, "env {i}: {:?}", e.metrics);
        assert!(e.metrics.position_error_mm < 1.5, "env {i}: {:?}", e.metrics);
    }
}

/// `step` asks the expert itself when `teacher_actions` was not called: the same labels, and
/// calling `teacher_actions` twice does not advance the expert twice.
#[test]
fn teacher_labels_are_the_same_asked_before_or_inside_the_step() {
    let task = Task::new(TURN, StartKind::Walking);
    let mut a = venv(walk(), 1, 1, true, AutoReset::Off);
    let mut b = venv(walk(), 1, 1, true, AutoReset::Off);
    a.reset(0, task.clone(), 3).unwrap();
    b.reset(0, task.clone(), 3).unwrap();
    for _ in 0..20 {
        let la = a.teacher_actions().unwrap();
        assert_eq!(a.teacher_actions().unwrap(), la);
        let oa = a.step(&la).unwrap();
        let ob = b.step(&la).unwrap();
        assert_eq!(oa.teacher, ob.teacher);
        assert_eq!(oa.obs, ob.obs);
    }
    let mut off = venv(walk(), 1, 1, false, AutoReset::Off);
    off.reset(0, task.clone(), 3).unwrap();
    assert!(off.teacher_actions().is_err());
    assert!(off.step(&vec![0.0; off.act_dim()]).unwrap().teacher.is_none());
}

/// Actions: `[-1, 1]`, with perturbations so the envs leave the expert's path, and short
/// episodes so that auto-resets happen inside the run.
fn run_mixed(threads: usize) -> Vec<StepOut> {
    run_mixed_with(WalkConfig { episode_steps: 15, ..walk() }, threads, 50)
}

fn run_mixed_with(w: WalkConfig, threads: usize, steps: usize) -> Vec<StepOut> {
    let tasks = vec![
        Task::new(STRAIGHT, StartKind::Walking),
        Task::new(TURN, StartKind::Walking),
        Task::new(STRAIGHT, StartKind::Rest),
    ];
    let mut v = venv(w, 3, threads, true, AutoReset::Sample { tasks: tasks.clone(), seed: 5 });
    v.reset_all(&tasks, &[1, 2, 3]).unwrap();
    let mut outs = vec![];
    for t in 0..steps {
        let mut a = v.teacher_actions().unwrap();
        for (j, x) in a.iter_mut().enumerate() {
            *x += 0.2 * ((t * 7 + j) as f32 * 0.37).sin();
        }
        outs.push(v.step(&a).unwrap());
    }
    outs
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (a, b) = (run_mixed(1), run_mixed(2));
    let mut n_ended = 0;
    for (t, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(x.obs.iter().zip(&y.obs).all(|(p, q)| p.to_bits() == q.to_bits()), "obs differ at step {t}");
        assert!(x.reward.iter().zip(&y.reward).all(|(p, q)| p.to_bits() == q.to_bits()), "rewards differ at step {t}");
        assert_eq!(x.teacher, y.teacher, "step {t}");
        assert_eq!((&x.terminated, &x.truncated, &x.final_obs, &x.ended), (&y.terminated, &y.truncated, &y.final_obs, &y.ended), "step {t}");
        n_ended += x.ended.iter().flatten().count();
    }
    assert!(n_ended >= 6, "the run must cover auto-resets ({n_ended} episodes ended)");
}

/// With the eye images on (each worker thread renders with its own EGL context), the
/// observations are the same bytes on 1 and 2 threads, and the vision block is the last one
/// and changes as the flies move.
#[test]
fn vision_does_not_depend_on_the_thread_count() {
    let w = WalkConfig { episode_steps: 15, vision: flypipe_sim::vision::VisionConfig { enabled: true, ..Default::default() }, ..walk() };
    let od = flypipe_sim::walk::obs_layout(&w, 42, 6).iter().map(|b| b.1).sum::<usize>();
    let eyes = flypipe_sim::walk::obs_block(&flypipe_sim::walk::obs_layout(&w, 42, 6), "vision").unwrap();
    assert_eq!(eyes, od - 512..od);
    let (a, b) = (run_mixed_with(w.clone(), 1, 20), run_mixed_with(w, 2, 20));
    for (t, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(x.obs.iter().zip(&y.obs).all(|(p, q)| p.to_bits() == q.to_bits()), "obs differ at step {t}");
        assert_eq!(x.final_obs, y.final_obs, "final observations differ at step {t}");
    }
    let first = &a[0].obs[eyes.clone()];
    let later = &a[10].obs[eyes.clone()];
    assert!(first.iter().zip(later).any(|(p, q)| p != q), "the eye images did not change over 10 steps");
}

/// Time limit: truncated, not terminated, final_obs given; a bad constant action (all joints
/// at -1, adhesion off) terminates, and with AutoReset::Sample the env continues with the
/// sampled task's fresh episode.
#[test]
fn truncation_termination_and_auto_reset() {
    // Time limit, AutoReset::Off.
    let w = WalkConfig { episode_steps: 5, ..walk() };
    let mut v = venv(w, 1, 1, true, AutoReset::Off);
    v.reset(0, Task::new(STRAIGHT, StartKind::Walking), 0).unwrap();
    for k in 1..=5 {
        let a = v.teacher_actions().unwrap();
        let out = v.step(&a).unwrap();
        assert_eq!((out.truncated[0], out.terminated[0], out.final_obs[0].is_some()), (k == 5, false, k == 5), "step {k}");
        if k == 5 {
            assert_eq!(out.final_obs[0].as_deref(), Some(&out.obs[..]), "Off: the obs row stays the final obs");
            assert!(out.ended[0].as_ref().unwrap().metrics.success);
        }
    }
    assert!(!v.active(0));

    // Bad action, auto-reset.
    let tasks = vec![Task::new(TURN, StartKind::Walking), Task::new(STRAIGHT, StartKind::Rest)];
    let w = WalkConfig { max_distance: 0.5, ..walk() };
    let mut v = venv(w.clone(), 2, 2, false, AutoReset::Sample { tasks: tasks.clone(), seed: 9 });
    v.reset_all(&[tasks[0].clone(), tasks[0].clone()], &[4, 5]).unwrap();
    let (ad, od) = (v.act_dim(), v.obs_dim());
    let mut bad = vec![-1.0f32; 2 * ad];
    // Env 1 holds its joints mid-range with adhesion on instead (still no walking).
    bad[ad..2 * ad].fill(0.0);
    let mut ended_at = None;
    for k in 1..=200 {
        let out = v.step(&bad).unwrap();
        if out.ended[0].is_some() {
            ended_at = Some((k, out));
            break;
        }
    }
    let (k, out) = ended_at.expect("the bad action must end the episode within 200 steps");
    let e = out.ended[0].as_ref().unwrap();
    println!("bad action ended after {k} steps: {}", e.metrics.end_reason);
    assert!(out.terminated[0] && !out.truncated[0], "{:?}", e.metrics);
    assert_eq!((&e.task, e.seed, e.metrics.length), (&tasks[0], 4, k));
    let fin = out.final_obs[0].as_ref().unwrap();
    assert_ne!(fin.as_slice(), row(&out.obs, 0, od), "the obs row is the new episode's");
    assert!(v.active(0) && v.episodes(0) == 2 && v.env(0).step_i == 0);
    // The new episode is the sampled task's, from the bank: as a fresh reset of it gives.
    let (task, seed) = sample_task(&tasks, 9, 0, 1);
    assert_eq!((v.task(0), v.episode_seed(0)), (Some(&task), Some(seed)));
    let mut fresh = venv(w, 1, 1, false, AutoReset::Off);
    fresh.reset(0, task.clone(), seed).unwrap();
    assert_eq!(row(&out.obs, 0, od), &fresh.observe_all()[..]);
}

/// AutoReset::Off: an ended env is inactive, no longer stepped (its simulation time stands
/// still), reward 0, obs row = final obs, teacher row 0; the other env goes on.
#[test]
fn ended_envs_are_inactive_without_auto_reset() {
    let w = WalkConfig { max_distance: 0.5, ..walk() };
    let mut v = venv(w, 2, 2, true, AutoReset::Off);
    let task = Task::new(STRAIGHT, StartKind::Walking);
    v.reset_all(&[task.clone(), task.clone()], &[1, 2]).unwrap();
    let (ad, od) = (v.act_dim(), v.obs_dim());
    let mut fin = None;
    for _ in 0..200 {
        let mut a = v.teacher_actions().unwrap();
        a[..ad].fill(-1.0);
        let out = v.step(&a).unwrap();
        if let Some(f) = out.final_obs[0].clone() {
            fin = Some(f);
            break;
        }
    }
    let fin = fin.expect("env 0 must end");
    assert!(!v.active(0) && v.active(1));
    let (t0, n0, t1) = (v.env(0).data.time(), v.env(0).step_i, v.env(1).data.time());
    for _ in 0..3 {
        let mut a = v.teacher_actions().unwrap();
        assert!(row(&a, 0, ad).iter().all(|&x| x == 0.0), "no label for an inactive env");
        a[..ad].fill(f32::NAN); // ignored: the env is not stepped
        let out = v.step(&a).unwrap();
        assert_eq!((out.reward[0], out.terminated[0], out.truncated[0]), (0.0, false, false));
        assert!(out.ended[0].is_none() && out.final_obs[0].is_none());
        assert_eq!(row(&out.obs, 0, od), &fin[..]);
        assert!(row(out.teacher.as_ref().unwrap(), 0, ad).iter().all(|&x| x == 0.0));
    }
    assert_eq!((v.env(0).data.time(), v.env(0).step_i), (t0, n0));
    assert!(v.env(1).data.time() > t1 + 5e-3);
}

/// Actions are clipped to [-1, 1] before the env sees them; a non-finite action names the env
/// and dimension, and nothing moves.
#[test]
fn actions_are_clipped_and_checked() {
    let mut v = venv(walk(), 2, 1, false, AutoReset::Off);
    let task = Task::new(STRAIGHT, StartKind::Rest);
    v.reset_all(&[task.clone(), task.clone()], &[0, 0]).unwrap();
    let ad = v.act_dim();
    let mut a = vec![0.0f32; 2 * ad];
    a[ad + 3] = f32::INFINITY;
    let err = v.step(&a).unwrap_err().to_string();
    assert!(err.contains("env 1") && err.contains("dimension 3"), "{err}");
    assert_eq!(v.env(0).step_i, 0, "no env moved");
    assert!(v.step(&a[..ad]).is_err(), "wrong size");
    a[ad + 3] = 0.0;
    a[0] = 7.0;
    a[1] = -7.0;
    v.step(&a).unwrap();
    let l = setup().fly.layout();
    let r = &l.joint_action_range;
    let c = v.env(0).data.ctrl();
    assert_eq!((c[l.joint_actuator[0]], c[l.joint_actuator[1]]), (r[0][1], r[1][0]));
}

/// A reset restores a bank state without simulating: the same first observation at the same
/// seed, the body at the captured time, and about a millisecond per reset.
#[test]
fn bank_resets_are_deterministic_and_cheap() {
    let s = setup();
    let mut v = venv(walk(), 2, 1, true, AutoReset::Off);
    let od = v.obs_dim();
    let task = Task::new(TURN, StartKind::Walking);
    v.reset(0, task.clone(), 17).unwrap();
    let first = v.observe_all()[..od].to_vec();
    // Move on, then reset again at the same seed (into a used Data), and in the other slot.
    for _ in 0..5 {
        let a = v.teacher_actions().unwrap();
        v.step(&a).unwrap();
    }
    let t = std::time::Instant::now();
    let n = 50;
    for _ in 0..n {
        v.reset(0, task.clone(), 17).unwrap();
    }
    println!("reset from the bank: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    v.reset(1, task.clone(), 17).unwrap();
    let obs = v.observe_all();
    assert_eq!(&obs[..od], &first[..]);
    assert_eq!(&obs[od..], &first[..]);
    let picked = s.bank.pick(task.cmd, task.start, 17, None).unwrap();
    assert_eq!(v.env(0).data.time(), picked.physics.time, "restored at the captured time: no warm-up ran");
    assert_eq!(v.expert(0).unwrap().cpg.phases, picked.expert.cpg.phases);
    assert_eq!(v.env(0).adhesion(), &picked.adhesion[..]);
    // Another capture: another state.
    let other = (0..).find(|&x| (Rng::new(x).next_u64() % PER_COMMAND as u64) != (Rng::new(17).next_u64() % PER_COMMAND as u64)).unwrap();
    v.reset(1, task.clone(), other).unwrap();
    assert_ne!(&v.observe_all()[od..], &first[..]);
    // A rest start: the settled state, expert phases from the seed.
    let rest = Task::new(STRAIGHT, StartKind::Rest);
    v.reset(0, rest.clone(), 1).unwrap();
    v.reset(1, rest.clone(), 2).unwrap();
    let obs = v.observe_all();
    assert_eq!(&obs[..od], &obs[od..]);
    assert_eq!(v.env(0).data.time(), s.bank.rest().time);
    assert_ne!(v.expert(0).unwrap().cpg.phases, v.expert(1).unwrap().cpg.phases);
    // The restored Data is the captured one: a WalkEnv on it steps exactly as the VecEnv's.
    let mut d = s.fly.spawn();
    picked.physics.restore(&mut d).unwrap();
    let e = WalkEnv::new(&s.fly, walk(), d, task.cmd);
    assert_eq!(e.observe(), first);
}

/// With `clock_obs: feedback` the observation ends with the teacher's CPG: at a start it is
/// run_episode's first observation bit for bit, and the clock runs on with the teacher off,
/// always the expert's current CPG state.
#[test]
fn the_clock_is_the_teachers_cpg_and_runs_without_the_teacher() {
    let s = setup();
    let clock = WalkConfig { clock_obs: ClockObs::Feedback, ..walk() };
    let mut v = venv(clock.clone(), 1, 1, false, AutoReset::Off);
    let od = v.obs_dim();
    assert_eq!(od, 224 + flypipe_sim::walk::CLOCK_SIZE);
    let gains = TrackingGains::default();
    let first = run_episode(
        &s.fly, &s.steps, &WalkConfig { episode_steps: 1, ..clock }, &ExpertConfig::default(), &EpisodeConfig::default(), TURN,
        Drive::Tracking(&s.inverse, &gains), StartKind::Walking, BANK_SEED + 1,
    );
    v.reset(0, Task::new(TURN, StartKind::Walking), seed_for_capture(0)).unwrap();
    assert_eq!(v.observe_all(), first.obs[0], "the first observation, clock included");
    let block = |o: &[f32]| o[od - 18..].to_vec();
    let mut last = block(&v.observe_all());
    for _ in 0..5 {
        let out = v.step(&vec![0.0; v.act_dim()]).unwrap();
        let cpg = &v.expert(0).unwrap().cpg;
        let want: Vec<f32> = (0..6).flat_map(|i| [cpg.phases[i].sin() as f32, cpg.phases[i].cos() as f32, cpg.magnitudes[i] as f32]).collect();
        assert_eq!(block(&out.obs), want);
        assert_ne!(block(&out.obs), last, "the clock advanced");
        last = block(&out.obs);
    }
}

/// The rule "nothing the teacher computes from the body's state enters the observation": two
/// environments on the same starts (walking and rest, a turn) whose teachers track with
/// different gains, fed the same actions, see bit-identical observations under
/// `clock_obs: command`, while their teachers' labels differ (so the feedback acts). Under
/// `feedback`, the old clock, the observations part: the test fails on the leak.
#[test]
fn the_command_clock_carries_no_feedback() {
    let s = setup();
    let bits = |o: &[f32]| o.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    for (clock, identical) in [(ClockObs::Command, true), (ClockObs::Feedback, false)] {
        let walk = WalkConfig { clock_obs: clock, ..walk() };
        let expert = ExpertConfig { phase: clock.teacher_phase(), ..ExpertConfig::default() };
        let ep = EpisodeConfig::default();
        let bank = Arc::new(StartBank::build(&s.fly, &s.steps, &expert, &ep, &walk, &s.inverse, &TrackingGains::default(), &[TURN], &BankConfig { per_command: 2, spacing: SPACING, seed: BANK_SEED, episodes: BankEpisodes::One }, 2).unwrap());
        let gains = [TrackingGains::default(), TrackingGains { k_heading: 12.0, k_lateral: 3.0, k_forward: 1.5 }];
        let mut envs: Vec<VecEnv> = gains
            .iter()
            .map(|g| VecEnv::new(&s.fly, s.steps.clone(), expert.clone(), s.inverse.clone(), g.clone(), bank.clone(), walk.clone(), 2, 1, true, AutoReset::Off).unwrap())
            .collect();
        for e in envs.iter_mut() {
            e.reset_all(&[Task::new(TURN, StartKind::Walking), Task::new(TURN, StartKind::Rest)], &[seed_for_capture(1), 5]).unwrap();
        }
        assert_eq!(bits(&envs[0].observe_all()), bits(&envs[1].observe_all()), "{clock:?}: the same starts");
        let (mut same, mut labels_differ) = (true, false);
        for _ in 0..60 {
            let (a, b) = (envs[0].teacher_actions().unwrap(), envs[1].teacher_actions().unwrap());
            labels_differ |= a != b;
            let (o0, o1) = (envs[0].step(&a).unwrap(), envs[1].step(&a).unwrap());
            same &= bits(&o0.obs) == bits(&o1.obs);
            if (0..2).any(|i| !envs[0].active(i) || !envs[1].active(i)) {
                break;
            }
        }
        assert!(labels_differ, "{clock:?}: the two teachers' labels differ (the gains act)");
        assert_eq!(same, identical, "{clock:?}: observations bit-identical under different tracking gains");
    }
}

/// Without feedback (a fixed drive: open-loop and given drive are one) the command-clock teacher
/// is flygym's controller bit for bit, so the change of phase source alters the teacher only
/// where the tracking loop's feedback acts; under the tracking loop the two part.
#[test]
fn without_feedback_the_command_clock_teacher_is_flygyms() {
    let s = setup();
    let ep = EpisodeConfig::default();
    let w = WalkConfig { episode_steps: 60, clock_obs: ClockObs::Off, ..walk() };
    let gains = TrackingGains::default();
    let run = |phase: PhaseSource, drive: Drive| {
        let ex = ExpertConfig { phase, ..ExpertConfig::default() };
        run_episode(&s.fly, &s.steps, &w, &ex, &ep, TURN, drive, StartKind::Walking, 3).expert_mean
    };
    let fixed = Drive::Fixed([0.7, 1.1]);
    assert_eq!(run(PhaseSource::Own, fixed), run(PhaseSource::Command, fixed));
    let tracking = Drive::Tracking(&s.inverse, &gains);
    assert_ne!(run(PhaseSource::Own, tracking), run(PhaseSource::Command, tracking));
}
