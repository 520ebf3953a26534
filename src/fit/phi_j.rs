//! The unloading branch near jamming (`eq:pstar`):
//! p = (φ·C/φ_J)·p₀·(−ε_v)·(1 − γ_p·(−ε_v)), −ε_v = ln(φ/φ_J),
//! with φ_J, p₀, γ_p free, or φ_J, γ_p with p₀ fixed. For contacts whose force grows as
//! δ^α (Hertz: α = 3/2) the mean force, so p/(φC), grows as (−ε_v)^α: the branch's
//! `exponent` (1, the paper's linear contacts, unless the material says otherwise).

use super::{correlation_inflation, fit, FitError, FitResult, Model};

/// Points (φ, C, p) of one unloading branch's small-p part.
pub struct Branch<'a> {
    pub phi: &'a [f64],
    pub c: &'a [f64],
    pub p: &'a [f64],
    /// p₀ held fixed (the two-parameter variant), or free.
    pub p0_fixed: Option<f64>,
    /// α of f ∝ δ^α (`NormalLaw::force_exponent`).
    pub exponent: f64,
}

/// sign(x)·|x|^α: the branch's strain power, smooth through φ = φ_J while a fit explores.
fn power(x: f64, alpha: f64) -> f64 {
    x.signum() * x.abs().powf(alpha)
}

/// [`model`] for contacts with f ∝ δ^α.
pub fn model_with(phi: f64, c: f64, phi_j: f64, p0: f64, gamma_p: f64, alpha: f64) -> f64 {
    if alpha == 1.0 {
        return model(phi, c, phi_j, p0, gamma_p);
    }
    let x = (phi / phi_j).ln();
    phi * c / phi_j * p0 * power(x, alpha) * (1.0 - gamma_p * x)
}

pub fn model(phi: f64, c: f64, phi_j: f64, p0: f64, gamma_p: f64) -> f64 {
    let x = (phi / phi_j).ln();
    phi * c / phi_j * p0 * x * (1.0 - gamma_p * x)
}

impl Branch<'_> {
    fn unpack(&self, t: &[f64]) -> (f64, f64, f64) {
        match self.p0_fixed {
            Some(p0) => (t[0], p0, t[1]),
            None => (t[0], t[1], t[2]),
        }
    }
}

impl Model for Branch<'_> {
    fn residuals(&self, t: &[f64]) -> Vec<f64> {
        let (phi_j, p0, g) = self.unpack(t);
        (0..self.phi.len())
            .map(|k| model_with(self.phi[k], self.c[k], phi_j, p0, g, self.exponent) - self.p[k])
            .collect()
    }

    fn jacobian(&self, t: &[f64]) -> Vec<Vec<f64>> {
        let (phi_j, p0, g) = self.unpack(t);
        (0..self.phi.len())
            .map(|k| {
                let a = self.phi[k] * self.c[k];
                let x = (self.phi[k] / phi_j).ln();
                let al = self.exponent;
                let (d_phi_j, d_p0, d_g) = if al == 1.0 {
                    (
                        -(a * p0 / (phi_j * phi_j)) * ((1.0 - 2.0 * g * x) + (x - g * x * x)),
                        a / phi_j * x * (1.0 - g * x),
                        -a / phi_j * p0 * x * x,
                    )
                } else {
                    // h = x^α(1 − g·x), dx/dφ_J = −1/φ_J.
                    let xa = power(x, al);
                    let h = xa * (1.0 - g * x);
                    let dh = al * power(x, al - 1.0) * (1.0 - g * x) - g * xa;
                    (
                        -(a * p0 / (phi_j * phi_j)) * (h + dh),
                        a / phi_j * h,
                        -a / phi_j * p0 * xa * x,
                    )
                };
                match self.p0_fixed {
                    Some(_) => vec![d_phi_j, d_g],
                    None => vec![d_phi_j, d_p0, d_g],
                }
            })
            .collect()
    }
}

