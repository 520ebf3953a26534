//! Figures as data, drawn by plotters into SVG and PNG.
//!
//! A figure builder (in `figures`) only decides what to show: panels with series, reference
//! lines and shaded spans. Everything about drawing — ranges, log axes, markers, legends, the
//! font — lives here, so all figures look alike and a builder can be tested on its data.
//! The output bytes depend only on the figure (no timestamps, fixed font), so a report
//! stage's objects are content-addressed like any other.

use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Serialize;

use crate::pipeline::table::Table;

/// Panel size in SVG pixels; the PNG is drawn at [`PNG_SCALE`] times this.
pub const PANEL: (u32, u32) = (560, 420);
/// The PNG's pixels per SVG pixel (sharp on high-density screens and in print).
pub const PNG_SCALE: u32 = 2;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mark {
    Line,
    Dashed,
    Circle,
    Square,
    Triangle,
    Cross,
}

#[derive(Clone, Debug, Serialize)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
    /// Index into the palette.
    pub color: usize,
    /// Marker size in pixels.
    pub size: u32,
    /// An open marker (the outline only): loading branches, where the paper uses small
    /// symbols, so that loading and unloading differ by fill, not only by size.
    pub hollow: bool,
}

impl Series {
    pub fn new(
        name: impl Into<String>,
        points: Vec<(f64, f64)>,
        mark: Mark,
        color: usize,
    ) -> Series {
        Series {
            name: name.into(),
            points,
            mark,
            color,
            size: 3,
            hollow: false,
        }
    }
    pub fn size(mut self, s: u32) -> Series {
        self.size = s;
        self
    }
    pub fn hollow_if(mut self, hollow: bool) -> Series {
        self.hollow = hollow;
        self
    }
}

/// Reference lines and spans, each labelled with its value: ours (from our fits and
/// parameters) and the paper's (its captions and tables: drawn dotted in their own colour,
/// labelled "paper", never an input of anything).
#[derive(Clone, Debug, Serialize)]
pub enum Guide {
    V { x: f64, label: String },
    H { y: f64, label: String },
    Band { x0: f64, x1: f64, label: String },
    HBand { y0: f64, y1: f64, label: String },
    PaperV { x: f64, label: String },
    PaperH { y: f64, label: String },
}

impl Guide {
    fn label(&self) -> &str {
        match self {
            Guide::V { label, .. }
            | Guide::H { label, .. }
            | Guide::Band { label, .. }
            | Guide::HBand { label, .. }
            | Guide::PaperV { label, .. }
            | Guide::PaperH { label, .. } => label,
        }
    }
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    pub guides: Vec<Guide>,
    /// Fixed ranges (otherwise from the data and the guides); points outside are left out.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Panel::default()
        }
    }
    pub fn log_y(mut self) -> Panel {
        self.y_log = true;
        self
    }
    pub fn log_x(mut self) -> Panel {
        self.x_log = true;
        self
    }
    pub fn push(&mut self, s: Series) {
        self.series.push(s);
    }
    pub fn guide(&mut self, g: Guide) {
        self.guides.push(g);
    }
    /// Points that can be drawn on this panel's axes and lie in its fixed ranges.
    fn drawable(&self, (x, y): (f64, f64)) -> bool {
        let inside = |v: f64, r: Option<(f64, f64)>| r.is_none_or(|(a, b)| v >= a && v <= b);
        x.is_finite()
            && y.is_finite()
            && (!self.x_log || x > 0.0)
            && (!self.y_log || y > 0.0)
            && inside(x, self.x_range)
            && inside(y, self.y_range)
    }
    /// Whether the panel draws a guide: its values finite (positive on a log axis) and, with
    /// a fixed range, inside it (a band: overlapping it).
    fn guide_drawn(&self, g: &Guide) -> bool {
        let on = |v: f64, log: bool| v.is_finite() && (!log || v > 0.0);
        let inside = |v: f64, r: Option<(f64, f64)>| r.is_none_or(|(a, b)| v >= a && v <= b);
        let overlaps = |v0: f64, v1: f64, r: Option<(f64, f64)>| {
            r.is_none_or(|(a, b)| v0.max(v1) >= a && v0.min(v1) <= b)
        };
        match g {
            Guide::V { x, .. } | Guide::PaperV { x, .. } => {
                on(*x, self.x_log) && inside(*x, self.x_range)
            }
            Guide::H { y, .. } | Guide::PaperH { y, .. } => {
                on(*y, self.y_log) && inside(*y, self.y_range)
            }
            Guide::Band { x0, x1, .. } => {
                on(*x0, self.x_log) && on(*x1, self.x_log) && overlaps(*x0, *x1, self.x_range)
            }
            Guide::HBand { y0, y1, .. } => {
                on(*y0, self.y_log) && on(*y1, self.y_log) && overlaps(*y0, *y1, self.y_range)
            }
        }
    }

    pub fn points(&self) -> usize {
        self.series
            .iter()
            .map(|s| s.points.iter().filter(|p| self.drawable(**p)).count())
            .sum()
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Figure {
    /// File stem: `fig1a`.
    pub id: String,
    pub title: String,
    /// Names the scene, N, seeds and rates; shown under the figure in the report.
    pub caption: String,
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub cols: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("figure {0}: {1}")]
    Draw(String, String),
    #[error("figure {0}: PNG encoding: {1}")]
    Png(String, String),
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(214, 39, 40),   // red
    RGBColor(31, 119, 180),  // blue
    RGBColor(44, 160, 44),   // green
    RGBColor(148, 103, 189), // purple
    RGBColor(255, 127, 14),  // orange
    RGBColor(23, 190, 207),  // cyan
    RGBColor(140, 86, 75),   // brown
    RGBColor(0, 0, 0),       // black
];

