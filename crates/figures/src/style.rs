//! What every figure shares: the font (DejaVu Sans, kept in the repository and registered with
//! plotters' ab_glyph text path, so no system font is ever looked up), the palette and sizes, and
//! writing one drawing as both PNG and SVG.

use anyhow::{anyhow, Result};
use plotters::coord::{CoordTranslate, Shift};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The font file (DejaVu Sans 2.37, Bitstream Vera licence: `fonts/DejaVuSans-LICENSE.txt`).
pub const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers [`FONT`] as plotters' `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            panic!("the repository's font file does not parse");
        }
    });
}

/// The Okabe-Ito palette: eight colour-blind-safe colours.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

/// Colour-blind-safe palette (Okabe and Ito), by series index; it repeats after eight, so a
/// figure with more series draws lines with [`series`], whose dash pattern tells the repeats apart.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// How series `i` of a line figure is drawn: its colour, and a dash pattern (dash, gap in pixels)
/// from the ninth series on: solid for 0-7, dashed for 8-15, dotted for 16-23, so up to 24 series
/// (the paper profile's 15 models, say) stay distinct in colour or pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Series {
    /// The line's colour.
    pub colour: RGBColor,
    /// Dash and gap (pixels); `None`: solid.
    pub dash: Option<(u32, u32)>,
}

/// The style of series `i` (see [`Series`]).
pub fn series(i: usize) -> Series {
    const DASHES: [Option<(u32, u32)>; 3] = [None, Some((9, 5)), Some((2, 4))];
    Series { colour: colour(i), dash: DASHES[(i / PALETTE.len()) % DASHES.len()] }
}

impl Series {
    /// Draws `points` as one line of this style, `width` pixels wide, with a legend entry
    /// `label` (none when empty) of the same style.
    pub fn line<'a, DB, CT>(self, chart: &mut ChartContext<'a, DB, CT>, points: Vec<(f64, f64)>, width: u32, label: &str) -> Result<()>
    where
        DB: DrawingBackend + 'a,
        CT: CoordTranslate<From = (f64, f64)>,
    {
        let style = self.colour.stroke_width(width);
        match self.dash {
            None => {
                let anno = chart.draw_series(LineSeries::new(points, style)).map_err(err)?;
                if !label.is_empty() {
                    anno.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                }
            }
            Some((dash, gap)) => {
                let anno = chart.draw_series(DashedLineSeries::new(points, dash, gap, style)).map_err(err)?;
                if !label.is_empty() {
                    anno.label(label).legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], dash, gap, style));
                }
            }
        }
        Ok(())
    }
}

/// Figure size in pixels.
pub const SIZE: (u32, u32) = (900, 600);

/// A figure: one drawing, whichever the backend.
pub trait Figure {
    /// Draws onto `root` (already white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Writes `fig` as `{stem}.png` and `{stem}.svg` in `dir`, `size` pixels.
pub fn save(fig: &impl Figure, dir: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
    register_font();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(())
}

/// Converts a plotters drawing error.
pub fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curves::{Chart, Curve};

    fn chart() -> Chart {
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let runs: Vec<(Vec<f64>, Vec<f64>)> = (0..3).map(|s| (x.clone(), x.iter().map(|v| 100.0 / (1.0 + v) + s as f64).collect())).collect();
        Chart { title: "loss".into(), x_label: "update".into(), y_label: "loss".into(), log_y: true, curves: vec![Curve::over_runs("FlyGM", &runs).unwrap()], note: "test".into() }
    }

    /// The same figure twice gives the same bytes, as PNG and as SVG; the labels are there and
    /// the PNG is not blank.
    #[test]
    fn a_figure_has_the_same_bytes_twice() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        save(&chart(), a.path(), "f", (400, 300)).unwrap();
        save(&chart(), b.path(), "f", (400, 300)).unwrap();
        for ext in ["png", "svg"] {
            let (x, y) = (std::fs::read(a.path().join(format!("f.{ext}"))).unwrap(), std::fs::read(b.path().join(format!("f.{ext}"))).unwrap());
            assert!(x.len() > 1000, "{ext}: {} bytes", x.len());
            assert_eq!(blake3::hash(&x), blake3::hash(&y), "{ext} differs between two runs");
        }
        let svg = std::fs::read_to_string(a.path().join("f.svg")).unwrap();
        assert!(svg.contains("FlyGM") && svg.contains("update"), "labels missing from the SVG");
        // A blank 400 x 300 PNG compresses to a few hundred bytes; lines, band and text do not.
        let png = std::fs::read(a.path().join("f.png")).unwrap();
        assert!(png.len() > 4000, "the PNG looks blank ({} bytes)", png.len());
    }

    /// The paper profile draws 15 models in one chart: no two of the first 24 series share both
    /// colour and dash pattern, and a chart with dashed series draws (each dashed line is many
    /// short segments in the SVG, so it holds more paths than the same chart in solid lines).
    #[test]
    fn series_past_the_palette_stay_distinct() {
        let styles: Vec<Series> = (0..24).map(series).collect();
        for (i, a) in styles.iter().enumerate() {
            for b in &styles[i + 1..] {
                assert_ne!(a, b, "two series look alike");
            }
        }
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let curve = |k: usize| Curve::over_runs(&format!("model {k}"), &[(x.clone(), x.iter().map(|v| v + k as f64).collect())]).unwrap();
        let paths = |n: usize| {
            let d = tempfile::tempdir().unwrap();
            let c = Chart { title: "many".into(), x_label: "update".into(), y_label: "return".into(), log_y: false, curves: (0..n).map(curve).collect(), note: String::new() };
            save(&c, d.path(), "f", (400, 300)).unwrap();
            std::fs::read_to_string(d.path().join("f.svg")).unwrap().matches("<polyline").count()
        };
        let (solid, dashed) = (paths(8), paths(9));
        assert!(dashed > solid + 5, "the ninth series is not dashed ({solid} -> {dashed} lines)");
    }
}
