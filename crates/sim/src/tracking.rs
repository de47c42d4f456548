//! The expert's tracking loop and the drive it acts through: the hybrid turning controller's
//! drive pair from (m, delta) ([`drive_of`]), the precomputed inverse of the calibrated map that
//! the loop queries every control step ([`DriveInverse`]), and the command corrected by the
//! loop's gains ([`tracked_command`]). `calibrate` builds the inverse; `rollout` runs the loop.

use crate::metrics::wrap;

/// Drive range of the hybrid turning controller.
pub const DRIVE_RANGE: [f64; 2] = [-0.5, 1.5];

/// (m, delta) -> (d_L, d_R), clipped.
pub fn drive_of(m: f64, delta: f64) -> [f64; 2] {
    [(m - delta).clamp(DRIVE_RANGE[0], DRIVE_RANGE[1]), (m + delta).clamp(DRIVE_RANGE[0], DRIVE_RANGE[1])]
}

/// [`crate::calibrate::DriveMap::invert`] with its search table precomputed: a grid search, nearest prediction
/// in squared error (1 cm/s ~ 1 rad/s), first minimum in table order. Of a mirrored map over
/// (m, delta) in [m_min, m_max] x sign(psi) [0, delta_max]; of a two-sided map over every
/// measured (m, delta), so a body that yaws at delta = 0 gets the delta that cancels it.
#[derive(Debug, Clone)]
pub struct DriveInverse {
    /// (m, delta, predicted v, predicted psi), m-major; of a mirrored map delta = |delta|.
    cands: Vec<[f64; 4]>,
    mirrored: bool,
}

impl DriveInverse {
    /// The table: (m, delta, predicted v, predicted psi) per candidate, m-major, and whether
    /// the map is mirrored (then delta = |delta| and psi's sign picks the side).
    pub(crate) fn new(cands: Vec<[f64; 4]>, mirrored: bool) -> DriveInverse {
        DriveInverse { cands, mirrored }
    }

    /// (m, delta, predicted v, predicted psi) for the command (v cm/s, psi rad/s).
    pub fn invert(&self, v: f64, psi: f64) -> (f64, f64, f64, f64) {
        let sgn = if self.mirrored { psi.signum() } else { 1.0 };
        let mut best = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0);
        for c in &self.cands {
            let d = c[1] * sgn;
            // predict() mirrors the yaw rate for delta < 0 (not for -0.0) of a mirrored map.
            let pp = if self.mirrored && d < 0.0 { -c[3] } else { c[3] };
            let e = (c[2] - v).powi(2) + (pp - psi).powi(2);
            if e < best.0 {
                best = (e, c[0], d, c[2], pp);
            }
        }
        (best.1, best.2, best.3, best.4)
    }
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
