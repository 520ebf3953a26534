//! Scenes side by side (`memjam compare`): one protocol at several materials, such as the
//! friction scan's three μ. From each scene's stored analyses: φ_J of every unloading branch,
//! and per sheared state whether it was jammed at rest, whether the shear jammed it, and the
//! relaxed state's C* before the shear. The statistics, the table a user re-plots from, the
//! figure and the page are here; reading the store is the command line's.

use std::collections::BTreeMap;

use super::plot::{Figure, Guide, Mark, Panel, Series};
use super::rate_law::mean_sd;
use crate::fit::curve::{fit_curve, Param};
use crate::fit::FitResult;
use crate::pipeline::table::Table;

/// One unloading branch's φ_J (NaN where its fit failed).
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    pub seed: u64,
    pub cycle: u64,
    pub phi_j: f64,
}

/// One sheared state's first loading.
#[derive(Clone, Debug, PartialEq)]
pub struct Shear {
    pub seed: u64,
    /// The state's nominal φ (its stage's).
    pub phi: f64,
    /// The analysis's verdict: C* ≥ C₀ throughout the first loading (never unjammed by it).
    pub jammed_initially: bool,
    /// ε_SJ by C* (0 when jammed throughout; NaN: not jammed for good within the amplitude).
    pub eps_sj: f64,
    /// The relaxed state before the shear: C* (NaN without non-rattlers) and p.
    pub c_star_0: f64,
    pub p_0: f64,
}

/// One scene's runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// What tells it apart from the others ("μ = 0.5").
    pub label: String,
    /// The pipeline file's name.
    pub pipeline: String,
    /// The C₀ its shear analyses judged by.
    pub c0: f64,
    /// Its contacts' force exponent α (f ∝ δ^α: 1 Hooke, 3/2 Hertz).
    pub exponent: f64,
    pub branches: Vec<Branch>,
    pub shears: Vec<Shear>,
}

/// A mean with its seed spread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub sd: f64,
    pub n: usize,
}

fn stat(x: impl Iterator<Item = f64>) -> Stat {
    let (mean, sd, n) = mean_sd(x);
    Stat { mean, sd, n }
}

/// A relaxed state holds a pressure from this p on (dimensionless, p = P·2⟨r⟩/k): an
/// unjammed one relaxes to p = 0 but for the last overlaps the relaxation's kinetic-energy
/// tolerance leaves, orders of magnitude below.
pub const P_JAMMED: f64 = 1e-6;

/// One sheared φ of a scene over its seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub phi: f64,
    pub seeds: usize,
    /// Fractions of the seeds jammed at rest (the relaxed state before the shear holds a
    /// pressure, p ≥ [`P_JAMMED`], and has C* ≥ C₀), and jammed by the end of the loading
    /// (a finite ε_SJ: at rest or by the shear).
    pub at_rest: f64,
    pub jammed: f64,
    /// ε_SJ of the states the shear jammed (those not jammed at rest).
    pub eps_sj: Stat,
    pub c_star_0: Stat,
    pub p_0: Stat,
}

impl Scene {
    /// φ_J per cycle over the seeds.
    pub fn phi_j(&self) -> BTreeMap<u64, Stat> {
        let mut by: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for b in &self.branches {
            by.entry(b.cycle).or_default().push(b.phi_j);
        }
        by.into_iter()
            .map(|(c, v)| (c, stat(v.into_iter())))
            .collect()
    }

    /// The first unloading's φ_J, seed mean (NaN without it).
    pub fn phi_j1(&self) -> f64 {
        self.phi_j().get(&1).map_or(f64::NAN, |s| s.mean)
    }

    /// Whether a sheared state was jammed before its shear: its relaxed state holds a
    /// pressure and its C* reaches the scene's C₀.
    pub fn at_rest(&self, s: &Shear) -> bool {
        s.p_0 >= P_JAMMED && s.c_star_0 >= self.c0
    }

    /// The relaxed states that hold a pressure (p ≥ [`P_JAMMED`] before the shear) and
    /// have non-rattlers.
    fn holding_pressure(&self) -> impl Iterator<Item = &Shear> {
        self.shears
            .iter()
            .filter(|s| s.p_0 >= P_JAMMED && s.c_star_0.is_finite())
    }

