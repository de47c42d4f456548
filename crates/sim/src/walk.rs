//! The walking task: track a reference trajectory of constant speed v and yaw rate psi.
//!
//! **Reference.** Starts at the thorax's position and heading at episode start:
//! heading(t) = h0 + psi t; position(t) = p0 + integral of v (cos, sin)(heading), i.e. a
//! straight line (psi = 0) or a circle of radius v / |psi|. Under a command schedule
//! ([`Segment`]s, e.g. the paper's composite walk / slow down / speed up / turn sequence) the
//! same holds piece by piece, each piece starting where the last ended.
//!
//! **Control step.** `control_dt` (default 2 ms, flybody's) = `n_substeps` physics steps; the
//! action is held over the step.
//!
//! **Action** (size 48, each in [-1, 1]): 42 joint targets, legs LF, LM, LH, RF, RM, RH x DoF
//! Coxa, Coxa_roll, Coxa_yaw, Femur, Femur_roll, Tibia, Tarsus1, each mapped linearly onto its
//! own range, the body's `joint_action_range` ([`crate::action`]: flygym's [-pi, pi], or the
//! gait's per-joint range); then 6 adhesion levels,
//! a -> (a + 1) / 2 in [0, 1].
//!
//! **Observation** ([`OBS_LAYOUT`], float32, 224 with the defaults), all vectors in the body
//! (thorax) frame:
//! | block | size | units / scale |
//! | joint angles | 42 | rad |
//! | joint velocities | 42 | rad/s x 0.01 |
//! | actuator forces | 42 | / forcerange (65) |
//! | adhesion states | 6 | last applied adhesion level [0, 1] |
//! | thorax linear velocity | 3 | cm/s (mm/s x 0.1) |
//! | thorax angular velocity | 3 | rad/s x 0.1 |
//! | world z axis in body frame | 3 | unit vector (orientation / gravity) |
//! | thorax height | 1 | mm |
//! | contact force per leg (Tibia..Tarsus5 summed, adhesion pull removed: [`leg_contact_forces`]) | 18 | model units (g mm/s^2) x 0.1 |
//! | reference: n_ref future frames, each (dx, dy) in the body frame in mm and (sin, cos) of the heading difference | 4 n_ref = 64 | |
//! | with `clock_obs` only ([`ClockObs`]): a CPG clock, per leg sin theta, cos theta, magnitude r | 18 | |
//! Frame k (k = 1..n_ref) is the reference `k * ref_stride` control steps ahead (defaults 16 x 4:
//! 128 ms ahead, as flybody's 64 frames at 2 ms). Vision is off.
//!
//! **Reward** (DeepMimic-style product, in (0, 1]): exp(-|p - p_ref|^2 / (2 sigma_pos^2)) x
//! exp(-dh^2 / (2 sigma_heading^2)) x (1 + z_body . z_world) / 2, with sigma_pos 0.785 mm
//! (flybody's centre-of-mass sigma, 0.0785 cm) and sigma_heading 0.5 rad (our choice).
//!
//! **Termination** (checked after every control step): `flip` (body z axis pointing down,
//! flygym's flip rule), `too_low` (thorax below `min_height`), `too_far` (more than
//! `max_distance` from the reference; flybody: 0.3 cm), `physics` (non-finite state, |qacc| >
//! 1e14 or a MuJoCo warning: reported, never a crash), else `time_limit` at `episode_steps`
//! (success).
//!
//! **Metrics** ([`EpisodeMetrics`]): accumulated per control step by [`crate::metrics`], which
//! defines them (over the steps survived, and over the whole horizon for evaluation).

use crate::body::{leg_contact_forces, Body, Data};
use crate::expert::{HybridTurningController, PhaseSource};
pub use crate::metrics::EpisodeMetrics;
pub use crate::metrics::wrap;
use crate::metrics::Tracker;
use crate::vision::VisionConfig;

/// Task parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WalkConfig {
    /// Control step (s).
    pub control_dt: f64,
    /// Control steps per episode.
    pub episode_steps: usize,
    /// Reference frames in the observation.
    pub n_ref: usize,
    /// Spacing of the reference frames (control steps).
    pub ref_stride: usize,
    /// Width of the reward's position term (mm).
    pub sigma_pos: f64,
    /// Width of the reward's heading term (rad).
    pub sigma_heading: f64,
    /// Termination: the thorax below this height (mm) ends the episode `too_low`.
    pub min_height: f64,
    /// Termination: the thorax farther than this from the reference (mm) ends it `too_far`.
    pub max_distance: f64,
    /// Which CPG clock, if any, ends the observation ([`ClockObs`]; [`CLOCK_SIZE`] values).
    #[serde(default)]
    pub clock_obs: ClockObs,
    /// The eye images (paper Sec. 4, App. B: two 16 x 16 grays, [`crate::vision`]); off unless
    /// set. When on, every control step renders both eyes after its physics.
    #[serde(default)]
    pub vision: VisionConfig,
}

