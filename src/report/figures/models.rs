//! Figs. 8a, 11–13: the models against the DEM, and φ_J(H) extracted from measurements.

use super::super::plot::{Figure, Guide, Mark, Panel, Series};
use super::{curve, max_cycle, on, xy, Data};
use crate::model::constants::{Constants, Source};
use crate::model::constitutive::Model;
use crate::report::constants::num;

/// Our constants, the paper's where we have none (named in the caption).
fn model(d: &Data) -> Option<(Model, Vec<String>)> {
    let fit = d.fit.as_ref()?;
    let t = fit.get("constants")?;
    let (k, borrowed) = Constants::select(Source::OursThenPaper, t, fit.get("thresholds")).ok()?;
    Some((Model::new(k), borrowed))
}

fn borrowed_note(b: &[String]) -> String {
    if b.is_empty() {
        "All constants are ours.".into()
    } else {
        format!(
            "The paper's values stand in for the constants we did not fit: {}.",
            b.iter()
                .map(|n| crate::report::names::symbol(n))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// Mean over seeds of the points' y per distinct x (rows with the same x, e.g. step or
/// strain), in x order.
fn seed_mean(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    let mut acc: std::collections::BTreeMap<u64, (f64, f64, usize)> = Default::default();
    for (a, b) in points {
        let e = acc.entry(a.to_bits()).or_insert((a, 0.0, 0));
        e.1 += b;
        e.2 += 1;
    }
    let mut v: Vec<(f64, f64)> = acc.values().map(|(a, s, n)| (*a, s / *n as f64)).collect();
    v.sort_by(|p, q| p.0.total_cmp(&q.0));
    v
}

/// Fig. 8a: φ_J(H) under isotropic cycles and under shear from the constitutive model, and
/// the same two histories in the meso-scale landscape model.
pub fn fig8a(d: &Data) -> Option<Figure> {
    let mut panels = Vec::new();
    let mut note = String::new();
    if let Some((m, borrowed)) = model(d) {
        let mut a = Panel::new("model: isotropic cycles", "M", "φ_J(H)").log_x();
        let mut b = Panel::new("model: shear from ¹φ_J", "ε_d", "φ_J(H)");
        for (k, &pm) in d.phi_maxes().iter().enumerate() {
            let mut pj = m.k.phi_c;
            let pts: Vec<(f64, f64)> = (1..=1000u64)
                .map(|c| {
                    pj = m.phi_j_loading(pj, pm, c);
                    (c as f64, pj)
                })
                .collect();
            let first = pts[0].1;
            a.push(Series::new(format!("φ_max = {pm}"), pts, Mark::Line, k));
            // The model's own first cycle, not the DEM's (named beside it when measured).
            let dem = d
                .phi_j(None, pm, 1)
                .map(|v| format!(" (DEM: {})", num(v)))
                .unwrap_or_default();
            b.push(Series::new(
                format!("from the model's ¹φ_J({pm}) = {}{dem}", num(first)),
                curve(0.0, 1.0, 120, false, |e| m.phi_j_shear(first, e)),
                Mark::Dashed,
                k,
            ));
        }
        a.guide(Guide::H {
            y: m.k.phi_c,
            label: format!("φ_c = {}", num(m.k.phi_c)),
        });
        b.guide(Guide::H {
            y: m.k.phi_c,
            label: format!("φ_c = {}", num(m.k.phi_c)),
        });
        panels.extend([a, b]);
        note = borrowed_note(&borrowed);
    }
    if let Some(t) = d.meso.as_ref() {
        if let Some(c) = t.get("compaction") {
            let mut p = Panel::new(
                "landscape model: perturbations",
                "perturbation m",
                "mean depth",
            );
            let mut amps: Vec<f64> = c
                .get_f64("amplitude")
                .map(|v| v.to_vec())
                .unwrap_or_default();
            amps.sort_by(f64::total_cmp);
            amps.dedup();
            let m = c.get_u64("m").unwrap_or(&[]);
            let depth = c.get_f64("depth").unwrap_or(&[]);
            let amp = c.get_f64("amplitude").unwrap_or(&[]);
            // Colours after the φ_max's of the panels above: one colour, one meaning.
            let skip = d.phi_maxes().len();
            for (k, &a) in amps.iter().enumerate() {
                let pts = (0..m.len().min(depth.len()).min(amp.len()))
                    .filter(|&i| amp[i] == a)
                    .map(|i| (m[i] as f64, depth[i]))
                    .collect();
                p.push(Series::new(
                    format!("A = {a}"),
                    seed_mean(pts),
                    Mark::Line,
                    skip + k,
                ));
            }
            panels.push(p);
        }
        if let Some(s) = t.get("shear") {
            let mut p = Panel::new("landscape model: shear", "ε", "mean depth");
            p.push(Series::new(
                "landscape model under shear, seed mean",
                seed_mean(xy(s, "eps", "depth", |_| true)),
                Mark::Line,
                7,
            ));
            panels.push(p);
        }
    }
    if panels.is_empty() {
        return None;
    }
    Some(Figure {
        id: "fig8a".into(),
        title: "Fig. 8a — φ_J(H) under cycles and under shear".into(),
        caption: d.caption(&format!(
            "Top: the constitutive model's φ_J after M isotropic cycles to each φ_max (eq:strexp with eq:asymptoticrelation) and under shear from the first cycle's φ_J (eq:scalejamming2). {note} Bottom: the meso-scale landscape model: mean depth of the walkers after m perturbations of each amplitude (slow, stretched-exponential compaction) and under shear (fast decay)."
        )),
        cols: 2,
        panels,
    })
}

fn predict_iso(d: &Data, quantity: &str, ylab: &str, id: &str, title: &str) -> Option<Figure> {
    let pr = d.predict.as_ref()?;
    let t = pr.get("iso")?;
    let f = pr.get("fig11_iso")?;
    let last = max_cycle(t);
    let mut p = Panel::new(title, "φ", ylab);
    for (c, mark, col) in [(1, Mark::Circle, 0usize), (last, Mark::Square, 1)] {
        if c == 1 && last == 1 && mark == Mark::Square {
            continue;
        }
        for (b, hollow, what) in [(1, true, "loading"), (-1, false, "unloading")] {
            p.push(
                Series::new(
                    format!("DEM M = {c} {what}"),
                    xy(t, "phi", quantity, on(t, c, b)),
                    mark,
                    col,
                )
                .size(3)
                .hollow_if(hollow),
            );
            let name = if b == 1 {
                format!("model, our constants, M = {c}")
            } else {
                String::new()
            };
            p.push(Series::new(
                name,
                xy(t, "phi", &format!("{quantity}_model"), on(t, c, b)),
                Mark::Line,
                col,
            ));
        }
    }
    if let Some(pp) = d.predict_paper.as_ref().and_then(|t| t.get("iso")) {
        for b in [1, -1] {
            let name = if b == 1 {
                format!("model, the paper's constants, M = {last}")
            } else {
                String::new()
            };
            p.push(Series::new(
                name,
                xy(pp, "phi", &format!("{quantity}_model"), on(pp, last, b)),
                Mark::Dashed,
                4,
            ));
        }
    }
    let fm = f.get_u64("m").ok()?;
    let many = fm.iter().copied().max().unwrap_or(1);
    if many > last {
        p.push(Series::new(
            format!("model M = {many}"),
            xy(f, "phi", quantity, |i| fm[i] == many),
            Mark::Dashed,
            3,
        ));
    }
    let phi = t.get_f64("phi").ok()?;
    let top = phi.iter().copied().fold(0.0, f64::max);
    Some(Figure {
        id: id.into(),
        title: format!("Fig. {} — model against DEM, isotropic cycles", &id[3..]),
        caption: d.caption(&format!(
            "{ylab} against φ over isotropic cycles to φ_max = {}: DEM (symbols; open symbols loading, filled unloading) for M = 1 and M = {last}, and the constitutive model along the same path from φ_J = φ_c, with our constants (solid; dashed orange: the paper's constants, cycle {last}); dashed purple: ours after M = {many} cycles.",
            top
        )),
        panels: vec![p],
        cols: 1,
    })
}

pub fn fig11a(d: &Data) -> Option<Figure> {
    predict_iso(d, "p", "p", "fig11a", "(a) pressure")
}

pub fn fig11b(d: &Data) -> Option<Figure> {
    predict_iso(d, "c_star", "C*", "fig11b", "(b) coordination number")
}

/// Fig. 11c: τ/p, F_d, f_NR, C*, p and φ_J over the shear cycles, DEM and model.
pub fn fig11c(d: &Data) -> Option<Figure> {
    let t = d.predict.as_ref()?.get("shear")?;
    let mut panels = Vec::new();
    for (q, lab) in [
        ("tau_over_p", "τ/p"),
        ("fd", "F_d"),
        ("f_nr", "f_NR"),
        ("c_star", "C*"),
        ("p", "p"),
    ] {
        let mut p = Panel::new(lab, "ε_d", lab);
        p.push(Series::new("DEM", xy(t, "eps_d", q, |_| true), Mark::Circle, 0).size(2));
        p.push(Series::new(
            "model",
            xy(t, "eps_d", &format!("{q}_model"), |_| true),
            Mark::Line,
            1,
        ));
        if let Some(pp) = d.predict_paper.as_ref().and_then(|t| t.get("shear")) {
            p.push(Series::new(
                "model, the paper's constants",
                xy(pp, "eps_d", &format!("{q}_model"), |_| true),
                Mark::Dashed,
                4,
            ));
        }
        panels.push(p);
    }
    let mut p = Panel::new("φ_J(H)", "ε_d", "φ_J");
    if let Some(e) = d.extract.as_ref().and_then(|e| e.get("shear")) {
        p.push(
            Series::new(
                "DEM φ_J(H), from C*",
                xy(e, "eps_d", "phi_j_c_star", |_| true),
                Mark::Square,
                2,
            )
            .size(2),
        );
    }
    p.push(Series::new(
        "model",
        xy(t, "eps_d", "phi_j_model", |_| true),
        Mark::Line,
        1,
    ));
    if let Some(pp) = d.predict_paper.as_ref().and_then(|t| t.get("shear")) {
        p.push(Series::new(
            "model, the paper's constants",
            xy(pp, "eps_d", "phi_j_model", |_| true),
            Mark::Dashed,
            4,
        ));
    }
    if let Some(phi) = t.get_f64("phi").ok().and_then(|v| v.first().copied()) {
        p.guide(Guide::H {
            y: phi,
            label: format!("φ = {}", num(phi)),
        });
    }
    panels.push(p);
    Some(Figure {
        id: "fig11c".into(),
        title: "Fig. 11c — model against DEM over shear cycles".into(),
        caption: d.caption(&format!(
            "τ/p, F_d, f_NR, C*, p and φ_J(H) against ε_d over the shear cycles of {}: DEM (symbols; φ_J from C* by eq:cstareqn) and the constitutive model along the same strain path, with our constants (solid) and with the paper's (dashed).",
            d.focus.map(|f| format!("the state at φ = {} from φ_max = {}", f.phi, f.phi_max)).unwrap_or_else(|| "the focus state".into())
        )),
        panels,
        cols: 2,
    })
}

/// Fig. 12: φ_J(H) over isotropic cycles 1 and 2, extracted from C* and from p.
pub fn fig12(d: &Data) -> Option<Figure> {
    let t = d.extract.as_ref()?.get("iso")?;
    let mut p = Panel::new("(a) φ_J(H) from the measured C* and p", "φ", "φ_J(H)");
    for (c, mark) in [(1u64, Mark::Circle), (2, Mark::Square)] {
        for (col, name, k) in [("phi_j_c_star", "C*", 2usize), ("phi_j_p", "p", 0)] {
            for (b, hollow, what) in [(1, true, "loading"), (-1, false, "unloading")] {
                p.push(
                    Series::new(
                        format!("from {name}, cycle {c} {what}"),
                        xy(t, "phi", col, on(t, c, b)),
                        mark,
                        k,
                    )
                    .size(3)
                    .hollow_if(hollow),
                );
            }
        }
    }
    p.push(Series::new(
        "unloading fits (eq:pstar)",
        xy(t, "phi", "phi_j_unloading_fit", on(t, 1, -1)),
        Mark::Line,
        7,
    ));
    if p.points() == 0 {
        return None;
    }
    Some(Figure {
        id: "fig12".into(),
        title: "Fig. 12 — φ_J(H) extracted over isotropic cycles".into(),
        caption: d.caption("φ_J(H) computed back from the measured C* (eq:cstareqn) and p (eq:pstareqn) with our Table 1 constants over the first two isotropic cycles; line: φ_J of the first unloading branch's eq:pstar fit."),
        panels: vec![p],
        cols: 1,
    })
}

/// Fig. 13: φ_J(H) during shear from C*, f_NR and p, with eq:scalejamming2.
pub fn fig13(d: &Data) -> Option<Figure> {
    let t = d.extract.as_ref()?.get("shear")?;
    let first = on(t, 1, 1);
    let mut p = Panel::new("φ_J(H) under shear, first loading", "ε_d", "φ_J(H)");
    let mut drawn_from = Vec::new();
    for (k, (c, n)) in [
        ("phi_j_c_star", "from C*"),
        ("phi_j_f_nr", "from f_NR"),
        ("phi_j_p", "from p"),
    ]
    .iter()
    .enumerate()
    {
        let pts = xy(t, "eps_d", c, &first);
        if pts.iter().any(|q| q.0.is_finite() && q.1.is_finite()) {
            drawn_from.push(&n[5..]);
        }
        p.push(
            Series::new(
                *n,
                pts,
                [Mark::Circle, Mark::Square, Mark::Triangle][k],
                [2usize, 3, 0][k],
            )
            .size(2),
        );
    }
    let line = xy(t, "eps_d", "phi_j_scalejamming2", &first);
    let model = line.iter().any(|q| q.0.is_finite() && q.1.is_finite());
    p.push(Series::new("eq:scalejamming2", line, Mark::Line, 7));
    let mut vertical = false;
    if let Some(f) = d.focus {
        p.guide(Guide::H {
            y: f.phi,
            label: format!("φ = {}", f.phi),
        });
        let e = d.focus_run(&d.sheared).and_then(|r| {
            r.tables
                .get("summary")?
                .get_f64("eps_sj_cstar")
                .ok()?
                .first()
                .copied()
        });
        if let Some(e) = e.filter(|e| e.is_finite()) {
            vertical = true;
            p.guide(Guide::V {
                x: e,
                label: format!("ε_SJ = {}", num(e)),
            });
        }
    }
    if p.points() == 0 {
        return None;
    }
    Some(Figure {
        id: "fig13".into(),
        title: "Fig. 13 — φ_J(H) extracted under shear".into(),
        caption: d.caption(&format!(
            "φ_J(H) computed back from {} along the first shear loading of {}{}; horizontal: the state's φ{}.",
            drawn_from.join(", "),
            d.focus.map(|f| format!("the state at φ = {}", f.phi)).unwrap_or_else(|| "the focus state".into()),
            if model { "; line: eq:scalejamming2 with our constants" } else { " (no eq:scalejamming2 line: the fit did not determine its constants)" },
            if vertical { format!("; vertical: its ε_SJ (C* ≥ {})", d.c0()) } else { format!(" (no ε_SJ: it did not reach C* ≥ {} on its first loading)", d.c0()) }
        )),
        panels: vec![p],
        cols: 1,
    })
}
