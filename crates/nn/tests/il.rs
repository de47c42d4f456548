//! The IL loop on TEST DATA (a synthetic tanh teacher): the loss falls for every model, logs are
//! written, and the same run twice gives byte-identical checkpoints.

mod common;
use common::*;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::models;
use flypipe_nn::policy::{self, Descriptors, PolicyConfig};
use flypipe_nn::{checkpoint, il};

fn run(cfg: &PolicyConfig, graph_needed: bool, epochs: usize, lr: f64, seed: u64) -> (il::Report, Vec<u8>, tempfile::TempDir) {
    tch::set_num_threads(1); // tiny models: threads only contend (tests run in parallel)
    let data = teacher_dataset(20, 40, 1);
    let w = match &cfg.model {
        policy::ModelConfig::Flygm(g) => g.weights,
        _ => Weights::Weighted,
    };
    let mut p = models::build(cfg, graph_needed.then(|| graph(40, w)), seed).unwrap();
    let r = il::train(p.as_mut(), &data, &il_params(epochs, lr), seed, |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(p.as_ref(), dir.path(), "policy").unwrap();
    il::write_logs(dir.path(), &r).unwrap();
    let bytes = std::fs::read(dir.path().join("policy.safetensors")).unwrap();
    (r, bytes, dir)
}

#[test]
fn il_loss_falls_for_every_model() {
    let models: Vec<(&str, PolicyConfig, bool)> = vec![
        ("flygm", flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted), true),
        ("flygm_shared_gated_unweighted", flygm_cfg(Descriptors::PerSuperClass, Update::Gated, Weights::Unweighted), true),
        ("flygm_no_desc", flygm_cfg(Descriptors::None, Update::Replace, Weights::Weighted), true),
        ("mlp", mlp_cfg(), false),
        ("snn", snn_cfg(), false),
    ];
    for (name, cfg, g) in models {
        let t0 = std::time::Instant::now();
        let (r, _, dir) = run(&cfg, g, 12, 1e-2, 0);
        let first = &r.epochs[0].val;
        let last = &r.epochs.last().unwrap().val;
        eprintln!("{name}: val KL {:.3} -> {:.3}, mu MSE {:.3} -> {:.3} (best epoch {}, {:.1} s)", first.kl, last.kl, first.mu_mse, last.mu_mse, r.best_epoch, t0.elapsed().as_secs_f64());
        assert!(last.kl < 0.7 * first.kl, "{name}: validation KL {} -> {} (want -30%)", first.kl, last.kl);
        assert!(last.mu_mse < 0.7 * first.mu_mse, "{name}: validation mu MSE {} -> {} (want -30%)", first.mu_mse, last.mu_mse);
        assert_eq!(r.epochs.len(), 13);
        assert!(r.steps.iter().all(|s| s.grad_norm.is_finite() && s.parts.loss.is_finite()));
        assert!(dir.path().join("il_steps.parquet").is_file() && dir.path().join("il_epochs.parquet").is_file());
    }
}

#[test]
fn same_seed_same_checkpoint_bytes() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Gated, Weights::Weighted);
    let (_, a, _) = run(&cfg, true, 2, 1e-3, 4);
    let (_, b, _) = run(&cfg, true, 2, 1e-3, 4);
    assert!(a == b, "two identical runs wrote different checkpoints");
    let (_, c, _) = run(&cfg, true, 2, 1e-3, 5);
    assert!(a != c, "the seed does not matter");
    let (_, a, _) = run(&snn_cfg(), false, 2, 1e-3, 4);
    let (_, b, _) = run(&snn_cfg(), false, 2, 1e-3, 4);
    assert!(a == b, "SNN: two identical runs wrote different checkpoints");
}

#[test]
fn logs_open_as_parquet_with_the_figure_columns() {
    let (r, _, dir) = run(&mlp_cfg(), false, 1, 1e-3, 0);
    let py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    let script = "import sys, pyarrow.parquet as pq\ns = pq.read_table(sys.argv[1] + '/il_steps.parquet')\ne = pq.read_table(sys.argv[1] + '/il_epochs.parquet')\nprint(s.num_rows, e.num_rows, ','.join(s.column_names), ','.join(e.column_names))";
    let out = std::process::Command::new(&py).arg("-c").arg(script).arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let f: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(f[0].parse::<usize>().unwrap(), r.steps.len());
    assert_eq!(f[1], "2");
    for c in ["update", "loss", "kl", "mu_mse", "lr", "lambda"] {
        assert!(f[2].split(',').any(|x| x == c), "il_steps lacks {c}");
    }
    for c in ["epoch", "train_loss", "val_loss", "val_mu_mse", "lr"] {
        assert!(f[3].split(',').any(|x| x == c), "il_epochs lacks {c}");
    }
}

