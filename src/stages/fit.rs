//! fit: the paper's constants from every experiment of a scene at once.
//!
//! Inputs: a family `iso/…` of analyse.iso outputs and a family `shear/…` of analyse.shear
//! outputs (the scene wires all of them). Output `constants`: one row per constant with its
//! equation, value, standard error (from the Jacobian at the optimum, or propagated), the
//! seed-to-seed spread (the same computation on each seed's experiments alone, where the scene
//! has several), the paper's value and the difference in units of our error. A constant whose
//! fit fails has no value and says why. Also `master` and `reversal`: the points of the
//! shear master curves, for the report.
//!
//! The order of the computation (each step uses only what the ones before produced):
//! 1. φ_J^1 per φ_max: mean over seeds of the first unloading's φ_J.
//! 2. φ_c: zero crossing of the relaxed saturation p/(φC) (and, as a check, of |τ|) (§3.2.2).
//! 3. `eq:strexp` with φ_c fixed at 2 (and a variant with φ_c free): μ_i, β_i, φ_J^∞ per
//!    φ_max; then `eq:asymptoticrelation` (α_max, β) and `eq:asymptoticrelation_2`'s ratio.
//! 4. `eq:scalejamming` (ε⁰, α) from (ε_SJ, φ, φ_J^1) of the states with 0 < x < 1, for each
//!    jamming criterion; `eq:scalejamming_cr` (ε⁰,R, φ_cr) with α from the C* fit.
//! 5. Table 1 on the isotropic branches (φ_J of each branch) and on the relaxed saturation
//!    states (φ_J = φ_c: they have forgotten their history); Table 2 from the per-state growth
//!    fits (φ_J = φ_c by default).
//!
//! φ_c in 3–5 is the saturation value, or, when the scene has no jammed saturation states,
//! the free strexp fit's (the table says which through `phi_c_used`).

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

