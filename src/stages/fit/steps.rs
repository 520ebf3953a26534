//! The global fit's steps, in the order they run; each uses only what the ones before put
//! into `Out` (see the module's documentation for the physics of each).

use std::collections::BTreeMap;

use super::data::{Data, Iso, Point, Sat, ShearExp};
use super::out::Out;
use super::{Criterion, FitParams};
use crate::fit::names::{self, Branches};
use crate::fit::relations::{
    self, fit_asymptotic, fit_c_star, fit_f_nr, fit_master_curve, fit_pressure, fit_qaqc,
    fit_reversal, fit_strexp, fit_zero_crossing, scaled, StrexpData,
};
use crate::fit::{label, FitError};

/// Every step on `d`: the rows of the constants table and the points for the report.
pub(super) fn compute(d: &Data, p: &FitParams) -> Out {
    let mut out = Out::default();
    let phi_maxes = d.phi_maxes();
    let first = first_cycle_phi_j(&mut out, d, &phi_maxes);
    let jammed = saturation_phi_c(&mut out, d, p);
    let Some(phi_c) = memory_of_cycles(&mut out, d, &phi_maxes, p.phi_c) else {
        return out;
    };
    asymptotic_relation(&mut out, &phi_maxes, &first, phi_c);
    master_curves(&mut out, d, p, phi_c);
    reversal_law(&mut out, d, phi_c);
    table_one_isotropic(&mut out, d, p);
    let sat_pts = saturation_points(d, &jammed, p, phi_c);
    table_one(&mut out, Branches::Shear, &sat_pts, p);
    table_two(&mut out, d, p, phi_c);
    consistency(&mut out, &phi_maxes, phi_c);
    out
}

/// Flags constants that contradict each other: a first-cycle φ_J at or below φ_c (the
/// packing would be jammed below the jamming density of infinitely slow shear), and an
/// average ratio over φ_max values that disagree with each other beyond their errors.
fn consistency(out: &mut Out, phi_maxes: &[f64], phi_c: f64) {
    for &pm in phi_maxes {
        let n = names::phi_j_first(pm);
        if let Some(v) = out.value(&n).filter(|&v| v <= phi_c) {
            let se = out.stderr(&n);
            out.flag(
                &n,
                format!("≤ φ_c = {phi_c:.5} by {:.1}σ", (phi_c - v) / se),
            );
        }
    }
    let ratios: Vec<(f64, f64)> = phi_maxes
        .iter()
        .filter_map(|&pm| {
            let n = names::ratio_inf_first(pm);
            Some((out.value(&n)?, out.stderr(&n)))
        })
        .filter(|r| r.1.is_finite() && r.1 > 0.0)
        .collect();
    if ratios.len() >= 2 {
        let w: f64 = ratios.iter().map(|r| 1.0 / (r.1 * r.1)).sum();
        let m = ratios.iter().map(|r| r.0 / (r.1 * r.1)).sum::<f64>() / w;
        let chi2 = ratios
            .iter()
            .map(|r| ((r.0 - m) / r.1).powi(2))
            .sum::<f64>();
        let dof = (ratios.len() - 1) as f64;
        // χ²/dof above 4 is beyond chance at any dof here (p < 0.05 needs ≤ 3.84 at dof 1).
        if chi2 / dof > 4.0 {
            out.flag(
                names::RATIO_INF_FIRST,
                format!(
                    "the ratios per φ_max disagree: χ²/dof = {:.1} over {}",
                    chi2 / dof,
                    ratios.len()
                ),
            );
        }
    }
}

