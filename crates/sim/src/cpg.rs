//! The CPG network of NeuroMechFly v2 (flygym `examples/locomotion/cpg_controller.py`).
//!
//! theta_i' = 2*pi*nu_i + sum_j r_j w_ij sin(theta_j - theta_i - phi_ij);
//! r_i' = alpha_i (R_i - r_i); integrated with Euler at `dt`.
//! Defaults: nu = 12 Hz, R = 1, alpha = 20, tripod phase biases phi (pi between the two
//! tripods LF-RM-LH and RF-LM-RH), w_ij = 10 where phi_ij > 0 else 0.

use std::f64::consts::PI;

/// Tripod phase biases, legs LF, LM, LH, RF, RM, RH.
pub fn tripod_phase_biases() -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| if (i + j) % 2 == 1 { PI } else { 0.0 }))
}

/// Six coupled phase oscillators.
#[derive(Debug, Clone)]
pub struct Cpg {
    /// Phases theta_i (rad, unwrapped).
    pub phases: [f64; 6],
    /// Magnitudes r_i.
    pub magnitudes: [f64; 6],
    /// Intrinsic frequencies nu_i (Hz).
    pub freqs: [f64; 6],
    /// Target magnitudes R_i.
    pub amps: [f64; 6],
    /// Coupling weights w_ij.
    pub weights: [[f64; 6]; 6],
    /// Phase biases phi_ij (rad).
    pub biases: [[f64; 6]; 6],
    /// Magnitude convergence rates alpha_i.
    pub convergence: [f64; 6],
}

impl Cpg {
    /// Tripod network at `freq` Hz with the given initial phases, magnitudes 0.
    pub fn tripod(freq: f64, init_phases: [f64; 6]) -> Self {
        let biases = tripod_phase_biases();
        let weights = std::array::from_fn(|i| std::array::from_fn(|j| if biases[i][j] > 0.0 { 10.0 } else { 0.0 }));
        Cpg { phases: init_phases, magnitudes: [0.0; 6], freqs: [freq; 6], amps: [1.0; 6], weights, biases, convergence: [20.0; 6] }
    }

    /// One Euler step of length `dt`.
    pub fn step(&mut self, dt: f64) {
        let th = self.phases;
        let r = self.magnitudes;
        for i in 0..6 {
            let mut dth = 2.0 * PI * self.freqs[i];
            for j in 0..6 {
                dth += r[j] * self.weights[i][j] * (th[j] - th[i] - self.biases[i][j]).sin();
            }
            self.phases[i] += dth * dt;
        }
        self.step_magnitudes(dt);
    }

    /// One Euler step of the magnitudes alone (the phases are set from elsewhere:
    /// [`crate::expert::PhaseSource::Command`]).
    pub fn step_magnitudes(&mut self, dt: f64) {
        for i in 0..6 {
            self.magnitudes[i] += self.convergence[i] * (self.amps[i] - self.magnitudes[i]) * dt;
        }
    }
}