/// Reference lines: darker, so they read as annotations rather than data.
const GUIDES: [RGBColor; 4] = [
    RGBColor(60, 60, 60),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 150, 170),
];
/// The paper's reference values: one colour of their own, dotted.
const PAPER: RGBColor = RGBColor(0, 120, 70);
const BAND: RGBColor = RGBColor(190, 190, 190);

/// A tick label: three significant digits, powers of ten as 1e-4.
fn tick(v: f64) -> String {
    // Linear axes put round-off (2.8e-17) where zero is meant; nothing we plot is this small.
    if v.abs() < 1e-12 || !v.is_finite() {
        return "0".into();
    }
    let sci = format!("{v:.2e}");
    let (m, e) = sci.split_once('e').expect("exponent form");
    let e: i32 = e.parse().expect("exponent");
    let trim = |t: &str| {
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t.to_string()
        }
    };
    if (-3..4).contains(&e) {
        let digits = (2 - e).max(0) as usize;
        trim(&format!("{:.digits$}", v))
    } else {
        format!("{}e{e}", trim(m))
    }
}

/// Tick labels of one axis: on a linear axis as many decimals as the tick spacing needs (so
/// neighbouring ticks never read the same), on a log axis three significant digits.
fn axis_format(range: (f64, f64), log: bool) -> Box<dyn Fn(&f64) -> String> {
    if log {
        // plotters puts a tick at every 1…9 × 10^k; labels at 1, 2, 3 and 5 keep them apart.
        return Box::new(|v| {
            let m = *v / 10f64.powf(v.log10().floor());
            if [1.0, 2.0, 3.0, 5.0, 10.0]
                .iter()
                .any(|k| (m - k).abs() < 1e-6 * k)
            {
                tick(*v)
            } else {
                String::new()
            }
        });
    }
    let step = (range.1 - range.0).abs() / 8.0;
    let decimals = if step > 0.0 {
        (1 - step.log10().floor() as i32).clamp(0, 9) as usize
    } else {
        3
    };
    Box::new(move |v| {
        let t = format!("{v:.decimals$}");
        let t = if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        };
        if t == "-0" {
            "0".into()
        } else {
            t
        }
    })
}

pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("fonts/DejaVuSans.ttf");
        if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_err() {
            panic!("the embedded DejaVu Sans font does not parse");
        }
    });
}

/// One entry of a figure's shared legend: a label and the style it is drawn in.
#[derive(Clone, Debug, PartialEq)]
enum Swatch {
    Data {
        mark: Mark,
        color: usize,
        hollow: bool,
    },
    Guide {
        color: usize,
        band: bool,
    },
    Paper,
}

/// Pixels per character of a label at font size 1 (DejaVu Sans averages ≈ 0.55 em): the
/// legend's layout is computed before anything is drawn, so it is the same on every backend.
const EM_PER_CHAR: f64 = 0.58;
const LEGEND_FONT: f64 = 12.0;
const LEGEND_ROW: u32 = 20;
const SWATCH: u32 = 26;

impl Figure {
    fn grid(&self) -> (usize, usize) {
        let cols = self.cols.clamp(1, self.panels.len().max(1));
        (self.panels.len().div_ceil(cols).max(1), cols)
    }

    /// The figure's legend: every labelled series and guide of its panels once, in order.
    /// Guides share colours across panels by label, so one entry means one style.
    fn legend(&self) -> (Vec<(String, Swatch)>, Vec<String>) {
        let mut entries: Vec<(String, Swatch)> = Vec::new();
        let mut guide_labels: Vec<String> = Vec::new();
        for p in &self.panels {
            for g in p.guides.iter().filter(|g| p.guide_drawn(g)) {
                let label = g.label().to_string();
                let sw = match g {
                    Guide::PaperV { .. } | Guide::PaperH { .. } => Swatch::Paper,
                    _ => {
                        let k = match guide_labels.iter().position(|l| *l == label) {
                            Some(k) => k,
                            None => {
                                guide_labels.push(label.clone());
                                guide_labels.len() - 1
                            }
                        };
                        Swatch::Guide {
                            color: k,
                            band: matches!(g, Guide::Band { .. } | Guide::HBand { .. }),
                        }
                    }
                };
                if !label.is_empty() && !entries.contains(&(label.clone(), sw.clone())) {
                    entries.push((label, sw));
                }
            }
            // A series the panel draws nothing of (no points, or none on its axes) has no
            // entry: a legend names what is there.
            for se in p
                .series
                .iter()
                .filter(|se| se.points.iter().any(|q| p.drawable(*q)))
            {
                let sw = Swatch::Data {
                    mark: se.mark,
                    color: se.color,
                    hollow: se.hollow,
                };
                if !se.name.is_empty() && !entries.contains(&(se.name.clone(), sw.clone())) {
                    entries.push((se.name.clone(), sw));
                }
            }
        }
        (entries, guide_labels)
    }

