//! The paper's figures from our stored tables: each builder takes [`Data`] and returns the
//! figure (or nothing, when the scene has none of its data), never drawing itself.
//!
//! Reference lines (φ_c, φ_J, the criteria C* = 6 and f_NR = 0.82) come from our own fit and
//! analysis parameters, labelled with their values. The paper's values are drawn only as
//! references in their own style (the laws at the paper's constants in the fits figures),
//! never as inputs of anything.

mod fits;
mod iso;
mod models;
mod shear;

use std::collections::BTreeMap;

use crate::pipeline::table::Table;

use super::plot::Figure;

/// The tables of one stage object, by table name.
pub type Tables = BTreeMap<String, Table>;

/// One experiment's object with the labels its name carries.
pub struct Run {
    pub seed: u64,
    pub phi_max: f64,
    /// The shear state's volume fraction (NaN for isotropic experiments).
    pub phi: f64,
    pub tables: Tables,
}

/// The state that Figs. 3b, 4, 11c and 13 follow (the scene's state nearest φ = 0.6584).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Focus {
    pub seed: u64,
    pub phi_max: f64,
    pub phi: f64,
}

#[derive(Default)]
pub struct Data {
    /// The scene in one line (N, seeds, rates): every caption starts with it.
    pub scene: String,
    pub focus: Option<Focus>,
    /// overcompress objects.
    pub comp: Vec<Run>,
    /// analyse.iso objects.
    pub iso: Vec<Run>,
    /// shear objects.
    pub shear: Vec<Run>,
    /// analyse.shear objects.
    pub sheared: Vec<Run>,
    pub fit: Option<Tables>,
    pub predict: Option<Tables>,
    /// The same prediction with the paper's constants.
    pub predict_paper: Option<Tables>,
    pub extract: Option<Tables>,
    pub meso: Option<Tables>,
}

impl Data {
    /// A threshold of the scene's the fit recorded (`c0`, `fnr_threshold`).
    fn threshold(&self, name: &str) -> Option<f64> {
        crate::model::constants::scene_threshold(self.fit.as_ref()?.get("thresholds")?, name)
    }

    /// The scene's C₀ (the C* criterion's threshold).
    pub fn c0(&self) -> f64 {
        self.threshold("c0").unwrap_or(crate::fit::names::C0)
    }

    /// The scene's f_NR threshold.
    pub fn fnr_threshold(&self) -> f64 {
        self.threshold("fnr_threshold")
            .unwrap_or(crate::fit::names::FNR_THRESHOLD)
    }

    /// A fitted constant of ours (None when not fitted).
    pub fn constant(&self, name: &str) -> Option<f64> {
        let t = self.fit.as_ref()?.get("constants")?;
        let names = t.get_str("name").ok()?;
        let i = names.iter().position(|n| n == name)?;
        let v = t.get_f64("value").ok()?[i];
        let failed = !t.get_str("error").ok()?[i].is_empty();
        (v.is_finite() && !failed).then_some(v)
    }

    /// φ_J of cycle `cycle` of one isotropic experiment (mean over seeds when `seed` is None).
    pub fn phi_j(&self, seed: Option<u64>, phi_max: f64, cycle: u64) -> Option<f64> {
        let v: Vec<f64> = self
            .iso
            .iter()
            .filter(|r| r.phi_max == phi_max && seed.is_none_or(|s| s == r.seed))
            .filter_map(|r| {
                let t = r.tables.get("phi_j")?;
                let (c, ok, pj) = (
                    t.get_u64("cycle").ok()?,
                    t.get_bool("converged").ok()?,
                    t.get_f64("phi_j").ok()?,
                );
                (0..t.rows())
                    .find(|&i| c[i] == cycle && ok[i])
                    .map(|i| pj[i])
            })
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    pub fn seeds(&self) -> Vec<u64> {
        let mut s: Vec<u64> = self.comp.iter().map(|r| r.seed).collect();
        s.sort_unstable();
        s.dedup();
        s
    }

    pub fn phi_maxes(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.comp.iter().map(|r| r.phi_max).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }

    fn comp_of(&self, seed: u64, phi_max: f64) -> Option<&Table> {
        self.comp
            .iter()
            .find(|r| r.seed == seed && r.phi_max == phi_max)
            .and_then(|r| r.tables.get("series"))
    }

    fn focus_run<'a>(&self, runs: &'a [Run]) -> Option<&'a Run> {
        let f = self.focus?;
        runs.iter()
            .find(|r| r.seed == f.seed && r.phi_max == f.phi_max && r.phi == f.phi)
    }

    fn caption(&self, what: &str) -> String {
        format!("{what} Scene: {}.", self.scene)
    }
}