/// Step 1: φ_J after the first cycle, per φ_max: the mean over seeds of the first unloading's.
/// Returns them by φ_max label.
fn first_cycle_phi_j(out: &mut Out, d: &Data, phi_maxes: &[f64]) -> BTreeMap<String, f64> {
    let mut first = BTreeMap::new();
    for &pm in phi_maxes {
        let name = names::phi_j_first(pm);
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
    first
}

/// Step 2: φ_c: the zero crossing of the relaxed saturation states' p/(φC), and of |τ| as a
/// check (§3.2.2). Returns the jammed relaxed saturation states (Table 1's shear branch).
fn saturation_phi_c<'a>(out: &mut Out, d: &'a Data, p: &FitParams) -> Vec<&'a Sat> {
    let jam: Vec<&Sat> = d
        .sat
        .iter()
        .filter(|s| (s.relaxed || !p.require_relaxed) && s.p > p.sat_p_min && s.c > 0.0)
        .collect();
    let phi: Vec<f64> = jam.iter().map(|s| s.phi).collect();
    if jam.is_empty() {
        let why = "no jammed relaxed saturation states".to_string();
        out.fail(names::PHI_C, "§3.2.2 p/(φC) → 0", why.clone());
        out.fail(names::PHI_C_TAU, "§3.2.2 τ → 0", why);
    } else {
        let y: Vec<f64> = jam.iter().map(|s| s.p / (s.phi * s.c)).collect();
        out.fit(
            "§3.2.2 p/(φC) → 0",
            &[None, Some(names::PHI_C)],
            fit_zero_crossing(&phi, &y),
        );
        let y: Vec<f64> = jam.iter().map(|s| s.tau.abs()).collect();
        out.fit(
            "§3.2.2 τ → 0",
            &[None, Some(names::PHI_C_TAU)],
            fit_zero_crossing(&phi, &y),
        );
    }
    jam
}

/// Step 3: `eq:strexp`, the stretched exponential in M: free (its φ_c as a check) and with φ_c
/// fixed at the saturation value, or `given_phi_c` without one (μ_i, β_i, φ_J^∞ per φ_max).
/// Returns the φ_c the later steps use: that value, else the free fit's.
fn memory_of_cycles(
    out: &mut Out,
    d: &Data,
    phi_maxes: &[f64],
    given_phi_c: Option<f64>,
) -> Option<f64> {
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
        &[Some(names::PHI_C_STREXP)],
        free.clone().map(|mut f| {
            f.theta.truncate(1);
            f.stderr.truncate(1);
            f
        }),
    );
    let sat_phi_c = out.value(names::PHI_C).or(given_phi_c);
    let inf_names: Vec<String> = phi_maxes.iter().map(|&m| names::phi_j_inf(m)).collect();
    let (fixed, off) = match sat_phi_c {
        Some(pc) => (fit_strexp(&sd, Some(pc)), 0),
        None => (free, 1),
    };
    let mut cols: Vec<Option<&str>> = vec![None; off];
    cols.extend([Some(names::MU_I), Some(names::BETA_I)]);
    cols.extend(inf_names.iter().map(|s| Some(s.as_str())));
    out.fit("eq:strexp", &cols, fixed);
    let phi_c = sat_phi_c.or(out.value(names::PHI_C_STREXP));
    match phi_c {
        Some(pc) => out.ok(names::PHI_C_USED, "φ_c of 3–5", pc, f64::NAN, 0),
        None => out.fail(
            names::PHI_C_USED,
            "φ_c of 3–5",
            "neither φ_c nor φ_c_strexp".into(),
        ),
    }
    phi_c
}

