//! Figs. 3–7: shear jamming, its criteria, the phase diagram and the reversals.

use super::super::plot::{Figure, Guide, Mark, Panel, Series};
use super::{curve, on, thin, xy, Data};
use crate::fit::relations::{scaled, shear_jamming_strain};
use crate::fit::{names, paper};
use crate::report::constants::num;

fn has_xi(t: &crate::pipeline::table::Table) -> bool {
    t.get_f64("xi_x")
        .is_ok_and(|v| v.iter().any(|x| x.is_finite()))
}

fn focus_caption(d: &Data) -> String {
    d.focus
        .map(|f| {
            format!(
                "the state at φ = {} (seed {}, from φ_max = {}, M = 1)",
                f.phi, f.seed, f.phi_max
            )
        })
        .unwrap_or_default()
}

/// Fig. 3b: C* and ξ/L against f_NR along the first shear loading of the focus state.
pub fn fig3b(d: &Data) -> Option<Figure> {
    let t = d.focus_run(&d.shear)?.tables.get("series")?;
    let first = on(t, 1, 1);
    let mut a = Panel::new("(b, left) C* against f_NR, first loading", "f_NR", "C*");
    a.push(Series::new("C*", xy(t, "f_nr", "c_star", &first), Mark::Circle, 0).size(3));
    let (c0, fnr) = (d.c0(), d.fnr_threshold());
    a.guide(Guide::H {
        y: c0,
        label: format!("C* = {c0}"),
    });
    a.guide(Guide::V {
        x: fnr,
        label: format!("f_NR = {fnr}"),
    });
    let mut panels = vec![a];
    if has_xi(t) {
        let mut b = Panel::new("(b, right) strong-network extent ξ/L", "f_NR", "ξ/L");
        for (k, (c, n)) in [
            ("xi_x", "ξ_x/L_x (extension)"),
            ("xi_y", "ξ_y/L_y (compression)"),
            ("xi_z", "ξ_z/L_z"),
        ]
        .iter()
        .enumerate()
        {
            b.push(
                Series::new(
                    *n,
                    xy(t, "f_nr", c, &first),
                    [Mark::Circle, Mark::Square, Mark::Triangle][k],
                    k + 1,
                )
                .size(3),
            );
        }
        b.guide(Guide::V {
            x: fnr,
            label: format!("f_NR = {fnr}"),
        });
        panels.push(b);
    }
    Some(Figure {
        id: "fig3b".into(),
        title: "Fig. 3b — coordination and strong-network extent against f_NR".into(),
        caption: d.caption(&format!(
            "C* and the strong-force network's extent ξ/L (f ≥ 2.2⟨f⟩) in the three directions against the non-rattler fraction along the first shear loading of {}.",
            focus_caption(d)
        )),
        cols: panels.len(),
        panels,
    })
}

/// Accumulated strain Σ|Δε_d| of a series (the x axis of the cycle figures).
fn accumulated(t: &crate::pipeline::table::Table) -> Vec<f64> {
    let e = t.get_f64("eps_d").unwrap_or(&[]);
    let mut acc = Vec::with_capacity(e.len());
    let mut s = 0.0;
    for i in 0..e.len() {
        if i > 0 {
            s += (e[i] - e[i - 1]).abs();
        }
        acc.push(s);
    }
    acc
}

/// Fig. 4: f_NR (top) and ξ/L (bottom) over the shear cycles of the focus state.
pub fn fig4(d: &Data) -> Option<Figure> {
    let t = d.focus_run(&d.shear)?.tables.get("series")?;
    let acc = accumulated(t);
    let col = |c: &str| -> Vec<(f64, f64)> {
        t.get_f64(c)
            .map(|v| acc.iter().copied().zip(v.iter().copied()).collect())
            .unwrap_or_default()
    };
    let mut a = Panel::new(
        "f_NR over the strain cycles",
        "accumulated strain Σ|Δε_d|",
        "f_NR",
    );
    a.push(Series::new("f_NR", col("f_nr"), Mark::Line, 0));
    let fnr = d.fnr_threshold();
    a.guide(Guide::H {
        y: fnr,
        label: format!("f_NR = {fnr}"),
    });
    let mut panels = vec![a];
    if has_xi(t) {
        let mut b = Panel::new("strong-network extent", "accumulated strain Σ|Δε_d|", "ξ/L");
        for (k, (c, n)) in [
            ("xi_x", "ξ_x/L_x"),
            ("xi_y", "ξ_y/L_y"),
            ("xi_z", "ξ_z/L_z"),
        ]
        .iter()
        .enumerate()
        {
            b.push(Series::new(
                *n,
                crate::fit::crossing::running_mean(
                    &col(c).iter().map(|q| q.1).collect::<Vec<_>>(),
                    2,
                )
                .into_iter()
                .zip(acc.iter())
                .map(|(y, x)| (*x, y))
                .collect(),
                Mark::Line,
                k + 1,
            ));
        }
        panels.push(b);
    }
    Some(Figure {
        id: "fig4".into(),
        title: "Fig. 4 — strong clusters over shear cycles".into(),
        caption: d.caption(&format!(
            "f_NR (top) and the strong network's extent ξ/L (bottom, running mean over ±2 samples) against the accumulated shear strain for {}.",
            focus_caption(d)
        )),
        panels,
        cols: 1,
    })
}

