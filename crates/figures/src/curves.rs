//! Line charts with a shaded band (mean ± std over seeds): the IL curves of Fig. 3 and the PPO
//! curves beside them.

use crate::style::{err, series, Figure};
use anyhow::{ensure, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One series: a label, x, the mean and the band half-width (0 with one seed).
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The legend entry.
    pub label: String,
    /// The x values.
    pub x: Vec<f64>,
    /// The mean at each x.
    pub mean: Vec<f64>,
    /// The band's half-width at each x.
    pub std: Vec<f64>,
}

impl Curve {
    /// Mean and population std across `runs` (each a `(x, y)` series), on the x of the shortest.
    pub fn over_runs(label: &str, runs: &[(Vec<f64>, Vec<f64>)]) -> Option<Curve> {
        let n = runs.iter().map(|r| r.0.len().min(r.1.len())).min()?;
        if n == 0 {
            return None;
        }
        let x = runs[0].0[..n].to_vec();
        let k = runs.len() as f64;
        let mean: Vec<f64> = (0..n).map(|i| runs.iter().map(|r| r.1[i]).sum::<f64>() / k).collect();
        let std = (0..n).map(|i| (runs.iter().map(|r| (r.1[i] - mean[i]).powi(2)).sum::<f64>() / k).sqrt()).collect();
        Some(Curve { label: label.to_string(), x, mean, std })
    }
}

/// Moving average over `w` points (centred; shorter at the ends), for per-update losses.
pub fn smooth(y: &[f64], w: usize) -> Vec<f64> {
    let h = w / 2;
    (0..y.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(y.len()));
            y[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// A tick label: no decimals from 100 on, fewer as numbers grow, scientific below 0.01.
pub fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".to_string()
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.0e}")
    }
}

/// A chart of several curves.
#[derive(Debug, Clone)]
pub struct Chart {
    /// The title.
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// Logarithmic y axis (values <= 0 are left out).
    pub log_y: bool,
    /// The series drawn.
    pub curves: Vec<Curve>,
    /// A note under the title (data source, profile).
    pub note: String,
}

impl Chart {
    fn x_range(&self) -> (f64, f64) {
        let xs = self.curves.iter().flat_map(|c| c.x.iter().copied());
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) }
    }

    fn y_range(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for c in &self.curves {
            for (m, s) in c.mean.iter().zip(&c.std) {
                let (a, b) = (m - s, m + s);
                if self.log_y {
                    if *m > 0.0 {
                        lo = lo.min(if a > 0.0 { a } else { *m });
                        hi = hi.max(b);
                    }
                } else if m.is_finite() {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
            return if self.log_y { (0.1, 10.0) } else { (0.0, 1.0) };
        }
        if self.log_y { (lo / 1.2, hi * 1.2) } else { (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)) }
    }
}

fn draw_on<DB: DrawingBackend, Y>(chart: &Chart, root: &DrawingArea<DB, Shift>, y: Y) -> Result<()>
where
    Y: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
    Y::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let (x0, x1) = chart.x_range();
    let title = if chart.note.is_empty() { chart.title.clone() } else { format!("{} ({})", chart.title, chart.note) };
    let mut c = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y)
        .map_err(err)?;
    let num = |v: &f64| tick(*v);
    c.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .x_label_formatter(&num)
        .y_label_formatter(&num)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let ok = |v: f64| v.is_finite() && (!chart.log_y || v > 0.0);
    for (i, cv) in chart.curves.iter().enumerate() {
        let style = series(i);
        let col = style.colour;
        let floor = chart.y_range().0;
        let band: Vec<(f64, f64)> = cv
            .x
            .iter()
            .zip(cv.mean.iter().zip(&cv.std))
            .filter(|(_, (m, _))| ok(**m))
            .map(|(&x, (m, s))| (x, if chart.log_y { (m + s).max(floor) } else { m + s }))
            .chain(cv.x.iter().zip(cv.mean.iter().zip(&cv.std)).rev().filter(|(_, (m, _))| ok(**m)).map(|(&x, (m, s))| (x, if chart.log_y { (m - s).max(floor) } else { m - s })))
            .collect();
        if cv.std.iter().any(|s| *s > 0.0) {
            c.draw_series(std::iter::once(Polygon::new(band, col.mix(0.2)))).map_err(err)?;
        }
        let line: Vec<(f64, f64)> = cv.x.iter().copied().zip(cv.mean.iter().copied()).filter(|(_, m)| ok(*m)).collect();
        style.line(&mut c, line, 2, &cv.label)?;
    }
    c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 14)).position(SeriesLabelPosition::UpperRight).draw().map_err(err)?;
    Ok(())
}

impl Figure for Chart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure!(!self.curves.is_empty(), "{}: no curve to draw", self.title);
        let (y0, y1) = self.y_range();
        if self.log_y { draw_on(self, root, (y0..y1).log_scale()) } else { draw_on(self, root, y0..y1) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_band_over_runs() {
        let c = Curve::over_runs("a", &[(vec![0.0, 1.0, 2.0], vec![1.0, 2.0, 3.0]), (vec![0.0, 1.0], vec![3.0, 4.0])]).unwrap();
        assert_eq!(c.x, [0.0, 1.0]);
        assert_eq!(c.mean, [2.0, 3.0]);
        assert_eq!(c.std, [1.0, 1.0]);
        assert_eq!(smooth(&[0.0, 3.0, 6.0], 3), [1.5, 3.0, 4.5]);
        assert_eq!([tick(10000.0), tick(12.5), tick(0.25), tick(0.001), tick(0.0)], ["10000", "12.5", "0.25", "1e-3", "0"]);
    }
}
