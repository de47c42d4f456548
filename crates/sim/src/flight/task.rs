//! The flight task: from a documented start, fly straight (or turn) at a commanded speed and
//! yaw rate at a constant height for the paper's episode length, the expert controller
//! ([`super::controller`]) at the wings. Terminations as flybody's flight task (0.6 s episodes;
//! more than 2 cm from the reference ends one), with no floor: a body that falls or flies
//! away is more than 2 cm from it.
//!
//! The start: the flight pose, the wings beating for 4 beats with the body held, then released
//! at the commanded velocity along its heading, with a seeded perturbation (each of the body's
//! linear velocity components +-`perturb_speed` mm/s, angular velocity +-`perturb_rate` rad/s,
//! uniform). The reference: the start's centre of mass moving at the commanded speed along a
//! heading that turns at the commanded yaw rate, at the start's height.

use super::body::FlightBody;
use super::controller::{Controller, Gains};
use super::free::FreeFlight;
use super::wingbeat::{Stroke, WingBeat, BEAT_HZ};

use crate::rng::Rng;
use anyhow::Result;

/// What to fly.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightCommand {
    /// Forward speed (mm/s; the paper's straight flight: 20 cm/s).
    pub speed: f64,
    /// Yaw rate (rad/s, + to the left).
    pub yaw_rate: f64,
}

/// An episode's settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightTask {
    /// Episode length (s; the paper's 0.6).
    pub duration: f64,
    /// Control step (s; flybody's 2e-4): physics steps per control step = this / timestep.
    pub control_step: f64,
    /// Distance from the reference that ends an episode (mm; flybody's 2 cm).
    pub max_distance: f64,
    /// Start perturbation of each linear velocity component (mm/s).
    pub perturb_speed: f64,
    /// Start perturbation of each angular velocity component (rad/s).
    pub perturb_rate: f64,
    /// The tracking loop over the controller (our choice, as the walking expert's): heading
    /// correction per mm of lateral offset from the reference (rad/mm, bounded by 0.5 rad) and
    /// speed correction per mm behind it (1/s).
    pub tracking: [f64; 2],
    /// Banking toward the reference: sideways acceleration demanded per mm of lateral offset
    /// (1/s^2) and per mm/s of lateral velocity (1/s), flown as a roll reference of
    /// -demand / g (bounded by 0.3 rad).
    pub bank: [f64; 2],
}

impl Default for FlightTask {
    fn default() -> Self {
        FlightTask { duration: 0.6, control_step: 2e-4, max_distance: 20.0, perturb_speed: 20.0, perturb_rate: 2.0, tracking: [0.05, 10.0], bank: [200.0, 20.0] }
    }
}

/// What an episode measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlightMetrics {
    /// It reached the end within `max_distance` of the reference.
    pub success: bool,
    /// Simulated time flown (s).
    pub flown: f64,
    /// Mean and largest distance of the centre of mass from the reference (mm).
    pub distance_mean: f64,
    /// The largest.
    pub distance_max: f64,
    /// Mean |heading - reference heading| (deg).
    pub heading_error_deg: f64,
    /// Mean |height - reference height| (mm).
    pub height_error: f64,
    /// Mean forward speed along the reference heading over the second half (mm/s).
    pub speed_late: f64,
}

/// Flies one episode of `cmd` from the start seeded by `seed`.
pub fn run(body: &FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64) -> Result<FlightMetrics> {
    let mut rng = Rng::new(seed);
    let mut f = FreeFlight::new(body, WingBeat::symmetric(Stroke::TUNED, BEAT_HZ));
    f.hold(4 * (1.0 / (BEAT_HZ * body.config.timestep)).round() as usize)?;
    let s0 = f.state();
    {
        let mut u = || 2.0 * rng.uniform() - 1.0;
        let (c, s) = (s0.heading.cos(), s0.heading.sin());
        let v = [cmd.speed * c + task.perturb_speed * u(), cmd.speed * s + task.perturb_speed * u(), task.perturb_speed * u()];
        let w = [task.perturb_rate * u(), task.perturb_rate * u(), task.perturb_rate * u()];
        let qv = &mut f.data.qvel_mut()[body.root_dof..body.root_dof + 6];
        qv[..3].copy_from_slice(&v);
        qv[3..].copy_from_slice(&w);
    }
    let mut ctrl = Controller::new(gains.clone(), Stroke::TUNED, s0.com[2], s0.heading, cmd.speed);
    let n_sub = (task.control_step / body.config.timestep).round().max(1.0) as usize;
    let dt = n_sub as f64 * body.config.timestep;
    let steps = (task.duration / dt).round() as usize;
    let (mut heading, mut ref_pos) = (s0.heading, s0.com);
    let (mut sum_d, mut max_d, mut sum_h, mut sum_z, mut sum_v, mut n_late) = (0.0f64, 0.0f64, 0.0, 0.0, 0.0, 0usize);
    let mut n = 0usize;
    let mut success = true;
    for k in 0..steps {
        let s = f.state();
        // The tracking loop: the offset from the reference in its frame (ahead, left).
        let (c, sn) = (heading.cos(), heading.sin());
        let (ex, ey) = (ref_pos[0] - s.com[0], ref_pos[1] - s.com[1]);
        let (ahead, left) = (ex * c + ey * sn, -ex * sn + ey * c);
        ctrl.heading = heading + (task.tracking[0] * left).clamp(-0.5, 0.5);
        ctrl.speed = cmd.speed + task.tracking[1] * ahead;
        let v_left = -s.vel[0] * sn + s.vel[1] * c;
        ctrl.roll = (-(task.bank[0] * left - task.bank[1] * v_left) / super::body::GRAVITY).clamp(-0.3, 0.3);
        ctrl.act(&s, dt, &mut f.beat);
        f.step(n_sub)?;
        heading += cmd.yaw_rate * dt;
        ref_pos[0] += cmd.speed * heading.cos() * dt;
        ref_pos[1] += cmd.speed * heading.sin() * dt;
        let s = f.state();
        let d = ((s.com[0] - ref_pos[0]).powi(2) + (s.com[1] - ref_pos[1]).powi(2) + (s.com[2] - ref_pos[2]).powi(2)).sqrt();
        let dh = ((s.heading - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI).abs();
        sum_d += d;
        max_d = max_d.max(d);
        sum_h += dh;
        sum_z += (s.com[2] - ref_pos[2]).abs();
        n += 1;
        if 2 * k >= steps {
            sum_v += s.vel[0] * heading.cos() + s.vel[1] * heading.sin();
            n_late += 1;
        }
        if d > task.max_distance {
            success = false;
            break;
        }
    }
    let nf = n.max(1) as f64;
    Ok(FlightMetrics {
        success,
        flown: n as f64 * dt,
        distance_mean: sum_d / nf,
        distance_max: max_d,
        heading_error_deg: (sum_h / nf).to_degrees(),
        height_error: sum_z / nf,
        speed_late: if n_late > 0 { sum_v / n_late as f64 } else { f64::NAN },
    })
}
