//! meso: the landscape model of section 4 (`model::meso`), run and fitted (Fig. 8a).
//!
//! For each seed (a landscape and an ensemble): M isotropic perturbations at each amplitude
//! from the quenched random population, fitted with `eq:strexp` (depth at M = 0 fixed at its
//! measured value); then the ensemble compacted with the largest amplitude is sheared, and
//! its depth fitted with D(ε) = D_ss + (D₀ − D_ss)·exp[−(ε/ε⁰)^α] (the form of
//! `eq:scalejamming2`). Outputs: `compaction`, `shear` (the curves), `fits` (per seed) and
//! `summary` (mean and spread over seeds of β, α and the final depths).
//!
//! Defaults (2¹⁴ sites, 4000 walkers, 3 seeds; about 2 s) measured: β = 0.53 ± 0.04 over
//! seeds, α = 1.8–3.2: compaction slower than exponential, shear faster.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::fit::curve::{fit_curve, Param};
use crate::fit::relations::{fit_strexp, StrexpData};
use crate::fit::{mean_sd, FitResult};
use crate::model::meso::{Ensemble, Landscape};
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "meso",
    inputs: &[],
    params: normalise::<Meso>,
    run: meso,
}];

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Meso {
    pub seeds: Vec<u64>,
    /// 2^levels sites.
    pub levels: u32,
    pub hurst: f64,
    pub walkers: usize,
    /// Random moves per walker and perturbation.
    pub steps: usize,
    /// Perturbation amplitudes in units of the landscape's σ_E.
    pub amplitudes: Vec<f64>,
    pub perturbations: u64,
    /// Elastic modulus of the shear loading (½g·e² in units of σ_E), strain step, total.
    pub g: f64,
    pub deps: f64,
    pub strain: f64,
}

impl Default for Meso {
    fn default() -> Self {
        Meso {
            seeds: vec![1, 2, 3],
            levels: 14,
            hurst: 0.5,
            walkers: 4000,
            steps: 50,
            amplitudes: vec![0.05, 0.1, 0.2],
            perturbations: 100,
            g: 20.0,
            deps: 0.002,
            strain: 1.0,
        }
    }
}

impl Params for Meso {
    fn check(&self) -> Result<(), String> {
        if self.seeds.is_empty() || self.amplitudes.is_empty() {
            return Err("give at least one seed and one amplitude".into());
        }
        if !(4..=20).contains(&self.levels) {
            return Err(format!("levels = {} must lie in 4..=20", self.levels));
        }
        if self.walkers < 10 || self.steps == 0 || self.perturbations < 5 {
            return Err("walkers ≥ 10, steps ≥ 1 and perturbations ≥ 5 are needed".into());
        }
        let pos = [self.hurst, self.g, self.deps, self.strain];
        if pos.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || self.amplitudes.iter().any(|a| a.is_nan() || *a <= 0.0)
        {
            return Err("hurst, g, deps, strain and the amplitudes must be positive".into());
        }
        if self.strain / self.deps > 1e6 {
            return Err("strain/deps above 10⁶ samples".into());
        }
        Ok(())
    }
}

/// D(ε) = D_ss + (D₀ − D_ss)·exp[−(ε/ε⁰)^α]: parameters [D_ss, ε⁰, α].
fn fit_shear(eps: &[f64], d: &[f64]) -> Result<FitResult, String> {
    let d0 = d[0];
    let last = d[d.len() - 1];
    let span = eps[eps.len() - 1];
    let params = [
        Param::new("D_ss", last, -10.0, 10.0),
        Param::new("ε⁰", 0.2 * span, 1e-4 * span, 10.0 * span),
        Param::new("α", 1.0, 0.1, 10.0),
    ];
    fit_curve(&params, d, None, |t, i| {
        t[0] + (d0 - t[0]) * (-(eps[i] / t[1]).powf(t[2])).exp()
    })
    .map_err(|e| e.to_string())
}

/// One fitted parameter of one seed (or the error that stopped its fit, `name` "all").
struct FitRow {
    seed: u64,
    protocol: &'static str,
    amplitude: f64,
    name: String,
    value: f64,
    stderr: f64,
    error: String,
}