/// Step 3': `eq:asymptoticrelation` (α_max, β: φ_J^∞ against φ_max) and
/// `eq:asymptoticrelation_2`'s ratio (φ_J^∞ − φ_c)/(φ_J^1 − φ_c), per φ_max and averaged.
fn asymptotic_relation(
    out: &mut Out,
    phi_maxes: &[f64],
    first: &BTreeMap<String, f64>,
    phi_c: f64,
) {
    let mut pm_ok = Vec::new();
    let (mut inf, mut inf_se) = (Vec::new(), Vec::new());
    for &pm in phi_maxes {
        let n = names::phi_j_inf(pm);
        if let Some(v) = out.value(&n) {
            pm_ok.push(pm);
            inf.push(v);
            inf_se.push(out.stderr(&n));
        }
    }
    let sig = inf_se
        .iter()
        .all(|s| s.is_finite() && *s > 0.0)
        .then_some(inf_se.as_slice());
    out.fit(
        "eq:asymptoticrelation",
        &[Some(names::ALPHA_MAX), Some(names::BETA)],
        fit_asymptotic(&pm_ok, &inf, sig, phi_c),
    );
    let mut ratios = Vec::new();
    for (k, &pm) in pm_ok.iter().enumerate() {
        let name = names::ratio_inf_first(pm);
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
        let se1 = out.stderr(&names::phi_j_first(pm));
        let se = (a / b) * ((inf_se[k] / a).powi(2) + (se1 / b).powi(2)).sqrt();
        out.ok(&name, "eq:asymptoticrelation_2", a / b, se, 1);
        ratios.push((a / b, se));
    }
    if !ratios.is_empty() {
        let n = ratios.len() as f64;
        let mean = ratios.iter().map(|r| r.0).sum::<f64>() / n;
        let se = ratios.iter().map(|r| r.1 * r.1).sum::<f64>().sqrt() / n;
        out.ok(
            names::RATIO_INF_FIRST,
            "eq:asymptoticrelation_2",
            mean,
            se,
            ratios.len(),
        );
    }
}

/// Table 1's points (φ, φ_J, p, C, C*, f_NR) of the jammed saturation states: against φ_c,
/// or (`table1_shear_phi_c = false`) against the first-cycle φ_J of the packing each was
/// sheared from; states at or below their φ_J are left out.
fn saturation_points(
    d: &Data,
    jammed: &[&Sat],
    p: &FitParams,
    phi_c: f64,
) -> Vec<(f64, f64, f64, f64, f64, f64)> {
    jammed
        .iter()
        .filter_map(|s| {
            reference(p.table1_shear_phi_c, phi_c, d, s.seed, s.phi_max)
                .filter(|&j| s.phi > j)
                .map(|j| (s.phi, j, s.p, s.c, s.c_star, s.f_nr))
        })
        .collect()
}

/// The φ_J a shear state's x is measured from: φ_c, or the first-cycle φ_J of its packing.
fn reference(use_phi_c: bool, phi_c: f64, d: &Data, seed: u64, phi_max: f64) -> Option<f64> {
    if use_phi_c {
        Some(phi_c)
    } else {
        phi_j_first(d, seed, phi_max)
    }
}

/// The first-cycle φ_J of a seed's packing over-compressed to φ_max.
fn phi_j_first(d: &Data, seed: u64, phi_max: f64) -> Option<f64> {
    d.iso
        .iter()
        .find(|r| r.seed == seed && r.phi_max == phi_max && r.cycle == 1)
        .map(|r| r.phi_j)
}

/// Step 4: `eq:scalejamming` (ε⁰, α) from (ε_SJ, x) of the states with 0 < x < 1, for each
/// jamming criterion; the scene's criterion gives the unsuffixed names.
fn master_curves(out: &mut Out, d: &Data, p: &FitParams, phi_c: f64) {
    let crits = [
        (Criterion::CStar, 0, "cstar"),
        (Criterion::Fnr, 1, "fnr"),
        (Criterion::Percolation, 2, "percolation"),
    ];
    for (crit, k, tag) in crits {
        let mut x = Vec::new();
        let mut e = Vec::new();
        for s in &d.shear {
            let Some(j) = phi_j_first(d, s.seed, s.phi_max) else {
                continue;
            };
            let xs = scaled(s.phi, phi_c, j);
            if xs > 0.0 && xs < 1.0 && s.eps_sj[k].is_finite() && s.eps_sj[k] > 0.0 {
                x.push(xs);
                e.push(s.eps_sj[k]);
                out.master
                    .push((s.seed, s.phi_max, s.phi, xs, s.eps_sj[k], tag));
            }
        }
        let suffix = if crit == p.criterion {
            ""
        } else {
            names::criterion_suffix(tag)
        };
        let (n0, na) = (
            format!("{}{suffix}", names::EPS0),
            format!("{}{suffix}", names::ALPHA),
        );
        let r = if x.is_empty() {
            Err(FitError::TooFewPoints { n: 0, k: 2 })
        } else {
            fit_master_curve(&x, &e)
        };
        out.fit("eq:scalejamming", &[Some(&n0), Some(&na)], r);
    }
}

