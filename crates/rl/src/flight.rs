//! The flight policy in the loop (issue 38, stage 3): episodes of the flight task
//! (`flypipe_sim::flight::episode`) flown by a policy, batched `num_envs` at a time through its
//! forward pass (the mean action, as evaluation does everywhere), or by the expert on the same
//! starts. The observation is the task's own ([`flypipe_sim::flight::task::observe`]): body
//! sensors and the reference; the expert's label never enters it.

use crate::dagger::{DaggerParams, Rollout};
use crate::imitation::{ClosedLoop, RoundRollouts};
use anyhow::{ensure, Result};
use flypipe_nn::il::ClosedLoopScore;
use flypipe_nn::Policy;
use flypipe_sim::flight::action::ACT_DIM;
use flypipe_sim::flight::body::FlightBody;
use flypipe_sim::flight::episode::{Drive, FlightEpisode, TracePoint};
use flypipe_sim::flight::spec::FlightSpec;
use flypipe_sim::flight::task::{FlightCommand, FlightMetrics, OBS_DIM};
use flypipe_sim::rng::Rng;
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

/// The distinct commands of a flight dataset's episodes, in their first episode's order.
pub fn commands(episodes: &[flypipe_dataset::Episode]) -> Vec<FlightCommand> {
    let mut out: Vec<FlightCommand> = Vec::new();
    for e in episodes {
        let c = FlightCommand { speed: e.cmd_speed as f64, yaw_rate: e.cmd_yaw_rate as f64 };
        if !out.contains(&c) {
            out.push(c);
        }
    }
    out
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
    /// The pose after every step, flat, `nq` values each ([`FlightEpisode::poses`]).
    #[serde(skip)]
    pub poses: Vec<f64>,
    /// Values per pose.
    #[serde(skip)]
    pub nq: usize,
}

/// Labels and expert mixing for [`fly_with`] (DAgger's roll-outs).
#[derive(Debug, Clone, Copy, Default)]
pub struct FlyOptions {
    /// Keep every step's observation, the expert's label there and the applied action.
    pub label: bool,
    /// Probability per step that the expert acts instead of the policy.
    pub expert_mix: f64,
    /// Seed of the mixing draws (one stream per episode of the list).
    pub mix_seed: u64,
}

/// Flies `list` with `pol` at the wings (its mean action), or with the expert when `pol` is
/// `None`, `num_envs` episodes at a time; clears the policy's state.
pub fn fly(body: &FlightBody, spec: &FlightSpec, pol: Option<&mut dyn Policy>, list: &[(FlightCommand, u64)], num_envs: usize) -> Result<Vec<FlightRun>> {
    Ok(fly_with(body, spec, pol, list, num_envs, &FlyOptions::default())?.0)
}

