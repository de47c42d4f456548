//! Stage `rollouts`: rolls the hybrid turning expert out over the training commands (the
//! calibrated grid, each from rest and from a walking state, `episodes_per_command` seeds each),
//! in parallel over cores, keeps only successful episodes longer than `min_length` control steps
//! (paper Sec. 4, opening: "only successful episodes exceeding 100 steps") and writes the
//! `flypipe-dataset` folder (steps.parquet, episodes.parquet, summary.json).
//!
//! Determinism: episode i's seed is `seed * 1_000_003 + i`; results are collected in episode
//! order, so the output is the same for any thread count. A failed episode (termination,
//! including a numerical blow-up) is recorded in episodes.parquet with its reason and its steps
//! are not written.

use anyhow::Result;
use flypipe_dataset::{Dataset, Episode, ObsField, Steps, Summary};
use flypipe_sim::calibrate::{Calibration, TrackingGains};
use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{obs_layout, Command, WalkConfig};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The stage's parameters (pipeline.yaml documents each).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub physics: Physics,
    pub walk: WalkConfig,
    pub episode: EpisodeConfig,
    pub tracking: TrackingGains,
    pub action_std: f64,
    pub episodes_per_command: usize,
    pub starts: Vec<StartKind>,
    /// Also roll out each turning command mirrored (psi -> -psi).
    pub mirror_turns: bool,
    pub min_length: usize,
    pub seed: u64,
}

const OBS_DOCS: [(&str, &str); 10] = [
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
];

/// Runs the stage into `out`; returns the metrics record.
pub fn run(flygym_dir: &Path, cal: &Calibration, p: &Params, threads: usize, out: &Path) -> Result<serde_json::Value> {
    let fly = NeuroMechFly::build(flygym_dir, &FlyConfig::default(), &p.physics)?;
    let steps = PreprogrammedSteps::load(flygym_dir)?;
    let inverse = cal.map().inverse();
    let expert = ExpertConfig { cpg_freq: cal.cpg_freq, action_std: p.action_std, ..ExpertConfig::default() };
    let mut commands: Vec<[f64; 2]> = cal.grid.clone();
    if p.mirror_turns {
        for c in &cal.grid {
            if c[1] != 0.0 {
                commands.push([c[0], -c[1]]);
            }
        }
    }
    // Episodes: command x start x repetition.
    let mut jobs = vec![];
    for c in &commands {
        for &s in &p.starts {
            for _ in 0..p.episodes_per_command {
                jobs.push((*c, s));
            }
        }
    }
    let t0 = std::time::Instant::now();
    let recs = flypipe_sim::par::par_map(jobs.len(), threads, |i| {
        let (c, s) = jobs[i];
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
    for (i, (rec, (c, s))) in recs.iter().zip(&jobs).enumerate() {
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
        control_dt: p.walk.control_dt,
        episodes_run: jobs.len(),
        episodes_kept: kept,
        dropped: dropped.clone(),
        steps: st.len(),
        data_source: data_source.clone(),
    };
    Dataset { summary, steps: st, episodes: eps.clone() }.write(out)?;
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
    }))
}
