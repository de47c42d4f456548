//! One flight episode stepped a control step at a time, by the expert or by a policy's action
//! ([`Drive`]): the start, the reference, the termination and the metrics of [`super::task`].
//!
//! The expert's controller runs at every step whoever drives, on the states the body visits,
//! so each step also gives the expert's action there ([`StepOut::label`]): a label for
//! imitation and DAgger, never a part of the observation.

use super::action;
use super::body::FlightBody;
use super::controller::{Controller, Gains};
use super::free::FreeFlight;
use super::task::{angle_between, observe, pose, reward, FlightCommand, FlightMetrics, FlightTask};
use super::wingbeat::{Stroke, WingBeat, BEAT_HZ};
use crate::rng::Rng;
use anyhow::Result;

/// Who sets the wing beat for a step.
#[derive(Debug, Clone, Copy)]
pub enum Drive<'a> {
    /// The expert's controller.
    Expert,
    /// A normalised action ([`action::apply`]).
    Action(&'a [f32]),
}

/// What one control step gave.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOut {
    /// The step's reward ([`reward`]).
    pub reward: f64,
    /// The expert's action at the state the step started from (normalised; may lie outside
    /// [-1, 1] where the expert's beat does).
    pub label: [f32; action::ACT_DIM],
    /// The episode ended with this step (time limit or too far from the reference).
    pub done: bool,
}

/// The body and the reference after one control step, for trajectories.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TracePoint {
    /// The body's centre of mass (mm).
    pub com: [f64; 3],
    /// The reference position (mm).
    pub reference: [f64; 3],
    /// The reference heading (rad).
    pub ref_heading: f64,
}

/// A running flight episode.
pub struct FlightEpisode<'a> {
    /// The body in the air.
    pub flight: FreeFlight<'a>,
    /// The task.
    pub task: FlightTask,
    /// What to fly.
    pub cmd: FlightCommand,
    /// Every step's centre of mass and reference so far.
    pub trace: Vec<TracePoint>,
    /// Every step's pose so far, flat: MuJoCo's whole `qpos` (the free joint, then the wing
    /// joints; [`FlightEpisode::nq`] values) after each step, for rendering. One buffer, not a
    /// `Vec` per step: small allocations between the policy's large transient tensors fragment
    /// a heap that never trims (`flypipe_nn::memory::keep_freed_memory`; measured: 9 GB).
    pub poses: Vec<f64>,
    ctrl: Controller,
    n_sub: usize,
    dt: f64,
    steps: usize,
    heading: f64,
    ref_pos: [f64; 3],
    prev_vel: [f64; 3],
    k: usize,
    sums: Sums,
    success: bool,
    done: bool,
}

#[derive(Default)]
struct Sums {
    d: f64,
    max_d: f64,
    h: f64,
    z: f64,
    v: f64,
    n_late: usize,
    n: usize,
    r: f64,
    turned: f64,
}

