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
//! heading that turns at the commanded yaw rate, at the start's height, in the flight pose.
//!
//! The observation ([`observe`], [`OBS_DIM`] values) is flybody's flight observation where this
//! body has the parts: accelerometer, gyro, velocimeter, the world's z axis (3 each, thorax
//! frame), the joint positions and velocities (the 6 wing joints; flybody's 25 include head,
//! abdomen and legs, which are rigid here), and the reference [`REF_FRAMES`] frames ahead: its
//! displacement from the centre of mass in the thorax frame (3 each) and its orientation
//! relative to the thorax (`current^-1 * reference`, 4 each). So 66 values where the paper
//! has 104. The reward ([`reward`]) is flybody's: the product of a centre-of-mass tolerance and
//! an orientation tolerance.

use super::body::FlightBody;
use super::controller::{Controller, Gains};
use super::free::FreeFlight;
use super::quat;
use super::wingbeat::{Stroke, WingBeat, BEAT_HZ};

use crate::rng::Rng;
use anyhow::Result;

/// Reference frames the observation looks ahead (flybody's flight task: 6).
pub const REF_FRAMES: usize = 6;

/// Observation length on this body (flybody's flight task: 104 with its head, abdomen and leg
/// joints).
pub const OBS_DIM: usize = 4 * 3 + 2 * 6 + REF_FRAMES * (3 + 4);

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
    /// Spacing of the observation's reference frames (s; our choice: flybody's reference is
    /// recorded flight at its own rate, not in reach here).
    pub ref_spacing: f64,
    /// The reward's tolerances: the centre of mass's distance from the reference (mm; flybody's
    /// 0.4 cm margin) and the thorax's angle from the reference orientation (rad; our choice),
    /// at which each factor is 0.1.
    pub reward_margins: [f64; 2],
}

impl Default for FlightTask {
    fn default() -> Self {
        FlightTask { duration: 0.6, control_step: 2e-4, max_distance: 20.0, perturb_speed: 20.0, perturb_rate: 2.0, tracking: [0.05, 10.0], bank: [200.0, 20.0], ref_spacing: 0.01, reward_margins: [4.0, 0.5] }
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
    /// Mean reward per control step flown ([`reward`]).
    pub reward_mean: f64,
}

/// dm_control's Gaussian tolerance with bounds (0, 0): 1 at 0, 0.1 at `margin`.
fn tolerance(x: f64, margin: f64) -> f64 {
    (-(x / margin).powi(2) * 10f64.ln()).exp()
}

/// flybody's flight reward: the centre-of-mass tolerance times the orientation tolerance.
pub fn reward(distance_mm: f64, angle_rad: f64, task: &FlightTask) -> f64 {
    tolerance(distance_mm, task.reward_margins[0]) * tolerance(angle_rad, task.reward_margins[1])
}

/// The reference `tau` seconds after one at `pos` heading `heading`, under `cmd`.
fn ahead(pos: [f64; 3], heading: f64, cmd: FlightCommand, tau: f64) -> ([f64; 3], f64) {
    let h = heading + cmd.yaw_rate * tau;
    let (dx, dy) = if cmd.yaw_rate.abs() < 1e-9 {
        (cmd.speed * tau * heading.cos(), cmd.speed * tau * heading.sin())
    } else {
        let r = cmd.speed / cmd.yaw_rate;
        (r * (h.sin() - heading.sin()), -r * (h.cos() - heading.cos()))
    };
    ([pos[0] + dx, pos[1] + dy, pos[2]], h)
}

/// The flight pose turned to `heading`.
fn pose(heading: f64, pitch_deg: f64) -> [f64; 4] {
    quat::mul(quat::axis_angle([0.0, 0.0, 1.0], heading), quat::axis_angle([0.0, 1.0, 0.0], -pitch_deg.to_radians()))
}

/// The angle (rad) of the rotation `a^-1 b`.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let r = quat::mul([a[0], -a[1], -a[2], -a[3]], b);
    2.0 * r[0].abs().min(1.0).acos()
}

/// The observation ([`OBS_DIM`] values) with the reference at `ref_pos`, `ref_heading` now;
/// `accel_world` is the thorax's acceleration over the last control step (mm/s^2, world).
pub fn observe(f: &FreeFlight, accel_world: [f64; 3], ref_pos: [f64; 3], ref_heading: f64, cmd: FlightCommand, task: &FlightTask) -> Vec<f32> {
    let b = f.body;
    let d = &f.data;
    let xq = f.orientation();
    let s = f.state();
    let mut o = Vec::with_capacity(OBS_DIM);
    let proper = [accel_world[0], accel_world[1], accel_world[2] + super::body::GRAVITY];
    for v in [quat::rotate_inverse(xq, proper), s.omega, quat::rotate_inverse(xq, s.vel), quat::rotate_inverse(xq, [0.0, 0.0, 1.0])] {
        o.extend(v.map(|x| x as f32));
    }
    o.extend(b.wing_qpos.iter().map(|&i| d.qpos()[i] as f32));
    o.extend(b.wing_dof.iter().map(|&i| d.qvel()[i] as f32));
    for k in 1..=REF_FRAMES {
        let (p, h) = ahead(ref_pos, ref_heading, cmd, k as f64 * task.ref_spacing);
        o.extend(quat::rotate_inverse(xq, [p[0] - s.com[0], p[1] - s.com[1], p[2] - s.com[2]]).map(|x| x as f32));
        let r = quat::mul([xq[0], -xq[1], -xq[2], -xq[3]], pose(h, b.config.body_pitch_deg));
        o.extend(r.map(|x| x as f32));
    }
    o
}

/// Flies one episode of `cmd` from the start seeded by `seed`.
pub fn run(body: &FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64) -> Result<FlightMetrics> {
    run_with(body, gains, task, cmd, seed, |_, _| {})
}

/// [`run`], handing every control step's observation (before the step) and reward (after it)
/// to `on_step`.
pub fn run_with(body: &FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64, mut on_step: impl FnMut(&[f32], f64)) -> Result<FlightMetrics> {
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
    let (mut prev_vel, mut sum_r) = (f.state().vel, 0.0);
    for k in 0..steps {
        let s = f.state();
        let accel = [(s.vel[0] - prev_vel[0]) / dt, (s.vel[1] - prev_vel[1]) / dt, (s.vel[2] - prev_vel[2]) / dt];
        prev_vel = s.vel;
        let obs = observe(&f, accel, ref_pos, heading, cmd, task);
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
        let dh = crate::metrics::wrap(s.heading - heading).abs();
        let r = reward(d, angle_between(f.orientation(), pose(heading, body.config.body_pitch_deg)), task);
        sum_r += r;
        on_step(&obs, r);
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
        reward_mean: sum_r / nf,
    })
}
