//! The fits over their data: Tables 1 and 2 of the paper are constants of laws fitted to
//! many points; these figures show the points each fit used (the fit stage's `used` table),
//! the law at our fitted parameters and at the paper's, so a reader sees whether a fit
//! describes its data and where ours and the paper's part.

use super::super::plot::{Figure, Mark, Panel, Series};
use super::{thin, Data};
use crate::fit::relations;
use crate::pipeline::table::Table;

/// The rows of `used` for one relation's quantity on one set of branches, sorted by x:
/// (x, y, y_se, y_fit, y_paper).
fn rows(u: &Table, quantity: &str, branches: &str) -> Vec<[f64; 5]> {
    let (Ok(q), Ok(b), Ok(x), Ok(y), Ok(se), Ok(fit), Ok(paper)) = (
        u.get_str("quantity"),
        u.get_str("branches"),
        u.get_f64("x"),
        u.get_f64("y"),
        u.get_f64("y_se"),
        u.get_f64("y_fit"),
        u.get_f64("y_paper"),
    ) else {
        return Vec::new();
    };
    let mut v: Vec<[f64; 5]> = (0..u.rows())
        .filter(|&i| q[i] == quantity && b[i] == branches)
        .map(|i| [x[i], y[i], se[i], fit[i], paper[i]])
        .collect();
    v.sort_by(|a, b| a[0].total_cmp(&b[0]));
    v
}

/// A law of x alone on a fine grid over the points' range (a line through the points' own x
/// would show kinks where they are sparse).
type Law<'a> = &'a dyn Fn(f64) -> f64;

/// One panel: the data, our law and the paper's. `smooth` when the law is a function of x
/// alone (drawn as a line: on a grid where `laws` gives it, else through the points' x);
/// otherwise it is drawn at each point. Error bars are cut at a quarter of the data's span
/// beyond it, so that one state whose growth fit failed does not flatten the rest.
fn panel(
    title: &str,
    y_label: &str,
    r: &[[f64; 5]],
    smooth: bool,
    max: usize,
    laws: Option<(Law, Law)>,
    shear: bool,
) -> Option<Panel> {
    if r.is_empty() {
        return None;
    }
    // The shears' saturation states are placed against φ_c (the fit's φ_J for them).
    let x_label = if shear {
        "φ/φ_c − 1"
    } else {
        "φ/φ_J − 1"
    };
    let mut p = Panel::new(title, x_label, y_label);
    let pick = |k: usize| -> Vec<(f64, f64)> {
        r.iter()
            .filter(|q| q[k].is_finite())
            .map(|q| (q[0], q[k]))
            .collect()
    };
    p.push(Series::new("DEM (points fitted)", thin(pick(1), max), Mark::Circle, 1).size(2));
    let (lo, hi) = r
        .iter()
        .filter(|q| q[1].is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
            (a.min(q[1]), b.max(q[1]))
        });
    let margin = 0.25 * (hi - lo);
    let errors: Vec<(f64, f64)> = r
        .iter()
        .filter(|q| q[2].is_finite())
        .flat_map(|q| {
            let cut = |y: f64| y.clamp(lo - margin, hi + margin);
            [(q[0], cut(q[1] - q[2])), (q[0], cut(q[1] + q[2]))]
        })
        .collect();
    if !errors.is_empty() {
        p.push(Series::new("± standard error", errors, Mark::ErrorBar, 1).size(2));
    }
    let (ours, paper) = (pick(3), pick(4));
    let line = |v: Vec<(f64, f64)>| {
        let mut v = v;
        v.dedup_by(|a, b| a.0 == b.0);
        thin(v, 200)
    };
    if let (true, Some((our_law, paper_law))) = (smooth, laws) {
        let (x0, x1) = (r[0][0], r[r.len() - 1][0]);
        let grid = |f: Law| -> Vec<(f64, f64)> {
            (0..=200)
                .map(|k| x0 + (x1 - x0) * k as f64 / 200.0)
                .map(|x| (x, f(x)))
                .filter(|q| q.1.is_finite())
                .collect()
        };
        p.push(Series::new("our fit", grid(our_law), Mark::Line, 0));
        p.push(Series::new(
            "paper's constants",
            grid(paper_law),
            Mark::Dashed,
            7,
        ));
    } else if smooth {
        p.push(Series::new("our fit", line(ours), Mark::Line, 0));
        p.push(Series::new(
            "paper's constants",
            line(paper),
            Mark::Dashed,
            7,
        ));
    } else {
        p.push(Series::new("our fit", thin(ours, max), Mark::Cross, 0).size(2));
        p.push(Series::new("paper's constants", thin(paper, max), Mark::Cross, 7).size(2));
    }
    Some(p)
}

