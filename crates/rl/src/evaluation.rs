//! The study's evaluation (paper Sec. 4, Table 1): a policy or the expert in closed loop on a
//! fixed list of conditions, each a command in the paper's units scaled onto this body's grid
//! (the calibration's `speed_scale`, `yaw_scale`), or a command schedule scaled segment by
//! segment (the composite sequence of Fig. 6b), and a start (walking or rest), several episodes
//! each, the policy's deterministic mean action. Under a schedule the speed and yaw-rate errors
//! compare with the schedule's mean command over the horizon. The `eval` and `eval_expert` stages
//! are thin binaries over this module.
//!
//! The first episode of every condition is also kept step by step (`trajectories.parquet`,
//! [`write_trajectories`]), for the figures.
//!
//! Every episode is one row of `episodes.parquet` ([`write_episodes`]): the horizon metrics of
//! [`flypipe_sim::metrics`] (a termination never scores better than walking), the same over the
//! steps survived as second columns, and survival. Summaries ([`summarize`]) are means and
//! standard deviations over a condition's episodes; the `tables` stage takes means and
//! standard deviations over seeds, as the paper's tables do.

use crate::closed_loop::{self, Driver, EpisodeResult, StepRecord};
use anyhow::{ensure, Result};
use arrow_array::{ArrayRef, StringArray};
use flypipe_nn::logs::{bools, f64s, i64s, write_parquet};
use flypipe_nn::Policy;
use flypipe_sim::calibrate::Calibration;
use flypipe_sim::rollout::StartKind;
use flypipe_sim::vec_env::{AutoReset, Task};
use flypipe_sim::walk::{Command, Segment};
use flypipe_sim::start_bank::{BankConfig, BankEpisodes};
use flypipe_sim::world::World;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// One evaluation condition, as `pipeline.yaml` states it (the paper's units): a constant
/// command (`v`, `psi`) or a command schedule (`schedule`), and a start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Row label in every output (e.g. `table1_v3_psi4`).
    pub name: String,
    /// Forward speed in the paper's units (cm/s), before scaling (constant command only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v: Option<f64>,
    /// Yaw rate in the paper's units (rad/s, > 0 counter-clockwise), before scaling (constant
    /// command only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub psi: Option<f64>,
    /// How the episode starts.
    pub start: StartKind,
    /// Instead of `v` and `psi`: a command schedule, segments `[duration s, v cm/s, psi rad/s]`
    /// in the paper's units (each scaled as `v` and `psi` are; the last one holds to the
    /// horizon's end). Never mirrored: it is one demonstration sequence, not a grid cell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<[f64; 3]>>,
}

impl Condition {
    /// A constant command.
    pub fn constant(name: &str, v: f64, psi: f64, start: StartKind) -> Condition {
        Condition { name: name.to_string(), v: Some(v), psi: Some(psi), start, schedule: None }
    }

    /// The paper's segments `[duration, v, psi]`: the schedule, or one open-ended segment.
    fn segments(&self) -> Result<Vec<[f64; 3]>> {
        let c = &self.name;
        let segs = match (self.v, self.psi, &self.schedule) {
            (Some(v), Some(psi), None) => vec![[f64::INFINITY, v, psi]],
            (None, None, Some(s)) => {
                ensure!(!s.is_empty(), "eval condition {c}: the schedule has no segment");
                ensure!(s.iter().all(|x| x[0].is_finite() && x[0] > 0.0), "eval condition {c}: every segment's duration must be finite and > 0");
                s.clone()
            }
            _ => anyhow::bail!("eval condition {c}: give either v and psi, or a schedule (not both)"),
        };
        for x in &segs {
            ensure!(x[1].is_finite() && x[2].is_finite() && x[1] >= 0.0, "eval condition {c}: v {} and psi {} must be finite, v >= 0", x[1], x[2]);
        }
        Ok(segs)
    }
}