/// [`fly`] with labels and expert mixing: also every episode's labelled steps when
/// `opts.label` (the observation before each step, the expert's action there, the action
/// applied, clipped to [-1, 1]).
pub fn fly_with(body: &FlightBody, spec: &FlightSpec, mut pol: Option<&mut dyn Policy>, list: &[(FlightCommand, u64)], num_envs: usize, opts: &FlyOptions) -> Result<(Vec<FlightRun>, Vec<Rollout>)> {
    if let Some(p) = &pol {
        ensure!(p.config().obs_dim == OBS_DIM && p.config().act_dim == ACT_DIM, "the policy is {} -> {}, the flight task {OBS_DIM} -> {ACT_DIM}", p.config().obs_dim, p.config().act_dim);
    }
    ensure!((0.0..=1.0).contains(&opts.expert_mix), "expert_mix {} is not a probability", opts.expert_mix);
    let mut out = Vec::with_capacity(list.len());
    let mut labelled = Vec::new();
    for (b, chunk) in list.chunks(num_envs.max(1)).enumerate() {
        let base = b * num_envs.max(1);
        let mut eps = chunk.iter().map(|(c, s)| FlightEpisode::new(body, &spec.gains, &spec.task, *c, *s)).collect::<Result<Vec<_>>>()?;
        let mut mix: Vec<Rng> = (0..chunk.len()).map(|i| Rng::stream(opts.mix_seed, (base + i) as u64)).collect();
        let mut lab: Vec<Rollout> = chunk
            .iter()
            .enumerate()
            .map(|(i, (c, s))| Rollout { episode: base + i, seed: *s, cmd: (c.speed as f32, c.yaw_rate as f32), start: "air".into(), obs: vec![], expert: vec![], applied: vec![] })
            .collect();
        if let Some(p) = pol.as_mut() {
            p.reset();
        }
        // Each episode's latest observation (an ended one keeps its last row in the batch); the
        // expert alone needs none unless its steps are labelled.
        let observing = pol.is_some() || opts.label;
        let mut last: Vec<Vec<f32>> = vec![vec![0.0; OBS_DIM]; eps.len()];
        while eps.iter().any(|e| !e.done()) {
            for (e, o) in eps.iter().zip(last.iter_mut()) {
                if observing && !e.done() {
                    *o = e.observe();
                }
            }
            let act: Option<Vec<f32>> = match pol.as_mut() {
                Some(p) => {
                    let flat: Vec<f32> = last.concat();
                    let obs = Tensor::from_slice(&flat).view([eps.len() as i64, OBS_DIM as i64]);
                    let g = tch::no_grad(|| p.step(&obs));
                    Some(Vec::<f32>::try_from(g.mean.flatten(0, -1))?)
                }
                None => None,
            };
            for (i, e) in eps.iter_mut().enumerate() {
                if e.done() {
                    continue;
                }
                let expert_acts = act.is_none() || (opts.expert_mix > 0.0 && mix[i].uniform() < opts.expert_mix);
                let a = act.as_ref().map(|a| &a[i * ACT_DIM..(i + 1) * ACT_DIM]);
                let o = if expert_acts { e.step(Drive::Expert)? } else { e.step(Drive::Action(a.expect("a policy acts")))? };
                if opts.label {
                    let l = &mut lab[i];
                    l.obs.extend_from_slice(&last[i]);
                    l.expert.extend_from_slice(&o.label);
                    match (expert_acts, a) {
                        (false, Some(a)) => l.applied.extend(a.iter().map(|x| x.clamp(-1.0, 1.0))),
                        _ => l.applied.extend_from_slice(&o.label),
                    }
                }
            }
        }
        for (e, (c, s)) in eps.into_iter().zip(chunk) {
            let m = e.metrics();
            let (horizon_heading_error_deg, horizon_distance_mm) = horizon_errors(&m, spec.task.duration, spec.task.max_distance);
            let nq = e.nq();
            out.push(FlightRun { command: *c, seed: *s, horizon_heading_error_deg, horizon_distance_mm, metrics: m, trace: e.trace, poses: e.poses, nq });
        }
        if opts.label {
            labelled.extend(lab);
        }
    }
    if let Some(p) = pol {
        p.reset();
    }
    Ok((out, labelled))
}

/// IL's closed loop on flight ([`ClosedLoop`]): the check flies one held-out start per command,
/// a DAgger round `dagger.episodes_per_task` starts per command (seeds of their own: from
/// `dagger.seed` and the round, `* 1_000_003 + i`), the expert labelling every step.
pub struct FlightLoop<'a> {
    /// The body.
    pub body: &'a FlightBody,
    /// Task and expert.
    pub spec: &'a FlightSpec,
    /// The commands (the dataset's).
    pub commands: Vec<FlightCommand>,
    /// The check's episodes.
    pub check: Vec<(FlightCommand, u64)>,
    /// Episodes per batched forward pass.
    pub num_envs: usize,
    /// The teacher's std of the dataset.
    pub action_std: f32,
}

