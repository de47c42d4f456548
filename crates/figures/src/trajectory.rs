//! Top-down paths of the thorax against the reference (walking, turning, gait initiation).

use crate::style::{err, series, Figure};
use anyhow::{ensure, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One path in the xy plane (mm), with its reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Path2 {
    /// The legend entry.
    pub label: String,
    /// The thorax's path (mm).
    pub xy: Vec<(f64, f64)>,
    /// The reference's path (mm).
    pub reference: Vec<(f64, f64)>,
    /// Whether the episode reached the horizon (a fall ends the path with a cross).
    pub survived: bool,
}

/// Several paths on equal axes, each panel one condition.
#[derive(Debug, Clone)]
pub struct Trajectories {
    /// The title.
    pub title: String,
    /// Panels: a title and its paths (one per model).
    pub panels: Vec<(String, Vec<Path2>)>,
}

impl Figure for Trajectories {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure!(!self.panels.is_empty(), "{}: no panel", self.title);
        let root = root.titled(&self.title, ("sans-serif", 18)).map_err(err)?;
        let cols = self.panels.len().min(3);
        let rows = self.panels.len().div_ceil(cols);
        let areas = root.split_evenly((rows, cols));
        for ((title, paths), area) in self.panels.iter().zip(areas.iter()) {
            let pts = paths.iter().flat_map(|p| p.xy.iter().chain(&p.reference)).copied();
            let (mut x0, mut x1, mut y0, mut y1) = pts.fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |(a, b, c, d), (x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)));
            if !(x0.is_finite() && y0.is_finite()) {
                (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
            }
            // Equal axes, with a margin.
            let span = (x1 - x0).max(y1 - y0).max(1.0) * 1.1;
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let mut c = ChartBuilder::on(area)
                .caption(title.as_str(), ("sans-serif", 14))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0)
                .map_err(err)?;
            c.configure_mesh().x_desc("x (mm)").y_desc("y (mm)").label_style(("sans-serif", 11)).draw().map_err(err)?;
            for (i, p) in paths.iter().enumerate() {
                let style = series(i);
                let col = style.colour;
                c.draw_series(LineSeries::new(p.reference.iter().copied(), BLACK.mix(0.4).stroke_width(1))).map_err(err)?;
                style.line(&mut c, p.xy.clone(), 2, &p.label)?;
                if let (false, Some(&end)) = (p.survived, p.xy.last()) {
                    c.draw_series(std::iter::once(Cross::new(end, 6, col.stroke_width(2)))).map_err(err)?;
                }
            }
            c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 11)).draw().map_err(err)?;
        }
        Ok(())
    }
}
