//! Figure 2 of the paper: (a) the aggregated synapse graph, (b) the force-directed layout.
//!
//! Data: [`load_neurons`] and [`load_synapses`] read a connectome folder's `nodes.parquet` and
//! `edges.parquet`, [`load_positions`] the layout stage's `layout.parquet`; the figures take the
//! plain data.
//!
//! **(a)** [`aggregate`] groups neurons by (flow, super_class, compartment), the compartment
//! coming from `side`: `left` and `right` are the hemibrains, any other value (`center`, empty)
//! the centre. A group so has one flow even where a super_class mixes flows, and
//! `superclass_matrix.parquet` is not used (it has no sides). [`SynapseGraph`] draws the groups
//! on a grid: columns left hemibrain, centre, right hemibrain (the same super_class at the same
//! height in each, so the hemispheres mirror); rows afferent, intrinsic, efferent (then
//! unlabelled) on pale bands of the flow colour, within a flow by neurons over all compartments,
//! most first. Node area is proportional to the group's neurons (a radius of at least 3 px at
//! the reference text size, so the smallest groups stay visible; each node is labelled with its
//! count). Group pairs are quadratic curves bending to the left of their direction (so `a -> b`
//! and `b -> a` do not overlap), with an arrowhead at the postsynaptic group; width (0.6 to 8 px
//! at the reference text size of 16 px), greyness (from 185 to 20) and opacity (0.55 to 0.95)
//! grow linearly with `ln(synapses)` from the weakest to the strongest pair drawn, weakest drawn
//! first. A pair is drawn if it
//! carries at least [`SynapseGraph::min_share`] of its presynaptic group's output or of its
//! postsynaptic group's input (so small groups such as the efferent ones keep their main
//! connections); self-loops (synapses inside one group) are not drawn, and count in neither
//! total. The pairs not drawn stay in [`GroupGraph::edges`].
//!
//! **(b)** [`ForceLayout`] draws the kept connections (the paper keeps those with more than
//! [`LAYOUT_MIN_SYNAPSES`]) as thin anti-aliased low-opacity lines coloured by the presynaptic
//! neuron's flow (a line rasteriser of its own, for speed at 10^6 lines), and the neurons as dots
//! coloured by flow, or shaded by an intensity in `[0, 1]` ([`shade`], the paper's Fig. 6a), on a
//! square canvas with a legend.
//!
//! Colours: afferent blue, intrinsic green, efferent orange (the paper's), from the crate's
//! Okabe-Ito palette ([`crate::style::colour`]); unlabelled grey.
//!
//! Rendering: not the plotters [`Figure`](crate::style::Figure) path, whose bitmap backend does
//! not anti-alias wide lines, but a small renderer of its own: shapes with tiny-skia
//! (anti-aliased, with alpha), text with plotters' ab_glyph path and the repository's font
//! ([`crate::style::register_font`]). The PNG goes through plotters' bitmap encoder as the other
//! figures do; the SVG is written by hand: shapes as vectors, text as `<text>`, and the raster of
//! (b) embedded as one base64 PNG `<image>` with the legend as vectors on top (10^5-10^6 edges
//! as SVG paths would be hundreds of megabytes). SVG text asks for DejaVu Sans at the em size
//! that matches the PNG's glyphs. Neither file carries a timestamp: the same input gives the
//! same bytes.

use crate::style::{colour, err, register_font};
use anyhow::{bail, ensure, Context, Result};
use arrow_array::{Array, Float32Array, Float64Array, Int16Array, Int32Array, Int64Array, Int8Array, LargeStringArray, RecordBatch, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// The paper's threshold for Fig. 2b: connections with more than this many synapses are kept.
pub const LAYOUT_MIN_SYNAPSES: u32 = 25;

pub use flypipe_connectome::tables::Flow;

/// The figures' colour of a flow class (Figs. 2a and 2b and their legends).
pub trait FlowColour {
    /// Afferent blue, intrinsic green, efferent orange, unlabelled grey.
    fn rgb(self) -> [u8; 3];
}

impl FlowColour for Flow {
    fn rgb(self) -> [u8; 3] {
        let c = match self {
            Flow::Afferent => colour(0),
            Flow::Intrinsic => colour(2),
            Flow::Efferent => colour(4),
            Flow::Unlabelled => RGBColor(128, 128, 128),
        };
        [c.0, c.1, c.2]
    }
}

/// The compartment of Fig. 2a a neuron's `side` puts it in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Compartment {
    /// `side` = `left`.
    Left,
    /// Any other `side` (`center`, empty).
    Centre,
    /// `side` = `right`.
    Right,
}

impl Compartment {
    /// All values, left to right.
    pub const ALL: [Compartment; 3] = [Compartment::Left, Compartment::Centre, Compartment::Right];

    /// `left` and `right` (any case) are the hemibrains; every other value is the centre.
    pub fn from_side(side: &str) -> Compartment {
        match side.trim().to_ascii_lowercase().as_str() {
            "left" => Compartment::Left,
            "right" => Compartment::Right,
            _ => Compartment::Centre,
        }
    }

    /// The column header of Fig. 2a.
    pub fn label(self) -> &'static str {
        match self {
            Compartment::Left => "left hemibrain",
            Compartment::Centre => "centre",
            Compartment::Right => "right hemibrain",
        }
    }
}

/// Per-neuron labels, by node index (from `nodes.parquet`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Neurons {
    /// Flow class.
    pub flow: Vec<Flow>,
    /// FlyWire super_class.
    pub super_class: Vec<String>,
    /// FlyWire side (`left`, `right`, `center`; may be empty).
    pub side: Vec<String>,
}

impl Neurons {
    /// The number of neurons.
    pub fn len(&self) -> usize {
        self.flow.len()
    }

    /// Whether there is no neuron.
    pub fn is_empty(&self) -> bool {
        self.flow.is_empty()
    }
}

/// Connections between neurons (from `edges.parquet`): `pre[k] -> post[k]` with `synapses[k]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Synapses {
    /// Presynaptic node index.
    pub pre: Vec<u32>,
    /// Postsynaptic node index.
    pub post: Vec<u32>,
    /// Synapses of the connection (`syn_total`).
    pub synapses: Vec<u32>,
}

impl Synapses {
    /// The connections with more than `min` synapses, as `[pre, post]` (Fig. 2b keeps those
    /// above [`LAYOUT_MIN_SYNAPSES`]).
    pub fn above(&self, min: u32) -> Vec<[u32; 2]> {
        (0..self.pre.len()).filter(|&k| self.synapses[k] > min).map(|k| [self.pre[k], self.post[k]]).collect()
    }
}

/// A Parquet file's record batches, with the file's name for errors.
struct Table {
    path: PathBuf,
    columns: Vec<String>,
    batches: Vec<RecordBatch>,
}