/// Fig. 5a–e: p, F_v, τ, τ/p and F_d against φ: the first isotropic loading, the shear
/// samples below and above φ_J, and the relaxed states at the ends of the half cycles.
pub fn fig5(d: &Data) -> Option<Figure> {
    if d.shear.is_empty() {
        return None;
    }
    let seed = d
        .focus
        .map(|f| f.seed)
        .or_else(|| d.seeds().first().copied())?;
    let pm = d
        .focus
        .map(|f| f.phi_max)
        .or_else(|| d.phi_maxes().last().copied())?;
    let pj = d.phi_j(Some(seed), pm, 1);
    let quantities = [
        ("p", "(a) pressure", "p"),
        ("fv", "(b) isotropic fabric", "F_v"),
        ("tau", "(c) shear stress", "τ"),
        ("tau_over_p", "(d) stress ratio", "τ/p"),
        ("fd", "(e) deviatoric fabric", "F_d"),
    ];
    let mut panels = Vec::new();
    for (col, title, ylab) in quantities {
        let mut p = Panel::new(title, "φ", ylab);
        if let Some(t) = d.comp_of(seed, pm) {
            p.push(
                Series::new(
                    "isotropic loading, M = 1",
                    xy(t, "phi", col, on(t, 1, 1)),
                    Mark::Cross,
                    7,
                )
                .size(3),
            );
        }
        let (mut below, mut above, mut sat_l, mut sat_u) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in d.shear.iter().filter(|r| r.seed == seed && r.phi_max == pm) {
            if let Some(t) = r.tables.get("series") {
                let pts = thin(xy(t, "phi", col, |_| true), 150);
                if pj.is_some_and(|j| r.phi < j) {
                    below.extend(pts);
                } else {
                    above.extend(pts);
                }
            }
            if let Some(t) = r.tables.get("saturation") {
                let relaxed = t.get_bool("relaxed").unwrap_or(&[]);
                let branch = t.get_i64("branch").unwrap_or(&[]);
                let at = |b: i64| {
                    move |i: usize| branch.get(i) == Some(&b) && relaxed.get(i) == Some(&true)
                };
                sat_l.extend(xy(t, "phi", col, at(1)));
                sat_u.extend(xy(t, "phi", col, at(-1)));
            }
        }
        p.push(Series::new("shear, φ < ¹φ_J", below, Mark::Cross, 2).size(2));
        p.push(Series::new("shear, φ > ¹φ_J", above, Mark::Cross, 1).size(2));
        p.push(Series::new("relaxed, end of loading", sat_l, Mark::Circle, 5).size(4));
        p.push(Series::new("relaxed, end of unloading", sat_u, Mark::Square, 6).size(4));
        if let Some(c) = d.constant(names::PHI_C) {
            p.guide(Guide::V {
                x: c,
                label: format!("φ_c = {}", num(c)),
            });
        }
        if let Some(j) = pj {
            p.guide(Guide::V {
                x: j,
                label: format!("¹φ_J = {}", num(j)),
            });
        }
        for (name, what) in [
            (names::PHI_C.to_string(), "φ_c"),
            (names::phi_j_first(0.82), "¹φ_J(0.82)"),
        ] {
            if let Some((v, _)) = paper::reference(&name) {
                p.guide(Guide::PaperV {
                    x: v,
                    label: format!("paper: {what} = {v}"),
                });
            }
        }
        // The states of the shown seed and φ_max only (a scene may shear others far above).
        let shown = || {
            d.shear
                .iter()
                .filter(|r| r.seed == seed && r.phi_max == pm)
                .map(|r| r.phi)
        };
        p.x_range = Some((
            d.constant(names::PHI_C)
                .unwrap_or(0.65)
                .min(shown().fold(1.0, f64::min))
                - 0.004,
            pj.unwrap_or(0.67).max(shown().fold(0.0, f64::max)) + 0.01,
        ));
        panels.push(p);
    }
    Some(Figure {
        id: "fig5".into(),
        title: "Fig. 5a–e — isotropic and deviatoric quantities against φ".into(),
        caption: d.caption(&format!(
            "Black ×: the first isotropic loading to φ_max = {pm} (seed {seed}); green and blue: every sample of the shear cycles of states below and above ¹φ_J; cyan circles and brown squares: the states at the ends of the loading and unloading half cycles after relaxation at fixed box. Dashed vertical lines: our φ_c and ¹φ_J; green, dotted or dashed: the paper's (legend)."
        )),
        panels,
        cols: 2,
    })
}