/// Size of the clock block (`clock_obs`): per leg sin theta, cos theta, r.
pub const CLOCK_SIZE: usize = 18;

/// The clock block of the observation: per leg sin theta, cos theta and a magnitude r, from the
/// expert walking alongside the body (a stated deviation from the paper, whose teacher, flybody's
/// MLP, has no hidden state; ours has one, the CPG, and without a clock identical observations
/// are followed by different expert actions). The rule: nothing the teacher computes from the
/// body's state may enter the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockObs {
    /// No clock: the paper's observation.
    #[default]
    Off,
    /// The command clock ([`crate::expert`] module docs): a CPG under the command's open-loop
    /// drive, a function of the command, time and the initial phases; the teacher's phases are
    /// its phases ([`PhaseSource::Command`]). Honest: the tracking loop's feedback is not in it.
    Command,
    /// The teacher's own CPG under the tracking loop's drive (flygym's controller): its
    /// magnitudes are the feedback steering signal, low-pass filtered. A leak, kept to reproduce
    /// the measurement of it (docs/findings/clock-leak.md).
    Feedback,
    /// [`ClockObs::Feedback`] with the six magnitudes replaced by their mean (no left/right
    /// difference, the same overall level): a test-time ablation of the leak.
    FeedbackMean,
    /// [`ClockObs::Feedback`] with the magnitudes of the command clock (the open-loop drive
    /// through the same map and rate, no feedback): a test-time ablation of the leak.
    FeedbackOpenLoop,
}

impl ClockObs {
    /// Whether the observation holds a clock block.
    pub fn enabled(self) -> bool {
        self != ClockObs::Off
    }

    /// The name used in configs and outputs.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockObs::Off => "off",
            ClockObs::Command => "command",
            ClockObs::Feedback => "feedback",
            ClockObs::FeedbackMean => "feedback_mean",
            ClockObs::FeedbackOpenLoop => "feedback_open_loop",
        }
    }

    /// The teacher's phase source this clock needs: the command clock's phases under
    /// `command`, flygym's own CPG otherwise.
    pub fn teacher_phase(self) -> PhaseSource {
        if self == ClockObs::Command {
            PhaseSource::Command
        } else {
            PhaseSource::Own
        }
    }

    /// The block's 18 values from the teacher `expert`'s state.
    pub fn values(self, expert: &HybridTurningController) -> [f64; CLOCK_SIZE] {
        let (phases, mut r) = match self {
            ClockObs::Command => (expert.clock.phases, expert.clock.magnitudes),
            ClockObs::FeedbackOpenLoop => (expert.cpg.phases, expert.clock.magnitudes),
            _ => (expert.cpg.phases, expert.cpg.magnitudes),
        };
        if self == ClockObs::FeedbackMean {
            r = [r.iter().sum::<f64>() / 6.0; 6];
        }
        let mut out = [0.0; CLOCK_SIZE];
        for i in 0..6 {
            out[3 * i..3 * i + 3].copy_from_slice(&[phases[i].sin(), phases[i].cos(), r[i]]);
        }
        out
    }
}

impl<'de> serde::Deserialize<'de> for ClockObs {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Bool(bool),
            Name(String),
        }
        let names = "off, command, feedback, feedback_mean, feedback_open_loop";
        match Raw::deserialize(d)? {
            Raw::Bool(false) => Ok(ClockObs::Off),
            Raw::Bool(true) => Err(D::Error::custom(format!(
                "clock_obs: true is ambiguous: say `command` (the command clock) or `feedback` (the teacher's CPG, which carries the tracking loop's feedback); one of {names}"
            ))),
            Raw::Name(n) => match n.as_str() {
                "off" | "false" => Ok(ClockObs::Off),
                "command" => Ok(ClockObs::Command),
                "feedback" => Ok(ClockObs::Feedback),
                "feedback_mean" => Ok(ClockObs::FeedbackMean),
                "feedback_open_loop" => Ok(ClockObs::FeedbackOpenLoop),
                _ => Err(D::Error::custom(format!("clock_obs: unknown value `{n}`; one of {names}"))),
            },
        }
    }
}

