//! Fig. 7 of the paper: coxa joint angles and their actuator commands over several gait cycles,
//! with phase lines at the left front coxa's troughs, for one driver (a policy or the expert).
//!
//! The commands are the normalised joint targets of the action (`a` in [-1, 1], before the
//! per-joint range maps them onto angles; `crates/sim/src/walk.rs`), so both panels show the
//! drive and the resulting movement of the same six joints.

use crate::curves::tick;
use crate::style::{colour, err, Figure};
use anyhow::{ensure, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The six legs, in the action's order (`crates/sim/src/walk.rs`: LF, LM, LH, RF, RM, RH).
pub const LEGS: [&str; 6] = ["LF", "LM", "LH", "RF", "RM", "RH"];

/// Degrees of freedom per leg in the action (Coxa first).
pub const DOFS_PER_LEG: usize = 7;

/// One driver's coxa signals over an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Coxa {
    /// Title (driver, checkpoint, condition).
    pub title: String,
    /// Time of each step (ms).
    pub t_ms: Vec<f64>,
    /// Per leg (in [`LEGS`] order), the coxa angle after each step (rad).
    pub angle: Vec<Vec<f64>>,
    /// Per leg, the coxa command of each step (normalised action).
    pub command: Vec<Vec<f64>>,
    /// Data and profile, printed under the title.
    pub note: String,
}

/// Indices of the troughs of `y`, one per gait cycle: `y` is smoothed by a centred moving mean
/// over `w` samples, split into the runs where it lies below its own mean, and each run gives
/// its minimum (a run touching either end of the series is cut off and gives none). A dip
/// that stays above the mean (a double bump within one swing) adds no line. The phase lines of
/// Fig. 7.
pub fn troughs(y: &[f64], w: usize) -> Vec<usize> {
    let s = crate::curves::smooth(y, w.max(1));
    if s.is_empty() {
        return Vec::new();
    }
    let mean = s.iter().sum::<f64>() / s.len() as f64;
    let mut out = Vec::new();
    let mut run: Option<(usize, usize)> = None; // (start, argmin)
    for (i, &v) in s.iter().enumerate() {
        match (v < mean, run) {
            (true, None) => run = Some((i, i)),
            (true, Some((a, m))) => run = Some((a, if v < s[m] { i } else { m })),
            (false, Some((a, m))) => {
                if a > 0 {
                    out.push(m);
                }
                run = None;
            }
            (false, None) => {}
        }
    }
    out
}

impl Figure for Coxa {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure!(!self.t_ms.is_empty() && self.angle.len() == LEGS.len() && self.command.len() == LEGS.len(), "{}: needs one angle and one command series per leg", self.title);
        let root = root.titled(&self.title, ("sans-serif", 18)).map_err(err)?;
        let (body, foot) = root.split_vertically(root.dim_in_pixel().1 - 18);
        foot.draw_text(&self.note, &("sans-serif", 11).into_text_style(&foot), (8, 2)).map_err(err)?;
        let panels = body.split_evenly((2, 1));
        let phase: Vec<f64> = troughs(&self.angle[0], 5).into_iter().map(|i| self.t_ms[i]).collect();
        let (t0, t1) = (self.t_ms[0], *self.t_ms.last().unwrap());
        for (area, (series, y_label)) in panels.iter().zip([(&self.angle, "coxa angle (rad)"), (&self.command, "coxa command (normalised)")]) {
            let (mut lo, mut hi) = series.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            if !(lo.is_finite() && hi > lo) {
                (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
            }
            let pad = 0.05 * (hi - lo);
            let mut c = ChartBuilder::on(area).margin(8).x_label_area_size(30).y_label_area_size(50).build_cartesian_2d(t0..t1.max(t0 + 1.0), lo - pad..hi + pad).map_err(err)?;
            c.configure_mesh()
                .x_desc("time (ms)")
                .y_desc(y_label)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(if v.abs() < 1e-9 { 0.0 } else { *v })) // a tick at 0 computed as -3e-17
                .label_style(("sans-serif", 11))
                .light_line_style(WHITE)
                .draw()
                .map_err(err)?;
            for &t in &phase {
                c.draw_series(std::iter::once(PathElement::new(vec![(t, lo - pad), (t, hi + pad)], BLACK.mix(0.35).stroke_width(1)))).map_err(err)?;
            }
            for (leg, ys) in series.iter().enumerate() {
                let col = colour(leg);
                c.draw_series(LineSeries::new(self.t_ms.iter().copied().zip(ys.iter().copied()), col.stroke_width(2)))
                    .map_err(err)?
                    .label(LEGS[leg])
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2)));
            }
            c.configure_series_labels().position(SeriesLabelPosition::UpperRight).background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 11)).draw().map_err(err)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_trough_per_cycle_at_its_minimum() {
        // Period 40 samples, minima at 30, 70, 110; the run below the mean at the end is cut off.
        let y: Vec<f64> = (0..150).map(|i| (2.0 * std::f64::consts::PI * i as f64 / 40.0).sin()).collect();
        assert_eq!(troughs(&y, 1), vec![30, 70, 110]);
        // A second dip above the mean within each cycle, and sample noise, add no lines.
        let bumpy: Vec<f64> = y.iter().enumerate().map(|(i, v)| v + 0.3 * (2.0 * std::f64::consts::PI * i as f64 / 10.0).sin().max(0.0) + if i % 2 == 0 { 0.01 } else { -0.01 }).collect();
        assert_eq!(troughs(&bumpy, 5).len(), 3);
        assert!(troughs(&[1.0; 20], 3).is_empty(), "a flat signal has no cycle");
    }
}
