//! The expert: NeuroMechFly v2's hybrid turning controller (flygym
//! `examples/locomotion/turning_controller.py`, Wang-Chen et al. 2024), in Rust.
//!
//! Input: a descending drive (d_L, d_R) in [-0.5, 1.5]^2. Per side the CPG amplitude is |d|
//! and the intrinsic frequency +nu if d > 0 else -nu. Every update:
//! 1. Retraction rule: h_leg = thorax z - foot z; if the largest h exceeds the third-largest by
//!    more than 0.05 mm that leg is "stuck"; its correction grows by 800/s, else shrinks by
//!    700/s (floor 0). A leg whose correction already exceeds 20 starts a persistence window of
//!    20 flygym steps (2 ms) during which it counts as stuck.
//! 2. Stumbling rule: if any Tibia/Tarsus1/Tarsus2 contact force projected on the body's
//!    forward axis is below -1, its correction grows by 2200/s, else shrinks by 1800/s.
//! 3. Retraction has priority (and zeroes stumbling); the net correction is clipped to [0, 80],
//!    multiplied by +1, -1, +1 for RF, RM, RH (flygym's `right_leg_inversion[i]` quirk) and by
//!    a phase gain, piecewise linear through (0, 0), (swing_end/2, 0.8), (swing_end + pi/4, 0),
//!    ((swing_end + 2 pi)/2, -0.1), (2 pi, 0), then added along the leg's correction vector.
//! 4. Joint targets = preprogrammed step at the CPG phase and magnitude + correction; adhesion
//!    on outside the swing phase, which is extended by pi/4.
//!
//! **Phase source** ([`PhaseSource`], our addition). flygym's controller runs its CPG under the
//! drive it is given; under the task's tracking loop that drive carries the loop's feedback, so
//! the CPG's magnitudes (and, where a side's drive changes sign, its phase direction) are the
//! feedback steering signal. With [`PhaseSource::Command`] the controller also runs a *command
//! clock*: a second CPG of the same network under the command's open-loop drive (the calibrated
//! map of the reference's command, no feedback). Its phases are the controller's phases; the drive
//! it is given sets only the amplitudes, projected on the clock's direction per side
//! (max(0, s d) with s = +1 where the open-loop drive is > 0, else -1: a side whose feedback
//! drive would reverse it stops instead). The clock is a function of the command, time and the
//! initial phases only, so it may enter a student's observation ([`crate::walk::ClockObs`]).
//! The clock is advanced in both modes (cheap), so its disagreement with flygym's CPG can be
//! measured ([`ExpertAction::against_clock`]).
//!
//! Timing: flygym runs the controller every physics step (1e-4 s). Here it runs once per
//! control step (the action is held over the step, as a learned policy's is); the CPG is
//! integrated inside in Euler sub-steps of `cpg_dt` (1e-4 s) and the rules' rates are applied
//! per second of elapsed time, so the dynamics are the same up to the sample-and-hold.

use crate::body::{BodyLayout, Data};
use crate::cpg::Cpg;
use crate::rng::Rng;
use crate::steps::PreprogrammedSteps;
use std::f64::consts::PI;

/// Correction vectors (rad per unit correction) for front, middle, hind legs, DoF order
/// Coxa, Coxa_roll, Coxa_yaw, Femur, Femur_roll, Tibia, Tarsus1.
pub const CORRECTION_VECTORS: [[f64; 7]; 3] = [
    [-0.03, 0.0, 0.0, -0.03, 0.0, 0.03, 0.03],
    [-0.015, 0.001, 0.025, -0.02, 0.0, -0.02, 0.0],
    [0.0, 0.0, 0.0, -0.02, 0.0, 0.01, -0.02],
];
/// flygym multiplies the right legs' corrections by `right_leg_inversion[i]` = 1, -1, 1.
const RIGHT_SIGN: [f64; 6] = [1.0, 1.0, 1.0, 1.0, -1.0, 1.0];

/// Where the controller's CPG phases come from (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseSource {
    /// flygym's: the CPG runs under the drive given (amplitude |d|, direction the sign of d).
    #[default]
    Own,
    /// The command clock's phases; the drive given sets the amplitudes only.
    Command,
}