/// Trains with `opts`, returning the report (or the error) and the checkpoint + log bytes.
fn run_with(cfg: &PolicyConfig, p: &il::IlParams, seed: u64, opts: &mut il::TrainOptions, notes: &mut Vec<String>) -> (anyhow::Result<il::Report>, Vec<u8>) {
    tch::set_num_threads(1);
    let data = teacher_dataset(20, 40, 1);
    let mut pol = models::build(cfg, Some(graph(40, Weights::Weighted)), seed).unwrap();
    let r = il::train_with(pol.as_mut(), &data, p, seed, opts, |_| {}, |m| notes.push(m.to_string()));
    let mut bytes = Vec::new();
    if let Ok(rep) = &r {
        let dir = tempfile::tempdir().unwrap();
        checkpoint::save(pol.as_ref(), dir.path(), "policy").unwrap();
        il::write_logs(dir.path(), rep).unwrap();
        for f in ["policy.safetensors", "policy.json", "il_steps.parquet", "il_epochs.parquet"] {
            bytes.extend(std::fs::read(dir.path().join(f)).unwrap());
        }
    }
    (r, bytes)
}

#[test]
fn a_killed_run_resumes_to_the_same_bits_and_bad_snapshots_are_ignored() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let p = il_params(5, 3e-3);
    let mut notes = Vec::new();
    let (want, want_bytes) = run_with(&cfg, &p, 2, &mut il::TrainOptions::default(), &mut notes);
    let want = want.unwrap();
    assert!(want.resumed_from.is_none() && notes.is_empty());

    let scratch = tempfile::tempdir().unwrap();
    let opts = |stop: Option<usize>, key: &str| il::TrainOptions { resume_dir: Some(scratch.path()), resume_key: key.into(), stop_after_epoch: stop, ..Default::default() };
    // Killed after epoch 2, then rerun: continues after epoch 2 and ends with the same bytes.
    let (r, _) = run_with(&cfg, &p, 2, &mut opts(Some(2), "k"), &mut notes);
    assert!(r.unwrap_err().to_string().contains("stopped after epoch 2"));
    assert!(scratch.path().join(il::resume::JSON).is_file());
    let (r, bytes) = run_with(&cfg, &p, 2, &mut opts(None, "k"), &mut notes);
    let r = r.unwrap();
    assert_eq!(r.resumed_from, Some(2), "notes: {notes:?}");
    assert!(notes.last().unwrap().contains("resuming after epoch 2"), "{notes:?}");
    assert!(bytes == want_bytes, "resumed run differs from the uninterrupted one");
    // (Debug: epoch 0's training columns are NaN, which == would call unequal.)
    assert_eq!(format!("{:?}", r.epochs), format!("{:?}", want.epochs));
    assert_eq!(format!("{:?}", r.steps), format!("{:?}", want.steps));

    // What the runner does once an instance completes: the scratch folder goes.
    let clear = || {
        std::fs::remove_dir_all(scratch.path()).unwrap();
        std::fs::create_dir(scratch.path()).unwrap();
    };
    // A snapshot of another key (here: another resume_key; likewise other parameters) is
    // ignored and the run starts over.
    clear();
    notes.clear();
    let (r, _) = run_with(&cfg, &p, 2, &mut opts(Some(3), "k"), &mut notes);
    assert!(r.is_err());
    let (r, bytes) = run_with(&cfg, &p, 2, &mut opts(None, "other"), &mut notes);
    assert_eq!(r.unwrap().resumed_from, None);
    assert!(notes.iter().any(|n| n.contains("ignoring") && n.contains("another run")), "{notes:?}");
    assert!(bytes == want_bytes);

    // A damaged tensor file (one byte flipped) is ignored, and so is a truncated JSON.
    for damage in ["flip", "truncate"] {
        clear();
        notes.clear();
        let (r, _) = run_with(&cfg, &p, 2, &mut opts(Some(3), "k"), &mut notes);
        assert!(r.is_err());
        if damage == "flip" {
            let f = std::fs::read_dir(scratch.path()).unwrap().map(|e| e.unwrap().path()).find(|p| p.extension().is_some_and(|e| e == "safetensors")).unwrap();
            let mut b = std::fs::read(&f).unwrap();
            let at = b.len() - 5;
            b[at] ^= 0x40;
            std::fs::write(&f, b).unwrap();
        } else {
            let j = scratch.path().join(il::resume::JSON);
            let t = std::fs::read_to_string(&j).unwrap();
            std::fs::write(&j, &t[..t.len() / 2]).unwrap();
        }
        let (r, bytes) = run_with(&cfg, &p, 2, &mut opts(None, "k"), &mut notes);
        assert_eq!(r.unwrap().resumed_from, None, "{damage}: {notes:?}");
        assert!(notes.iter().any(|n| n.contains("ignoring")), "{damage}: {notes:?}");
        assert!(bytes == want_bytes, "{damage}");
    }
}

