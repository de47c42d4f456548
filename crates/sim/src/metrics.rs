//! The walking metrics every table uses, in one place: what an episode measured over the steps
//! it survived ([`EpisodeMetrics`], accumulated step by step by a [`Tracker`]), and the same
//! quantities over the whole evaluation horizon ([`HorizonMetrics`]), where a termination is
//! never better than walking.
//!
//! Over the steps survived (`n` = steps taken):
//! - `angle_error_deg`: mean of |wrap(h - h_ref)| in degrees, h the yaw of the body's forward
//!   axis;
//! - `position_error_mm`: mean xy distance of the thorax to the reference;
//! - `forward_speed_cm_s`: mean thorax xy velocity projected on the heading;
//! - `yaw_rate_rad_s`: (unwrapped heading at the end - at the start) / (n dt);
//! - `length` = n; `success`: reached the time limit without a termination.
//!
//! Over the horizon (`H` control steps, the episode's length had it survived), every step after
//! a termination counts as a failure would be scored:
//! - `angle_error_deg`: at the maximal 180 degrees;
//! - `position_error_mm`: at the termination distance `max_distance` (a surviving fly stays
//!   below it at every step; a `too_far` fly has just crossed it);
//! - `forward_speed_cm_s`: at 0 (the fly no longer walks), and `yaw_rate_rad_s` likewise: the
//!   heading change up to the termination over the horizon's duration;
//! - `speed_error_cm_s`, `yaw_rate_error_rad_s`: |measured - commanded| of those two (under a command
//!   schedule, the commanded mean over the horizon: [`crate::walk::Reference::mean_command`]);
//! - `survived`: the episode reached `H`.
//!
//! So a fly that falls at step 2 scores about 180 degrees, not about 0 as a survived-steps mean
//! would give it; the survived-steps means stay beside them as a second column.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Per-episode metrics over the steps survived (module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Mean heading error (deg).
    pub angle_error_deg: f64,
    /// Mean distance to the reference (mm).
    pub position_error_mm: f64,
    /// Mean forward speed: the thorax velocity along its heading (cm/s).
    pub forward_speed_cm_s: f64,
    /// Net heading change over the steps survived, per second (rad/s).
    pub yaw_rate_rad_s: f64,
    /// Control steps survived.
    pub length: usize,
    /// Whether the episode reached its time limit.
    pub success: bool,
    /// Why it ended ([`crate::walk::EndReason::as_str`]).
    pub end_reason: String,
    /// Mean reward per step.
    pub mean_reward: f64,
}

/// Accumulates [`EpisodeMetrics`] one control step at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracker {
    sum_angle: f64,
    sum_pos: f64,
    sum_speed: f64,
    sum_reward: f64,
    heading_start: f64,
    heading_unwrapped: f64,
    last_heading: f64,
    steps: usize,
}

impl Tracker {
    /// A fresh episode whose body starts at heading `h0` (rad).
    pub fn new(h0: f64) -> Tracker {
        Tracker { sum_angle: 0.0, sum_pos: 0.0, sum_speed: 0.0, sum_reward: 0.0, heading_start: h0, heading_unwrapped: h0, last_heading: h0, steps: 0 }
    }

    /// One control step: the body's heading `h` (rad) after it, the heading error `dh`
    /// (wrapped, rad) and xy distance `dist` (mm) to the reference, the forward speed (mm/s)
    /// and the step's reward.
    pub fn push(&mut self, h: f64, dh: f64, dist: f64, forward_speed_mm_s: f64, reward: f64) {
        self.heading_unwrapped += wrap(h - self.last_heading);
        self.last_heading = h;
        self.sum_angle += dh.abs().to_degrees();
        self.sum_pos += dist;
        self.sum_speed += forward_speed_mm_s * 0.1;
        self.sum_reward += reward;
        self.steps += 1;
    }

    /// Steps pushed.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The metrics so far, for a control step of `dt` seconds; `success` and `end_reason` as
    /// the caller decided them.
    pub fn metrics(&self, dt: f64, success: bool, end_reason: &str) -> EpisodeMetrics {
        let n = self.steps.max(1) as f64;
        EpisodeMetrics {
            angle_error_deg: self.sum_angle / n,
            position_error_mm: self.sum_pos / n,
            forward_speed_cm_s: self.sum_speed / n,
            yaw_rate_rad_s: (self.heading_unwrapped - self.heading_start) / (n * dt),
            length: self.steps,
            success,
            end_reason: end_reason.to_string(),
            mean_reward: self.sum_reward / n,
        }
    }
}

/// An episode's metrics over the whole evaluation horizon (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct HorizonMetrics {
    /// Reached the horizon without a termination.
    pub survived: bool,
    /// Heading error, 180 degrees per step after a termination.
    pub angle_error_deg: f64,
    /// Distance to the reference, `max_distance` per step after a termination.
    pub position_error_mm: f64,
    /// Forward speed, 0 per step after a termination.
    pub forward_speed_cm_s: f64,
    /// Heading change up to the termination over the horizon's duration.
    pub yaw_rate_rad_s: f64,
    /// |forward speed - commanded speed|.
    pub speed_error_cm_s: f64,
    /// |yaw rate - commanded yaw rate|.
    pub yaw_rate_error_rad_s: f64,
}

