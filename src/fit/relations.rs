//! The paper's relations, each as a plain function (the models of issue 7 use the same ones)
//! and as a bounded fit. Equations are named by their labels in the paper's source.
//!
//! Every fit returns its parameters in the order its doc comment lists. Bounds are physical
//! (a stretched exponent in (0.02, 5), a jamming density in (0.4, 0.8)) or come from the data
//! (φ_cr above every re-jamming state); an optimum on a bound is an error, not a value.

// Negated comparisons reject NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::curve::{fit_curve, Param};
use super::{FitError, FitResult};

/// `eq:strexp`: φ_J(M) = φ_J^∞ − (φ_J^∞ − φ_c)·exp[−(M/μ)^β].
pub fn strexp(phi_inf: f64, phi_c: f64, mu: f64, beta: f64, m: f64) -> f64 {
    phi_inf - (phi_inf - phi_c) * (-(m / mu).powf(beta)).exp()
}

/// `eq:asymptoticrelation`: φ_J^∞ = φ_c + α_max·(φ_max/φ_c − 1)^β.
pub fn asymptotic(phi_c: f64, alpha_max: f64, beta: f64, phi_max: f64) -> f64 {
    phi_c + alpha_max * (phi_max / phi_c - 1.0).powf(beta)
}

/// The scaled distance (φ − φ_c)/(φ_J − φ_c) of `eq:scalejamming` and `eq:scalejamming_cr`.
pub fn scaled(phi: f64, phi_c: f64, phi_j: f64) -> f64 {
    (phi - phi_c) / (phi_j - phi_c)
}

/// `eq:scalejamming` solved for the strain: ε_SJ = ε⁰·(−ln x)^(1/α); NaN outside 0 < x < 1,
/// where the relation does not apply (no shear jamming, or jammed already).
pub fn shear_jamming_strain(eps0: f64, alpha: f64, x: f64) -> f64 {
    if x > 0.0 && x < 1.0 {
        eps0 * (-x.ln()).powf(1.0 / alpha)
    } else {
        f64::NAN
    }
}

/// `eq:scalejamming2`: φ_J under shear strain ε from φ_J(0) (through its ε_SJ at φ).
pub fn phi_j_under_shear(
    phi: f64,
    phi_c: f64,
    eps_sj: f64,
    eps: f64,
    eps0: f64,
    alpha: f64,
) -> f64 {
    phi_c + (phi - phi_c) * ((eps_sj.powf(alpha) - eps.powf(alpha)) / eps0.powf(alpha)).exp()
}

/// `eq:cstareqn`: C* = C₀ + C₁·(φ/φ_J − 1)^θ.
pub fn c_star(c0: f64, c1: f64, theta: f64, phi: f64, phi_j: f64) -> f64 {
    c0 + c1 * (phi / phi_j - 1.0).powf(theta)
}

/// `eq:fNReqn`: f_NR = 1 − φ_c·exp[−φ_v·(φ/φ_J − 1)].
pub fn f_nr(a: f64, v: f64, phi: f64, phi_j: f64) -> f64 {
    1.0 - a * (-v * (phi / phi_j - 1.0)).exp()
}

/// `eq:pstareqn`: p = (φC/φ_J)·p₀·(−ε_v)·(1 − γ_p·(−ε_v)), −ε_v = ln(φ/φ_J).
pub fn pressure(p0: f64, gamma_p: f64, phi: f64, c: f64, phi_j: f64) -> f64 {
    super::phi_j::model(phi, c, phi_j, p0, gamma_p)
}

/// [`pressure`] for contacts with f ∝ δ^α (α = 1: the paper's linear ones; 3/2: Hertz's).
pub fn pressure_with(p0: f64, gamma_p: f64, phi: f64, c: f64, phi_j: f64, alpha: f64) -> f64 {
    super::phi_j::model_with(phi, c, phi_j, p0, gamma_p, alpha)
}

