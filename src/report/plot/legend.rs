//! The figure's shared legend: its entries, their layout in rows, and its drawing.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{draw_marker, BAND, GUIDES, PAPER};
use super::text::{plain, rich, Anchor};
use super::*;

/// One entry of a figure's shared legend: a label and the style it is drawn in.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Swatch {
    Data {
        mark: Mark,
        color: usize,
        hollow: bool,
    },
    Guide {
        color: usize,
        band: bool,
    },
    /// The paper's reference values: green, each label in its own dash pattern.
    Paper {
        pattern: usize,
    },
}

/// The dash patterns (on, off in pixels) of the paper's reference lines, in the order of
/// their labels in a figure.
pub(super) const PAPER_DASHES: [(u32, u32); 4] = [(2, 3), (7, 3), (1, 6), (12, 4)];

/// Which label a figure's guides carry, in order: the colour of our guide lines and the
/// dash pattern of the paper's follow from it, so one label is drawn alike in every panel.
#[derive(Default)]
pub(super) struct GuideStyles {
    pub lines: Vec<String>,
    pub paper: Vec<String>,
}

impl GuideStyles {
    fn index(list: &mut Vec<String>, label: &str) -> usize {
        match list.iter().position(|l| l == label) {
            Some(k) => k,
            None => {
                list.push(label.to_string());
                list.len() - 1
            }
        }
    }

    pub fn paper_dash(&self, label: &str) -> (u32, u32) {
        let k = self.paper.iter().position(|l| l == label).unwrap_or(0);
        PAPER_DASHES[k % PAPER_DASHES.len()]
    }
}

/// Pixels per character of a label at font size 1 (DejaVu Sans averages ≈ 0.55 em): the
/// legend's layout is computed before anything is drawn, so it is the same on every backend.
pub(super) const EM_PER_CHAR: f64 = 0.58;
pub(super) const LEGEND_FONT: f64 = 12.0;
pub(super) const LEGEND_ROW: u32 = 20;
pub(super) const SWATCH: u32 = 26;

impl Figure {
    /// The figure's legend: every labelled series and guide of its panels once, in order.
    /// Guides share colours across panels by label, so one entry means one style.
    pub(super) fn legend(&self) -> (Vec<(String, Swatch)>, GuideStyles) {
        let mut entries: Vec<(String, Swatch)> = Vec::new();
        let mut styles = GuideStyles::default();
        for p in &self.panels {
            for g in p.guides.iter().filter(|g| p.guide_drawn(g)) {
                let label = g.label().to_string();
                let sw = match g {
                    Guide::PaperV { .. } | Guide::PaperH { .. } => Swatch::Paper {
                        pattern: GuideStyles::index(&mut styles.paper, &label) % PAPER_DASHES.len(),
                    },
                    _ => Swatch::Guide {
                        color: GuideStyles::index(&mut styles.lines, &label),
                        band: matches!(g, Guide::Band { .. } | Guide::HBand { .. }),
                    },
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
        (entries, styles)
    }

    /// The legend's labels, in order (figures.json lists them; a test holds them against
    /// the figure's data).
    pub fn legend_labels(&self) -> Vec<String> {
        self.legend().0.into_iter().map(|(l, _)| l).collect()
    }

    /// Each legend entry's style, aligned with [`Figure::legend_labels`]: two entries drawn
    /// alike would mean two things with one swatch (figures.json lists them; a test holds
    /// them unique).
    pub fn legend_swatches(&self) -> Vec<String> {
        self.legend()
            .0
            .into_iter()
            .map(|(_, sw)| match sw {
                Swatch::Data {
                    mark,
                    color,
                    hollow,
                } => format!(
                    "{mark:?} {} {}",
                    color % super::style::PALETTE.len(),
                    if hollow { "open" } else { "filled" }
                ),
                Swatch::Guide { color, band } => format!(
                    "guide {} {}",
                    color % GUIDES.len(),
                    if band { "band" } else { "line" }
                ),
                Swatch::Paper { pattern } => format!("paper {pattern}"),
            })
            .collect()
    }

    /// The legend's rows: entries laid out left to right in the figure's width.
    pub(super) fn legend_rows(&self) -> Vec<Vec<(String, Swatch, u32)>> {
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

    pub(super) fn legend_height(&self) -> u32 {
        let n = self.legend_rows().len() as u32;
        if n == 0 {
            0
        } else {
            n * LEGEND_ROW + 12
        }
    }
}

/// The shared legend, below the panels: swatches in each entry's own style.
pub(super) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[Vec<(String, Swatch, u32)>],
    k: u32,
    svg: bool,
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
                Swatch::Paper { pattern } => {
                    let (on, off) = PAPER_DASHES[*pattern];
                    for d in (0..SWATCH).step_by((on + off) as usize) {
                        let end = (d + on).min(SWATCH) as i32;
                        area.draw(&PathElement::new(
                            vec![(x0 + d as i32 * ki, y), (x0 + end * ki, y)],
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
                svg,
            )
            .map_err(s)?;
            x += (*w * k) as i32;
        }
    }
    Ok(())
}