    /// The legend's labels, in order (figures.json lists them; a test holds them against
    /// the figure's data).
    pub fn legend_labels(&self) -> Vec<String> {
        self.legend().0.into_iter().map(|(l, _)| l).collect()
    }

    /// The legend's rows: entries laid out left to right in the figure's width.
    fn legend_rows(&self) -> Vec<Vec<(String, Swatch, u32)>> {
        let width = PANEL.0 * self.grid().1 as u32 - 24;
        let mut rows: Vec<Vec<(String, Swatch, u32)>> = Vec::new();
        let mut used = width;
        for (label, sw) in self.legend().0 {
            let w = SWATCH
                + 8
                + (plain(&label).chars().count() as f64 * EM_PER_CHAR * LEGEND_FONT).ceil() as u32
                + 18;
            if used + w > width {
                rows.push(Vec::new());
                used = 0;
            }
            used += w;
            rows.last_mut().expect("a row").push((label, sw, w));
        }
        rows
    }

    fn legend_height(&self) -> u32 {
        let n = self.legend_rows().len() as u32;
        if n == 0 {
            0
        } else {
            n * LEGEND_ROW + 12
        }
    }

    /// The SVG's size in pixels (the PNG has [`PNG_SCALE`] times as many).
    pub fn svg_size(&self) -> (u32, u32) {
        self.size(1)
    }

    /// What the figure draws, as a table a user can re-plot from: one row per point of
    /// every series (`kind` data) and per reference line or span end (`guide`, `paper`).
    pub fn table(&self) -> Table {
        let mut cols: (Vec<u64>, Vec<String>, Vec<String>, Vec<String>) = Default::default();
        let (mut series, mut kind, mut mark, mut x, mut y) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut row = |i: usize, p: &Panel, s: &str, k: &str, m: &str, q: (f64, f64)| {
            cols.0.push(i as u64);
            cols.1.push(p.title.clone());
            cols.2.push(p.x_label.clone());
            cols.3.push(p.y_label.clone());
            series.push(s.to_string());
            kind.push(k.to_string());
            mark.push(m.to_string());
            x.push(q.0);
            y.push(q.1);
        };
        let nan = f64::NAN;
        for (i, p) in self.panels.iter().enumerate() {
            for se in &p.series {
                let m = serde_json::to_value(se.mark).expect("a mark serialises");
                let m = m.as_str().unwrap_or_default();
                for &q in &se.points {
                    row(i, p, &se.name, "data", m, q);
                }
            }
            for g in &p.guides {
                let l = g.label();
                match g {
                    Guide::V { x, .. } => row(i, p, l, "guide", "vline", (*x, nan)),
                    Guide::H { y, .. } => row(i, p, l, "guide", "hline", (nan, *y)),
                    Guide::PaperV { x, .. } => row(i, p, l, "paper", "vline", (*x, nan)),
                    Guide::PaperH { y, .. } => row(i, p, l, "paper", "hline", (nan, *y)),
                    Guide::Band { x0, x1, .. } => {
                        row(i, p, l, "guide", "vband", (*x0, nan));
                        row(i, p, l, "guide", "vband", (*x1, nan));
                    }
                    Guide::HBand { y0, y1, .. } => {
                        row(i, p, l, "guide", "hband", (nan, *y0));
                        row(i, p, l, "guide", "hband", (nan, *y1));
                    }
                }
            }
        }
        Table::new()
            .u64("panel", "1", cols.0)
            .str("panel_title", cols.1)
            .str("x_label", cols.2)
            .str("y_label", cols.3)
            .str("series", series)
            .str("kind", kind)
            .str("mark", mark)
            .f64("x", "1", x)
            .f64("y", "1", y)
            .describe(&[
                ("panel", "panel index, left to right, top to bottom (0-based)"),
                ("series", "the legend label (NULL: a series without one, e.g. a fit drawn with its data)"),
                ("kind", "data (a plotted point), guide (our reference line or span), paper (the paper's reference value)"),
                ("mark", "how it is drawn: circle, square, triangle, cross, line, dashed; vline, hline, vband, hband"),
                ("x", "abscissa, in the panel's x_label (NULL for a horizontal guide)"),
                ("y", "ordinate, in the panel's y_label (NULL for a vertical guide)"),
            ])
    }

    fn size(&self, k: u32) -> (u32, u32) {
        let (rows, cols) = self.grid();
        (
            PANEL.0 * cols as u32 * k,
            (PANEL.1 * rows as u32 + self.legend_height()) * k,
        )
    }

