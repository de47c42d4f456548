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

use super::free::FreeFlight;
use super::quat;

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

impl FlightTask {
    /// Physics steps per control step, the control step they make (s) and the control steps
    /// of a whole episode, at the physics time step `timestep`.
    pub fn steps(&self, timestep: f64) -> (usize, f64, usize) {
        let n_sub = (self.control_step / timestep).round().max(1.0) as usize;
        let dt = n_sub as f64 * timestep;
        (n_sub, dt, (self.duration / dt).round() as usize)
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
    /// Mean yaw rate of the nose's heading over the time flown (rad/s, + to the left).
    pub yaw_rate: f64,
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
pub(crate) fn pose(heading: f64, pitch_deg: f64) -> [f64; 4] {
    quat::mul(quat::axis_angle([0.0, 0.0, 1.0], heading), quat::axis_angle([0.0, 1.0, 0.0], -pitch_deg.to_radians()))
}

/// The angle (rad) of the rotation `a^-1 b`.
pub(crate) fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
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
