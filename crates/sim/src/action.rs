//! The action interface: which joint-target range each normalised joint action `[-1, 1]` maps
//! onto (the adhesion levels always map `a -> (a + 1) / 2`).
//!
//! flygym bounds every joint action by `[-pi, pi]`: there the walking gait, whose joints move by
//! 0.05-0.6 rad, occupies a few percent of `[-1, 1]` (median per-joint std of the expert's target
//! 0.052 normalised, the teacher's own sigma). flybody, the paper's body, maps each actuator's
//! `ctrlrange` onto `[-1, 1]`; NeuroMechFly's actuators have no usable ctrlrange (+-1e6), so
//! [`ActionRange::Gait`] derives one range per joint from the preprogrammed step the expert
//! replays: the joint's excursion over a whole cycle at CPG magnitude `magnitude`
//! (neutral + r (psi(theta) - neutral), r in {0, magnitude}, theta on a 720-point grid), widened
//! on each side by `margin` times its span and to at least `min_half_width` rad around its
//! centre. What the rule leaves out (the hybrid controller's large rule corrections) is
//! clipped; the `rollouts` stage reports the clipped fraction.

use crate::steps::PreprogrammedSteps;
use anyhow::{ensure, Result};
use std::f64::consts::PI;

/// How the joint actions map onto joint targets (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionRange {
    /// flygym's bound: `[-pi, pi]` rad for every joint.
    Flygym,
    /// Per joint, the preprogrammed step's excursion at CPG magnitude `magnitude`, widened by
    /// `margin` x span on each side and to at least `min_half_width` rad around its centre.
    Gait {
        /// The CPG magnitude whose step excursion sets the range.
        magnitude: f64,
        /// Widening on each side, as a fraction of the span.
        margin: f64,
        /// The least half-width around the centre (rad).
        min_half_width: f64,
    },
}

/// The action interface a body runs with: the rule and the ranges it gave (what
/// `calibration.json` records, so every later stage maps actions exactly alike).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionInterface {
    /// The rule the ranges came from.
    pub rule: ActionRange,
    /// Per actuated joint (legs x DoF), `[lo, hi]` in rad.
    pub joint_ranges: Vec<[f64; 2]>,
}

impl ActionInterface {
    /// The ranges of `rule` for the expert's preprogrammed steps.
    pub fn new(rule: ActionRange, steps: &PreprogrammedSteps) -> Result<Self> {
        let joint_ranges = joint_ranges(&rule, steps)?;
        Ok(ActionInterface { rule, joint_ranges })
    }

    /// flygym's `[-pi, pi]` for `n_joints` joints.
    pub fn flygym(n_joints: usize) -> Self {
        ActionInterface { rule: ActionRange::Flygym, joint_ranges: vec![[-PI, PI]; n_joints] }
    }

    /// Physical units per normalised action unit, per action dimension (the joints, then
    /// `n_adhesion` adhesion levels): half each joint's range (rad, [`to_target`]'s slope) and
    /// 0.5 per adhesion level (`a -> (a + 1) / 2`). What an error in actions means in the body.
    pub fn unit_scales(&self, n_adhesion: usize) -> Vec<f64> {
        self.joint_ranges.iter().map(|[lo, hi]| 0.5 * (hi - lo)).chain(std::iter::repeat_n(0.5, n_adhesion)).collect()
    }
}

/// Grid of phases the [`ActionRange::Gait`] rule scans.
const PHASE_GRID: usize = 720;

/// The per-joint ranges `[lo, hi]` (rad), joints in the body's order (legs x DoF), of `rule`.
pub fn joint_ranges(rule: &ActionRange, steps: &PreprogrammedSteps) -> Result<Vec<[f64; 2]>> {
    let legs = steps.neutral.len();
    match rule {
        ActionRange::Flygym => Ok(vec![[-PI, PI]; legs * 7]),
        &ActionRange::Gait { magnitude, margin, min_half_width } => {
            ensure!(magnitude > 0.0 && margin >= 0.0 && min_half_width > 0.0, "action range: magnitude {magnitude}, margin {margin} and min_half_width {min_half_width} must be positive (margin >= 0)");
            let mut out = Vec::with_capacity(legs * 7);
            for leg in 0..legs {
                let mut lo = steps.neutral[leg];
                let mut hi = steps.neutral[leg];
                for k in 0..PHASE_GRID {
                    let theta = 2.0 * PI * k as f64 / PHASE_GRID as f64;
                    let a = steps.joint_angles(leg, theta, magnitude);
                    for d in 0..7 {
                        lo[d] = lo[d].min(a[d]);
                        hi[d] = hi[d].max(a[d]);
                    }
                }
                for d in 0..7 {
                    let span = hi[d] - lo[d];
                    let c = 0.5 * (lo[d] + hi[d]);
                    let half = (0.5 * span + margin * span).max(min_half_width);
                    out.push([c - half, c + half]);
                }
            }
            Ok(out)
        }
    }
}

/// Checks that `ranges` fits a body with `n_joints` joints (finite, `lo < hi`).
pub fn check_ranges(ranges: &[[f64; 2]], n_joints: usize) -> Result<()> {
    ensure!(ranges.len() == n_joints, "{} joint action ranges for {n_joints} joints", ranges.len());
    for (i, [lo, hi]) in ranges.iter().enumerate() {
        ensure!(lo.is_finite() && hi.is_finite() && lo < hi, "joint {i}: action range [{lo}, {hi}] is not an interval");
    }
    Ok(())
}

/// Joint target (rad) of normalised action `x` (clipped to `[-1, 1]`) on range `[lo, hi]`.
pub fn to_target(x: f64, [lo, hi]: [f64; 2]) -> f64 {
    lo + (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * (hi - lo)
}

/// Normalised action of joint target `q` on range `[lo, hi]`, clipped to `[-1, 1]`.
pub fn to_action(q: f64, [lo, hi]: [f64; 2]) -> f64 {
    (2.0 * (q - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
}