    pub fn svg(&self) -> Result<String, PlotError> {
        font();
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size(1)).into_drawing_area();
            self.draw(&root, 1)?;
        }
        Ok(s)
    }

    pub fn png(&self) -> Result<Vec<u8>, PlotError> {
        font();
        let (w, h) = self.size(PNG_SCALE);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            self.draw(&root, PNG_SCALE)?;
        }
        let mut out = Vec::new();
        let err = |e: png::EncodingError| PlotError::Png(self.id.clone(), e.to_string());
        {
            let mut enc = png::Encoder::new(&mut out, w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            // 72 dpi × the scale: viewers show the PNG at the SVG's size.
            enc.set_pixel_dims(Some(png::PixelDimensions {
                xppu: 2835 * PNG_SCALE,
                yppu: 2835 * PNG_SCALE,
                unit: png::Unit::Meter,
            }));
            let mut wr = enc.write_header().map_err(err)?;
            wr.write_image_data(&buf).map_err(err)?;
        }
        Ok(out)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        k: u32,
    ) -> Result<(), PlotError> {
        let e = |m: String| PlotError::Draw(self.id.clone(), m);
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let (rows, cols) = self.grid();
        let (grid, legend) = root.split_vertically(PANEL.1 * rows as u32 * k);
        let areas = grid.split_evenly((rows, cols));
        let (_, guide_labels) = self.legend();
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, k, &guide_labels).map_err(e)?;
        }
        draw_legend(&legend, &self.legend_rows(), k).map_err(e)?;
        root.present().map_err(|x| e(x.to_string()))
    }
}

/// The shared legend, below the panels: swatches in each entry's own style.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[Vec<(String, Swatch, u32)>],
    k: u32,
) -> Result<(), String> {
    let s = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let ki = k as i32;
    for (r, row) in rows.iter().enumerate() {
        let y = ((6 + r as u32 * LEGEND_ROW + LEGEND_ROW / 2) * k) as i32;
        let mut x = (12 * k) as i32;
        for (label, sw, w) in row {
            let (x0, x1) = (x, x + SWATCH as i32 * ki);
            match sw {
                Swatch::Data {
                    mark,
                    color: c,
                    hollow,
                } => {
                    let col = color(*c);
                    let mid = (x0 + x1) / 2;
                    let z = 4 * ki;
                    match mark {
                        Mark::Line => area
                            .draw(&PathElement::new(
                                vec![(x0, y), (x1, y)],
                                col.stroke_width(2 * k),
                            ))
                            .map_err(s)?,
                        Mark::Dashed => {
                            for d in [(0, 8), (13, 21)] {
                                area.draw(&PathElement::new(
                                    vec![(x0 + d.0 * ki, y), (x0 + d.1 * ki, y)],
                                    col.stroke_width(2 * k),
                                ))
                                .map_err(s)?;
                            }
                        }
                        m => {
                            draw_marker(area, *m, (mid, y), z as u32, col, *hollow, k).map_err(s)?
                        }
                    }
                }
                Swatch::Guide { color: c, band } => {
                    if *band {
                        area.draw(&Rectangle::new(
                            [(x0, y - 5 * ki), (x1, y + 5 * ki)],
                            BAND.mix(0.6).filled(),
                        ))
                        .map_err(s)?;
                    } else {
                        for d in [(0, 6), (10, 16), (20, 26)] {
                            area.draw(&PathElement::new(
                                vec![(x0 + d.0 * ki, y), (x0 + d.1 * ki, y)],
                                GUIDES[c % GUIDES.len()].stroke_width(k),
                            ))
                            .map_err(s)?;
                        }
                    }
                }
                Swatch::Paper => {
                    for d in (0..SWATCH as i32).step_by(5) {
                        area.draw(&PathElement::new(
                            vec![(x0 + d * ki, y), (x0 + (d + 2) * ki, y)],
                            PAPER.stroke_width(2 * k),
                        ))
                        .map_err(s)?;
                    }
                }
            }
            rich(
                area,
                label,
                (x1 + 8 * ki, y),
                LEGEND_FONT * k as f64,
                Anchor::Left,
                false,
                &BLACK,
            )
            .map_err(s)?;
            x += (*w * k) as i32;
        }
    }
    Ok(())
}

/// A marker at a pixel position: filled, or its outline only.
fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mark: Mark,
    (x, y): (i32, i32),
    z: u32,
    col: RGBColor,
    hollow: bool,
    k: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = if hollow {
        col.stroke_width(k)
    } else {
        col.filled()
    };
    let zi = z as i32;
    match mark {
        Mark::Square => area.draw(&Rectangle::new([(x - zi, y - zi), (x + zi, y + zi)], style)),
        Mark::Triangle => {
            // TriangleMarker fills whatever its style: the outline is drawn as a path.
            let r = (z + k) as f64;
            let pts: Vec<(i32, i32)> = [-90.0f64, 30.0, 150.0, -90.0]
                .iter()
                .map(|a| {
                    let a = a.to_radians();
                    (
                        x + (r * a.cos()).round() as i32,
                        y + (r * a.sin()).round() as i32,
                    )
                })
                .collect();
            if hollow {
                area.draw(&PathElement::new(pts, col.stroke_width(k)))
            } else {
                area.draw(&Polygon::new(pts, col.filled()))
            }
        }
        Mark::Cross => area.draw(&Cross::new((x, y), z, col.stroke_width(k))),
        Mark::Circle | Mark::Line | Mark::Dashed => area.draw(&Circle::new((x, y), z, style)),
    }
}

/// Where a text's anchor point sits on it.
#[derive(Clone, Copy, PartialEq)]
enum Anchor {
    Left,
    Center,
}

