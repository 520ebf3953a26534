//! Figs. 1–2: isotropic over-compression cycles and their jamming densities.

use super::super::plot::{Figure, Guide, Mark, Panel, Series};
use super::{curve, max_cycle, on, xy, Data};
use crate::fit::relations::{asymptotic, strexp};
use crate::fit::{names, paper};
use crate::report::constants::num;

/// The first seed's lowest and highest φ_max (one when the scene has one).
fn extremes(d: &Data) -> Option<(u64, Vec<f64>)> {
    let seed = *d.seeds().first()?;
    let pm = d.phi_maxes();
    let mut v = vec![*pm.first()?];
    if pm.len() > 1 {
        v.push(*pm.last()?);
    }
    Some((seed, v))
}

/// Fig. 1a: p against φ, loading (small) and unloading (big) for M = 1 at the lowest and
/// highest φ_max, and cycle M at the highest; the inset zooms into the jamming region.
pub fn fig1a(d: &Data) -> Option<Figure> {
    let (seed, pms) = extremes(d)?;
    let mut main = Panel::new("(a) p against φ", "φ", "p").log_y();
    let mut inset = Panel::new("(a, inset) near jamming", "φ", "p").log_y();
    let hi = *pms.last()?;
    let marks = [Mark::Triangle, Mark::Circle];
    // A φ_max has the colour it has in every figure (its place among the scene's φ_max).
    let all = d.phi_maxes();
    for (k, &pm) in pms.iter().enumerate() {
        let t = d.comp_of(seed, pm)?;
        let mark = marks[if pms.len() == 1 { 1 } else { k }];
        let col = all.iter().position(|&x| x == pm).unwrap_or(k);
        for (b, hollow, what) in [(1, true, "loading"), (-1, false, "unloading")] {
            let s = Series::new(
                format!("φ_max = {pm}, M = 1 {what}"),
                xy(t, "phi", "p", on(t, 1, b)),
                mark,
                col,
            )
            .hollow_if(hollow);
            main.push(s.clone());
            inset.push(s);
        }
        if let Some(pj) = d.phi_j(Some(seed), pm, 1) {
            let g = Guide::V {
                x: pj,
                label: format!("¹φ_J({pm}) = {}", num(pj)),
            };
            // Crowded on the main panel's range: the inset is where they read.
            main.guide(g.clone());
            inset.guide(g);
        }
    }
    let t = d.comp_of(seed, hi)?;
    let m = max_cycle(t);
    if m > 1 {
        for (b, hollow) in [(1, true), (-1, false)] {
            let what = if b == 1 { "loading" } else { "unloading" };
            let name = format!("φ_max = {hi}, M = {m} {what}");
            // Black: a cycle, not another φ_max.
            let s = Series::new(name, xy(t, "phi", "p", on(t, m, b)), Mark::Square, 7)
                .hollow_if(hollow);
            main.push(s.clone());
            inset.push(s);
        }
        if let Some(pj) = d.phi_j(Some(seed), hi, m) {
            let g = Guide::V {
                x: pj,
                label: format!("^{{{m}}}φ_J({hi}) = {}", num(pj)),
            };
            main.guide(g.clone());
            inset.guide(g);
        }
    }
    // The paper's values from its caption of Fig. 1a.
    for pm in [0.68, 0.82] {
        if let Some((v, _)) = paper::reference(&names::phi_j_first(pm)) {
            let g = Guide::PaperV {
                x: v,
                label: format!("paper: ¹φ_J({pm}) = {v}"),
            };
            main.guide(g.clone());
            inset.guide(g);
        }
    }
    let lo_j = d
        .constant(names::PHI_C)
        .or_else(|| d.phi_j(Some(seed), pms[0], 1))?;
    let hi_j = d.phi_j(Some(seed), hi, m.max(1)).unwrap_or(lo_j + 0.01);
    inset.x_range = Some((lo_j - 0.006, hi_j + 0.012));
    inset.y_range = Some((1e-6, 1e-2));
    if let Some(c) = d.constant(names::PHI_C) {
        inset.guide(Guide::V {
            x: c,
            label: format!("φ_c = {}", num(c)),
        });
    }
    Some(Figure {
        id: "fig1a".into(),
        title: "Fig. 1a — pressure under isotropic over-compression".into(),
        caption: d.caption(&format!(
            "Dimensionless pressure p against φ for seed {seed}: compression from φ_t to φ_max and back (open symbols loading, filled unloading), M = 1 for φ_max = {}, and cycle {m} for φ_max = {hi}. Dashed vertical lines: our φ_J from eq:pstar fits of the unloading branches; green, dotted or dashed: the paper's ¹φ_J from its caption (each in its own pattern, legend).",
            pms.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(" and ")
        )),
        panels: vec![main, inset],
        cols: 2,
    })
}