/// Step 4': `eq:scalejamming_cr` (ε⁰,R, φ_cr) from the reversal strains of the states above φ_c
/// that re-jammed after every reversal, with α from the C* master curve.
fn reversal_law(out: &mut Out, d: &Data, phi_c: f64) {
    let alpha = out.value(names::ALPHA);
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
                &[Some(names::EPS0_R), Some(names::PHI_CR)],
                fit_reversal(&ph, &e, phi_c, a),
            );
        }
        None => {
            for n in [names::EPS0_R, names::PHI_CR] {
                out.fail(
                    n,
                    "eq:scalejamming_cr",
                    "needs α from eq:scalejamming".into(),
                );
            }
        }
    }
}

/// Step 5: Table 1 on the isotropic branches, each above its own φ_J (0 < φ/φ_J − 1,
/// `table1_x_min` ≤ φ/φ_J − 1 ≤ `table1_x_max`).
fn table_one_isotropic(out: &mut Out, d: &Data, p: &FitParams) {
    let pts: Vec<&Point> = d
        .points
        .iter()
        .filter(|q| {
            let x = q.phi / q.phi_j - 1.0;
            x > 0.0 && x >= p.table1_x_min && x <= p.table1_x_max
        })
        .collect();
    table_one(
        out,
        Branches::Isotropic,
        &pts.iter()
            .map(|q| (q.phi, q.phi_j, q.p, q.c, q.c_star, q.f_nr))
            .collect::<Vec<_>>(),
        p,
    );
}

/// `eq:cstareqn` (with the scene's C₀), `eq:fNReqn` and `eq:pstareqn` (p ∝ x^α with the
/// contacts' force exponent α) on points (φ, φ_J, p, C, C*, f_NR).
fn table_one(out: &mut Out, b: Branches, pts: &[(f64, f64, f64, f64, f64, f64)], p: &FitParams) {
    let (c0, alpha) = (p.c0, p.exponent);
    let [[c1, th], [fc, fv], [p0, gp]] = names::table_one(b);
    let which = match b {
        Branches::Isotropic => "isotropic",
        Branches::Shear => "shear",
    };
    let x = |q: &(f64, f64, f64, f64, f64, f64)| q.0 / q.1 - 1.0;
    let cs: Vec<_> = pts.iter().filter(|q| q.4.is_finite()).collect();
    let (a, b, c): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        cs.iter().map(|q| q.0).collect(),
        cs.iter().map(|q| q.1).collect(),
        cs.iter().map(|q| q.4).collect(),
    );
    let r = fit_c_star(&a, &b, &c, c0);
    let xy: Vec<_> = cs.iter().map(|q| (x(q), q.4, f64::NAN)).collect();
    out.used(
        "eq:cstareqn",
        "c_star",
        which,
        &xy,
        &r,
        paper(&[&c1, &th]),
        |t, i| relations::c_star(c0, t[0], t[1], a[i], b[i]),
    );
    out.fit("eq:cstareqn", &[Some(&c1), Some(&th)], r);
    let (a, b, f): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        pts.iter().map(|q| q.0).collect(),
        pts.iter().map(|q| q.1).collect(),
        pts.iter().map(|q| q.5).collect(),
    );
    let r = fit_f_nr(&a, &b, &f);
    let xy: Vec<_> = pts.iter().map(|q| (x(q), q.5, f64::NAN)).collect();
    out.used(
        "eq:fNReqn",
        "f_nr",
        which,
        &xy,
        &r,
        paper(&[&fc, &fv]),
        |t, i| relations::f_nr(t[0], t[1], a[i], b[i]),
    );
    out.fit("eq:fNReqn", &[Some(&fc), Some(&fv)], r);
    let (pp, cc): (Vec<f64>, Vec<f64>) = (
        pts.iter().map(|q| q.2).collect(),
        pts.iter().map(|q| q.3).collect(),
    );
    let r = fit_pressure(&a, &cc, &b, &pp, alpha);
    let xy: Vec<_> = pts.iter().map(|q| (x(q), q.2, f64::NAN)).collect();
    out.used(
        "eq:pstareqn",
        "p",
        which,
        &xy,
        &r,
        paper(&[&p0, &gp]),
        |t, i| relations::pressure_with(t[0], t[1], a[i], cc[i], b[i], alpha),
    );
    out.fit("eq:pstareqn", &[Some(&p0), Some(&gp)], r);
}