/// What is evaluated and how often (the `eval` and `eval_expert` stages' shared parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSpec {
    /// The conditions, in output order.
    pub conditions: Vec<Condition>,
    /// Also each turning condition mirrored (psi -> -psi), as `{name}_mirrored`.
    pub mirror_turns: bool,
    /// Episodes per condition.
    pub episodes: usize,
    /// Seed of the episode seeds (start-bank picks, rest phases).
    pub seed: u64,
}

/// One episode of the evaluation list.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Planned<'a> {
    /// Its condition's resolved name.
    pub condition: &'a str,
    /// The command on this body (mm/s, rad/s) and the start.
    pub task: Task,
    /// The episode seed.
    pub seed: u64,
}

/// A condition on this body: the resolved name and the scaled command.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Resolved {
    /// `name`, or `{name}_mirrored`.
    pub name: String,
    /// The paper's command (cm/s, rad/s).
    pub paper: [f64; 2],
    /// The command used (cm/s, rad/s): the paper's times the calibration's scales. Under a
    /// schedule, both are its first segment's.
    pub scaled: [f64; 2],
    /// The start.
    pub start: StartKind,
    /// A schedule's segments on this body, `[duration s, v cm/s, psi rad/s]` (scaled).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<[f64; 3]>>,
}

impl Resolved {
    /// The episode's task on this body (mm/s, rad/s).
    pub fn task(&self) -> Task {
        let cmd = |v: f64, psi: f64| Command { v: v * 10.0, psi };
        match &self.schedule {
            None => Task::new(cmd(self.scaled[0], self.scaled[1]), self.start),
            Some(s) => Task::scheduled(s.iter().map(|x| Segment { duration_s: x[0], cmd: cmd(x[1], x[2]) }).collect(), self.start),
        }
    }
}

impl EvalSpec {
    /// The conditions on the body of `cal`, mirrored turns after their originals.
    pub fn resolve(&self, cal: &Calibration) -> Result<Vec<Resolved>> {
        self.resolve_scaled(cal.speed_scale, cal.yaw_scale)
    }

    /// As [`EvalSpec::resolve`] with the two scale factors given.
    pub fn resolve_scaled(&self, speed_scale: f64, yaw_scale: f64) -> Result<Vec<Resolved>> {
        ensure!(!self.conditions.is_empty(), "eval: no condition");
        ensure!(self.episodes > 0, "eval: episodes must be positive");
        let mut out = Vec::new();
        for c in &self.conditions {
            let segs = c.segments()?;
            let (v, psi) = (segs[0][1], segs[0][2]);
            let scaled = [v * speed_scale, psi * yaw_scale];
            let schedule = c.schedule.as_ref().map(|_| segs.iter().map(|x| [x[0], x[1] * speed_scale, x[2] * yaw_scale]).collect());
            let mirror = self.mirror_turns && c.schedule.is_none() && psi != 0.0;
            out.push(Resolved { name: c.name.clone(), paper: [v, psi], scaled, start: c.start, schedule });
            if mirror {
                out.push(Resolved { name: format!("{}_mirrored", c.name), paper: [v, -psi], scaled: [scaled[0], -scaled[1]], start: c.start, schedule: None });
            }
        }
        let mut names: Vec<&str> = out.iter().map(|r| r.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            anyhow::bail!("eval: two conditions are named {}", w[0]);
        }
        Ok(out)
    }

    /// The episode list: every condition `episodes` times, condition-major; the seeds of
    /// [`World::eval_list`] (the same list for every policy and the expert). Repetition k of a
    /// walking condition starts from the bank's capture k, so no two episodes of a condition
    /// start alike (the bank needs `episodes` captures per command: [`check_bank`]).
    pub fn plan<'a>(&self, resolved: &'a [Resolved]) -> Vec<Planned<'a>> {
        let tasks: Vec<Task> = resolved.iter().map(Resolved::task).collect();
        let list = World::eval_list(&tasks, self.episodes, self.seed);
        let mut out: Vec<Planned> = list
            .into_iter()
            .enumerate()
            .map(|(k, (task, seed))| {
                let task = if task.start == StartKind::Walking { task.with_capture(k / resolved.len()) } else { task };
                Planned { condition: resolved[k % resolved.len()].name.as_str(), task, seed }
            })
            .collect();
        out.sort_by_key(|p| resolved.iter().position(|r| r.name == p.condition));
        out
    }
}

