//! fit: the paper's constants from every experiment of a scene at once.
//!
//! Inputs: a family `iso/…` of analyse.iso outputs and a family `shear/…` of analyse.shear
//! outputs (the scene wires all of them). Output `constants`: one row per constant with its
//! equation, value, standard error, the seed-to-seed spread (the same computation on each
//! seed's experiments alone, where the scene has several), the paper's value and the
//! difference in units of the combined error of ours and the paper's. The standard error is
//! the fit's (`stderr_fit`: from the Jacobian at the optimum, inflated for serially
//! correlated residuals on the φ_J branches, or propagated), or, where at least two seeds
//! determine the constant, the seed spread's error of the mean if that is larger. A constant whose
//! fit fails has no value and says why. Also `master` and `reversal`: the points of the
//! shear master curves, for the report; and `thresholds`: the scene's C₀ and f_NR threshold
//! the constants depend on. The constants' names are `fit::names`'s.
//!
//! The order of the computation (each step a function of `steps.rs`, using only what the
//! ones before produced):
//! 1. φ_J^1 per φ_max: mean over seeds of the first unloading's φ_J.
//! 2. φ_c: zero crossing of the relaxed saturation p/(φC) (and, as a check, of |τ|) (§3.2.2).
//! 3. `eq:strexp` with φ_c fixed at step 2's (and a variant with φ_c free): μ_i, β_i, φ_J^∞ per
//!    φ_max; then `eq:asymptoticrelation` (α_max, β) and `eq:asymptoticrelation_2`'s ratio.
//! 4. `eq:scalejamming` (ε⁰, α) from (ε_SJ, φ, φ_J^1) of the states with 0 < x < 1, for each
//!    jamming criterion; `eq:scalejamming_cr` (ε⁰,R, φ_cr) with α from the C* fit.
//! 5. Table 1 on the isotropic branches (φ_J of each branch) and on the relaxed saturation
//!    states (φ_J = φ_c: they have forgotten their history); Table 2 from the per-state growth
//!    fits (φ_J = φ_c by default).
//!
//! φ_c in 3–5 is the saturation value, or, when the scene has no jammed saturation states,
//! the `phi_c` parameter if given, else the free strexp fit's (`phi_c_used` says which value).

mod data;
mod out;
mod steps;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

use crate::fit::paper::reference;
use crate::fit::{mean_sd, names};
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;
use data::{read, Data};
use out::{Constant, Out};
use steps::compute;

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "fit",
    inputs: &["iso/*", "shear/*"],
    params: normalise::<FitParams>,
    run: fit_stage,
}];

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    CStar,
    Fnr,
    Percolation,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitParams {
    /// A free-text description of the scene, copied into the table.
    #[serde(default)]
    pub scene: String,
    /// Table 1 on isotropic branches uses points with 0 < φ/φ_J − 1 ≤ this.
    #[serde(default = "x_max")]
    pub table1_x_max: f64,
    /// … and φ/φ_J − 1 ≥ this (0: from jamming up; a scan of it shows how much of a Table 1
    /// constant rests on the points nearest jamming, where the rate matters most).
    #[serde(default)]
    pub table1_x_min: f64,
    /// A relaxed saturation state counts as jammed above this p (for φ_c and Table 1).
    #[serde(default = "p_min")]
    pub sat_p_min: f64,
    /// Use only saturation states that met the relaxation criterion.
    #[serde(default = "yes")]
    pub require_relaxed: bool,
    /// The jamming criterion of `eq:scalejamming` and `eq:scalejamming_cr`.
    #[serde(default = "cstar")]
    pub criterion: Criterion,
    /// Table 2's φ_J: φ_c (the saturation states' own) or the state's initial φ_J^1.
    #[serde(default = "yes")]
    pub table2_phi_c: bool,
    /// Table 2 on the states jammed before the shear only (φ above the first-cycle φ_J of
    /// the packing each was sheared from): eq:stressratioeqn and eq:fabriceqn grow from the
    /// initial (τ/p)⁰ and F_d⁰ of a jammed state, which an unjammed one (p ≈ 0) lacks.
    #[serde(default)]
    pub table2_jammed_only: bool,
    /// Table 2's growth rates β_s, β_F only from states whose τ/p (F_d) rises to its maximum:
    /// the paper's β is the "growth rate" of eq:stressratioeqn from (τ/p)⁰ to (τ/p)^max;
    /// a state that starts unjammed (τ/p of p ≈ 0) or overshoots decays instead, and the
    /// rate of that decay is another quantity.
    #[serde(default = "yes")]
    pub table2_rising_only: bool,
    /// φ_c for a scene without jammed saturation states (e.g. a rate scan of the isotropic
    /// cycles alone, taking φ_c from the converged scene's fit): eq:strexp and what follows
    /// use it where the scene measures none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_c: Option<f64>,
    /// Table 2 on states with φ/φ_J − 1 ≤ this only (none: all; the paper extracted it "for
    /// states with volume fraction close to the jamming volume fraction").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table2_x_max: Option<f64>,
    /// Table 1's φ_J on the saturation states: φ_c (the critical state they reach) or the
    /// initial φ_J^1 of the packing each was sheared from (states at or below it left out).
    #[serde(default = "yes")]
    pub table1_shear_phi_c: bool,
    /// C₀ of `eq:cstareqn` (the scene's `c0`, which analyse.shear's C* criterion also uses).
    #[serde(default = "crate::fit::names::c0")]
    pub c0: f64,
    /// The scene's f_NR threshold of analyse.shear, recorded with the constants (the report
    /// draws it).
    #[serde(default = "crate::fit::names::fnr_threshold")]
    pub fnr_threshold: f64,
    /// α of the contacts' f ∝ δ^α (the material's): `eq:pstareqn` takes p ∝ x^α, as
    /// analyse.iso does. Not written at 1, the paper's linear contacts (their keys stay).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub exponent: f64,
    /// Whether the scene's contacts are the paper's (frictionless, linear). The paper's
    /// values are of those: for a frictional or Hertz scene the constants table and the
    /// fits' points carry no paper value and no difference from it (NULL), since the same
    /// symbol measures another system. Not written when true (the paper's keys stay).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub paper_contacts: bool,
}

