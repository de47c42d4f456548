//! Expert episodes: settle at rest, optionally walk into a walking state, then roll the hybrid
//! turning controller out on the walking task, recording what the dataset stores.

use crate::body::Body;
use crate::expert::{ExpertAction, ExpertConfig, HybridTurningController};
use crate::rng::Rng;
use crate::steps::PreprogrammedSteps;
use crate::tracking::{drive_of, tracked_command, DriveInverse, TrackingGains};
use crate::walk::{heading, wrap, Command, EpisodeMetrics, WalkConfig, WalkEnv};

/// Where the expert's descending drive comes from.
#[derive(Debug, Clone, Copy)]
pub enum Drive<'a> {
    /// A constant drive (d_L, d_R) (calibration).
    Fixed([f64; 2]),
    /// The calibrated map (its [`crate::calibrate::DriveMap::inverse`]) applied to the command
    /// corrected by the tracking loop, every control step.
    Tracking(&'a DriveInverse, &'a TrackingGains),
}

impl Drive<'_> {
    /// The drive (d_L, d_R) for the episode's current state.
    pub fn drive(&self, env: &WalkEnv) -> [f64; 2] {
        match self {
            Drive::Fixed(d) => *d,
            Drive::Tracking(map, g) => {
                let (m, delta) = tracking_point(map, g, env);
                drive_of(m, delta)
            }
        }
    }

    /// The drive without the tracking loop's feedback: the reference's command in force,
    /// inverted through the map (for [`Drive::Fixed`], the fixed drive). What the command clock
    /// runs under ([`crate::expert`]); a function of the command and time only.
    pub fn open_loop(&self, env: &WalkEnv) -> [f64; 2] {
        match self {
            Drive::Fixed(d) => *d,
            Drive::Tracking(map, _) => {
                let c = env.reference.command_at(env.time());
                let (m, delta, _, _) = map.invert(c.v * 0.1, c.psi);
                drive_of(m, delta)
            }
        }
    }

    /// Steps `expert` one control step of `env` under this drive and its open-loop part.
    pub fn step_expert(&self, expert: &mut HybridTurningController, env: &WalkEnv) -> ExpertAction {
        expert.step(&env.data, env.body.layout(), self.drive(env), self.open_loop(env), env.control_dt())
    }
}

/// The (m, delta) the tracking loop asks of the drive map in the episode's current state: the
/// reference's command corrected by the offset and heading error in the body frame
/// ([`tracked_command`]), inverted through `map`; [`Drive::Tracking`] walks `drive_of` of it.
pub fn tracking_point(map: &DriveInverse, g: &TrackingGains, env: &WalkEnv) -> (f64, f64) {
    let p = env.data.site_xpos()[env.body.layout().thorax_site];
    let h = heading(&env.data, env.body);
    let (rp, rh) = env.reference.at(env.time());
    let (dx, dy) = (rp[0] - p[0], rp[1] - p[1]);
    let (ex, ey) = (dx * h.cos() + dy * h.sin(), -dx * h.sin() + dy * h.cos());
    let c = env.reference.command_at(env.time());
    let (v, psi) = tracked_command(c.v * 0.1, c.psi, ex, ey, wrap(rh - h), g);
    let (m, delta, _, _) = map.invert(v, psi);
    (m, delta)
}

/// How an episode starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// Standing still, CPG magnitudes 0 (gait initiation).
    Rest,
    /// After `warmup_s` of walking under the same drive.
    Walking,
}

impl StartKind {
    /// The name used in outputs (`rest`, `walking`).
    pub fn as_str(&self) -> &'static str {
        match self {
            StartKind::Rest => "rest",
            StartKind::Walking => "walking",
        }
    }
}

/// Episode set-up.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Standing in the neutral pose after spawning, before anything else (s). Our choice: 0.1.
    pub settle_s: f64,
    /// Walking before a `walking` episode starts (s). Our choice: 0.2.
    pub warmup_s: f64,
    /// Fraction of the teacher's std added as Gaussian noise to the applied action (0: the
    /// applied action is the expert's mean).
    pub action_noise: f64,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig { settle_s: 0.1, warmup_s: 0.2, action_noise: 0.0 }
    }
}