/// Column `name` of `t` as (x, y) pairs with `x`, for the rows `keep` selects.
fn xy(t: &Table, x: &str, y: &str, keep: impl Fn(usize) -> bool) -> Vec<(f64, f64)> {
    match (t.get_f64(x), t.get_f64(y)) {
        (Ok(a), Ok(b)) => (0..t.rows())
            .filter(|&i| keep(i))
            .map(|i| (a[i], b[i]))
            .collect(),
        _ => Vec::new(),
    }
}

/// The rows of a series on branch `branch` of cycle `cycle`.
fn on(t: &Table, cycle: u64, branch: i64) -> impl Fn(usize) -> bool + '_ {
    let c = t.get_u64("cycle").unwrap_or(&[]);
    let b = t.get_i64("branch").unwrap_or(&[]);
    move |i| c.get(i) == Some(&cycle) && b.get(i) == Some(&branch)
}

fn max_cycle(t: &Table) -> u64 {
    t.get_u64("cycle")
        .ok()
        .and_then(|c| c.iter().max().copied())
        .unwrap_or(0)
}

/// At most `max` of the points, evenly strided (keeps the SVG of dense scatter plots small).
fn thin(v: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if v.len() <= max {
        return v;
    }
    let stride = v.len().div_ceil(max);
    v.into_iter().step_by(stride).collect()
}

/// `n` points of f on [a, b] (geometric when `log`).
fn curve(a: f64, b: f64, n: usize, log: bool, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            let x = if log {
                a * (b / a).powf(s)
            } else {
                a + (b - a) * s
            };
            (x, f(x))
        })
        .collect()
}

/// Every figure the data can make, in the paper's order.
pub fn all(d: &Data) -> Vec<Figure> {
    let builders: [fn(&Data) -> Option<Figure>; 18] = [
        iso::fig1a,
        iso::fig1b,
        iso::fig2a,
        iso::fig2b,
        shear::fig3b,
        shear::fig4,
        shear::fig5,
        shear::fig6a,
        shear::fig6b,
        shear::fig7,
        models::fig8a,
        models::fig11a,
        models::fig11b,
        models::fig11c,
        models::fig12,
        models::fig13,
        fits::fig_table1,
        fits::fig_table2,
    ];
    builders.iter().filter_map(|b| b(d)).map(readable).collect()
}

/// A figure in the reader's words: its equations by their number in the paper (`eq:strexp`
/// → "eq. (4)"), in its title, caption, panel titles and legend.
fn readable(mut f: Figure) -> Figure {
    use crate::report::names::equations_in;
    f.title = equations_in(&f.title);
    f.caption = equations_in(&f.caption);
    for p in &mut f.panels {
        p.title = equations_in(&p.title);
        for s in &mut p.series {
            s.name = equations_in(&s.name);
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_data_makes_no_figures() {
        assert!(all(&Data::default()).is_empty());
    }

    #[test]
    fn curves_span_their_interval() {
        let c = curve(1.0, 100.0, 3, true, |x| x);
        assert_eq!(c.len(), 3);
        assert!((c[1].0 - 10.0).abs() < 1e-12 && c[2].0 == 100.0);
    }
}
