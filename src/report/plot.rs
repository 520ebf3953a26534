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
use serde::Serialize;

/// Panel size in pixels (PNG and SVG alike).
pub const PANEL: (u32, u32) = (560, 420);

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
    /// Marker size in pixels (the paper: small symbols loading, big ones unloading).
    pub size: u32,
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
        }
    }
    pub fn size(mut self, s: u32) -> Series {
        self.size = s;
        self
    }
}

/// Reference lines and spans, each drawn from our own values and labelled.
#[derive(Clone, Debug, Serialize)]
pub enum Guide {
    V { x: f64, label: String },
    H { y: f64, label: String },
    Band { x0: f64, x1: f64, label: String },
    HBand { y0: f64, y1: f64, label: String },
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
    pub legend: Corner,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum Corner {
    #[default]
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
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
    pub fn legend_at(mut self, c: Corner) -> Panel {
        self.legend = c;
        self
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

impl Figure {
    fn size(&self) -> (u32, u32) {
        let cols = self.cols.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        (PANEL.0 * cols as u32, PANEL.1 * rows as u32)
    }

    pub fn svg(&self) -> Result<String, PlotError> {
        font();
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size()).into_drawing_area();
            self.draw(&root)?;
        }
        Ok(s)
    }

    pub fn png(&self) -> Result<Vec<u8>, PlotError> {
        font();
        let (w, h) = self.size();
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            self.draw(&root)?;
        }
        let mut out = Vec::new();
        let err = |e: png::EncodingError| PlotError::Png(self.id.clone(), e.to_string());
        {
            let mut enc = png::Encoder::new(&mut out, w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut wr = enc.write_header().map_err(err)?;
            wr.write_image_data(&buf).map_err(err)?;
        }
        Ok(out)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let e = |m: String| PlotError::Draw(self.id.clone(), m);
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let cols = self.cols.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area).map_err(e)?;
        }
        root.present().map_err(|x| e(x.to_string()))
    }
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

fn draw_panel<DB: DrawingBackend>(p: &Panel, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let pts = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|q| p.drawable(*q))
    };
    let xs = pts()
        .map(|q| q.0)
        .chain(p.guides.iter().flat_map(|g| match g {
            Guide::V { x, .. } => vec![*x],
            Guide::Band { x0, x1, .. } => vec![*x0, *x1],
            Guide::H { .. } | Guide::HBand { .. } => vec![],
        }));
    let ys = pts()
        .map(|q| q.1)
        .chain(p.guides.iter().flat_map(|g| match g {
            Guide::H { y, .. } => vec![*y],
            Guide::HBand { y0, y1, .. } => vec![*y0, *y1],
            _ => vec![],
        }));
    let xr = p.x_range.unwrap_or_else(|| range(xs, p.x_log));
    let yr = p.y_range.unwrap_or_else(|| range(ys, p.y_log));
    let guide_in = |g: &Guide| match g {
        Guide::V { x, .. } => *x >= xr.0 && *x <= xr.1,
        Guide::H { y, .. } => *y >= yr.0 && *y <= yr.1,
        _ => true,
    };
    let p = &Panel {
        guides: p.guides.iter().filter(|g| guide_in(g)).cloned().collect(),
        ..p.clone()
    };
    match (p.x_log, p.y_log) {
        (false, false) => chart(p, area, xr.0..xr.1, yr.0..yr.1, xr, yr),
        (false, true) => chart(p, area, xr.0..xr.1, (yr.0..yr.1).log_scale(), xr, yr),
        (true, false) => chart(p, area, (xr.0..xr.1).log_scale(), yr.0..yr.1, xr, yr),
        (true, true) => chart(
            p,
            area,
            (xr.0..xr.1).log_scale(),
            (yr.0..yr.1).log_scale(),
            xr,
            yr,
        ),
    }
}

