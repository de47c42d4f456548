//! Calibration of the expert: forward speed and yaw rate per descending drive, the envelope
//! they span, the map (v, psi) -> drive, and the tracking loop the expert uses on the task.
//!
//! Drives are parametrised by mean m and half-difference delta: d_L = m - delta,
//! d_R = m + delta, each clipped to flygym's range [-0.5, 1.5]. delta > 0 turns left
//! (counter-clockwise, psi > 0). Measurements are taken on the grid m x delta. A delta grid
//! that starts at 0 is *mirrored*: delta < 0 uses the mirror image (v(m, -delta) = v(m, delta),
//! psi(m, -delta) = -psi(m, delta)). A delta grid that spans both signs is *two-sided*: each
//! side is its own measurement, for a body that may not be mirror-symmetric (measured for
//! NeuroMechFly with the hybrid controller: symmetric within the walks' spread; `pipeline.yaml`,
//! `calibrate.deltas`).
//! A measurement: start walking (warm-up), then `measure_steps` control steps; speed = mean
//! forward speed (cm/s), yaw rate = net heading change / time (rad/s).

use crate::body::Body;
use crate::expert::ExpertConfig;
use crate::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use crate::steps::PreprogrammedSteps;
pub use crate::tracking::{drive_of, tracked_command, DriveInverse, TrackingGains, DRIVE_RANGE};
use crate::walk::{Command, WalkConfig};
use anyhow::{bail, Context, Result};

/// One measured grid point.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibPoint {
    /// Mean drive of the two sides.
    pub m: f64,
    /// Half the drive difference (right minus left).
    pub delta: f64,
    /// The clipped drives (d_L, d_R) of (m, delta) ([`drive_of`]).
    pub drive: [f64; 2],
    /// Mean forward speed over the point's measurement walks (cm/s).
    pub speed_cm_s: f64,
    /// Mean yaw rate over the point's measurement walks (rad/s).
    pub yaw_rate_rad_s: f64,
    /// Whether every measurement walk ended without termination.
    pub ok: bool,
    /// Measurement walks averaged (each from its own seed: its own initial CPG phases).
    #[serde(default = "one")]
    pub repeats: usize,
    /// Sample standard deviation of the walks' speeds (cm/s; 0 for one walk).
    #[serde(default)]
    pub speed_sd_cm_s: f64,
    /// Sample standard deviation of the walks' yaw rates (rad/s; 0 for one walk).
    #[serde(default)]
    pub yaw_rate_sd_rad_s: f64,
}

fn one() -> usize {
    1
}

impl CalibPoint {
    /// The mean of repeated measurements of one grid point (`walks` non-empty, all of the
    /// same (m, delta)): mean speed and yaw rate, their sample standard deviations, `ok` if
    /// every walk was.
    pub fn mean_of(walks: &[CalibPoint]) -> CalibPoint {
        assert!(!walks.is_empty(), "a grid point needs at least one measurement walk");
        let n = walks.len() as f64;
        let stats = |g: fn(&CalibPoint) -> f64| {
            let mean = walks.iter().map(g).sum::<f64>() / n;
            let var = if walks.len() > 1 { walks.iter().map(|w| (g(w) - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
            (mean, var.sqrt())
        };
        let (v, v_sd) = stats(|w| w.speed_cm_s);
        let (p, p_sd) = stats(|w| w.yaw_rate_rad_s);
        CalibPoint {
            m: walks[0].m,
            delta: walks[0].delta,
            drive: walks[0].drive,
            speed_cm_s: v,
            yaw_rate_rad_s: p,
            ok: walks.iter().all(|w| w.ok),
            repeats: walks.iter().map(|w| w.repeats).sum(),
            speed_sd_cm_s: v_sd,
            yaw_rate_sd_rad_s: p_sd,
        }
    }
}

/// Measures one point with one walk (seed `seed`); [`CalibPoint::mean_of`] averages repeats.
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
        repeats: 1,
        speed_sd_cm_s: 0.0,
        yaw_rate_sd_rad_s: 0.0,
    }
}

/// The measured grid at one CPG frequency, with bilinear interpolation and its inverse.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveMap {
    /// The CPG frequency the grid was measured at (Hz).
    pub cpg_freq: f64,
    /// Mean drives, increasing.
    pub ms: Vec<f64>,
    /// Half-differences, increasing: from 0 (mirrored) or from below 0 to above 0 (two-sided).
    pub deltas: Vec<f64>,
    /// Row-major over (m, delta).
    pub points: Vec<CalibPoint>,
}

