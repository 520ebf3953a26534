//! Bounded curve fits: y_i ≈ f(θ, i), every parameter confined to an interval.
//!
//! The optimiser works on unbounded coordinates u (θ = lo + (hi − lo)·σ(u), or lo + eᵘ when
//! only a lower bound is given), so it can never step into a region where the model is
//! undefined (a log of a negative distance, φ_J above the data). An optimum that runs into a
//! bound is reported as `OutOfRange`, never as a number. Standard errors come from the
//! Jacobian in θ itself at the optimum (central differences), so they do not depend on the
//! mapping.

use super::{minimise, statistics, FitError, FitResult, Model};

/// One fit parameter: a name (for messages), a start value and its allowed interval.
#[derive(Clone, Copy, Debug)]
pub struct Param {
    pub name: &'static str,
    pub start: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Param {
    pub fn new(name: &'static str, start: f64, lo: f64, hi: f64) -> Param {
        Param {
            name,
            start,
            lo,
            hi,
        }
    }

    fn to_theta(self, u: f64) -> f64 {
        match (self.lo.is_finite(), self.hi.is_finite()) {
            (true, true) => self.lo + (self.hi - self.lo) / (1.0 + (-u).exp()),
            (true, false) => self.lo + u.exp(),
            (false, true) => self.hi - (-u).exp(),
            (false, false) => u,
        }
    }

    fn to_u(self, t: f64) -> f64 {
        match (self.lo.is_finite(), self.hi.is_finite()) {
            (true, true) => {
                let s = (t - self.lo) / (self.hi - self.lo);
                (s / (1.0 - s)).ln()
            }
            (true, false) => (t - self.lo).ln(),
            (false, true) => -(self.hi - t).ln(),
            (false, false) => t,
        }
    }

    /// Within the first or last 10⁻⁶ of the interval (or its scale, for one-sided bounds).
    fn at_bound(&self, t: f64) -> bool {
        let scale = if self.lo.is_finite() && self.hi.is_finite() {
            self.hi - self.lo
        } else {
            t.abs().max(1.0)
        };
        (self.lo.is_finite() && t - self.lo < 1e-6 * scale)
            || (self.hi.is_finite() && self.hi - t < 1e-6 * scale)
    }
}

/// A curve with n points: `f(θ, i)` the model value at point i, `y` the data and `sigma`
/// the per-point errors (weights 1/σ²), or equal weights.
pub struct Curve<'a, F: Fn(&[f64], usize) -> f64> {
    pub f: F,
    pub y: &'a [f64],
    pub sigma: Option<&'a [f64]>,
}

impl<F: Fn(&[f64], usize) -> f64> Curve<'_, F> {
    fn residual(&self, t: &[f64], i: usize) -> f64 {
        let r = (self.f)(t, i) - self.y[i];
        match self.sigma {
            Some(s) => r / s[i],
            None => r,
        }
    }
}

impl<F: Fn(&[f64], usize) -> f64> Model for Curve<'_, F> {
    fn residuals(&self, t: &[f64]) -> Vec<f64> {
        (0..self.y.len()).map(|i| self.residual(t, i)).collect()
    }

    fn jacobian(&self, t: &[f64]) -> Vec<Vec<f64>> {
        numeric_jacobian(t, |t, i| self.residual(t, i), self.y.len())
    }
}

/// Central differences with a step relative to each parameter's size.
fn numeric_jacobian(t: &[f64], r: impl Fn(&[f64], usize) -> f64, n: usize) -> Vec<Vec<f64>> {
    let mut rows = vec![vec![0.0; t.len()]; n];
    let mut tp = t.to_vec();
    for a in 0..t.len() {
        let h = 1e-6 * t[a].abs().max(1e-3);
        tp[a] = t[a] + h;
        let up: Vec<f64> = (0..n).map(|i| r(&tp, i)).collect();
        tp[a] = t[a] - h;
        for (i, row) in rows.iter_mut().enumerate() {
            row[a] = (up[i] - r(&tp, i)) / (2.0 * h);
        }
        tp[a] = t[a];
    }
    rows
}

/// The curve seen through the unbounded coordinates.
struct Mapped<'c, M: Model> {
    inner: &'c M,
    params: &'c [Param],
}

impl<M: Model> Mapped<'_, M> {
    fn theta(&self, u: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(u)
            .map(|(p, &x)| p.to_theta(x))
            .collect()
    }
}

impl<M: Model> Model for Mapped<'_, M> {
    fn residuals(&self, u: &[f64]) -> Vec<f64> {
        self.inner.residuals(&self.theta(u))
    }

    fn jacobian(&self, u: &[f64]) -> Vec<Vec<f64>> {
        let r0 = self.inner.residuals(&self.theta(u));
        let n = r0.len();
        let t = self.theta(u);
        let j = self.inner.jacobian(&t);
        // dθ/du of each mapping, by its closed form.
        let d: Vec<f64> = self
            .params
            .iter()
            .zip(u)
            .map(|(p, &x)| match (p.lo.is_finite(), p.hi.is_finite()) {
                (true, true) => {
                    let s = 1.0 / (1.0 + (-x).exp());
                    (p.hi - p.lo) * s * (1.0 - s)
                }
                (true, false) => x.exp(),
                (false, true) => (-x).exp(),
                (false, false) => 1.0,
            })
            .collect();
        (0..n)
            .map(|i| (0..u.len()).map(|a| j[i][a] * d[a]).collect())
            .collect()
    }
}

