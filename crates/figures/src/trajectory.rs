//! Paths of the thorax against the reference, top-down or from the side (walking, turning, gait
//! initiation, flight).

use crate::style::{err, series, Figure};
use anyhow::{ensure, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Margin around a panel's chart, and the pixels of its x and y label areas.
const MARGIN: u32 = 8;
const X_LABELS: u32 = 30;
const Y_LABELS: u32 = 40;
/// Legend rows are about this many pixels tall (11 pt labels).
const LEGEND_ROW_PX: f64 = 16.0;

/// The data ranges of a `w` x `h` pixel panel such that one mm is as many pixels along x as
/// along y (circles stay circles), the paths centred in x and lying below a band at the top
/// kept free for a legend of `legend_rows` entries.
pub fn equal_axes(paths: &[Path2], w: u32, h: u32, legend_rows: usize) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let pts = paths.iter().flat_map(|p| p.xy.iter().chain(&p.reference)).copied();
    let (mut x0, mut x1, mut y0, mut y1) = pts.fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |(a, b, c, d), (x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)));
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // At least 1 mm of extent, and a 5% margin on every side.
    let (ex, ey) = ((x1 - x0).max(1.0) * 1.1, (y1 - y0).max(1.0) * 1.1);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let pw = (w as f64 - 2.0 * MARGIN as f64 - Y_LABELS as f64).max(10.0);
    let ph = (h as f64 - 2.0 * MARGIN as f64 - X_LABELS as f64).max(10.0);
    let legend = (12.0 + LEGEND_ROW_PX * legend_rows as f64).min(0.5 * ph);
    let mm_per_px = (ex / pw).max(ey / (ph - legend));
    let bottom = cy - ey / 2.0;
    (cx - mm_per_px * pw / 2.0..cx + mm_per_px * pw / 2.0, bottom..bottom + mm_per_px * ph)
}

/// The reference's colour: a mid grey, lighter than every series colour.
pub const REFERENCE: RGBColor = RGBColor(160, 160, 160);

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
    /// The axes' labels (e.g. `x (mm)`, `y (mm)`; a side view's second is the height).
    pub axes: (String, String),
}

impl Figure for Trajectories {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure!(!self.panels.is_empty(), "{}: no panel", self.title);
        let root = root.titled(&self.title, ("sans-serif", 18)).map_err(err)?;
        let cols = self.panels.len().min(3);
        let rows = self.panels.len().div_ceil(cols);
        let areas = root.split_evenly((rows, cols));
        for ((title, paths), area) in self.panels.iter().zip(areas.iter()) {
            let area = area.titled(title.as_str(), ("sans-serif", 14)).map_err(err)?;
            let (w, h) = area.dim_in_pixel();
            let (x_range, y_range) = equal_axes(paths, w, h, paths.len() + 1);
            let mut c = ChartBuilder::on(&area)
                .margin(MARGIN)
                .x_label_area_size(X_LABELS)
                .y_label_area_size(Y_LABELS)
                .build_cartesian_2d(x_range, y_range)
                .map_err(err)?;
            c.configure_mesh().x_desc(self.axes.0.as_str()).y_desc(self.axes.1.as_str()).label_style(("sans-serif", 11)).draw().map_err(err)?;
            // The references first, each distinct one once (models share a start, so mostly
            // one line), so that the paths lie on top and overlaid copies do not darken it.
            let mut references: Vec<&[(f64, f64)]> = Vec::new();
            for p in paths.iter().filter(|p| !p.reference.is_empty()) {
                if references.contains(&p.reference.as_slice()) {
                    continue;
                }
                let s = c.draw_series(LineSeries::new(p.reference.iter().copied(), REFERENCE.stroke_width(2))).map_err(err)?;
                if references.is_empty() {
                    s.label("reference").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], REFERENCE.stroke_width(2)));
                }
                references.push(&p.reference);
            }
            for (i, p) in paths.iter().enumerate() {
                let style = series(i);
                let col = style.colour;
                style.line(&mut c, p.xy.clone(), 2, &p.label)?;
                if let (false, Some(&end)) = (p.survived, p.xy.last()) {
                    c.draw_series(std::iter::once(Cross::new(end, 6, col.stroke_width(2)))).map_err(err)?;
                }
            }
            c.configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 11))
                .draw()
                .map_err(err)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One mm spans as many pixels along x as along y, whatever the panel's shape; the paths
    /// fit and leave the legend band at the top free.
    #[test]
    fn axes_are_equal_and_leave_room_for_the_legend() {
        let p = Path2 { label: "a".into(), xy: vec![(0.0, 0.0), (10.0, 2.0)], reference: vec![(0.0, 0.0), (10.0, -2.0)], survived: true };
        for (w, h) in [(600u32, 300u32), (300, 600), (400, 400)] {
            let (x, y) = equal_axes(std::slice::from_ref(&p), w, h, 3);
            let pw = w as f64 - 2.0 * MARGIN as f64 - Y_LABELS as f64;
            let ph = h as f64 - 2.0 * MARGIN as f64 - X_LABELS as f64;
            let (sx, sy) = ((x.end - x.start) / pw, (y.end - y.start) / ph);
            assert!((sx - sy).abs() < 1e-12 * sx, "{w}x{h}: {sx} vs {sy} mm per pixel");
            assert!(x.start <= 0.0 && x.end >= 10.0 && y.start <= -2.0, "{w}x{h}: {x:?} {y:?}");
            let legend_mm = (12.0 + LEGEND_ROW_PX * 3.0).min(0.5 * ph) * sy;
            assert!(y.end - legend_mm >= 2.0, "{w}x{h}: the paths reach into the legend band");
        }
    }
}
