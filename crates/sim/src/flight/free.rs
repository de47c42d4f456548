//! The flight body free in the air: the wing beat drives the servos every physics step, the
//! body moves under gravity and the fluid forces, and its state is read in the terms a flight
//! controller uses (position, velocity, the thorax's attitude relative to the flight pose,
//! angular velocity in the thorax frame).

use super::body::FlightBody;
use super::quat;
use super::wingbeat::WingBeat;
use crate::body::Data;
use anyhow::{ensure, Result};

/// The body's state as a controller reads it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FlightState {
    /// Time since the start (s).
    pub t: f64,
    /// The whole fly's centre of mass (world, mm).
    pub com: [f64; 3],
    /// Its velocity (world, mm/s), from the free joint's linear velocity.
    pub vel: [f64; 3],
    /// Nose-down rotation from the flight pose about the thorax's y axis (rad).
    pub pitch_down: f64,
    /// Roll about the thorax's x axis, right wing down positive (rad).
    pub roll: f64,
    /// Heading of the thorax's x axis in the world's xy plane (rad, + to the left).
    pub heading: f64,
    /// Angular velocity in the thorax frame (rad/s): x roll, y pitch (+ nose down), z yaw.
    pub omega: [f64; 3],
}

/// A free flight from the flight pose at rest.
pub struct FreeFlight<'a> {
    /// The body.
    pub body: &'a FlightBody,
    /// Its state.
    pub data: Data,
    /// The wing beat the servos follow.
    pub beat: WingBeat,
    pose: [f64; 4],
    root0: [f64; 7],
    steps: usize,
}

impl<'a> FreeFlight<'a> {
    /// Starts at the flight pose, at rest, the wings on `beat`'s template at its phase.
    pub fn new(body: &'a FlightBody, beat: WingBeat) -> FreeFlight<'a> {
        let mut data = body.data();
        let (t, dt) = beat.targets();
        for i in 0..6 {
            data.qpos_mut()[body.wing_qpos[i]] = t[i];
            data.qvel_mut()[body.wing_dof[i]] = dt[i];
        }
        data.forward();
        let q = body.root_qpos + 3;
        let pose = [data.qpos()[q], data.qpos()[q + 1], data.qpos()[q + 2], data.qpos()[q + 3]];
        let root0 = std::array::from_fn(|i| data.qpos()[body.root_qpos + i]);
        FreeFlight { body, data, beat, pose, root0, steps: 0 }
    }

    /// Beats the wings for `n` physics steps with the body held at the flight pose (put back at
    /// rest after every step), so that a release starts from a running beat instead of wings
    /// set moving at once, whose reaction would spin the body. The clock restarts at 0.
    pub fn hold(&mut self, n: usize) -> Result<()> {
        for _ in 0..n {
            self.step(1)?;
            self.put_back();
        }
        self.data.forward();
        self.steps = 0;
        Ok(())
    }

    /// Puts the body back at its start pose, at rest (the wings keep their state).
    pub fn put_back(&mut self) {
        let b = self.body;
        self.data.qpos_mut()[b.root_qpos..b.root_qpos + 7].copy_from_slice(&self.root0);
        for v in &mut self.data.qvel_mut()[b.root_dof..b.root_dof + 6] {
            *v = 0.0;
        }
    }

    /// Simulates `n` physics steps, the servos' targets set from the wing beat at every one.
    pub fn step(&mut self, n: usize) -> Result<()> {
        let (kp, kv, dt) = (self.body.config.servo_kp, self.body.config.servo_kv, self.body.config.timestep);
        for _ in 0..n {
            let (t, dtgt) = self.beat.targets();
            for i in 0..6 {
                self.data.ctrl_mut()[self.body.wing_actuator[i]] = t[i] + kv / kp * dtgt[i];
            }
            self.data.step();
            self.beat.advance(dt);
            self.steps += 1;
        }
        ensure!(self.data.qpos().iter().all(|x| x.is_finite()), "the flight body's state is not finite after {} steps", self.steps);
        Ok(())
    }

    /// The thorax's orientation now (the free joint's quaternion, world frame).
    pub fn orientation(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.data.qpos()[self.body.root_qpos + 3 + i])
    }

    /// The state now.
    pub fn state(&self) -> FlightState {
        let d = &self.data;
        let b = self.body;
        let xq = self.orientation();
        // The rotation from the flight pose, in the pose's frame: r = pose^-1 * xq.
        let c = [self.pose[0], -self.pose[1], -self.pose[2], -self.pose[3]];
        let r = quat::mul(c, xq);
        // Small-angle readout of the relative rotation (twice the vector part), exact enough for
        // attitude feedback; the heading is the world yaw of the nose.
        let s = if r[0] < 0.0 { -2.0 } else { 2.0 };
        let nose = quat::rotate(xq, [1.0, 0.0, 0.0]);
        let v = &d.qvel()[b.root_dof..b.root_dof + 6];
        FlightState {
            t: self.steps as f64 * b.config.timestep,
            com: d.subtree_com()[b.thorax],
            vel: [v[0], v[1], v[2]],
            pitch_down: s * r[2],
            roll: s * r[1],
            heading: nose[1].atan2(nose[0]),
            omega: [v[3], v[4], v[5]],
        }
    }
}
