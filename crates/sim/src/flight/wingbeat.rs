//! The wing-beat pattern generator: one stroke cycle per wing as a template over the phase
//! x in [0, 2 pi), advanced at the beat frequency, phase-continuous when the frequency changes.
//!
//! The template's form is flybody's documented fallback cycle (its recorded fly kinematics are
//! not in reach here): yaw (stroke) = `amp sin(x - pi/2) + offset`, roll (deviation) =
//! `dev_amp sin(1.5 x) + dev_offset`, pitch (wing rotation) = `pitch_amp sin(x) + pitch_offset`
//! (rad). The modulations a controller acts through: each wing's stroke amplitude and offset
//! (the stroke plane's mean), deviation, rotation, and the frequency (flybody: 218 Hz, +-5%).

use std::f64::consts::{PI, TAU};

/// flybody's nominal wing-beat frequency (Hz).
pub const BEAT_HZ: f64 = 218.0;

/// One wing's stroke template (rad).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stroke {
    /// Stroke (yaw) amplitude.
    pub amp: f64,
    /// Stroke (yaw) mean: larger moves the stroke back.
    pub offset: f64,
    /// Deviation (roll) amplitude, at 1.5 times the beat.
    pub dev_amp: f64,
    /// Deviation (roll) mean.
    pub dev_offset: f64,
    /// Rotation (pitch) amplitude.
    pub pitch_amp: f64,
    /// Rotation (pitch) mean.
    pub pitch_offset: f64,
}

impl Stroke {
    /// flybody's fallback template: yaw `1.1 sin(x - pi/2) + 0.3`, roll `0.25 sin(1.5 x) - 0.1`,
    /// pitch `1.35 sin(x) + 0.8`. On this body it lifts about half the weight (measured).
    pub const FLYBODY: Stroke = Stroke { amp: 1.1, offset: 0.3, dev_amp: 0.25, dev_offset: -0.1, pitch_amp: 1.35, pitch_offset: 0.8 };

    /// The template tuned on this body (prototype, Nelder-Mead over stroke amplitude and offset,
    /// deviation mean, rotation amplitude and mean, at 47.5 deg body pitch and 218 Hz) to hold
    /// the weight with no mean thrust or pitch torque on a body held in place; within flybody's
    /// joint ranges. `docs/findings/flight.md`.
    pub const TUNED: Stroke = Stroke { amp: 1.4252, offset: 0.0753, dev_amp: 0.25, dev_offset: -0.4358, pitch_amp: 0.4404, pitch_offset: 0.2485 };

    /// (yaw, roll, pitch) at phase `x` and their derivatives with respect to `x`.
    pub fn at(&self, x: f64) -> ([f64; 3], [f64; 3]) {
        let q = [self.amp * (x - PI / 2.0).sin() + self.offset, self.dev_amp * (1.5 * x).sin() + self.dev_offset, self.pitch_amp * x.sin() + self.pitch_offset];
        let dq = [self.amp * (x - PI / 2.0).cos(), 1.5 * self.dev_amp * (1.5 * x).cos(), self.pitch_amp * x.cos()];
        (q, dq)
    }

    /// This stroke with its amplitude scaled by `k`.
    pub fn scaled(self, k: f64) -> Stroke {
        Stroke { amp: self.amp * k, ..self }
    }
}

/// Both wings' strokes, the frequency and the running phase.
#[derive(Debug, Clone, PartialEq)]
pub struct WingBeat {
    /// The left wing's stroke.
    pub left: Stroke,
    /// The right wing's stroke (the same angles mirror the left wing's motion).
    pub right: Stroke,
    /// Beat frequency (Hz).
    pub freq_hz: f64,
    /// Phase in [0, 2 pi).
    pub phase: f64,
}

impl WingBeat {
    /// Both wings on `stroke` at `freq_hz`, from phase 0.
    pub fn symmetric(stroke: Stroke, freq_hz: f64) -> WingBeat {
        WingBeat { left: stroke, right: stroke, freq_hz, phase: 0.0 }
    }

    /// The six joint targets (left yaw, roll, pitch, then right) and their time derivatives
    /// (rad/s) at the current phase.
    pub fn targets(&self) -> ([f64; 6], [f64; 6]) {
        let w = TAU * self.freq_hz;
        let (l, dl) = self.left.at(self.phase);
        let (r, dr) = self.right.at(self.phase);
        ([l[0], l[1], l[2], r[0], r[1], r[2]], [dl[0] * w, dl[1] * w, dl[2] * w, dr[0] * w, dr[1] * w, dr[2] * w])
    }

    /// Advances the phase by `dt` seconds at the current frequency.
    pub fn advance(&mut self, dt: f64) {
        self.phase = (self.phase + TAU * self.freq_hz * dt).rem_euclid(TAU);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_template_and_its_derivative_agree() {
        let s = Stroke::TUNED;
        for x in [0.1, 1.0, 2.5, 4.0, 6.0] {
            let (q0, dq) = s.at(x);
            let (q1, _) = s.at(x + 1e-6);
            for i in 0..3 {
                assert!(((q1[i] - q0[i]) / 1e-6 - dq[i]).abs() < 1e-4, "{x} {i}");
            }
        }
        // The stroke starts forward (yaw at its minimum) and is back at half a beat.
        assert!((s.at(0.0).0[0] - (s.offset - s.amp)).abs() < 1e-12 && (s.at(PI).0[0] - (s.offset + s.amp)).abs() < 1e-12);
    }

    #[test]
    fn the_phase_runs_at_the_frequency_and_stays_continuous() {
        let mut b = WingBeat::symmetric(Stroke::FLYBODY, BEAT_HZ);
        let dt = 5e-5;
        let steps = (1.0 / BEAT_HZ / dt).round() as usize;
        for _ in 0..steps {
            b.advance(dt);
        }
        // One period in whole steps: back within one step's phase of 0 (mod 2 pi).
        let d = b.phase.min(TAU - b.phase);
        assert!(d < TAU * BEAT_HZ * dt, "{d}");
        let before = b.phase;
        b.freq_hz *= 1.05;
        b.advance(0.0);
        assert_eq!(b.phase, before, "changing the frequency does not jump the phase");
        let (t, dt_) = b.targets();
        assert_eq!((t[0], dt_[0]), (t[3], dt_[3]), "symmetric wings");
    }
}
