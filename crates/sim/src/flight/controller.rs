//! A flight controller over the wing-beat generator that needs no training: feedback of the
//! body's attitude, angular rate, height and velocity to the stroke's modulations, every
//! control step (flybody's 2e-4 s).
//!
//! - pitch: the common stroke offset (a forward stroke pitches the nose up; the clean pitch
//!   handle of the held measurements), PID on the nose-down angle from a reference;
//! - height: the common wing-rotation offset (more rotation offset, more lift), PID on the
//!   height error, its excess spilled onto the beat frequency (+-5%);
//! - roll and yaw: the left/right differences of stroke amplitude and of rotation offset,
//!   mixed by the inverse of their measured roll/yaw effects (held, `docs/findings/flight.md`);
//! - forward speed: the pitch reference (nose up to brake), proportional to the velocity error
//!   along the heading.
//!
//! The body swings with every beat (the wings' reaction), so the feedback reads the state
//! averaged over the last beat, not the instantaneous one.

use super::free::FlightState;
use super::wingbeat::{Stroke, WingBeat, BEAT_HZ};

/// The controller's gains and limits (rad, mm, s).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Stroke offset per rad of nose-down error, per rad/s of pitch rate, per rad s of
    /// integrated error.
    pub pitch: [f64; 3],
    /// Rotation offset per mm below the reference height, per mm/s of sink, per mm s.
    pub height: [f64; 3],
    /// Roll torque demand (mm of weight) per rad of roll and per rad/s of roll rate.
    pub roll: [f64; 2],
    /// Yaw torque demand (mm of weight) per rad of heading error, per rad/s of yaw rate, per
    /// rad s of integrated heading error.
    pub yaw: [f64; 3],
    /// Nose-down pitch reference per mm/s of forward speed below the commanded one, and per mm
    /// of its integral.
    pub speed: [f64; 2],
    /// Bounds of the common stroke offset, the common rotation offset, the pitch reference.
    pub limits: [f64; 3],
}

impl Default for Gains {
    fn default() -> Self {
        // Chosen by hand on the free body (docs/findings/flight.md, stage 2): stiffer roll or yaw
        // feedback (0.5 / 0.3 per rad) rolls the body over within 0.15 s. For the tucked legs
        // (`body::flight_tuck`) roll 0.85 x (0.17, 0.0017): docs/findings/flight.md.
        Gains { pitch: [1.0, 0.01, 20.0], height: [0.2, 0.01, 2.0], roll: [0.2, 0.002], yaw: [0.05, 0.0005, 0.05], speed: [0.004, 0.01], limits: [0.5, 0.3, 0.3] }
    }
}

/// The roll and yaw effect (mm of weight) of a unit left/right difference: `+1` of amplitude
/// difference is the left wing's amplitude times 2 and the right's times 0, `+1` of rotation
/// difference the left's rotation offset +1 rad and the right's -1 (measured held at the tuned
/// stroke: amplitude +-10% gives roll +0.085, yaw -0.170; rotation +-0.1 rad gives roll +0.113,
/// yaw -0.116: prototype, docs/findings/flight-prototype.md).
const MIX: [[f64; 2]; 2] = [[0.85, 1.13], [-1.70, -1.16]];

/// The controller's references and running state.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    /// Its gains.
    pub gains: Gains,
    /// The stroke it modulates.
    pub base: Stroke,
    /// Reference height of the centre of mass (mm).
    pub height: f64,
    /// Reference heading (rad).
    pub heading: f64,
    /// Commanded forward speed along the heading (mm/s).
    pub speed: f64,
    /// Roll reference (rad, right wing down positive): a bank tilts the lift sideways.
    pub roll: f64,
    pitch_integral: f64,
    height_integral: f64,
    speed_integral: f64,
    heading_integral: f64,
    window: std::collections::VecDeque<FlightState>,
}

