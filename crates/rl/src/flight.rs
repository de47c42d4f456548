//! The flight policy in the loop (issue 38, stage 3): episodes of the flight task
//! (`flypipe_sim::flight::episode`) flown by a policy, batched `num_envs` at a time through its
//! forward pass (the mean action, as evaluation does everywhere), or by the expert on the same
//! starts. The observation is the task's own ([`flypipe_sim::flight::task::observe`]): body
//! sensors and the reference; the expert's label never enters it.

use anyhow::{ensure, Result};
use flypipe_nn::il::ClosedLoopScore;
use flypipe_nn::Policy;
use flypipe_sim::flight::action::ACT_DIM;
use flypipe_sim::flight::body::FlightBody;
use flypipe_sim::flight::episode::{Drive, FlightEpisode, TracePoint};
use flypipe_sim::flight::spec::FlightSpec;
use flypipe_sim::flight::task::{FlightCommand, FlightMetrics, OBS_DIM};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Which episodes a flight evaluation flies: every command `episodes_per_command` times, the
/// seeds counted up from `seed`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightEpisodes {
    /// Episodes per command.
    pub episodes_per_command: usize,
    /// The first episode's seed (the others follow); keep it apart from the rollouts' seeds.
    pub seed: u64,
    /// Episodes flown together through one batched forward pass.
    pub num_envs: usize,
}

impl FlightEpisodes {
    /// The (command, seed) list, command by command.
    pub fn list(&self, commands: &[FlightCommand]) -> Vec<(FlightCommand, u64)> {
        let mut out = Vec::new();
        for c in commands {
            for _ in 0..self.episodes_per_command {
                out.push((*c, self.seed + out.len() as u64));
            }
        }
        out
    }
}

/// One flown episode.
#[derive(Debug, Clone, Serialize)]
pub struct FlightRun {
    /// What was commanded.
    pub command: FlightCommand,
    /// Its start's seed.
    pub seed: u64,
    /// What it measured over the steps it flew.
    pub metrics: FlightMetrics,
    /// The heading error over the whole horizon, every step after a termination counting 180
    /// degrees (so a short flight never scores better than a full one).
    pub horizon_heading_error_deg: f64,
    /// The distance from the reference over the whole horizon, every step after a termination
    /// counting the termination distance (`task.max_distance`).
    pub horizon_distance_mm: f64,
    /// The centre of mass and the reference after every step.
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
}

/// Flies `list` with `pol` at the wings (its mean action), or with the expert when `pol` is
/// `None`, `num_envs` episodes at a time; clears the policy's state.
pub fn fly(body: &FlightBody, spec: &FlightSpec, mut pol: Option<&mut dyn Policy>, list: &[(FlightCommand, u64)], num_envs: usize) -> Result<Vec<FlightRun>> {
    if let Some(p) = &pol {
        ensure!(p.config().obs_dim == OBS_DIM && p.config().act_dim == ACT_DIM, "the policy is {} -> {}, the flight task {OBS_DIM} -> {ACT_DIM}", p.config().obs_dim, p.config().act_dim);
    }
    let mut out = Vec::with_capacity(list.len());
    for chunk in list.chunks(num_envs.max(1)) {
        let mut eps = chunk.iter().map(|(c, s)| FlightEpisode::new(body, &spec.gains, &spec.task, *c, *s)).collect::<Result<Vec<_>>>()?;
        if let Some(p) = pol.as_mut() {
            p.reset();
        }
        let mut last: Vec<Vec<f32>> = eps.iter().map(|e| e.observe()).collect();
        while eps.iter().any(|e| !e.done()) {
            match pol.as_mut() {
                Some(p) => {
                    for (e, o) in eps.iter().zip(last.iter_mut()) {
                        if !e.done() {
                            *o = e.observe();
                        }
                    }
                    let flat: Vec<f32> = last.concat();
                    let obs = Tensor::from_slice(&flat).view([eps.len() as i64, OBS_DIM as i64]);
                    let g = tch::no_grad(|| p.step(&obs));
                    let act = Vec::<f32>::try_from(g.mean.flatten(0, -1))?;
                    for (i, e) in eps.iter_mut().enumerate() {
                        if !e.done() {
                            e.step(Drive::Action(&act[i * ACT_DIM..(i + 1) * ACT_DIM]))?;
                        }
                    }
                }
                None => {
                    for e in eps.iter_mut().filter(|e| !e.done()) {
                        e.step(Drive::Expert)?;
                    }
                }
            }
        }
        for (e, (c, s)) in eps.into_iter().zip(chunk) {
            let m = e.metrics();
            let (horizon_heading_error_deg, horizon_distance_mm) = horizon_errors(&m, spec.task.duration, spec.task.max_distance);
            out.push(FlightRun { command: *c, seed: *s, horizon_heading_error_deg, horizon_distance_mm, metrics: m, trace: e.trace });
        }
    }
    if let Some(p) = pol {
        p.reset();
    }
    Ok(out)
}

/// An episode's heading error (deg) and distance (mm) over the whole `duration`, the steps after
/// a termination counting 180 degrees and `max_distance`.
pub fn horizon_errors(m: &FlightMetrics, duration: f64, max_distance: f64) -> (f64, f64) {
    let flown = (m.flown / duration).clamp(0.0, 1.0);
    (m.heading_error_deg * flown + 180.0 * (1.0 - flown), m.distance_mean * flown + max_distance * (1.0 - flown))
}