impl Default for WalkConfig {
    fn default() -> Self {
        WalkConfig {
            control_dt: 2e-3,
            episode_steps: 500,
            n_ref: 16,
            ref_stride: 4,
            sigma_pos: 0.785,
            sigma_heading: 0.5,
            min_height: 0.3,
            max_distance: 3.0,
            clock_obs: ClockObs::Off,
            vision: VisionConfig::default(),
        }
    }
}

/// A command: forward speed v (mm/s) and yaw rate psi (rad/s, positive = left/counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Forward speed (mm/s).
    pub v: f64,
    /// Yaw rate (rad/s, positive = left).
    pub psi: f64,
}

/// One piece of a command schedule: `cmd` held for `duration_s` seconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// How long the command holds (s); the last segment of a schedule holds to the episode's end.
    pub duration_s: f64,
    /// The command (mm/s, rad/s).
    pub cmd: Command,
}

/// One piece of the reference: from time `t0`, position `p0` and heading `h0`, command `cmd`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    t0: f64,
    cmd: Command,
    p0: [f64; 2],
    h0: f64,
}

impl Piece {
    /// Position and heading `dt` seconds into the piece (a line or an arc).
    fn at(&self, dt: f64) -> ([f64; 2], f64) {
        let Command { v, psi } = self.cmd;
        let h = self.h0 + psi * dt;
        let (dx, dy) = if psi.abs() < 1e-9 {
            (v * dt * self.h0.cos(), v * dt * self.h0.sin())
        } else {
            (v / psi * (h.sin() - self.h0.sin()), -v / psi * (h.cos() - self.h0.cos()))
        };
        ([self.p0[0] + dx, self.p0[1] + dy], h)
    }
}

/// The reference trajectory: a piecewise-constant command (one piece for a constant command)
/// integrated from the thorax's position and heading at the episode's start. Each piece starts
/// where the previous one ended, so the path is continuous in position and heading.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    pieces: Vec<Piece>,
}

impl Reference {
    /// A constant command from `p0`, `h0`.
    pub fn constant(cmd: Command, p0: [f64; 2], h0: f64) -> Reference {
        Reference { pieces: vec![Piece { t0: 0.0, cmd, p0, h0 }] }
    }

    /// The schedule `segments` (at least one; each duration finite and > 0) from `p0`, `h0`; the
    /// last segment holds beyond its duration.
    pub fn scheduled(segments: &[Segment], p0: [f64; 2], h0: f64) -> Reference {
        assert!(!segments.is_empty(), "a schedule needs at least one segment");
        let mut pieces = Vec::with_capacity(segments.len());
        let (mut t0, mut p, mut h) = (0.0, p0, h0);
        for s in segments {
            assert!(s.duration_s.is_finite() && s.duration_s > 0.0, "segment duration {} must be finite and > 0", s.duration_s);
            let piece = Piece { t0, cmd: s.cmd, p0: p, h0: h };
            (p, h) = piece.at(s.duration_s);
            t0 += s.duration_s;
            pieces.push(piece);
        }
        Reference { pieces }
    }

    /// The piece in force at time t.
    fn piece(&self, t: f64) -> &Piece {
        let k = self.pieces.partition_point(|p| p.t0 <= t).max(1);
        &self.pieces[k - 1]
    }

    /// Position and heading at time t.
    pub fn at(&self, t: f64) -> ([f64; 2], f64) {
        let p = self.piece(t);
        p.at(t - p.t0)
    }

    /// The command in force at time t.
    pub fn command_at(&self, t: f64) -> Command {
        self.piece(t).cmd
    }

    /// The first command (the one an episode starts under).
    pub fn first_command(&self) -> Command {
        self.pieces[0].cmd
    }