/// Reach of a drive map.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Envelope {
    /// Fastest straight walking (delta = 0), cm/s.
    pub max_speed_cm_s: f64,
    /// Largest yaw rate reached in both directions, rad/s: of a mirrored map the largest
    /// |yaw rate| at any measured point; of a two-sided map the smaller of the largest left
    /// and the largest right yaw rate (a mirrored command grid must lie within both).
    pub max_yaw_rate_rad_s: f64,
    /// Speed at the point of that yaw rate, cm/s.
    pub speed_at_max_yaw_cm_s: f64,
    /// Largest left (counter-clockwise) yaw rate at a measured point, rad/s; of a mirrored map
    /// the one side measured.
    #[serde(default)]
    pub max_left_yaw_rad_s: f64,
    /// Largest right (clockwise, as a positive number) yaw rate at a measured point, rad/s; of
    /// a mirrored map the one side measured.
    #[serde(default)]
    pub max_right_yaw_rad_s: f64,
}

impl DriveMap {
    /// A map over the grid `ms` x `deltas` (both increasing, at least 2 each) with its points
    /// row-major over (m, delta); an error if the shapes disagree.
    pub fn new(cpg_freq: f64, ms: Vec<f64>, deltas: Vec<f64>, points: Vec<CalibPoint>) -> Result<Self> {
        if ms.len() < 2 || deltas.len() < 2 || points.len() != ms.len() * deltas.len() {
            bail!("drive map needs at least a 2 x 2 grid with one point per cell corner");
        }
        if ms.windows(2).any(|w| w[0] >= w[1]) || deltas.windows(2).any(|w| w[0] >= w[1]) {
            bail!("the m and delta grids must be increasing (m {ms:?}, delta {deltas:?})");
        }
        if !deltas.contains(&0.0) || *deltas.last().unwrap() <= 0.0 {
            bail!("the delta grid must contain 0 and end above 0: from 0 (mirrored) or from below 0 (two-sided), got {deltas:?}");
        }
        Ok(DriveMap { cpg_freq, ms, deltas, points })
    }

    /// Whether delta < 0 is the mirror image of delta > 0 (the delta grid starts at 0) rather
    /// than measured.
    pub fn mirrored(&self) -> bool {
        self.deltas[0] == 0.0
    }

    fn at(&self, i: usize, j: usize) -> &CalibPoint {
        &self.points[i * self.deltas.len() + j]
    }