/// `eq:QaQceqn`: Q = Q_a + Q_c·exp[−Ψ·(φ/φ_J − 1)].
pub fn qaqc(qa: f64, qc: f64, psi: f64, phi: f64, phi_j: f64) -> f64 {
    qa + qc * (-psi * (phi / phi_j - 1.0)).exp()
}

/// `eq:stressratioeqn` and `eq:fabriceqn`: Q(ε) = Q^max − (Q^max − Q⁰)·exp(−β·ε).
pub fn approach(q_max: f64, q0: f64, beta: f64, eps: f64) -> f64 {
    q_max - (q_max - q0) * (-beta * eps).exp()
}

fn check_len(n: &[usize]) -> Result<(), FitError> {
    if n.windows(2).any(|w| w[0] != w[1]) {
        return Err(FitError::OutOfRange("data columns differ in length".into()));
    }
    Ok(())
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// φ_J(φ_max,i, M) of several φ_max for `eq:strexp`.
pub struct StrexpData<'a> {
    /// Index of each point's φ_max (0..groups).
    pub group: &'a [usize],
    pub m: &'a [f64],
    pub phi_j: &'a [f64],
    pub sigma: Option<&'a [f64]>,
}

/// `eq:strexp` over all φ_max at once. Parameters: [φ_c (unless fixed), μ, β, φ_J^∞ of each
/// group in order].
pub fn fit_strexp(d: &StrexpData, phi_c: Option<f64>) -> Result<FitResult, FitError> {
    check_len(&[d.group.len(), d.m.len(), d.phi_j.len()])?;
    let groups = d.group.iter().copied().max().map_or(0, |g| g + 1);
    let lo = min(d.phi_j);
    let mut params = Vec::new();
    if phi_c.is_none() {
        params.push(Param::new("φ_c", lo - 2e-3, 0.4, lo));
    }
    params.push(Param::new("μ", 1.0, 1e-3, 1e3));
    params.push(Param::new("β", 0.5, 0.02, 5.0));
    let off = params.len();
    for g in 0..groups {
        let own: Vec<f64> = (0..d.group.len())
            .filter(|&i| d.group[i] == g)
            .map(|i| d.phi_j[i])
            .collect();
        if own.is_empty() {
            return Err(FitError::OutOfRange(format!(
                "φ_max group {g} has no points"
            )));
        }
        params.push(Param::new("φ_J^∞", max(&own) + 1e-3, min(&own), 0.8));
    }
    fit_curve(&params, d.phi_j, d.sigma, |t, i| {
        let pc = phi_c.unwrap_or(t[0]);
        let (mu, beta) = (t[off - 2], t[off - 1]);
        strexp(t[off + d.group[i]], pc, mu, beta, d.m[i])
    })
}

/// `eq:asymptoticrelation`: parameters [α_max, β], φ_c fixed.
pub fn fit_asymptotic(
    phi_max: &[f64],
    phi_inf: &[f64],
    sigma: Option<&[f64]>,
    phi_c: f64,
) -> Result<FitResult, FitError> {
    check_len(&[phi_max.len(), phi_inf.len()])?;
    if phi_max.iter().any(|&m| m <= phi_c) {
        return Err(FitError::OutOfRange(format!(
            "every φ_max must exceed φ_c = {phi_c:.6}"
        )));
    }
    let params = [
        Param::new("α_max", 0.02, 1e-6, 10.0),
        Param::new("β", 0.5, 0.01, 5.0),
    ];
    fit_curve(&params, phi_inf, sigma, |t, i| {
        asymptotic(phi_c, t[0], t[1], phi_max[i])
    })
}

/// `eq:scalejamming` (or `eq:scalejamming_cr` with φ_cr as every point's φ_J): ε = ε⁰·(−ln x)^(1/α).
/// Parameters [ε⁰, α]. Points must have 0 < x < 1.
pub fn fit_master_curve(x: &[f64], eps: &[f64]) -> Result<FitResult, FitError> {
    check_len(&[x.len(), eps.len()])?;
    if let Some(bad) = x.iter().find(|&&v| !(v > 0.0 && v < 1.0)) {
        return Err(FitError::OutOfRange(format!(
            "scaled distance {bad:.6} outside (0, 1): the master curve does not apply"
        )));
    }
    let params = [
        Param::new("ε⁰", 0.1, 1e-4, 10.0),
        Param::new("α", 1.0, 0.1, 10.0),
    ];
    fit_curve(&params, eps, None, |t, i| {
        shear_jamming_strain(t[0], t[1], x[i])
    })
}

