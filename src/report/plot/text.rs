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

/// Draws a label with real subscripts and superscripts (smaller, shifted), anchored at
/// `at` (vertically centred); `vertical` writes it bottom to top (a y axis).
pub(super) fn rich<DB: DrawingBackend>(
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
}
