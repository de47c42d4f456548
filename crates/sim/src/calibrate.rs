//! Calibration of the expert: forward speed and yaw rate per descending drive, the envelope
//! they span, the map (v, psi) -> drive, and the tracking loop the expert uses on the task.
//!
//! Drives are parametrised by mean m and half-difference delta: d_L = m - delta,
//! d_R = m + delta, each clipped to flygym's range [-0.5, 1.5]. delta > 0 turns left
//! (counter-clockwise, psi > 0). Measurements are taken on the grid m x delta for delta >= 0;
//! delta < 0 uses the mirror image (v(m, -delta) = v(m, delta), psi(m, -delta) = -psi(m, delta)).
//! A measurement: start walking (warm-up), then `measure_steps` control steps; speed = mean
//! forward speed (cm/s), yaw rate = net heading change / time (rad/s).

use crate::body::Body;
use crate::expert::ExpertConfig;
use crate::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use crate::steps::PreprogrammedSteps;
use crate::walk::{wrap, Command, WalkConfig};
use anyhow::{bail, Result};

/// Drive range of the hybrid turning controller.
pub const DRIVE_RANGE: [f64; 2] = [-0.5, 1.5];

/// (m, delta) -> (d_L, d_R), clipped.
pub fn drive_of(m: f64, delta: f64) -> [f64; 2] {
    [(m - delta).clamp(DRIVE_RANGE[0], DRIVE_RANGE[1]), (m + delta).clamp(DRIVE_RANGE[0], DRIVE_RANGE[1])]
}

/// One measured grid point.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibPoint {
    pub m: f64,
    pub delta: f64,
    pub drive: [f64; 2],
    pub speed_cm_s: f64,
    pub yaw_rate_rad_s: f64,
    /// Whether the measurement walk ended without termination.
    pub ok: bool,
}

/// Measures one point.
#[allow(clippy::too_many_arguments)]
pub fn measure(
    body: &dyn Body,
    steps: &PreprogrammedSteps,
    walk: &WalkConfig,
    expert: &ExpertConfig,
    ep: &EpisodeConfig,
    m: f64,
    delta: f64,
    measure_steps: usize,
    seed: u64,
) -> CalibPoint {
    let w = WalkConfig { episode_steps: measure_steps, max_distance: f64::INFINITY, ..walk.clone() };
    let drive = drive_of(m, delta);
    let rec = run_episode(body, steps, &w, expert, ep, Command { v: 0.0, psi: 0.0 }, Drive::Fixed(drive), StartKind::Walking, seed);
    CalibPoint {
        m,
        delta,
        drive,
        speed_cm_s: rec.metrics.forward_speed_cm_s,
        yaw_rate_rad_s: rec.metrics.yaw_rate_rad_s,
        ok: rec.metrics.success,
    }
}

/// The measured grid at one CPG frequency, with bilinear interpolation and its inverse.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveMap {
    pub cpg_freq: f64,
    pub ms: Vec<f64>,
    pub deltas: Vec<f64>,
    /// Row-major over (m, delta).
    pub points: Vec<CalibPoint>,
}

/// Reach of a drive map.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Envelope {
    /// Fastest straight walking (delta = 0), cm/s.
    pub max_speed_cm_s: f64,
    /// Largest |yaw rate| at any measured point, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Speed at the point of largest yaw rate, cm/s.
    pub speed_at_max_yaw_cm_s: f64,
}

impl DriveMap {
    pub fn new(cpg_freq: f64, ms: Vec<f64>, deltas: Vec<f64>, points: Vec<CalibPoint>) -> Result<Self> {
        if ms.len() < 2 || deltas.len() < 2 || points.len() != ms.len() * deltas.len() {
            bail!("drive map needs at least a 2 x 2 grid with one point per cell corner");
        }
        if deltas[0] != 0.0 {
            bail!("the delta grid must start at 0");
        }
        Ok(DriveMap { cpg_freq, ms, deltas, points })
    }

    fn at(&self, i: usize, j: usize) -> &CalibPoint {
        &self.points[i * self.deltas.len() + j]
    }

    /// Interpolated (speed cm/s, yaw rate rad/s) at (m, delta), delta of either sign.
    pub fn predict(&self, m: f64, delta: f64) -> (f64, f64) {
        let sgn = if delta < 0.0 { -1.0 } else { 1.0 };
        let d = delta.abs();
        let cell = |xs: &[f64], x: f64| -> (usize, f64) {
            let x = x.clamp(xs[0], *xs.last().unwrap());
            let mut i = 0;
            while i + 2 < xs.len() && x > xs[i + 1] {
                i += 1;
            }
            (i, (x - xs[i]) / (xs[i + 1] - xs[i]))
        };
        let (i, u) = cell(&self.ms, m);
        let (j, t) = cell(&self.deltas, d);
        let f = |g: fn(&CalibPoint) -> f64| {
            (1.0 - u) * (1.0 - t) * g(self.at(i, j)) + u * (1.0 - t) * g(self.at(i + 1, j)) + (1.0 - u) * t * g(self.at(i, j + 1)) + u * t * g(self.at(i + 1, j + 1))
        };
        (f(|p| p.speed_cm_s), sgn * f(|p| p.yaw_rate_rad_s))
    }