impl ClosedLoop for FlightLoop<'_> {
    fn enabled(&self) -> bool {
        true
    }

    fn check(&self, pol: &mut dyn Policy) -> Result<ClosedLoopScore> {
        Ok(score(&fly(self.body, self.spec, Some(pol), &self.check, self.num_envs)?))
    }

    fn roll(&self, pol: &mut dyn Policy, round: usize, beta: f64, dagger: &DaggerParams) -> Result<RoundRollouts> {
        let round_seed = dagger.seed.wrapping_add(round as u64 * 7919);
        let mut list = Vec::new();
        for c in &self.commands {
            for _ in 0..dagger.episodes_per_task {
                list.push((*c, round_seed.wrapping_mul(1_000_003).wrapping_add(list.len() as u64)));
            }
        }
        let (runs, labelled) = fly_with(self.body, self.spec, Some(pol), &list, self.num_envs, &FlyOptions { label: true, expert_mix: beta, mix_seed: dagger.seed ^ round as u64 })?;
        let mut detail = serde_json::Map::new();
        detail.insert("rollouts_by_command".into(), serde_json::Value::Array(by_command(&runs)));
        Ok(RoundRollouts { labelled, score: score(&runs), count: list.len(), detail })
    }

    fn action_std(&self) -> f32 {
        self.action_std
    }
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
/// centre of mass `x`, `y`, `z` and the reference `ref_x`, `ref_y`, `ref_z` (mm), the reference
/// heading `ref_heading_rad`, and the pose `qpos_0` ... (MuJoCo's `qpos`, for the snapshots).
pub fn write_trajectories(path: &std::path::Path, flyers: &[(&str, &[FlightRun])]) -> Result<()> {
    use flypipe_nn::logs::{f64s, i64s, write_parquet};
    let rows = || flyers.iter().flat_map(|(name, runs)| runs.iter().enumerate().flat_map(move |(i, r)| r.trace.iter().enumerate().map(move |(k, p)| (*name, i, r, k, p))));
    let nq = flyers.iter().flat_map(|(_, runs)| runs.iter()).map(|r| r.nq).next().unwrap_or(0);
    ensure!(flyers.iter().flat_map(|(_, runs)| runs.iter()).all(|r| r.nq == nq && r.poses.len() == nq * r.trace.len()), "{}: the flights' poses differ in length", path.display());
    let names: Vec<String> = rows().map(|(n, ..)| n.to_string()).collect();
    let mut cols: Vec<(String, arrow_array::ArrayRef)> = vec![
        ("flyer".into(), std::sync::Arc::new(arrow_array::StringArray::from(names))),
        ("episode".into(), i64s(rows().map(|(_, i, ..)| i))),
        ("speed_mm_s".into(), f64s(rows().map(|(_, _, r, ..)| r.command.speed))),
        ("yaw_rate_rad_s".into(), f64s(rows().map(|(_, _, r, ..)| r.command.yaw_rate))),
        ("seed".into(), i64s(rows().map(|(_, _, r, ..)| r.seed as usize))),
        ("step".into(), i64s(rows().map(|(_, _, _, k, _)| k))),
        ("x".into(), f64s(rows().map(|(.., p)| p.com[0]))),
        ("y".into(), f64s(rows().map(|(.., p)| p.com[1]))),
        ("z".into(), f64s(rows().map(|(.., p)| p.com[2]))),
        ("ref_x".into(), f64s(rows().map(|(.., p)| p.reference[0]))),
        ("ref_y".into(), f64s(rows().map(|(.., p)| p.reference[1]))),
        ("ref_z".into(), f64s(rows().map(|(.., p)| p.reference[2]))),
        ("ref_heading_rad".into(), f64s(rows().map(|(.., p)| p.ref_heading))),
    ];
    for q in 0..nq {
        cols.push((format!("qpos_{q}"), f64s(rows().map(move |(_, _, r, k, _)| r.poses[k * nq + q]))));
    }
    write_parquet(path, cols.iter().map(|(n, c)| (n.as_str(), c.clone())).collect())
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