/// A fit's parameters as rows, or its error as one.
fn fit_rows(
    seed: u64,
    protocol: &'static str,
    amplitude: f64,
    names: &[String],
    fit: Result<FitResult, String>,
) -> Vec<FitRow> {
    let row = |name: String, value, stderr, error| FitRow {
        seed,
        protocol,
        amplitude,
        name,
        value,
        stderr,
        error,
    };
    match fit {
        Ok(f) => names
            .iter()
            .enumerate()
            .map(|(k, n)| row(n.clone(), f.theta[k], f.stderr[k], String::new()))
            .collect(),
        Err(e) => vec![row("all".into(), f64::NAN, f64::NAN, e)],
    }
}

/// Step 1 of a seed: M perturbations at each amplitude from the quenched random population
/// (rows of `compaction`: seed, amplitude, m, depth), fitted with eq:strexp. Returns the
/// ensemble compacted at the largest amplitude `top`.
fn compaction<'l>(
    p: &Meso,
    land: &'l Landscape,
    seed: u64,
    top: f64,
    comp: &mut Vec<(u64, f64, u64, f64)>,
    fits: &mut Vec<FitRow>,
) -> Ensemble<'l> {
    let mut group = Vec::new();
    let (mut ms, mut ds) = (Vec::new(), Vec::new());
    let mut d0 = 0.0;
    let mut compacted = None;
    for (g, &a) in p.amplitudes.iter().enumerate() {
        let mut e = Ensemble::quenched_random(land, p.walkers, seed.wrapping_mul(7919) + 1);
        d0 = e.depth();
        comp.push((seed, a, 0, d0));
        for m in 1..=p.perturbations {
            e.perturb(a, p.steps);
            let d = e.depth();
            comp.push((seed, a, m, d));
            group.push(g);
            ms.push(m as f64);
            ds.push(d);
        }
        if a == top {
            compacted = Some(e);
        }
    }
    let data = StrexpData {
        group: &group,
        m: &ms,
        phi_j: &ds,
        sigma: None,
    };
    let r = fit_strexp(&data, Some(d0)).map_err(|e| e.to_string());
    let mut names: Vec<String> = vec!["mu".into(), "beta".into()];
    names.extend(p.amplitudes.iter().map(|a| format!("d_inf@{a}")));
    fits.extend(fit_rows(seed, "compaction", top, &names, r));
    compacted.expect("the largest amplitude is listed")
}

/// Step 2 of a seed: the compacted ensemble sheared (rows of `shear`: seed, ε, depth), its
/// depth fitted with [`fit_shear`].
fn shear(
    p: &Meso,
    mut e: Ensemble<'_>,
    seed: u64,
    top: f64,
    rows: &mut Vec<(u64, f64, f64)>,
    fits: &mut Vec<FitRow>,
) {
    let n = (p.strain / p.deps).round() as usize;
    let (mut eps, mut dep) = (vec![0.0], vec![e.depth()]);
    rows.push((seed, 0.0, e.depth()));
    for k in 1..=n {
        e.shear(p.deps, p.g);
        let x = k as f64 * p.deps;
        eps.push(x);
        dep.push(e.depth());
        rows.push((seed, x, e.depth()));
    }
    let names: Vec<String> = ["d_ss", "eps0", "alpha"].map(String::from).to_vec();
    fits.extend(fit_rows(seed, "shear", top, &names, fit_shear(&eps, &dep)));
}

/// Over seeds: the exponents and how much faster shear undoes what compaction built
/// (compaction slower than exponential, β < 1; shear faster, α > 1: their ratio per seed).
fn summary(seeds: &[u64], fits: &[FitRow]) -> Vec<(String, f64, f64, u64)> {
    let ok = |f: &&FitRow, what: &str, name: &str| {
        f.protocol == what && f.name == name && f.error.is_empty()
    };
    let mut out: Vec<(String, f64, f64, u64)> = Vec::new();
    for (what, name) in [
        ("compaction", "beta"),
        ("compaction", "mu"),
        ("shear", "alpha"),
        ("shear", "eps0"),
        ("shear", "d_ss"),
    ] {
        let v: Vec<f64> = fits
            .iter()
            .filter(|f| ok(f, what, name))
            .map(|f| f.value)
            .collect();
        let (m, sd) = mean_sd(&v);
        out.push((format!("{what}.{name}"), m, sd, v.len() as u64));
    }
    let ratio: Vec<f64> = seeds
        .iter()
        .filter_map(|&seed| {
            let get = |what: &str, name: &str| {
                fits.iter()
                    .find(|f| f.seed == seed && ok(f, what, name))
                    .map(|f| f.value)
            };
            Some(get("shear", "alpha")? / get("compaction", "beta")?)
        })
        .collect();
    let (m, sd) = mean_sd(&ratio);
    out.push(("alpha_over_beta".into(), m, sd, ratio.len() as u64));
    out
}

