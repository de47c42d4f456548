//! The mean aerodynamic wrench of a wing beat on a body held in place: after every physics step
//! the free joint is put back at its pose with zero velocity, and the fluid force MuJoCo
//! computed on the free joint's six dofs (`qfrc_fluid`: every body's fluid force mapped onto
//! them, the world force and the torque about the thorax origin in the thorax frame) is summed
//! over whole beats after a transient. Forces are reported in body weights, torques about the
//! whole fly's centre of mass divided by the weight (mm of lever arm) in the thorax frame:
//! roll about x, pitch about y (+ nose down), yaw about z (+ nose left). Lift is the world's +z,
//! thrust its +x (the fly faces +x), side its +y.
//!
//! Checked in the prototype (docs/findings/flight.md): wings still give no force, and the force
//! a weld needs to hold the body agrees with this readout to ~3% of the weight.

use super::body::FlightBody;
use super::free::FreeFlight;
use super::quat;
use super::wingbeat::WingBeat;
use anyhow::{ensure, Result};

/// Mean force (body weights) and torque about the centre of mass (mm: torque / weight).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Wrench {
    /// Vertical force / weight.
    pub lift: f64,
    /// Forward force / weight.
    pub thrust: f64,
    /// Leftward force / weight.
    pub side: f64,
    /// Torque about the thorax x axis / weight (mm).
    pub roll: f64,
    /// Torque about the thorax y axis / weight (mm, + nose down).
    pub pitch: f64,
    /// Torque about the thorax z axis / weight (mm, + nose left).
    pub yaw: f64,
}

/// What a held run measured.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct HeldRun {
    /// The mean wrench over the measured beats.
    pub wrench: Wrench,
    /// RMS of (joint angle - template target) over the measured beats, per joint (yaw, roll,
    /// pitch; both wings pooled), rad: how well the servo follows the template.
    pub tracking_rms: [f64; 3],
    /// The largest distance of a target past its joint's range (rad; 0 inside).
    pub overrun: f64,
    /// Physics steps simulated.
    pub steps: usize,
}

/// Beats the wings for `transient` beats, then measures `beats` more, the body held at its
/// flight pose. `beat.freq_hz = 0` holds the wings still at their targets.
pub fn mean_wrench(body: &FlightBody, beat: &WingBeat, transient: usize, beats: usize) -> Result<HeldRun> {
    ensure!(beats > 0, "measure at least one beat");
    let dt = body.config.timestep;
    let per_beat = if beat.freq_hz > 0.0 { (1.0 / (beat.freq_hz * dt)).round() as usize } else { 200 };
    let (n_transient, n_measure) = (transient * per_beat, beats * per_beat);
    let mut f = FreeFlight::new(body, beat.clone());
    let ranges: [[f64; 2]; 6] = std::array::from_fn(|i| super::body::WING_JOINTS[i % 3].2);
    let mut sum = [0.0f64; 6];
    let mut sq = [0.0f64; 3];
    let mut overrun = 0.0f64;
    for step in 0..n_transient + n_measure {
        let measuring = step >= n_transient;
        if measuring {
            let (t, _) = f.beat.targets();
            for i in 0..6 {
                let e = f.data.qpos()[body.wing_qpos[i]] - t[i];
                sq[i % 3] += e * e;
                overrun = overrun.max(ranges[i][0] - t[i]).max(t[i] - ranges[i][1]);
            }
        }
        f.step(1)?;
        if measuring {
            let d = &f.data;
            let fl = &d.qfrc_fluid()[body.root_dof..body.root_dof + 6];
            // Force in the world frame; torque about the thorax origin in the thorax frame,
            // moved to the centre of mass: tau_com = tau_o - r x F (r from origin to CoM).
            let xq = d.xquat()[body.thorax];
            let r_world = {
                let (c, o) = (d.subtree_com()[body.thorax], d.xpos()[body.thorax]);
                [c[0] - o[0], c[1] - o[1], c[2] - o[2]]
            };
            let r = quat::rotate_inverse(xq, r_world);
            let fb = quat::rotate_inverse(xq, [fl[0], fl[1], fl[2]]);
            let rxf = [r[1] * fb[2] - r[2] * fb[1], r[2] * fb[0] - r[0] * fb[2], r[0] * fb[1] - r[1] * fb[0]];
            let w = [fl[0], fl[1], fl[2], fl[3] - rxf[0], fl[4] - rxf[1], fl[5] - rxf[2]];
            for i in 0..6 {
                sum[i] += w[i];
            }
        }
        // Hold the body: back at its pose, at rest.
        f.put_back();
    }
    let n = n_measure as f64;
    let wgt = body.weight();
    let m = sum.map(|s| s / n / wgt);
    Ok(HeldRun {
        wrench: Wrench { thrust: m[0], side: m[1], lift: m[2], roll: m[3], pitch: m[4], yaw: m[5] },
        tracking_rms: sq.map(|s| (s / (2.0 * n)).sqrt()),
        overrun: overrun.max(0.0),
        steps: n_transient + n_measure,
    })
}