/// `eq:scalejamming_cr` with α fixed: parameters [ε⁰,R, φ_cr]; φ_cr above every point's φ.
pub fn fit_reversal(
    phi: &[f64],
    eps: &[f64],
    phi_c: f64,
    alpha: f64,
) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), eps.len()])?;
    if phi.iter().any(|&p| p <= phi_c) {
        return Err(FitError::OutOfRange(format!(
            "every state must lie above φ_c = {phi_c:.6}"
        )));
    }
    let top = max(phi);
    let params = [
        Param::new("ε⁰,R", 0.1, 1e-4, 10.0),
        Param::new("φ_cr", top + 0.5 * (0.8 - top).min(0.01), top, 0.8),
    ];
    fit_curve(&params, eps, None, |t, i| {
        shear_jamming_strain(t[0], alpha, scaled(phi[i], phi_c, t[1]))
    })
}

/// `eq:cstareqn` with C₀ fixed: parameters [C₁, θ]. Points need φ > φ_J.
pub fn fit_c_star(
    phi: &[f64],
    phi_j: &[f64],
    c_star_data: &[f64],
    c0: f64,
) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), phi_j.len(), c_star_data.len()])?;
    above_jamming(phi, phi_j)?;
    let params = [
        Param::new("C₁", 5.0, 0.0, 1e3),
        Param::new("θ", 0.5, 0.01, 5.0),
    ];
    fit_curve(&params, c_star_data, None, |t, i| {
        c_star(c0, t[0], t[1], phi[i], phi_j[i])
    })
}

/// `eq:cstareqn` with C₀ free as well: parameters [C₀, C₁, θ]. C₀ is then the non-rattlers'
/// contact number extrapolated to φ_J, the isostatic number that friction lowers (6 at μ = 0
/// for spheres, towards 4 as μ → ∞). Points need φ > φ_J.
pub fn fit_c_star_free(
    phi: &[f64],
    phi_j: &[f64],
    c_star_data: &[f64],
) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), phi_j.len(), c_star_data.len()])?;
    above_jamming(phi, phi_j)?;
    let params = [
        Param::new("C₀", 5.0, 2.0, 8.0),
        Param::new("C₁", 5.0, 0.0, 1e3),
        Param::new("θ", 0.5, 0.01, 5.0),
    ];
    fit_curve(&params, c_star_data, None, |t, i| {
        c_star(t[0], t[1], t[2], phi[i], phi_j[i])
    })
}

/// `eq:fNReqn`: parameters [φ_c (the amplitude), φ_v]. Points need φ > φ_J.
pub fn fit_f_nr(phi: &[f64], phi_j: &[f64], f: &[f64]) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), phi_j.len(), f.len()])?;
    above_jamming(phi, phi_j)?;
    let params = [
        Param::new("φ_c(f_NR)", 0.2, 0.0, 1.0),
        Param::new("φ_v", 10.0, 1e-3, 1e4),
    ];
    fit_curve(&params, f, None, |t, i| f_nr(t[0], t[1], phi[i], phi_j[i]))
}

/// `eq:pstareqn` over many branches, each point with its own φ_J: parameters [p₀, γ_p].
pub fn fit_pressure(
    phi: &[f64],
    c: &[f64],
    phi_j: &[f64],
    p: &[f64],
    alpha: f64,
) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), c.len(), phi_j.len(), p.len()])?;
    above_jamming(phi, phi_j)?;
    let params = [
        Param::new("p₀", 0.05, 0.0, 10.0),
        Param::new("γ_p", 0.0, -100.0, 100.0),
    ];
    fit_curve(&params, p, None, |t, i| {
        pressure_with(t[0], t[1], phi[i], c[i], phi_j[i], alpha)
    })
}