#[test]
fn the_kept_epoch_is_the_best_by_the_chosen_validation_score() {
    const EPOCHS: usize = 5;
    const LR: f64 = 3e-3;
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let data = teacher_dataset(20, 40, 1);
    let mut best = Vec::new();
    for by in [il::SelectBy::Kl, il::SelectBy::Loss] {
        tch::set_num_threads(1);
        // (The forward KL: in this setting its minimum and the loss's fall on different epochs,
        // which is what makes the check below non-vacuous; the selection code is the same.)
        let p = il::IlParams { select_by: by, kl_direction: il::KlDirection::ExpertPolicy, ..il_params(EPOCHS, LR) };
        let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 6).unwrap();
        let r = il::train(pol.as_mut(), &data, &p, 6, |_| {}).unwrap();
        eprintln!("{by:?}: best {} KL {:?}", r.best_epoch, r.epochs.iter().map(|e| (e.val.kl * 100.0).round() / 100.0).collect::<Vec<_>>());
        let scores: Vec<f64> = r.epochs.iter().map(|e| by.score(&e.val, None).unwrap()).collect();
        let argmin = (0..scores.len()).min_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap()).unwrap();
        assert_eq!(r.best_epoch, argmin, "{by:?}: scores {scores:?}");
        assert!(r.epochs[argmin].best);
        // The policy holds that epoch's weights: validating it again gives that epoch's numbers.
        let (_, val_spans) = il::split_episodes(&data, p.val_fraction, p.split_seed).unwrap();
        let val_w = il::windows(&val_spans, p.seq_len, p.burn_in);
        let again = il::evaluate(pol.as_mut(), &data, &val_w, &p, il::lambda(&p, r.epochs[argmin].updates)).unwrap();
        assert_eq!(again, r.epochs[argmin].val, "{by:?}: the kept weights are not epoch {argmin}'s");
        best.push(r.best_epoch);
    }
    // Not vacuous: here the annealed MSE term moves the loss's minimum away from the KL's.
    assert_ne!(best[0], best[1], "KL and loss chose the same epoch {}: pick a setting where they differ", best[0]);
}