    /// The isostatic contact number of this scene's contacts, from its relaxed jammed
    /// states (every seed and φ): C* = C₀ + C₁·p^{1/(2α)} extrapolated to p → 0 (Z − Z_c ∝
    /// (φ − φ_c)^{1/2} and p ∝ (φ − φ_c)^α: √p for linear contacts, O'Hern et al. 2003;
    /// p^{1/3} for Hertz). Static states, unlike the unloading branches analyse.iso reads
    /// C₀ from, whose samples near φ_J still move. [C₀, C₁] with their errors, or why not.
    pub fn c0_static(&self) -> Result<FitResult, String> {
        let k = 0.5 / self.exponent;
        let pts: Vec<(f64, f64)> = self
            .holding_pressure()
            .map(|s| (s.p_0.powf(k), s.c_star_0))
            .collect();
        if pts.len() < 3 {
            return Err(format!("{} relaxed jammed states (3 needed)", pts.len()));
        }
        let y: Vec<f64> = pts.iter().map(|p| p.1).collect();
        fit_curve(
            &[
                Param::new("c0", 5.0, 2.0, 8.0),
                Param::new("c1", 10.0, -1e3, 1e3),
            ],
            &y,
            None,
            |t, i| t[0] + t[1] * pts[i].0,
        )
        .map_err(|e| e.to_string())
    }

    /// The sheared states by φ, over their seeds.
    pub fn states(&self) -> Vec<State> {
        let mut by: BTreeMap<u64, Vec<&Shear>> = BTreeMap::new();
        for s in &self.shears {
            by.entry(s.phi.to_bits()).or_default().push(s);
        }
        let mut out: Vec<State> = by
            .into_values()
            .map(|v| {
                let n = v.len();
                let frac = |f: &dyn Fn(&Shear) -> bool| {
                    v.iter().filter(|s| f(s)).count() as f64 / n as f64
                };
                State {
                    phi: v[0].phi,
                    seeds: n,
                    at_rest: frac(&|s| self.at_rest(s)),
                    jammed: frac(&|s| s.eps_sj.is_finite()),
                    eps_sj: stat(v.iter().filter(|s| !self.at_rest(s)).map(|s| s.eps_sj)),
                    c_star_0: stat(v.iter().map(|s| s.c_star_0)),
                    p_0: stat(v.iter().map(|s| s.p_0)),
                }
            })
            .collect();
        out.sort_by(|a, b| a.phi.total_cmp(&b.phi));
        out
    }
}

/// Every branch and state of every scene, one row each (`kind` branch or shear).
pub fn table(scenes: &[Scene]) -> Table {
    let mut r: (Vec<String>, Vec<String>, Vec<String>, Vec<u64>) = Default::default();
    let (mut cycle, mut phi, mut phi_j, mut rest, mut eps, mut cs, mut p0, mut c0) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let nan = f64::NAN;
    for s in scenes {
        for b in &s.branches {
            r.0.push(s.label.clone());
            r.1.push(s.pipeline.clone());
            r.2.push("branch".into());
            r.3.push(b.seed);
            cycle.push(b.cycle);
            phi.push(nan);
            phi_j.push(b.phi_j);
            rest.push(false);
            eps.push(nan);
            cs.push(nan);
            p0.push(nan);
            c0.push(s.c0);
        }
        for h in &s.shears {
            r.0.push(s.label.clone());
            r.1.push(s.pipeline.clone());
            r.2.push("shear".into());
            r.3.push(h.seed);
            cycle.push(0);
            phi.push(h.phi);
            phi_j.push(nan);
            rest.push(h.jammed_initially);
            eps.push(h.eps_sj);
            cs.push(h.c_star_0);
            p0.push(h.p_0);
            c0.push(s.c0);
        }
    }
    Table::new()
        .str("scene", r.0)
        .str("pipeline", r.1)
        .str("kind", r.2)
        .u64("seed", "1", r.3)
        .u64("cycle", "1", cycle)
        .f64("phi", "1", phi)
        .f64("phi_j", "1", phi_j)
        .bool("jammed_initially", rest)
        .f64("eps_sj", "1", eps)
        .f64("c_star_0", "1", cs)
        .f64("p_0", "1", p0)
        .f64("c0", "1", c0)
        .describe(&[
            ("scene", "what tells the scene apart (its material)"),
            ("pipeline", "the scene's pipeline file"),
            ("kind", "branch (an unloading branch's φ_J) or shear (a sheared state's first loading)"),
            ("cycle", "the branch's over-compression cycle, 1-based (0 for a shear)"),
            ("phi", "volume fraction of the sheared state (NULL for a branch)"),
            ("phi_j", "jamming volume fraction of the branch, eq:pstareqn (NULL for a shear)"),
            ("jammed_initially", "C* >= C0 throughout the first loading: jammed before any shear"),
            ("eps_sj", "shear-jamming strain by C* (0: jammed initially; NULL: not jammed for good within the amplitude)"),
            ("c_star_0", "C* of the relaxed state before the shear (NULL without non-rattlers)"),
            ("p_0", "dimensionless pressure of the relaxed state before the shear"),
            ("c0", "the C0 the scene's shear analyses judge jamming by"),
        ])
}

