//! Stage `flight_rollouts`: flies the flight expert (`flypipe_sim::flight`: NeuroMechFly with
//! MuJoCo fluid forces, our wing-beat generator and controller; not flybody) over the flight
//! commands, `episodes_per_command` seeds each, in parallel over cores; keeps only successful
//! episodes longer than `min_length` control steps (as the walking rollouts) and writes the
//! `flypipe-dataset` folder (steps.parquet, episodes.parquet, summary.json) and `flight.json`
//! (`flypipe_sim::flight::spec::FlightSpec`: body, task, gains), from which the later flight
//! stages rebuild the same world.
//!
//! Each step's `expert_mean` is the expert's action at that state
//! (`flypipe_sim::flight::action`: the generator's modulations, normalised), `expert_std` the
//! stated `action_std`, `action` what was applied (the expert's own). Held out (`split =
//! val_seed`): the last `heldout_seeds` repetitions of every command. Episode i's seed is
//! `seed * 1_000_003 + i`, results collected in episode order: the output does not depend on the
//! thread count.

#![deny(missing_docs)]

use anyhow::{ensure, Result};
use flypipe_dataset::{Dataset, Episode, ObsField, Steps, Summary};
use flypipe_sim::flight::action::{self, ACT_DIM};
use flypipe_sim::flight::body::FlightConfig;
use flypipe_sim::flight::controller::Gains;
use flypipe_sim::flight::episode::{Drive, FlightEpisode};
use flypipe_sim::flight::spec::{self, FlightSpec};
use flypipe_sim::flight::task::{FlightCommand, FlightMetrics, FlightTask, OBS_DIM};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The stage's parameters (pipeline.yaml documents each).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// The flight body.
    pub body: FlightConfig,
    /// The task (episode, control step, start, reference, termination, reward).
    pub task: FlightTask,
    /// The expert controller's gains.
    pub gains: Gains,
    /// What to fly.
    pub commands: Vec<FlightCommand>,
    /// Episodes per command.
    pub episodes_per_command: usize,
    /// Repetitions per command held out as `val_seed`.
    pub heldout_seeds: usize,
    /// The Gaussian teacher's std, in normalised action units.
    pub action_std: f64,
    /// Keep only successful episodes longer than this many control steps.
    pub min_length: usize,
    /// Seed of the episodes' starts.
    pub seed: u64,
}

impl Params {
    /// The set-up recorded in `flight.json`.
    pub fn spec(&self) -> FlightSpec {
        FlightSpec { body: self.body.clone(), task: self.task.clone(), gains: self.gains.clone() }
    }
}

/// One expert episode's recorded steps.
struct Record {
    obs: Vec<f32>,
    label: Vec<f32>,
    reward: Vec<f32>,
    metrics: FlightMetrics,
}

/// Episode `i`'s seed.
pub fn episode_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(i as u64)
}