/// A window's warm-up gives it exactly its own history: a batch mixing windows at episode
/// starts (no warm-up) and inside episodes (`burn_in` rows) scores each as if run alone from
/// its warm-up's first row with a cleared state, and a warm-up as long as the episode so far
/// is the closed loop's state (the model stepped from the episode's first row).
#[test]
fn warm_up_carries_each_windows_own_history() {
    let data = teacher_dataset(4, 40, 3);
    // FlyGM: a state that shows in the output from the first step (an untrained SNN's spikes
    // rarely reach its head, so its output would not tell).
    {
        let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
        let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 2).unwrap();
        pol.obs_norm_mut().update(&data.steps.obs).unwrap();
        let spans = data.steps.episode_spans();
        let p = il::IlParams { seq_len: 4, burn_in: 6, batch_size: 5, ..il_params(1, 1e-3) };
        let wins = il::windows(&spans, p.seq_len, p.burn_in);
        assert!(wins.iter().any(|w| w.burn == 0) && wins.iter().any(|w| w.burn == 4) && wins.iter().any(|w| w.burn == 6), "{wins:?}");
        let batched = il::evaluate(pol.as_mut(), &data, &wins, &p, 1.0).unwrap();
        let alone = il::evaluate(pol.as_mut(), &data, &wins, &il::IlParams { batch_size: 1, ..p.clone() }, 1.0).unwrap();
        assert!((batched.loss - alone.loss).abs() <= 1e-5 * alone.loss.abs(), "{batched:?} vs {alone:?}");
        let cold = il::evaluate(pol.as_mut(), &data, &il::windows(&spans, p.seq_len, 0), &p, 1.0).unwrap();
        assert!((cold.loss - batched.loss).abs() > 1e-4 * cold.loss.abs(), "the warm-up changed nothing: the test would prove nothing");
        // The window at rows 4..8 of the first episode, warmed up on rows 0..4 (its whole past),
        // equals stepping the model from the episode's first row.
        let (s0, _) = spans[0];
        let one = [il::Window { start: s0 + 4, burn: 4 }];
        let q = il::IlParams { batch_size: 1, lambda0: 0.0, ..p.clone() };
        let warm = il::evaluate(pol.as_mut(), &data, &one, &q, 0.0).unwrap();
        let full = il::IlParams { seq_len: 8, burn_in: 0, ..q.clone() };
        let first = il::evaluate(pol.as_mut(), &data, &[il::Window { start: s0, burn: 0 }], &il::IlParams { seq_len: 4, ..full.clone() }, 0.0).unwrap();
        let whole = il::evaluate(pol.as_mut(), &data, &[il::Window { start: s0, burn: 0 }], &full, 0.0).unwrap();
        // whole = mean over 8 rows = (first 4 rows + last 4 rows) / 2.
        let last4 = 2.0 * whole.kl - first.kl;
        assert!((warm.kl - last4).abs() <= 1e-4 * warm.kl.abs().max(1e-3), "warm {} vs stepped {}", warm.kl, last4);
    }
}

/// `order: carried` trains each window from the state the model reached on the episode's
/// preceding steps: with one lane and no learning (lr 0, lambda 0), the KL logged for each
/// update equals the KL of that window scored after a warm-up over its whole episode so far,
/// and differs from the same window scored from a cleared state.
#[test]
fn carried_order_trains_from_the_state_reached_before() {
    let data = teacher_dataset(4, 40, 3);
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 2).unwrap();
    // Normaliser statistics settled, so the training loop's online updates barely move them.
    for _ in 0..2000 {
        pol.obs_norm_mut().update(&data.steps.obs).unwrap();
    }
    let p = il::IlParams { epochs: 1, batch_size: 1, seq_len: 4, lr: 0.0, weight_decay: 0.0, lambda0: 0.0, order: il::WindowOrder::Carried, ..il_params(1, 0.0) };
    let (train_spans, _) = il::split_by(&data, p.split, p.val_fraction, p.split_seed).unwrap();
    let score = |pol: &mut dyn policy::Policy, w: il::Window| il::evaluate(pol, &data, &[w], &p, 0.0).unwrap().kl;
    let mut carried = vec![];
    let mut cold = vec![];
    for &(s, len) in &train_spans {
        carried.push((0..len / 4).map(|k| score(pol.as_mut(), il::Window { start: s + 4 * k, burn: 4 * k })).collect::<Vec<_>>());
        cold.push((0..len / 4).map(|k| score(pol.as_mut(), il::Window { start: s + 4 * k, burn: 0 })).collect::<Vec<_>>());
    }
    let report = il::train(pol.as_mut(), &data, &p, 0, |_| {}).unwrap();
    let logged: Vec<f64> = report.steps.iter().map(|s| s.parts.kl).collect();
    assert_eq!(logged.len(), train_spans.iter().map(|&(_, l)| l / 4).sum::<usize>(), "one lane covers every window");
    // The lane walks the episodes in a shuffled order: find the first one by its first window.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-3 * b.abs().max(1e-6);
    let e = (0..train_spans.len()).find(|&e| close(logged[0], carried[e][0])).expect("the first update is no episode's first window");
    let n = carried[e].len();
    for k in 1..n {
        assert!(close(logged[k], carried[e][k]), "window {k}: logged KL {} but {} with the episode's state", logged[k], carried[e][k]);
        assert!(!close(logged[k], cold[e][k]), "window {k}: the carried and cleared states score alike ({}): the test would prove nothing", cold[e][k]);
    }
    // The shuffled order scores the same windows from a cleared state.
    let q = il::IlParams { order: il::WindowOrder::Shuffled, ..p.clone() };
    let shuffled = il::train(pol.as_mut(), &data, &q, 0, |_| {}).unwrap();
    let all_cold: Vec<f64> = cold.concat();
    assert!(shuffled.steps.iter().all(|s| all_cold.iter().any(|&c| close(s.parts.kl, c))), "a shuffled window did not start from a cleared state");
    // burn_in with carried is refused.
    let bad = il::IlParams { burn_in: 2, ..p.clone() };
    let err = il::train(pol.as_mut(), &data, &bad, 0, |_| {}).unwrap_err();
    assert!(format!("{err:#}").contains("burn_in must be 0"), "{err:#}");
}

