//! analyse.iso: φ_J of every unloading branch of an overcompress series (`eq:pstar`), with
//! φ_J, p₀, γ_p free and, as a variant, with p₀ fixed at the median of this experiment's own
//! free fits. The window is the branch's small-p part, p_lo < p < p_hi (parameters). A branch
//! whose fit fails is reported as failed, with the reason, never as a number.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::Labels;
use crate::fit::phi_j::{fit_branch, Branch};
use crate::fit::relations::fit_c_star_free;
use crate::fit::FitResult;
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;

pub static KIND: StageKind = StageKind {
    name: "analyse.iso",
    inputs: &["series"],
    params: normalise::<AnalyseIso>,
    run: analyse_iso,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyseIso {
    #[serde(default)]
    pub labels: Labels,
    #[serde(default = "p_lo")]
    pub p_lo: f64,
    #[serde(default = "p_hi")]
    pub p_hi: f64,
    #[serde(default = "min_points")]
    pub min_points: usize,
    /// α of the contacts' f ∝ δ^α (the material's `NormalLaw::force_exponent`): p grows as
    /// (−ε_v)^α above φ_J. Not written at 1, the paper's linear contacts (their keys stay).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub exponent: f64,
    /// C₀ measured per branch: `eq:cstareqn` with C₀ free on the jammed samples (p > p_lo)
    /// up to φ/φ_J − 1 = c0_x_max. The frictional scenes' C₀ is read here (issue 32: "C₀
    /// comes from the contact number measured at that μ's isotropic φ_J").
    #[serde(default = "c0_x_max")]
    pub c0_x_max: f64,
}

fn c0_x_max() -> f64 {
    0.1
}

fn one() -> f64 {
    1.0
}
fn is_one(x: &f64) -> bool {
    *x == 1.0
}

fn p_lo() -> f64 {
    2e-4
}
fn p_hi() -> f64 {
    5e-3
}
fn min_points() -> usize {
    6
}

impl Params for AnalyseIso {
    fn check(&self) -> Result<(), String> {
        if !(self.p_lo >= 0.0 && self.p_hi > self.p_lo && self.p_hi.is_finite()) {
            return Err(format!(
                "the window needs 0 ≤ p_lo < p_hi, got {} and {}",
                self.p_lo, self.p_hi
            ));
        }
        if !(self.exponent >= 0.5 && self.exponent <= 3.0) {
            return Err(format!(
                "exponent = {} (α of f ∝ δ^α) must lie in [0.5, 3]",
                self.exponent
            ));
        }
        if !(self.c0_x_max > 0.0 && self.c0_x_max <= 1.0) {
            return Err(format!(
                "c0_x_max = {} (the last φ/φ_J − 1 of the C₀ fit) must lie in (0, 1]",
                self.c0_x_max
            ));
        }
        if self.min_points < 4 {
            return Err(format!(
                "min_points = {} must be at least 4",
                self.min_points
            ));
        }
        Ok(())
    }
}

struct Row {
    cycle: u64,
    n: usize,
    free: Result<FitResult, String>,
    fixed: Option<Result<FitResult, String>>,
    /// [C₀, C₁, θ] of the branch's C*, and its number of points.
    c0: (Result<FitResult, String>, usize),
}

pub(super) fn analyse_iso(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let a: AnalyseIso = parse(v)?;
    let t = ctx.input_table("series", "series")?;
    let (phi, p, c) = (t.get_f64("phi")?, t.get_f64("p")?, t.get_f64("c")?);
    let (cycle, branch) = (t.get_u64("cycle")?, t.get_i64("branch")?);
    let cycles: std::collections::BTreeSet<u64> = cycle.iter().copied().collect();
    let window = |cy: u64| -> Vec<usize> {
        (0..phi.len())
            .filter(|&k| cycle[k] == cy && branch[k] == -1 && p[k] > a.p_lo && p[k] < a.p_hi)
            .collect()
    };
    let run = |idx: &[usize], p0: Option<f64>| -> Result<FitResult, String> {
        if idx.len() < a.min_points {
            return Err(format!(
                "{} points in the window (at least {} needed)",
                idx.len(),
                a.min_points
            ));
        }
        let (ph, cc, pp): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            idx.iter().map(|&k| phi[k]).collect(),
            idx.iter().map(|&k| c[k]).collect(),
            idx.iter().map(|&k| p[k]).collect(),
        );
        fit_branch(&Branch {
            phi: &ph,
            c: &cc,
            p: &pp,
            p0_fixed: p0,
            exponent: a.exponent,
        })
        .map_err(|e| e.to_string())
    };
    let mut rows: Vec<Row> = cycles
        .iter()
        .map(|&cy| {
            let idx = window(cy);
            Row {
                cycle: cy,
                n: idx.len(),
                free: run(&idx, None),
                fixed: None,
                c0: (Err(String::new()), 0),
            }
        })
        .collect();
    let c_star = t.get_f64("c_star")?;
    for r in &mut rows {
        let Ok(f) = &r.free else {
            r.c0 = (Err("no φ_J".into()), 0);
            continue;
        };
        let phi_j = f.theta[0];
        let idx: Vec<usize> = (0..phi.len())
            .filter(|&k| cycle[k] == r.cycle && branch[k] == -1 && p[k] > a.p_lo)
            .filter(|&k| phi[k] > phi_j && phi[k] / phi_j - 1.0 <= a.c0_x_max)
            .collect();
        r.c0 = (measured_c0(&a, &idx, phi, c_star, phi_j), idx.len());
    }
    let p0_median = median_p0(&rows);
    if let Some(p0) = p0_median {
        for r in &mut rows {
            r.fixed = Some(run(&window(r.cycle), Some(p0)));
        }
    }
    ctx.write_table("phi_j", &phi_j_table(&a, &rows, p0_median))?;
    ctx.write_table("branches", &branches_table(&a, &t, &rows)?)
}