/// Fig. 1b: scaled pressure p·φ_J/(φC) against −ε_v = ln(φ/φ_J) on the unloading branches,
/// with eq:pstar's p₀(−ε_v)(1 − γ_p(−ε_v)) from each branch's own fit.
pub fn fig1b(d: &Data) -> Option<Figure> {
    let (seed, pms) = extremes(d)?;
    let mut p = Panel::new("(b) scaled pressure", "−ε_v = ln(φ/φ_J)", "p φ_J / (φ C)")
        .log_x()
        .log_y();
    let marks = [Mark::Triangle, Mark::Circle];
    // Colours as in Fig. 1a: a φ_max's place among the scene's, black for cycle M.
    let all = d.phi_maxes();
    for (k, &pm) in pms.iter().enumerate() {
        let Some(run) = d.iso.iter().find(|r| r.seed == seed && r.phi_max == pm) else {
            continue;
        };
        let (Some(b), Some(f)) = (run.tables.get("branches"), run.tables.get("phi_j")) else {
            continue;
        };
        let mark = marks[if pms.len() == 1 { 1 } else { k }];
        let col = all.iter().position(|&x| x == pm).unwrap_or(k);
        let last = max_cycle(b);
        let cycles: Vec<u64> = if last > 1 && k + 1 == pms.len() {
            vec![1, last]
        } else {
            vec![1]
        };
        for m in cycles {
            let (Ok(cy), Ok(phi), Ok(pj), Ok(pr), Ok(c)) = (
                b.get_u64("cycle"),
                b.get_f64("phi"),
                b.get_f64("phi_j"),
                b.get_f64("p"),
                b.get_f64("c"),
            ) else {
                continue;
            };
            let pts: Vec<(f64, f64)> = (0..b.rows())
                .filter(|&i| cy[i] == m && c[i] > 0.0)
                .map(|i| ((phi[i] / pj[i]).ln(), pr[i] * pj[i] / (phi[i] * c[i])))
                .collect();
            let (mk, cl) = if m == 1 {
                (mark, col)
            } else {
                (Mark::Square, 7)
            };
            p.push(Series::new(format!("φ_max = {pm}, M = {m}"), pts.clone(), mk, cl).size(3));
            // The branch's own eq:pstar fit.
            let (Ok(fc), Ok(p0), Ok(g)) =
                (f.get_u64("cycle"), f.get_f64("p0"), f.get_f64("gamma_p"))
            else {
                continue;
            };
            if let Some(i) = (0..f.rows()).find(|&i| fc[i] == m && p0[i].is_finite()) {
                let xmax = pts.iter().map(|q| q.0).fold(0.0, f64::max);
                if xmax > 0.0 {
                    let (p0, g) = (p0[i], g[i]);
                    p.push(Series::new(
                        "",
                        curve(xmax * 1e-3, xmax, 60, true, |x| p0 * x * (1.0 - g * x)),
                        Mark::Line,
                        cl,
                    ));
                }
            }
        }
    }
    if p.points() == 0 {
        return None;
    }
    Some(Figure {
        id: "fig1b".into(),
        title: "Fig. 1b — scaled pressure on the unloading branches".into(),
        caption: d.caption(&format!(
            "p φ_J/(φ C) against ln(φ/φ_J) for the unloading branches of Fig. 1a (seed {seed}); lines: eq:pstar with each branch's fitted p₀ and γ_p."
        )),
        panels: vec![p],
        cols: 1,
    })
}