/// Errors unless `bank` can start `spec`'s episodes held out and distinct: at least `episodes`
/// walking captures per command, each from its own expert episode ([`BankEpisodes::PerState`]),
/// and no bank seed nor rest-start seed of `plan` among `training_seeds` (the rollouts
/// dataset's episode seeds: an equal seed would replay a training episode's start).
pub fn check_bank(spec: &EvalSpec, bank: &BankConfig, plan: &[Planned], bank_seeds: &[u64], training_seeds: &[u64]) -> Result<()> {
    ensure!(
        bank.episodes == BankEpisodes::PerState,
        "eval bank: episodes must be per_state (each start its own expert episode, held out from training), not {:?}",
        bank.episodes
    );
    ensure!(
        bank.per_command >= spec.episodes,
        "eval bank: {} episodes per condition need as many distinct walking starts, bank.per_command is {}",
        spec.episodes,
        bank.per_command
    );
    let train: std::collections::BTreeSet<u64> = training_seeds.iter().copied().collect();
    if let Some(s) = bank_seeds.iter().find(|s| train.contains(s)) {
        anyhow::bail!("eval bank: expert episode seed {s} is also a rollouts episode's seed (not held out)");
    }
    if let Some(p) = plan.iter().find(|p| p.task.start == StartKind::Rest && train.contains(&p.seed)) {
        anyhow::bail!("eval plan: rest start of {} has seed {}, also a rollouts episode's seed (not held out)", p.condition, p.seed);
    }
    Ok(())
}

/// Runs `driver` (a policy or the expert) over `plan` on `world`, `num_envs` at a time; also
/// returns the per-step records of the first episode of every condition (what the figures
/// draw: trajectories, joint angles and commands, rendered snapshots).
pub fn run(world: &World, driver: Driver, plan: &[Planned], num_envs: usize, threads: usize) -> Result<(Vec<EpisodeResult>, Vec<StepRecord>)> {
    let mut env = world.env(num_envs.min(plan.len()).max(1), threads, AutoReset::Off)?;
    let list: Vec<(Task, u64)> = plan.iter().map(|p| (p.task.clone(), p.seed)).collect();
    let (results, steps) = closed_loop::run(driver, &mut env, &list, true)?;
    let first: Vec<bool> = (0..plan.len()).map(|k| plan[..k].iter().all(|p| p.condition != plan[k].condition)).collect();
    Ok((results, steps.into_iter().filter(|s| first[s.episode]).collect()))
}

/// Runs a policy (see [`run`]).
pub fn run_policy(world: &World, policy: &mut dyn Policy, plan: &[Planned], num_envs: usize, threads: usize) -> Result<(Vec<EpisodeResult>, Vec<StepRecord>)> {
    run(world, Driver::Policy(policy), plan, num_envs, threads)
}