/// C₀, C₁, θ of `eq:cstareqn` on the samples `idx` of one branch.
fn measured_c0(
    a: &AnalyseIso,
    idx: &[usize],
    phi: &[f64],
    c_star: &[f64],
    phi_j: f64,
) -> Result<FitResult, String> {
    if idx.len() < a.min_points {
        return Err(format!(
            "{} points for C₀ (at least {} needed)",
            idx.len(),
            a.min_points
        ));
    }
    let ph: Vec<f64> = idx.iter().map(|&k| phi[k]).collect();
    let cs: Vec<f64> = idx.iter().map(|&k| c_star[k]).collect();
    fit_c_star_free(&ph, &vec![phi_j; ph.len()], &cs).map_err(|e| e.to_string())
}

/// The median p₀ of the branches' free fits: the one p₀ every branch is fitted again with.
fn median_p0(rows: &[Row]) -> Option<f64> {
    let mut p0s: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.free.as_ref().ok().map(|f| f.theta[1]))
        .collect();
    p0s.sort_by(f64::total_cmp);
    (!p0s.is_empty()).then(|| p0s[p0s.len() / 2])
}

/// One row per unloading branch: its free fit, and φ_J at the common p₀.
fn phi_j_table(a: &AnalyseIso, rows: &[Row], p0_median: Option<f64>) -> Table {
    let get = |r: &Row, k: usize, se: bool| -> f64 {
        match &r.free {
            Ok(f) => {
                if se {
                    f.stderr[k]
                } else {
                    f.theta[k]
                }
            }
            Err(_) => f64::NAN,
        }
    };
    let fixed = |r: &Row, se: bool| -> f64 {
        match &r.fixed {
            Some(Ok(f)) => {
                if se {
                    f.stderr[0]
                } else {
                    f.theta[0]
                }
            }
            _ => f64::NAN,
        }
    };
    let c0 = |r: &Row, k: usize, se: bool| -> f64 {
        match &r.c0.0 {
            Ok(f) if se => f.stderr[k],
            Ok(f) => f.theta[k],
            Err(_) => f64::NAN,
        }
    };
    let col = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let t = Table::new()
        .u64("seed", "1", a.labels.seed_col(rows.len()))
        .f64("phi_max", "1", a.labels.phi_max_col(rows.len()))
        .u64("cycle", "1", rows.iter().map(|r| r.cycle).collect())
        .u64("points", "1", rows.iter().map(|r| r.n as u64).collect())
        .bool("converged", rows.iter().map(|r| r.free.is_ok()).collect())
        .f64("phi_j", "1", col(&|r| get(r, 0, false)))
        .f64("phi_j_se", "1", col(&|r| get(r, 0, true)))
        .f64("p0", "1", col(&|r| get(r, 1, false)))
        .f64("p0_se", "1", col(&|r| get(r, 1, true)))
        .f64("gamma_p", "1", col(&|r| get(r, 2, false)))
        .f64("gamma_p_se", "1", col(&|r| get(r, 2, true)))
        .f64(
            "rms",
            "1",
            col(&|r| r.free.as_ref().map_or(f64::NAN, |f| f.rms)),
        )
        .f64("p0_fixed", "1", col(&|_| p0_median.unwrap_or(f64::NAN)))
        .f64("phi_j_p0_fixed", "1", col(&|r| fixed(r, false)))
        .f64("phi_j_p0_fixed_se", "1", col(&|r| fixed(r, true)))
        .u64(
            "c0_points",
            "1",
            rows.iter().map(|r| r.c0.1 as u64).collect(),
        )
        .f64("c0", "1", col(&|r| c0(r, 0, false)))
        .f64("c0_se", "1", col(&|r| c0(r, 0, true)))
        .f64("c0_theta", "1", col(&|r| c0(r, 2, false)))
        .str(
            "error",
            rows.iter()
                .map(|r| r.free.as_ref().err().cloned().unwrap_or_default())
                .collect(),
        );
    columns::describe(
        t,
        &[
            ("cycle", "over-compression cycle whose unloading branch was fitted, 1-based"),
            ("points", "samples in the window p_lo < p < p_hi of the unloading branch"),
            ("converged", "whether the free fit of eq:pstar converged (false: see error)"),
            ("p0", "p0 of eq:pstar, fitted free"),
            ("p0_se", "standard error of p0"),
            ("gamma_p", "gamma_p of eq:pstar, fitted free"),
            ("gamma_p_se", "standard error of gamma_p"),
            ("rms", "RMS residual of the free fit in p"),
            ("p0_fixed", "the median p0 of this series' free fits, with which every branch is fitted again"),
            ("phi_j_p0_fixed", "phi_J of the branch fitted with p0 fixed at p0_fixed"),
            ("phi_j_p0_fixed_se", "standard error of phi_j_p0_fixed"),
            ("c0_points", "samples of the C0 fit: p > p_lo and phi/phi_J - 1 <= c0_x_max"),
            ("c0", "C0 measured: eq:cstareqn with C0, C1 and theta free, C* extrapolated to phi_J (the isostatic number, 6 without friction)"),
            ("c0_se", "standard error of c0"),
            ("c0_theta", "theta of the same fit"),
        ],
    )
}