impl Table {
    fn read(path: &Path) -> Result<Table> {
        let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(f).with_context(|| format!("{}: not Parquet", path.display()))?;
        let columns = builder.schema().fields().iter().map(|f| f.name().clone()).collect();
        let reader = builder.build().with_context(|| format!("reading {}", path.display()))?;
        let batches = reader.collect::<std::result::Result<Vec<_>, _>>().with_context(|| format!("reading {}", path.display()))?;
        Ok(Table { path: path.to_path_buf(), columns, batches })
    }

    fn arrays(&self, name: &str) -> Result<Vec<&dyn Array>> {
        ensure!(self.columns.iter().any(|c| c == name), "{}: no column `{name}` (columns: {})", self.path.display(), self.columns.join(", "));
        Ok(self.batches.iter().map(|b| b.column_by_name(name).map(|a| a.as_ref())).collect::<Option<Vec<_>>>().unwrap_or_default())
    }

    /// An integer column (any width, no nulls) as `i64`.
    fn ints(&self, name: &str) -> Result<Vec<i64>> {
        let mut out = Vec::new();
        for a in self.arrays(name)? {
            ensure!(a.null_count() == 0, "{}: column `{name}` has nulls", self.path.display());
            let any = a.as_any();
            if let Some(a) = any.downcast_ref::<Int32Array>() {
                out.extend(a.values().iter().map(|&v| v as i64));
            } else if let Some(a) = any.downcast_ref::<Int64Array>() {
                out.extend(a.values().iter().copied());
            } else if let Some(a) = any.downcast_ref::<Int16Array>() {
                out.extend(a.values().iter().map(|&v| v as i64));
            } else if let Some(a) = any.downcast_ref::<Int8Array>() {
                out.extend(a.values().iter().map(|&v| v as i64));
            } else {
                bail!("{}: column `{name}` is {}, not an integer", self.path.display(), a.data_type());
            }
        }
        Ok(out)
    }

    /// A non-negative integer column as `u32`.
    fn u32s(&self, name: &str) -> Result<Vec<u32>> {
        self.ints(name)?
            .into_iter()
            .enumerate()
            .map(|(r, v)| u32::try_from(v).map_err(|_| anyhow::anyhow!("{}: column `{name}`, row {r}: {v} is not in 0..2^32", self.path.display())))
            .collect()
    }

    /// A float column (32 or 64 bit, no nulls) as `f64`.
    fn floats(&self, name: &str) -> Result<Vec<f64>> {
        let mut out = Vec::new();
        for a in self.arrays(name)? {
            ensure!(a.null_count() == 0, "{}: column `{name}` has nulls", self.path.display());
            let any = a.as_any();
            if let Some(a) = any.downcast_ref::<Float32Array>() {
                out.extend(a.values().iter().map(|&v| v as f64));
            } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                out.extend(a.values().iter().copied());
            } else {
                bail!("{}: column `{name}` is {}, not a float", self.path.display(), a.data_type());
            }
        }
        Ok(out)
    }

    /// A string column; a null reads as the empty string.
    fn strings(&self, name: &str) -> Result<Vec<String>> {
        let mut out = Vec::new();
        for a in self.arrays(name)? {
            let any = a.as_any();
            if let Some(a) = any.downcast_ref::<StringArray>() {
                out.extend(a.iter().map(|s| s.unwrap_or("").to_string()));
            } else if let Some(a) = any.downcast_ref::<LargeStringArray>() {
                out.extend(a.iter().map(|s| s.unwrap_or("").to_string()));
            } else {
                bail!("{}: column `{name}` is {}, not a string", self.path.display(), a.data_type());
            }
        }
        Ok(out)
    }

    /// `row[i]`: the row whose `index` is `i`; `index` must hold each of `0..rows` once.
    fn rows_by_index(&self) -> Result<Vec<usize>> {
        let idx = self.ints("index")?;
        let n = idx.len();
        let mut row = vec![usize::MAX; n];
        for (r, &i) in idx.iter().enumerate() {
            ensure!(
                i >= 0 && (i as usize) < n && row[i as usize] == usize::MAX,
                "{}: column `index`, row {r}: {i} is a repeat or not in 0..{n}",
                self.path.display()
            );
            row[i as usize] = r;
        }
        Ok(row)
    }
}

/// Reads `dir/nodes.parquet` (`index`, `flow`, `super_class`, `side`), in `index` order.
pub fn load_neurons(dir: &Path) -> Result<Neurons> {
    let t = Table::read(&dir.join("nodes.parquet"))?;
    let rows = t.rows_by_index()?;
    let (flow, super_class, side) = (t.strings("flow")?, t.strings("super_class")?, t.strings("side")?);
    let mut n = Neurons::default();
    for &r in &rows {
        let f = Flow::from_label(&flow[r]).with_context(|| format!("{}: column `flow`, row {r}: unknown value {:?}", t.path.display(), flow[r]))?;
        n.flow.push(f);
        n.super_class.push(super_class[r].clone());
        n.side.push(side[r].clone());
    }
    Ok(n)
}

/// Reads `dir/edges.parquet` (`pre`, `post`, `syn_total`).
pub fn load_synapses(dir: &Path) -> Result<Synapses> {
    let t = Table::read(&dir.join("edges.parquet"))?;
    Ok(Synapses { pre: t.u32s("pre")?, post: t.u32s("post")?, synapses: t.u32s("syn_total")? })
}

/// Reads a layout table (`index`, `x`, `y`), positions in `index` order.
pub fn load_positions(path: &Path) -> Result<Vec<[f32; 2]>> {
    let t = Table::read(path)?;
    let rows = t.rows_by_index()?;
    let (x, y) = (t.floats("x")?, t.floats("y")?);
    Ok(rows.iter().map(|&r| [x[r] as f32, y[r] as f32]).collect())
}

/// One node of Fig. 2a: the neurons of one flow, super_class and compartment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group {
    /// The neurons' flow.
    pub flow: Flow,
    /// The neurons' super_class.
    pub super_class: String,
    /// The neurons' compartment.
    pub compartment: Compartment,
    /// How many neurons.
    pub neurons: u64,
}

/// Connections from group `pre` to group `post`, summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GroupEdge {
    /// Presynaptic group (index into [`GroupGraph::groups`]).
    pub pre: usize,
    /// Postsynaptic group.
    pub post: usize,
    /// Synapses summed over the connections.
    pub synapses: u64,
    /// Neuron-to-neuron connections.
    pub connections: u64,
}

/// The aggregated synapse graph.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroupGraph {
    /// Groups, sorted by (flow, super_class, compartment).
    pub groups: Vec<Group>,
    /// Group pairs with at least one connection, self-loops included, sorted by (pre, post).
    pub edges: Vec<GroupEdge>,
}

