//! The rollouts stage on a tiny real calibration: same bytes for 1 and 2 threads, counts and
//! drop reasons in the summary, dataset readable by flypipe-dataset.

use flypipe_sim::calibrate::{measure, Calibration, DriveMap, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::WalkConfig;
use flypipe_sim::{FlyConfig, NeuroMechFly, Physics};
use stage_rollouts::{run, Params};
use std::path::PathBuf;

#[test]
fn toy_rollouts_are_deterministic_and_filtered() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::from_file()).unwrap();
    let steps = PreprogrammedSteps::load(&dir).unwrap();
    let ep = EpisodeConfig { settle_s: 0.02, warmup_s: 0.1, action_noise: 0.0 };
    let (ms, ds) = (vec![0.6, 1.2], vec![0.0, 0.6]);
    let cells: Vec<(f64, f64)> = ms.iter().flat_map(|&m| ds.iter().map(move |&d| (m, d))).collect();
    let pts = flypipe_sim::par::par_map(cells.len(), 2, |i| {
        measure(&fly, &steps, &WalkConfig::default(), &ExpertConfig::default(), &ep, cells[i].0, cells[i].1, 40, i as u64)
    });
    let map = DriveMap::new(12.0, ms, ds, pts).unwrap();
    let cal = Calibration { envelopes: vec![map.envelope()], maps: vec![map], map_index: 0, cpg_freq: 12.0, grid: vec![[1.0, 0.0], [1.0, 2.0]], paper_grid: vec![[2.0, 0.0], [3.0, 4.0]], speed_scale: 0.5, yaw_scale: 0.5, predicted: vec![], action: flypipe_sim::action::ActionInterface::flygym(42) };
    let p = Params {
        physics: Physics::from_file(),
        walk: WalkConfig { episode_steps: 105, ..WalkConfig::default() },
        episode: ep,
        tracking: TrackingGains::default(),
        action_std: 0.05,
        episodes_per_command: 1,
        starts: vec![StartKind::Rest],
        mirror_turns: false,
        min_length: 100,
        seed: 3,
        heldout_seeds: 0,
        heldout_commands: true,
        ambiguity_queries: 20,
    };
    let tmp = std::env::temp_dir().join(format!("flypipe-rollouts-test-{}", std::process::id()));
    let (a, b, c) = (tmp.join("a"), tmp.join("b"), tmp.join("c"));
    for d in [&a, &b, &c] {
        std::fs::create_dir_all(d).unwrap();
    }
    let ma = run(&dir, &cal, &p, 1, &a).unwrap();
    run(&dir, &cal, &p, 2, &b).unwrap();
    for f in ["steps.parquet", "episodes.parquet", "summary.json", "env.json"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f} differs between 1 and 2 threads");
    }
    assert_eq!(ma["data_source"], "neuromechfly-hybrid-cpg-expert");
    let ds = flypipe_dataset::Dataset::read(&a).unwrap();
    // Two grid commands and the one between them (held out).
    assert_eq!(ds.summary.episodes_run, 3);
    assert_eq!((ds.summary.obs_dim, ds.summary.act_dim), (224, 48));
    assert_eq!(ds.summary.act_layout.iter().map(|b| (b.name.as_str(), b.size)).collect::<Vec<_>>(), [("joints", 42), ("adhesion", 6)]);
    let splits: Vec<(&str, f32, f32)> = ds.episodes.iter().map(|e| (e.split.as_str(), e.cmd_speed, e.cmd_yaw_rate)).collect();
    assert_eq!(splits, [("train", 10.0, 0.0), ("train", 10.0, 2.0), ("val_command", 10.0, 1.0)]);
    assert_eq!(flypipe_sim::world::EnvSpec::read(&a).unwrap(), p.env_spec());
    let kept: usize = ds.episodes.iter().filter(|e| e.kept).count();
    assert_eq!(ds.summary.episodes_kept, kept);
    assert_eq!(ds.steps.len(), kept * 105);
    assert!(kept >= 1, "no episode kept: {:?}", ds.episodes);
    // Episodes not longer than min_length are dropped as too_short.
    let p2 = Params { min_length: 105, ..p };
    run(&dir, &cal, &p2, 2, &c).unwrap();
    let dc = flypipe_dataset::Dataset::read(&c).unwrap();
    assert_eq!(dc.summary.episodes_kept, 0);
    assert_eq!(dc.summary.dropped.values().sum::<usize>(), 3);
    // The same seeds give the same episodes: those kept before are now too short.
    assert_eq!(dc.summary.dropped.get("too_short").copied().unwrap_or(0), kept);
    assert!(dc.episodes.iter().all(|e| !e.kept && !e.drop_reason.is_empty()));
    assert!(dc.steps.is_empty());
    std::fs::remove_dir_all(&tmp).ok();
}