/// Every unloading sample of a branch with a fitted φ_J, with that φ_J: the points of
/// Table 1's relations (the global fit picks its window).
fn branches_table(a: &AnalyseIso, t: &Table, rows: &[Row]) -> Result<Table, StageError> {
    let (phi, p, c) = (t.get_f64("phi")?, t.get_f64("p")?, t.get_f64("c")?);
    let (cycle, branch) = (t.get_u64("cycle")?, t.get_i64("branch")?);
    let (c_star, f_nr) = (t.get_f64("c_star")?, t.get_f64("f_nr")?);
    let phi_j_of = |cy: u64| {
        rows.iter()
            .find(|r| r.cycle == cy)
            .and_then(|r| r.free.as_ref().ok())
            .map(|f| f.theta[0])
    };
    let pts: Vec<(usize, f64)> = (0..phi.len())
        .filter(|&k| branch[k] == -1)
        .filter_map(|k| phi_j_of(cycle[k]).map(|j| (k, j)))
        .collect();
    let pick = |v: &[f64]| pts.iter().map(|&(k, _)| v[k]).collect::<Vec<f64>>();
    let t = Table::new()
        .u64("seed", "1", a.labels.seed_col(pts.len()))
        .f64("phi_max", "1", a.labels.phi_max_col(pts.len()))
        .u64("cycle", "1", pts.iter().map(|&(k, _)| cycle[k]).collect())
        .f64("phi", "1", pick(phi))
        .f64("phi_j", "1", pts.iter().map(|&(_, j)| j).collect())
        .f64("p", "1", pick(p))
        .f64("c", "1", pick(c))
        .f64("c_star", "1", pick(c_star))
        .f64("f_nr", "1", pick(f_nr));
    Ok(columns::describe(
        t,
        &[
            ("cycle", "over-compression cycle of the unloading sample"),
            (
                "phi_j",
                "phi_J fitted on the unloading branch the sample lies on",
            ),
        ],
    ))
}