use crate::fit::paper::reference;
use crate::fit::relations::{
    fit_asymptotic, fit_c_star, fit_f_nr, fit_master_curve, fit_pressure, fit_qaqc, fit_reversal,
    fit_strexp, fit_zero_crossing, scaled, StrexpData,
};
use crate::fit::{label, mean_sd, FitError, FitResult};
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "fit",
    inputs: &["iso/*", "shear/*"],
    params: normalise::<FitParams>,
    run: fit_stage,
    cost: None,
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
        if !(self.sat_p_min >= 0.0 && self.sat_p_min.is_finite()) {
            return Err(format!("sat_p_min = {} must be ≥ 0", self.sat_p_min));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- the data

#[derive(Clone)]
struct Iso {
    seed: u64,
    phi_max: f64,
    cycle: u64,
    phi_j: f64,
    se: f64,
}

#[derive(Clone)]
struct Point {
    seed: u64,
    phi: f64,
    phi_j: f64,
    p: f64,
    c: f64,
    c_star: f64,
    f_nr: f64,
}

#[derive(Clone)]
struct ShearExp {
    seed: u64,
    phi_max: f64,
    phi: f64,
    eps_sj: [f64; 3],
    rejammed: u64,
    resisted: u64,
    eps_sj_r: f64,
    growth: [(f64, f64); 4],
}

#[derive(Clone)]
struct Sat {
    seed: u64,
    phi: f64,
    p: f64,
    tau: f64,
    c: f64,
    c_star: f64,
    f_nr: f64,
    relaxed: bool,
}

#[derive(Clone, Default)]
struct Data {
    iso: Vec<Iso>,
    points: Vec<Point>,
    shear: Vec<ShearExp>,
    sat: Vec<Sat>,
}

impl Data {
    fn of_seed(&self, s: u64) -> Data {
        Data {
            iso: self.iso.iter().filter(|r| r.seed == s).cloned().collect(),
            points: self
                .points
                .iter()
                .filter(|r| r.seed == s)
                .cloned()
                .collect(),
            shear: self.shear.iter().filter(|r| r.seed == s).cloned().collect(),
            sat: self.sat.iter().filter(|r| r.seed == s).cloned().collect(),
        }
    }

    fn seeds(&self) -> BTreeSet<u64> {
        self.iso
            .iter()
            .map(|r| r.seed)
            .chain(self.shear.iter().map(|r| r.seed))
            .collect()
    }

    fn phi_maxes(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.iso.iter().map(|r| r.phi_max).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }
}

fn labelled(t: &Table, input: &str) -> Result<(Vec<u64>, Vec<f64>), StageError> {
    let (seed, pm) = (t.get_u64("seed")?.to_vec(), t.get_f64("phi_max")?.to_vec());
    if pm.iter().any(|v| v.is_nan()) {
        return Err(StageError::Input(format!(
            "input '{input}' has no φ_max label (set labels.phi_max of its analyse stage)"
        )));
    }
    Ok((seed, pm))
}

fn read(ctx: &Ctx) -> Result<Data, StageError> {
    let mut d = Data::default();
    for input in ctx.inputs_with_prefix("iso/") {
        let t = ctx.input_table(&input, "phi_j")?;
        let (seed, pm) = labelled(&t, &input)?;
        let (cy, ok) = (t.get_u64("cycle")?, t.get_bool("converged")?);
        let (pj, se) = (t.get_f64("phi_j")?, t.get_f64("phi_j_se")?);
        for k in 0..t.rows() {
            if ok[k] {
                d.iso.push(Iso {
                    seed: seed[k],
                    phi_max: pm[k],
                    cycle: cy[k],
                    phi_j: pj[k],
                    se: se[k],
                });
            }
        }
        let b = ctx.input_table(&input, "branches")?;
        let seed = b.get_u64("seed")?;
        let (phi, pj, p) = (b.get_f64("phi")?, b.get_f64("phi_j")?, b.get_f64("p")?);
        let (c, cs, f) = (b.get_f64("c")?, b.get_f64("c_star")?, b.get_f64("f_nr")?);
        for k in 0..b.rows() {
            d.points.push(Point {
                seed: seed[k],
                phi: phi[k],
                phi_j: pj[k],
                p: p[k],
                c: c[k],
                c_star: cs[k],
                f_nr: f[k],
            });
        }
    }
    for input in ctx.inputs_with_prefix("shear/") {
        let s = ctx.input_table(&input, "summary")?;
        let (seed, pm) = labelled(&s, &input)?;
        let g = |n: &str| -> Result<f64, StageError> { Ok(s.get_f64(n)?[0]) };
        d.shear.push(ShearExp {
            seed: seed[0],
            phi_max: pm[0],
            phi: g("phi")?,
            eps_sj: [g("eps_sj_cstar")?, g("eps_sj_fnr")?, g("eps_sj_perc")?],
            rejammed: s.get_u64("rejammed")?[0],
            resisted: s.get_u64("resisted")?[0],
            eps_sj_r: g("eps_sj_r")?,
            growth: [
                (g("ratio_max")?, g("ratio_max_se")?),
                (g("beta_s")?, g("beta_s_se")?),
                (g("fd_max")?, g("fd_max_se")?),
                (g("beta_f")?, g("beta_f_se")?),
            ],
        });
        let h = ctx.input_table(&input, "halves")?;
        let col = |n: &str| -> Result<Vec<f64>, StageError> { Ok(h.get_f64(n)?.to_vec()) };
        let (phi, p, tau) = (col("phi")?, col("sat_p")?, col("sat_tau")?);
        let (c, cs, f) = (col("sat_c")?, col("sat_c_star")?, col("sat_f_nr")?);
        let relaxed = h.get_bool("sat_relaxed")?;
        for k in 0..h.rows() {
            d.sat.push(Sat {
                seed: seed[0],
                phi: phi[k],
                p: p[k],
                tau: tau[k],
                c: c[k],
                c_star: cs[k],
                f_nr: f[k],
                relaxed: relaxed[k],
            });
        }
    }
    Ok(d)
}

// ---------------------------------------------------------------- the constants

#[derive(Clone, Debug)]
struct Constant {
    name: String,
    equation: &'static str,
    value: f64,
    stderr: f64,
    points: usize,
    error: String,
}

#[derive(Default)]
struct Out {
    rows: Vec<Constant>,
    master: Vec<(u64, f64, f64, f64, f64, &'static str)>,
    reversal: Vec<(u64, f64, f64, f64)>,
}

impl Out {
    fn value(&self, name: &str) -> Option<f64> {
        self.rows
            .iter()
            .find(|c| c.name == name && c.error.is_empty())
            .map(|c| c.value)
    }

    fn stderr(&self, name: &str) -> f64 {
        self.rows
            .iter()
            .find(|c| c.name == name)
            .map_or(f64::NAN, |c| c.stderr)
    }

    fn ok(&mut self, name: &str, eq: &'static str, value: f64, stderr: f64, points: usize) {
        self.rows.push(Constant {
            name: name.into(),
            equation: eq,
            value,
            stderr,
            points,
            error: String::new(),
        });
    }

    fn fail(&mut self, name: &str, eq: &'static str, why: String) {
        self.rows.push(Constant {
            name: name.into(),
            equation: eq,
            value: f64::NAN,
            stderr: f64::NAN,
            points: 0,
            error: why,
        });
    }

    /// The parameters `names[i]` of a fit (`None` = not reported), or each one's failure.
    fn fit(&mut self, eq: &'static str, names: &[Option<&str>], r: Result<FitResult, FitError>) {
        match r {
            Ok(f) => {
                for (k, n) in names.iter().enumerate() {
                    if let Some(n) = n {
                        self.ok(n, eq, f.theta[k], f.stderr[k], f.n);
                    }
                }
            }
            Err(e) => {
                for n in names.iter().flatten() {
                    self.fail(n, eq, e.to_string());
                }
            }
        }
    }
}

fn compute(d: &Data, p: &FitParams) -> Out {
    let mut out = Out::default();
    let phi_maxes = d.phi_maxes();
    // 1. φ_J after the first cycle, per φ_max.
    let mut first: BTreeMap<String, f64> = BTreeMap::new();
    for &pm in &phi_maxes {
        let name = format!("phi_j_first@{}", label(pm));
        let rows: Vec<&Iso> = d
            .iso
            .iter()
            .filter(|r| r.phi_max == pm && r.cycle == 1)
            .collect();
        if rows.is_empty() {
            out.fail(&name, "eq:pstar", "no converged first-cycle fit".into());
            continue;
        }
        let n = rows.len() as f64;
        let m = rows.iter().map(|r| r.phi_j).sum::<f64>() / n;
        let se = rows.iter().map(|r| r.se * r.se).sum::<f64>().sqrt() / n;
        out.ok(&name, "eq:pstar", m, se, rows.len());
        first.insert(label(pm), m);
    }
    // 2. φ_c from the relaxed saturation states.
    let jam: Vec<&Sat> = d
        .sat
        .iter()
        .filter(|s| (s.relaxed || !p.require_relaxed) && s.p > p.sat_p_min && s.c > 0.0)
        .collect();
    let phi: Vec<f64> = jam.iter().map(|s| s.phi).collect();
    if jam.is_empty() {
        let why = "no jammed relaxed saturation states".to_string();
        out.fail("phi_c", "§3.2.2 p/(φC) → 0", why.clone());
        out.fail("phi_c_tau", "§3.2.2 τ → 0", why);
    } else {
        let y: Vec<f64> = jam.iter().map(|s| s.p / (s.phi * s.c)).collect();
        out.fit(
            "§3.2.2 p/(φC) → 0",
            &[None, Some("phi_c")],
            fit_zero_crossing(&phi, &y),
        );
        let y: Vec<f64> = jam.iter().map(|s| s.tau.abs()).collect();
        out.fit(
            "§3.2.2 τ → 0",
            &[None, Some("phi_c_tau")],
            fit_zero_crossing(&phi, &y),
        );
    }
    // 3. The stretched exponential in M, free and with φ_c fixed.
    let group: Vec<usize> = d
        .iso
        .iter()
        .map(|r| {
            phi_maxes
                .iter()
                .position(|&m| m == r.phi_max)
                .expect("listed")
        })
        .collect();
    let m: Vec<f64> = d.iso.iter().map(|r| r.cycle as f64).collect();
    let pj: Vec<f64> = d.iso.iter().map(|r| r.phi_j).collect();
    let sd = StrexpData {
        group: &group,
        m: &m,
        phi_j: &pj,
        sigma: None,
    };
    let free = fit_strexp(&sd, None);
    out.fit(
        "eq:strexp",
        &[Some("phi_c_strexp")],
        free.clone().map(|mut f| {
            f.theta.truncate(1);
            f.stderr.truncate(1);
            f
        }),
    );
    let sat_phi_c = out.value("phi_c");
    let inf_names: Vec<String> = phi_maxes
        .iter()
        .map(|&m| format!("phi_j_inf@{}", label(m)))
        .collect();
    let (fixed, off) = match sat_phi_c {
        Some(pc) => (fit_strexp(&sd, Some(pc)), 0),
        None => (free, 1),
    };
    let mut names: Vec<Option<&str>> = vec![None; off];
    names.extend([Some("mu_i"), Some("beta_i")]);
    names.extend(inf_names.iter().map(|s| Some(s.as_str())));
    out.fit("eq:strexp", &names, fixed);
    let phi_c = sat_phi_c.or(out.value("phi_c_strexp"));
    match phi_c {
        Some(pc) => out.ok("phi_c_used", "φ_c of 3–5", pc, f64::NAN, 0),
        None => out.fail(
            "phi_c_used",
            "φ_c of 3–5",
            "neither φ_c nor φ_c_strexp".into(),
        ),
    }
    let Some(phi_c) = phi_c else {
        return out;
    };
    // The power law in φ_max and the ratio of eq:asymptoticrelation_2.
    let mut pm_ok = Vec::new();
    let (mut inf, mut inf_se) = (Vec::new(), Vec::new());
    for (&pm, n) in phi_maxes.iter().zip(&inf_names) {
        if let Some(v) = out.value(n) {
            pm_ok.push(pm);
            inf.push(v);
            inf_se.push(out.stderr(n));
        }
    }
    let sig = inf_se
        .iter()
        .all(|s| s.is_finite() && *s > 0.0)
        .then_some(inf_se.as_slice());
    out.fit(
        "eq:asymptoticrelation",
        &[Some("alpha_max"), Some("beta")],
        fit_asymptotic(&pm_ok, &inf, sig, phi_c),
    );
    let mut ratios = Vec::new();
    for (k, &pm) in pm_ok.iter().enumerate() {
        let name = format!("ratio_inf_first@{}", label(pm));
        let Some(&f1) = first.get(&label(pm)) else {
            continue;
        };
        let (a, b) = (inf[k] - phi_c, f1 - phi_c);
        if b <= 0.0 {
            out.fail(
                &name,
                "eq:asymptoticrelation_2",
                format!("φ_J^1 = {f1:.6} ≤ φ_c = {phi_c:.6}"),
            );
            continue;
        }
        let se1 = out.stderr(&format!("phi_j_first@{}", label(pm)));
        let se = (a / b) * ((inf_se[k] / a).powi(2) + (se1 / b).powi(2)).sqrt();
        out.ok(&name, "eq:asymptoticrelation_2", a / b, se, 1);
        ratios.push((a / b, se));
    }
    if !ratios.is_empty() {
        let n = ratios.len() as f64;
        let mean = ratios.iter().map(|r| r.0).sum::<f64>() / n;
        let se = ratios.iter().map(|r| r.1 * r.1).sum::<f64>().sqrt() / n;
        out.ok(
            "ratio_inf_first",
            "eq:asymptoticrelation_2",
            mean,
            se,
            ratios.len(),
        );
    }
    // 4. The shear master curves.
    let phi_j_first_of = |s: &ShearExp| {
        d.iso
            .iter()
            .find(|r| r.seed == s.seed && r.phi_max == s.phi_max && r.cycle == 1)
            .map(|r| r.phi_j)
    };
    let crits = [
        (Criterion::CStar, 0, "", "cstar"),
        (Criterion::Fnr, 1, "_fnr", "fnr"),
        (Criterion::Percolation, 2, "_perc", "percolation"),
    ];
    for (crit, k, suffix, tag) in crits {
        let mut x = Vec::new();
        let mut e = Vec::new();
        for s in &d.shear {
            let Some(j) = phi_j_first_of(s) else { continue };
            let xs = scaled(s.phi, phi_c, j);
            if xs > 0.0 && xs < 1.0 && s.eps_sj[k].is_finite() && s.eps_sj[k] > 0.0 {
                x.push(xs);
                e.push(s.eps_sj[k]);
                out.master
                    .push((s.seed, s.phi_max, s.phi, xs, s.eps_sj[k], tag));
            }
        }
        let main = crit == p.criterion;
        let (n0, na) = if main {
            ("eps0".to_string(), "alpha".to_string())
        } else {
            (format!("eps0{suffix}"), format!("alpha{suffix}"))
        };
        let r = if x.is_empty() {
            Err(FitError::TooFewPoints { n: 0, k: 2 })
        } else {
            fit_master_curve(&x, &e)
        };
        out.fit("eq:scalejamming", &[Some(&n0), Some(&na)], r);
    }
    let alpha = out.value("alpha");
    let rev: Vec<&ShearExp> = d
        .shear
        .iter()
        .filter(|s| s.rejammed > 0 && s.resisted == 0 && s.phi > phi_c && s.eps_sj_r.is_finite())
        .collect();
    for s in &rev {
        out.reversal.push((s.seed, s.phi_max, s.phi, s.eps_sj_r));
    }
    match alpha {
        Some(a) => {
            let (ph, e): (Vec<f64>, Vec<f64>) = rev.iter().map(|s| (s.phi, s.eps_sj_r)).unzip();
            out.fit(
                "eq:scalejamming_cr",
                &[Some("eps0_r"), Some("phi_cr")],
                fit_reversal(&ph, &e, phi_c, a),
            );
        }
        None => {
            for n in ["eps0_r", "phi_cr"] {
                out.fail(
                    n,
                    "eq:scalejamming_cr",
                    "needs α from eq:scalejamming".into(),
                );
            }
        }
    }
    // 5. Table 1, isotropic: the branches above their own φ_J.
    let pts: Vec<&Point> = d
        .points
        .iter()
        .filter(|q| q.phi > q.phi_j && q.phi / q.phi_j - 1.0 <= p.table1_x_max)
        .collect();
    table_one(
        &mut out,
        "",
        &pts.iter()
            .map(|q| (q.phi, q.phi_j, q.p, q.c, q.c_star, q.f_nr))
            .collect::<Vec<_>>(),
    );
    // Table 1, shear: the relaxed saturation states above φ_c, with φ_J = φ_c.
    let sat_pts: Vec<_> = jam
        .iter()
        .filter(|s| s.phi > phi_c)
        .map(|s| (s.phi, phi_c, s.p, s.c, s.c_star, s.f_nr))
        .collect();
    table_one(&mut out, "_shear", &sat_pts);
    // Table 2.
    let names = ["ratio_max", "beta_s", "fd_max", "beta_f"];
    for (g, base) in names.iter().enumerate() {
        let mut phi = Vec::new();
        let mut pj = Vec::new();
        let mut q = Vec::new();
        let mut se = Vec::new();
        for s in &d.shear {
            let (v, e) = s.growth[g];
            let reference = if p.table2_phi_c {
                Some(phi_c)
            } else {
                phi_j_first_of(s)
            };
            if let (true, Some(j)) = (v.is_finite() && e.is_finite() && e > 0.0, reference) {
                phi.push(s.phi);
                pj.push(j);
                q.push(v);
                se.push(e);
            }
        }
        let n = [
            format!("{base}_qa"),
            format!("{base}_qc"),
            format!("{base}_psi"),
        ];
        out.fit(
            "eq:QaQceqn",
            &[Some(&n[0]), Some(&n[1]), Some(&n[2])],
            fit_qaqc(&phi, &pj, &q, Some(&se)),
        );
    }
    out
}

/// `eq:cstareqn`, `eq:fNReqn` and `eq:pstareqn` on points (φ, φ_J, p, C, C*, f_NR).
fn table_one(out: &mut Out, suffix: &str, pts: &[(f64, f64, f64, f64, f64, f64)]) {
    let n = |b: &str| format!("{b}{suffix}");
    let cs: Vec<_> = pts.iter().filter(|q| q.4.is_finite()).collect();
    let (a, b, c): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        cs.iter().map(|q| q.0).collect(),
        cs.iter().map(|q| q.1).collect(),
        cs.iter().map(|q| q.4).collect(),
    );
    let (c1, th) = (n("c1"), n("theta"));
    out.fit(
        "eq:cstareqn",
        &[Some(&c1), Some(&th)],
        fit_c_star(&a, &b, &c, 6.0),
    );
    let (a, b, f): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        pts.iter().map(|q| q.0).collect(),
        pts.iter().map(|q| q.1).collect(),
        pts.iter().map(|q| q.5).collect(),
    );
    let (fc, fv) = (n("phi_c_fnr"), n("phi_v"));
    out.fit("eq:fNReqn", &[Some(&fc), Some(&fv)], fit_f_nr(&a, &b, &f));
    let (pp, cc): (Vec<f64>, Vec<f64>) = (
        pts.iter().map(|q| q.2).collect(),
        pts.iter().map(|q| q.3).collect(),
    );
    let (p0, gp) = (n("p0"), n("gamma_p"));
    out.fit(
        "eq:pstareqn",
        &[Some(&p0), Some(&gp)],
        fit_pressure(&a, &cc, &b, &pp),
    );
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
    let rows = &all.rows;
    let spread: Vec<(f64, u64)> = rows
        .iter()
        .map(|c| match per_seed.get(&c.name) {
            Some(v) if v.len() > 1 => (mean_sd(v).1, v.len() as u64),
            Some(v) => (f64::NAN, v.len() as u64),
            None => (f64::NAN, 0),
        })
        .collect();
    let paper: Vec<(f64, f64)> = rows
        .iter()
        .map(|c| match reference(&c.name) {
            Some((v, pm)) => (v, pm.unwrap_or(f64::NAN)),
            None => (f64::NAN, f64::NAN),
        })
        .collect();
    let t = Table::new()
        .str("name", rows.iter().map(|c| c.name.clone()).collect())
        .str(
            "equation",
            rows.iter().map(|c| c.equation.to_string()).collect(),
        )
        .f64("value", "1", rows.iter().map(|c| c.value).collect())
        .f64("stderr", "1", rows.iter().map(|c| c.stderr).collect())
        .f64("seed_spread", "1", spread.iter().map(|s| s.0).collect())
        .u64("seeds", "1", spread.iter().map(|s| s.1).collect())
        .u64(
            "points",
            "1",
            rows.iter().map(|c| c.points as u64).collect(),
        )
        .f64("paper", "1", paper.iter().map(|x| x.0).collect())
        .f64("paper_pm", "1", paper.iter().map(|x| x.1).collect())
        .f64(
            "diff_sigma",
            "1",
            rows.iter()
                .zip(&paper)
                .map(|(c, r)| (c.value - r.0) / c.stderr)
                .collect(),
        )
        .str("scene", vec![p.scene.clone(); rows.len()])
        .str("error", rows.iter().map(|c| c.error.clone()).collect());
    ctx.write_table("constants", &t)?;
    let m = &all.master;
    ctx.write_table(
        "master",
        &Table::new()
            .u64("seed", "1", m.iter().map(|r| r.0).collect())
            .f64("phi_max", "1", m.iter().map(|r| r.1).collect())
            .f64("phi", "1", m.iter().map(|r| r.2).collect())
            .f64("x", "1", m.iter().map(|r| r.3).collect())
            .f64("eps_sj", "1", m.iter().map(|r| r.4).collect())
            .str("criterion", m.iter().map(|r| r.5.to_string()).collect()),
    )?;
    let r = &all.reversal;
    ctx.write_table(
        "reversal",
        &Table::new()
            .u64("seed", "1", r.iter().map(|r| r.0).collect())
            .f64("phi_max", "1", r.iter().map(|r| r.1).collect())
            .f64("phi", "1", r.iter().map(|r| r.2).collect())
            .f64("eps_sj_r", "1", r.iter().map(|r| r.3).collect()),
    )
}
