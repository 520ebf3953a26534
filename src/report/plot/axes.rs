//! One panel: its ranges, its axes and tick labels, its series, guides and spans.

use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::legend::GuideStyles;
use super::style::{dashes, draw_marker, error_bar, polyline, BAND, GUIDES, PAPER};
use super::text::{rich, Anchor};
use super::*;

/// A tick label: three significant digits, powers of ten as 1e-4.
pub(super) fn tick(v: f64) -> String {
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
pub(super) fn axis_format(range: (f64, f64), log: bool) -> Box<dyn Fn(&f64) -> String> {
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

/// The data range of one axis, widened by the guides, padded by 4 %, in log10 when log.
pub(super) fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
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

pub(super) fn draw_panel<DB: DrawingBackend>(
    p: &Panel,
    area: &DrawingArea<DB, Shift>,
    k: u32,
    svg: bool,
    styles: &GuideStyles,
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
    let d = Draw { k, svg, styles };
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

/// How a panel is drawn: the scale (pixels per SVG pixel), for an SVG or a bitmap, and the
/// figure's guide colours.
pub(super) struct Draw<'a> {
    k: u32,
    svg: bool,
    styles: &'a GuideStyles,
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
            .styles
            .lines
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
            self.svg,
        )
        .map_err(s)?;
        let mut c = ChartBuilder::on(area)
            .margin(self.px(12))
            // Room for the last x tick label, centred on the axis's end.
            .margin_right(self.px(22))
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
            self.svg,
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
            self.svg,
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
                Guide::PaperV { x, label } => {
                    let (a, b) = self.styles.paper_dash(label);
                    let (a, b) = dash(a, b);
                    c.draw_series(DashedLineSeries::new([(*x, yr.0), (*x, yr.1)], a, b, paper))
                        .map_err(s)?;
                }
                Guide::PaperH { y, label } => {
                    let (a, b) = self.styles.paper_dash(label);
                    let (a, b) = dash(a, b);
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
                Mark::Line | Mark::Dashed => {
                    let plot = c.plotting_area();
                    let pixels = plot.strip_coord_spec();
                    let (bx, by) = pixels.get_base_pixel();
                    let px: Vec<(f64, f64)> = pts
                        .iter()
                        .map(|q| plot.map_coordinate(q))
                        .map(|a| ((a.0 - bx) as f64, (a.1 - by) as f64))
                        .collect();
                    let pieces = if se.mark == Mark::Line {
                        vec![px.iter().map(|q| (q.0 as i32, q.1 as i32)).collect()]
                    } else {
                        let (on, off) = (self.px(7) as f64, self.px(5) as f64);
                        dashes(&px, on, on + off)
                    };
                    for d in pieces {
                        polyline(&pixels, &d, col, 2 * k, self.svg).map_err(s)?;
                    }
                }
                Mark::ErrorBar => {
                    let plot = c.plotting_area();
                    let pixels = plot.strip_coord_spec();
                    let (bx, by) = pixels.get_base_pixel();
                    let ends = se.points.chunks_exact(2);
                    for e in ends.filter(|e| p.drawable(e[0]) && p.drawable(e[1])) {
                        let (a, b) = (plot.map_coordinate(&e[0]), plot.map_coordinate(&e[1]));
                        error_bar(&pixels, a.0 - bx, (a.1 - by, b.1 - by), z, col, k).map_err(s)?;
                    }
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
}