    /// The command averaged over [0, t_end]: mean speed, and the mean yaw rate (net heading
    /// change / t_end). For a constant command, that command exactly.
    pub fn mean_command(&self, t_end: f64) -> Command {
        if self.pieces.len() == 1 || t_end <= 0.0 {
            return self.pieces[0].cmd;
        }
        let (mut sv, mut spsi) = (0.0, 0.0);
        for (k, p) in self.pieces.iter().enumerate() {
            let end = self.pieces.get(k + 1).map_or(t_end, |q| q.t0.min(t_end));
            let d = (end - p.t0).max(0.0);
            sv += p.cmd.v * d;
            spsi += p.cmd.psi * d;
        }
        Command { v: sv / t_end, psi: spsi / t_end }
    }
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Reached `episode_steps`: the only success.
    TimeLimit,
    /// The body's z axis points down.
    Flip,
    /// The thorax fell below `min_height`.
    TooLow,
    /// The thorax is more than `max_distance` from the reference.
    TooFar,
    /// Non-finite state, runaway acceleration or a MuJoCo warning.
    Physics,
}

impl EndReason {
    /// The name used in outputs (`time_limit`, `flip`, `too_low`, `too_far`, `physics`).
    pub fn as_str(&self) -> &'static str {
        match self {
            EndReason::TimeLimit => "time_limit",
            EndReason::Flip => "flip",
            EndReason::TooLow => "too_low",
            EndReason::TooFar => "too_far",
            EndReason::Physics => "physics",
        }
    }
}


/// Block sizes of the observation, in order.
pub fn obs_layout(cfg: &WalkConfig, n_joints: usize, n_adh: usize) -> Vec<(&'static str, usize)> {
    let mut v = vec![
        ("joint_angles", n_joints),
        ("joint_velocities", n_joints),
        ("actuator_forces", n_joints),
        ("adhesion", n_adh),
        ("thorax_linvel_body", 3),
        ("thorax_angvel_body", 3),
        ("world_z_in_body", 3),
        ("thorax_height", 1),
        ("leg_contact_forces_body", 18),
        ("reference", 4 * cfg.n_ref),
    ];
    if cfg.clock_obs.enabled() {
        v.push(("cpg_clock", CLOCK_SIZE));
    }
    if cfg.vision.enabled {
        v.push(("vision", cfg.vision.obs_len()));
    }
    v
}

/// Where block `name` of `layout` ([`obs_layout`]) lies in the observation (`None` when absent).
pub fn obs_block(layout: &[(&str, usize)], name: &str) -> Option<std::ops::Range<usize>> {
    let mut at = 0;
    for &(n, len) in layout {
        if n == name {
            return Some(at..at + len);
        }
        at += len;
    }
    None
}

/// The observation layout with the defaults and NeuroMechFly (42 joints, 6 adhesion).
pub fn default_obs_size() -> usize {
    obs_layout(&WalkConfig::default(), 42, 6).iter().map(|b| b.1).sum()
}

/// One walking episode on a body.
pub struct WalkEnv<'a> {
    /// The body simulated.
    pub body: &'a dyn Body,
    /// The task's parameters.
    pub cfg: WalkConfig,
    /// The MuJoCo state.
    pub data: Data,
    /// The trajectory to track.
    pub reference: Reference,
    /// Physics steps per control step.
    pub n_substeps: usize,
    /// Control steps taken so far.
    pub step_i: usize,
    adhesion: Vec<f64>,
    warnings0: i64,
    tracker: Tracker,
    clock: [f64; CLOCK_SIZE],
    /// The eye images of the current state (with `vision` on; empty otherwise).
    eyes: Vec<f32>,
    /// Why the episode ended, once it has.
    pub done: Option<EndReason>,
}

fn warnings(d: &Data) -> i64 {
    d.ffi().warning.iter().map(|w| w.number as i64).sum()
}

/// Yaw of the thorax's forward axis.
pub fn heading(d: &Data, body: &dyn Body) -> f64 {
    let m = d.site_xmat()[body.layout().thorax_site];
    m[3].atan2(m[0])
}

impl<'a> WalkEnv<'a> {
    /// Starts an episode from the state `data` (at rest or walking) under `cmd`; the reference
    /// starts at the current thorax position and heading.
    pub fn new(body: &'a dyn Body, cfg: WalkConfig, data: Data, cmd: Command) -> Self {
        Self::scheduled(body, cfg, data, &[Segment { duration_s: f64::INFINITY, cmd }])
    }