fn x_max() -> f64 {
    0.25
}
fn p_min() -> f64 {
    1e-6
}
fn yes() -> bool {
    true
}
fn is_true(x: &bool) -> bool {
    *x
}
fn one() -> f64 {
    1.0
}
fn is_one(x: &f64) -> bool {
    *x == 1.0
}
fn cstar() -> Criterion {
    Criterion::CStar
}

impl Params for FitParams {
    fn check(&self) -> Result<(), String> {
        if !(self.table1_x_max > 0.0 && self.table1_x_max.is_finite()) {
            return Err(format!(
                "table1_x_max = {} must be positive",
                self.table1_x_max
            ));
        }
        if !(self.table1_x_min >= 0.0 && self.table1_x_min < self.table1_x_max) {
            return Err(format!(
                "table1_x_min = {} must lie in [0, table1_x_max = {})",
                self.table1_x_min, self.table1_x_max
            ));
        }
        if !(self.sat_p_min >= 0.0 && self.sat_p_min.is_finite()) {
            return Err(format!("sat_p_min = {} must be ≥ 0", self.sat_p_min));
        }
        if let Some(pc) = self.phi_c.filter(|v| !(*v > 0.0 && *v < 1.0)) {
            return Err(format!("phi_c = {pc} must lie in (0, 1)"));
        }
        if let Some(m) = self.table2_x_max.filter(|v| !(*v > 0.0 && v.is_finite())) {
            return Err(format!("table2_x_max = {m} must be positive"));
        }
        if !(self.exponent >= 0.5 && self.exponent <= 3.0) {
            return Err(format!(
                "exponent = {} (α of f ∝ δ^α) must lie in [0.5, 3]",
                self.exponent
            ));
        }
        names::check_thresholds(self.c0, self.fnr_threshold)
    }
}

fn fit_stage(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: FitParams = parse(v)?;
    let d = read(ctx)?;
    if d.iso.is_empty() && d.shear.is_empty() {
        return Err(StageError::Input(
            "no experiments: give inputs iso/… (analyse.iso) or shear/… (analyse.shear)".into(),
        ));
    }
    let all = compute(&d, &p);
    let spread = seed_spread(&d, &p, &all);
    ctx.write_table("constants", &constants(&all.rows, &spread, &p))?;
    write_points(ctx, &all, &p)
}