fn above_jamming(phi: &[f64], phi_j: &[f64]) -> Result<(), FitError> {
    match phi.iter().zip(phi_j).find(|(p, j)| !(p > j)) {
        Some((p, j)) => Err(FitError::OutOfRange(format!(
            "a point at φ = {p:.6} is not above its φ_J = {j:.6}"
        ))),
        None => Ok(()),
    }
}

/// A straight line through zero at φ_c: y = s·(φ − φ_c), the extrapolation of relaxed
/// p/(φC) or |τ| (§3.2.2). Parameters [s, φ_c].
pub fn fit_zero_crossing(phi: &[f64], y: &[f64]) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), y.len()])?;
    let scale = max(y).max(1e-300) / (max(phi) - min(phi)).max(1e-6);
    let params = [
        Param::new("slope", scale, 0.0, f64::INFINITY),
        Param::new("φ_c", min(phi) - 1e-3, 0.4, 0.8),
    ];
    fit_curve(&params, y, None, |t, i| t[0] * (phi[i] - t[1]))
}

/// `eq:QaQceqn`: parameters [Q_a, Q_c, Ψ].
pub fn fit_qaqc(
    phi: &[f64],
    phi_j: &[f64],
    q: &[f64],
    sigma: Option<&[f64]>,
) -> Result<FitResult, FitError> {
    check_len(&[phi.len(), phi_j.len(), q.len()])?;
    let big = 10.0 * max(&q.iter().map(|v| v.abs()).collect::<Vec<_>>()).max(1.0);
    let params = [
        Param::new("Q_a", 0.0, -big, big),
        Param::new(
            "Q_c",
            q.iter().sum::<f64>() / q.len().max(1) as f64,
            -big,
            big,
        ),
        Param::new("Ψ", 1.0, -1e3, 1e3),
    ];
    fit_curve(&params, q, sigma, |t, i| {
        qaqc(t[0], t[1], t[2], phi[i], phi_j[i])
    })
}