/// Table 1: eq:cstareqn, eq:fNReqn and eq:pstareqn on the isotropic branches and on the
/// shears' saturation states.
pub fn fig_table1(d: &Data) -> Option<Figure> {
    let u = d.fit.as_ref()?.get("used")?;
    let mut panels = Vec::new();
    for (branches, what) in [
        ("isotropic", "isotropic branches"),
        ("shear", "saturation states"),
    ] {
        for (q, name, label, smooth) in [
            ("c_star", "eq:cstareqn", "C*", true),
            ("f_nr", "eq:fNReqn", "f_NR", true),
            ("p", "eq:pstareqn", "p", false),
        ] {
            let title = format!("{label} ({name}), {what}");
            if let Some(p) = panel(
                &title,
                label,
                &rows(u, q, branches),
                smooth,
                1500,
                None,
                branches == "shear",
            ) {
                panels.push(p);
            }
        }
    }
    if panels.is_empty() {
        return None;
    }
    Some(Figure {
        id: "fitT1".into(),
        title: "Table 1 — the fits over their data".into(),
        caption: d.caption(
            "The points each Table 1 fit used (above: the isotropic branches, each point against its branch's own φ_J, within the fit's window; below: the relaxed saturation states of the shears against φ_c), the law at our fitted constants (red) and at the paper's Table 1 (black, dashed; for p both laws are drawn at each point, as eq:pstareqn depends on the point's C). Dense point sets are thinned evenly for drawing.",
        ),
        panels,
        cols: 2,
    })
}

/// Table 2: eq:QaQceqn on each growth quantity of the first loadings.
pub fn fig_table2(d: &Data) -> Option<Figure> {
    let u = d.fit.as_ref()?.get("used")?;
    let (mut missing, mut fitted) = (Vec::new(), Vec::new());
    let panels: Vec<Panel> = [
        ("ratio_max", "(τ/p)^max"),
        ("beta_s", "β_s"),
        ("fd_max", "F_d^max"),
        ("beta_f", "β_F"),
    ]
    .iter()
    .filter_map(|(q, label)| {
        let names = crate::fit::names::table_two(q);
        let ours: Option<Vec<f64>> = names.iter().map(|n| d.constant(n)).collect();
        let paper: Option<Vec<f64>> = names
            .iter()
            .map(|n| crate::fit::paper::reference(n).map(|r| r.0))
            .collect();
        if ours.is_some() {
            fitted.push(*label);
        }
        let law = |t: &[f64], x: f64| relations::qaqc(t[0], t[1], t[2], 1.0 + x, 1.0);
        let (our_law, paper_law);
        let laws = match (&ours, &paper) {
            (Some(o), Some(pp)) => {
                our_law = move |x| law(o, x);
                paper_law = move |x| law(pp, x);
                Some((&our_law as Law, &paper_law as Law))
            }
            _ => None,
        };
        let p = panel(
            &format!("{label} (eq:QaQceqn)"),
            label,
            &rows(u, q, "shear"),
            true,
            500,
            laws,
            true,
        );
        if p.is_none() {
            missing.push(*label);
        }
        p
    })
    .collect();
    if panels.is_empty() {
        return None;
    }
    Some(Figure {
        id: "fitT2".into(),
        title: "Table 2 — the growth fits over their data".into(),
        caption: d.caption(&format!(
            "Each shear state's growth constants (from eq:stressratioeqn and eq:fabriceqn fitted along its first loading, ± their standard errors as bars) against φ/φ_c − 1 (the fit's φ_c; with its table2_phi_c = false, each state's ¹φ_J), with eq:QaQceqn {} and at the paper's Table 2 (black, dashed). β_s and β_F come only from states whose τ/p or F_d rises to its maximum (fit parameter table2_rising_only, default: a decay's rate is not a growth rate); error bars longer than a quarter of the data's span beyond it are cut there.{}",
            match fitted.len() {
                0 => "(our fit determined none of its Q_a, Q_c, Ψ: the constants table says why)".to_string(),
                4 => "at our fitted Q_a, Q_c, Ψ (red)".to_string(),
                _ => format!("at our fitted Q_a, Q_c, Ψ (red; for {} only)", fitted.join(", ")),
            },
            if missing.is_empty() {
                String::new()
            } else {
                format!(
                    " No panel for {}: no state gave that constant a value the fit used.",
                    missing.join(", ")
                )
            }
        )),
        panels,
        cols: 2,
    })
}