/// `exclude_start` (a DAgger round under `dagger.keep: round`): when every epoch of a run
/// scores worse than the weights it started from, the run keeps its own best epoch instead of
/// discarding its training; without it, the starting weights are kept.
#[test]
fn exclude_start_keeps_the_runs_own_training() {
    tch::set_num_threads(1);
    let data = teacher_dataset(20, 40, 1);
    let mut pol = models::build(&mlp_cfg(), None, 0).unwrap();
    il::train(pol.as_mut(), &data, &il_params(6, 3e-3), 0, |_| {}).unwrap();
    let trained = checkpoint::copy_tensors(pol.as_ref());
    // A learning rate far too large: every epoch of the continued run is worse than its start.
    let wild = il::IlParams { lambda0: 0.0, ..il_params(2, 0.5) };
    let keep_any = il::train(pol.as_mut(), &data, &wild, 1, |_| {}).unwrap();
    assert!(keep_any.epochs[1..].iter().all(|e| e.val.kl > keep_any.epochs[0].val.kl), "the wild run improved on its start: the test would prove nothing");
    assert_eq!(keep_any.best_epoch, 0);
    checkpoint::restore(pol.as_mut(), &trained).unwrap();
    let mut opts = il::TrainOptions { exclude_start: true, ..Default::default() };
    let own = il::train_with(pol.as_mut(), &data, &wild, 1, &mut opts, |_| {}, |_| {}).unwrap();
    assert!(own.best_epoch >= 1 && !own.epochs[0].best, "best epoch {}", own.best_epoch);
    let best = own.epochs[own.best_epoch].val.kl;
    let after = il::evaluate(pol.as_mut(), &data, &il::validation_windows(&data, &wild).unwrap(), &wild, 0.0).unwrap().kl;
    assert!((after - best).abs() <= 1e-6 * best.abs(), "the policy holds {after}, its best epoch scored {best}");
}

