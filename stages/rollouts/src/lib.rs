//! Stage `rollouts`: rolls the hybrid turning expert out over the training commands (the
//! calibrated grid, each from rest and from a walking state, `episodes_per_command` seeds each),
//! in parallel over cores, keeps only successful episodes longer than `min_length` control steps
//! (paper Sec. 4, opening: "only successful episodes exceeding 100 steps") and writes the
//! `flypipe-dataset` folder (steps.parquet, episodes.parquet, summary.json).
//!
//! Held out for validation (episodes.parquet `split`, never trained on by `il`): the last
//! `heldout_seeds` repetitions of every (command, start) (`val_seed`), and, with
//! `heldout_commands`, `max(heldout_seeds, 1)` episodes per start of each command halfway
//! between two consecutive grid commands, mirrored turns included (`val_command`).
//!
//! Also writes `env.json` (`flypipe_sim::world::EnvSpec`): the task set-up the data were made
//! under, from which `il` and `ppo` rebuild the same environment.
//!
//! Determinism: episode i's seed is `seed * 1_000_003 + i`; results are collected in episode
//! order, so the output is the same for any thread count. A failed episode (termination,
//! including a numerical blow-up) is recorded in episodes.parquet with its reason and its steps
//! are not written.

#![deny(missing_docs)]

use anyhow::{Context, Result};
use flypipe_dataset::{Dataset, Episode, ObsField, Steps, Summary};
use flypipe_sim::calibrate::{Calibration, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{obs_layout, Command, WalkConfig};
use flypipe_sim::world::EnvSpec;
use flypipe_sim::{Body, Physics};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The stage's parameters (pipeline.yaml documents each).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// MuJoCo's settings; must equal `calibrate`'s (the drive map is measured under them).
    pub physics: Physics,
    /// The walking task (observation, reward, terminations).
    pub walk: WalkConfig,
    /// Settling, warm-up and action noise of each episode.
    pub episode: EpisodeConfig,
    /// The expert's feedback on the reference error.
    pub tracking: TrackingGains,
    /// The Gaussian teacher's std, in normalised action units.
    pub action_std: f64,
    /// Episodes per (command, start).
    pub episodes_per_command: usize,
    /// How episodes start (rest, walking).
    pub starts: Vec<StartKind>,
    /// Also roll out each turning command mirrored (psi -> -psi).
    pub mirror_turns: bool,
    /// Keep only successful episodes longer than this many control steps (paper Sec. 4).
    pub min_length: usize,
    /// Seed of the episodes' streams.
    pub seed: u64,
    /// Repetitions per (command, start) held out as `val_seed`.
    pub heldout_seeds: usize,
    /// Also roll out held-out commands between the grid's (`val_command`).
    pub heldout_commands: bool,
    /// Queries of the teacher-ambiguity measurement (0: not measured).
    pub ambiguity_queries: usize,
}

impl Params {
    /// The task set-up recorded in `env.json`.
    pub fn env_spec(&self) -> EnvSpec {
        EnvSpec {
            physics: self.physics.clone(),
            walk: self.walk.clone(),
            episode: self.episode.clone(),
            tracking: self.tracking.clone(),
            action_std: self.action_std,
            starts: self.starts.clone(),
            mirror_turns: self.mirror_turns,
        }
    }
}

/// Commands halfway between consecutive grid commands (cm/s, rad/s), with mirrored turns.
pub fn between_commands(grid: &[[f64; 2]], mirror: bool) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = grid.windows(2).map(|w| [0.5 * (w[0][0] + w[1][0]), 0.5 * (w[0][1] + w[1][1])]).collect();
    if mirror {
        let turns: Vec<[f64; 2]> = out.iter().filter(|c| c[1] != 0.0).map(|c| [c[0], -c[1]]).collect();
        out.extend(turns);
    }
    out
}