    /// [`WalkEnv::new`] under a command schedule (the reference of [`Reference::scheduled`]; a
    /// single segment of any duration is a constant command).
    pub fn scheduled(body: &'a dyn Body, cfg: WalkConfig, data: Data, segments: &[Segment]) -> Self {
        let ts = body.model().opt().timestep;
        let n_substeps = ((cfg.control_dt / ts).round() as usize).max(1);
        let l = body.layout();
        let p = data.site_xpos()[l.thorax_site];
        let h0 = heading(&data, body);
        let adhesion = l.adhesion_actuator.iter().map(|&a| data.ctrl()[a]).collect();
        let w0 = warnings(&data);
        let mut env = WalkEnv {
            body,
            cfg,
            data,
            reference: if segments.len() == 1 { Reference::constant(segments[0].cmd, [p[0], p[1]], h0) } else { Reference::scheduled(segments, [p[0], p[1]], h0) },
            n_substeps,
            step_i: 0,
            adhesion,
            warnings0: w0,
            tracker: Tracker::new(h0),
            clock: [0.0; CLOCK_SIZE],
            eyes: vec![],
            done: None,
        };
        env.look();
        env
    }

    /// Renders the eye images of the current state (with `vision` on). A failure to render is a
    /// panic with the renderer's message: [`crate::vision::check_renderer`] is how a stage
    /// finds out early and as an error.
    fn look(&mut self) {
        if self.cfg.vision.enabled {
            self.eyes.resize(self.cfg.vision.obs_len(), 0.0);
            if let Err(e) = crate::vision::render_into(self.body.model(), &mut self.data, &self.cfg.vision, &mut self.eyes) {
                panic!("vision: {e:#}");
            }
        }
    }

    /// Control step duration actually used (s).
    pub fn control_dt(&self) -> f64 {
        self.n_substeps as f64 * self.body.model().opt().timestep
    }

    /// Elapsed episode time (s).
    pub fn time(&self) -> f64 {
        self.step_i as f64 * self.control_dt()
    }

    /// Maps joint angles (rad) and adhesion levels in [0, 1] to the normalised action.
    pub fn normalise(&self, joints: &[f64], adhesion: &[f64]) -> Vec<f64> {
        let ranges = &self.body.layout().joint_action_range;
        joints
            .iter()
            .zip(ranges)
            .map(|(&q, &r)| crate::action::to_action(q, r))
            .chain(adhesion.iter().map(|&a| (2.0 * a - 1.0).clamp(-1.0, 1.0)))
            .collect()
    }

    /// The observation (layout in the module docs).
    pub fn observe(&self) -> Vec<f32> {
        let l = self.body.layout();
        let d = &self.data;
        let m = self.body.model();
        let mut o: Vec<f64> = Vec::with_capacity(256);
        let xm = d.site_xmat()[l.thorax_site];
        // world -> body: R^T v, R = xmat row-major
        let to_body = |v: [f64; 3]| -> [f64; 3] {
            [
                xm[0] * v[0] + xm[3] * v[1] + xm[6] * v[2],
                xm[1] * v[0] + xm[4] * v[1] + xm[7] * v[2],
                xm[2] * v[0] + xm[5] * v[1] + xm[8] * v[2],
            ]
        };
        for &a in &l.joint_qpos {
            o.push(d.qpos()[a]);
        }
        for &a in &l.joint_dof {
            o.push(d.qvel()[a] * 0.01);
        }
        let fr = m.actuator_forcerange();
        for &a in &l.joint_actuator {
            let lim = fr[a][1].abs().max(1e-9);
            o.push(d.actuator_force()[a] / lim);
        }
        o.extend_from_slice(&self.adhesion);
        // Free joint velocity: qvel linear part is in world frame, angular in body (root) frame.
        let qv = &d.qvel()[l.free_dof..l.free_dof + 6];
        let lin = to_body([qv[0], qv[1], qv[2]]);
        o.extend(lin.iter().map(|x| x * 0.1));
        o.extend(qv[3..6].iter().map(|x| x * 0.1));
        o.extend_from_slice(&to_body([0.0, 0.0, 1.0]));
        let p = d.site_xpos()[l.thorax_site];
        o.push(p[2]);
        for f in leg_contact_forces(m, d, l) {
            o.extend(to_body(f).iter().map(|x| x * 0.1));
        }
        let h = heading(d, self.body);
        let t = self.time();
        for k in 1..=self.cfg.n_ref {
            let (rp, rh) = self.reference.at(t + (k * self.cfg.ref_stride) as f64 * self.control_dt());
            let b = to_body([rp[0] - p[0], rp[1] - p[1], 0.0]);
            let dh = wrap(rh - h);
            o.extend_from_slice(&[b[0], b[1], dh.sin(), dh.cos()]);
        }
        if self.cfg.clock_obs.enabled() {
            o.extend_from_slice(&self.clock);
        }
        let mut o: Vec<f32> = o.into_iter().map(|x| x as f32).collect();
        o.extend_from_slice(&self.eyes);
        o
    }