/// What one episode produced.
#[derive(Debug, Clone, Default)]
pub struct EpisodeRecord {
    /// Per control step: observation before the action.
    pub obs: Vec<Vec<f32>>,
    /// Per control step: the expert's mean action (normalised).
    pub expert_mean: Vec<Vec<f32>>,
    /// Per control step: the expert's std (normalised).
    pub expert_std: Vec<Vec<f32>>,
    /// Per control step: the action applied.
    pub action: Vec<Vec<f32>>,
    /// Per control step: the reward.
    pub reward: Vec<f32>,
    /// Per control step: actuated joint angles after the step (rad), for gait analysis.
    pub joint_angles: Vec<Vec<f64>>,
    /// Per control step: CPG phases after the step.
    pub cpg_phases: Vec<[f64; 6]>,
    /// Control steps at which a side's drive ran against the command clock's direction
    /// ([`crate::expert::ExpertAction::against_clock`]).
    pub against_clock_steps: usize,
    /// The episode's metrics over the steps survived.
    pub metrics: EpisodeMetrics,
}

/// A fresh state at spawn whose controls hold the neutral pose with adhesion on: what an
/// episode settles in before it starts.
pub fn spawn_holding_neutral(body: &dyn Body, steps: &PreprogrammedSteps) -> crate::body::Data {
    let mut data = body.spawn();
    let l = body.layout();
    let neutral = steps.neutral_pose();
    let c = data.ctrl_mut();
    for (i, &a) in l.joint_actuator.iter().enumerate() {
        c[a] = neutral[i];
    }
    for &a in &l.adhesion_actuator {
        c[a] = 1.0;
    }
    data
}

/// Rolls one expert episode out. `drive` gives the descending drive (d_L, d_R) per control step.
#[allow(clippy::too_many_arguments)]
pub fn run_episode(
    body: &dyn Body,
    steps: &PreprogrammedSteps,
    walk: &WalkConfig,
    expert_cfg: &ExpertConfig,
    ep: &EpisodeConfig,
    cmd: Command,
    drive: Drive,
    start: StartKind,
    seed: u64,
) -> EpisodeRecord {
    let mut rng = Rng::new(seed);
    let mut data = spawn_holding_neutral(body, steps);
    let l = body.layout();
    let ts = body.model().opt().timestep;
    for _ in 0..(ep.settle_s / ts).round() as usize {
        data.step();
    }
    let mut expert = HybridTurningController::new(expert_cfg.clone(), steps.clone(), &mut rng);
    let mut env = WalkEnv::new(body, walk.clone(), data, cmd);
    let dt = env.control_dt();
    if start == StartKind::Walking {
        let n = (ep.warmup_s / dt).round() as usize;
        let mut warm = WalkEnv::new(body, WalkConfig { episode_steps: usize::MAX, ..walk.clone() }, env.data, cmd);
        for _ in 0..n {
            let a = drive.step_expert(&mut expert, &warm);
            let act = warm.normalise(&a.joints, &a.adhesion);
            warm.step(&act);
            if warm.done.is_some() {
                break;
            }
        }
        let failed = warm.done;
        env = WalkEnv::new(body, walk.clone(), warm.data, cmd);
        if let Some(r) = failed {
            // The warm-up itself failed: report it as this episode's end.
            env.done = Some(r);
            let mut rec = EpisodeRecord::default();
            rec.metrics = env.metrics();
            rec.metrics.end_reason = format!("warmup_{}", r.as_str());
            rec.metrics.success = false;
            return rec;
        }
    }
    let std = expert_cfg.action_std;
    let mut rec = EpisodeRecord::default();
    while env.done.is_none() {
        env.set_clock(&expert);
        let obs = env.observe();
        let a = drive.step_expert(&mut expert, &env);
        rec.against_clock_steps += a.against_clock.iter().any(|&x| x) as usize;
        let mean = env.normalise(&a.joints, &a.adhesion);
        let applied: Vec<f64> = if ep.action_noise > 0.0 {
            mean.iter().map(|&m| (m + ep.action_noise * std * rng.normal()).clamp(-1.0, 1.0)).collect()
        } else {
            mean.clone()
        };
        let r = env.step(&applied);
        rec.obs.push(obs);
        rec.expert_mean.push(mean.iter().map(|&x| x as f32).collect());
        rec.expert_std.push(vec![std as f32; mean.len()]);
        rec.action.push(applied.iter().map(|&x| x as f32).collect());
        rec.reward.push(r as f32);
        rec.joint_angles.push(l.joint_qpos.iter().map(|&q| env.data.qpos()[q]).collect());
        rec.cpg_phases.push(expert.cpg.phases);
    }
    rec.metrics = env.metrics();
    rec
}