/// Runs the stage into `out`; returns the metrics record.
pub fn run(flygym_dir: &Path, p: &Params, threads: usize, out: &Path) -> Result<serde_json::Value> {
    ensure!(p.heldout_seeds < p.episodes_per_command, "heldout_seeds {} leaves no training repetition of {} per command", p.heldout_seeds, p.episodes_per_command);
    ensure!(!p.commands.is_empty(), "flight_rollouts.params.commands is empty");
    ensure!(p.action_std > 0.0, "flight_rollouts.params.action_std must be positive");
    let spec = p.spec();
    let body = spec.build_body(flygym_dir)?;
    let jobs: Vec<(FlightCommand, &str)> = p
        .commands
        .iter()
        .flat_map(|c| (0..p.episodes_per_command).map(move |k| (*c, if k + p.heldout_seeds >= p.episodes_per_command { "val_seed" } else { "train" })))
        .collect();
    let t0 = std::time::Instant::now();
    let recs = flypipe_sim::par::par_map(jobs.len(), threads, |i| -> Result<Record> {
        let mut ep = FlightEpisode::new(&body, &p.gains, &p.task, jobs[i].0, episode_seed(p.seed, i))?;
        let (mut obs, mut label, mut reward) = (Vec::new(), Vec::new(), Vec::new());
        while !ep.done() {
            obs.extend(ep.observe());
            let o = ep.step(Drive::Expert)?;
            label.extend_from_slice(&o.label);
            reward.push(o.reward as f32);
        }
        Ok(Record { obs, label, reward, metrics: ep.metrics() })
    });
    let wall = t0.elapsed().as_secs_f64();
    let mut st = Steps::default();
    let mut eps = Vec::with_capacity(jobs.len());
    let mut dropped: BTreeMap<String, usize> = BTreeMap::new();
    let (mut kept, mut flown) = (0usize, 0.0f64);
    let std = vec![p.action_std as f32; ACT_DIM];
    for (i, (rec, (cmd, split))) in recs.into_iter().zip(&jobs).enumerate() {
        let rec = rec?;
        let m = &rec.metrics;
        let len = rec.reward.len();
        flown += m.flown;
        let reason = if !m.success {
            "too_far".to_string()
        } else if len <= p.min_length {
            "too_short".to_string()
        } else {
            String::new()
        };
        let keep = reason.is_empty();
        if keep {
            kept += 1;
            for t in 0..len {
                st.episode.push(i as i32);
                st.step.push(t as i32);
                st.obs.extend_from_slice(&rec.obs[t * OBS_DIM..(t + 1) * OBS_DIM]);
                let a = &rec.label[t * ACT_DIM..(t + 1) * ACT_DIM];
                st.expert_mean.extend_from_slice(a);
                st.expert_std.extend_from_slice(&std);
                st.action.extend_from_slice(a);
                st.reward.push(rec.reward[t]);
                st.cmd_speed.push(cmd.speed as f32);
                st.cmd_yaw_rate.push(cmd.yaw_rate as f32);
                st.start.push("air".to_string());
            }
        } else {
            *dropped.entry(reason.clone()).or_default() += 1;
        }
        eps.push(Episode {
            episode: i as i32,
            seed: episode_seed(p.seed, i) as i64,
            cmd_speed: cmd.speed as f32,
            cmd_yaw_rate: cmd.yaw_rate as f32,
            start: "air".into(),
            length: len as i32,
            success: m.success,
            kept: keep,
            drop_reason: reason,
            angle_error_deg: m.heading_error_deg as f32,
            position_error_mm: m.distance_mean as f32,
            forward_speed_mm_s: m.speed_late as f32,
            yaw_rate_rad_s: m.yaw_rate as f32,
            episode_return: rec.reward.iter().sum(),
            split: split.to_string(),
        });
    }
    let summary = Summary {
        obs_dim: OBS_DIM,
        act_dim: ACT_DIM,
        obs_layout: spec::obs_layout().into_iter().map(|(n, s, d)| ObsField { name: n.into(), size: s, doc: d.into() }).collect(),
        act_layout: action::LAYOUT.iter().map(|(n, s, d)| ObsField { name: n.to_string(), size: *s, doc: d.to_string() }).collect(),
        control_dt: p.task.control_step,
        episodes_run: jobs.len(),
        episodes_kept: kept,
        dropped: dropped.clone(),
        steps: st.len(),
        data_source: spec::DATA_SOURCE.into(),
    };
    Dataset { summary, steps: st, episodes: eps.clone() }.write(out)?;
    spec.write(out)?;
    let by_command: Vec<serde_json::Value> = p
        .commands
        .iter()
        .map(|c| {
            let e: Vec<&Episode> = eps.iter().filter(|e| e.cmd_speed == c.speed as f32 && e.cmd_yaw_rate == c.yaw_rate as f32).collect();
            let ok: Vec<&&Episode> = e.iter().filter(|e| e.success).collect();
            let mean = |f: fn(&Episode) -> f32| if ok.is_empty() { f64::NAN } else { ok.iter().map(|e| f(e) as f64).sum::<f64>() / ok.len() as f64 };
            serde_json::json!({"speed_mm_s": c.speed, "yaw_rate_rad_s": c.yaw_rate, "episodes": e.len(), "successful": ok.len(),
                "distance_mean_mm": mean(|e| e.position_error_mm), "heading_error_deg": mean(|e| e.angle_error_deg), "speed_late_mm_s": mean(|e| e.forward_speed_mm_s), "yaw_rate_rad_s": mean(|e| e.yaw_rate_rad_s)})
        })
        .collect();
    Ok(serde_json::json!({
        "data_source": spec::DATA_SOURCE,
        "episodes_run": jobs.len(),
        "episodes_kept": kept,
        "dropped": dropped,
        "steps": eps.iter().filter(|e| e.kept).map(|e| e.length as usize).sum::<usize>(),
        "by_command": by_command,
        "simulated_s": flown,
        "wall_s_per_simulated_s": wall / flown.max(1e-9),
        "threads": threads,
        "splits": {"train": eps.iter().filter(|e| e.kept && e.split == "train").count(), "val_seed": eps.iter().filter(|e| e.kept && e.split == "val_seed").count()},
    }))
}