/// Writes per-step records as `path` (Parquet, one row per step): `checkpoint`, `condition`,
/// `episode` (index in the plan), `t`, `reward`, the thorax position (mm) and heading (rad),
/// the reference's position and heading, `q_{joint}` (rad) for the actuated joints of
/// `joint_names`, `a_{k}` for the applied normalised action, and `qpos_{k}` for MuJoCo's whole
/// `qpos` (to render the body).
pub fn write_trajectories(path: &Path, plan: &[Planned], joint_names: &[String], runs: &[(&str, &[StepRecord])]) -> Result<()> {
    let rows: Vec<(&str, &StepRecord)> = runs.iter().flat_map(|(c, steps)| steps.iter().map(move |s| (*c, s))).collect();
    let Some((_, first)) = rows.first() else {
        return write_parquet(path, vec![("checkpoint", Arc::new(StringArray::from(Vec::<String>::new())) as ArrayRef)]);
    };
    let (nj, na, nq) = (first.joint_angles.len(), first.action.len(), first.qpos.len());
    ensure!(nj == joint_names.len(), "{} joint angles, {} joint names", nj, joint_names.len());
    ensure!(rows.iter().all(|(_, s)| s.joint_angles.len() == nj && s.action.len() == na && s.qpos.len() == nq), "step records of different sizes");
    let s = |f: &dyn Fn(&(&str, &StepRecord)) -> String| -> ArrayRef { Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>())) };
    let f = |f: &dyn Fn(&StepRecord) -> f64| f64s(rows.iter().map(|(_, r)| f(r)));
    let mut names: Vec<String> = Vec::new();
    let mut cols: Vec<ArrayRef> = Vec::new();
    let mut push = |n: String, c: ArrayRef| {
        names.push(n);
        cols.push(c);
    };
    push("checkpoint".into(), s(&|r| r.0.to_string()));
    push("condition".into(), s(&|r| plan[r.1.episode].condition.to_string()));
    push("episode".into(), i64s(rows.iter().map(|(_, r)| r.episode)));
    push("t".into(), i64s(rows.iter().map(|(_, r)| r.t)));
    push("reward".into(), f(&|r| r.reward as f64));
    for (k, n) in ["thorax_x_mm", "thorax_y_mm", "thorax_z_mm"].iter().enumerate() {
        push(n.to_string(), f(&|r| r.thorax[k]));
    }
    push("heading_rad".into(), f(&|r| r.heading));
    for (k, n) in ["ref_x_mm", "ref_y_mm", "ref_heading_rad"].iter().enumerate() {
        push(n.to_string(), f(&|r| r.reference[k]));
    }
    for (k, n) in joint_names.iter().enumerate() {
        push(format!("q_{n}"), f(&|r| r.joint_angles[k]));
    }
    for k in 0..na {
        push(format!("a_{k}"), f(&|r| r.action[k] as f64));
    }
    for k in 0..nq {
        push(format!("qpos_{k}"), f(&|r| r.qpos[k]));
    }
    write_parquet(path, names.iter().map(String::as_str).zip(cols).collect())
}

/// One row of `episodes.parquet`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row<'a> {
    /// What acted: `il`, `ppo` or `expert`.
    pub checkpoint: &'a str,
    /// The planned episode.
    pub planned: Planned<'a>,
    /// Its outcome.
    pub result: &'a EpisodeResult,
}

/// Writes `rows` as `path` (Parquet; one row per episode; module docs).
pub fn write_episodes(path: &Path, rows: &[Row]) -> Result<()> {
    let s = |f: &dyn Fn(&Row) -> String| -> ArrayRef { Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>())) };
    let f = |f: &dyn Fn(&Row) -> f64| f64s(rows.iter().map(f));
    write_parquet(
        path,
        vec![
            ("checkpoint", s(&|r| r.checkpoint.to_string())),
            ("condition", s(&|r| r.planned.condition.to_string())),
            ("start", s(&|r| r.planned.task.start.as_str().to_string())),
            ("v_cmd_cm_s", f(&|r| r.planned.task.cmd.v / 10.0)),
            ("psi_cmd_rad_s", f(&|r| r.planned.task.cmd.psi)),
            ("episode_seed", i64s(rows.iter().map(|r| r.planned.seed as i64))),
            ("survived", bools(rows.iter().map(|r| r.result.horizon.survived))),
            ("length", i64s(rows.iter().map(|r| r.result.metrics.length))),
            ("end_reason", s(&|r| r.result.metrics.end_reason.clone())),
            ("return", f(&|r| r.result.ret)),
            ("angle_error_deg", f(&|r| r.result.horizon.angle_error_deg)),
            ("position_error_mm", f(&|r| r.result.horizon.position_error_mm)),
            ("forward_speed_cm_s", f(&|r| r.result.horizon.forward_speed_cm_s)),
            ("yaw_rate_rad_s", f(&|r| r.result.horizon.yaw_rate_rad_s)),
            ("speed_error_cm_s", f(&|r| r.result.horizon.speed_error_cm_s)),
            ("yaw_rate_error_rad_s", f(&|r| r.result.horizon.yaw_rate_error_rad_s)),
            ("survived_angle_error_deg", f(&|r| r.result.metrics.angle_error_deg)),
            ("survived_position_error_mm", f(&|r| r.result.metrics.position_error_mm)),
            ("survived_forward_speed_cm_s", f(&|r| r.result.metrics.forward_speed_cm_s)),
            ("survived_yaw_rate_rad_s", f(&|r| r.result.metrics.yaw_rate_rad_s)),
            ("expert_mse", f(&|r| r.result.expert_mse)),
        ],
    )
}

