//! Least squares (levenberg-marquardt on nalgebra) and the paper's relations as models.
//!
//! A model gives residuals and their Jacobian for a parameter vector; [`fit`] minimises the
//! sum of squares, and reports the optimum with standard errors from s²·(JᵀJ)⁻¹, or says
//! why there is none (no convergence, a singular Jacobian, too few points).

pub mod crossing;
pub mod curve;
pub mod names;
pub mod paper;
pub mod phi_j;
pub mod relations;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// A model to fit: residuals r(θ) (model − data) and ∂r/∂θ.
pub trait Model {
    fn residuals(&self, theta: &[f64]) -> Vec<f64>;
    /// Row-major n × k Jacobian.
    fn jacobian(&self, theta: &[f64]) -> Vec<Vec<f64>>;
}

#[derive(Clone, Debug, PartialEq)]
pub struct FitResult {
    pub theta: Vec<f64>,
    pub stderr: Vec<f64>,
    pub rms: f64,
    pub n: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("fit: {n} points cannot determine {k} parameters")]
    TooFewPoints { n: usize, k: usize },
    #[error("fit did not converge: {0}")]
    NoConvergence(String),
    #[error("fit is ill-posed: the data do not determine the parameters (singular JᵀJ)")]
    Singular,
    #[error("fit converged outside the allowed range: {0}")]
    OutOfRange(String),
}

struct Problem<'m, M: Model> {
    model: &'m M,
    theta: DVector<f64>,
    n: usize,
}

impl<M: Model> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.model.residuals(self.theta.as_slice());
        r.iter()
            .all(|x| x.is_finite())
            .then(|| DVector::from_vec(r))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let j = self.model.jacobian(self.theta.as_slice());
        let k = self.theta.len();
        let flat: Vec<f64> = j.iter().flatten().copied().collect();
        (flat.len() == self.n * k && flat.iter().all(|x| x.is_finite()))
            .then(|| DMatrix::from_row_slice(self.n, k, &flat))
    }
}

/// Fits `model` starting from `start`.
pub fn fit<M: Model>(model: &M, start: &[f64]) -> Result<FitResult, FitError> {
    let theta = minimise(model, start)?;
    statistics(model, theta)
}

/// The Levenberg–Marquardt optimum from `start`.
pub(crate) fn minimise<M: Model>(model: &M, start: &[f64]) -> Result<Vec<f64>, FitError> {
    let n = model.residuals(start).len();
    let k = start.len();
    if n <= k {
        return Err(FitError::TooFewPoints { n, k });
    }
    let problem = Problem {
        model,
        theta: DVector::from_column_slice(start),
        n,
    };
    let (done, report) = LevenbergMarquardt::new().minimize(problem);
    if !report.termination.was_successful() {
        return Err(FitError::NoConvergence(words(&report.termination)));
    }
    Ok(done.theta.iter().copied().collect())
}

/// Why the optimiser stopped, in a reader's words (not the crate's type names).
fn words(t: &levenberg_marquardt::TerminationReason) -> String {
    use levenberg_marquardt::TerminationReason as T;
    match t {
        T::User(what) => format!("the model's {what} could not be evaluated at a trial point"),
        T::Numerical(what) => format!("a non-finite {what} at a trial point"),
        T::LostPatience => "no optimum within the evaluation limit".into(),
        T::NoImprovementPossible(what) => {
            format!("no further improvement possible ({what} at machine precision)")
        }
        T::NoParameters => "no parameters to fit".into(),
        T::NoResiduals => "no data points".into(),
        T::WrongDimensions(what) => format!("the {what} has the wrong shape"),
        T::ResidualsZero | T::Orthogonal | T::Converged { .. } => "converged".into(),
    }
}

/// Standard errors s²·(JᵀJ)⁻¹ at `theta`, or `Singular` when the data leave a direction of
/// the parameters undetermined.
pub(crate) fn statistics<M: Model>(model: &M, theta: Vec<f64>) -> Result<FitResult, FitError> {
    let r = model.residuals(&theta);
    let (n, k) = (r.len(), theta.len());
    if n <= k {
        return Err(FitError::TooFewPoints { n, k });
    }
    if !r.iter().all(|x| x.is_finite()) {
        return Err(FitError::NoConvergence(
            "non-finite residuals at the optimum".into(),
        ));
    }
    let rss: f64 = r.iter().map(|x| x * x).sum();
    let flat: Vec<f64> = model.jacobian(&theta).into_iter().flatten().collect();
    if flat.len() != n * k || !flat.iter().all(|x| x.is_finite()) {
        return Err(FitError::Singular);
    }
    let j = DMatrix::from_row_slice(n, k, &flat);
    let jtj = j.transpose() * &j;
    // Relative conditioning: a flat line leaves a direction of JᵀJ (numerically) zero.
    let svd = jtj.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if smin.is_nan() || smin <= 1e-13 * smax {
        return Err(FitError::Singular);
    }
    let cov = jtj.try_inverse().ok_or(FitError::Singular)?;
    let s2 = rss / (n - k) as f64;
    let stderr: Vec<f64> = (0..k).map(|a| (s2 * cov[(a, a)]).sqrt()).collect();
    if !stderr.iter().all(|x| x.is_finite()) {
        return Err(FitError::Singular);
    }
    Ok(FitResult {
        theta,
        stderr,
        rms: (rss / n as f64).sqrt(),
        n,
    })
}

/// Lag-1 autocorrelation of a series (0 for fewer than three values or no variance).
pub fn lag1(r: &[f64]) -> f64 {
    let n = r.len();
    if n < 3 {
        return 0.0;
    }
    let m = r.iter().sum::<f64>() / n as f64;
    let var: f64 = r.iter().map(|x| (x - m).powi(2)).sum();
    if var <= 0.0 || !var.is_finite() {
        return 0.0;
    }
    let cov: f64 = r.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
    cov / var
}

/// How much a least-squares standard error understates the true one when the residuals,
/// in the order of the series they come from, are correlated: for an AR(1) series of lag-1
/// correlation ρ the effective number of points is n(1 − ρ)/(1 + ρ), so the error grows by
/// √((1 + ρ)/(1 − ρ)) (1 for ρ ≤ 0; ρ capped at 0.95). ρ is the residuals' lag-1
/// correlation corrected for its small-sample bias (+(1 + 3ρ)/n, Kendall 1954); the fit
/// itself absorbs some of the noise's correlation, so this still errs small (the coverage
/// test in `phi_j.rs` measures by how much).
pub fn correlation_inflation(residuals: &[f64]) -> f64 {
    let n = residuals.len().max(1) as f64;
    let r = lag1(residuals);
    let rho = (r + (1.0 + 3.0 * r) / n).clamp(0.0, 0.95);
    ((1.0 + rho) / (1.0 - rho)).sqrt()
}

/// Mean and sample standard deviation (NaN where undefined).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// A number as it appears in stage and constant names (`phi_j_first@0.82`): at most six
/// decimals, no trailing zeros.
pub fn label(x: f64) -> String {
    let s = format!("{x:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}