/// (seed, φ_max, φ, ε_SJ, jammed before shear) of one shear experiment.
type Jamming = (u64, f64, f64, f64, bool);

/// Each shear experiment's first-loading ε_SJ by one criterion (NaN where it did not jam).
fn eps_sj(d: &Data, column: &str) -> Vec<Jamming> {
    d.sheared
        .iter()
        .filter_map(|r| {
            let t = r.tables.get("summary")?;
            let e = t.get_f64(column).ok()?.first().copied()?;
            // A first crossing at the first sample (ε_SJ = 0) is a state jammed at ε = 0
            // that unjams under shear for a while: jammed before shear, as Fig. 6a means it.
            let jammed0 = t.get_bool("jammed_initially").ok()?.first().copied()? || e == 0.0;
            Some((r.seed, r.phi_max, r.phi, e, jammed0))
        })
        .collect()
}

/// Fig. 6a: the phase diagram in (φ, ε_d) for the states from the highest φ_max.
pub fn fig6a(d: &Data) -> Option<Figure> {
    let rows = eps_sj(d, "eps_sj_cstar");
    if rows.is_empty() {
        return None;
    }
    let pm = d
        .focus
        .map(|f| f.phi_max)
        .unwrap_or_else(|| rows.iter().map(|r| r.1).fold(0.0, f64::max));
    let amplitude = d
        .shear
        .iter()
        .filter_map(|r| {
            r.tables
                .get("series")?
                .get_f64("eps_d")
                .ok()
                .map(|e| e.iter().fold(0.0f64, |a, b| a.max(b.abs())))
        })
        .fold(0.0, f64::max);
    let mut p = Panel::new("(a) phase diagram", "φ", "ε_d");
    let pick = |f: &dyn Fn(&Jamming) -> bool, y: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r.1 == pm && f(r))
            .map(|r| (r.2, y(r.3)))
            .collect()
    };
    p.push(
        Series::new(
            format!("shear jammed from ε_SJ (C* ≥ {})", d.c0()),
            pick(&|r| !r.4 && r.3.is_finite(), &|e| e),
            Mark::Circle,
            0,
        )
        .size(4),
    );
    p.push(
        Series::new(
            "not jammed within the amplitude",
            pick(&|r| !r.4 && !r.3.is_finite(), &|_| amplitude),
            Mark::Cross,
            7,
        )
        .size(5),
    );
    p.push(
        Series::new(
            "jammed before shear",
            pick(&|r| r.4, &|_| 0.0),
            Mark::Square,
            1,
        )
        .size(4),
    );
    let (c, j) = (d.constant(names::PHI_C), d.phi_j(None, pm, 1));
    let mut line = false;
    if let (Some(c), Some(j), Some(e0), Some(a)) =
        (c, j, d.constant(names::EPS0), d.constant(names::ALPHA))
    {
        line = true;
        p.push(Series::new(
            format!("master curve, our ε^0 = {}, α = {}", num(e0), num(a)),
            curve(c + 1e-3 * (j - c), j - 1e-3 * (j - c), 100, false, |phi| {
                shear_jamming_strain(e0, a, scaled(phi, c, j))
            }),
            Mark::Line,
            0,
        ));
    }
    if let Some(c) = c {
        p.guide(Guide::V {
            x: c,
            label: format!("φ_c = {}: unjammed below", num(c)),
        });
    }
    if let Some(j) = j {
        p.guide(Guide::V {
            x: j,
            label: format!("¹φ_J = {}: jammed above", num(j)),
        });
    }
    p.y_range = Some((-0.02, (amplitude * 1.1).max(0.05)));
    Some(Figure {
        id: "fig6a".into(),
        title: "Fig. 6a — phase diagram".into(),
        caption: d.caption(&format!(
            "States from φ_max = {pm} (M = 1): the strain at which each first jams under shear (C* ≥ {}, its first crossing), states that did not within ±{}, and states jammed before shear. {}",
            d.c0(),
            num(amplitude),
            if line {
                "Line: eq:scalejamming with our ε⁰ and α; below it fragile/unjammed, above shear jammed."
            } else {
                "No eq:scalejamming line: the fit did not determine ε⁰ and α at this scene."
            }
        )),
        panels: vec![p],
        cols: 1,
    })
}