/// Groups neurons by (flow, super_class, compartment) and sums connections between groups.
pub fn aggregate(neurons: &Neurons, synapses: &Synapses) -> Result<GroupGraph> {
    let n = neurons.len();
    ensure!(neurons.super_class.len() == n && neurons.side.len() == n, "neurons: {} flows, {} super_classes, {} sides", n, neurons.super_class.len(), neurons.side.len());
    let m = synapses.pre.len();
    ensure!(synapses.post.len() == m && synapses.synapses.len() == m, "synapses: {} pre, {} post, {} counts", m, synapses.post.len(), synapses.synapses.len());
    let key = |i: usize| (neurons.flow[i], neurons.super_class[i].as_str(), Compartment::from_side(&neurons.side[i]));
    let mut sizes: BTreeMap<(Flow, &str, Compartment), u64> = BTreeMap::new();
    for i in 0..n {
        *sizes.entry(key(i)).or_default() += 1;
    }
    let index: BTreeMap<_, usize> = sizes.keys().enumerate().map(|(g, k)| (*k, g)).collect();
    let group_of: Vec<usize> = (0..n).map(|i| index[&key(i)]).collect();
    let mut pairs: BTreeMap<(usize, usize), (u64, u64)> = BTreeMap::new();
    for k in 0..m {
        let (a, b) = (synapses.pre[k] as usize, synapses.post[k] as usize);
        ensure!(a < n && b < n, "connection {k}: {a} -> {b}, but there are {n} neurons");
        let e = pairs.entry((group_of[a], group_of[b])).or_default();
        e.0 += synapses.synapses[k] as u64;
        e.1 += 1;
    }
    Ok(GroupGraph {
        groups: sizes.into_iter().map(|((flow, sc, compartment), neurons)| Group { flow, super_class: sc.to_string(), compartment, neurons }).collect(),
        edges: pairs.into_iter().map(|((pre, post), (synapses, connections))| GroupEdge { pre, post, synapses, connections }).collect(),
    })
}

// ---------------------------------------------------------------------------------------------
// The renderer: shapes (tiny-skia / SVG), then text (plotters' ab_glyph / SVG <text>).

/// A colour with opacity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rgba([u8; 3], u8);

enum Shape {
    Rect { x: f32, y: f32, w: f32, h: f32, fill: Rgba },
    Circle { c: [f32; 2], r: f32, fill: Rgba, stroke: Option<(Rgba, f32)> },
    /// A quadratic Bézier curve, stroked.
    Quad { p: [[f32; 2]; 3], width: f32, colour: Rgba },
    Polygon { pts: Vec<[f32; 2]>, fill: Rgba },
}

#[derive(Clone, Copy)]
enum Anchor {
    Start,
    Middle,
    End,
}

struct Text {
    at: [f32; 2],
    size: f32,
    anchor: Anchor,
    rgb: [u8; 3],
    text: String,
}

struct Scene {
    size: (u32, u32),
    /// A full-size opaque raster under the shapes.
    raster: Option<Pixmap>,
    shapes: Vec<Shape>,
    /// Drawn after every shape, vertically centred on `at`.
    texts: Vec<Text>,
}

fn paint(c: Rgba) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(c.0[0], c.0[1], c.0[2], c.1);
    p.anti_alias = true;
    p
}

fn draw_shape(pm: &mut Pixmap, s: &Shape) {
    let id = Transform::identity();
    match s {
        Shape::Rect { x, y, w, h, fill } => {
            if let Some(r) = tiny_skia::Rect::from_xywh(*x, *y, *w, *h) {
                pm.fill_rect(r, &paint(*fill), id, None);
            }
        }
        Shape::Circle { c, r, fill, stroke } => {
            if let Some(path) = PathBuilder::from_circle(c[0], c[1], *r) {
                pm.fill_path(&path, &paint(*fill), FillRule::Winding, id, None);
                if let Some((sc, sw)) = stroke {
                    pm.stroke_path(&path, &paint(*sc), &Stroke { width: *sw, ..Stroke::default() }, id, None);
                }
            }
        }
        Shape::Quad { p, width, colour } => {
            let mut b = PathBuilder::new();
            b.move_to(p[0][0], p[0][1]);
            b.quad_to(p[1][0], p[1][1], p[2][0], p[2][1]);
            if let Some(path) = b.finish() {
                pm.stroke_path(&path, &paint(*colour), &Stroke { width: *width, ..Stroke::default() }, id, None);
            }
        }
        Shape::Polygon { pts, fill } => {
            let mut b = PathBuilder::new();
            for (i, q) in pts.iter().enumerate() {
                if i == 0 {
                    b.move_to(q[0], q[1]);
                } else {
                    b.line_to(q[0], q[1]);
                }
            }
            b.close();
            if let Some(path) = b.finish() {
                pm.fill_path(&path, &paint(*fill), FillRule::Winding, id, None);
            }
        }
    }
}