const OBS_DOCS: [(&str, &str); 12] = [
    ("joint_angles", "rad, legs LF LM LH RF RM RH x Coxa Coxa_roll Coxa_yaw Femur Femur_roll Tibia Tarsus1"),
    ("joint_velocities", "rad/s x 0.01"),
    ("actuator_forces", "actuator force / force range"),
    ("adhesion", "last applied adhesion level [0, 1] per leg"),
    ("thorax_linvel_body", "cm/s, body frame"),
    ("thorax_angvel_body", "rad/s x 0.1, body frame"),
    ("world_z_in_body", "unit vector"),
    ("thorax_height", "mm"),
    ("leg_contact_forces_body", "per leg, Tibia..Tarsus5 summed, adhesion pull removed, body frame, x 0.1"),
    ("reference", "n_ref frames: (dx, dy) mm in the body frame, sin and cos of the heading difference"),
    ("cpg_clock", "a CPG clock per leg: sin theta, cos theta, magnitude r (walk.clock_obs: command = the command clock, no feedback; a stated deviation from the paper)"),
    ("vision", "walk.vision: left then right eye, render_px^2 RGB downsampled to out_px^2 gray (BT.601 luma in [0, 1], rows top to bottom)"),
];

/// Runs the stage into `out`; returns the metrics record.
pub fn run(flygym_dir: &Path, cal: &Calibration, p: &Params, threads: usize, out: &Path) -> Result<serde_json::Value> {
    anyhow::ensure!(p.heldout_seeds < p.episodes_per_command || p.episodes_per_command == 0, "heldout_seeds {} leaves no training repetition of {} per command", p.heldout_seeds, p.episodes_per_command);
    let fly = cal.body(flygym_dir, &p.env_spec().fly_config(), &p.physics)?;
    p.walk.vision.check().context("rollouts.params.walk.vision")?;
    flypipe_sim::vision::check_renderer(fly.model(), &p.walk.vision)?;
    let steps = PreprogrammedSteps::load(flygym_dir)?;
    let inverse = cal.map().inverse();
    let expert = ExpertConfig { cpg_freq: cal.cpg_freq, action_std: p.action_std, phase: p.walk.clock_obs.teacher_phase(), ..ExpertConfig::default() };
    let mut commands: Vec<[f64; 2]> = cal.grid.clone();
    if p.mirror_turns {
        for c in &cal.grid {
            if c[1] != 0.0 {
                commands.push([c[0], -c[1]]);
            }
        }
    }
    // Episodes: command x start x repetition (the last `heldout_seeds` held out), then the
    // held-out commands.
    let mut jobs = vec![];
    for c in &commands {
        for &s in &p.starts {
            for k in 0..p.episodes_per_command {
                jobs.push((*c, s, if k + p.heldout_seeds >= p.episodes_per_command { "val_seed" } else { "train" }));
            }
        }
    }
    if p.heldout_commands {
        for c in between_commands(&cal.grid, p.mirror_turns) {
            for &s in &p.starts {
                for _ in 0..p.heldout_seeds.max(1) {
                    jobs.push((c, s, "val_command"));
                }
            }
        }
    }
    let t0 = std::time::Instant::now();
    let recs = flypipe_sim::par::par_map(jobs.len(), threads, |i| {
        let (c, s, _) = jobs[i];
        let cmd = Command { v: c[0] * 10.0, psi: c[1] };
        let seed = p.seed.wrapping_mul(1_000_003).wrapping_add(i as u64);
        let ep = EpisodeConfig { ..p.episode.clone() };
        run_episode(&fly, &steps, &p.walk, &expert, &ep, cmd, Drive::Tracking(&inverse, &p.tracking), s, seed)
    });
    let wall = t0.elapsed().as_secs_f64();
    let l = fly.layout();
    let layout = obs_layout(&p.walk, l.n_joints(), l.n_adhesion());
    let obs_dim: usize = layout.iter().map(|b| b.1).sum();
    let act_dim = l.n_action();
    let mut st = Steps::default();
    let mut eps = vec![];
    let mut dropped: BTreeMap<String, usize> = BTreeMap::new();
    let mut kept = 0;
    let mut control_steps = 0usize;
    let nj = l.n_joints();
    let (mut clipped, mut joint_values) = (0usize, 0usize);
    let mut joint_sum = vec![(0.0f64, 0.0f64); nj];
    for (i, (rec, (c, s, split))) in recs.iter().zip(&jobs).enumerate() {
        let m = &rec.metrics;
        control_steps += m.length;
        let reason = if !m.success {
            m.end_reason.clone()
        } else if m.length <= p.min_length {
            "too_short".to_string()
        } else {
            String::new()
        };
        let keep = reason.is_empty();
        if keep {
            kept += 1;
            for t in 0..rec.obs.len() {
                for (j, &x) in rec.expert_mean[t][..nj].iter().enumerate() {
                    clipped += (x.abs() >= 1.0) as usize;
                    joint_sum[j].0 += x as f64;
                    joint_sum[j].1 += (x as f64).powi(2);
                }
                joint_values += nj;
                st.episode.push(i as i32);
                st.step.push(t as i32);
                st.obs.extend_from_slice(&rec.obs[t]);
                st.expert_mean.extend_from_slice(&rec.expert_mean[t]);
                st.expert_std.extend_from_slice(&rec.expert_std[t]);
                st.action.extend_from_slice(&rec.action[t]);
                st.reward.push(rec.reward[t]);
                st.cmd_speed.push((c[0] * 10.0) as f32);
                st.cmd_yaw_rate.push(c[1] as f32);
                st.start.push(s.as_str().to_string());
            }
        } else {
            *dropped.entry(reason.clone()).or_default() += 1;
        }
        eps.push(Episode {
            episode: i as i32,
            seed: p.seed.wrapping_mul(1_000_003).wrapping_add(i as u64) as i64,
            cmd_speed: (c[0] * 10.0) as f32,
            cmd_yaw_rate: c[1] as f32,
            start: s.as_str().to_string(),
            length: m.length as i32,
            success: m.success,
            kept: keep,
            drop_reason: reason,
            angle_error_deg: m.angle_error_deg as f32,
            position_error_mm: m.position_error_mm as f32,
            forward_speed_mm_s: (m.forward_speed_cm_s * 10.0) as f32,
            yaw_rate_rad_s: m.yaw_rate_rad_s as f32,
            episode_return: rec.reward.iter().sum(),
            split: split.to_string(),
        });
    }
    let data_source = "neuromechfly-hybrid-cpg-expert".to_string();
    let summary = Summary {
        obs_dim,
        act_dim,
        obs_layout: layout
            .iter()
            .map(|(n, sz)| ObsField {
                name: n.to_string(),
                size: *sz,
                doc: OBS_DOCS.iter().find(|d| d.0 == *n).map(|d| d.1.to_string()).unwrap_or_default(),
            })
            .collect(),
        act_layout: vec![
            ObsField { name: "joints".into(), size: nj, doc: "joint targets, each normalised onto its own range (calibration.json action.joint_ranges, rad)".into() },
            ObsField { name: "adhesion".into(), size: l.n_adhesion(), doc: "adhesion level a -> (a + 1) / 2; the expert's is on/off (+-1)".into() },
        ],
        control_dt: p.walk.control_dt,
        episodes_run: jobs.len(),
        episodes_kept: kept,
        dropped: dropped.clone(),
        steps: st.len(),
        data_source: data_source.clone(),
    };
    // The teacher's ambiguity (flypipe_dataset::ambiguity): with the clock block in the
    // observation and without it (the paper's observation).
    let blocks: Vec<(String, usize)> = summary.act_layout.iter().map(|b| (b.name.clone(), b.size)).collect();
    let clock_cols = flypipe_sim::walk::obs_block(&layout, "cpg_clock").unwrap_or(obs_dim..obs_dim);
    let amb = |ignore, from: &[usize]| flypipe_dataset::ambiguity::teacher_ambiguity(&st, obs_dim, act_dim, &blocks, ignore, from, p.ambiguity_queries, 5, p.seed);
    let every: Vec<usize> = (0..st.len()).collect();
    // Gait initiation: the first 25 control steps (50 ms) of rest starts, where the body shows
    // nothing of the CPG's randomly drawn phases.
    let initiation: Vec<usize> = (0..st.len()).filter(|&r| st.start[r] == "rest" && st.step[r] < 25).collect();
    let ambiguity = if st.is_empty() || p.ambiguity_queries == 0 {
        serde_json::Value::Null
    } else {
        serde_json::json!({
            "all_steps": {"without_clock": amb(clock_cols.clone(), &every), "with_clock": p.walk.clock_obs.enabled().then(|| amb(obs_dim..obs_dim, &every))},
            "gait_initiation": {"without_clock": amb(clock_cols.clone(), &initiation), "with_clock": p.walk.clock_obs.enabled().then(|| amb(obs_dim..obs_dim, &initiation))},
        })
    };
    Dataset { summary, steps: st, episodes: eps.clone() }.write(out)?;
    p.env_spec().write(out)?;
    let rows = (joint_values / nj.max(1)).max(1) as f64;
    let mut joint_std: Vec<f64> = joint_sum.iter().map(|&(s1, s2)| (s2 / rows - (s1 / rows).powi(2)).max(0.0).sqrt()).collect();
    joint_std.sort_by(f64::total_cmp);
    let kept_eps: Vec<&Episode> = eps.iter().filter(|e| e.kept).collect();
    let mean = |f: fn(&Episode) -> f32| if kept_eps.is_empty() { f64::NAN } else { kept_eps.iter().map(|e| f(e) as f64).sum::<f64>() / kept_eps.len() as f64 };
    Ok(serde_json::json!({
        "data_source": data_source,
        "body": fly.name(),
        "episodes_run": jobs.len(),
        "episodes_kept": kept,
        "dropped": dropped,
        "grid": cal.grid,
        "paper_grid": cal.paper_grid,
        "grid_scaling": {"speed": cal.speed_scale, "yaw": cal.yaw_scale, "cpg_freq_hz": cal.cpg_freq},
        "kept_mean_angle_error_deg": mean(|e| e.angle_error_deg),
        "kept_mean_position_error_mm": mean(|e| e.position_error_mm),
        "kept_mean_forward_speed_mm_s": mean(|e| e.forward_speed_mm_s),
        "control_steps_per_s": control_steps as f64 / wall,
        "action_range": cal.action.rule,
        // How much of [-1, 1] the gait uses, and how often the expert's target is clipped.
        "joint_target_std_normalised": {"min": joint_std.first(), "median": joint_std.get(joint_std.len() / 2), "max": joint_std.last()},
        "joint_target_clipped_fraction": clipped as f64 / joint_values.max(1) as f64,
        // Spread of the expert's actions among the 5 nearest observations of other episodes, / random pairs' (0: a function of the observation).
        "teacher_ambiguity": ambiguity,
        // The clock block and where the teacher's phases come from (flypipe_sim::walk::ClockObs), and
        // how often a side's tracking drive ran against the command clock's direction (all episodes).
        "clock_obs": p.walk.clock_obs.as_str(),
        "teacher_phase": p.walk.clock_obs.teacher_phase(),
        "steps_against_clock_fraction": recs.iter().map(|r| r.against_clock_steps).sum::<usize>() as f64 / control_steps.max(1) as f64,
        "splits": {
            "train": eps.iter().filter(|e| e.kept && e.split == "train").count(),
            "val_seed": eps.iter().filter(|e| e.kept && e.split == "val_seed").count(),
            "val_command": eps.iter().filter(|e| e.kept && e.split == "val_command").count(),
        },
    }))
}
