//! DAgger on the walking body (the real NeuroMechFly, a toy-size drive map): the labels are the
//! expert's own actions when the expert acts, a round adds the states an (untrained) policy
//! visits with the expert's labels for them, and retraining on them lowers the IL loss there.

mod common;
use common::mlp_cfg;
use flypipe_dataset::{Dataset, ObsField, Summary};
use flypipe_nn::il;
use flypipe_rl::closed_loop::{self, Driver, RunOptions};
use flypipe_rl::dagger;
use flypipe_sim::action::{ActionInterface, ActionRange};
use flypipe_sim::calibrate::{measure, Calibration, DriveMap, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::vec_env::AutoReset;
use flypipe_sim::walk::{ClockObs, WalkConfig};
use flypipe_sim::world::{BankConfig, EnvSpec, World};
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

fn world() -> World {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let steps = PreprogrammedSteps::load(&dir).unwrap();
    let action = ActionInterface::new(ActionRange::Gait { magnitude: 1.5, margin: 0.25, min_half_width: 0.1 }, &steps).unwrap();
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).unwrap().with_action_ranges(action.joint_ranges.clone()).unwrap();
    let ep = EpisodeConfig { settle_s: 0.02, warmup_s: 0.1, action_noise: 0.0 };
    let (ms, ds) = (vec![0.6, 1.2], vec![0.0, 0.6]);
    let cells: Vec<(f64, f64)> = ms.iter().flat_map(|&m| ds.iter().map(move |&d| (m, d))).collect();
    let walk = WalkConfig { clock_obs: ClockObs::Command, episode_steps: 80, ..WalkConfig::default() };
    let pts = flypipe_sim::par::par_map(cells.len(), 2, |i| measure(&fly, &steps, &walk, &ExpertConfig::default(), &ep, cells[i].0, cells[i].1, 40, i as u64));
    let map = DriveMap::new(12.0, ms, ds, pts).unwrap();
    let cal = Calibration::choose(vec![map], &[[1.0, 0.0], [1.0, 1.0]], 0.9, action).unwrap();
    let spec = EnvSpec { physics: Physics::fast(), walk, episode: ep, tracking: TrackingGains::default(), action_std: 0.05, starts: vec![StartKind::Walking, StartKind::Rest], mirror_turns: false };
    World::build(&dir, cal, spec, &BankConfig { per_command: 2, spacing: 10, seed: 0, episodes: Default::default() }, 2).unwrap()
}

fn empty_dataset(w: &World) -> Dataset {
    let summary = Summary {
        obs_dim: w.obs_dim(),
        act_dim: w.act_dim(),
        obs_layout: vec![ObsField { name: "obs".into(), size: w.obs_dim(), doc: String::new() }],
        act_layout: vec![ObsField { name: "joints".into(), size: 42, doc: String::new() }, ObsField { name: "adhesion".into(), size: 6, doc: String::new() }],
        control_dt: 0.002,
        episodes_run: 0,
        episodes_kept: 0,
        dropped: Default::default(),
        steps: 0,
        data_source: "dagger test".into(),
    };
    Dataset { summary, steps: Default::default(), episodes: vec![] }
}

#[test]
fn dagger_labels_are_the_experts_and_retraining_fits_the_visited_states() {
    tch::set_num_threads(1);
    let w = world();
    let list = World::eval_list(&w.tasks, 1, 5);
    let mut env = w.env(list.len(), 2, AutoReset::Off).unwrap();

    // The expert acting: every label is the action applied.
    let out = closed_loop::run_with(Driver::Expert, &mut env, &list, &RunOptions { label: true, ..RunOptions::default() }).unwrap();
    assert_eq!(out.labelled.len(), list.len());
    for l in &out.labelled {
        assert!(!l.expert.is_empty());
        assert_eq!(l.expert, l.applied, "episode {}: the expert's labels are its actions", l.episode);
    }
    // A policy with the expert mixed in at every step: again the labels are what was applied.
    let mut pol = flypipe_nn::models::build(&mlp_cfg(w.obs_dim(), w.act_dim()), None, 0).unwrap();
    let mixed = closed_loop::run_with(Driver::Policy(pol.as_mut()), &mut env, &list, &RunOptions { label: true, expert_mix: 1.0, mix_seed: 1, ..RunOptions::default() }).unwrap();
    for (l, e) in mixed.labelled.iter().zip(&out.labelled) {
        assert_eq!(l.expert, l.applied);
        assert_eq!(l.obs, e.obs, "the expert acting through the mix is the expert acting");
    }

    // A DAgger round with the untrained policy acting: its states, the expert's labels.
    pol.reset();
    let visited = closed_loop::run_with(Driver::Policy(pol.as_mut()), &mut env, &list, &RunOptions { label: true, ..RunOptions::default() }).unwrap();
    let mut data = empty_dataset(&w);
    let added = dagger::aggregate(&mut data, &visited.labelled, 0.05, 8).unwrap();
    assert!(added.episodes >= 1 && added.steps == data.steps.len(), "{added:?}");
    assert!(data.episodes.iter().all(|e| e.split == "train" && e.kept));
    for l in visited.labelled.iter().filter(|l| l.obs.len() / w.obs_dim() >= 8) {
        assert_ne!(l.expert, l.applied, "the policy, not the expert, acted");
    }
    // Retraining on the aggregate lowers the loss on those very states.
    let p = il::IlParams { epochs: 30, lr: 3e-3, lambda0: 0.0, split: il::SplitRule::Random, val_fraction: 0.2, balance: il::Balance::Blocks, ..common::il_params() };
    let spans = data.steps.episode_spans();
    let wins = il::windows(&spans, p.seq_len, p.burn_in);
    pol.obs_norm_mut().update(&data.steps.obs).unwrap();
    let before = il::evaluate(pol.as_mut(), &data, &wins, &p, 0.0).unwrap();
    il::train(pol.as_mut(), &data, &il::IlParams { select_by: il::SelectBy::Loss, ..p.clone() }, 0, |_| {}).unwrap();
    let after = il::evaluate(pol.as_mut(), &data, &wins, &p, 0.0).unwrap();
    println!("IL loss on the visited states: {:.2} -> {:.2} (mu MSE {:.3} -> {:.3})", before.loss, after.loss, before.mu_mse, after.mu_mse);
    assert!(after.loss < 0.5 * before.loss, "loss on the visited states {} -> {} (want < half)", before.loss, after.loss);
}