fn error_bars(points: &[(f64, Stat)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .filter(|(_, s)| s.n > 1 && s.sd.is_finite())
        .flat_map(|&(x, s)| [(x, s.mean - s.sd), (x, s.mean + s.sd)])
        .collect()
}

/// φ_J against cycle (and its growth from cycle 1), and the jammed fractions against φ and
/// against φ − ¹φ_J of each scene.
pub fn figure(scenes: &[Scene]) -> Figure {
    let mut pj = Panel::new("φ_J of each unloading branch", "cycle", "φ_J");
    let mut growth = Panel::new("growth of φ_J from the first cycle", "cycle", "φ_J − ¹φ_J");
    let mut abs = Panel::new(
        "jammed fraction of the sheared states",
        "φ",
        "fraction of seeds",
    );
    let mut rel = Panel::new(
        "jammed fraction against the distance to ¹φ_J",
        "φ − ¹φ_J",
        "fraction of seeds",
    );
    for p in [&mut abs, &mut rel] {
        p.y_range = Some((-0.05, 1.05));
    }
    rel.guide(Guide::V {
        x: 0.0,
        label: "¹φ_J of each scene".into(),
    });
    for (k, s) in scenes.iter().enumerate() {
        let by = s.phi_j();
        let j1 = s.phi_j1();
        let pts: Vec<(f64, Stat)> = by.iter().map(|(&c, &st)| (c as f64, st)).collect();
        let line = |f: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
            pts.iter().map(|&(c, st)| (c, f(st.mean))).collect()
        };
        pj.push(Series::new(s.label.clone(), line(&|m| m), Mark::Circle, k));
        pj.push(Series::new("", line(&|m| m), Mark::Line, k));
        pj.push(Series::new("", error_bars(&pts), Mark::ErrorBar, k));
        let shifted: Vec<(f64, Stat)> = pts
            .iter()
            .map(|&(c, st)| {
                (
                    c,
                    Stat {
                        mean: st.mean - j1,
                        ..st
                    },
                )
            })
            .collect();
        growth.push(Series::new(
            s.label.clone(),
            line(&|m| m - j1),
            Mark::Circle,
            k,
        ));
        growth.push(Series::new("", line(&|m| m - j1), Mark::Line, k));
        growth.push(Series::new("", error_bars(&shifted), Mark::ErrorBar, k));
        let states = s.states();
        for (p, dx) in [(&mut abs, 0.0), (&mut rel, j1)] {
            let at = |f: &dyn Fn(&State) -> f64| -> Vec<(f64, f64)> {
                states.iter().map(|st| (st.phi - dx, f(st))).collect()
            };
            p.push(Series::new(
                format!("{}: jammed after the shear", s.label),
                at(&|st| st.jammed),
                Mark::Circle,
                k,
            ));
            p.push(Series::new("", at(&|st| st.jammed), Mark::Line, k));
            p.push(
                Series::new(
                    format!("{}: jammed at rest", s.label),
                    at(&|st| st.at_rest),
                    Mark::Square,
                    k,
                )
                .hollow_if(true),
            );
        }
    }
    let labels: Vec<&str> = scenes.iter().map(|s| s.label.as_str()).collect();
    Figure {
        id: "compare".into(),
        title: format!("Scenes side by side: {}", labels.join(", ")),
        caption: format!(
            "{}. φ_J: seed mean ± sd of each unloading branch (eq:pstareqn). Sheared states: the \
             fraction of seeds jammed at rest (the relaxed state before the shear holds a \
             pressure, p ≥ 10⁻⁶, and has C* ≥ C₀) and jammed by the end of the first loading \
             (a finite ε_SJ by C*: at rest or by the shear), against φ and against φ − ¹φ_J of \
             their own scene.",
            scenes
                .iter()
                .map(|s| format!("{} ({}, C₀ = {})", s.label, s.pipeline, s.c0))
                .collect::<Vec<_>>()
                .join("; ")
        ),
        panels: vec![pj, growth, abs, rel],
        cols: 2,
    }
}