/// Each constant's spread over seeds fitted one by one (sd, seeds that gave it): with one
/// seed, none.
fn seed_spread(d: &Data, p: &FitParams, all: &Out) -> Vec<(f64, u64)> {
    let seeds = d.seeds();
    let mut per_seed: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    if seeds.len() > 1 {
        for &s in &seeds {
            for c in compute(&d.of_seed(s), &p).rows {
                if c.error.is_empty() {
                    per_seed.entry(c.name).or_default().push(c.value);
                }
            }
        }
    }
    all.rows
        .iter()
        .map(|c| match per_seed.get(&c.name) {
            Some(v) if v.len() > 1 => (mean_sd(v).1, v.len() as u64),
            Some(v) => (f64::NAN, v.len() as u64),
            None => (f64::NAN, 0),
        })
        .collect()
}

/// The constants table: each value with its error (at least the seeds' error of the mean),
/// the paper's value and the difference in σ.
fn constants(rows: &[Constant], spread: &[(f64, u64)], p: &FitParams) -> Table {
    let paper: Vec<(f64, f64)> = rows
        .iter()
        .map(|c| match reference(&c.name).filter(|_| p.paper_contacts) {
            Some((v, pm)) => (v, pm.unwrap_or(f64::NAN)),
            None => (f64::NAN, f64::NAN),
        })
        .collect();
    // The error of a constant the seeds determine one by one is at least their spread's
    // error of the mean: it holds what the fit's own error cannot (the realisation, and
    // correlations the fit does not model).
    let stderr: Vec<f64> = rows
        .iter()
        .zip(spread)
        .map(|(c, &(sd, n))| {
            let of_seeds = sd / (n as f64).sqrt();
            // A constant the fit did not determine keeps no error, whatever the seeds gave.
            if n >= 2 && of_seeds.is_finite() && c.error.is_empty() {
                c.stderr.max(of_seeds)
            } else {
                c.stderr
            }
        })
        .collect();
    // Δ/σ in the combined error of ours and the paper's (where the paper gives one).
    let diff_sigma: Vec<f64> = rows
        .iter()
        .zip(&paper)
        .zip(&stderr)
        .map(|((c, r), se)| {
            let pm = if r.1.is_finite() { r.1 } else { 0.0 };
            (c.value - r.0) / (se * se + pm * pm).sqrt()
        })
        .collect();
    let t = Table::new()
        .str("name", rows.iter().map(|c| c.name.clone()).collect())
        .str(
            "equation",
            rows.iter().map(|c| c.equation.to_string()).collect(),
        )
        .f64("value", "1", rows.iter().map(|c| c.value).collect())
        .f64("stderr", "1", stderr)
        .f64("stderr_fit", "1", rows.iter().map(|c| c.stderr).collect())
        .f64("seed_spread", "1", spread.iter().map(|s| s.0).collect())
        .u64("seeds", "1", spread.iter().map(|s| s.1).collect())
        .u64(
            "points",
            "1",
            rows.iter().map(|c| c.points as u64).collect(),
        )
        .f64("paper", "1", paper.iter().map(|x| x.0).collect())
        .f64("paper_pm", "1", paper.iter().map(|x| x.1).collect())
        .f64("diff_sigma", "1", diff_sigma)
        .str("scene", vec![p.scene.clone(); rows.len()])
        .str("error", rows.iter().map(|c| c.error.clone()).collect())
        .str("flag", rows.iter().map(|c| c.flag.clone()).collect());
    columns::describe(
        t,
        &[
            ("equation", "the paper's equation label the constant belongs to"),
            ("stderr", "standard error: the fit's, or the seed spread over sqrt(seeds) where that is larger"),
            ("stderr_fit", "the fit's own standard error"),
            ("points", "points the fit used"),
            ("paper", "the paper's value (NULL: the paper gives none, or the scene's contacts are not the paper's frictionless linear ones)"),
            ("paper_pm", "the paper's stated uncertainty (NULL: none stated)"),
            ("diff_sigma", "(ours - paper) in units of the combined uncertainty"),
            ("scene", "the scene the constants were fitted on"),
            ("flag", "a caveat on the value (empty: none)"),
        ],
    )
}

