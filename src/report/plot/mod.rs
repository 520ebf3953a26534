//! Figures as data, drawn by plotters into SVG and PNG.
//!
//! A figure builder (in `figures`) only decides what to show: panels with series, reference
//! lines and shaded spans. Everything about drawing — ranges, log axes, markers, legends, the
//! font — lives here, so all figures look alike and a builder can be tested on its data.
//! The output bytes depend only on the figure (no timestamps, fixed font), so a report
//! stage's objects are content-addressed like any other.

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

use crate::pipeline::table::Table;

mod axes;
mod legend;
mod style;
mod text;

use axes::draw_panel;
use legend::draw_legend;
use style::font;

pub use style::color;
pub use text::{html, plain};

/// Panel size in SVG pixels; the PNG is drawn at [`PNG_SCALE`] times this.
pub const PANEL: (u32, u32) = (560, 420);
/// At most this many panels side by side: the report page's body is 1200 px wide, so two
/// panels show at their own size, where three were shrunk to 6–9 px text.
pub const MAX_COLS: usize = 2;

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
    /// Vertical error bars: the points come in pairs (x, y − e), (x, y + e).
    ErrorBar,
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

impl Figure {
    fn grid(&self) -> (usize, usize) {
        let cols = self.cols.clamp(1, self.panels.len().clamp(1, MAX_COLS));
        (self.panels.len().div_ceil(cols).max(1), cols)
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
                ("panel_title", "the panel's title"),
                ("x_label", "the panel's x axis label (the quantity and its unit)"),
                ("y_label", "the panel's y axis label (the quantity and its unit)"),
                ("series", "the legend label (NULL: a series without one, e.g. a fit drawn with its data)"),
                ("kind", "data (a plotted point), guide (our reference line or span), paper (the paper's reference value)"),
                ("mark", "how it is drawn: circle, square, triangle, cross, line, dashed, errorbar (rows in pairs: the bar's lower and upper end); vline, hline, vband, hband"),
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
            self.draw(&root, 1, true)?;
        }
        Ok(text::tspans(&s))
    }

    pub fn png(&self) -> Result<Vec<u8>, PlotError> {
        font();
        let (w, h) = self.size(PNG_SCALE);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            self.draw(&root, PNG_SCALE, false)?;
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
        svg: bool,
    ) -> Result<(), PlotError> {
        let e = |m: String| PlotError::Draw(self.id.clone(), m);
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let (rows, cols) = self.grid();
        let (grid, legend) = root.split_vertically(PANEL.1 * rows as u32 * k);
        let areas = grid.split_evenly((rows, cols));
        let (_, styles) = self.legend();
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, k, svg, &styles).map_err(e)?;
        }
        draw_legend(&legend, &self.legend_rows(), k, svg).map_err(e)?;
        root.present().map_err(|x| e(x.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::legend::Swatch;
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