/// `ema`: the epochs are judged and kept by the average of the weights. A negligible decay
/// (the average is the live weights, bit for bit) reproduces plain training exactly, so the
/// swap between the average and the live weights loses nothing; a decay of 1 never moves the
/// average, so the run keeps its starting weights however it trained; a real decay changes the
/// result, and a killed averaging run resumes to the same bytes.
#[test]
fn averaged_weights_are_what_is_judged_and_kept() {
    let cfg = mlp_cfg();
    let mut notes = Vec::new();
    let plain = il_params(3, 3e-3);
    let (r, plain_bytes) = run_with(&cfg, &plain, 0, &mut il::TrainOptions::default(), &mut notes);
    let plain_r = r.unwrap();
    let (r, tiny_bytes) = run_with(&cfg, &il::IlParams { ema: 1e-300, ..plain.clone() }, 0, &mut il::TrainOptions::default(), &mut notes);
    r.unwrap();
    assert!(tiny_bytes == plain_bytes, "a negligible decay changed the run");

    // Decay 1: every epoch scores as the start (up to the normaliser, which learns online), and
    // the start is kept.
    tch::set_num_threads(1);
    let data = teacher_dataset(20, 40, 1);
    let mut pol = models::build(&cfg, None, 0).unwrap();
    let start: Vec<Vec<f32>> = checkpoint::copy_tensors(pol.as_ref()).iter().map(|(_, t)| Vec::<f32>::try_from(t.flatten(0, -1).to_kind(tch::Kind::Float)).unwrap()).collect();
    let frozen = il::train(pol.as_mut(), &data, &il::IlParams { ema: 1.0, ..plain.clone() }, 0, |_| {}).unwrap();
    let v0 = frozen.epochs[0].val.kl;
    assert!(frozen.epochs.iter().all(|e| (e.val.kl - v0).abs() < 1e-3 * v0), "{:?}", frozen.epochs.iter().map(|e| e.val.kl).collect::<Vec<_>>());
    assert!(plain_r.epochs.last().unwrap().val.kl < 0.9 * plain_r.epochs[0].val.kl, "plain training did not learn: the check would prove nothing");
    let kept: Vec<(String, tch::Tensor)> = checkpoint::copy_tensors(pol.as_ref());
    for ((k, t), s) in kept.iter().zip(&start) {
        if k.starts_with("obs_norm") {
            continue; // the normaliser learns online either way
        }
        assert_eq!(&Vec::<f32>::try_from(t.flatten(0, -1).to_kind(tch::Kind::Float)).unwrap(), s, "{k} moved");
    }

    // A real decay: another result, and a killed run resumes to the same bytes.
    let avg = il::IlParams { ema: 0.9, ..il_params(4, 3e-3) };
    let (r, want) = run_with(&cfg, &avg, 0, &mut il::TrainOptions::default(), &mut notes);
    r.unwrap();
    assert!(want != plain_bytes);
    let scratch = tempfile::tempdir().unwrap();
    let opts = |stop: Option<usize>| il::TrainOptions { resume_dir: Some(scratch.path()), resume_key: "k".into(), stop_after_epoch: stop, ..Default::default() };
    assert!(run_with(&cfg, &avg, 0, &mut opts(Some(2)), &mut notes).0.is_err());
    let (r, bytes) = run_with(&cfg, &avg, 0, &mut opts(None), &mut notes);
    assert_eq!(r.unwrap().resumed_from, Some(2), "{notes:?}");
    assert!(bytes == want, "the resumed averaging run differs from the uninterrupted one");
}

/// The held-out fit per group of windows (il.json's `fit_r2_by_command`): one pass over every
/// window, grouped, gives each group exactly the R^2 and RMSE that a pass over that group's
/// windows alone gives (the row-to-group bookkeeping across batches), one group is the plain
/// `fit_by_block`, the overall fit `fit_by_command` derives from its groups' sums is the
/// one-pass fit over all windows, scaling the actions scales the RMSE and leaves R^2, and
/// training raises the fit (R^2 of the untrained model is far below).
#[test]
fn fit_by_group_matches_each_groups_own_fit() {
    tch::set_num_threads(1);
    let data = teacher_dataset(20, 40, 1);
    let p = il_params(4, 3e-3);
    let mut pol = models::build(&mlp_cfg(), None, 0).unwrap();
    let wins = il::validation_windows(&data, &p).unwrap();
    assert!(wins.len() > 2 * p.batch_size, "{} windows: too few to span several batches", wins.len());
    let scale = vec![1.0; data.summary.act_dim];
    let before = il::fit_by_block(pol.as_mut(), &data, &wins, &p, &scale).unwrap();
    il::train(pol.as_mut(), &data, &p, 0, |_| {}).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * (1.0 + a.abs());
    // Three groups interleaved over the batches (window i in group i % 3).
    let group: Vec<usize> = (0..wins.len()).map(|i| i % 3).collect();
    let grouped = il::fit_by_group(pol.as_mut(), &data, &wins, &group, &p, &scale).unwrap();
    assert_eq!(grouped.len(), 3);
    for (k, g) in grouped.iter().enumerate() {
        let own: Vec<il::Window> = wins.iter().zip(&group).filter(|(_, g)| **g == k).map(|(w, _)| *w).collect();
        assert_eq!(g.steps, own.len() * p.seq_len, "group {k}: steps");
        let alone = il::fit_by_block(pol.as_mut(), &data, &own, &p, &scale).unwrap();
        for ((name, a), (name2, b)) in g.blocks.iter().zip(&alone) {
            assert_eq!(name, name2);
            assert!(close(a.r2, b.r2) && close(a.rmse, b.rmse), "group {k}, {name}: {a:?} grouped vs {b:?} alone");
        }
    }
    let all = il::fit_by_block(pol.as_mut(), &data, &wins, &p, &scale).unwrap();
    let one = il::fit_by_group(pol.as_mut(), &data, &wins, &vec![0; wins.len()], &p, &scale).unwrap();
    assert_eq!(one[0].blocks, all);
    // The overall fit from the per-command groups' sums is the fit over all windows.
    let (overall, by_command) = il::fit_by_command(pol.as_mut(), &data, &wins, &p, &scale).unwrap();
    assert_eq!(by_command.iter().map(|c| c.steps).sum::<usize>(), wins.len() * p.seq_len);
    for ((name, a), (name2, b)) in overall.blocks.iter().zip(&all) {
        assert_eq!(name, name2);
        assert!(close(a.r2, b.r2) && close(a.rmse, b.rmse), "{name}: {a:?} from the groups vs {b:?} in one");
    }
    // Actions twice as large in physical units: twice the RMSE, the same R^2.
    let twice = il::fit_by_block(pol.as_mut(), &data, &wins, &p, &vec![2.0; data.summary.act_dim]).unwrap();
    assert!(close(twice[0].1.rmse, 2.0 * all[0].1.rmse) && close(twice[0].1.r2, all[0].1.r2), "{twice:?} vs {all:?}");
    assert!(all[0].1.rmse > 0.0 && all[0].1.rmse < before[0].1.rmse, "training did not lower the RMSE: {before:?} -> {all:?}");
    assert!(all[0].1.r2 > before[0].1.r2 + 0.3, "training did not raise the fit: {:?} -> {:?}", before, all);
    // An unused group number is an error, not a NaN.
    let gap: Vec<usize> = (0..wins.len()).map(|i| if i % 2 == 0 { 0 } else { 2 }).collect();
    assert!(il::fit_by_group(pol.as_mut(), &data, &wins, &gap, &p, &scale).is_err());
}