impl HorizonMetrics {
    /// From the survived-steps metrics `m` of an episode with horizon `horizon` control steps,
    /// the command (`v_cm_s`, `psi_rad_s`) and the termination distance `max_distance_mm`.
    pub fn new(m: &EpisodeMetrics, horizon: usize, v_cm_s: f64, psi_rad_s: f64, max_distance_mm: f64) -> HorizonMetrics {
        let h = horizon.max(m.length).max(1) as f64;
        let (n, lost) = (m.length as f64, (horizon.max(m.length) - m.length) as f64);
        let survived = m.success && m.length >= horizon;
        let speed = m.forward_speed_cm_s * n / h;
        let yaw = m.yaw_rate_rad_s * n / h;
        HorizonMetrics {
            survived,
            angle_error_deg: (m.angle_error_deg * n + 180.0 * lost) / h,
            position_error_mm: (m.position_error_mm * n + max_distance_mm * lost) / h,
            forward_speed_cm_s: speed,
            yaw_rate_rad_s: yaw,
            speed_error_cm_s: (speed - v_cm_s).abs(),
            yaw_rate_error_rad_s: (yaw - psi_rad_s).abs(),
        }
    }
}

/// Wraps an angle into (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let mut x = (a + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const DT: f64 = 0.002;

    /// A straight walk along +x at 15 mm/s with a constant 10 degree heading error and the
    /// reference 0.5 mm away, for `n` steps.
    fn straight(n: usize) -> Tracker {
        let mut t = Tracker::new(0.0);
        for _ in 0..n {
            t.push(10f64.to_radians(), 10f64.to_radians(), 0.5, 15.0, 0.8);
        }
        t
    }

    #[test]
    fn survived_steps_means_of_a_hand_made_walk() {
        // The heading jumps from 0 to 10 degrees at the first step and stays.
        let m = straight(100).metrics(DT, true, "time_limit");
        assert!((m.angle_error_deg - 10.0).abs() < 1e-9, "{m:?}");
        assert!((m.position_error_mm - 0.5).abs() < 1e-12);
        assert!((m.forward_speed_cm_s - 1.5).abs() < 1e-12);
        assert!((m.yaw_rate_rad_s - 10f64.to_radians() / (100.0 * DT)).abs() < 1e-9);
        assert_eq!((m.length, m.success), (100, true));
        assert!((m.mean_reward - 0.8).abs() < 1e-12);
    }

    #[test]
    fn yaw_rate_unwraps_through_pi() {
        // A turn at 2 rad/s for 1000 steps (2 s): 4 rad, through the +-pi seam.
        let mut t = Tracker::new(0.0);
        let mut h = 0.0f64;
        for _ in 0..1000 {
            h += 2.0 * DT;
            t.push(wrap(h), 0.0, 0.0, 0.0, 1.0);
        }
        assert!(h > PI);
        let m = t.metrics(DT, true, "time_limit");
        assert!((m.yaw_rate_rad_s - 2.0).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn over_the_horizon_a_fall_never_beats_walking() {
        let walker = straight(500).metrics(DT, true, "time_limit");
        let w = HorizonMetrics::new(&walker, 500, 1.5, 0.0, 3.0);
        // The survivor's horizon metrics are its survived-steps means.
        assert!(w.survived && (w.angle_error_deg - 10.0).abs() < 1e-9 && (w.position_error_mm - 0.5).abs() < 1e-12);
        assert!((w.forward_speed_cm_s - 1.5).abs() < 1e-12 && w.speed_error_cm_s < 1e-12);
        // A fly that falls at step 2 with a perfect heading until then.
        let mut t = Tracker::new(0.0);
        for _ in 0..2 {
            t.push(0.0, 0.0, 0.1, 15.0, 1.0);
        }
        let faller = t.metrics(DT, false, "flip");
        assert!(faller.angle_error_deg < 1e-12, "the survived-steps mean flatters it: {faller:?}");
        let f = HorizonMetrics::new(&faller, 500, 1.5, 0.0, 3.0);
        assert!(!f.survived);
        assert!((f.angle_error_deg - 180.0 * 498.0 / 500.0).abs() < 1e-9, "{f:?}");
        assert!((f.position_error_mm - (0.1 * 2.0 + 3.0 * 498.0) / 500.0).abs() < 1e-12);
        assert!((f.forward_speed_cm_s - 1.5 * 2.0 / 500.0).abs() < 1e-12);
        assert!((f.speed_error_cm_s - (1.5 - 0.006)).abs() < 1e-12);
        for (a, b) in [(f.angle_error_deg, w.angle_error_deg), (f.position_error_mm, w.position_error_mm), (f.speed_error_cm_s, w.speed_error_cm_s)] {
            assert!(a > b, "the faller scores {a}, the walker {b}");
        }
    }

    #[test]
    fn yaw_rate_error_over_the_horizon_counts_the_turn_not_done() {
        // Turning at the commanded 4 rad/s for half the horizon, then a termination.
        let mut t = Tracker::new(0.0);
        let mut h = 0.0f64;
        for _ in 0..250 {
            h += 4.0 * DT;
            t.push(wrap(h), 0.0, 1.0, 10.0, 0.5);
        }
        let m = t.metrics(DT, false, "too_far");
        assert!((m.yaw_rate_rad_s - 4.0).abs() < 1e-9);
        let hm = HorizonMetrics::new(&m, 500, 1.0, 4.0, 3.0);
        assert!((hm.yaw_rate_rad_s - 2.0).abs() < 1e-9 && (hm.yaw_rate_error_rad_s - 2.0).abs() < 1e-9, "{hm:?}");
        // A truncated success (episode shorter than the horizon) is not survival.
        let short = straight(100).metrics(DT, true, "time_limit");
        assert!(!HorizonMetrics::new(&short, 500, 1.5, 0.0, 3.0).survived);
    }
}