    /// Sets the clock block of the next observations from the teacher walking alongside
    /// ([`ClockObs::values`]; with `clock_obs` on).
    pub fn set_clock(&mut self, expert: &HybridTurningController) {
        self.clock = self.cfg.clock_obs.values(expert);
    }

    /// Last applied adhesion level per leg, [0, 1] (the observation's adhesion block).
    pub fn adhesion(&self) -> &[f64] {
        &self.adhesion
    }

    /// Applies a normalised action for one control step; returns the reward. After the
    /// episode ended, [`WalkEnv::done`] holds the reason.
    pub fn step(&mut self, action: &[f64]) -> f64 {
        self.step_impl(action, None)
    }

    /// [`WalkEnv::step`], also writing into `pre` the `spec` state (`mj_getState`) as it was
    /// just before the control step's last physics step (what [`crate::start_bank`] stores so
    /// that a restore can replay that physics step and recover the derived quantities exactly).
    pub(crate) fn step_capturing(&mut self, action: &[f64], spec: u32, pre: &mut Vec<f64>) -> f64 {
        pre.resize(self.body.model().state_size(spec), 0.0);
        self.step_impl(action, Some((spec, pre)))
    }

    fn step_impl(&mut self, action: &[f64], mut pre: Option<(u32, &mut Vec<f64>)>) -> f64 {
        assert!(self.done.is_none(), "step after the episode ended");
        let l = self.body.layout();
        let nj = l.n_joints();
        assert_eq!(action.len(), l.n_action(), "action size");
        {
            let c = self.data.ctrl_mut();
            for (i, &a) in l.joint_actuator.iter().enumerate() {
                c[a] = crate::action::to_target(action[i], l.joint_action_range[i]);
            }
            for (i, &a) in l.adhesion_actuator.iter().enumerate() {
                let x = action[nj + i].clamp(-1.0, 1.0);
                c[a] = (x + 1.0) * 0.5;
                self.adhesion[i] = c[a];
            }
        }
        for k in 0..self.n_substeps {
            if k + 1 == self.n_substeps {
                if let Some((spec, buf)) = pre.as_mut() {
                    self.data.read_state_into(*spec, buf);
                }
            }
            self.data.step();
        }
        self.step_i += 1;
        // Numerical health.
        let bad = !self.data.qpos().iter().all(|x| x.is_finite())
            || self.data.qacc().iter().any(|x| !x.is_finite() || x.abs() > 1e14)
            || warnings(&self.data) > self.warnings0;
        if bad {
            self.done = Some(EndReason::Physics);
            return 0.0;
        }
        let d = &self.data;
        let p = d.site_xpos()[l.thorax_site];
        let xm = d.site_xmat()[l.thorax_site];
        let h = heading(d, self.body);
        let (rp, rh) = self.reference.at(self.time());
        let dist = ((p[0] - rp[0]).powi(2) + (p[1] - rp[1]).powi(2)).sqrt();
        let dh = wrap(h - rh);
        let up = xm[8];
        let r = (-dist * dist / (2.0 * self.cfg.sigma_pos.powi(2))).exp()
            * (-dh * dh / (2.0 * self.cfg.sigma_heading.powi(2))).exp()
            * (1.0 + up) / 2.0;
        let qv = &d.qvel()[l.free_dof..l.free_dof + 3];
        let fwd_speed = qv[0] * h.cos() + qv[1] * h.sin();
        self.tracker.push(h, dh, dist, fwd_speed, r);
        if up < 0.0 {
            self.done = Some(EndReason::Flip);
        } else if p[2] < self.cfg.min_height {
            self.done = Some(EndReason::TooLow);
        } else if dist > self.cfg.max_distance {
            self.done = Some(EndReason::TooFar);
        } else if self.step_i >= self.cfg.episode_steps {
            self.done = Some(EndReason::TimeLimit);
        }
        self.look();
        r
    }

    /// Metrics of the episode so far (over the steps whose physics was sound).
    pub fn metrics(&self) -> EpisodeMetrics {
        let reason = self.done.unwrap_or(EndReason::TimeLimit);
        let mut m = self.tracker.metrics(self.control_dt(), self.done == Some(EndReason::TimeLimit), reason.as_str());
        m.length = self.step_i;
        m
    }
}
