//! The fits over their data: Tables 1 and 2 of the paper are constants of laws fitted to
//! many points; these figures show the points each fit used (the fit stage's `used` table),
//! the law at our fitted parameters and at the paper's, so a reader sees whether a fit
//! describes its data and where ours and the paper's part.

use super::super::plot::{Figure, Mark, Panel, Series};
use super::{thin, Data};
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

/// One panel: the data, our law and the paper's. `smooth` when the law is a function of x
/// alone (drawn as a line through the points' x); otherwise it is drawn at each point.
fn panel(title: &str, y_label: &str, r: &[[f64; 5]], smooth: bool, max: usize) -> Option<Panel> {
    if r.is_empty() {
        return None;
    }
    let mut p = Panel::new(title, "φ/φ_J − 1", y_label);
    let pick = |k: usize| -> Vec<(f64, f64)> {
        r.iter()
            .filter(|q| q[k].is_finite())
            .map(|q| (q[0], q[k]))
            .collect()
    };
    p.push(Series::new("DEM (points fitted)", thin(pick(1), max), Mark::Circle, 1).size(2));
    let errors: Vec<(f64, f64)> = r
        .iter()
        .filter(|q| q[2].is_finite())
        .flat_map(|q| [(q[0], q[1] - q[2]), (q[0], q[1] + q[2])])
        .collect();
    if !errors.is_empty() {
        p.push(Series::new("± standard error", errors, Mark::Cross, 1).size(2));
    }
    let (ours, paper) = (pick(3), pick(4));
    let line = |v: Vec<(f64, f64)>| {
        let mut v = v;
        v.dedup_by(|a, b| a.0 == b.0);
        thin(v, 200)
    };
    if smooth {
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
            if let Some(p) = panel(&title, label, &rows(u, q, branches), smooth, 1500) {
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
        cols: 3,
    })
}

/// Table 2: eq:QaQceqn on each growth quantity of the first loadings.
pub fn fig_table2(d: &Data) -> Option<Figure> {
    let u = d.fit.as_ref()?.get("used")?;
    let panels: Vec<Panel> = [
        ("ratio_max", "(τ/p)^max"),
        ("beta_s", "β_s"),
        ("fd_max", "F_d^max"),
        ("beta_f", "β_F"),
    ]
    .iter()
    .filter_map(|(q, label)| {
        panel(
            &format!("{label} (eq:QaQceqn)"),
            label,
            &rows(u, q, "shear"),
            true,
            500,
        )
    })
    .collect();
    if panels.is_empty() {
        return None;
    }
    Some(Figure {
        id: "fitT2".into(),
        title: "Table 2 — the growth fits over their data".into(),
        caption: d.caption(
            "Each shear state's growth constants (from eq:stressratioeqn and eq:fabriceqn fitted along its first loading, ± their standard errors) against φ/φ_J − 1, with eq:QaQceqn at our fitted Q_a, Q_c, Ψ (red) and at the paper's Table 2 (black, dashed).",
        ),
        panels,
        cols: 2,
    })
}
