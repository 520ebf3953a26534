//! Series styles: the palette, the guides' and the paper's colours, the font, markers.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::Mark;

pub(super) const PALETTE: [RGBColor; 8] = [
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
pub(super) const GUIDES: [RGBColor; 4] = [
    RGBColor(60, 60, 60),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 150, 170),
];
/// The paper's reference values: one colour of their own, dotted.
pub(super) const PAPER: RGBColor = RGBColor(0, 120, 70);
pub(super) const BAND: RGBColor = RGBColor(190, 190, 190);

pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

pub(super) fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../fonts/DejaVuSans.ttf");
        if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_err() {
            panic!("the embedded DejaVu Sans font does not parse");
        }
    });
}

/// A marker at a pixel position: filled, or its outline only.
pub(super) fn draw_marker<DB: DrawingBackend>(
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
        Mark::ErrorBar => error_bar(area, x, (y - zi, y + zi), z, col, k),
        Mark::Circle | Mark::Line | Mark::Dashed => area.draw(&Circle::new((x, y), z, style)),
    }
}

/// A polyline `width` pixels wide. The bitmap backend strokes a wide path by the outline of
/// its offset polygon, which comes out hollow, or as specks, where segments are short or
/// turn back on themselves (Fig. 11's steps in C*); there the line is filled segment by
/// segment, with round joints. An SVG keeps the path (the browser strokes it).
pub(super) fn polyline<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pts: &[(i32, i32)],
    col: RGBColor,
    width: u32,
    svg: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if svg || width <= 1 {
        return area.draw(&PathElement::new(pts.to_vec(), col.stroke_width(width)));
    }
    let h = width as f64 / 2.0;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
        let len = dx.hypot(dy);
        if len > 0.0 {
            let (nx, ny) = (-dy / len * h, dx / len * h);
            let off = |p: (i32, i32), s: f64| {
                (
                    (p.0 as f64 + s * nx).round() as i32,
                    (p.1 as f64 + s * ny).round() as i32,
                )
            };
            let quad = vec![off(a, 1.0), off(b, 1.0), off(b, -1.0), off(a, -1.0)];
            area.draw(&Polygon::new(quad, col.filled()))?;
        }
    }
    for &p in pts {
        area.draw(&Circle::new(p, width / 2, col.filled()))?;
    }
    Ok(())
}

/// A vertical bar from `y.0` to `y.1` at `x`, with caps `z` pixels wide on each side.
pub(super) fn error_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: i32,
    (y0, y1): (i32, i32),
    z: u32,
    col: RGBColor,
    k: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (zi, st) = (z as i32, col.stroke_width(k));
    area.draw(&PathElement::new(vec![(x, y0), (x, y1)], st))?;
    for y in [y0, y1] {
        area.draw(&PathElement::new(vec![(x - zi, y), (x + zi, y)], st))?;
    }
    Ok(())
}

/// The dashes of a polyline in pixels, `on` long in every `period`. The phase is locked to
/// the position (to x along a segment that runs more across than up, else to y), not to the
/// length drawn so far: two branches that run along one curve (a model's loading and
/// unloading above φ_J) put their dashes in the same places instead of filling each other's
/// gaps into a solid line.
pub(super) fn dashes(pts: &[(f64, f64)], on: f64, period: f64) -> Vec<Vec<(i32, i32)>> {
    let mut out: Vec<Vec<(i32, i32)>> = Vec::new();
    let px = |q: (f64, f64)| (q.0.round() as i32, q.1.round() as i32);
    let mut open = false;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (ua, ub) = if dx.abs() >= dy.abs() {
            (a.0, b.0)
        } else {
            (a.1, b.1)
        };
        if ua == ub {
            open = false;
            continue;
        }
        let at = |u: f64| {
            let t = (u - ua) / (ub - ua);
            (a.0 + t * dx, a.1 + t * dy)
        };
        let (lo, hi) = (ua.min(ub), ua.max(ub));
        // The pattern's breakpoints inside the segment, then the dashes between them.
        let mut cuts = vec![lo, hi];
        let mut k = (lo / period).floor();
        while k * period <= hi {
            for u in [k * period, k * period + on] {
                if u > lo && u < hi {
                    cuts.push(u);
                }
            }
            k += 1.0;
        }
        cuts.sort_by(f64::total_cmp);
        if ua > ub {
            cuts.reverse();
        }
        for c in cuts.windows(2) {
            let mid = 0.5 * (c[0] + c[1]);
            if mid.rem_euclid(period) < on {
                let (p0, p1) = (px(at(c[0])), px(at(c[1])));
                match out.last_mut() {
                    Some(d) if open && d.last() == Some(&p0) => d.push(p1),
                    _ => out.push(vec![p0, p1]),
                }
                open = true;
            } else {
                open = false;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::dashes;

    #[test]
    fn dashes_fall_where_the_position_puts_them() {
        // 30 px across in one segment and in three: the same dashes, 7 on in every 12.
        let one = dashes(&[(0.0, 5.0), (30.0, 5.0)], 7.0, 12.0);
        let three = dashes(
            &[(0.0, 5.0), (10.0, 5.0), (20.0, 5.0), (30.0, 5.0)],
            7.0,
            12.0,
        );
        assert_eq!(
            one,
            vec![
                vec![(0, 5), (7, 5)],
                vec![(12, 5), (19, 5)],
                vec![(24, 5), (30, 5)]
            ]
        );
        assert_eq!(one, three);
        // Run backwards, along the same line: dashes on the same pixels.
        let back = dashes(&[(30.0, 5.0), (0.0, 5.0)], 7.0, 12.0);
        let mut ends: Vec<_> = back.iter().map(|d| (d[d.len() - 1], d[0])).collect();
        ends.reverse();
        let fwd: Vec<_> = one.iter().map(|d| (d[0], d[d.len() - 1])).collect();
        assert_eq!(ends, fwd);
        // A steep segment is dashed along y.
        let up = dashes(&[(0.0, 0.0), (1.0, 24.0)], 7.0, 12.0);
        assert_eq!(up.len(), 2);
    }
}