/// `resume::restore_kept` (the `fit` and `report` examples' `snapshot=DIR`): a fresh policy
/// given a run's last snapshot holds exactly the weights the run kept, and reports where the
/// run was; a snapshot of another model is refused and leaves the policy as it was.
#[test]
fn a_snapshots_kept_weights_are_the_runs_kept_weights() {
    tch::set_num_threads(1);
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    // With weight averaging the kept (averaged) weights differ from the loop's current ones,
    // so restoring the wrong set fails the check below.
    let p = il::IlParams { ema: 0.9, ..il_params(4, 3e-3) };
    let data = teacher_dataset(20, 40, 1);
    let scratch = tempfile::tempdir().unwrap();
    let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 2).unwrap();
    let mut opts = il::TrainOptions { resume_dir: Some(scratch.path()), resume_key: "k".into(), ..Default::default() };
    let rep = il::train_with(pol.as_mut(), &data, &p, 2, &mut opts, |_| {}, |_| {}).unwrap();
    let values = |pol: &dyn flypipe_nn::policy::Policy| -> Vec<(String, Vec<f32>)> {
        checkpoint::copy_tensors(pol).into_iter().map(|(k, t)| (k, Vec::<f32>::try_from(t.flatten(0, -1).to_kind(tch::Kind::Float)).unwrap())).collect()
    };
    let kept = values(pol.as_ref());
    let file = std::fs::read_dir(scratch.path()).unwrap().map(|e| e.unwrap().path()).find(|p| p.extension().is_some_and(|e| e == "safetensors")).unwrap();
    let current: Vec<(String, Vec<f32>)> = tch::Tensor::read_safetensors(&file).unwrap().into_iter().filter_map(|(k, t)| Some((k.strip_prefix("policy/")?.to_string(), Vec::<f32>::try_from(t.flatten(0, -1).to_kind(tch::Kind::Float)).unwrap()))).collect();
    let differs = kept.iter().any(|(k, v)| current.iter().any(|(c, w)| c == k && w != v));
    assert!(differs, "the snapshot's current weights equal the kept ones: the check could not tell them apart");

    let mut fresh = models::build(&cfg, Some(graph(40, Weights::Weighted)), 7).unwrap();
    assert!(values(fresh.as_ref()) != kept, "another seed must start elsewhere for the check to mean anything");
    let pos = il::resume::restore_kept(scratch.path(), fresh.as_mut()).unwrap();
    assert_eq!(pos, il::resume::Position { epoch: 4, update: rep.steps.len(), best_epoch: rep.best_epoch });
    assert_eq!(pos.to_string(), format!("the kept weights (epoch {}) of a snapshot after epoch 4, update {}", rep.best_epoch, rep.steps.len()));
    assert!(values(fresh.as_ref()) == kept, "restored weights differ from the run's kept weights");

    let mut mlp = models::build(&mlp_cfg(), None, 0).unwrap();
    let before = values(mlp.as_ref());
    let err = il::resume::restore_kept(scratch.path(), mlp.as_mut()).unwrap_err().to_string();
    assert!(err.contains("best/") && err.contains(&scratch.path().display().to_string()), "{err}");
    assert!(values(mlp.as_ref()) == before, "a refused snapshot changed the policy");
    let empty = tempfile::tempdir().unwrap();
    assert!(il::resume::restore_kept(empty.path(), fresh.as_mut()).unwrap_err().to_string().contains("no il_resume.json"));
}