/// Standard base64 (RFC 4648, with padding).
fn base64(data: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(data)
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn opacity(a: u8) -> String {
    format!("{:.3}", a as f32 / 255.0)
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Width and height in pixels of `text` at `size` in the repository's font.
fn text_box(text: &str, size: f32) -> (f32, f32) {
    register_font();
    let (w, h) = ("sans-serif", size as f64).into_font().box_size(text).unwrap_or((0, 0));
    (w as f32, h as f32)
}

impl Scene {
    fn new(size: (u32, u32)) -> Scene {
        Scene { size, raster: None, shapes: Vec::new(), texts: Vec::new() }
    }

    fn text(&mut self, at: [f32; 2], size: f32, anchor: Anchor, rgb: [u8; 3], text: impl Into<String>) {
        self.texts.push(Text { at, size, anchor, rgb, text: text.into() });
    }

    /// Writes `{stem}.png` and `{stem}.svg` in `dir`.
    fn save(&self, dir: &Path, stem: &str) -> Result<()> {
        register_font();
        let (w, h) = self.size;
        let mut pm = match &self.raster {
            Some(r) => {
                ensure!((r.width(), r.height()) == (w, h), "raster {}x{} on a {w}x{h} canvas", r.width(), r.height());
                r.clone()
            }
            None => {
                let mut p = Pixmap::new(w, h).with_context(|| format!("a {w}x{h} canvas"))?;
                p.fill(tiny_skia::Color::WHITE);
                p
            }
        };
        for s in &self.shapes {
            draw_shape(&mut pm, s);
        }
        // The canvas is opaque, so premultiplied and straight colours are the same.
        let rgb: Vec<u8> = pm.pixels().iter().flat_map(|p| [p.red(), p.green(), p.blue()]).collect();
        {
            let png = dir.join(format!("{stem}.png"));
            let mut b = BitMapBackend::new(&png, (w, h));
            b.blit_bitmap((0, 0), (w, h), &rgb).map_err(err)?;
            for t in &self.texts {
                let h = match t.anchor {
                    Anchor::Start => HPos::Left,
                    Anchor::Middle => HPos::Center,
                    Anchor::End => HPos::Right,
                };
                let style = ("sans-serif", t.size as f64).into_font().color(&RGBColor(t.rgb[0], t.rgb[1], t.rgb[2])).pos(Pos::new(h, VPos::Center));
                b.draw_text(&t.text, &style, (t.at[0].round() as i32, t.at[1].round() as i32)).map_err(err)?;
            }
            b.present().map_err(err)?;
        }
        let svg = dir.join(format!("{stem}.svg"));
        std::fs::write(&svg, self.svg()?).with_context(|| format!("writing {}", svg.display()))
    }

    fn svg(&self) -> Result<String> {
        let (w, h) = self.size;
        let mut s = String::new();
        let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#);
        let _ = writeln!(s, r##"<rect width="{w}" height="{h}" fill="#ffffff"/>"##);
        if let Some(r) = &self.raster {
            let png = r.encode_png().context("encoding the raster as PNG")?;
            let _ = writeln!(s, r#"<image x="0" y="0" width="{w}" height="{h}" xlink:href="data:image/png;base64,{}"/>"#, base64(&png));
        }
        for shape in &self.shapes {
            let _ = match shape {
                Shape::Rect { x, y, w, h, fill } => {
                    writeln!(s, r#"<rect x="{x:.2}" y="{y:.2}" width="{w:.2}" height="{h:.2}" fill="{}" fill-opacity="{}"/>"#, hex(fill.0), opacity(fill.1))
                }
                Shape::Circle { c, r, fill, stroke } => {
                    let st = stroke.map(|(sc, sw)| format!(r#" stroke="{}" stroke-opacity="{}" stroke-width="{sw:.2}""#, hex(sc.0), opacity(sc.1))).unwrap_or_default();
                    writeln!(s, r#"<circle cx="{:.2}" cy="{:.2}" r="{r:.2}" fill="{}" fill-opacity="{}"{st}/>"#, c[0], c[1], hex(fill.0), opacity(fill.1))
                }
                Shape::Quad { p, width, colour } => writeln!(
                    s,
                    r#"<path d="M{:.2} {:.2}Q{:.2} {:.2} {:.2} {:.2}" fill="none" stroke="{}" stroke-opacity="{}" stroke-width="{width:.2}"/>"#,
                    p[0][0],
                    p[0][1],
                    p[1][0],
                    p[1][1],
                    p[2][0],
                    p[2][1],
                    hex(colour.0),
                    opacity(colour.1)
                ),
                Shape::Polygon { pts, fill } => {
                    let pts: Vec<String> = pts.iter().map(|q| format!("{:.2},{:.2}", q[0], q[1])).collect();
                    writeln!(s, r#"<polygon points="{}" fill="{}" fill-opacity="{}"/>"#, pts.join(" "), hex(fill.0), opacity(fill.1))
                }
            };
        }
        // plotters' ab_glyph path scales the font to `size` px from ascender to descender; an SVG
        // `font-size` is the em: DejaVu Sans has 2048 units per em and 1901 + 483 from ascender
        // to descender.
        const EM_PER_SIZE: f32 = 2048.0 / 2384.0;
        for t in &self.texts {
            let anchor = match t.anchor {
                Anchor::Start => "start",
                Anchor::Middle => "middle",
                Anchor::End => "end",
            };
            let _ = writeln!(
                s,
                r#"<text x="{:.2}" y="{:.2}" dy="0.35em" font-family="DejaVu Sans, sans-serif" font-size="{:.2}" text-anchor="{anchor}" fill="{}">{}</text>"#,
                t.at[0],
                t.at[1],
                t.size * EM_PER_SIZE,
                hex(t.rgb),
                xml(&t.text)
            );
        }
        s.push_str("</svg>\n");
        Ok(s)
    }
}

/// `n` with thousands separators.
fn thousands(n: u64) -> String {
    let d = n.to_string();
    let mut s = String::new();
    for (i, c) in d.chars().enumerate() {
        if i > 0 && (d.len() - i).is_multiple_of(3) {
            s.push(',');
        }
        s.push(c);
    }
    s
}

fn darker(c: [u8; 3], k: f32) -> [u8; 3] {
    c.map(|v| (v as f32 * k).round() as u8)
}

fn mix(a: [u8; 3], b: [u8; 3], t: f32) -> [u8; 3] {
    [0, 1, 2].map(|i| (a[i] as f32 + (b[i] as f32 - a[i] as f32) * t).round() as u8)
}

// ---------------------------------------------------------------------------------------------
// Fig. 2a.

/// The default of [`SynapseGraph::min_share`]: a pair is drawn if it carries at least 15% of its
/// presynaptic group's output or of its postsynaptic group's input (on the 2,000-neuron toy
/// connectome: 63 of 156 pairs; 5% drew 100, too many to read).
pub const MIN_SHARE: f64 = 0.15;

/// Figure 2a: the aggregated synapse graph (layout and scaling in the module doc).
#[derive(Debug, Clone)]
pub struct SynapseGraph {
    /// The groups and group pairs.
    pub graph: GroupGraph,
    /// A pair is drawn if it carries at least this share of its presynaptic group's output or
    /// of its postsynaptic group's input (self-loops excluded from both).
    pub min_share: f64,
    /// The start of the line under the title (data source); the figure adds its own counts.
    pub note: String,
}

fn quad_at(p: &[[f32; 2]; 3], t: f32) -> [f32; 2] {
    let u = 1.0 - t;
    [0, 1].map(|i| u * u * p[0][i] + 2.0 * u * t * p[1][i] + t * t * p[2][i])
}

/// The part of the curve between `t0` and `t1`, itself a quadratic curve.
fn quad_part(p: &[[f32; 2]; 3], t0: f32, t1: f32) -> [[f32; 2]; 3] {
    let mid = [0, 1].map(|i| (1.0 - t0) * (1.0 - t1) * p[0][i] + ((1.0 - t0) * t1 + t0 * (1.0 - t1)) * p[1][i] + t0 * t1 * p[2][i]);
    [quad_at(p, t0), mid, quad_at(p, t1)]
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The `t` in `[lo, hi]` where the distance from `c` along the curve crosses `d` (bisection;
/// `rising`: the distance grows with `t`).
fn quad_cross(p: &[[f32; 2]; 3], c: [f32; 2], d: f32, (mut lo, mut hi): (f32, f32), rising: bool) -> f32 {
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if (dist(quad_at(p, mid), c) < d) == rising {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// One row of Fig. 2a: a flow and super_class, over the compartments.
struct Row<'a> {
    flow: Flow,
    super_class: &'a str,
    /// Neurons in all compartments.
    neurons: u64,
    /// Neurons in the largest compartment's group.
    largest: u64,
}

/// Display name of a super_class.
fn display(super_class: &str) -> String {
    if super_class.is_empty() {
        "(no super_class)".to_string()
    } else {
        super_class.replace('_', " ")
    }
}

impl SynapseGraph {
    /// The figure with the default [`MIN_SHARE`].
    pub fn new(graph: GroupGraph, note: &str) -> SynapseGraph {
        SynapseGraph { graph, min_share: MIN_SHARE, note: note.to_string() }
    }

    /// The group pairs drawn: no self-loop, at least `min_share` of the presynaptic group's
    /// output or of the postsynaptic group's input; weakest first (the drawing order).
    pub fn drawn_edges(&self) -> Vec<GroupEdge> {
        let k = self.graph.groups.len();
        let (mut out, mut inp) = (vec![0u64; k], vec![0u64; k]);
        for e in self.graph.edges.iter().filter(|e| e.pre != e.post && e.pre < k && e.post < k) {
            out[e.pre] += e.synapses;
            inp[e.post] += e.synapses;
        }
        let share = |s: u64, total: u64| total > 0 && s as f64 >= self.min_share * total as f64;
        let mut v: Vec<GroupEdge> = self
            .graph
            .edges
            .iter()
            .filter(|e| e.pre != e.post && e.pre < k && e.post < k && e.synapses > 0 && (share(e.synapses, out[e.pre]) || share(e.synapses, inp[e.post])))
            .copied()
            .collect();
        v.sort_by_key(|e| (e.synapses, e.pre, e.post));
        v
    }

    /// Writes `{stem}.png` and `{stem}.svg` in `dir`, `size` pixels (about 1200 x 1000 suits
    /// FlyWire's ~25 groups).
    pub fn save(&self, dir: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
        self.scene(size)?.save(dir, stem)
    }

    fn scene(&self, size: (u32, u32)) -> Result<Scene> {
        let g = &self.graph;
        ensure!(!g.groups.is_empty(), "Fig. 2a: no neuron to draw");
        ensure!(g.edges.iter().all(|e| e.pre < g.groups.len() && e.post < g.groups.len()), "Fig. 2a: a group pair names a missing group");
        let (wf, hf) = (size.0 as f32, size.1 as f32);
        let fs = (wf.min(hf) / 55.0).clamp(11.0, 24.0);
        let unit = fs / 16.0;
        let mut sc = Scene::new(size);

        // Rows: (flow, super_class) by flow, then neurons over all compartments (most first).
        let mut rows: BTreeMap<(Flow, &str), (u64, u64)> = BTreeMap::new();
        for gr in &g.groups {
            let r = rows.entry((gr.flow, gr.super_class.as_str())).or_default();
            r.0 += gr.neurons;
            r.1 = r.1.max(gr.neurons);
        }
        let mut rows: Vec<Row> = rows.into_iter().map(|((flow, super_class), (neurons, largest))| Row { flow, super_class, neurons, largest }).collect();
        rows.sort_by(|a, b| a.flow.cmp(&b.flow).then(b.neurons.cmp(&a.neurons)).then(a.super_class.cmp(b.super_class)));
        let row_of: Vec<usize> = g.groups.iter().map(|gr| rows.iter().position(|r| (r.flow, r.super_class) == (gr.flow, gr.super_class.as_str())).unwrap_or(0)).collect();

        // Geometry: label column, three compartment columns, room for the counts on the right.
        let label_w = rows.iter().map(|r| text_box(&display(r.super_class), fs).0).fold(0.0, f32::max) + fs * 1.5;
        let right_pad = g.groups.iter().map(|gr| text_box(&thousands(gr.neurons), fs * 0.8).0).fold(0.0, f32::max) + fs;
        let (top, bottom) = (fs * 4.8, hf - fs * 4.4);
        let colw = ((wf - label_w - right_pad) / 3.0).max(1.0);
        let x_of = |c: Compartment| label_w + colw * (c as usize as f32 + 0.5);
        let n_max = g.groups.iter().map(|gr| gr.neurons).max().unwrap_or(1).max(1) as f32;
        let r_min = 3.0 * unit;
        let radius = |rmax: f32, n: u64| (rmax * (n as f32 / n_max).sqrt()).max(r_min);
        let (min_h, gap, band_gap) = (fs * 2.0, fs * 0.5, fs * 0.8);
        let bands = rows.windows(2).filter(|w| w[0].flow != w[1].flow).count() as f32;
        let avail = bottom - top - band_gap * bands;
        let heights = |rmax: f32| -> Vec<f32> { rows.iter().map(|r| (2.0 * radius(rmax, r.largest)).max(min_h) + gap).collect() };
        let fits = |rmax: f32| heights(rmax).iter().sum::<f32>() <= avail;
        let (mut lo, mut hi) = (0.0f32, colw * 0.3);
        if fits(hi) {
            lo = hi;
        } else {
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if fits(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
        }
        let rmax = lo;
        let hs = heights(rmax);
        let extra = ((avail - hs.iter().sum::<f32>()) / rows.len() as f32).max(0.0);
        let mut ys = Vec::with_capacity(rows.len());
        let mut spans: Vec<(Flow, f32, f32)> = Vec::new();
        let mut y = top;
        for (i, r) in rows.iter().enumerate() {
            if i > 0 && rows[i - 1].flow != r.flow {
                y += band_gap;
            }
            let hh = hs[i] + extra;
            match spans.last_mut() {
                Some(s) if s.0 == r.flow => s.2 = y + hh,
                _ => spans.push((r.flow, y, y + hh)),
            }
            ys.push(y + 0.5 * hh);
            y += hh;
        }

        // Flow bands, row labels, column headers, title.
        for &(f, y0, y1) in &spans {
            sc.shapes.push(Shape::Rect { x: fs * 0.3, y: y0, w: wf - fs * 0.6, h: y1 - y0, fill: Rgba(f.rgb(), 22) });
        }
        for (i, r) in rows.iter().enumerate() {
            sc.text([label_w - fs * 0.8, ys[i]], fs, Anchor::End, darker(r.flow.rgb(), 0.8), display(r.super_class));
        }
        for c in Compartment::ALL {
            sc.text([x_of(c), top - fs * 0.9], fs, Anchor::Middle, [0, 0, 0], c.label());
        }
        let drawn = self.drawn_edges();
        let neurons: u64 = g.groups.iter().map(|gr| gr.neurons).sum();
        let between: u64 = g.edges.iter().filter(|e| e.pre != e.post).map(|e| e.synapses).sum();
        sc.text([fs * 0.6, fs * 1.2], fs * 1.2, Anchor::Start, [0, 0, 0], "Aggregated synapse graph");
        let counts = format!(
            "{} neurons in {} groups, {} synapses between groups; {} of {} group pairs drawn (each at least {}% of a group's output or input)",
            thousands(neurons),
            g.groups.len(),
            thousands(between),
            drawn.len(),
            g.edges.iter().filter(|e| e.pre != e.post).count(),
            self.min_share * 100.0
        );
        let note = if self.note.is_empty() { counts } else { format!("{}; {counts}", self.note) };
        sc.text([fs * 0.6, fs * 2.6], fs * 0.8, Anchor::Start, [70, 70, 70], note);

        // Edges: width and darkness by ln(synapses), weakest first.
        let centre = |k: usize| [x_of(g.groups[k].compartment), ys[row_of[k]]];
        let rad = |k: usize| radius(rmax, g.groups[k].neurons);
        let (s_lo, s_hi) = (drawn.first().map_or(1, |e| e.synapses) as f32, drawn.last().map_or(1, |e| e.synapses) as f32);
        let level = |s: u64| if s_hi > s_lo { ((s as f32).ln() - s_lo.ln()) / (s_hi.ln() - s_lo.ln()) } else { 1.0 };
        let edge_width = |t: f32| unit * (0.6 + 7.4 * t);
        let edge_colour = |t: f32| {
            let v = (185.0 - 165.0 * t).round() as u8;
            Rgba([v; 3], (255.0 * (0.55 + 0.4 * t)).round() as u8)
        };
        for e in &drawn {
            let (a, b) = (centre(e.pre), centre(e.post));
            let len = dist(a, b);
            if len <= rad(e.pre) + rad(e.post) {
                continue;
            }
            let t = level(e.synapses);
            let (w, col) = (edge_width(t), edge_colour(t));
            // Control point a fifth of the length to the left of the direction of travel.
            let mid = [0.5 * (a[0] + b[0]) + 0.2 * (b[1] - a[1]), 0.5 * (a[1] + b[1]) - 0.2 * (b[0] - a[0])];
            let p = [a, mid, b];
            // With this bend the distance from `a` grows, and the distance to `b` shrinks, along the curve.
            let t0 = quad_cross(&p, a, rad(e.pre) + unit, (0.0, 1.0), true);
            let t1 = quad_cross(&p, b, rad(e.post) + unit, (t0, 1.0), false);
            let tip = quad_at(&p, t1);
            let (alen, ahw) = (5.0 * unit + 2.5 * w, 2.5 * unit + 1.4 * w);
            let tb = quad_cross(&p, tip, alen * 0.9, (t0, t1), false);
            if tb <= t0 {
                continue;
            }
            sc.shapes.push(Shape::Quad { p: quad_part(&p, t0, tb), width: w, colour: col });
            let d = [2.0 * (1.0 - t1) * (p[1][0] - p[0][0]) + 2.0 * t1 * (p[2][0] - p[1][0]), 2.0 * (1.0 - t1) * (p[1][1] - p[0][1]) + 2.0 * t1 * (p[2][1] - p[1][1])];
            let dl = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-6);
            let (u, nrm) = ([d[0] / dl, d[1] / dl], [-d[1] / dl, d[0] / dl]);
            let base = [tip[0] - u[0] * alen, tip[1] - u[1] * alen];
            sc.shapes.push(Shape::Polygon {
                pts: vec![tip, [base[0] + nrm[0] * ahw, base[1] + nrm[1] * ahw], [base[0] - nrm[0] * ahw, base[1] - nrm[1] * ahw]],
                fill: col,
            });
        }

        // Nodes and their neuron counts.
        for (k, gr) in g.groups.iter().enumerate() {
            let (c, r) = (centre(k), rad(k));
            sc.shapes.push(Shape::Circle { c, r, fill: Rgba(gr.flow.rgb(), 235), stroke: Some((Rgba(darker(gr.flow.rgb(), 0.6), 255), unit)) });
            let label = thousands(gr.neurons);
            let (tw, th) = text_box(&label, fs * 0.8);
            sc.shapes.push(Shape::Rect { x: c[0] + r + fs * 0.15, y: c[1] - 0.5 * th - unit, w: tw + fs * 0.3, h: th + 2.0 * unit, fill: Rgba([255; 3], 200) });
            sc.text([c[0] + r + fs * 0.3, c[1]], fs * 0.8, Anchor::Start, [50, 50, 50], label);
        }

        // Legend: flows, edge widths, the rules.
        let ly = hf - fs * 2.9;
        let mut x = fs * 0.8;
        for f in Flow::ALL.into_iter().filter(|f| g.groups.iter().any(|gr| gr.flow == *f)) {
            sc.shapes.push(Shape::Circle { c: [x + fs * 0.45, ly], r: fs * 0.45, fill: Rgba(f.rgb(), 235), stroke: Some((Rgba(darker(f.rgb(), 0.6), 255), unit)) });
            sc.text([x + fs * 1.2, ly], fs * 0.9, Anchor::Start, [0, 0, 0], f.as_str());
            x += fs * 1.6 + text_box(f.as_str(), fs * 0.9).0;
        }
        x += fs;
        let mut samples: Vec<u64> = drawn.first().into_iter().chain(drawn.last()).map(|e| e.synapses).collect();
        if let [lo, hi] = samples[..] {
            samples.insert(1, ((lo as f64).ln() * 0.5 + (hi as f64).ln() * 0.5).exp().round() as u64);
        }
        samples.dedup();
        for s in samples {
            let t = level(s);
            sc.shapes.push(Shape::Quad { p: [[x, ly], [x + fs, ly], [x + fs * 2.0, ly]], width: edge_width(t), colour: edge_colour(t) });
            let label = format!("{} synapses", thousands(s));
            sc.text([x + fs * 2.4, ly], fs * 0.9, Anchor::Start, [0, 0, 0], label.clone());
            x += fs * 3.4 + text_box(&label, fs * 0.9).0;
        }
        sc.text(
            [fs * 0.8, hf - fs * 1.3],
            fs * 0.8,
            Anchor::Start,
            [70, 70, 70],
            "Node area: neurons (labelled). Edge width and darkness: ln(synapses), weakest to strongest pair drawn. Arrows point to the postsynaptic group; self-loops not drawn.",
        );
        Ok(sc)
    }
}

// ---------------------------------------------------------------------------------------------
// Fig. 2b.

/// Figure 2b: neurons at given positions, kept connections as thin lines coloured by the
/// presynaptic neuron's flow, neurons as dots coloured by flow (or [`shade`]d by intensity).
///
/// Positions are fitted into the square with equal axes, y pointing up. Lines are Xiaolin Wu's
/// anti-aliased lines composited in `f32` (tiny-skia's anti-aliased hairlines took two minutes
/// for 10^6 lines on a 2000 px square, these take seconds), `min(1, side / 2000)` px wide as a
/// coverage factor. Line opacity, unless [`ForceLayout::edge_alpha`] is set, is chosen so that
/// the lines' total ink (length x width x opacity) is half the canvas area, clamped to
/// `[0.01, 0.5]`. Lines are drawn in the given order, so where they pile up the colours mix in
/// proportion to the lines. Dots (tiny-skia circles): together they would cover a tenth of the
/// canvas, radius clamped to `[0.75 px, side / 100]`; with an intensity, dots are drawn from the
/// lowest intensity to the highest.
#[derive(Debug, Clone)]
pub struct ForceLayout<'a> {
    /// Node positions, by node index.
    pub positions: &'a [[f32; 2]],
    /// Node flow, by node index.
    pub flow: &'a [Flow],
    /// Kept connections, `[pre, post]` node indices.
    pub edges: &'a [[u32; 2]],
    /// Per-node intensity in `[0, 1]` (the paper's Fig. 6a), or `None` for plain flow colours.
    pub intensity: Option<&'a [f32]>,
    /// Line opacity in `(0, 1]`; `None`: the ink rule above.
    pub edge_alpha: Option<f32>,
    /// A line in the legend (data source, threshold).
    pub note: String,
}

/// How far out, in multiples of the 95th percentile of the nodes' distances from their median
/// centre, a node still lies in Fig. 2b's view.
pub const VIEW_RADIUS_FACTOR: f32 = 1.5;

/// The per-coordinate median of `positions` (the upper median for an even count).
fn median_centre(positions: &[[f32; 2]]) -> [f32; 2] {
    [0, 1].map(|k| {
        let mut v: Vec<f32> = positions.iter().map(|p| p[k]).collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    })
}

/// Fig. 2b's view of a layout: the nodes' median centre and which nodes lie outside the view.
struct View {
    centre: [f32; 2],
    outside: Vec<bool>,
}

impl View {
    fn of(positions: &[[f32; 2]]) -> View {
        let centre = median_centre(positions);
        let d: Vec<f32> = positions.iter().map(|p| dist(*p, centre)).collect();
        let mut sorted = d.clone();
        sorted.sort_by(f32::total_cmp);
        let outside = match sorted.get(((sorted.len() as f64 * 0.95).ceil() as usize).saturating_sub(1)) {
            Some(&q95) if q95 > 0.0 => d.iter().map(|&x| x > VIEW_RADIUS_FACTOR * q95).collect(),
            _ => vec![false; positions.len()],
        };
        View { centre, outside }
    }
}

/// Which nodes lie outside Fig. 2b's view: farther from the median centre than
/// [`VIEW_RADIUS_FACTOR`] times the 95th percentile of the distances. ForceAtlas2 pushes a
/// node with few or weak connections far out (repulsion against its small pull), and a handful
/// of them would otherwise shrink everyone else into a dot at the centre; in a compact cloud
/// (a disc, a Gaussian blob to 3.7 sigma) no node is outside.
pub fn view_outliers(positions: &[[f32; 2]]) -> Vec<bool> {
    View::of(positions).outside
}

/// The colour of a node of flow `f` at intensity `i` in `[0, 1]`: from a pale tint of the flow
/// colour (85% white) at 0 to the flow colour darkened by 40% at 1, linearly.
pub fn shade(f: Flow, i: f32) -> [u8; 3] {
    let i = i.clamp(0.0, 1.0);
    mix(mix(f.rgb(), [255; 3], 0.85), darker(f.rgb(), 0.6), i)
}

/// Composites an anti-aliased line (Xiaolin Wu's algorithm) from `p0` to `p1` into `buf`
/// (RGB in `[0, 1]`, `side` pixels a row) with opacity `a` times the pixel coverage. Coverage is
/// scaled by the line's length per step, so diagonals get the ink of axis-parallel lines.
fn wu_line(buf: &mut [f32], side: usize, p0: [f32; 2], p1: [f32; 2], rgb: [f32; 3], a: f32) {
    // Pixel centres at integers.
    let (mut u0, mut v0, mut u1, mut v1) = (p0[0] - 0.5, p0[1] - 0.5, p1[0] - 0.5, p1[1] - 0.5);
    let steep = (v1 - v0).abs() > (u1 - u0).abs();
    if steep {
        (u0, v0, u1, v1) = (v0, u0, v1, u1);
    }
    if u0 > u1 {
        (u0, v0, u1, v1) = (u1, v1, u0, v0);
    }
    let du = u1 - u0;
    if du <= 0.0 {
        return;
    }
    let grad = (v1 - v0) / du;
    let k = a * (1.0 + grad * grad).sqrt();
    let n = side as i64;
    let mut plot = |x: i64, y: i64, c: f32| {
        let (x, y) = if steep { (y, x) } else { (x, y) };
        if (0..n).contains(&x) && (0..n).contains(&y) {
            let i = 3 * (y as usize * side + x as usize);
            let t = (k * c).min(1.0);
            for ch in 0..3 {
                buf[i + ch] += (rgb[ch] - buf[i + ch]) * t;
            }
        }
    };
    let (lo, hi) = (u0.ceil().max(-1.0) as i64, u1.floor().min(n as f32) as i64);
    for x in lo..=hi {
        let v = v0 + grad * (x as f32 - u0);
        let y = v.floor();
        let f = v - y;
        plot(x, y as i64, 1.0 - f);
        plot(x, y as i64 + 1, f);
    }
}

impl<'a> ForceLayout<'a> {
    /// The figure without intensity, with the ink rule's opacity and no note.
    pub fn new(positions: &'a [[f32; 2]], flow: &'a [Flow], edges: &'a [[u32; 2]]) -> ForceLayout<'a> {
        ForceLayout { positions, flow, edges, intensity: None, edge_alpha: None, note: String::new() }
    }

    fn check(&self) -> Result<()> {
        let n = self.positions.len();
        ensure!(n > 0, "Fig. 2b: no neuron to draw");
        ensure!(self.flow.len() == n, "Fig. 2b: {n} positions but {} flows", self.flow.len());
        if let Some(p) = self.positions.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            bail!("Fig. 2b: node {p} has position {:?}", self.positions[p]);
        }
        if let Some(k) = self.edges.iter().position(|e| e[0] as usize >= n || e[1] as usize >= n) {
            bail!("Fig. 2b: edge {k} is {:?}, but there are {n} neurons", self.edges[k]);
        }
        if let Some(v) = self.intensity {
            ensure!(v.len() == n, "Fig. 2b: {n} positions but {} intensities", v.len());
            if let Some(i) = v.iter().position(|x| !(0.0..=1.0).contains(x)) {
                bail!("Fig. 2b: node {i} has intensity {}, not in [0, 1]", v[i]);
            }
        }
        if let Some(a) = self.edge_alpha {
            ensure!(a > 0.0 && a <= 1.0, "Fig. 2b: edge opacity {a} not in (0, 1]");
        }
        Ok(())
    }

    /// The node positions in pixels on a `side` square, and which nodes lie outside the view
    /// ([`view_outliers`]): the view is the bounding box of the others, fitted into 92% of the
    /// square with equal axes, y pointing up; an outlier is drawn where the ray from the median
    /// centre through it leaves that box.
    fn pixels(&self, side: f32, view: &View) -> Vec<[f32; 2]> {
        let (out, m) = (&view.outside, view.centre);
        let (mut x0, mut x1, mut y0, mut y1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        for (p, _) in self.positions.iter().zip(out).filter(|(_, o)| !**o) {
            (x0, x1, y0, y1) = (x0.min(p[0]), x1.max(p[0]), y0.min(p[1]), y1.max(p[1]));
        }
        let span = (x1 - x0).max(y1 - y0);
        let scale = if span > 0.0 { side * 0.92 / span } else { 1.0 };
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        self.positions
            .iter()
            .zip(out)
            .map(|(p, &o)| {
                let q = if o {
                    // The largest t in [0, 1] with m + t (p - m) inside the box.
                    let t = [(p[0] - m[0], x0, x1, m[0]), (p[1] - m[1], y0, y1, m[1])]
                        .iter()
                        .map(|&(d, lo, hi, c)| if d > 0.0 { (hi - c) / d } else if d < 0.0 { (lo - c) / d } else { 1.0 })
                        .fold(1.0f32, f32::min)
                        .max(0.0);
                    [m[0] + t * (p[0] - m[0]), m[1] + t * (p[1] - m[1])]
                } else {
                    *p
                };
                [0.5 * side + (q[0] - cx) * scale, 0.5 * side - (q[1] - cy) * scale]
            })
            .collect()
    }

    fn raster(&self, side: u32, view: &View) -> Result<Pixmap> {
        let mut pm = Pixmap::new(side, side).with_context(|| format!("a {side}x{side} canvas"))?;
        let s = side as f32;
        let px = self.pixels(s, view);
        let outside = &view.outside;
        let id = Transform::identity();
        let width = (s / 2000.0).min(1.0);
        let alpha = self.edge_alpha.unwrap_or_else(|| {
            let ink: f64 = self.edges.iter().map(|e| dist(px[e[0] as usize], px[e[1] as usize]) as f64).sum::<f64>() * width as f64;
            if ink > 0.0 { (0.5 * (s as f64).powi(2) / ink).clamp(0.01, 0.5) as f32 } else { 0.5 }
        });
        let rgb = Flow::ALL.map(|f| f.rgb().map(|v| v as f32 / 255.0));
        let mut buf = vec![1.0f32; 3 * (side as usize).pow(2)];
        for e in self.edges {
            wu_line(&mut buf, side as usize, px[e[0] as usize], px[e[1] as usize], rgb[self.flow[e[0] as usize] as usize], alpha * width);
        }
        for (p, c) in pm.data_mut().chunks_exact_mut(4).zip(buf.chunks_exact(3)) {
            p.copy_from_slice(&[c[0], c[1], c[2], 1.0].map(|v| (v * 255.0).round() as u8));
        }
        let n = self.positions.len();
        let r = (0.1 * s * s / (std::f32::consts::PI * n as f32)).sqrt().clamp(0.75, s / 100.0);
        let mut order: Vec<usize> = (0..n).collect();
        if let Some(v) = self.intensity {
            order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        }
        for i in order {
            let rgb = match self.intensity {
                Some(v) => shade(self.flow[i], v[i]),
                None => self.flow[i].rgb(),
            };
            if let Some(path) = PathBuilder::from_circle(px[i][0], px[i][1], r) {
                if outside[i] {
                    // Outside the view: a ring on its edge.
                    let stroke = Stroke { width: (0.4 * r).max(1.0), ..Stroke::default() };
                    pm.stroke_path(&path, &paint(Rgba(rgb, 255)), &stroke, id, None);
                } else {
                    pm.fill_path(&path, &paint(Rgba(rgb, 255)), FillRule::Winding, id, None);
                }
            }
        }
        Ok(pm)
    }

    /// Writes `{stem}.png` and `{stem}.svg` (the raster embedded as PNG, the legend as vectors)
    /// in `dir`, a `side` x `side` square.
    pub fn save(&self, dir: &Path, stem: &str, side: u32) -> Result<()> {
        self.check()?;
        let mut sc = Scene::new((side, side));
        let view = View::of(self.positions);
        sc.raster = Some(self.raster(side, &view)?);
        let s = side as f32;
        let fs = (s / 70.0).clamp(11.0, 26.0);
        let mut lines: Vec<(Option<Flow>, String)> = vec![(None, "Force-directed layout".to_string())];
        let n = self.positions.len();
        for f in Flow::ALL {
            let k = self.flow.iter().filter(|x| **x == f).count();
            if k > 0 {
                lines.push((Some(f), format!("{} ({} neurons)", f.as_str(), thousands(k as u64))));
            }
        }
        lines.push((None, format!("{} neurons, {} connections drawn", thousands(n as u64), thousands(self.edges.len() as u64))));
        let outside = view.outside.iter().filter(|o| **o).count();
        if outside > 0 {
            lines.push((None, format!("{} outside the view, drawn as rings on its edge", if outside == 1 { "1 neuron lies".to_string() } else { format!("{} neurons lie", thousands(outside as u64)) })));
        }
        if self.intensity.is_some() {
            lines.push((None, "dots shaded by intensity, 0 (pale) to 1 (dark)".to_string()));
        }
        if !self.note.is_empty() {
            lines.push((None, self.note.clone()));
        }
        let swatch = if self.intensity.is_some() { fs * 3.6 } else { fs * 1.2 };
        let (pad, lh) = (fs * 0.6, fs * 1.5);
        let text_w = lines.iter().map(|(f, t)| text_box(t, fs).0 + if f.is_some() { swatch } else { 0.0 }).fold(0.0, f32::max);
        let (x0, y0) = (fs * 0.5, fs * 0.5);
        sc.shapes.push(Shape::Rect { x: x0, y: y0, w: text_w + 2.0 * pad, h: lh * lines.len() as f32 + pad, fill: Rgba([255; 3], 217) });
        for (i, (f, t)) in lines.iter().enumerate() {
            let y = y0 + pad * 0.5 + lh * (i as f32 + 0.5);
            let mut x = x0 + pad;
            if let Some(f) = f {
                if self.intensity.is_some() {
                    for k in 0..5 {
                        sc.shapes.push(Shape::Circle { c: [x + fs * (0.35 + 0.65 * k as f32), y], r: fs * 0.32, fill: Rgba(shade(*f, k as f32 / 4.0), 255), stroke: None });
                    }
                } else {
                    sc.shapes.push(Shape::Circle { c: [x + fs * 0.4, y], r: fs * 0.4, fill: Rgba(f.rgb(), 255), stroke: None });
                }
                x += swatch;
            }
            sc.text([x, y], if i == 0 { fs * 1.1 } else { fs }, Anchor::Start, [0, 0, 0], t.clone());
        }
        sc.save(dir, stem)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thousands_groups_digits() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(1234567), "1,234,567");
        assert_eq!(thousands(100), "100");
    }

    #[test]
    fn sub_curve_has_the_same_points() {
        let p = [[0.0, 0.0], [5.0, 10.0], [10.0, 0.0]];
        let q = quad_part(&p, 0.2, 0.7);
        for s in [0.0f32, 0.3, 0.5, 1.0] {
            let (a, b) = (quad_at(&q, s), quad_at(&p, 0.2 + 0.5 * s));
            assert!(dist(a, b) < 1e-4, "{a:?} vs {b:?}");
        }
    }
}
