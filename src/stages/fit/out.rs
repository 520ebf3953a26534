//! The fit's output as it grows: one row per constant (a value with its error, or why it
//! failed), and the points of the master curves and reversals the report draws.

use crate::fit::{FitError, FitResult};
#[derive(Clone, Debug)]
pub(super) struct Constant {
    pub name: String,
    pub equation: &'static str,
    pub value: f64,
    pub stderr: f64,
    pub points: usize,
    pub error: String,
    /// Why a fitted value contradicts another (empty: it does not).
    pub flag: String,
}

/// One data point a fit used, with the fitted law and the paper's law at it: what the
/// report draws so that a reader sees whether a fit describes its data.
#[derive(Clone, Debug)]
pub(super) struct Used {
    pub relation: &'static str,
    /// The quantity fitted (`c_star`, `ratio_max`, …).
    pub quantity: String,
    /// Which fit of the relation (`isotropic`, `shear`).
    pub branches: &'static str,
    pub x: f64,
    pub y: f64,
    /// The standard error of `y` where the fit weighted by it (NaN: unweighted).
    pub y_se: f64,
    /// The law at the fitted parameters (NaN: the fit failed).
    pub y_fit: f64,
    /// The law at the paper's parameters (NaN: the paper gives none).
    pub y_paper: f64,
}

#[derive(Default)]
pub(super) struct Out {
    pub rows: Vec<Constant>,
    pub master: Vec<(u64, f64, f64, f64, f64, &'static str)>,
    pub reversal: Vec<(u64, f64, f64, f64)>,
    pub used: Vec<Used>,
}

impl Out {
    pub(super) fn value(&self, name: &str) -> Option<f64> {
        self.rows
            .iter()
            .find(|c| c.name == name && c.error.is_empty())
            .map(|c| c.value)
    }

    pub(super) fn stderr(&self, name: &str) -> f64 {
        self.rows
            .iter()
            .find(|c| c.name == name)
            .map_or(f64::NAN, |c| c.stderr)
    }

    pub(super) fn ok(
        &mut self,
        name: &str,
        eq: &'static str,
        value: f64,
        stderr: f64,
        points: usize,
    ) {
        self.rows.push(Constant {
            name: name.into(),
            equation: eq,
            value,
            stderr,
            points,
            error: String::new(),
            flag: String::new(),
        });
    }

    pub(super) fn fail(&mut self, name: &str, eq: &'static str, why: String) {
        self.rows.push(Constant {
            name: name.into(),
            equation: eq,
            value: f64::NAN,
            stderr: f64::NAN,
            points: 0,
            error: why,
            flag: String::new(),
        });
    }

    /// Marks the fitted constant `name` as inconsistent with another, saying why.
    pub(super) fn flag(&mut self, name: &str, why: String) {
        if let Some(c) = self.rows.iter_mut().find(|c| c.name == name) {
            if !c.flag.is_empty() {
                c.flag.push_str("; ");
            }
            c.flag.push_str(&why);
        }
    }

    /// Records the points (x, y, se) a fit of `law` used, with the law at the fitted
    /// parameters and at the paper's (`paper`: its values of the same parameters, if it
    /// gives them all); `law(θ, i)` evaluates point `i`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn used(
        &mut self,
        relation: &'static str,
        quantity: &str,
        branches: &'static str,
        pts: &[(f64, f64, f64)],
        fitted: &Result<FitResult, FitError>,
        paper: Option<Vec<f64>>,
        law: impl Fn(&[f64], usize) -> f64,
    ) {
        for (i, &(x, y, y_se)) in pts.iter().enumerate() {
            self.used.push(Used {
                relation,
                quantity: quantity.to_string(),
                branches,
                x,
                y,
                y_se,
                y_fit: fitted.as_ref().map_or(f64::NAN, |f| law(&f.theta, i)),
                y_paper: paper.as_deref().map_or(f64::NAN, |t| law(t, i)),
            });
        }
    }

    /// The parameters `names[i]` of a fit (`None` = not reported), or each one's failure.
    pub(super) fn fit(
        &mut self,
        eq: &'static str,
        names: &[Option<&str>],
        r: Result<FitResult, FitError>,
    ) {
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
