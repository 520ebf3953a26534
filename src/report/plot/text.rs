//! Labels with typeset indices (`φ_J`, `^{max}`): as SVG text, HTML and plain text.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Where a text's anchor point sits on it.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Anchor {
    Left,
    Center,
}

/// A label's pieces: plain text, subscripts (`_J`, `_{max}`) and superscripts (`^∞`,
/// `^{max}`, `^-4`), as the figures write them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Script {
    Normal,
    Sub,
    Sup,
}

pub(super) fn runs(text: &str) -> Vec<(String, Script)> {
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

/// Where the indices of an SVG label start and end: [`rich`] writes a label as one text with
/// these marks, and [`tspans`] turns them into `<tspan>`s that the browser lays out with
/// whatever font it has (pieces placed at our font's widths detach in a wider one).
const SUB_MARK: char = '\u{E000}';
const SUP_MARK: char = '\u{E001}';
const END_MARK: char = '\u{E002}';
/// An index's size and its baseline shift (down positive), in units of the label's size.
const INDEX_SIZE: f64 = 0.72;
const SUB_SHIFT: f64 = 0.28;
const SUP_SHIFT: f64 = -0.38;

/// Draws a label with real subscripts and superscripts (smaller, shifted), anchored at
/// `at` (vertically centred); `vertical` writes it bottom to top (a y axis). For an SVG
/// (`svg`) it is one text element, marked for [`tspans`]; for a bitmap, one text per piece.
#[allow(clippy::too_many_arguments)]
pub(super) fn rich<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    size: f64,
    anchor: Anchor,
    vertical: bool,
    col: &RGBColor,
    svg: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if svg {
        let marked: String = runs(text)
            .into_iter()
            .map(|(t, sc)| match sc {
                Script::Normal => t,
                Script::Sub => format!("{SUB_MARK}{t}{END_MARK}"),
                Script::Sup => format!("{SUP_MARK}{t}{END_MARK}"),
            })
            .collect();
        let h = match anchor {
            Anchor::Left => HPos::Left,
            Anchor::Center => HPos::Center,
        };
        let style = TextStyle::from(("sans-serif", size).into_font())
            .color(col)
            .pos(Pos::new(h, VPos::Center));
        let style = if vertical {
            style.transform(FontTransform::Rotate270)
        } else {
            style
        };
        return area.draw(&Text::new(marked, at, style));
    }
    let pieces: Vec<(String, f64, f64)> = runs(text)
        .into_iter()
        .map(|(t, sc)| match sc {
            Script::Normal => (t, size, 0.0),
            Script::Sub => (t, INDEX_SIZE * size, SUB_SHIFT * size),
            Script::Sup => (t, INDEX_SIZE * size, SUP_SHIFT * size),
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

/// The font the SVGs name: the one their layout was measured with (embedded for the PNGs),
/// then the browser's sans-serif.
const SVG_FONT: &str = "DejaVu Sans, Verdana, sans-serif";

/// Rewrites an SVG drawn with [`rich`]'s marked labels: each index becomes a `<tspan>` of
/// the index size shifted off the baseline by `dy` (and the text after it shifted back), and
/// every text names [`SVG_FONT`].
pub(super) fn tspans(svg: &str) -> String {
    let svg = svg.replace(
        "font-family=\"sans-serif\"",
        &format!("font-family=\"{SVG_FONT}\""),
    );
    let mut out = String::with_capacity(svg.len() + svg.len() / 8);
    let mut rest = svg.as_str();
    while let Some(open) = rest.find("<text") {
        let Some(gt) = rest[open..].find('>').map(|g| open + g + 1) else {
            break;
        };
        let Some(close) = rest[gt..].find("</text>").map(|c| gt + c) else {
            break;
        };
        out.push_str(&rest[..gt]);
        // plotters writes font-size as the size / 1.24 (its em box is 1.24 of the size).
        let font_size = attribute(&rest[open..gt], "font-size").unwrap_or(10.0);
        out.push_str(&indices(&rest[gt..close], font_size));
        rest = &rest[close..];
    }
    out.push_str(rest);
    out
}

fn attribute(tag: &str, name: &str) -> Option<f64> {
    let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    let end = tag[at..].find('"')? + at;
    tag[at..end].parse().ok()
}

/// A text's content with its marked indices as `<tspan>`s; `font_size` is the text's.
fn indices(content: &str, font_size: f64) -> String {
    if !content.contains([SUB_MARK, SUP_MARK]) {
        return content.to_string();
    }
    let size = font_size * 1.24;
    let (mut out, mut normal, mut index) = (String::new(), String::new(), String::new());
    // The text's own dy (plotters centres it by 0.5ex) moves its first character; a tspan
    // at that character would replace it (¹φ_J then sits above its swatch). A zero-width
    // space takes the text's dy, and the index's dy is relative to it.
    // (plotters writes a newline before the text.)
    let lead = content.len() - content.trim_start().len();
    let content = if content[lead..].starts_with([SUB_MARK, SUP_MARK]) {
        out.push_str(&content[..lead]);
        out.push('\u{200B}');
        &content[lead..]
    } else {
        content
    };
    // The baseline offset the next piece starts from, and the index being read.
    let (mut shift, mut open): (f64, Option<f64>) = (0.0, None);
    let flush_normal = |out: &mut String, normal: &mut String, shift: &mut f64| {
        if normal.is_empty() {
            return;
        }
        if *shift != 0.0 {
            out.push_str(&format!("<tspan dy=\"{:.2}\">{normal}</tspan>", -*shift));
            *shift = 0.0;
        } else {
            out.push_str(normal);
        }
        normal.clear();
    };
    for c in content.chars() {
        match (c, open) {
            (SUB_MARK | SUP_MARK, None) => {
                flush_normal(&mut out, &mut normal, &mut shift);
                let to = if c == SUB_MARK { SUB_SHIFT } else { SUP_SHIFT } * size;
                open = Some(to);
            }
            (END_MARK, Some(to)) => {
                out.push_str(&format!(
                    "<tspan font-size=\"{:.2}\" dy=\"{:.2}\">{index}</tspan>",
                    INDEX_SIZE * font_size,
                    to - shift
                ));
                shift = to;
                index.clear();
                open = None;
            }
            (_, Some(_)) => index.push(c),
            (_, None) => normal.push(c),
        }
    }
    flush_normal(&mut out, &mut normal, &mut shift);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn svg_indices_are_tspans_that_return_to_the_baseline() {
        let marked = format!("φ{SUB_MARK}J{END_MARK}{SUP_MARK}∞{END_MARK}(0.82)");
        let svg = format!(
            "<svg><text x=\"1\" font-family=\"sans-serif\" font-size=\"10\">{marked}</text><text font-size=\"10\">plain &amp; simple</text></svg>"
        );
        let out = tspans(&svg);
        assert!(out.contains("font-family=\"DejaVu Sans, Verdana, sans-serif\""));
        // Down by 0.28 of the size (12.4), then up to 0.38 above the baseline, then back.
        assert!(
            out.contains(
                "φ<tspan font-size=\"7.20\" dy=\"3.47\">J</tspan>\
                 <tspan font-size=\"7.20\" dy=\"-8.18\">∞</tspan><tspan dy=\"4.71\">(0.82)</tspan>"
            ),
            "{out}"
        );
        assert!(out.contains(">plain &amp; simple</text>"));
        assert!(!out.contains([SUB_MARK, SUP_MARK, END_MARK]));
        // A label that begins with an index (as plotters writes it, after a newline): a
        // zero-width space takes the text's own dy, so the index's dy does not replace it.
        let lead = format!("<text dy=\"0.5ex\" font-size=\"10\">\n{SUP_MARK}∞{END_MARK}φ</text>");
        let out = tspans(&lead);
        assert!(
            out.contains("\n\u{200B}<tspan font-size=\"7.20\" dy=\"-4.71\">∞</tspan>"),
            "{out}"
        );
    }
}
