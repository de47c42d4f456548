//! Preprogrammed steps (NeuroMechFly v2; flygym `examples/locomotion/steps.py`).
//!
//! One recorded step cycle per leg (`single_steps_untethered.pkl`: 7 DoF x 45 samples at 3 ms,
//! a 0.135 s step) becomes a periodic cubic spline psi_leg(theta) through the samples placed at
//! `linspace(0, 2*pi, 45)` (scipy `CubicSpline(bc_type="periodic")`: the unique C2 periodic cubic
//! interpolant). The neutral pose is psi(pi). For CPG magnitude r the joint angles are
//! `neutral + r * (psi(theta) - neutral)`. A leg is in swing while
//! `swing_start < theta mod 2*pi < swing_end`, with swing_end = 2*pi * t_stance / 0.135
//! (stance onset 0.051 / 0.048 / 0.042 s for front / middle / hind legs).

use crate::body::{LEGS, LEG_DOFS};
use crate::pickle;
use anyhow::{bail, Context, Result};
use std::f64::consts::PI;
use std::path::Path;

/// Path of the step data below flygym's `data/` folder.
pub const SINGLE_STEPS_PKL: &str = "behavior/single_steps_untethered.pkl";

/// A periodic cubic spline on [0, 2*pi) with uniform knots.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicSpline {
    y: Vec<f64>,
    m: Vec<f64>,
    h: f64,
}

impl PeriodicSpline {
    /// Through `y` at `linspace(0, 2*pi, y.len())`; `y[0]` must equal `y[last]`.
    pub fn new(y: &[f64]) -> Result<Self> {
        let n = y.len();
        if n < 4 {
            bail!("periodic spline needs at least 4 samples, got {n}");
        }
        if (y[0] - y[n - 1]).abs() > 1e-9 * (1.0 + y[0].abs()) {
            bail!("periodic spline: first and last samples differ ({} vs {})", y[0], y[n - 1]);
        }
        let k = n - 1; // intervals = unknown second derivatives
        let h = 2.0 * PI / k as f64;
        // h/6 (M[i-1] + 4 M[i] + M[i+1]) = (y[i+1] - 2 y[i] + y[i-1]) / h, cyclic.
        let mut a = vec![vec![0.0; k]; k];
        let mut rhs = vec![0.0; k];
        for i in 0..k {
            let (im, ip) = ((i + k - 1) % k, (i + 1) % k);
            a[i][im] += h / 6.0;
            a[i][i] += 4.0 * h / 6.0;
            a[i][ip] += h / 6.0;
            rhs[i] = (y[ip] - 2.0 * y[i] + y[im]) / h;
        }
        let m = solve(a, rhs);
        Ok(PeriodicSpline { y: y[..k].to_vec(), m, h })
    }

    /// Value at `x` (any real; wrapped into [0, 2*pi)).
    pub fn eval(&self, x: f64) -> f64 {
        let k = self.y.len();
        let x = x.rem_euclid(2.0 * PI);
        let i = ((x / self.h).floor() as usize).min(k - 1);
        let j = (i + 1) % k;
        let t0 = x - i as f64 * self.h;
        let t1 = self.h - t0;
        let h = self.h;
        self.m[i] * t1.powi(3) / (6.0 * h)
            + self.m[j] * t0.powi(3) / (6.0 * h)
            + (self.y[i] - self.m[i] * h * h / 6.0) * t1 / h
            + (self.y[j] - self.m[j] * h * h / 6.0) * t0 / h
    }
}

/// Gaussian elimination with partial pivoting (small dense systems only).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            if f != 0.0 {
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

/// The preprogrammed steps of the six legs.
#[derive(Debug, Clone, PartialEq)]
pub struct PreprogrammedSteps {
    /// Splines per leg ([`LEGS`] order) and DoF ([`LEG_DOFS`] order).
    psi: Vec<Vec<PeriodicSpline>>,
    /// Neutral pose per leg (psi(pi)).
    pub neutral: Vec<[f64; 7]>,
    /// Swing phase interval (start, end) per leg, radians.
    pub swing_period: [(f64, f64); 6],
    /// Duration of one recorded step (s): samples x timestep.
    pub duration: f64,
}

impl PreprogrammedSteps {
    /// Reads flygym's `single_steps_untethered.pkl`.
    pub fn load(flygym_data_dir: &Path) -> Result<Self> {
        let path = flygym_data_dir.join(SINGLE_STEPS_PKL);
        let v = pickle::read_file(&path)?;
        let ctx = || format!("{}", path.display());
        let dt = v.req("meta").and_then(|m| m.req("timestep")).and_then(|t| t.as_f64()).with_context(ctx)?;
        let mut psi = vec![];
        let mut len = 0;
        for leg in LEGS {
            let mut per = vec![];
            for dof in LEG_DOFS {
                let key = format!("joint_{leg}{dof}");
                let ys = v.req(&key).and_then(|a| a.as_f64_vec()).with_context(ctx)?;
                len = ys.len();
                per.push(PeriodicSpline::new(&ys).with_context(|| format!("{key} in {}", ctx()))?);
            }
            psi.push(per);
        }
        let duration = len as f64 * dt;
        let sst = v.req("swing_stance_time").with_context(ctx)?;
        let mut swing_period = [(0.0, 0.0); 6];
        for (i, leg) in LEGS.iter().enumerate() {
            let s0 = sst.req("swing")?.req(leg)?.as_f64()?;
            let s1 = sst.req("stance")?.req(leg)?.as_f64()?;
            swing_period[i] = (s0 / duration * 2.0 * PI, s1 / duration * 2.0 * PI);
        }
        let neutral = psi.iter().map(|per| std::array::from_fn(|d| per[d].eval(PI))).collect();
        Ok(PreprogrammedSteps { psi, neutral, swing_period, duration })
    }

    /// Joint angles of leg `leg` at phase `theta` and magnitude `r`.
    pub fn joint_angles(&self, leg: usize, theta: f64, r: f64) -> [f64; 7] {
        std::array::from_fn(|d| {
            let n = self.neutral[leg][d];
            n + r * (self.psi[leg][d].eval(theta) - n)
        })
    }

    /// The neutral pose of all legs, 42 values in [`LEGS`] x [`LEG_DOFS`] order.
    pub fn neutral_pose(&self) -> Vec<f64> {
        self.neutral.iter().flatten().copied().collect()
    }
}