/// Fits `model` with each parameter inside its interval.
pub fn fit_bounded<M: Model>(model: &M, params: &[Param]) -> Result<FitResult, FitError> {
    for p in params {
        if !(p.lo < p.hi && p.start > p.lo && p.start < p.hi) {
            return Err(FitError::OutOfRange(format!(
                "start {} = {:.6} is not inside its interval ({:.6}, {:.6})",
                p.name, p.start, p.lo, p.hi
            )));
        }
    }
    let mapped = Mapped {
        inner: model,
        params,
    };
    let u0: Vec<f64> = params.iter().map(|p| p.to_u(p.start)).collect();
    let u = minimise(&mapped, &u0)?;
    let theta = mapped.theta(&u);
    if let Some((p, t)) = params.iter().zip(&theta).find(|(p, t)| p.at_bound(**t)) {
        return Err(FitError::OutOfRange(format!(
            "{} ran into its bound ({:.6} in ({:.6}, {:.6}))",
            p.name, t, p.lo, p.hi
        )));
    }
    statistics(model, theta)
}

/// The common case: a curve with bounded parameters.
pub fn fit_curve<F: Fn(&[f64], usize) -> f64>(
    params: &[Param],
    y: &[f64],
    sigma: Option<&[f64]>,
    f: F,
) -> Result<FitResult, FitError> {
    if let Some(s) = sigma {
        if s.len() != y.len() || s.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(FitError::OutOfRange(
                "every point's error must be finite and positive".into(),
            ));
        }
    }
    if y.iter().any(|v| !v.is_finite()) {
        return Err(FitError::OutOfRange(
            "the data contain a non-finite value".into(),
        ));
    }
    fit_bounded(&Curve { f, y, sigma }, params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_is_recovered_and_its_errors_match_the_closed_form() {
        let x: Vec<f64> = (0..20).map(|k| k as f64 * 0.1).collect();
        let noise = [0.3, -0.2, 0.1, 0.05, -0.4, 0.2, 0.0, -0.1, 0.25, -0.3];
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(k, &x)| 2.0 + 3.0 * x + 0.1 * noise[k % 10])
            .collect();
        let r = fit_curve(
            &[
                Param::new("a", 1.0, -10.0, 10.0),
                Param::new("b", 1.0, 0.0, f64::INFINITY),
            ],
            &y,
            None,
            |t, i| t[0] + t[1] * x[i],
        )
        .unwrap();
        // Ordinary least squares in closed form.
        let n = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
        let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
        let b = x
            .iter()
            .zip(&y)
            .map(|(a, c)| (a - mx) * (c - my))
            .sum::<f64>()
            / sxx;
        let a = my - b * mx;
        let rss: f64 = x.iter().zip(&y).map(|(u, v)| (v - a - b * u).powi(2)).sum();
        let s2 = rss / (n - 2.0);
        assert!((r.theta[0] - a).abs() < 1e-8 && (r.theta[1] - b).abs() < 1e-8);
        assert!((r.stderr[1] / (s2 / sxx).sqrt() - 1.0).abs() < 1e-5);
        let se_a = (s2 * (1.0 / n + mx * mx / sxx)).sqrt();
        assert!((r.stderr[0] / se_a - 1.0).abs() < 1e-5);
    }

    #[test]
    fn an_optimum_beyond_a_bound_is_reported_not_returned() {
        let y = [1.0, 2.0, 3.0, 4.0, 5.0];
        let e = fit_curve(
            &[
                Param::new("a", 0.5, 0.0, 1.0),
                Param::new("b", 0.5, 0.0, 1.0),
            ],
            &y,
            None,
            |t, i| t[0] + t[1] * i as f64,
        )
        .unwrap_err();
        assert!(
            matches!(e, FitError::OutOfRange(ref m) if m.contains("bound")),
            "{e}"
        );
    }

    #[test]
    fn bad_starts_and_data_are_rejected() {
        let y = [1.0, 2.0, 3.0];
        let p = [Param::new("a", 2.0, 0.0, 1.0)];
        assert!(fit_curve(&p, &y, None, |t, _| t[0]).is_err());
        let p = [Param::new("a", 0.5, 0.0, 1.0)];
        assert!(fit_curve(&p, &[1.0, f64::NAN, 2.0], None, |t, _| t[0]).is_err());
        assert!(fit_curve(&p, &y, Some(&[1.0, 0.0, 1.0]), |t, _| t[0]).is_err());
    }
}
