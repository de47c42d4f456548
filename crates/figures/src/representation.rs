//! Figs. 6c and 7 of the paper: the reduced representation intensity of the sampled neurons
//! over an episode (`flypipe_repr::analyse`: PCA over channels, 5th-95th percentile clip,
//! min-max, stratified by super_class, Fiedler order within each class), one row per neuron and
//! one column per control step, classes labelled at the left. The heatmap is one raster
//! (plotters' bitmap element; in the SVG an embedded PNG), not a rectangle per cell.

use crate::style::{err, Figure};
use anyhow::{bail, ensure, Context, Result};
use flypipe_repr::Analysis;
use plotters::coord::Shift;
use plotters::element::BitMapElement;
use plotters::prelude::*;
use std::path::Path;

/// Reads a `neuron_states.safetensors` (one F16 or F32 tensor `states` `[T, N, C]`) as f32 and
/// its shape.
pub fn read_states(path: &Path) -> Result<(Vec<f32>, [usize; 3])> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| anyhow::anyhow!("{}: not safetensors: {e:?}", path.display()))?;
    let t = st.tensor("states").map_err(|e| anyhow::anyhow!("{}: tensor `states`: {e:?}", path.display()))?;
    let shape = t.shape();
    ensure!(shape.len() == 3, "{}: tensor `states` has shape {shape:?}, expected [T, N, C]", path.display());
    let values: Vec<f32> = match t.dtype() {
        safetensors::Dtype::F16 => t.data().chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
        safetensors::Dtype::F32 => t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
        d => bail!("{}: tensor `states` is {d:?}, expected F16 or F32", path.display()),
    };
    Ok((values, [shape[0], shape[1], shape[2]]))
}

/// Viridis, by five stops linearly interpolated: 0 dark purple, 1 yellow.
pub fn viridis(v: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let x = if v.is_finite() { v.clamp(0.0, 1.0) * 4.0 } else { 0.0 };
    let i = (x.floor() as usize).min(3);
    let f = x - i as f32;
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    }
    out
}

/// The heatmap of one analysis.
pub struct Representation {
    /// Title (model, episode).
    pub title: String,
    /// The analysis of the recorded states.
    pub analysis: Analysis,
    /// Control step (ms).
    pub dt_ms: f64,
    /// Data and profile, printed under the title.
    pub note: String,
}

impl Figure for Representation {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let a = &self.analysis;
        let rows = a.neurons.len();
        ensure!(rows > 0 && a.t > 0, "{}: nothing to draw", self.title);
        let root = root.titled(&self.title, ("sans-serif", 18)).map_err(err)?;
        let (body, foot) = root.split_vertically(root.dim_in_pixel().1 - 18);
        foot.draw_text(&self.note, &("sans-serif", 11).into_text_style(&foot), (8, 2)).map_err(err)?;
        let t_end = a.t as f64 * self.dt_ms;
        let mut c = ChartBuilder::on(&body).margin(10).x_label_area_size(32).y_label_area_size(140).build_cartesian_2d(0.0..t_end, 0.0..rows as f64).map_err(err)?;
        c.configure_mesh()
            .disable_mesh()
            .x_desc("time (ms)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_labels(0)
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(err)?;
        // Class names at their blocks' middles (row 0 at the top), in the label area.
        let (_, ys) = c.plotting_area().get_pixel_range();
        let (bx, by) = body.get_base_pixel();
        let style = ("sans-serif", 11).into_text_style(&body).pos(plotters::style::text_anchor::Pos::new(plotters::style::text_anchor::HPos::Right, plotters::style::text_anchor::VPos::Center));
        let x_right = c.plotting_area().get_pixel_range().0.start - bx - 6;
        // A label closer than a text line to the previous one is left out (its block is too thin
        // to read anyway; the note and report.json name every class).
        let mut last = f64::NEG_INFINITY;
        for s in &a.classes {
            let mid = ys.start as f64 + (s.start as f64 + 0.5 * s.len as f64) / rows as f64 * (ys.end - ys.start) as f64;
            if mid - last < 13.0 {
                continue;
            }
            last = mid;
            body.draw_text(&format!("{} ({}/{})", s.name, s.len, s.total), &style, (x_right, mid.round() as i32 - by)).map_err(err)?;
        }
        let (w, h) = c.plotting_area().dim_in_pixel();
        let mut buf = vec![0u8; (w * h * 3) as usize];
        for py in 0..h as usize {
            let row = (py * rows / h as usize).min(rows - 1);
            let neuron = a.neurons[row];
            for px in 0..w as usize {
                let t = (px * a.t / w as usize).min(a.t - 1);
                let rgb = viridis(a.intensity[t * a.n + neuron]);
                buf[(py * w as usize + px) * 3..][..3].copy_from_slice(&rgb);
            }
        }
        let img = BitMapElement::with_owned_buffer((0.0, rows as f64), (w, h), buf).context("heatmap buffer size")?;
        c.draw_series(std::iter::once(img)).map_err(err)?;
        for s in &a.classes[1..] {
            let y = rows as f64 - s.start as f64;
            c.draw_series(std::iter::once(PathElement::new(vec![(0.0, y), (t_end, y)], WHITE.stroke_width(1)))).map_err(err)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn viridis_ends_and_clamps() {
        assert_eq!(super::viridis(0.0), [68, 1, 84]);
        assert_eq!(super::viridis(1.0), [253, 231, 37]);
        assert_eq!(super::viridis(7.0), super::viridis(1.0));
        assert_eq!(super::viridis(f32::NAN), super::viridis(0.0));
    }
}