/// The paper's values of a law's parameters, when it gives every one of them.
fn paper(names: &[&str]) -> Option<Vec<f64>> {
    names
        .iter()
        .map(|n| crate::fit::paper::reference(n).map(|r| r.0))
        .collect()
}

/// Step 5': Table 2: `eq:QaQceqn` on each growth quantity of the first loadings against φ/φ_J,
/// with φ_J = φ_c (`table2_phi_c`) or the state's own first-cycle φ_J.
fn table_two(out: &mut Out, d: &Data, p: &FitParams, phi_c: f64) {
    for (g, base) in names::GROWTH.iter().enumerate() {
        let mut phi = Vec::new();
        let mut pj = Vec::new();
        let mut q = Vec::new();
        let mut se = Vec::new();
        for s in &d.shear {
            let (v, e) = s.growth[g];
            let reference = reference(p.table2_phi_c, phi_c, d, s.seed, s.phi_max);
            let jammed = phi_j_first(d, s.seed, s.phi_max).is_some_and(|j| s.phi > j);
            let near =
                reference.is_some_and(|j| p.table2_x_max.is_none_or(|m| s.phi / j - 1.0 <= m));
            let wanted =
                (jammed || !p.table2_jammed_only) && (!p.table2_rising_only || s.rises(g)) && near;
            if let (true, Some(j)) = (
                wanted && v.is_finite() && e.is_finite() && e > 0.0,
                reference,
            ) {
                phi.push(s.phi);
                pj.push(j);
                q.push(v);
                se.push(e);
            }
        }
        let [qa, qc, psi] = names::table_two(base);
        let r = fit_qaqc(&phi, &pj, &q, Some(&se));
        let xy: Vec<_> = (0..q.len())
            .map(|i| (phi[i] / pj[i] - 1.0, q[i], se[i]))
            .collect();
        out.used(
            "eq:QaQceqn",
            base,
            "shear",
            &xy,
            &r,
            paper(&[&qa, &qc, &psi]),
            |t, i| relations::qaqc(t[0], t[1], t[2], phi[i], pj[i]),
        );
        out.fit("eq:QaQceqn", &[Some(&qa), Some(&qc), Some(&psi)], r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contradictions_are_flagged_and_agreement_is_not() {
        let mut out = Out::default();
        out.ok(&names::phi_j_first(0.68), "eq:pstar", 0.6560, 2e-4, 3);
        out.ok(&names::phi_j_first(0.82), "eq:pstar", 0.6640, 2e-4, 3);
        out.ok(&names::ratio_inf_first(0.68), "r", 2.57, 0.1, 1);
        out.ok(&names::ratio_inf_first(0.82), "r", 1.61, 0.1, 1);
        out.ok(names::RATIO_INF_FIRST, "r", 2.09, 0.07, 2);
        consistency(&mut out, &[0.68, 0.82], 0.6567);
        let flag = |n: &str| out.rows.iter().find(|c| c.name == n).unwrap().flag.clone();
        assert!(flag(&names::phi_j_first(0.68)).contains("≤ φ_c"));
        assert!(flag(&names::phi_j_first(0.82)).is_empty());
        assert!(flag(names::RATIO_INF_FIRST).contains("disagree"));
        let mut fine = Out::default();
        fine.ok(&names::ratio_inf_first(0.68), "r", 1.6, 0.1, 1);
        fine.ok(&names::ratio_inf_first(0.82), "r", 1.7, 0.1, 1);
        fine.ok(names::RATIO_INF_FIRST, "r", 1.65, 0.07, 2);
        consistency(&mut fine, &[0.68, 0.82], 0.6567);
        assert!(fine.rows.iter().all(|c| c.flag.is_empty()));
    }

    #[test]
    fn only_rising_fits_give_growth_rates() {
        let exp = |ratio_0: f64, fd_0: f64| ShearExp {
            seed: 1,
            phi_max: 0.82,
            phi: 0.67,
            eps_sj: [0.0; 3],
            rejammed: 0,
            resisted: 0,
            eps_sj_r: f64::NAN,
            growth: [(0.2, 0.01), (50.0, 5.0), (0.15, 0.01), (40.0, 4.0)],
            start: [ratio_0, fd_0],
        };
        // τ/p from 0 up to 0.2 and F_d from −0.05 up to 0.15: every quantity counts.
        let up = exp(0.0, -0.05);
        assert!((0..4).all(|g| up.rises(g)));
        // A state that starts unjammed: τ/p of p ≈ 0 decays to its maximum; F_d overshoots.
        let down = exp(0.9, 0.2);
        assert_eq!(
            (0..4).map(|g| down.rises(g)).collect::<Vec<_>>(),
            [true, false, true, false],
            "the maxima count, the rates of a decay do not"
        );
        // NaN starts (failed fits) give no rate.
        assert!(!exp(f64::NAN, f64::NAN).rises(1));
    }

    #[test]
    fn saturation_states_are_read_against_phi_c_or_their_branch() {
        let iso = |seed, phi_max, phi_j| Iso {
            seed,
            phi_max,
            cycle: 1,
            phi_j,
            se: 1e-4,
        };
        let sat = |seed, phi_max, phi| Sat {
            seed,
            phi_max,
            phi,
            p: 0.01,
            tau: 0.0,
            c: 6.5,
            c_star: 6.6,
            f_nr: 0.95,
            relaxed: true,
        };
        let d = Data {
            iso: vec![iso(1, 0.82, 0.664), iso(1, 0.9, 0.665), iso(2, 0.82, 0.663)],
            sat: vec![
                sat(1, 0.82, 0.66),
                sat(1, 0.9, 0.7),
                sat(2, 0.82, 0.67),
                sat(3, 0.82, 0.7),
            ],
            ..Data::default()
        };
        let jammed: Vec<&Sat> = d.sat.iter().collect();
        let mut p: FitParams = serde_json::from_value(serde_json::json!({})).unwrap();
        let refs = |p: &FitParams| -> Vec<(f64, f64)> {
            saturation_points(&d, &jammed, p, 0.6565)
                .iter()
                .map(|q| (q.0, q.1))
                .collect()
        };
        assert_eq!(
            refs(&p),
            [(0.66, 0.6565), (0.7, 0.6565), (0.67, 0.6565), (0.7, 0.6565)]
        );
        p.table1_shear_phi_c = false;
        // φ = 0.66 is below its branch's 0.664; seed 3 has no branch.
        assert_eq!(refs(&p), [(0.7, 0.665), (0.67, 0.663)]);
    }
}