/// A label's pieces: plain text, subscripts (`_J`, `_{max}`) and superscripts (`^∞`,
/// `^{max}`, `^-4`), as the figures write them.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Script {
    Normal,
    Sub,
    Sup,
}

fn runs(text: &str) -> Vec<(String, Script)> {
    let chars: Vec<char> = text.chars().collect();
    let mut out: Vec<(String, Script)> = Vec::new();
    let mut push = |t: String, sc: Script| {
        if t.is_empty() {
            return;
        }
        match out.last_mut() {
            Some((last, s)) if *s == sc => last.push_str(&t),
            _ => out.push((t, sc)),
        }
    };
    let word = |c: char| c.is_alphanumeric();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let script = match c {
            '_' => Script::Sub,
            '^' => Script::Sup,
            _ => Script::Normal,
        };
        // A mark after a word of three or more letters is part of an identifier
        // (`phi_c`, `eq:scalejamming_cr`), not a symbol's index (`t_c`, `φ_max`, `f_NR`).
        let word_before = chars[..i].iter().rev().take_while(|c| word(**c)).count();
        if script == Script::Normal || i + 1 >= chars.len() || word_before > 2 {
            push(c.to_string(), Script::Normal);
            i += 1;
            continue;
        }
        let mut j = i + 1;
        let piece: String = if chars[j] == '{' {
            let close = chars[j..].iter().position(|&c| c == '}').map(|p| j + p);
            match close {
                Some(e) => {
                    let t = chars[j + 1..e].iter().collect();
                    j = e + 1;
                    t
                }
                None => {
                    push(c.to_string(), Script::Normal);
                    i += 1;
                    continue;
                }
            }
        } else {
            let from = j;
            if script == Script::Sup && matches!(chars[j], '-' | '−' | '+') {
                j += 1;
            }
            while j < chars.len() && word(chars[j]) {
                j += 1;
            }
            if j == from {
                // One symbol (∞, *) after the mark.
                j += 1;
            }
            chars[from..j].iter().collect()
        };
        push(piece, script);
        i = j;
    }
    out
}

/// A label as HTML, escaped by `esc`, its indices as `<sub>` and `<sup>`.
pub fn html(text: &str, esc: impl Fn(&str) -> String) -> String {
    runs(text)
        .into_iter()
        .map(|(t, sc)| match sc {
            Script::Normal => esc(&t),
            Script::Sub => format!("<sub>{}</sub>", esc(&t)),
            Script::Sup => format!("<sup>{}</sup>", esc(&t)),
        })
        .collect()
}

/// A label as plain text (the marks removed): for widths and for text-only readers.
pub fn plain(text: &str) -> String {
    runs(text).into_iter().map(|r| r.0).collect()
}

/// Draws a label with real subscripts and superscripts (smaller, shifted), anchored at
/// `at` (vertically centred); `vertical` writes it bottom to top (a y axis).
fn rich<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    size: f64,
    anchor: Anchor,
    vertical: bool,
    col: &RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let pieces: Vec<(String, f64, f64)> = runs(text)
        .into_iter()
        .map(|(t, sc)| match sc {
            Script::Normal => (t, size, 0.0),
            Script::Sub => (t, 0.72 * size, 0.28 * size),
            Script::Sup => (t, 0.72 * size, -0.38 * size),
        })
        .collect();
    let widths: Vec<i32> = pieces
        .iter()
        .map(|(t, z, _)| {
            area.estimate_text_size(t, &TextStyle::from(("sans-serif", *z).into_font()))
                .map(|(w, _)| w as i32)
        })
        .collect::<Result<_, _>>()?;
    let total: i32 = widths.iter().sum();
    let mut pos = match anchor {
        Anchor::Left => 0,
        Anchor::Center => -total / 2,
    };
    for ((t, z, shift), w) in pieces.iter().zip(widths) {
        let style = TextStyle::from(("sans-serif", *z).into_font())
            .color(col)
            .pos(Pos::new(HPos::Left, VPos::Center));
        let (x, y) = if vertical {
            (at.0 + *shift as i32, at.1 - pos)
        } else {
            (at.0 + pos, at.1 + *shift as i32)
        };
        let style = if vertical {
            style.transform(FontTransform::Rotate270)
        } else {
            style
        };
        area.draw(&Text::new(t.clone(), (x, y), style))?;
        pos += w;
    }
    Ok(())
}

/// The data range of one axis, widened by the guides, padded by 4 %, in log10 when log.
fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        let v = if log { v.log10() } else { v };
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        let d = if log { 0.5 } else { 0.05 * lo.abs().max(1e-3) };
        (lo, hi) = (lo - d, hi + d);
    }
    let data_lo = lo;
    let pad = 0.04 * (hi - lo);
    let (mut lo, hi) = (lo - pad, hi + pad);
    if log {
        // plotters labels a log axis from its first power of ten up: when that lies above
        // the smallest value, start the axis at the power of ten below, if that costs at
        // most half the data's span, so the lowest decade is labelled too.
        if lo.ceil() > data_lo && lo - lo.floor() <= 0.5 * (hi - lo) {
            lo = lo.floor();
        }
        (10f64.powf(lo), 10f64.powf(hi))
    } else {
        (lo, hi)
    }
}