    /// Interpolated (speed cm/s, yaw rate rad/s) at (m, delta), delta of either sign (clamped
    /// to the measured range; a mirrored map mirrors delta < 0).
    pub fn predict(&self, m: f64, delta: f64) -> (f64, f64) {
        let (sgn, d) = if self.mirrored() && delta < 0.0 { (-1.0, -delta) } else { (1.0, delta) };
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
    /// 1 cm/s and 1 rad/s; returns (m, delta, predicted v, predicted psi). Builds the search
    /// table each call: for a map inverted every control step use [`DriveMap::inverse`].
    pub fn invert(&self, v: f64, psi: f64) -> (f64, f64, f64, f64) {
        self.inverse().invert(v, psi)
    }

    /// The search table of [`DriveMap::invert`], computed once: the prediction at each of the
    /// `INVERSE_SAMPLES + 1` candidate m values times, for a mirrored map, `INVERSE_SAMPLES + 1`
    /// values of |delta| in [0, delta_max] or, for a two-sided map, `INVERSE_SAMPLES + 1` per
    /// side in [delta_min, delta_max] (the same resolution per side).
    pub fn inverse(&self) -> DriveInverse {
        let (m0, m1) = (self.ms[0], *self.ms.last().unwrap());
        let (dmin, dmax) = (self.deltas[0], *self.deltas.last().unwrap());
        let n = INVERSE_SAMPLES;
        let ds: Vec<f64> = if self.mirrored() {
            (0..=n).map(|b| dmax * b as f64 / n as f64).collect()
        } else {
            (0..n).map(|b| dmin * (n - b) as f64 / n as f64).chain((0..=n).map(|b| dmax * b as f64 / n as f64)).collect()
        };
        let mut cands = Vec::with_capacity((n + 1) * ds.len());
        for a in 0..=n {
            let m = m0 + (m1 - m0) * a as f64 / n as f64;
            for &d in &ds {
                let (pv, pp) = self.predict(m, d);
                cands.push([m, d, pv, pp]);
            }
        }
        DriveInverse::new(cands, self.mirrored())
    }

    /// Reach of the measured points that walked without termination.
    pub fn envelope(&self) -> Envelope {
        let ok: Vec<&CalibPoint> = self.points.iter().filter(|p| p.ok).collect();
        let max_speed = ok.iter().filter(|p| p.delta == 0.0).map(|p| p.speed_cm_s).fold(0.0, f64::max);
        // The point of largest yaw rate in direction `s` (+1 left, -1 right; a mirrored map's
        // one side serves both).
        let best = |s: f64| {
            ok.iter()
                .map(|p| (if self.mirrored() { p.yaw_rate_rad_s.abs() } else { s * p.yaw_rate_rad_s }, p.speed_cm_s))
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(y, v)| (y.max(0.0), v))
                .unwrap_or((0.0, 0.0))
        };
        let (left, right) = (best(1.0), best(-1.0));
        let reach = if right.0 < left.0 { right } else { left };
        Envelope {
            max_speed_cm_s: max_speed,
            max_yaw_rate_rad_s: reach.0,
            speed_at_max_yaw_cm_s: reach.1,
            max_left_yaw_rad_s: left.0,
            max_right_yaw_rad_s: right.0,
        }
    }
}

/// Candidate points per axis of the inverse search (our choice: 60 intervals).
pub const INVERSE_SAMPLES: usize = 60;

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

/// What the `calibrate` stage writes (`calibration.json`) and `rollouts` reads: the measured
/// maps, their envelopes, the chosen CPG frequency and the command grid used.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// One map per measured CPG frequency.
    pub maps: Vec<DriveMap>,
    /// The reach of each map, in the order of `maps`.
    pub envelopes: Vec<Envelope>,
    /// Chosen CPG frequency (Hz).
    pub cpg_freq: f64,
    /// Index of the chosen frequency's map in `maps`.
    pub map_index: usize,
    /// The paper's grid [v cm/s, psi rad/s].
    pub paper_grid: Vec<[f64; 2]>,
    /// The grid used on this body: the paper's, scaled.
    pub grid: Vec<[f64; 2]>,
    /// Factor from the paper's speeds to the grid's.
    pub speed_scale: f64,
    /// Factor from the paper's yaw rates to the grid's.
    pub yaw_scale: f64,
    /// Predicted (v, psi) of each grid command through the chosen map.
    pub predicted: Vec<[f64; 2]>,
    /// The action interface the maps were measured with; every later stage builds the body
    /// with it ([`Calibration::body`]).
    pub action: crate::action::ActionInterface,
}

impl Calibration {
    /// The file name inside the stage's output folder.
    pub const FILE: &'static str = "calibration.json";

