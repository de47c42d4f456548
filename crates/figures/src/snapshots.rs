//! Strips of rendered snapshots (paper Figs. 4-6): one row per policy (and the expert), one
//! column per moment of the episode, each frame as the `snapshots` stage rendered it (MuJoCo
//! offscreen), the moment's time above it; a moment after the episode ended shows where the fly
//! fell instead of a frame.

use crate::style::{err, Figure};
use anyhow::{ensure, Context, Result};
use plotters::coord::Shift;
use plotters::element::BitMapElement;
use plotters::prelude::*;
use std::path::Path;

/// One cell of a strip: a frame (RGB, `width * height * 3` bytes), or the fly had fallen.
pub enum Cell {
    /// A rendered frame.
    Frame {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// RGB bytes, row-major.
        rgb: Vec<u8>,
    },
    /// The episode had ended by this moment.
    Ended,
}

/// One row: who acted and the frames at each moment.
pub struct Row {
    /// Who acted (model, seed).
    pub label: String,
    /// How long its episode ran (ms); shown when it ended before the horizon.
    pub ended_at_ms: Option<f64>,
    /// One cell per column.
    pub cells: Vec<Cell>,
}

/// The figure.
pub struct Strips {
    /// The title.
    pub title: String,
    /// Each column's time (ms).
    pub t_ms: Vec<f64>,
    /// The rows, top to bottom.
    pub rows: Vec<Row>,
    /// Data and profile, printed under the strips.
    pub note: String,
    /// Pixels per frame (every frame the same size).
    pub frame: (u32, u32),
}

/// Reads an 8-bit RGB or RGBA PNG as RGB.
pub fn read_png_rgb(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let pm = tiny_skia::Pixmap::decode_png(&bytes).map_err(|e| anyhow::anyhow!("{}: not a PNG this can read: {e}", path.display()))?;
    let rgb = pm.pixels().iter().flat_map(|p| {
        let c = p.demultiply();
        [c.red(), c.green(), c.blue()]
    });
    Ok((pm.width(), pm.height(), rgb.collect()))
}

/// Left margin for the row labels, and the heights of the title, the time labels and the note.
const LABEL_W: u32 = 170;
const TITLE_H: u32 = 34;
const TIME_H: u32 = 20;
const NOTE_H: u32 = 22;
const GAP: u32 = 6;

impl Strips {
    /// The figure's size for its frames.
    pub fn size(&self) -> (u32, u32) {
        let (fw, fh) = self.frame;
        let n = self.t_ms.len() as u32;
        (LABEL_W + n * (fw + GAP) + GAP, TITLE_H + self.rows.len() as u32 * (TIME_H + fh + GAP) + NOTE_H)
    }
}

impl Figure for Strips {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        ensure!(!self.rows.is_empty() && !self.t_ms.is_empty(), "{}: nothing to draw", self.title);
        let (fw, fh) = self.frame;
        root.draw_text(&self.title, &("sans-serif", 18).into_text_style(root), (8, 8)).map_err(err)?;
        let text = ("sans-serif", 13).into_text_style(root);
        let grey = ("sans-serif", 13).into_text_style(root).color(&RGBColor(120, 120, 120));
        for (r, row) in self.rows.iter().enumerate() {
            let y0 = (TITLE_H + r as u32 * (TIME_H + fh + GAP)) as i32;
            root.draw_text(&row.label, &text, (8, y0 + TIME_H as i32 + fh as i32 / 2 - 16)).map_err(err)?;
            if let Some(t) = row.ended_at_ms {
                root.draw_text(&format!("fell at {t:.0} ms"), &grey, (8, y0 + TIME_H as i32 + fh as i32 / 2 + 2)).map_err(err)?;
            }
            ensure!(row.cells.len() == self.t_ms.len(), "{}: row {} has {} cells for {} moments", self.title, row.label, row.cells.len(), self.t_ms.len());
            for (k, cell) in row.cells.iter().enumerate() {
                let x0 = (LABEL_W + k as u32 * (fw + GAP)) as i32;
                root.draw_text(&format!("{:.0} ms", self.t_ms[k]), &text, (x0, y0 + 2)).map_err(err)?;
                let top = y0 + TIME_H as i32;
                match cell {
                    Cell::Frame { width, height, rgb } => {
                        ensure!((*width, *height) == self.frame, "{}: a {width} x {height} frame in a strip of {fw} x {fh}", self.title);
                        let img = BitMapElement::with_owned_buffer((x0, top), (*width, *height), rgb.clone()).context("frame buffer size")?;
                        root.draw(&img).map_err(err)?;
                    }
                    Cell::Ended => {
                        root.draw(&Rectangle::new([(x0, top), (x0 + fw as i32, top + fh as i32)], RGBColor(235, 235, 235).filled())).map_err(err)?;
                        root.draw_text("ended", &grey, (x0 + fw as i32 / 2 - 20, top + fh as i32 / 2 - 7)).map_err(err)?;
                    }
                }
            }
        }
        let (_, h) = root.dim_in_pixel();
        root.draw_text(&self.note, &("sans-serif", 11).into_text_style(root), (8, h as i32 - NOTE_H as i32 + 5)).map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of two moments, one frame and one after a fall: drawn twice, the same PNG and SVG
    /// bytes, and the frame's colour is in the PNG.
    #[test]
    fn strip_draws_frames_and_falls_repeatably() {
        let rgb: Vec<u8> = (0..40 * 30).flat_map(|_| [200u8, 30, 30]).collect();
        let strips = Strips {
            title: "test strip".into(),
            t_ms: vec![2.0, 100.0],
            rows: vec![Row { label: "FlyGM".into(), ended_at_ms: Some(50.0), cells: vec![Cell::Frame { width: 40, height: 30, rgb }, Cell::Ended] }],
            note: "note".into(),
            frame: (40, 30),
        };
        let dir = tempfile::tempdir().unwrap();
        let size = strips.size();
        crate::style::save(&strips, dir.path(), "a", size).unwrap();
        crate::style::save(&strips, dir.path(), "b", size).unwrap();
        for ext in ["png", "svg"] {
            assert_eq!(std::fs::read(dir.path().join(format!("a.{ext}"))).unwrap(), std::fs::read(dir.path().join(format!("b.{ext}"))).unwrap());
        }
        let (w, h, px) = read_png_rgb(&dir.path().join("a.png")).unwrap();
        assert_eq!((w, h), size);
        assert!(px.chunks_exact(3).filter(|p| *p == [200, 30, 30]).count() >= 40 * 30 - 10, "the frame is drawn");
        let svg = std::fs::read_to_string(dir.path().join("a.svg")).unwrap();
        assert!(svg.contains("fell at 50 ms") && svg.contains("100 ms") && svg.contains("<image"), "labels and the embedded frame");
        // A frame of the wrong size is an error naming the figure.
        let bad = Strips { frame: (41, 30), ..strips };
        assert!(crate::style::save(&bad, dir.path(), "c", (400, 200)).unwrap_err().to_string().contains("test strip"));
    }
}