fn draw_panel<DB: DrawingBackend>(
    p: &Panel,
    area: &DrawingArea<DB, Shift>,
    k: u32,
    guide_labels: &[String],
) -> Result<(), String> {
    let pts = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|q| p.drawable(*q))
    };
    let xs = pts()
        .map(|q| q.0)
        .chain(p.guides.iter().flat_map(|g| match g {
            Guide::V { x, .. } | Guide::PaperV { x, .. } => vec![*x],
            Guide::Band { x0, x1, .. } => vec![*x0, *x1],
            Guide::H { .. } | Guide::HBand { .. } | Guide::PaperH { .. } => vec![],
        }));
    let ys = pts()
        .map(|q| q.1)
        .chain(p.guides.iter().flat_map(|g| match g {
            Guide::H { y, .. } | Guide::PaperH { y, .. } => vec![*y],
            Guide::HBand { y0, y1, .. } => vec![*y0, *y1],
            _ => vec![],
        }));
    let xr = p.x_range.unwrap_or_else(|| range(xs, p.x_log));
    let yr = p.y_range.unwrap_or_else(|| range(ys, p.y_log));
    let guide_in = |g: &Guide| match g {
        Guide::V { x, .. } | Guide::PaperV { x, .. } => *x >= xr.0 && *x <= xr.1,
        Guide::H { y, .. } | Guide::PaperH { y, .. } => *y >= yr.0 && *y <= yr.1,
        _ => true,
    };
    let p = &Panel {
        guides: p.guides.iter().filter(|g| guide_in(g)).cloned().collect(),
        ..p.clone()
    };
    let d = Draw { k, guide_labels };
    match (p.x_log, p.y_log) {
        (false, false) => d.chart(p, area, xr.0..xr.1, yr.0..yr.1, xr, yr),
        (false, true) => d.chart(p, area, xr.0..xr.1, (yr.0..yr.1).log_scale(), xr, yr),
        (true, false) => d.chart(p, area, (xr.0..xr.1).log_scale(), yr.0..yr.1, xr, yr),
        (true, true) => d.chart(
            p,
            area,
            (xr.0..xr.1).log_scale(),
            (yr.0..yr.1).log_scale(),
            xr,
            yr,
        ),
    }
}

/// How a panel is drawn: the scale (pixels per SVG pixel) and the figure's guide colours.
struct Draw<'a> {
    k: u32,
    guide_labels: &'a [String],
}