/// `batch_parts: 2` (the batch in two parts, the second on a replica on another thread): the
/// first update equals one part's up to rounding (same loss and gradient norm; the replica is
/// built from another seed, so its own weights would show), the run repeats to the byte, and at
/// 2 libtorch threads gives the same bytes as at 1; for both window orders.
#[test]
fn two_batch_parts_are_one_batch_rounded_differently() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let data = teacher_dataset(20, 40, 1);
    for order in [il::WindowOrder::Shuffled, il::WindowOrder::Carried] {
        let run = |parts: usize, threads: i32| -> (il::Report, Vec<u8>) {
            tch::set_num_threads(threads);
            let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 3).unwrap();
            let mut rep = models::build(&cfg, Some(graph(40, Weights::Weighted)), 99).unwrap();
            let p = il::IlParams { batch_parts: parts, batch_size: 4, order, ..il_params(2, 1e-3) };
            let replica: Option<&mut dyn policy::Policy> = if parts == 2 { Some(rep.as_mut()) } else { None };
            let mut opts = il::TrainOptions { replica, ..Default::default() };
            let r = il::train_with(pol.as_mut(), &data, &p, 3, &mut opts, |_| {}, |_| {}).unwrap();
            let dir = tempfile::tempdir().unwrap();
            checkpoint::save(pol.as_ref(), dir.path(), "policy").unwrap();
            (r, std::fs::read(dir.path().join("policy.safetensors")).unwrap())
        };
        let (one, _) = run(1, 1);
        let (two, bytes) = run(2, 1);
        let (_, again) = run(2, 2);
        tch::set_num_threads(1);
        assert!(bytes == again, "{order:?}: two parts at 2 libtorch threads wrote other bytes than at 1");
        let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-12);
        let (a, b) = (&one.steps[0], &two.steps[0]);
        assert!(rel(a.parts.loss, b.parts.loss) < 1e-5, "{order:?}: first loss {} vs {}", a.parts.loss, b.parts.loss);
        assert!(rel(a.grad_norm, b.grad_norm) < 1e-4, "{order:?}: first gradient norm {} vs {}", a.grad_norm, b.grad_norm);
        assert_eq!(one.steps.len(), two.steps.len());
        let (va, vb) = (one.epochs.last().unwrap().val.kl, two.epochs.last().unwrap().val.kl);
        assert!(rel(va, vb) < 0.05, "{order:?}: final validation KL {va} vs {vb}");
    }
}

#[test]
fn two_batch_parts_need_a_replica() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let data = teacher_dataset(4, 40, 1);
    let mut pol = models::build(&cfg, Some(graph(40, Weights::Weighted)), 3).unwrap();
    let p = il::IlParams { batch_parts: 2, ..il_params(1, 1e-3) };
    let e = il::train_with(pol.as_mut(), &data, &p, 3, &mut il::TrainOptions::default(), |_| {}, |_| {}).unwrap_err();
    assert!(e.to_string().contains("needs a replica"), "{e}");
    let e = il::train_with(pol.as_mut(), &data, &il::IlParams { batch_parts: 3, ..p }, 3, &mut il::TrainOptions::default(), |_| {}, |_| {}).unwrap_err();
    assert!(e.to_string().contains("batch_parts is 1 or 2"), "{e}");
}