    /// The (m, delta) whose prediction is nearest to (v cm/s, psi rad/s), errors weighted by
    /// 1 cm/s and 1 rad/s; returns (m, delta, predicted v, predicted psi).
    pub fn invert(&self, v: f64, psi: f64) -> (f64, f64, f64, f64) {
        let (m0, m1) = (self.ms[0], *self.ms.last().unwrap());
        let dmax = *self.deltas.last().unwrap();
        let n = 60;
        let mut best = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0);
        for a in 0..=n {
            let m = m0 + (m1 - m0) * a as f64 / n as f64;
            for b in 0..=n {
                let d = dmax * b as f64 / n as f64 * psi.signum();
                let (pv, pp) = self.predict(m, d);
                let e = (pv - v).powi(2) + (pp - psi).powi(2);
                if e < best.0 {
                    best = (e, m, d, pv, pp);
                }
            }
        }
        (best.1, best.2, best.3, best.4)
    }

    /// Reach of the measured points that walked without termination.
    pub fn envelope(&self) -> Envelope {
        let ok: Vec<&CalibPoint> = self.points.iter().filter(|p| p.ok).collect();
        let max_speed = ok.iter().filter(|p| p.delta == 0.0).map(|p| p.speed_cm_s).fold(0.0, f64::max);
        let yaw = ok.iter().max_by(|a, b| a.yaw_rate_rad_s.abs().total_cmp(&b.yaw_rate_rad_s.abs()));
        Envelope {
            max_speed_cm_s: max_speed,
            max_yaw_rate_rad_s: yaw.map(|p| p.yaw_rate_rad_s.abs()).unwrap_or(0.0),
            speed_at_max_yaw_cm_s: yaw.map(|p| p.speed_cm_s).unwrap_or(0.0),
        }
    }
}

/// The nearest faithful grid: the paper's commands scaled per axis, by one factor for speed and
/// one for yaw rate, so that the largest commanded speed and yaw rate lie at `margin` (e.g.
/// 0.9) of the envelope; factors are capped at 1 (a body that reaches the paper's grid gets it
/// unscaled). Returns (speed factor, yaw factor).
pub fn grid_scaling(env: &Envelope, paper: &[[f64; 2]], margin: f64) -> (f64, f64) {
    let vmax = paper.iter().map(|c| c[0]).fold(0.0, f64::max);
    let pmax = paper.iter().map(|c| c[1].abs()).fold(0.0, f64::max);
    let kv = if vmax > 0.0 { (margin * env.max_speed_cm_s / vmax).min(1.0) } else { 1.0 };
    let kp = if pmax > 0.0 { (margin * env.max_yaw_rate_rad_s / pmax).min(1.0) } else { 1.0 };
    (kv, kp)
}

/// Gains of the expert's tracking loop (our choice: the published controller is open-loop in
/// its drive; the task needs it to follow a reference).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingGains {
    /// Yaw-rate correction per rad of heading error (1/s).
    pub k_heading: f64,
    /// Yaw-rate correction per mm of lateral offset (rad/s/mm).
    pub k_lateral: f64,
    /// Speed correction per mm of longitudinal offset (cm/s/mm).
    pub k_forward: f64,
}

impl Default for TrackingGains {
    fn default() -> Self {
        TrackingGains { k_heading: 4.0, k_lateral: 1.0, k_forward: 0.5 }
    }
}

/// Commanded (v cm/s, psi rad/s) corrected by the tracking loop, from the reference offset in
/// the body frame (ex forward, ey left, mm) and the heading error dh = h_ref - h.
pub fn tracked_command(cmd_v_cm_s: f64, cmd_psi: f64, ex: f64, ey: f64, dh: f64, g: &TrackingGains) -> (f64, f64) {
    (cmd_v_cm_s + g.k_forward * ex, cmd_psi + g.k_heading * wrap(dh) + g.k_lateral * ey)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map whose measurements are exactly linear (v = 2 m, psi = 5 delta): bilinear
    /// interpolation must reproduce it and the inverse must recover (m, delta).
    fn linear_map() -> DriveMap {
        let ms = vec![0.4, 0.8, 1.2];
        let ds = vec![0.0, 0.4, 0.8];
        let pts = ms
            .iter()
            .flat_map(|&m| ds.iter().map(move |&d| CalibPoint { m, delta: d, drive: drive_of(m, d), speed_cm_s: 2.0 * m, yaw_rate_rad_s: 5.0 * d, ok: true }))
            .collect();
        DriveMap::new(12.0, ms, ds, pts).unwrap()
    }

    #[test]
    fn interpolation_inverse_and_mirror() {
        let map = linear_map();
        let (v, p) = map.predict(0.7, 0.3);
        assert!((v - 1.4).abs() < 1e-12 && (p - 1.5).abs() < 1e-12, "{v} {p}");
        let (v, p) = map.predict(0.7, -0.3);
        assert!((v - 1.4).abs() < 1e-12 && (p + 1.5).abs() < 1e-12, "mirror: {v} {p}");
        let (m, d, pv, pp) = map.invert(1.6, -2.0);
        assert!((m - 0.8).abs() < 0.02 && (d + 0.4).abs() < 0.02, "{m} {d}");
        assert!((pv - 1.6).abs() < 0.05 && (pp + 2.0).abs() < 0.1);
        let e = map.envelope();
        assert_eq!((e.max_speed_cm_s, e.max_yaw_rate_rad_s), (2.4, 4.0));
        // Paper grid (3 cm/s, 7 rad/s) scaled to 90% of (2.4, 4.0); never scaled up.
        let (kv, kp) = grid_scaling(&e, &[[2.0, 0.0], [3.0, 7.0]], 0.9);
        assert!((kv - 0.72).abs() < 1e-12 && (kp - 0.9 * 4.0 / 7.0).abs() < 1e-12);
        assert_eq!(grid_scaling(&e, &[[1.0, 1.0]], 0.9), (1.0, 1.0));
        let dr = drive_of(1.2, 0.8);
        assert!((dr[0] - 0.4).abs() < 1e-12 && dr[1] == 1.5, "{dr:?}");
        assert!(DriveMap::new(12.0, vec![0.4], vec![0.0], vec![]).is_err());
    }
}