impl Draw<'_> {
    fn px(&self, v: u32) -> u32 {
        v * self.k
    }

    fn font(&self, size: f64) -> f64 {
        size * self.k as f64
    }

    fn guide_color(&self, label: &str) -> RGBColor {
        let i = self
            .guide_labels
            .iter()
            .position(|l| l == label)
            .unwrap_or(0);
        GUIDES[i % GUIDES.len()]
    }

    #[allow(clippy::too_many_arguments)]
    fn chart<DB, X, Y>(
        &self,
        p: &Panel,
        area: &DrawingArea<DB, Shift>,
        x: X,
        y: Y,
        xr: (f64, f64),
        yr: (f64, f64),
    ) -> Result<(), String>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64> + Ranged<ValueType = f64>,
        Y::CoordDescType: ValueFormatter<f64> + Ranged<ValueType = f64>,
    {
        let s = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (k, ki) = (self.k, self.k as i32);
        let (w, _) = area.dim_in_pixel();
        // The title, typeset, above the chart.
        rich(
            area,
            &p.title,
            ((w / 2) as i32, 14 * ki),
            self.font(15.0),
            Anchor::Center,
            false,
            &BLACK,
        )
        .map_err(s)?;
        let mut c = ChartBuilder::on(area)
            .margin(self.px(12))
            .margin_top(self.px(30))
            .x_label_area_size(self.px(44))
            .y_label_area_size(self.px(66))
            .build_cartesian_2d(x, y)
            .map_err(s)?;
        c.configure_mesh()
            .label_style(("sans-serif", self.font(13.0)))
            .x_label_formatter(&axis_format(xr, p.x_log))
            .y_label_formatter(&axis_format(yr, p.y_log))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .axis_style(BLACK.stroke_width(k))
            .set_all_tick_mark_size(self.px(5))
            .draw()
            .map_err(s)?;
        // Axis titles, typeset, centred on the plotting area.
        let (px, py) = c.plotting_area().get_pixel_range();
        let (ox, oy) = area.get_base_pixel();
        let mid_x = (px.start + px.end) / 2 - ox;
        let mid_y = (py.start + py.end) / 2 - oy;
        rich(
            area,
            &p.x_label,
            (mid_x, py.end - oy + 32 * ki),
            self.font(15.0),
            Anchor::Center,
            false,
            &BLACK,
        )
        .map_err(s)?;
        rich(
            area,
            &p.y_label,
            (20 * ki, mid_y),
            self.font(15.0),
            Anchor::Center,
            true,
            &BLACK,
        )
        .map_err(s)?;
        let grey = RGBColor(90, 90, 90);
        for g in &p.guides {
            let col = self.guide_color(g.label());
            let style = ShapeStyle::from(&col).stroke_width(k);
            let paper = ShapeStyle::from(&PAPER).stroke_width(2 * k);
            let dash = |a: u32, b: u32| (self.px(a), self.px(b));
            match g {
                Guide::V { x, .. } => {
                    let (a, b) = dash(6, 4);
                    c.draw_series(DashedLineSeries::new([(*x, yr.0), (*x, yr.1)], a, b, style))
                        .map_err(s)?;
                }
                Guide::H { y, .. } => {
                    let (a, b) = dash(6, 4);
                    c.draw_series(DashedLineSeries::new([(xr.0, *y), (xr.1, *y)], a, b, style))
                        .map_err(s)?;
                }
                Guide::PaperV { x, .. } => {
                    let (a, b) = dash(2, 3);
                    c.draw_series(DashedLineSeries::new([(*x, yr.0), (*x, yr.1)], a, b, paper))
                        .map_err(s)?;
                }
                Guide::PaperH { y, .. } => {
                    let (a, b) = dash(2, 3);
                    c.draw_series(DashedLineSeries::new([(xr.0, *y), (xr.1, *y)], a, b, paper))
                        .map_err(s)?;
                }
                Guide::Band { x0, x1, .. } => {
                    c.draw_series(std::iter::once(Rectangle::new(
                        [(*x0, yr.0), (*x1, yr.1)],
                        BAND.mix(0.35).filled(),
                    )))
                    .map_err(s)?;
                }
                Guide::HBand { y0, y1, .. } => {
                    c.draw_series(std::iter::once(Rectangle::new(
                        [(xr.0, *y0), (xr.1, *y1)],
                        BAND.mix(0.35).filled(),
                    )))
                    .map_err(s)?;
                }
            }
        }
        for se in &p.series {
            let pts: Vec<(f64, f64)> = se
                .points
                .iter()
                .copied()
                .filter(|q| p.drawable(*q))
                .collect();
            if pts.is_empty() {
                continue;
            }
            let col = color(se.color);
            let z = se.size * k;
            match se.mark {
                Mark::Line => {
                    c.draw_series(LineSeries::new(pts, col.stroke_width(2 * k)))
                        .map_err(s)?;
                }
                Mark::Dashed => {
                    c.draw_series(DashedLineSeries::new(
                        pts,
                        self.px(7),
                        self.px(5),
                        col.stroke_width(2 * k),
                    ))
                    .map_err(s)?;
                }
                m => {
                    // Markers in pixels on the plotting area (clipped to it), so that open
                    // and filled ones share one drawing routine with the legend's.
                    let plot = c.plotting_area();
                    let pixels = plot.strip_coord_spec();
                    let (bx, by) = pixels.get_base_pixel();
                    for q in pts {
                        let at = plot.map_coordinate(&q);
                        draw_marker(&pixels, m, (at.0 - bx, at.1 - by), z, col, se.hollow, k)
                            .map_err(s)?;
                    }
                }
            }
        }
        if p.points() == 0 {
            let mid = c.backend_coord(&(xr.0, yr.1));
            let (ox, oy) = area.get_base_pixel();
            area.draw(&Text::new(
                "no data at this scene",
                (mid.0 - ox + 20 * ki, mid.1 - oy + 30 * ki),
                ("sans-serif", self.font(15.0)).into_font().color(&grey),
            ))
            .map_err(s)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig() -> Figure {
        let mut a = Panel::new("p vs φ", "φ", "p").log_y();
        a.push(Series::new(
            "loading",
            vec![(0.64, 1e-5), (0.7, 1e-2), (0.8, 5e-2)],
            Mark::Circle,
            0,
        ));
        a.push(Series::new(
            "line",
            vec![(0.64, 2e-5), (0.8, 4e-2)],
            Mark::Line,
            1,
        ));
        a.push(Series::new(
            "",
            vec![(0.7, -1.0), (f64::NAN, 1.0)],
            Mark::Square,
            2,
        ));
        a.guide(Guide::V {
            x: 0.656,
            label: "φ_c = 0.656".into(),
        });
        a.guide(Guide::Band {
            x0: 0.656,
            x1: 0.67,
            label: "J".into(),
        });
        let mut b = Panel::new("empty", "x", "y");
        b.guide(Guide::H {
            y: 6.0,
            label: "C* = 6".into(),
        });
        Figure {
            id: "t".into(),
            title: "t".into(),
            caption: String::new(),
            panels: vec![a, b],
            cols: 2,
        }
    }

    #[test]
    fn svg_and_png_render_deterministically() {
        let f = fig();
        let (s1, s2) = (f.svg().unwrap(), f.svg().unwrap());
        assert_eq!(s1, s2);
        assert!(
            s1.starts_with("<svg")
                && s1.contains("loading")
                && s1.contains("no data at this scene")
        );
        let (p1, p2) = (f.png().unwrap(), f.png().unwrap());
        assert_eq!(p1, p2);
        assert_eq!(&p1[1..4], b"PNG");
        // IHDR width and height: two panels side by side and the shared legend below
        // them, at twice the SVG's pixels.
        let (w, h) = f.svg_size();
        assert_eq!(w, 2 * PANEL.0);
        assert!(h > PANEL.1, "a legend band below the panels");
        assert_eq!(
            u32::from_be_bytes(p1[16..20].try_into().unwrap()),
            w * PNG_SCALE
        );
        assert_eq!(
            u32::from_be_bytes(p1[20..24].try_into().unwrap()),
            h * PNG_SCALE
        );
        // One legend for the figure: every label once, in its own style.
        let (entries, _) = f.legend();
        let labels: Vec<&str> = entries.iter().map(|e| e.0.as_str()).collect();
        assert_eq!(labels, ["φ_c = 0.656", "J", "loading", "line", "C* = 6"]);
        assert!(matches!(
            entries[2].1,
            Swatch::Data {
                mark: Mark::Circle,
                ..
            }
        ));
        // The data table holds every point and guide.
        let t = f.table();
        assert_eq!(t.rows(), 3 + 2 + 2 + 1 + 2 + 1);
    }

    #[test]
    fn undrawable_points_are_left_out() {
        let f = fig();
        // Negative and NaN points on a log axis are not drawable.
        assert_eq!(f.panels[0].points(), 5);
        assert_eq!(f.panels[1].points(), 0);
    }

    #[test]
    fn ranges_pad_and_survive_degenerate_data() {
        let (lo, hi) = range([1.0, 1.0].into_iter(), false);
        assert!(lo < 1.0 && hi > 1.0);
        let (lo, hi) = range([1e-4, 1e-2, -1.0].into_iter(), true);
        assert!(lo < 1e-4 && lo > 5e-5 && hi > 1e-2 && hi < 2e-2);
        assert_eq!(range(std::iter::empty(), false), (-0.04, 1.04));
        // Data from 1.9e8: the axis starts at 1e8 so that 2e8…9e8 get labels.
        let (lo, _) = range([1.9e8, 3.2e9].into_iter(), true);
        assert!((lo / 1e8 - 1.0).abs() < 1e-12, "{lo}");
        // From 9e-3 to 1.2e-2 the decade below would be most of the axis: not moved.
        let (lo, _) = range([9e-3, 1.2e-2].into_iter(), true);
        assert!(lo > 8e-3, "{lo}");
    }

    #[test]
    fn log_axes_label_one_two_three_and_five_only() {
        let f = axis_format((1e8, 4e9), true);
        let shown: Vec<String> = [1e8, 2e8, 3e8, 4e8, 5e8, 7e8, 9e8, 1e9, 2e9]
            .iter()
            .map(&f)
            .collect();
        assert_eq!(
            shown,
            ["1e8", "2e8", "3e8", "", "5e8", "", "", "1e9", "2e9"]
        );
    }

    #[test]
    fn indices_are_typeset_and_identifiers_are_not() {
        use Script::*;
        let r = |t: &str| runs(t);
        assert_eq!(
            r("φ_J(0.82)"),
            [
                ("φ".into(), Normal),
                ("J".into(), Sub),
                ("(0.82)".into(), Normal)
            ]
        );
        assert_eq!(r("f_NR"), [("f".to_string(), Normal), ("NR".into(), Sub)]);
        assert_eq!(
            r("(τ/p)^max"),
            [("(τ/p)".to_string(), Normal), ("max".into(), Sup)]
        );
        assert_eq!(
            r("φ_J^∞ at 10^-4"),
            [
                ("φ".to_string(), Normal),
                ("J".into(), Sub),
                ("∞".into(), Sup),
                (" at 10".into(), Normal),
                ("-4".into(), Sup)
            ]
        );
        assert_eq!(
            r("^{100}φ_J"),
            [
                ("100".to_string(), Sup),
                ("φ".into(), Normal),
                ("J".into(), Sub)
            ]
        );
        assert_eq!(
            r("eq:scalejamming_cr"),
            [("eq:scalejamming_cr".to_string(), Normal)]
        );
        assert_eq!(r("phi_c"), [("phi_c".to_string(), Normal)]);
        assert_eq!(plain("ξ_x/L_x"), "ξx/Lx");
        assert_eq!(
            html("ε̇·t_c < 1", |t| t.replace('<', "&lt;")),
            "ε̇·t<sub>c</sub> &lt; 1"
        );
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick(9.9999999e-5), "1e-4");
        assert_eq!(tick(0.65578), "0.656");
        assert_eq!(tick(2.5e-6), "2.5e-6");
        assert_eq!(tick(0.1), "0.1");
        assert_eq!(tick(1500.0), "1500");
        assert_eq!(tick(-0.002), "-0.002");
        assert_eq!(tick(2.78e-17), "0");
    }

    #[test]
    fn linear_ticks_resolve_their_spacing() {
        let f = axis_format((0.6555, 0.6595), false);
        assert_eq!(
            (f(&0.6585), f(&0.659), f(&0.6595)),
            ("0.6585".into(), "0.659".into(), "0.6595".into())
        );
        let f = axis_format((-0.3, 0.3), false);
        assert_eq!((f(&-2.78e-17), f(&0.1)), ("0".into(), "0.1".into()));
    }

    #[test]
    fn fixed_ranges_leave_outside_points_out() {
        let mut p = Panel::new("", "", "");
        p.push(Series::new(
            "",
            vec![(0.0, 0.0), (2.0, 0.0), (0.5, 9.0)],
            Mark::Circle,
            0,
        ));
        p.x_range = Some((-1.0, 1.0));
        p.y_range = Some((-1.0, 1.0));
        assert_eq!(p.points(), 1);
    }
}