/// Mean and (population) standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// The mean.
    pub mean: f64,
    /// The population standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Of `xs` (NaN for none).
    pub fn of(xs: &[f64]) -> MeanStd {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        MeanStd { mean, std: var.sqrt() }
    }
}

/// One condition's summary over its episodes. The tracking metrics are over the whole horizon
/// (a termination counts as a failure: `flypipe_sim::metrics`), except
/// `survived_angle_error_deg`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Episodes summarised.
    pub episodes: usize,
    /// Fraction of the episodes that reached the time limit.
    pub survival_rate: f64,
    /// Heading error over the horizon (deg).
    pub angle_error_deg: MeanStd,
    /// Distance to the reference over the horizon (mm).
    pub position_error_mm: MeanStd,
    /// Forward speed over the horizon (cm/s).
    pub forward_speed_cm_s: MeanStd,
    /// Yaw rate over the horizon (rad/s).
    pub yaw_rate_rad_s: MeanStd,
    /// |horizon speed - commanded speed| (cm/s).
    pub speed_error_cm_s: MeanStd,
    /// |horizon yaw rate - commanded yaw rate| (rad/s).
    pub yaw_rate_error_rad_s: MeanStd,
    /// Heading error over the steps survived only (deg).
    pub survived_angle_error_deg: MeanStd,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Mean episode length (control steps).
    pub mean_length: f64,
}

/// Suffix of the summary that pools a turning condition with its mirror image.
pub const BOTH_DIRECTIONS: &str = "_both";

/// Per condition (in plan order), then per mirrored pair `{name}_both` (the turn and its
/// mirror image pooled: what the tables print), then `all`: the summary of `results` (one per
/// planned episode).
pub fn summarize(plan: &[Planned], results: &[EpisodeResult]) -> BTreeMap<String, Summary> {
    assert_eq!(plan.len(), results.len(), "one result per planned episode");
    let mut groups: Vec<(String, Vec<&EpisodeResult>)> = Vec::new();
    for (p, r) in plan.iter().zip(results) {
        match groups.iter_mut().find(|g| g.0 == p.condition) {
            Some(g) => g.1.push(r),
            None => groups.push((p.condition.to_string(), vec![r])),
        }
    }
    let pairs: Vec<(String, Vec<&EpisodeResult>)> = groups
        .iter()
        .filter_map(|(name, rs)| {
            let m = groups.iter().find(|g| g.0 == format!("{name}_mirrored"))?;
            Some((format!("{name}{BOTH_DIRECTIONS}"), rs.iter().chain(&m.1).copied().collect()))
        })
        .collect();
    groups.extend(pairs);
    groups.push(("all".to_string(), results.iter().collect()));
    groups
        .into_iter()
        .map(|(name, rs)| {
            let v = |f: &dyn Fn(&EpisodeResult) -> f64| MeanStd::of(&rs.iter().map(|r| f(r)).collect::<Vec<_>>());
            let n = rs.len() as f64;
            let s = Summary {
                episodes: rs.len(),
                survival_rate: rs.iter().filter(|r| r.horizon.survived).count() as f64 / n,
                angle_error_deg: v(&|r| r.horizon.angle_error_deg),
                position_error_mm: v(&|r| r.horizon.position_error_mm),
                forward_speed_cm_s: v(&|r| r.horizon.forward_speed_cm_s),
                yaw_rate_rad_s: v(&|r| r.horizon.yaw_rate_rad_s),
                speed_error_cm_s: v(&|r| r.horizon.speed_error_cm_s),
                yaw_rate_error_rad_s: v(&|r| r.horizon.yaw_rate_error_rad_s),
                survived_angle_error_deg: v(&|r| r.metrics.angle_error_deg),
                mean_return: rs.iter().map(|r| r.ret).sum::<f64>() / n,
                mean_length: rs.iter().map(|r| r.metrics.length as f64).sum::<f64>() / n,
            };
            (name, s)
        })
        .collect()
}