fn chart<DB, X, Y>(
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
    let mut c = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)
        .map_err(s)?;
    c.configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .x_label_formatter(&axis_format(xr, p.x_log))
        .y_label_formatter(&axis_format(yr, p.y_log))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(s)?;
    let grey = RGBColor(90, 90, 90);
    let mut labelled = false;
    // Reference lines and spans go into the legend with their values, never as loose text.
    for (k, g) in p.guides.iter().enumerate() {
        let col = GUIDES[k % GUIDES.len()];
        let style = ShapeStyle::from(&col).stroke_width(1);
        let (anno, label, band) = match g {
            Guide::V { x, label } => (
                c.draw_series(DashedLineSeries::new([(*x, yr.0), (*x, yr.1)], 6, 4, style))
                    .map_err(s)?,
                label,
                false,
            ),
            Guide::H { y, label } => (
                c.draw_series(DashedLineSeries::new([(xr.0, *y), (xr.1, *y)], 6, 4, style))
                    .map_err(s)?,
                label,
                false,
            ),
            Guide::Band { x0, x1, label } => (
                c.draw_series(std::iter::once(Rectangle::new(
                    [(*x0, yr.0), (*x1, yr.1)],
                    BAND.mix(0.35).filled(),
                )))
                .map_err(s)?,
                label,
                true,
            ),
            Guide::HBand { y0, y1, label } => (
                c.draw_series(std::iter::once(Rectangle::new(
                    [(xr.0, *y0), (xr.1, *y1)],
                    BAND.mix(0.35).filled(),
                )))
                .map_err(s)?,
                label,
                true,
            ),
        };
        if !label.is_empty() {
            labelled = true;
            anno.label(label.clone()).legend(
                move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                    if band {
                        Rectangle::new([(x, y - 5), (x + 18, y + 5)], BAND.mix(0.6).filled())
                            .into_dyn()
                    } else {
                        PathElement::new(
                            vec![(x, y), (x + 5, y), (x + 8, y), (x + 13, y)],
                            ShapeStyle::from(&col).stroke_width(2),
                        )
                        .into_dyn()
                    }
                },
            );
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
        let z = se.size as i32;
        let anno = match se.mark {
            Mark::Line => c
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))
                .map_err(s)?,
            Mark::Dashed => c
                .draw_series(DashedLineSeries::new(pts, 7, 5, col.stroke_width(2)))
                .map_err(s)?,
            Mark::Circle => c
                .draw_series(
                    pts.into_iter()
                        .map(|q| Circle::new(q, se.size, col.filled())),
                )
                .map_err(s)?,
            Mark::Square => c
                .draw_series(pts.into_iter().map(|q| {
                    EmptyElement::at(q) + Rectangle::new([(-z, -z), (z, z)], col.filled())
                }))
                .map_err(s)?,
            Mark::Triangle => c
                .draw_series(
                    pts.into_iter()
                        .map(|q| TriangleMarker::new(q, se.size + 1, col.filled())),
                )
                .map_err(s)?,
            Mark::Cross => c
                .draw_series(
                    pts.into_iter()
                        .map(|q| Cross::new(q, se.size, col.stroke_width(1))),
                )
                .map_err(s)?,
        };
        if !se.name.is_empty() {
            labelled = true;
            let mark = se.mark;
            anno.label(se.name.clone()).legend(
                move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                    match mark {
                        Mark::Line | Mark::Dashed => {
                            PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                                .into_dyn()
                        }
                        Mark::Square => {
                            Rectangle::new([(x + 5, y - 4), (x + 13, y + 4)], col.filled())
                                .into_dyn()
                        }
                        Mark::Triangle => {
                            TriangleMarker::new((x + 9, y), 5, col.filled()).into_dyn()
                        }
                        Mark::Cross => Cross::new((x + 9, y), 4, col.stroke_width(1)).into_dyn(),
                        Mark::Circle => Circle::new((x + 9, y), 4, col.filled()).into_dyn(),
                    }
                },
            );
        }
    }
    if p.points() == 0 {
        let mid = c.backend_coord(&(xr.0, yr.1));
        area.draw(&Text::new(
            "no data at this scene",
            (mid.0 + 20, mid.1 + 30),
            ("sans-serif", 15).into_font().color(&grey),
        ))
        .map_err(s)?;
    }
    if labelled {
        let pos = match p.legend {
            Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
            Corner::UpperRight => SeriesLabelPosition::UpperRight,
            Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
            Corner::LowerRight => SeriesLabelPosition::LowerRight,
        };
        c.configure_series_labels()
            .position(pos)
            .label_font(("sans-serif", 12))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(s)?;
    }
    Ok(())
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
        // IHDR width and height: two panels side by side.
        assert_eq!(
            u32::from_be_bytes(p1[16..20].try_into().unwrap()),
            2 * PANEL.0
        );
        assert_eq!(u32::from_be_bytes(p1[20..24].try_into().unwrap()), PANEL.1);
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