/// Parameters of the hybrid turning controller (flygym defaults).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertConfig {
    /// CPG intrinsic frequency (Hz); flygym 12.
    pub cpg_freq: f64,
    /// CPG integration step (s); flygym integrates at the physics step 1e-4.
    pub cpg_dt: f64,
    /// Retraction rule: increment / decrement rates (1/s): 800 / 700.
    pub retraction_rates: [f64; 2],
    /// Stumbling rule: increment / decrement rates (1/s): 2200 / 1800.
    pub stumbling_rates: [f64; 2],
    /// Stumbling threshold on the forward-projected contact force (model units): -1.
    pub stumbling_force_threshold: f64,
    /// Retraction: height margin over the third-highest leg (mm): 0.05.
    pub retraction_margin: f64,
    /// Upper clip of the net correction: 80.
    pub max_correction: f64,
    /// Persistence: initiation threshold (20).
    pub persistence_threshold: f64,
    /// Persistence: duration (s; 20 flygym steps = 2e-3).
    pub persistence_duration: f64,
    /// Swing extension (rad): pi/4.
    pub swing_extension: f64,
    /// Standard deviation of the Gaussian teacher, in normalised action units (our choice).
    pub action_std: f64,
    /// Where the CPG phases come from (module docs); flygym: [`PhaseSource::Own`].
    #[serde(default)]
    pub phase: PhaseSource,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        ExpertConfig {
            cpg_freq: 12.0,
            cpg_dt: 1e-4,
            retraction_rates: [800.0, 700.0],
            stumbling_rates: [2200.0, 1800.0],
            stumbling_force_threshold: -1.0,
            retraction_margin: 0.05,
            max_correction: 80.0,
            persistence_threshold: 20.0,
            persistence_duration: 20.0 * 1e-4,
            swing_extension: PI / 4.0,
            action_std: 0.05,
            phase: PhaseSource::Own,
        }
    }
}

/// One expert controller instance (state: CPG, corrections).
#[derive(Debug, Clone)]
pub struct HybridTurningController {
    /// Its parameters.
    pub cfg: ExpertConfig,
    /// The recorded single steps the CPG phases index.
    pub steps: PreprogrammedSteps,
    /// The central pattern generator whose phases and magnitudes make the joint targets.
    pub cpg: Cpg,
    /// The command clock: the same network under the command's open-loop drive (module docs).
    pub clock: Cpg,
    retraction: [f64; 6],
    stumbling: [f64; 6],
    persistence: [f64; 6],
    /// Last descending drive.
    pub drive: [f64; 2],
}

/// The expert's output for one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertAction {
    /// Joint targets (rad), 42, legs x DoF.
    pub joints: Vec<f64>,
    /// Adhesion on/off per leg (0 or 1).
    pub adhesion: [f64; 6],
    /// Net correction per leg (after phase gain), for diagnostics.
    pub corrections: [f64; 6],
    /// Per side (left, right): the drive given runs against the command clock's direction
    /// (its sign differs from the open-loop drive's, [`direction`]), for diagnostics.
    pub against_clock: [bool; 2],
}

/// The CPG direction a drive gives a side: +1 where d > 0, else -1 (flygym's rule).
pub fn direction(d: f64) -> f64 {
    if d > 0.0 {
        1.0
    } else {
        -1.0
    }
}

impl HybridTurningController {
    /// A controller with initial CPG phases uniform in [0, 2 pi) from `rng`, magnitudes 0.
    pub fn new(cfg: ExpertConfig, steps: PreprogrammedSteps, rng: &mut Rng) -> Self {
        let phases = std::array::from_fn(|_| rng.uniform() * 2.0 * PI);
        let cpg = Cpg::tripod(cfg.cpg_freq, phases);
        let clock = cpg.clone();
        HybridTurningController { cfg, steps, cpg, clock, retraction: [0.0; 6], stumbling: [0.0; 6], persistence: [0.0; 6], drive: [0.0; 2] }
    }

    fn phase_gain(&self, leg: usize, phase: f64) -> f64 {
        let se = self.steps.swing_period[leg].1;
        let xs = [0.0, se / 2.0, se + self.cfg.swing_extension, (se + 2.0 * PI) / 2.0, 2.0 * PI];
        let ys = [0.0, 0.8, 0.0, -0.1, 0.0];
        let p = phase.rem_euclid(2.0 * PI);
        for k in 0..4 {
            if p <= xs[k + 1] || k == 3 {
                let t = (p - xs[k]) / (xs[k + 1] - xs[k]);
                return ys[k] + t * (ys[k + 1] - ys[k]);
            }
        }
        0.0
    }

    /// Whether leg `leg` is in its (extended) swing phase at `phase`.
    pub fn in_swing(&self, leg: usize, phase: f64) -> bool {
        let (s0, s1) = self.steps.swing_period[leg];
        let p = phase.rem_euclid(2.0 * PI);
        s0 < p && p < s1 + self.cfg.swing_extension
    }