/// The mean of the states in `w` (angles averaged as numbers: they stay far from +-pi here,
/// except the heading, averaged through its unit vector).
fn mean(w: &std::collections::VecDeque<FlightState>) -> FlightState {
    let n = w.len() as f64;
    let mut m = w[w.len() - 1];
    let avg3 = |f: &dyn Fn(&FlightState) -> [f64; 3]| -> [f64; 3] {
        let mut a = [0.0; 3];
        for s in w {
            let v = f(s);
            for i in 0..3 {
                a[i] += v[i] / n;
            }
        }
        a
    };
    m.com = avg3(&|s| s.com);
    m.vel = avg3(&|s| s.vel);
    m.omega = avg3(&|s| s.omega);
    m.pitch_down = w.iter().map(|s| s.pitch_down).sum::<f64>() / n;
    m.roll = w.iter().map(|s| s.roll).sum::<f64>() / n;
    let (c, sn) = w.iter().fold((0.0, 0.0), |(c, sn), s| (c + s.heading.cos(), sn + s.heading.sin()));
    m.heading = sn.atan2(c);
    m
}

impl Controller {
    /// Holds `height` and `heading` at `speed` over `base`.
    pub fn new(gains: Gains, base: Stroke, height: f64, heading: f64, speed: f64) -> Controller {
        Controller { gains, base, height, heading, speed, roll: 0.0, pitch_integral: 0.0, height_integral: 0.0, speed_integral: 0.0, heading_integral: 0.0, window: Default::default() }
    }

    /// Sets `beat`'s strokes and frequency from the state, for a control step of `dt` seconds.
    pub fn act(&mut self, now: &FlightState, dt: f64, beat: &mut WingBeat) {
        let per_beat = ((1.0 / (beat.freq_hz * dt)).round() as usize).max(1);
        self.window.push_back(*now);
        while self.window.len() > per_beat {
            self.window.pop_front();
        }
        let s = &mean(&self.window);
        let g = &self.gains;
        let (ch, sh) = (self.heading.cos(), self.heading.sin());
        let forward = s.vel[0] * ch + s.vel[1] * sh;
        self.speed_integral += (self.speed - forward) * dt;
        let pitch_ref = (g.speed[0] * (self.speed - forward) + g.speed[1] * self.speed_integral).clamp(-g.limits[2], g.limits[2]);
        let e = s.pitch_down - pitch_ref;
        self.pitch_integral += e * dt;
        let offset = (-(g.pitch[0] * e + g.pitch[1] * s.omega[1] + g.pitch[2] * self.pitch_integral)).clamp(-g.limits[0], g.limits[0]);
        let ez = self.height - s.com[2];
        self.height_integral += ez * dt;
        let u = g.height[0] * ez - g.height[1] * s.vel[2] + g.height[2] * self.height_integral;
        let rot = u.clamp(-g.limits[1], g.limits[1]);
        beat.freq_hz = BEAT_HZ * (1.0 + (u - rot).clamp(-0.05, 0.05));
        let dh = crate::metrics::wrap(s.heading - self.heading);
        let roll_demand = -(g.roll[0] * (s.roll - self.roll) + g.roll[1] * s.omega[0]);
        self.heading_integral += dh * dt;
        let yaw_demand = -(g.yaw[0] * dh + g.yaw[1] * s.omega[2] + g.yaw[2] * self.heading_integral);
        let det = MIX[0][0] * MIX[1][1] - MIX[0][1] * MIX[1][0];
        let a = ((MIX[1][1] * roll_demand - MIX[0][1] * yaw_demand) / det).clamp(-0.15, 0.15);
        let r = ((-MIX[1][0] * roll_demand + MIX[0][0] * yaw_demand) / det).clamp(-0.2, 0.2);
        let b = self.base;
        beat.left = Stroke { offset: b.offset + offset, pitch_offset: b.pitch_offset + rot + r, ..b.scaled(1.0 + a) };
        beat.right = Stroke { offset: b.offset + offset, pitch_offset: b.pitch_offset + rot - r, ..b.scaled(1.0 - a) };
    }
}