/// The plan as JSON (what `eval` compares with the expert's, so both ran the same episodes).
pub fn plan_json(plan: &[Planned]) -> serde_json::Value {
    serde_json::to_value(plan).expect("the plan serialises")
}

#[cfg(test)]
mod tests {
    use super::*;
    use flypipe_sim::metrics::HorizonMetrics;

    fn spec() -> EvalSpec {
        EvalSpec {
            conditions: vec![
                Condition::constant("straight", 2.0, 0.0, StartKind::Walking),
                Condition::constant("turn", 3.0, 4.0, StartKind::Walking),
                Condition::constant("init", 2.0, 0.0, StartKind::Rest),
            ],
            mirror_turns: true,
            episodes: 3,
            seed: 7,
        }
    }

    #[test]
    fn conditions_scale_mirror_and_plan_condition_major() {
        let r = spec().resolve_scaled(0.5, 0.25).unwrap();
        let names: Vec<&str> = r.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["straight", "turn", "turn_mirrored", "init"]);
        assert_eq!(r[1].scaled, [1.5, 1.0]);
        assert_eq!(r[2].scaled, [1.5, -1.0]);
        assert_eq!(r[2].paper, [3.0, -4.0]);
        let plan = spec().plan(&r);
        assert_eq!(plan.len(), 12);
        assert!(plan[..3].iter().all(|p| p.condition == "straight" && p.task.cmd.v == 10.0));
        assert!(plan[9..].iter().all(|p| p.condition == "init" && p.task.start == StartKind::Rest));
        let mut seeds: Vec<u64> = plan.iter().map(|p| p.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 12, "every episode its own seed");
        // The same spec plans the same list.
        assert_eq!(plan_json(&plan), plan_json(&spec().plan(&r)));
        let dup = EvalSpec { conditions: vec![spec().conditions[0].clone(), spec().conditions[0].clone()], ..spec() };
        assert!(dup.resolve_scaled(0.5, 0.25).is_err());
    }

    /// A schedule condition: scaled segment by segment, never mirrored, its task the schedule
    /// (first segment's command for the start); a condition with both forms, or neither, is an
    /// error naming it.
    #[test]
    fn schedule_conditions() {
        let comp = Condition { name: "composite".into(), v: None, psi: None, start: StartKind::Walking, schedule: Some(vec![[0.2, 2.0, 0.0], [0.3, 3.0, 4.0]]) };
        let spec = EvalSpec { conditions: vec![comp.clone()], ..spec() };
        let r = spec.resolve_scaled(0.5, 0.25).unwrap();
        assert_eq!(r.len(), 1, "a schedule is not mirrored");
        assert_eq!(r[0].schedule, Some(vec![[0.2, 1.0, 0.0], [0.3, 1.5, 1.0]]));
        assert_eq!((r[0].paper, r[0].scaled), ([2.0, 0.0], [1.0, 0.0]));
        let t = r[0].task();
        assert_eq!(t.cmd, Command { v: 10.0, psi: 0.0 });
        assert_eq!(t.schedule.as_ref().unwrap()[1], Segment { duration_s: 0.3, cmd: Command { v: 15.0, psi: 1.0 } });
        let plan = spec.plan(&r);
        assert!(plan.iter().enumerate().all(|(k, p)| p.task == t.clone().with_capture(k)) && plan.len() == 3);
        let both = Condition { v: Some(2.0), psi: Some(0.0), ..comp.clone() };
        let err = EvalSpec { conditions: vec![both], ..spec.clone() }.resolve_scaled(0.5, 0.25).unwrap_err().to_string();
        assert!(err.contains("composite") && err.contains("not both"), "{err}");
        let neither = Condition { schedule: None, ..comp.clone() };
        assert!(EvalSpec { conditions: vec![neither], ..spec.clone() }.resolve_scaled(1.0, 1.0).is_err());
        let zero = Condition { schedule: Some(vec![[0.0, 2.0, 0.0]]), ..comp };
        assert!(EvalSpec { conditions: vec![zero], ..spec }.resolve_scaled(1.0, 1.0).unwrap_err().to_string().contains("duration"));
    }

    /// Repetition k of a walking condition starts from capture k; rest starts differ by seed:
    /// no two episodes of one condition start alike.
    #[test]
    fn every_episode_of_a_condition_starts_apart() {
        let r = spec().resolve_scaled(0.5, 0.25).unwrap();
        let plan = spec().plan(&r);
        for c in &r {
            let eps: Vec<&Planned> = plan.iter().filter(|p| p.condition == c.name).collect();
            assert_eq!(eps.len(), 3);
            for (i, a) in eps.iter().enumerate() {
                for b in &eps[i + 1..] {
                    assert!(a.task != b.task || a.seed != b.seed, "{}: two equal episodes", c.name);
                }
                match c.start {
                    StartKind::Walking => assert_eq!(a.task.capture, Some(i), "{}", c.name),
                    StartKind::Rest => assert_eq!(a.task.capture, None),
                }
            }
        }
    }

    /// The eval bank must be per_state, hold `episodes` captures per command, and share no seed
    /// with the dataset (bank episodes or rest starts); each error says which.
    #[test]
    fn the_eval_bank_is_checked_held_out_and_large_enough() {
        let r = spec().resolve_scaled(0.5, 0.25).unwrap();
        let plan = spec().plan(&r);
        let ok = BankConfig { per_command: 3, spacing: 10, seed: 9, episodes: BankEpisodes::PerState };
        check_bank(&spec(), &ok, &plan, &[101, 102], &[0, 1, 2]).unwrap();
        let one = BankConfig { episodes: BankEpisodes::One, ..ok.clone() };
        assert!(check_bank(&spec(), &one, &plan, &[101], &[0]).unwrap_err().to_string().contains("per_state"));
        let small = BankConfig { per_command: 2, ..ok.clone() };
        assert!(check_bank(&spec(), &small, &plan, &[101], &[0]).unwrap_err().to_string().contains("bank.per_command is 2"));
        assert!(check_bank(&spec(), &ok, &plan, &[101, 2], &[0, 1, 2]).unwrap_err().to_string().contains("seed 2"));
        let rest_seed = plan.iter().find(|p| p.task.start == StartKind::Rest).unwrap().seed;
        let err = check_bank(&spec(), &ok, &plan, &[101], &[rest_seed]).unwrap_err().to_string();
        assert!(err.contains("rest start of init"), "{err}");
    }

    /// A turn and its mirror image are pooled as `{name}_both`; the straight ones are not.
    #[test]
    fn mirrored_turns_are_pooled() {
        let r = spec().resolve_scaled(0.5, 0.25).unwrap();
        let plan = spec().plan(&r);
        let results: Vec<EpisodeResult> = plan
            .iter()
            .map(|p| {
                let left = p.condition == "turn";
                EpisodeResult {
                    task: p.task.clone(),
                    seed: p.seed,
                    ret: 0.0,
                    metrics: Default::default(),
                    horizon_angle_error_deg: 0.0,
                    horizon: HorizonMetrics { survived: left, angle_error_deg: if left { 10.0 } else { 30.0 }, ..Default::default() },
                    expert_mse: f64::NAN,
                }
            })
            .collect();
        let s = summarize(&plan, &results);
        let both = &s["turn_both"];
        assert_eq!(both.episodes, 6);
        assert_eq!(both.survival_rate, 0.5);
        assert_eq!((both.angle_error_deg.mean, both.angle_error_deg.std), (20.0, 10.0));
        assert!(!s.contains_key("straight_both") && !s.contains_key("init_both"));
        assert_eq!(s["all"].episodes, 12);
    }

    #[test]
    fn mean_std() {
        let m = MeanStd::of(&[1.0, 3.0]);
        assert_eq!((m.mean, m.std), (2.0, 1.0));
    }
}