impl<'a> FlightEpisode<'a> {
    /// The start seeded by `seed` (see [`super::task`]): 4 held beats of the tuned stroke, then
    /// released at the commanded velocity with the seeded perturbation.
    pub fn new(body: &'a FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64) -> Result<FlightEpisode<'a>> {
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
        let ctrl = Controller::new(gains.clone(), Stroke::TUNED, s0.com[2], s0.heading, cmd.speed);
        let (n_sub, dt, steps) = task.steps(body.config.timestep);
        let prev_vel = f.state().vel;
        Ok(FlightEpisode {
            flight: f,
            task: task.clone(),
            cmd,
            trace: Vec::with_capacity(steps),
            poses: Vec::with_capacity(steps * body.model.nq() as usize),
            ctrl,
            n_sub,
            dt,
            steps,
            heading: s0.heading,
            ref_pos: s0.com,
            prev_vel,
            k: 0,
            sums: Sums::default(),
            success: true,
            done: false,
        })
    }

    /// Values per pose in [`FlightEpisode::poses`].
    pub fn nq(&self) -> usize {
        self.flight.body.model.nq() as usize
    }

    /// Control steps of a whole episode.
    pub fn horizon(&self) -> usize {
        self.steps
    }

    /// The control step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Whether it has ended.
    pub fn done(&self) -> bool {
        self.done
    }

    /// The observation now ([`observe`]; the acceleration over the last control step).
    pub fn observe(&self) -> Vec<f32> {
        let s = self.flight.state();
        let dt = self.dt;
        let accel = [(s.vel[0] - self.prev_vel[0]) / dt, (s.vel[1] - self.prev_vel[1]) / dt, (s.vel[2] - self.prev_vel[2]) / dt];
        observe(&self.flight, accel, self.ref_pos, self.heading, self.cmd, &self.task)
    }

    /// One control step driven by `drive`. Refuses a step after the end.
    pub fn step(&mut self, drive: Drive) -> Result<StepOut> {
        anyhow::ensure!(!self.done, "the flight episode has ended");
        let f = &mut self.flight;
        let s = f.state();
        self.prev_vel = s.vel;
        // The expert's tracking loop: the offset from the reference in its frame (ahead, left).
        let (heading, task, cmd) = (self.heading, &self.task, self.cmd);
        let (c, sn) = (heading.cos(), heading.sin());
        let (ex, ey) = (self.ref_pos[0] - s.com[0], self.ref_pos[1] - s.com[1]);
        let (ahead, left) = (ex * c + ey * sn, -ex * sn + ey * c);
        self.ctrl.heading = heading + (task.tracking[0] * left).clamp(-0.5, 0.5);
        self.ctrl.speed = cmd.speed + task.tracking[1] * ahead;
        let v_left = -s.vel[0] * sn + s.vel[1] * c;
        self.ctrl.roll = (-(task.bank[0] * left - task.bank[1] * v_left) / super::body::GRAVITY).clamp(-0.3, 0.3);
        let mut expert = f.beat.clone();
        self.ctrl.act(&s, self.dt, &mut expert);
        let label = action::of_beat(&Stroke::TUNED, &expert);
        match drive {
            Drive::Expert => f.beat = expert,
            Drive::Action(a) => action::apply(&Stroke::TUNED, a, &mut f.beat),
        }
        f.step(self.n_sub)?;
        let dt = self.dt;
        self.heading += cmd.yaw_rate * dt;
        self.ref_pos[0] += cmd.speed * self.heading.cos() * dt;
        self.ref_pos[1] += cmd.speed * self.heading.sin() * dt;
        let (heading, ref_pos) = (self.heading, self.ref_pos);
        let before = s.heading;
        let s = f.state();
        let d = ((s.com[0] - ref_pos[0]).powi(2) + (s.com[1] - ref_pos[1]).powi(2) + (s.com[2] - ref_pos[2]).powi(2)).sqrt();
        let dh = crate::metrics::wrap(s.heading - heading).abs();
        let r = reward(d, angle_between(f.orientation(), pose(heading, f.body.config.body_pitch_deg)), task);
        self.trace.push(TracePoint { com: s.com, reference: ref_pos, ref_heading: heading });
        self.poses.extend_from_slice(f.data.qpos());
        let m = &mut self.sums;
        m.r += r;
        m.d += d;
        m.max_d = m.max_d.max(d);
        m.h += dh;
        m.z += (s.com[2] - ref_pos[2]).abs();
        m.n += 1;
        m.turned += crate::metrics::wrap(s.heading - before);
        if 2 * self.k >= self.steps {
            m.v += s.vel[0] * heading.cos() + s.vel[1] * heading.sin();
            m.n_late += 1;
        }
        self.k += 1;
        if d > task.max_distance {
            self.success = false;
            self.done = true;
        } else if self.k >= self.steps {
            self.done = true;
        }
        Ok(StepOut { reward: r, label, done: self.done })
    }

    /// What the episode measured so far (success only once it has reached its end).
    pub fn metrics(&self) -> FlightMetrics {
        let m = &self.sums;
        let nf = m.n.max(1) as f64;
        FlightMetrics {
            success: self.success && self.k >= self.steps,
            flown: m.n as f64 * self.dt,
            distance_mean: m.d / nf,
            distance_max: m.max_d,
            heading_error_deg: (m.h / nf).to_degrees(),
            height_error: m.z / nf,
            speed_late: if m.n_late > 0 { m.v / m.n_late as f64 } else { f64::NAN },
            reward_mean: m.r / nf,
            yaw_rate: m.turned / (nf * self.dt),
        }
    }
}

/// Flies one episode of `cmd` from the start seeded by `seed`, the expert at the wings.
pub fn run(body: &FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64) -> Result<FlightMetrics> {
    run_with(body, gains, task, cmd, seed, |_, _| {})
}

/// [`run`], handing every control step's observation (before the step) and reward (after it)
/// to `on_step`.
pub fn run_with(body: &FlightBody, gains: &Gains, task: &FlightTask, cmd: FlightCommand, seed: u64, mut on_step: impl FnMut(&[f32], f64)) -> Result<FlightMetrics> {
    let mut ep = FlightEpisode::new(body, gains, task, cmd, seed)?;
    while !ep.done() {
        let obs = ep.observe();
        let out = ep.step(Drive::Expert)?;
        on_step(&obs, out.reward);
    }
    Ok(ep.metrics())
}