/// Fig. 6b: ε_SJ against φ per φ_max, and the master-curve collapse (its inset).
pub fn fig6b(d: &Data) -> Option<Figure> {
    let rows = eps_sj(d, "eps_sj_cstar");
    if rows.iter().all(|r| !r.3.is_finite()) {
        return None;
    }
    let mut pms: Vec<f64> = rows.iter().map(|r| r.1).collect();
    pms.sort_by(f64::total_cmp);
    pms.dedup();
    let mut a = Panel::new("(b) ε_SJ against φ", "φ", "ε_SJ");
    let mut lines = 0;
    let (c, e0, al) = (
        d.constant(names::PHI_C),
        d.constant(names::EPS0),
        d.constant(names::ALPHA),
    );
    for (k, &pm) in pms.iter().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.1 == pm && r.3.is_finite() && r.3 > 0.0)
            .map(|r| (r.2, r.3))
            .collect();
        if pts.is_empty() {
            // States jammed before shear (ε_SJ = 0) are Fig. 6a's, not this panel's.
            continue;
        }
        a.push(Series::new(format!("φ_max = {pm}"), pts, Mark::Circle, k).size(4));
        if let (Some(c), Some(j), Some(e0), Some(al)) = (c, d.phi_j(None, pm, 1), e0, al) {
            if j > c {
                a.push(Series::new(
                    "",
                    curve(c + 1e-3 * (j - c), j - 1e-3 * (j - c), 100, false, |phi| {
                        shear_jamming_strain(e0, al, scaled(phi, c, j))
                    }),
                    Mark::Line,
                    k,
                ));
                lines += 1;
            }
        }
    }
    let mut b = Panel::new("(b, inset) collapse", "(φ − φ_c)/(¹φ_J − φ_c)", "ε_SJ");
    if let Some(t) = d.fit.as_ref().and_then(|f| f.get("master")) {
        let crit = t.get_str("criterion").unwrap_or(&[]);
        // Colours from the palette's end: the left panel's colours are the φ_max.
        let criteria = [
            ("cstar", format!("C* ≥ {}", d.c0())),
            ("fnr", format!("f_NR ≥ {}", d.fnr_threshold())),
            ("perc", "percolation".to_string()),
        ];
        for (k, (c, n)) in criteria.iter().enumerate() {
            b.push(
                Series::new(
                    n.as_str(),
                    xy(t, "x", "eps_sj", |i| {
                        crit.get(i).map(String::as_str) == Some(*c)
                    }),
                    [Mark::Circle, Mark::Square, Mark::Triangle][k],
                    7 - k,
                )
                .size(4),
            );
        }
    }
    let master = e0.is_some() && al.is_some();
    if let (Some(e0), Some(al)) = (e0, al) {
        b.push(Series::new(
            format!("master curve, our ε^0 = {}, α = {}", num(e0), num(al)),
            curve(0.01, 0.99, 100, false, |x| shear_jamming_strain(e0, al, x)),
            Mark::Line,
            7,
        ));
    }
    paper_master_curve(&mut b, names::EPS0);
    Some(Figure {
        id: "fig6b".into(),
        title: "Fig. 6b — shear jamming strain and its collapse".into(),
        caption: d.caption(&format!(
            "The first-loading strain to shear jam (C* ≥ {}) against φ for states from each φ_max (M = 1){}; right: every criterion's ε_SJ against the scaled distance, {}",
            d.c0(),
            if lines > 0 {
                ", lines eq:scalejamming with our ε⁰, α and each φ_max's ¹φ_J"
            } else {
                " (no eq:scalejamming lines: the fit did not determine ε⁰ and α, or φ_c and ¹φ_J)"
            },
            if master {
                "with the fitted master curve and the paper's (dashed)."
            } else {
                "with the paper's master curve (dashed); ours is not drawn: the fit did not determine ε⁰ and α."
            }
        )),
        panels: vec![a, b],
        cols: 2,
    })
}