/// The fraction of episodes that reached the end, and the mean heading error over the horizon
/// (IL's closed-loop score, for `select_by: closed_loop`).
pub fn score(runs: &[FlightRun]) -> ClosedLoopScore {
    let n = runs.len().max(1) as f64;
    ClosedLoopScore {
        survival: runs.iter().filter(|r| r.metrics.success).count() as f64 / n,
        horizon_angle_error_deg: runs.iter().map(|r| r.horizon_heading_error_deg).sum::<f64>() / n,
    }
}

/// Per command: episodes, successes, the horizon errors and the means of the episodes' own
/// metrics (over the steps each flew).
pub fn by_command(runs: &[FlightRun]) -> Vec<serde_json::Value> {
    let mut cmds: Vec<FlightCommand> = Vec::new();
    for r in runs {
        if !cmds.contains(&r.command) {
            cmds.push(r.command);
        }
    }
    cmds.iter()
        .map(|c| {
            let rs: Vec<&FlightRun> = runs.iter().filter(|r| r.command == *c).collect();
            let n = rs.len() as f64;
            let mean = |f: fn(&FlightMetrics) -> f64| rs.iter().map(|r| f(&r.metrics)).sum::<f64>() / n;
            let horizon = |f: fn(&FlightRun) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n;
            serde_json::json!({
                "speed_mm_s": c.speed, "yaw_rate_rad_s": c.yaw_rate, "episodes": rs.len(),
                "success": rs.iter().filter(|r| r.metrics.success).count() as f64 / n,
                "flown_s": mean(|m| m.flown),
                "horizon_heading_error_deg": horizon(|r| r.horizon_heading_error_deg), "horizon_distance_mm": horizon(|r| r.horizon_distance_mm), "distance_mean_mm": mean(|m| m.distance_mean), "heading_error_deg": mean(|m| m.heading_error_deg),
                "height_error_mm": mean(|m| m.height_error), "reward_mean": mean(|m| m.reward_mean), "yaw_rate_rad_s_flown": mean(|m| m.yaw_rate),
            })
        })
        .collect()
}

/// Writes every run's steps as `path` (Parquet): `flyer` (e.g. `policy`, `expert`),
/// `episode` (its index in the list), `speed_mm_s`, `yaw_rate_rad_s`, `seed`, `step`, the
/// centre of mass `x`, `y`, `z` and the reference `ref_x`, `ref_y`, `ref_z` (mm).
pub fn write_trajectories(path: &std::path::Path, flyers: &[(&str, &[FlightRun])]) -> Result<()> {
    use flypipe_nn::logs::{f64s, i64s, write_parquet};
    let rows = || flyers.iter().flat_map(|(name, runs)| runs.iter().enumerate().flat_map(move |(i, r)| r.trace.iter().enumerate().map(move |(k, p)| (*name, i, r, k, p))));
    let names: Vec<String> = rows().map(|(n, ..)| n.to_string()).collect();
    let cols: Vec<(&str, arrow_array::ArrayRef)> = vec![
        ("flyer", std::sync::Arc::new(arrow_array::StringArray::from(names))),
        ("episode", i64s(rows().map(|(_, i, ..)| i))),
        ("speed_mm_s", f64s(rows().map(|(_, _, r, ..)| r.command.speed))),
        ("yaw_rate_rad_s", f64s(rows().map(|(_, _, r, ..)| r.command.yaw_rate))),
        ("seed", i64s(rows().map(|(_, _, r, ..)| r.seed as usize))),
        ("step", i64s(rows().map(|(_, _, _, k, _)| k))),
        ("x", f64s(rows().map(|(.., p)| p.com[0]))),
        ("y", f64s(rows().map(|(.., p)| p.com[1]))),
        ("z", f64s(rows().map(|(.., p)| p.com[2]))),
        ("ref_x", f64s(rows().map(|(.., p)| p.reference[0]))),
        ("ref_y", f64s(rows().map(|(.., p)| p.reference[1]))),
        ("ref_z", f64s(rows().map(|(.., p)| p.reference[2]))),
    ];
    write_parquet(path, cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_flight_never_scores_better_than_a_full_one() {
        let full = FlightMetrics { success: true, flown: 0.6, distance_mean: 3.0, distance_max: 9.0, heading_error_deg: 6.0, height_error: 0.1, speed_late: 200.0, reward_mean: 0.3, yaw_rate: 0.0 };
        assert_eq!(horizon_errors(&full, 0.6, 20.0), (6.0, 3.0));
        // A flight that ends a third of the way in with small errors up to its end.
        let short = FlightMetrics { success: false, flown: 0.2, distance_mean: 1.0, heading_error_deg: 2.0, ..full.clone() };
        let (h, d) = horizon_errors(&short, 0.6, 20.0);
        assert!((h - (2.0 / 3.0 + 120.0)).abs() < 1e-9 && (d - (1.0 / 3.0 + 40.0 / 3.0)).abs() < 1e-9, "{h} {d}");
        assert!(h > 6.0 && d > 3.0);
    }
}