/// φ_J (and p₀, γ_p) of one branch. Starts from the zero crossing of a straight line through
/// the points; rejects optima with φ_J not below every fitted φ or p₀ ≤ 0. The points are a
/// series along the branch and their residuals are correlated (the packing's pressure
/// fluctuates slowly), so the standard errors are inflated by the residuals' lag-1
/// correlation (`correlation_inflation`).
pub fn fit_branch(b: &Branch) -> Result<FitResult, FitError> {
    let n = b.phi.len() as f64;
    if b.phi.len() < 4 {
        return Err(FitError::TooFewPoints {
            n: b.phi.len(),
            k: 3,
        });
    }
    // The start: where a straight line through p^{1/α} against φ crosses zero.
    let lin: Vec<f64> = if b.exponent == 1.0 {
        b.p.to_vec()
    } else {
        b.p.iter().map(|&p| power(p, 1.0 / b.exponent)).collect()
    };
    let (sx, sy) = (b.phi.iter().sum::<f64>(), lin.iter().sum::<f64>());
    let sxx: f64 = b.phi.iter().map(|x| x * x).sum();
    let sxy: f64 = b.phi.iter().zip(&lin).map(|(x, y)| x * y).sum();
    let den = n * sxx - sx * sx;
    let slope = if den != 0.0 {
        (n * sxy - sx * sy) / den
    } else {
        0.0
    };
    if slope.is_nan() || slope <= 0.0 {
        return Err(FitError::Singular);
    }
    let icpt = (sy - slope * sx) / n;
    let phi_min = b.phi.iter().cloned().fold(f64::INFINITY, f64::min);
    let phi_j0 = (-icpt / slope).min(phi_min * (1.0 - 1e-6));
    let c_mean = b.c.iter().sum::<f64>() / n;
    // p^{1/α} ≈ (C·p₀)^{1/α}·(φ − φ_J)/φ_J near φ_J.
    let p0_0 = if b.exponent == 1.0 {
        slope * phi_j0 / c_mean
    } else {
        (slope * phi_j0).powf(b.exponent) / c_mean
    };
    let start = match b.p0_fixed {
        Some(_) => vec![phi_j0, 0.0],
        None => vec![phi_j0, p0_0, 0.0],
    };
    let r = fit(b, &start)?;
    let (phi_j, p0, _) = b.unpack(&r.theta);
    if !(phi_j > 0.0 && phi_j < phi_min) {
        return Err(FitError::OutOfRange(format!(
            "φ_J = {phi_j} is not below the fitted points (φ ≥ {phi_min})"
        )));
    }
    if p0.is_nan() || p0 <= 0.0 {
        return Err(FitError::OutOfRange(format!("p₀ = {p0} ≤ 0")));
    }
    let inflation = correlation_inflation(&b.residuals(&r.theta));
    Ok(FitResult {
        stderr: r.stderr.iter().map(|s| s * inflation).collect(),
        ..r
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    /// Synthetic branch from the model itself with additive uniform noise of amplitude
    /// `noise`·max p (the least-squares errors assume equal errors on every point).
    fn synthetic(seed: u64, noise: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (phi_j, p0, g) = (0.6612, 0.045, 0.05);
        let mut rng = Rng::from_seed(seed);
        let phi: Vec<f64> = (0..40)
            .map(|k| phi_j * (1.0005 + 0.0006 * k as f64))
            .collect();
        let c: Vec<f64> = phi.iter().map(|ph| 6.0 + 40.0 * (ph - phi_j)).collect();
        let clean: Vec<f64> = phi
            .iter()
            .zip(&c)
            .map(|(&ph, &cc)| model(ph, cc, phi_j, p0, g))
            .collect();
        let top = clean.iter().cloned().fold(0.0, f64::max);
        let p = clean
            .iter()
            .map(|x| x + noise * top * (2.0 * rng.uniform() - 1.0))
            .collect();
        (phi, c, p)
    }

    #[test]
    fn recovers_its_own_parameters_with_sensible_errors() {
        let truth = [0.6612, 0.045, 0.05];
        let mut within = [0usize; 3];
        let trials = 200;
        for seed in 0..trials {
            let (phi, c, p) = synthetic(seed, 0.02);
            let r = fit_branch(&Branch {
                phi: &phi,
                c: &c,
                p: &p,
                p0_fixed: None,
                exponent: 1.0,
            })
            .unwrap();
            for a in 0..3 {
                let z = (r.theta[a] - truth[a]).abs() / r.stderr[a];
                assert!(
                    z < 5.0,
                    "seed {seed} param {a}: {} ± {} vs {}",
                    r.theta[a],
                    r.stderr[a],
                    truth[a]
                );
                within[a] += usize::from(z < 2.0);
            }
        }
        // About 95 % within two standard errors if the errors are right.
        for (a, w) in within.iter().enumerate() {
            let frac = *w as f64 / trials as f64;
            assert!(
                (0.88..=0.995).contains(&frac),
                "param {a}: {frac} within 2σ"
            );
        }
    }

    #[test]
    fn a_hertz_branch_is_fitted_with_its_own_exponent() {
        // p ∝ (−ε_v)^{3/2}: the fit at α = 3/2 recovers φ_J within its errors; the linear
        // contacts' α = 1 on the same points misses it by many of them, or is refused.
        let (phi_j, p0, g) = (0.6452, 0.03, 0.05);
        let (mut z_hertz, mut bias_linear) = (0.0f64, f64::INFINITY);
        for seed in 0..40 {
            let mut rng = Rng::from_seed(seed);
            let phi: Vec<f64> = (0..40)
                .map(|k| phi_j * (1.001 + 0.0008 * k as f64))
                .collect();
            let c: Vec<f64> = phi.iter().map(|ph| 6.0 + 40.0 * (ph - phi_j)).collect();
            let clean: Vec<f64> = phi
                .iter()
                .zip(&c)
                .map(|(&ph, &cc)| model_with(ph, cc, phi_j, p0, g, 1.5))
                .collect();
            let top = clean.iter().cloned().fold(0.0, f64::max);
            let p: Vec<f64> = clean
                .iter()
                .map(|x| x + 0.01 * top * (2.0 * rng.uniform() - 1.0))
                .collect();
            let fit_at = |exponent: f64| {
                fit_branch(&Branch {
                    phi: &phi,
                    c: &c,
                    p: &p,
                    p0_fixed: None,
                    exponent,
                })
            };
            let h = fit_at(1.5).unwrap();
            z_hertz = z_hertz.max((h.theta[0] - phi_j).abs() / h.stderr[0]);
            // The linear model on a convex branch: φ_J far off, or above the points.
            let off =
                fit_at(1.0).map_or(f64::INFINITY, |l| (l.theta[0] - phi_j).abs() / l.stderr[0]);
            bias_linear = bias_linear.min(off);
            assert!((h.theta[1] / p0 - 1.0).abs() < 0.2, "p₀ {}", h.theta[1]);
        }
        assert!(z_hertz < 5.0, "α = 3/2: φ_J off by {z_hertz} σ");
        assert!(
            bias_linear > 10.0,
            "α = 1 on Hertz data: only {bias_linear} σ off"
        );
        assert_eq!(
            model_with(0.67, 6.1, 0.66, 0.04, 0.05, 1.0),
            model(0.67, 6.1, 0.66, 0.04, 0.05)
        );
    }

    #[test]
    fn errors_cover_the_truth_when_the_noise_is_serially_correlated() {
        // AR(1) noise of lag-1 correlation 0.7 along the branch, as the DEM's slowly
        // fluctuating pressure gives (the quick scene's branches: median 0.60).
        let (phi_j, p0, g) = (0.6612, 0.045, 0.05);
        let trials = 400;
        let (mut covered, mut covered_plain) = (0usize, 0usize);
        for seed in 0..trials {
            let mut rng = Rng::from_seed(1000 + seed);
            let phi: Vec<f64> = (0..60)
                .map(|k| phi_j * (1.0005 + 0.0004 * k as f64))
                .collect();
            let c = vec![6.2; phi.len()];
            let mut e = 0.0;
            let p: Vec<f64> = phi
                .iter()
                .map(|&ph| {
                    e = 0.7 * e + 2e-5 * (2.0 * rng.uniform() - 1.0);
                    model(ph, 6.2, phi_j, p0, g) + e
                })
                .collect();
            let b = Branch {
                phi: &phi,
                c: &c,
                p: &p,
                p0_fixed: None,
                exponent: 1.0,
            };
            let r = fit_branch(&b).unwrap();
            let plain = r.stderr[0] / correlation_inflation(&b.residuals(&r.theta));
            let z = (r.theta[0] - phi_j).abs();
            covered += usize::from(z < r.stderr[0]);
            covered_plain += usize::from(z < plain);
        }
        let (f, f_plain) = (
            covered as f64 / trials as f64,
            covered_plain as f64 / trials as f64,
        );
        // One standard error covers 68 % when it is right. Measured: 0.59 inflated (the fit
        // absorbs some of the correlation it is estimated from), 0.31 plain.
        eprintln!("within 1σ: {f} inflated, {f_plain} plain");
        assert!((0.55..=0.85).contains(&f), "inflated: {f} within 1σ");
        assert!(f_plain < 0.4, "plain least squares: {f_plain} within 1σ");
    }

    #[test]
    fn the_fixed_p0_variant_recovers_phi_j() {
        let (phi, c, p) = synthetic(3, 0.01);
        let r = fit_branch(&Branch {
            phi: &phi,
            c: &c,
            p: &p,
            p0_fixed: Some(0.045),
            exponent: 1.0,
        })
        .unwrap();
        assert!((r.theta[0] - 0.6612).abs() < 3.0 * r.stderr[0] + 1e-12);
        assert_eq!(r.theta.len(), 2);
    }

    #[test]
    fn data_that_cannot_determine_the_fit_fail_clearly() {
        let phi: Vec<f64> = (0..20).map(|k| 0.66 + 0.001 * k as f64).collect();
        let c = vec![6.0; 20];
        let flat = vec![1e-3; 20];
        let e = fit_branch(&Branch {
            phi: &phi,
            c: &c,
            p: &flat,
            p0_fixed: None,
            exponent: 1.0,
        })
        .unwrap_err();
        assert!(
            matches!(
                e,
                FitError::Singular | FitError::OutOfRange(_) | FitError::NoConvergence(_)
            ),
            "{e}"
        );
        let e = fit_branch(&Branch {
            phi: &phi[..3],
            c: &c[..3],
            p: &flat[..3],
            p0_fixed: None,
            exponent: 1.0,
        })
        .unwrap_err();
        assert!(matches!(e, FitError::TooFewPoints { .. }));
    }
}
