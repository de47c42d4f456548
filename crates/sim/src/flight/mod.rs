//! Flight (the paper's fourth task, issue 38): a NeuroMechFly body that can fly, on MuJoCo's
//! ellipsoid fluid model, a wing-beat pattern generator, the mean aerodynamic wrench over a beat
//! on a body held in place (stage 1), the free body, a feedback controller that flies it and
//! the flight task it is measured on (stage 2). This is **NeuroMechFly with MuJoCo fluid forces,
//! our wing-beat generator and our flight controller**, not flybody: flybody's wing joints, wing geometry, fluid
//! coefficients and stroke template are taken over as facts (converted from its cm-g-s to
//! NeuroMechFly's mm-g-s), nothing of its code.
//!
//! - [`body`]: the flight variant of the body ([`body::FlightBody`], its [`body::FlightConfig`]);
//! - [`wingbeat`]: the stroke template and its modulations ([`wingbeat::Stroke`],
//!   [`wingbeat::WingBeat`]);
//! - [`forces`]: the mean lift, thrust and torques over whole beats ([`forces::mean_wrench`]);
//! - [`free`]: the body free in the air, its state as a controller reads it ([`free::FreeFlight`]);
//! - [`controller`]: the expert, feedback to the stroke's modulations ([`controller::Controller`]);
//! - [`task`]: the flight task (start, reference, termination) and its metrics;
//! - [`episode`]: one episode stepped by the expert or a policy ([`episode::FlightEpisode`], [`episode::run`]);
//! - [`spec`]: the set-up a flight dataset was made under (`flight.json`);
//! - [`action`]: the policy's action, the generator's modulations normalised ([`action::ACT_DIM`]).
//!
//! Units: mm, g, s (NeuroMechFly's); forces in g mm / s^2 (1 = 1e-6 N), torques g mm^2 / s^2.
//! From flybody's cm-g-s: lengths x 10, density x 1e-3, viscosity x 1e-1, inertia, torque,
//! joint stiffness and damping x 100.

pub mod action;
pub mod body;
pub mod controller;
pub mod episode;
pub mod forces;
pub mod free;
pub mod spec;
pub mod task;
pub mod wingbeat;

/// A rotation as a unit quaternion `[w, x, y, z]` (MuJoCo's order), and the few operations the
/// body edits need.
pub(crate) mod quat {
    /// `a * b`.
    pub fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }

    /// The rotation by `angle` (rad) about the unit vector `axis`.
    pub fn axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let (s, c) = (angle / 2.0).sin_cos();
        [c, s * axis[0] / n, s * axis[1] / n, s * axis[2] / n]
    }

    /// `q / |q|`.
    pub fn normalise(q: [f64; 4]) -> [f64; 4] {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        q.map(|x| x / n)
    }

    /// `v` rotated by `q` (body to world frame for a body's `xquat`).
    pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let c = [q[0], -q[1], -q[2], -q[3]];
        let r = mul(mul(q, [0.0, v[0], v[1], v[2]]), c);
        [r[1], r[2], r[3]]
    }

    /// `v` rotated by the inverse of `q` (world to body frame for a body's `xquat`).
    pub fn rotate_inverse(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let c = [q[0], -q[1], -q[2], -q[3]];
        let r = mul(mul(c, [0.0, v[0], v[1], v[2]]), q);
        [r[1], r[2], r[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::quat::*;

    #[test]
    fn quaternions_compose_and_rotate() {
        let q = axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
        // The body's +x (nose) in a frame yawed 90 deg left is the world's +y; back again:
        let v = rotate_inverse(q, [0.0, 1.0, 0.0]);
        assert!((v[0] - 1.0).abs() < 1e-12 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12, "{v:?}");
        let qq = mul(q, q);
        let half_turn = axis_angle([0.0, 0.0, 2.0], std::f64::consts::PI);
        for i in 0..4 {
            assert!((qq[i] - half_turn[i]).abs() < 1e-12, "{qq:?} {half_turn:?}");
        }
        assert!((normalise([2.0, 0.0, 0.0, 0.0])[0] - 1.0).abs() < 1e-15);
    }
}