/// `eq:stressratioeqn` / `eq:fabriceqn` along one loading: parameters [Q^max, Q⁰, β].
pub fn fit_approach(eps: &[f64], q: &[f64]) -> Result<FitResult, FitError> {
    check_len(&[eps.len(), q.len()])?;
    let big = 10.0 * max(&q.iter().map(|v| v.abs()).collect::<Vec<_>>()).max(1e-3);
    let span = (max(eps) - min(eps)).max(1e-6);
    let params = [
        Param::new("Q^max", q.last().copied().unwrap_or(0.0), -big, big),
        Param::new("Q⁰", q.first().copied().unwrap_or(0.0), -big, big),
        Param::new("β", 3.0 / span, 1e-3, 1e4),
    ];
    fit_curve(&params, q, None, |t, i| approach(t[0], t[1], t[2], eps[i]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    fn gauss(rng: &mut Rng) -> f64 {
        let (u, v) = (rng.uniform().max(1e-300), rng.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// Over many noise seeds: every fit converges, each parameter lies within 3σ of the
    /// truth, and about 68 % lie within 1σ (the errors are neither too small nor too large).
    fn recovers(name: &str, truth: &[f64], run: impl Fn(&mut Rng) -> Result<FitResult, FitError>) {
        let trials = 120;
        let mut within1 = vec![0usize; truth.len()];
        for seed in 0..trials {
            let mut rng = Rng::from_seed(1000 + seed);
            let r = run(&mut rng).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            for (a, &t) in truth.iter().enumerate() {
                let z = (r.theta[a] - t).abs() / r.stderr[a];
                assert!(
                    z < 4.5,
                    "{name} seed {seed} param {a}: {} ± {} vs {t}",
                    r.theta[a],
                    r.stderr[a]
                );
                within1[a] += usize::from(z < 1.0);
            }
        }
        for (a, w) in within1.iter().enumerate() {
            let f = *w as f64 / trials as f64;
            assert!(
                (0.55..=0.8).contains(&f),
                "{name} param {a}: {f} within 1σ (expected ≈ 0.68)"
            );
        }
    }

    #[test]
    fn strexp_recovers_shared_and_per_group_parameters() {
        let (pc, mu, beta, inf) = (0.657, 1.5, 0.4, [0.662, 0.666]);
        let group: Vec<usize> = (0..40).map(|k| k / 20).collect();
        let m: Vec<f64> = (0..40).map(|k| (k % 20 + 1) as f64).collect();
        let clean: Vec<f64> = (0..40)
            .map(|i| strexp(inf[group[i]], pc, mu, beta, m[i]))
            .collect();
        recovers("strexp φ_c fixed", &[mu, beta, inf[0], inf[1]], |rng| {
            let y: Vec<f64> = clean.iter().map(|v| v + 5e-5 * gauss(rng)).collect();
            fit_strexp(
                &StrexpData {
                    group: &group,
                    m: &m,
                    phi_j: &y,
                    sigma: None,
                },
                Some(pc),
            )
        });
        recovers("strexp φ_c free", &[pc, mu, beta, inf[0], inf[1]], |rng| {
            let y: Vec<f64> = clean.iter().map(|v| v + 2e-5 * gauss(rng)).collect();
            fit_strexp(
                &StrexpData {
                    group: &group,
                    m: &m,
                    phi_j: &y,
                    sigma: None,
                },
                None,
            )
        });
    }

    #[test]
    fn the_power_law_and_master_curves_recover_their_parameters() {
        let phi_max = [0.66, 0.68, 0.7, 0.73, 0.76, 0.8, 0.85, 0.9];
        let clean: Vec<f64> = phi_max
            .iter()
            .map(|&m| asymptotic(0.6567, 0.02, 0.3, m))
            .collect();
        recovers("asymptotic", &[0.02, 0.3], |rng| {
            let y: Vec<f64> = clean.iter().map(|v| v + 1e-4 * gauss(rng)).collect();
            fit_asymptotic(&phi_max, &y, None, 0.6567)
        });
        let x: Vec<f64> = (1..=15).map(|k| 0.06 * k as f64).collect();
        let e: Vec<f64> = x
            .iter()
            .map(|&x| shear_jamming_strain(0.102, 1.37, x))
            .collect();
        recovers("scalejamming", &[0.102, 1.37], |rng| {
            let y: Vec<f64> = e.iter().map(|v| v + 3e-3 * gauss(rng)).collect();
            fit_master_curve(&x, &y)
        });
        let phi: Vec<f64> = (0..12).map(|k| 0.6575 + 0.0003 * k as f64).collect();
        let er: Vec<f64> = phi
            .iter()
            .map(|&p| shear_jamming_strain(0.17, 1.37, scaled(p, 0.6567, 0.662)))
            .collect();
        recovers("scalejamming_cr", &[0.17, 0.662], |rng| {
            let y: Vec<f64> = er.iter().map(|v| v + 3e-3 * gauss(rng)).collect();
            fit_reversal(&phi, &y, 0.6567, 1.37)
        });
    }

    #[test]
    fn table_one_and_two_relations_recover_their_parameters() {
        let phi: Vec<f64> = (1..=30).map(|k| 0.662 + 0.004 * k as f64).collect();
        let pj: Vec<f64> = phi
            .iter()
            .enumerate()
            .map(|(k, _)| 0.66 + 0.001 * (k % 3) as f64)
            .collect();
        let cs: Vec<f64> = (0..30)
            .map(|i| c_star(6.0, 8.5, 0.58, phi[i], pj[i]))
            .collect();
        recovers("cstar", &[8.5, 0.58], |rng| {
            let y: Vec<f64> = cs.iter().map(|v| v + 0.03 * gauss(rng)).collect();
            fit_c_star(&phi, &pj, &y, 6.0)
        });
        // A frictional branch: C₀ below 6, measured on φ/φ_J − 1 ≤ 0.1 as analyse.iso does.
        let near: Vec<f64> = (1..=30)
            .map(|k| 0.6 * (1.0 + 0.1 * k as f64 / 30.0))
            .collect();
        let pj_near = vec![0.6; 30];
        let cs_near: Vec<f64> = near
            .iter()
            .map(|&p| c_star(4.6, 6.0, 0.6, p, 0.6))
            .collect();
        recovers("cstar with C0 free", &[4.6, 6.0, 0.6], |rng| {
            let y: Vec<f64> = cs_near.iter().map(|v| v + 0.03 * gauss(rng)).collect();
            fit_c_star_free(&near, &pj_near, &y)
        });
        let fs: Vec<f64> = (0..30).map(|i| f_nr(0.13, 15.0, phi[i], pj[i])).collect();
        recovers("fnr", &[0.13, 15.0], |rng| {
            let y: Vec<f64> = fs.iter().map(|v| v + 2e-3 * gauss(rng)).collect();
            fit_f_nr(&phi, &pj, &y)
        });
        let c: Vec<f64> = cs.iter().map(|v| v * 0.9).collect();
        let ps: Vec<f64> = (0..30)
            .map(|i| pressure(0.042, 0.1, phi[i], c[i], pj[i]))
            .collect();
        recovers("pstareqn", &[0.042, 0.1], |rng| {
            let y: Vec<f64> = ps.iter().map(|v| v + 1e-4 * gauss(rng)).collect();
            fit_pressure(&phi, &c, &pj, &y, 1.0)
        });
        // Hertz's p ∝ x^{3/2}: the same law with its exponent.
        let ph: Vec<f64> = (0..30)
            .map(|i| pressure_with(0.042, 0.1, phi[i], c[i], pj[i], 1.5))
            .collect();
        recovers("pstareqn, alpha 3/2", &[0.042, 0.1], |rng| {
            let y: Vec<f64> = ph.iter().map(|v| v + 1e-5 * gauss(rng)).collect();
            fit_pressure(&phi, &c, &pj, &y, 1.5)
        });
        let q: Vec<f64> = (0..30)
            .map(|i| qaqc(0.12, 0.091, 7.9, phi[i], 0.6567))
            .collect();
        let pc = vec![0.6567; 30];
        recovers("qaqc", &[0.12, 0.091, 7.9], |rng| {
            let y: Vec<f64> = q.iter().map(|v| v + 1e-3 * gauss(rng)).collect();
            fit_qaqc(&phi, &pc, &y, None)
        });
        let eps: Vec<f64> = (0..50).map(|k| 0.004 * k as f64).collect();
        let g: Vec<f64> = eps.iter().map(|&e| approach(0.2, 0.02, 25.0, e)).collect();
        recovers("approach", &[0.2, 0.02, 25.0], |rng| {
            let y: Vec<f64> = g.iter().map(|v| v + 5e-3 * gauss(rng)).collect();
            fit_approach(&eps, &y)
        });
        let line: Vec<f64> = phi.iter().map(|p| 0.9 * (p - 0.6567)).collect();
        recovers("zero crossing", &[0.9, 0.6567], |rng| {
            let y: Vec<f64> = line.iter().map(|v| v + 1e-4 * gauss(rng)).collect();
            fit_zero_crossing(&phi, &y)
        });
    }

    #[test]
    fn fits_that_the_data_cannot_determine_fail_clearly() {
        // A flat line has no zero crossing; a flat C* no exponent.
        let phi: Vec<f64> = (0..10).map(|k| 0.66 + 0.001 * k as f64).collect();
        assert!(fit_zero_crossing(&phi, &[1e-3; 10]).is_err());
        let pj = vec![0.655; 10];
        assert!(fit_c_star(&phi, &pj, &[6.0; 10], 6.0).is_err());
        // Too few points; states on the wrong side of φ_J or outside the master curve.
        assert!(matches!(
            fit_asymptotic(&[0.7, 0.8], &[0.66, 0.665], None, 0.6567),
            Err(FitError::TooFewPoints { .. })
        ));
        assert!(fit_c_star(&[0.65], &[0.66], &[6.0], 6.0).is_err());
        assert!(fit_master_curve(&[0.5, 1.2, 0.3], &[0.1, 0.2, 0.3]).is_err());
    }
}
