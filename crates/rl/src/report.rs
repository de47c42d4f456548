//! The closed-loop report of an imitated policy: the policy and the expert on the same
//! episodes, summarised per command and per task (command x start), and the imitation goal
//! (issue 11) measured on them. The `il` stage writes it into `il.json`; its `report` example
//! recomputes it for a finished instance on more episodes.
//!
//! Every mean is over a group's episodes; `horizon_angle_error_deg` counts each step after a
//! termination at 180 degrees ([`flypipe_sim::metrics`]), the other tracking metrics are over
//! the steps survived.

use crate::closed_loop::{self, Driver, EpisodeResult};
use anyhow::Result;
use flypipe_nn::il::ClosedLoopScore;
use flypipe_nn::Policy;
use flypipe_sim::vec_env::{AutoReset, Task};
use flypipe_sim::walk::Command;
use flypipe_sim::world::World;
use serde_json::{json, Value};

/// The goal's bound on the policy's horizon angle error, as a multiple of the expert's.
pub const GOAL_ANGLE_RATIO: f64 = 2.0;
/// The goal's least survival rate on the straight (psi = 0) commands.
pub const GOAL_STRAIGHT_SURVIVAL: f64 = 0.9;

/// Survival rate and mean horizon angle error of a set of episodes.
pub fn score(r: &[EpisodeResult]) -> ClosedLoopScore {
    let n = r.len().max(1) as f64;
    ClosedLoopScore {
        survival: r.iter().filter(|e| e.metrics.success).count() as f64 / n,
        horizon_angle_error_deg: r.iter().map(|e| e.horizon_angle_error_deg).sum::<f64>() / n,
    }
}

/// The means of one group of episodes (survival, angle errors, position error, speed and
/// yaw-rate tracking, length), with the group's command.
fn group(c: Command, eps: &[&EpisodeResult]) -> Value {
    let n = eps.len().max(1) as f64;
    let mean = |f: &dyn Fn(&EpisodeResult) -> f64| eps.iter().map(|e| f(e)).sum::<f64>() / n;
    json!({
        "cmd_speed_cm_s": c.v * 0.1, "cmd_yaw_rate_rad_s": c.psi, "episodes": eps.len(),
        "survival_rate": mean(&|e| e.metrics.success as u8 as f64),
        "horizon_angle_error_deg": mean(&|e| e.horizon_angle_error_deg),
        "survived_angle_error_deg": mean(&|e| e.metrics.angle_error_deg),
        "position_error_mm": mean(&|e| e.metrics.position_error_mm),
        "forward_speed_cm_s": mean(&|e| e.metrics.forward_speed_cm_s),
        "yaw_rate_rad_s": mean(&|e| e.metrics.yaw_rate_rad_s),
        "mean_length": mean(&|e| e.metrics.length as f64),
    })
}