    /// Picks the CPG frequency whose scaled grid is closest to the paper's (largest product of
    /// the two scale factors from [`grid_scaling`]; the first, i.e. lower, frequency on ties)
    /// and scales the paper's grid for it.
    pub fn choose(maps: Vec<DriveMap>, paper_grid: &[[f64; 2]], margin: f64, action: crate::action::ActionInterface) -> Result<Calibration> {
        if maps.is_empty() {
            bail!("calibration needs at least one measured CPG frequency");
        }
        let envelopes: Vec<Envelope> = maps.iter().map(DriveMap::envelope).collect();
        let mut best = (0usize, -1.0, 1.0, 1.0);
        for (i, e) in envelopes.iter().enumerate() {
            let (kv, kp) = grid_scaling(e, paper_grid, margin);
            if kv * kp > best.1 + 1e-9 {
                best = (i, kv * kp, kv, kp);
            }
        }
        let (mi, _, kv, kp) = best;
        let grid: Vec<[f64; 2]> = paper_grid.iter().map(|c| [c[0] * kv, c[1] * kp]).collect();
        let inverse = maps[mi].inverse();
        let predicted = grid
            .iter()
            .map(|c| {
                let (_, _, pv, pp) = inverse.invert(c[0], c[1]);
                [pv, pp]
            })
            .collect();
        Ok(Calibration {
            cpg_freq: maps[mi].cpg_freq,
            map_index: mi,
            paper_grid: paper_grid.to_vec(),
            grid,
            speed_scale: kv,
            yaw_scale: kp,
            predicted,
            maps,
            envelopes,
            action,
        })
    }

    /// NeuroMechFly built with this calibration's action interface.
    pub fn body(&self, flygym_data_dir: &std::path::Path, fly: &crate::FlyConfig, physics: &crate::Physics) -> Result<crate::NeuroMechFly> {
        crate::NeuroMechFly::build(flygym_data_dir, fly, physics)?.with_action_ranges(self.action.joint_ranges.clone())
    }

    /// The chosen map.
    pub fn map(&self) -> &DriveMap {
        &self.maps[self.map_index]
    }

