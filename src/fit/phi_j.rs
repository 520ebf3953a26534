//! The unloading branch near jamming (`eq:pstar`):
//! p = (φ·C/φ_J)·p₀·(−ε_v)·(1 − γ_p·(−ε_v)), −ε_v = ln(φ/φ_J),
//! with φ_J, p₀, γ_p free, or φ_J, γ_p with p₀ fixed.

use super::{correlation_inflation, fit, FitError, FitResult, Model};

/// Points (φ, C, p) of one unloading branch's small-p part.
pub struct Branch<'a> {
    pub phi: &'a [f64],
    pub c: &'a [f64],
    pub p: &'a [f64],
    /// p₀ held fixed (the two-parameter variant), or free.
    pub p0_fixed: Option<f64>,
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
            .map(|k| model(self.phi[k], self.c[k], phi_j, p0, g) - self.p[k])
            .collect()
    }

    fn jacobian(&self, t: &[f64]) -> Vec<Vec<f64>> {
        let (phi_j, p0, g) = self.unpack(t);
        (0..self.phi.len())
            .map(|k| {
                let a = self.phi[k] * self.c[k];
                let x = (self.phi[k] / phi_j).ln();
                let d_phi_j = -(a * p0 / (phi_j * phi_j)) * ((1.0 - 2.0 * g * x) + (x - g * x * x));
                let d_p0 = a / phi_j * x * (1.0 - g * x);
                let d_g = -a / phi_j * p0 * x * x;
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
    let (sx, sy) = (b.phi.iter().sum::<f64>(), b.p.iter().sum::<f64>());
    let sxx: f64 = b.phi.iter().map(|x| x * x).sum();
    let sxy: f64 = b.phi.iter().zip(b.p).map(|(x, y)| x * y).sum();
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
    let p0_0 = slope * phi_j0 / c_mean;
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
        })
        .unwrap_err();
        assert!(matches!(e, FitError::TooFewPoints { .. }));
    }
}