/// The distinct `key`s of `r`'s episodes, in order of first appearance.
fn first_seen<K: PartialEq + Copy>(r: &[EpisodeResult], key: impl Fn(&EpisodeResult) -> K) -> Vec<K> {
    let mut keys: Vec<K> = Vec::new();
    for e in r {
        let k = key(e);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys
}

/// Per command, in order of first appearance: [`group`]'s means over its episodes.
pub fn by_command(r: &[EpisodeResult]) -> Vec<Value> {
    first_seen(r, |e| e.task.cmd).into_iter().map(|c| group(c, &r.iter().filter(|e| e.task.cmd == c).collect::<Vec<_>>())).collect()
}

/// Per task (command x start kind), in order of first appearance: [`group`]'s means plus
/// `start` (`rest` or `walking`). Gait initiation from rest and walking starts fail
/// differently; this is where the report shows it.
pub fn by_task(r: &[EpisodeResult]) -> Vec<Value> {
    first_seen(r, |e| (e.task.cmd, e.task.start))
        .into_iter()
        .map(|(c, s)| {
            let mut v = group(c, &r.iter().filter(|e| e.task.cmd == c && e.task.start == s).collect::<Vec<_>>());
            v["start"] = json!(s.as_str());
            v
        })
        .collect()
}

/// The report's two runs: `policy` (its mean action) and then the expert over the same
/// `episodes`, each on its own `num_envs` environments of `world` (at most one per episode)
/// stepped on `threads` threads; the policy's state is cleared afterwards.
pub fn run(world: &World, policy: &mut dyn Policy, episodes: &[(Task, u64)], num_envs: usize, threads: usize) -> Result<(Vec<EpisodeResult>, Vec<EpisodeResult>)> {
    let n = num_envs.min(episodes.len()).max(1);
    let pr = closed_loop::run(Driver::Policy(&mut *policy), &mut world.env(n, threads, AutoReset::Off)?, episodes, false)?.0;
    policy.reset();
    let er = closed_loop::run(Driver::Expert, &mut world.env(n, threads, AutoReset::Off)?, episodes, false)?.0;
    Ok((pr, er))
}

/// The goal on one report: survival >= [`GOAL_STRAIGHT_SURVIVAL`] over the straight commands'
/// episodes, and on every command a horizon angle error within [`GOAL_ANGLE_RATIO`] times the
/// expert's on the same episodes. `policy` and `expert` are the same episode list, in order.
pub fn goal(policy: &[EpisodeResult], expert: &[EpisodeResult]) -> Value {
    let straight: Vec<EpisodeResult> = policy.iter().filter(|e| e.task.cmd.psi == 0.0).cloned().collect();
    let surv = score(&straight).survival;
    let (pc, ec) = (by_command(policy), by_command(expert));
    let ratios: Vec<f64> = pc
        .iter()
        .zip(&ec)
        .map(|(p, e)| p["horizon_angle_error_deg"].as_f64().unwrap_or(f64::NAN) / e["horizon_angle_error_deg"].as_f64().unwrap_or(f64::NAN))
        .collect();
    json!({
        "straight_survival_rate": surv,
        "angle_error_ratio_to_expert": ratios,
        "met": surv >= GOAL_STRAIGHT_SURVIVAL && ratios.iter().all(|r| *r <= GOAL_ANGLE_RATIO),
    })
}

/// The whole report as `il.json` holds it under `closed_loop`: summaries, per command, per
/// task, and the goal.
pub fn report_json(policy: &[EpisodeResult], expert: &[EpisodeResult]) -> Value {
    json!({
        "policy": closed_loop::summary(policy), "expert": closed_loop::summary(expert),
        "policy_by_command": by_command(policy), "expert_by_command": by_command(expert),
        "policy_by_task": by_task(policy), "expert_by_task": by_task(expert),
        "goal": goal(policy, expert),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flypipe_sim::metrics::HorizonMetrics;
    use flypipe_sim::rollout::StartKind;
    use flypipe_sim::walk::EpisodeMetrics;

    /// An episode of `task` that survives or not, with horizon angle error `angle`.
    fn ep(psi: f64, start: StartKind, success: bool, angle: f64) -> EpisodeResult {
        EpisodeResult {
            task: Task::new(Command { v: 20.0, psi }, start),
            seed: 0,
            ret: 0.0,
            metrics: EpisodeMetrics { success, angle_error_deg: angle.min(10.0), length: if success { 500 } else { 100 }, ..EpisodeMetrics::default() },
            horizon_angle_error_deg: angle,
            horizon: HorizonMetrics::default(),
            expert_mse: 0.0,
        }
    }

    #[test]
    fn tasks_split_the_starts_and_the_goal_reads_every_command() {
        use StartKind::{Rest, Walking};
        // The policy: straight 4/4; the turn falls once from rest.
        let policy = vec![ep(0.0, Rest, true, 4.0), ep(0.0, Walking, true, 4.0), ep(0.0, Rest, true, 4.0), ep(0.0, Walking, true, 4.0), ep(5.0, Rest, false, 100.0), ep(5.0, Walking, true, 10.0)];
        let expert = vec![ep(0.0, Rest, true, 3.0), ep(0.0, Walking, true, 3.0), ep(0.0, Rest, true, 3.0), ep(0.0, Walking, true, 3.0), ep(5.0, Rest, true, 10.0), ep(5.0, Walking, true, 10.0)];
        let t = by_task(&policy);
        assert_eq!(t.len(), 4);
        assert_eq!((t[0]["start"].as_str(), t[0]["episodes"].as_u64()), (Some("rest"), Some(2)));
        assert_eq!((t[2]["start"].as_str(), t[2]["survival_rate"].as_f64()), (Some("rest"), Some(0.0)));
        assert_eq!(t[3]["survival_rate"].as_f64(), Some(1.0));
        let c = by_command(&policy);
        assert_eq!((c.len(), c[1]["survival_rate"].as_f64(), c[1]["horizon_angle_error_deg"].as_f64()), (2, Some(0.5), Some(55.0)));
        let g = goal(&policy, &expert);
        assert_eq!(g["straight_survival_rate"].as_f64(), Some(1.0));
        let r: Vec<f64> = g["angle_error_ratio_to_expert"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!((r[0] - 4.0 / 3.0).abs() < 1e-12 && (r[1] - 5.5).abs() < 1e-12, "{r:?}");
        assert_eq!(g["met"], json!(false));
        // The same policy without the fall meets it.
        let mut fixed = policy.clone();
        fixed[4] = ep(5.0, Rest, true, 10.0);
        assert_eq!(goal(&fixed, &expert)["met"], json!(true));
        // Straight survival below 90% fails the goal whatever the angles.
        let mut fell = fixed.clone();
        fell[0] = ep(0.0, Rest, false, 5.0);
        assert_eq!(goal(&fell, &expert)["met"], json!(false));
        assert_eq!(report_json(&policy, &expert)["policy_by_task"].as_array().map(Vec::len), Some(4));
    }
}