/// Fig. 2a: φ_J after M cycles for every φ_max (seed mean, seeds as small crosses) with the
/// stretched exponential eq:strexp through our fitted μ, β_i and ^∞φ_J(φ_max).
pub fn fig2a(d: &Data) -> Option<Figure> {
    let mut p = Panel::new("(a) φ_J against M", "M", "φ_J").log_x();
    let (mut lines, mut missing) = (0, Vec::new());
    for (k, &pm) in d.phi_maxes().iter().enumerate() {
        let mut mean = Vec::new();
        let mut each = Vec::new();
        let last = d
            .iso
            .iter()
            .filter(|r| r.phi_max == pm)
            .filter_map(|r| r.tables.get("phi_j").map(max_cycle))
            .max()
            .unwrap_or(0);
        for m in 1..=last {
            if let Some(v) = d.phi_j(None, pm, m) {
                mean.push((m as f64, v));
            }
            for s in d.seeds() {
                if let Some(v) = d.phi_j(Some(s), pm, m) {
                    each.push((m as f64, v));
                }
            }
        }
        p.push(Series::new(format!("φ_max = {pm}"), mean, Mark::Circle, k).size(4));
        if d.seeds().len() > 1 {
            p.push(Series::new("", each, Mark::Cross, k).size(3));
        }
        let name = names::phi_j_inf(pm);
        if let (Some(inf), Some(c), Some(mu), Some(b)) = (
            d.constant(&name),
            d.constant(names::PHI_C_USED),
            d.constant(names::MU_I),
            d.constant(names::BETA_I),
        ) {
            p.push(Series::new(
                "",
                curve(1.0, (last as f64).max(2.0) * 3.0, 80, true, |m| {
                    strexp(inf, c, mu, b, m)
                }),
                Mark::Line,
                k,
            ));
            lines += 1;
        } else {
            missing.push(pm.to_string());
        }
    }
    if let Some(c) = d.constant(names::PHI_C) {
        p.guide(Guide::H {
            y: c,
            label: format!("φ_c = {}", num(c)),
        });
    }
    if p.points() == 0 {
        return None;
    }
    Some(Figure {
        id: "fig2a".into(),
        title: "Fig. 2a — jamming density after M cycles".into(),
        caption: d.caption(&format!(
            "φ_J of each unloading branch against the cycle number M, {}{}{}",
            if d.seeds().len() > 1 { "mean over seeds (circles) and each seed (crosses)" } else { "one seed (circles)" },
            if lines > 0 {
                "; lines: eq:strexp with our μ, β_i and ^∞φ_J(φ_max)"
            } else {
                ""
            },
            if missing.is_empty() {
                ".".to_string()
            } else {
                format!(
                    "; no eq:strexp line at φ_max = {}: the fit did not determine μ, β_i or ^∞φ_J there.",
                    missing.join(", ")
                )
            }
        )),
        panels: vec![p],
        cols: 1,
    })
}

/// Fig. 2b: ¹φ_J and ^∞φ_J against φ_max with eq:asymptoticrelation; the J-segment
/// [φ_c, ^∞φ_J(max)] shaded.
pub fn fig2b(d: &Data) -> Option<Figure> {
    let pms = d.phi_maxes();
    let first: Vec<(f64, f64)> = pms
        .iter()
        .filter_map(|&pm| Some((pm, d.constant(&names::phi_j_first(pm))?)))
        .collect();
    let inf: Vec<(f64, f64)> = pms
        .iter()
        .filter_map(|&pm| Some((pm, d.constant(&names::phi_j_inf(pm))?)))
        .collect();
    if first.is_empty() && inf.is_empty() {
        return None;
    }
    let mut p = Panel::new("(b) ¹φ_J and ^∞φ_J against φ_max", "φ_max", "φ_J");
    let no_first = first.is_empty();
    p.push(Series::new("¹φ_J (M = 1)", first, Mark::Circle, 0).size(4));
    p.push(Series::new("^∞φ_J (eq:strexp)", inf.clone(), Mark::Square, 1).size(4));
    let mut drawn = Vec::new();
    if let (Some(c), Some(a), Some(b)) = (
        d.constant(names::PHI_C_USED),
        d.constant(names::ALPHA_MAX),
        d.constant(names::BETA),
    ) {
        let (lo, hi) = (pms[0].min(c + 1e-3), pms[pms.len() - 1] + 0.02);
        p.push(Series::new(
            "eq:asymptoticrelation",
            curve(c * (1.0 + 1e-6), hi.max(lo + 0.01), 80, false, |x| {
                asymptotic(c, a, b, x)
            }),
            Mark::Line,
            1,
        ));
        let top = inf.iter().map(|q| q.1).fold(c, f64::max);
        p.guide(Guide::HBand {
            y0: c,
            y1: top,
            label: format!("J-segment [{}, {}]", num(c), num(top)),
        });
        drawn.push("line: eq:asymptoticrelation with our α_max and β; shaded: the J-segment from our φ_c to the largest ^∞φ_J");
    }
    let points = match (inf.is_empty(), no_first) {
        (false, false) => {
            "Our ¹φ_J (first cycle) and ^∞φ_J (the stretched exponential's limit) against φ_max"
        }
        (true, _) => {
            "Our ¹φ_J (first cycle) against φ_max (no ^∞φ_J: the fit of eq:strexp did not converge)"
        }
        (false, true) => "Our ^∞φ_J (the stretched exponential's limit) against φ_max",
    };
    let rest = if drawn.is_empty() {
        "; no eq:asymptoticrelation line: the fit did not determine φ_c, α_max or β.".to_string()
    } else {
        format!("; {}.", drawn.join("; "))
    };
    Some(Figure {
        id: "fig2b".into(),
        title: "Fig. 2b — the range of jamming densities".into(),
        caption: d.caption(&format!("{points}{rest}")),
        panels: vec![p],
        cols: 1,
    })
}