fn fmt(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

fn pm(s: Stat, digits: usize) -> String {
    match s.n {
        0 => "—".into(),
        1 => fmt(s.mean, digits),
        _ => format!("{} ± {}", fmt(s.mean, digits), fmt(s.sd, digits)),
    }
}

/// A pressure: 0 where no seed holds any, otherwise in powers of ten.
fn pm_e(s: Stat) -> String {
    let e = |x: f64| {
        if x == 0.0 {
            "0".to_string()
        } else if x.is_finite() {
            format!("{x:.1e}")
        } else {
            "—".into()
        }
    };
    match s.n {
        0 => "—".into(),
        1 => e(s.mean),
        _ => format!("{} ± {}", e(s.mean), e(s.sd)),
    }
}

/// Per scene: the C₀ its analyses judged by, and the static one its relaxed states give.
pub fn c0_rows(scenes: &[Scene]) -> Vec<Vec<String>> {
    scenes
        .iter()
        .map(|s| {
            let n = s.holding_pressure().count();
            let (c0, c1) = match s.c0_static() {
                Ok(f) => (
                    format!("{} ± {}", fmt(f.theta[0], 3), fmt(f.stderr[0], 3)),
                    format!("{} ± {}", fmt(f.theta[1], 1), fmt(f.stderr[1], 1)),
                ),
                Err(why) => (format!("— ({why})"), "—".into()),
            };
            vec![s.label.clone(), fmt(s.c0, 3), c0, c1, n.to_string()]
        })
        .collect()
}

pub const C0_HEAD: [&str; 5] = [
    "scene",
    "C₀ judged by",
    "C₀ static (C* → p = 0)",
    "C₁ of C* = C₀ + C₁·p^{1/(2α)}",
    "relaxed jammed states",
];

/// The statistics as rows: per scene and cycle (φ_J), per scene and state (the shears).
pub fn rows(scenes: &[Scene]) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
    let mut iso = Vec::new();
    let mut sh = Vec::new();
    for s in scenes {
        let j1 = s.phi_j1();
        for (c, st) in s.phi_j() {
            iso.push(vec![
                s.label.clone(),
                c.to_string(),
                pm(st, 5),
                fmt(st.mean - j1, 5),
                st.n.to_string(),
            ]);
        }
        for st in s.states() {
            sh.push(vec![
                s.label.clone(),
                fmt(st.phi, 4),
                fmt(st.phi - j1, 4),
                st.seeds.to_string(),
                fmt(st.at_rest, 2),
                fmt(st.jammed, 2),
                pm(st.eps_sj, 3),
                pm(st.c_star_0, 3),
                pm_e(st.p_0),
            ]);
        }
    }
    (iso, sh)
}

pub const ISO_HEAD: [&str; 5] = ["scene", "cycle", "φ_J (mean ± sd)", "φ_J − ¹φ_J", "seeds"];
pub const SHEAR_HEAD: [&str; 9] = [
    "scene",
    "φ",
    "φ − ¹φ_J",
    "seeds",
    "jammed at rest",
    "jammed after shear",
    "ε_SJ (shear-jammed)",
    "relaxed C*",
    "relaxed p",
];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn html_table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut h = String::from("<table>\n<tr>");
    for c in head {
        h += &format!("<th>{}</th>", esc(c));
    }
    h += "</tr>\n";
    for r in rows {
        h += "<tr>";
        for c in r {
            h += &format!("<td>{}</td>", esc(c));
        }
        h += "</tr>\n";
    }
    h + "</table>\n"
}