    /// Advances the controller by `dt` seconds under `drive` (the descending drive, feedback
    /// included) and `open_loop` (the command's drive without feedback: the command clock's),
    /// reading the sensors in `d`, and returns the joint targets and adhesion for the next
    /// control step. With [`PhaseSource::Own`] `open_loop` moves only the clock.
    pub fn step(&mut self, d: &Data, l: &BodyLayout, drive: [f64; 2], open_loop: [f64; 2], dt: f64) -> ExpertAction {
        self.drive = drive;
        let against_clock = [0, 1].map(|s| direction(drive[s]) != direction(open_loop[s]));
        for i in 0..6 {
            let side = if i < 3 { 0 } else { 1 };
            self.clock.amps[i] = open_loop[side].abs();
            self.clock.freqs[i] = direction(open_loop[side]) * self.cfg.cpg_freq;
            match self.cfg.phase {
                PhaseSource::Own => {
                    self.cpg.amps[i] = drive[side].abs();
                    self.cpg.freqs[i] = direction(drive[side]) * self.cfg.cpg_freq;
                }
                PhaseSource::Command => self.cpg.amps[i] = (direction(open_loop[side]) * drive[side]).max(0.0),
            }
        }
        // Sensors (before the CPG step, as flygym reads the observation first).
        let thorax_z = d.site_xpos()[l.thorax_site][2];
        let h: [f64; 6] = std::array::from_fn(|i| thorax_z - d.xpos()[l.feet[i]][2]);
        let mut idx: [usize; 6] = std::array::from_fn(|i| i);
        idx.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
        let stuck = if h[idx[5]] > h[idx[3]] + self.cfg.retraction_margin { Some(idx[5]) } else { None };
        if let Some(s) = stuck {
            if self.retraction[s] > self.cfg.persistence_threshold {
                self.persistence[s] = dt.max(1e-12);
            }
        }
        for p in self.persistence.iter_mut() {
            if *p > 0.0 {
                *p += dt;
                if *p > self.cfg.persistence_duration {
                    *p = 0.0;
                }
            }
        }
        let xm = d.site_xmat()[l.thorax_site];
        let fwd = [xm[0], xm[3], xm[6]];
        let cfrc = d.cfrc_ext();
        // CPG.
        let n = (dt / self.cfg.cpg_dt).round().max(1.0) as usize;
        let sub = dt / n as f64;
        for _ in 0..n {
            self.clock.step(sub);
            match self.cfg.phase {
                PhaseSource::Own => self.cpg.step(sub),
                PhaseSource::Command => self.cpg.step_magnitudes(sub),
            }
        }
        if self.cfg.phase == PhaseSource::Command {
            self.cpg.phases = self.clock.phases;
        }
        let mut joints = Vec::with_capacity(42);
        let mut adhesion = [0.0; 6];
        let mut corrections = [0.0; 6];
        for i in 0..6 {
            let retract = stuck == Some(i) || self.persistence[i] > 0.0;
            self.retraction[i] = if retract {
                self.retraction[i] + self.cfg.retraction_rates[0] * dt
            } else {
                (self.retraction[i] - self.cfg.retraction_rates[1] * dt).max(0.0)
            };
            let stumble = l.stumble_bodies[i].iter().any(|&b| {
                let f = &cfrc[b][3..6];
                f[0] * fwd[0] + f[1] * fwd[1] + f[2] * fwd[2] < self.cfg.stumbling_force_threshold
            });
            self.stumbling[i] = if stumble {
                self.stumbling[i] + self.cfg.stumbling_rates[0] * dt
            } else {
                (self.stumbling[i] - self.cfg.stumbling_rates[1] * dt).max(0.0)
            };
            let net = if self.retraction[i] > 0.0 {
                self.stumbling[i] = 0.0;
                self.retraction[i]
            } else {
                self.stumbling[i]
            };
            let phase = self.cpg.phases[i];
            let net = net.clamp(0.0, self.cfg.max_correction) * RIGHT_SIGN[i] * self.phase_gain(i, phase);
            corrections[i] = net;
            let mut a = self.steps.joint_angles(i, phase, self.cpg.magnitudes[i]);
            let cv = &CORRECTION_VECTORS[i % 3];
            for k in 0..7 {
                a[k] += net * cv[k];
            }
            joints.extend_from_slice(&a);
            adhesion[i] = if self.in_swing(i, phase) { 0.0 } else { 1.0 };
        }
        ExpertAction { joints, adhesion, corrections, against_clock }
    }
}
