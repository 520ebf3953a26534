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
        Mark::Circle | Mark::Line | Mark::Dashed => area.draw(&Circle::new((x, y), z, style)),
    }
}