/// index.html: the figure (compare.svg beside it), its caption and the two tables.
pub fn page(scenes: &[Scene], fig: &Figure) -> String {
    let (iso, sh) = rows(scenes);
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>\n\
         <style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}}\
         table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:2px 8px;\
         text-align:right}}img{{max-width:100%}}</style></head><body>\n<h1>{title}</h1>\n\
         <figure><img src=\"compare.svg\" alt=\"{title}\"><figcaption>{caption}</figcaption></figure>\n\
         <h2>φ_J per cycle</h2>\n{iso}<h2>Sheared states (first loading)</h2>\n{sh}\
         <h2>C₀: the isostatic contact number</h2>\n<p>From the relaxed jammed states \
         (p ≥ 10⁻⁶) before their shears: C* = C₀ + C₁·p^{{1/(2α)}} (α the force exponent: √p for \
         linear contacts) fitted over every seed and φ, C₀ its value at p = 0.</p>\n{c0}\
         <p>Every row: compare.parquet and compare.csv beside this page (one row per branch and \
         per sheared state and seed).</p>\n</body></html>\n",
        title = esc(&fig.title),
        caption = esc(&fig.caption),
        iso = html_table(&ISO_HEAD, &iso),
        sh = html_table(&SHEAR_HEAD, &sh),
        c0 = html_table(&C0_HEAD, &c0_rows(scenes)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        let shear = |seed, phi, rest: bool, eps| Shear {
            seed,
            phi,
            jammed_initially: rest,
            eps_sj: eps,
            c_star_0: 5.0,
            p_0: if rest { 1e-4 } else { 1e-9 },
        };
        Scene {
            label: "μ = 0.5".into(),
            pipeline: "mu0.5.toml".into(),
            c0: 4.6,
            exponent: 1.0,
            branches: vec![
                Branch {
                    seed: 1,
                    cycle: 1,
                    phi_j: 0.600,
                },
                Branch {
                    seed: 2,
                    cycle: 1,
                    phi_j: 0.602,
                },
                Branch {
                    seed: 1,
                    cycle: 2,
                    phi_j: 0.606,
                },
                Branch {
                    seed: 2,
                    cycle: 2,
                    phi_j: f64::NAN,
                },
            ],
            shears: vec![
                shear(1, 0.59, false, f64::NAN),
                shear(2, 0.59, false, 0.2),
                shear(1, 0.603, true, 0.0),
                shear(2, 0.603, false, 0.1),
            ],
        }
    }

    #[test]
    fn fractions_and_means_count_what_each_seed_did() {
        let s = scene();
        let j = s.phi_j();
        assert!((j[&1].mean - 0.601).abs() < 1e-12 && j[&1].n == 2);
        // A failed fit is left out, not averaged in.
        assert!((j[&2].mean - 0.606).abs() < 1e-12 && j[&2].n == 1);
        let st = s.states();
        assert_eq!(st.len(), 2);
        assert_eq!((st[0].at_rest, st[0].jammed, st[0].eps_sj.n), (0.0, 0.5, 1));
        assert_eq!((st[1].at_rest, st[1].jammed), (0.5, 1.0));
        // ε_SJ averages only the states the shear jammed.
        assert!((st[1].eps_sj.mean - 0.1).abs() < 1e-12 && st[1].eps_sj.n == 1);
        let t = table(&[s.clone()]);
        assert_eq!(t.rows(), 8);
        let f = figure(&[s]);
        assert_eq!(f.panels.len(), 4);
        // The relative panel puts the state 0.603 at 0.603 − 0.601.
        let rel = &f.panels[3].series[0].points;
        assert!((rel[1].0 - 0.002).abs() < 1e-12 && rel[1].1 == 1.0);
    }

    #[test]
    fn the_static_c0_is_the_relaxed_states_c_star_at_zero_pressure() {
        let mut s = scene();
        // C* = 6 + 12·√p on five relaxed states; two unjammed ones (p = 0, and the last
        // overlaps of a relaxation) are left out.
        let two = |p: f64| Shear {
            seed: 1,
            phi: 0.61,
            jammed_initially: true,
            eps_sj: 0.0,
            c_star_0: 6.0 + 12.0 * p.sqrt(),
            p_0: p,
        };
        s.shears = vec![two(1e-4), two(4e-4)];
        assert!(s.c0_static().unwrap_err().contains("3 needed"));
        s.shears = [1e-5f64, 4e-5, 1e-4, 3e-4, 8e-4, 0.0, 1e-9]
            .iter()
            .enumerate()
            .map(|(k, &p)| Shear {
                seed: 1 + k as u64,
                phi: 0.61,
                jammed_initially: p > 0.0,
                eps_sj: f64::NAN,
                c_star_0: if p > 0.0 {
                    6.0 + 12.0 * p.sqrt()
                } else {
                    f64::NAN
                },
                p_0: p,
            })
            .collect();
        let f = s.c0_static().unwrap();
        assert_eq!(f.n, 5);
        assert!((f.theta[0] - 6.0).abs() < 1e-6 && (f.theta[1] - 12.0).abs() < 1e-4);
        // Hertz: C* − C₀ goes with p^{1/3}.
        s.exponent = 1.5;
        for h in s.shears.iter_mut().filter(|h| h.p_0 > 0.0) {
            h.c_star_0 = 5.0 + 3.0 * h.p_0.powf(1.0 / 3.0);
        }
        let f = s.c0_static().unwrap();
        assert!((f.theta[0] - 5.0).abs() < 1e-6, "{:?}", f.theta);
    }
}