fn meso(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Meso = parse(v)?;
    let mut comp: Vec<(u64, f64, u64, f64)> = Vec::new();
    let mut sheared: Vec<(u64, f64, f64)> = Vec::new();
    let mut fits: Vec<FitRow> = Vec::new();
    let top = p.amplitudes.iter().copied().fold(f64::MIN, f64::max);
    for (done, &seed) in p.seeds.iter().enumerate() {
        let land = Landscape::new(p.levels, p.hurst, seed);
        let e = compaction(&p, &land, seed, top, &mut comp, &mut fits);
        shear(&p, e, seed, top, &mut sheared, &mut fits);
        ctx.progress(done as u64 + 1, p.seeds.len() as u64);
    }
    let summary = summary(&p.seeds, &fits);
    write(ctx, &comp, &sheared, &fits, &summary)
}

fn write(
    ctx: &mut Ctx,
    comp: &[(u64, f64, u64, f64)],
    shear: &[(u64, f64, f64)],
    fits: &[FitRow],
    summary: &[(String, f64, f64, u64)],
) -> Result<(), StageError> {
    ctx.write_table(
        "compaction",
        &columns::describe(
            Table::new()
                .u64("seed", "1", comp.iter().map(|c| c.0).collect())
                .f64("amplitude", "1", comp.iter().map(|c| c.1).collect())
                .u64("m", "1", comp.iter().map(|c| c.2).collect())
                .f64("depth", "1", comp.iter().map(|c| c.3).collect()),
            MESO_SEED,
        ),
    )?;
    ctx.write_table(
        "shear",
        &columns::describe(
            Table::new()
                .u64("seed", "1", shear.iter().map(|s| s.0).collect())
                .f64("eps", "1", shear.iter().map(|s| s.1).collect())
                .f64("depth", "1", shear.iter().map(|s| s.2).collect()),
            MESO_SEED,
        ),
    )?;
    ctx.write_table(
        "fits",
        &columns::describe(
            Table::new()
                .u64("seed", "1", fits.iter().map(|f| f.seed).collect())
                .str(
                    "protocol",
                    fits.iter().map(|f| f.protocol.to_string()).collect(),
                )
                .f64("amplitude", "1", fits.iter().map(|f| f.amplitude).collect())
                .str("name", fits.iter().map(|f| f.name.clone()).collect())
                .f64("value", "1", fits.iter().map(|f| f.value).collect())
                .f64("stderr", "1", fits.iter().map(|f| f.stderr).collect())
                .str("error", fits.iter().map(|f| f.error.clone()).collect()),
            &[
                ("seed", "seed of the landscape model's random minima"),
                (
                    "protocol",
                    "compaction (eq:strexp in the model's cycles) or shear",
                ),
                ("name", "the fitted constant"),
                ("amplitude", "drive amplitude of the fitted run"),
            ],
        ),
    )?;
    ctx.write_table(
        "summary",
        &columns::describe(
            Table::new()
                .str("name", summary.iter().map(|s| s.0.clone()).collect())
                .f64("mean", "1", summary.iter().map(|s| s.1).collect())
                .f64("seed_sd", "1", summary.iter().map(|s| s.2).collect())
                .u64("seeds", "1", summary.iter().map(|s| s.3).collect()),
            &[
                ("name", "the fitted constant"),
                ("mean", "its mean over the model's seeds"),
                ("seed_sd", "its standard deviation over the model's seeds"),
            ],
        ),
    )
}

const MESO_SEED: &[(&str, &str)] = &[("seed", "seed of the landscape model's random minima")];