/// The law of a collapse panel (against the scaled distance x) at the paper's strain scale
/// `eps0` (ε⁰ or ε⁰,R) and α: a reference, dashed.
fn paper_master_curve(p: &mut Panel, eps0: &str) {
    if let (Some((e0, _)), Some((al, _))) = (paper::reference(eps0), paper::reference(names::ALPHA))
    {
        let what = if eps0 == names::EPS0 {
            "ε^0"
        } else {
            "ε^{0,R}"
        };
        p.push(Series::new(
            format!("paper: {what} = {e0}, α = {al}"),
            curve(0.01, 0.99, 100, false, |x| shear_jamming_strain(e0, al, x)),
            Mark::Dashed,
            7,
        ));
    }
}

/// Fig. 7: the reversal strain ε_SJ,R of states below φ_cr and its collapse.
pub fn fig7(d: &Data) -> Option<Figure> {
    let t = d.fit.as_ref()?.get("reversal")?;
    if t.rows() == 0 {
        return None;
    }
    let mut a = Panel::new("ε^{SJ,R} against φ", "φ", "ε^{SJ,R}");
    a.push(
        Series::new(
            "after the first reversal",
            xy(t, "phi", "eps_sj_r", |_| true),
            Mark::Circle,
            0,
        )
        .size(4),
    );
    let mut b = Panel::new("(inset) collapse", "(φ − φ_c)/(φ_cr − φ_c)", "ε^{SJ,R}");
    let (c, cr, e0, al) = (
        d.constant(names::PHI_C_USED).or(d.constant(names::PHI_C)),
        d.constant(names::PHI_CR),
        d.constant(names::EPS0_R),
        d.constant(names::ALPHA),
    );
    if let (Some(c), Some(cr)) = (c, cr) {
        let phi = t.get_f64("phi").ok()?;
        let e = t.get_f64("eps_sj_r").ok()?;
        b.push(
            Series::new(
                "states",
                phi.iter()
                    .zip(e)
                    .map(|(p, e)| (scaled(*p, c, cr), *e))
                    .collect(),
                Mark::Circle,
                0,
            )
            .size(4),
        );
        a.guide(Guide::V {
            x: cr,
            label: format!("φ_cr = {}", num(cr)),
        });
        a.guide(Guide::V {
            x: c,
            label: format!("φ_c = {}", num(c)),
        });
        if let (Some(e0), Some(al)) = (e0, al) {
            b.push(Series::new(
                format!(
                    "re-jamming law, our ε^{{0,R}} = {}, α = {}",
                    num(e0),
                    num(al)
                ),
                curve(0.01, 0.99, 100, false, |x| shear_jamming_strain(e0, al, x)),
                Mark::Line,
                7,
            ));
            a.push(Series::new(
                format!(
                    "re-jamming law, our ε^{{0,R}} = {}, α = {}",
                    num(e0),
                    num(al)
                ),
                curve(
                    c + 1e-3 * (cr - c),
                    cr - 1e-3 * (cr - c),
                    100,
                    false,
                    |phi| shear_jamming_strain(e0, al, scaled(phi, c, cr)),
                ),
                Mark::Line,
                0,
            ));
        }
    }
    let collapsed = b.points() > 0;
    let law = e0.is_some() && al.is_some() && collapsed;
    let caption = format!(
        "The strain after the first reversal at which states below φ_cr shear jam again, against φ{}{}",
        if collapsed {
            ", and collapsed with the scaled distance to φ_c and φ_cr"
        } else {
            " (no collapse panel: the fit did not determine φ_c or φ_cr)"
        },
        if law {
            "; lines: eq:scalejamming_cr with our ε⁰,R, φ_cr and α."
        } else if collapsed {
            "; no eq:scalejamming_cr line: the fit did not determine ε⁰,R or α."
        } else {
            "."
        }
    );
    let panels = if collapsed {
        paper_master_curve(&mut b, names::EPS0_R);
        vec![a, b]
    } else {
        vec![a]
    };
    Some(Figure {
        id: "fig7".into(),
        title: "Fig. 7 — reversal strains".into(),
        caption: d.caption(&caption),
        cols: panels.len(),
        panels,
    })
}