/// The points the report draws (master curves, reversals, the fits' data) and the scene's
/// thresholds the constants depend on.
fn write_points(ctx: &mut Ctx, all: &Out, p: &FitParams) -> Result<(), StageError> {
    let m = &all.master;
    ctx.write_table(
        "master",
        &columns::describe(
            Table::new()
                .u64("seed", "1", m.iter().map(|r| r.0).collect())
                .f64("phi_max", "1", m.iter().map(|r| r.1).collect())
                .f64("phi", "1", m.iter().map(|r| r.2).collect())
                .f64("x", "1", m.iter().map(|r| r.3).collect())
                .f64("eps_sj", "1", m.iter().map(|r| r.4).collect())
                .str("criterion", m.iter().map(|r| r.5.to_string()).collect()),
            &[
                (
                    "x",
                    "scaled distance (phi - phi_c)/(phi_J - phi_c) of eq:scalejamming",
                ),
                (
                    "eps_sj",
                    "shear-jamming strain of the state by the criterion",
                ),
                (
                    "criterion",
                    "the shear-jamming criterion (C*, f_NR or percolation)",
                ),
            ],
        ),
    )?;
    let r = &all.reversal;
    ctx.write_table(
        "reversal",
        &columns::describe(
            Table::new()
                .u64("seed", "1", r.iter().map(|r| r.0).collect())
                .f64("phi_max", "1", r.iter().map(|r| r.1).collect())
                .f64("phi", "1", r.iter().map(|r| r.2).collect())
                .f64("eps_sj_r", "1", r.iter().map(|r| r.3).collect()),
            &[],
        ),
    )?;
    let u = &all.used;
    ctx.write_table(
        "used",
        &Table::new()
            .str("relation", u.iter().map(|r| r.relation.to_string()).collect())
            .str("quantity", u.iter().map(|r| r.quantity.clone()).collect())
            .str("branches", u.iter().map(|r| r.branches.to_string()).collect())
            .f64("x", "1", u.iter().map(|r| r.x).collect())
            .f64("y", "1", u.iter().map(|r| r.y).collect())
            .f64("y_se", "1", u.iter().map(|r| r.y_se).collect())
            .f64("y_fit", "1", u.iter().map(|r| r.y_fit).collect())
            .f64(
                "y_paper",
                "1",
                u.iter()
                    .map(|r| if p.paper_contacts { r.y_paper } else { f64::NAN })
                    .collect(),
            )
            .describe(&[
                ("relation", "the law fitted (the paper's equation label)"),
                ("quantity", "what was fitted: c_star, f_nr, p (Table 1), ratio_max, beta_s, fd_max, beta_f (Table 2)"),
                ("branches", "isotropic branches or the shears' saturation states"),
                ("x", "phi/phi_J - 1 of the point"),
                ("y", "the measured value"),
                ("y_se", "its standard error where the fit weighted by it (NULL: unweighted)"),
                ("y_fit", "the law at our fitted parameters (NULL: the fit failed)"),
                ("y_paper", "the law at the paper's parameters (NULL: the paper gives none, or the scene's contacts are not the paper's)"),
            ]),
    )?;
    // The scene's thresholds the constants depend on, for whoever reads them (the report).
    ctx.write_table(
        "thresholds",
        &columns::describe(
            Table::new()
                .str("name", vec!["c0".into(), "fnr_threshold".into()])
                .f64("value", "1", vec![p.c0, p.fnr_threshold]),
            &[
                (
                    "name",
                    "the scene's threshold: c0 (C* criterion), fnr_threshold (f_NR criterion)",
                ),
                ("value", "its value"),
            ],
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_is_compared_only_for_the_papers_contacts() {
        let rows = vec![Constant {
            name: names::phi_j_first(0.82),
            equation: "eq:pstar",
            value: 0.64,
            stderr: 1e-4,
            points: 3,
            error: String::new(),
            flag: String::new(),
        }];
        let spread = vec![(f64::NAN, 1)];
        let mut p: FitParams = parse(&serde_json::json!({})).unwrap();
        let col =
            |p: &FitParams, name: &str| constants(&rows, &spread, p).get_f64(name).unwrap()[0];
        assert!(col(&p, "paper").is_finite() && col(&p, "diff_sigma").is_finite());
        p.paper_contacts = false;
        for name in ["paper", "paper_pm", "diff_sigma"] {
            assert!(col(&p, name).is_nan(), "{name}");
        }
        assert_eq!(col(&p, "value"), 0.64);
    }
}