    /// Reads `calibration.json` from a `calibrate` output folder.
    pub fn read(dir: &std::path::Path) -> Result<Calibration> {
        let p = dir.join(Self::FILE);
        let t = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let c: Calibration = serde_json::from_str(&t).with_context(|| format!("parsing {}", p.display()))?;
        if c.map_index >= c.maps.len() {
            bail!("{}: map_index {} but {} maps", p.display(), c.map_index, c.maps.len());
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map whose measurements are exactly linear (v = 2 m, psi = 5 delta): bilinear
    /// interpolation must reproduce it and the inverse must recover (m, delta).
    fn linear_map() -> DriveMap {
        let ms = vec![0.4, 0.8, 1.2];
        let ds = vec![0.0, 0.4, 0.8];
        let pts = points(&ms, &ds, |m, _| 2.0 * m, |_, d| 5.0 * d);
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
        assert_eq!((e.max_left_yaw_rad_s, e.max_right_yaw_rad_s), (4.0, 4.0), "a mirrored map's one side serves both");
    }

    /// Repeated walks of one grid point average to their mean, with their sample spread.
    #[test]
    fn repeated_walks_average() {
        let w = |v: f64, p: f64, ok: bool| CalibPoint { m: 0.8, delta: 0.4, drive: drive_of(0.8, 0.4), speed_cm_s: v, yaw_rate_rad_s: p, ok, repeats: 1, speed_sd_cm_s: 0.0, yaw_rate_sd_rad_s: 0.0 };
        let q = CalibPoint::mean_of(&[w(1.0, 2.0, true), w(2.0, 4.0, true), w(3.0, 9.0, true)]);
        assert!((q.speed_cm_s - 2.0).abs() < 1e-12 && (q.yaw_rate_rad_s - 5.0).abs() < 1e-12, "{q:?}");
        assert!((q.speed_sd_cm_s - 1.0).abs() < 1e-12 && (q.yaw_rate_sd_rad_s - 13f64.sqrt()).abs() < 1e-12, "{q:?}");
        assert!(q.ok && q.repeats == 3 && (q.m, q.delta) == (0.8, 0.4));
        assert!(!CalibPoint::mean_of(&[w(1.0, 2.0, true), w(2.0, 4.0, false)]).ok);
        assert_eq!(CalibPoint::mean_of(&[w(1.0, 2.0, true)]), w(1.0, 2.0, true));
    }

    /// A two-sided map of a body biased to the right (psi = 5 delta - 0.5): each side is its
    /// own measurement, the inverse cancels the bias for a straight command, and the envelope's
    /// yaw reach is the weaker side's.
    #[test]
    fn two_sided_map_keeps_the_asymmetry() {
        let ms = vec![0.4, 0.8, 1.2];
        let ds = vec![-0.8, -0.4, 0.0, 0.4, 0.8];
        let pts = points(&ms, &ds, |m, _| 2.0 * m, |_, d| 5.0 * d - 0.5);
        let map = DriveMap::new(12.0, ms, ds, pts).unwrap();
        assert!(!map.mirrored() && linear_map().mirrored());
        let (v, p) = map.predict(0.7, -0.3);
        assert!((v - 1.4).abs() < 1e-12 && (p + 2.0).abs() < 1e-12, "measured, not mirrored: {v} {p}");
        let (_, d, _, pp) = map.invert(1.6, 0.0);
        assert!((d - 0.1).abs() < 0.02 && pp.abs() < 0.1, "straight needs delta 0.1: {d} {pp}");
        let (_, d, _, pp) = map.invert(1.6, -3.0);
        assert!((d + 0.5).abs() < 0.02 && (pp + 3.0).abs() < 0.1, "{d} {pp}");
        let e = map.envelope();
        assert!((e.max_left_yaw_rad_s - 3.5).abs() < 1e-12 && (e.max_right_yaw_rad_s - 4.5).abs() < 1e-12, "{e:?}");
        assert_eq!(e.max_yaw_rate_rad_s, e.max_left_yaw_rad_s);
        // A grid that is neither: no 0, or not increasing.
        assert!(DriveMap::new(12.0, vec![0.4, 0.8], vec![0.2, 0.6], vec![map.points[0].clone(); 4]).is_err());
        assert!(DriveMap::new(12.0, vec![0.4, 0.8], vec![0.6, 0.0], vec![map.points[0].clone(); 4]).is_err());
    }

    /// Two frequencies: the faster map needs less scaling and is chosen; the grid is the
    /// paper's scaled per axis, and each command's prediction lies near it.
    #[test]
    fn choose_picks_the_frequency_nearest_the_paper_grid() {
        let slow = linear_map();
        let mut fast = linear_map();
        fast.cpg_freq = 18.0;
        for p in &mut fast.points {
            p.speed_cm_s *= 1.5;
        }
        let paper = [[2.0, 0.0], [3.0, 4.0], [3.0, 7.0]];
        let c = Calibration::choose(vec![slow.clone(), fast], &paper, 0.9, crate::action::ActionInterface::flygym(42)).unwrap();
        assert_eq!((c.map_index, c.cpg_freq), (1, 18.0));
        // 0.9 x 3.6 cm/s reaches the paper's 3 cm/s: the speed scale is capped at 1.
        assert!(c.speed_scale == 1.0 && (c.yaw_scale - 0.9 * 4.0 / 7.0).abs() < 1e-12);
        assert_eq!(c.grid.len(), 3);
        for (g, p) in c.grid.iter().zip(&paper) {
            assert!((g[0] - p[0] * c.speed_scale).abs() < 1e-12 && (g[1] - p[1] * c.yaw_scale).abs() < 1e-12);
        }
        for (g, pr) in c.grid.iter().zip(&c.predicted) {
            assert!((g[0] - pr[0]).abs() < 0.05 && (g[1] - pr[1]).abs() < 0.1, "{g:?} predicted {pr:?}");
        }
        // Equal envelopes: the first (lower) frequency wins.
        let c = Calibration::choose(vec![slow.clone(), slow], &paper, 0.9, crate::action::ActionInterface::flygym(42)).unwrap();
        assert_eq!(c.map_index, 0);
        assert!(Calibration::choose(vec![], &paper, 0.9, crate::action::ActionInterface::flygym(42)).is_err());
    }

    /// The nearest prediction in squared error over m in [0.2, 1.5] (`INVERSE_SAMPLES` + 1
    /// values) x `ds`, first minimum in (m, ds) order: what the inverse's table must give.
    fn direct_search(map: &DriveMap, ds: &[f64], v: f64, psi: f64) -> (f64, f64, f64, f64) {
        let n = INVERSE_SAMPLES;
        let mut best = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0);
        for a in 0..=n {
            let m = 0.2 + (1.5 - 0.2) * a as f64 / n as f64;
            for &d in ds {
                let (pv, pp) = map.predict(m, d);
                let e = (pv - v).powi(2) + (pp - psi).powi(2);
                if e < best.0 {
                    best = (e, m, d, pv, pp);
                }
            }
        }
        (best.1, best.2, best.3, best.4)
    }

    /// Measurement-free grid points (speed and yaw rate from the given functions of (m, delta)).
    fn points(ms: &[f64], ds: &[f64], speed: fn(f64, f64) -> f64, yaw: fn(f64, f64) -> f64) -> Vec<CalibPoint> {
        ms.iter()
            .flat_map(|&m| ds.iter().map(move |&d| CalibPoint { m, delta: d, drive: drive_of(m, d), speed_cm_s: speed(m, d), yaw_rate_rad_s: yaw(m, d), ok: true, repeats: 1, speed_sd_cm_s: 0.0, yaw_rate_sd_rad_s: 0.0 }))
            .collect()
    }

    /// Commands spread over speed and both signs of yaw rate.
    fn commands(k: usize) -> impl Iterator<Item = (f64, f64)> {
        (0..k).map(|k| (-0.5 + 3.0 * (k as f64 * 0.618).fract(), -6.0 + 12.0 * (k as f64 * 0.414).fract()))
    }

    /// The table search gives bit for bit what a direct search over predict() gives, on a
    /// non-linear map (yaw at delta = 0 not zero, as measured maps have), for both signs of psi.
    #[test]
    fn inverse_table_equals_direct_search() {
        let (ms, ds) = (vec![0.2, 0.7, 1.1, 1.5], vec![0.0, 0.3, 0.9]);
        let pts = points(&ms, &ds, |m, d| 1.7 * m - 0.6 * d * d + 0.1 * (m * 7.0).sin(), |m, d| 4.0 * d * m + 0.05);
        let map = DriveMap::new(12.0, ms, ds, pts).unwrap();
        let n = INVERSE_SAMPLES;
        let direct = |v: f64, psi: f64| {
            let ds: Vec<f64> = (0..=n).map(|b| 0.9 * b as f64 / n as f64 * psi.signum()).collect();
            direct_search(&map, &ds, v, psi)
        };
        let inv = map.inverse();
        let mut n_neg = 0;
        for (v, psi) in commands(400) {
            let (a, b) = (inv.invert(v, psi), direct(v, psi));
            assert_eq!(a, b, "v {v} psi {psi}");
            n_neg += (b.1 < 0.0) as usize;
        }
        assert!(n_neg > 50, "the test must cover negative deltas");
        assert_eq!(inv.invert(1.0, -0.0), direct(1.0, -0.0));
        assert_eq!(inv.invert(1.0, 0.0), direct(1.0, 0.0));
    }

    /// The same for a two-sided map: the table search over both signs of delta gives what a
    /// direct search over predict() gives.
    #[test]
    fn two_sided_inverse_table_equals_direct_search() {
        let (ms, ds) = (vec![0.2, 0.7, 1.5], vec![-0.9, -0.3, 0.0, 0.3, 0.9]);
        let pts = points(&ms, &ds, |m, d| 1.7 * m - 0.6 * d * d, |m, d| 4.0 * d * m - 0.3 + 0.2 * d * d);
        let map = DriveMap::new(18.0, ms, ds, pts).unwrap();
        let n = INVERSE_SAMPLES;
        let ds: Vec<f64> = (0..=2 * n).map(|b| if b < n { -0.9 * (n - b) as f64 / n as f64 } else { 0.9 * (b - n) as f64 / n as f64 }).collect();
        let inv = map.inverse();
        for (v, psi) in commands(200) {
            assert_eq!(inv.invert(v, psi), direct_search(&map, &ds, v, psi), "v {v} psi {psi}");
        }
    }
}
