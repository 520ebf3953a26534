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

#[derive(Default)]
pub(super) struct Out {
    pub rows: Vec<Constant>,
    pub master: Vec<(u64, f64, f64, f64, f64, &'static str)>,
    pub reversal: Vec<(u64, f64, f64, f64)>,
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
