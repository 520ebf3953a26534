//! The constitutive model's parameters: from our own fit stage (its `constants` table) or,
//! when asked, from the paper's tables.

use crate::fit::names::{self, Branches};
use crate::fit::paper::reference;
use crate::pipeline::table::{Table, TableError};

/// Q = Q_a + Q_c·exp[−Ψ(φ/φ_J − 1)] (`eq:QaQceqn`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QaQc {
    pub qa: f64,
    pub qc: f64,
    pub psi: f64,
}

impl QaQc {
    pub fn at(&self, phi: f64, phi_j: f64) -> f64 {
        crate::fit::relations::qaqc(self.qa, self.qc, self.psi, phi, phi_j)
    }
}

/// Where a model stage takes its constants from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Every constant from our fit; a missing one is an error that names it.
    Ours,
    /// Ours where fitted, the paper's for the rest (named in the result).
    OursThenPaper,
    Paper,
}

/// Every parameter of section 5's model.
#[derive(Clone, Debug, PartialEq)]
pub struct Constants {
    pub phi_c: f64,
    /// `eq:strexp`.
    pub mu: f64,
    pub beta_i: f64,
    /// `eq:asymptoticrelation`.
    pub alpha_max: f64,
    pub beta: f64,
    /// `eq:scalejamming`, `eq:scalejamming_cr`.
    pub alpha: f64,
    pub eps0: f64,
    pub eps0_r: f64,
    pub phi_cr: f64,
    /// Table 1.
    pub p0: f64,
    pub gamma_p: f64,
    pub c0: f64,
    pub c1: f64,
    pub theta: f64,
    pub fnr_a: f64,
    pub fnr_v: f64,
    /// Table 2.
    pub ratio_max: QaQc,
    pub beta_s: QaQc,
    pub fd_max: QaQc,
    pub beta_f: QaQc,
}

#[derive(Debug, thiserror::Error)]
pub enum ConstantsError {
    #[error(
        "the constants table lacks {0}: the fit did not determine them (see `memjam constants`)"
    )]
    Missing(String),
    #[error(transparent)]
    Table(#[from] TableError),
}

/// Every constant the model takes from a fit, by its code name (each spelled once, in
/// `fit::names`), in the order the tables list them and [`Constants::by_name`] gives them.
pub fn names() -> Vec<String> {
    let mut v: Vec<String> = [
        names::PHI_C,
        names::MU_I,
        names::BETA_I,
        names::ALPHA_MAX,
        names::BETA,
        names::ALPHA,
        names::EPS0,
        names::EPS0_R,
        names::PHI_CR,
    ]
    .map(String::from)
    .to_vec();
    let [[c1, theta], [fnr_a, fnr_v], [p0, gamma_p]] = names::table_one(Branches::Isotropic);
    v.extend([p0, gamma_p, c1, theta, fnr_a, fnr_v]);
    v.extend(names::GROWTH.into_iter().flat_map(names::table_two));
    v
}

impl Constants {
    fn from_lookup(get: impl Fn(&str) -> Option<f64>) -> Result<Constants, ConstantsError> {
        let missing: Vec<String> = names().into_iter().filter(|n| get(n).is_none()).collect();
        if !missing.is_empty() {
            return Err(ConstantsError::Missing(missing.join(", ")));
        }
        let g = |n: &str| get(n).expect("checked");
        let q = |growth: &str| {
            let [qa, qc, psi] = names::table_two(growth);
            QaQc {
                qa: g(&qa),
                qc: g(&qc),
                psi: g(&psi),
            }
        };
        let [[c1, theta], [fnr_a, fnr_v], [p0, gamma_p]] = names::table_one(Branches::Isotropic);
        let [ratio_max, beta_s, fd_max, beta_f] = names::GROWTH;
        Ok(Constants {
            phi_c: g(names::PHI_C),
            mu: g(names::MU_I),
            beta_i: g(names::BETA_I),
            alpha_max: g(names::ALPHA_MAX),
            beta: g(names::BETA),
            alpha: g(names::ALPHA),
            eps0: g(names::EPS0),
            eps0_r: g(names::EPS0_R),
            phi_cr: g(names::PHI_CR),
            p0: g(&p0),
            gamma_p: g(&gamma_p),
            c0: names::C0,
            c1: g(&c1),
            theta: g(&theta),
            fnr_a: g(&fnr_a),
            fnr_v: g(&fnr_v),
            ratio_max: q(ratio_max),
            beta_s: q(beta_s),
            fd_max: q(fd_max),
            beta_f: q(beta_f),
        })
    }

    /// Every constant taken from a fit (not C₀, a threshold) with its code name, in the order
    /// of [`names`] (a test reads them back through `from_lookup`).
    pub fn by_name(&self) -> Vec<(String, f64)> {
        let values = [
            self.phi_c,
            self.mu,
            self.beta_i,
            self.alpha_max,
            self.beta,
            self.alpha,
            self.eps0,
            self.eps0_r,
            self.phi_cr,
            self.p0,
            self.gamma_p,
            self.c1,
            self.theta,
            self.fnr_a,
            self.fnr_v,
        ];
        let growth = [&self.ratio_max, &self.beta_s, &self.fd_max, &self.beta_f]
            .into_iter()
            .flat_map(|q| [q.qa, q.qc, q.psi]);
        names()
            .into_iter()
            .zip(values.into_iter().chain(growth))
            .collect()
    }

    /// The paper's values (Tables 1 and 2, §3–5).
    pub fn paper() -> Constants {
        Constants::from_lookup(|n| reference(n).map(|r| r.0)).expect("the paper gives every one")
    }

    /// Ours: the fit stage's `constants` table; every constant must have been fitted.
    pub fn from_table(t: &Table) -> Result<Constants, ConstantsError> {
        let (name, value, err) = (t.get_str("name")?, t.get_f64("value")?, t.get_str("error")?);
        Constants::from_lookup(|n| {
            (0..t.rows())
                .find(|&k| name[k] == n && err[k].is_empty() && value[k].is_finite())
                .map(|k| value[k])
        })
    }

    /// The constants `source` asks for, and the names taken from the paper. Ours take C₀
    /// from the fit's `thresholds` table (the scene's `c0`) where it has one; the paper's
    /// is the paper's.
    pub fn select(
        source: Source,
        t: &Table,
        thresholds: Option<&Table>,
    ) -> Result<(Constants, Vec<String>), ConstantsError> {
        let (mut k, borrowed) = match source {
            Source::Paper => return Ok((Constants::paper(), names())),
            Source::Ours => (Constants::from_table(t)?, Vec::new()),
            Source::OursThenPaper => Constants::from_table_or_paper(t)?,
        };
        if let Some(c0) = thresholds.and_then(|th| scene_threshold(th, "c0")) {
            k.c0 = c0;
        }
        Ok((k, borrowed))
    }

    /// Ours where fitted, the paper's for the rest, and the names taken from the paper.
    pub fn from_table_or_paper(t: &Table) -> Result<(Constants, Vec<String>), ConstantsError> {
        let (name, value, err) = (t.get_str("name")?, t.get_f64("value")?, t.get_str("error")?);
        let ours = |n: &str| {
            (0..t.rows())
                .find(|&k| name[k] == n && err[k].is_empty() && value[k].is_finite())
                .map(|k| value[k])
        };
        let borrowed: Vec<String> = names().into_iter().filter(|n| ours(n).is_none()).collect();
        let k = Constants::from_lookup(|n| ours(n).or_else(|| reference(n).map(|r| r.0)))?;
        Ok((k, borrowed))
    }
}

/// A threshold (`c0`, `fnr_threshold`) from the fit's `thresholds` table.
pub fn scene_threshold(t: &Table, name: &str) -> Option<f64> {
    let i = t.get_str("name").ok()?.iter().position(|n| n == name)?;
    t.get_f64("value").ok()?.get(i).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(rows: &[(&str, f64, &str)]) -> Table {
        Table::new()
            .str("name", rows.iter().map(|r| r.0.to_string()).collect())
            .f64("value", "1", rows.iter().map(|r| r.1).collect())
            .str("error", rows.iter().map(|r| r.2.to_string()).collect())
    }

    /// `by_name` and `names` list the same constants in the same order: every value reads
    /// back into its own field.
    #[test]
    fn every_constant_reads_back_by_its_name() {
        let mut k = Constants::paper();
        // Distinct values, so a swapped pair would show.
        k.p0 = 0.0421;
        k.gamma_p = 0.0017;
        k.fnr_v = 15.5;
        k.beta_f.psi = 16.25;
        let named = k.by_name();
        assert_eq!(named.len(), names().len());
        assert_eq!(named.len(), 27);
        let back =
            Constants::from_lookup(|n| named.iter().find(|x| x.0 == n).map(|x| x.1)).unwrap();
        assert_eq!(back.by_name(), named);
        assert_eq!((back.p0, back.gamma_p, back.fnr_v), (0.0421, 0.0017, 15.5));
        assert_eq!(back.beta_f.psi, 16.25);
    }

    #[test]
    fn ours_must_be_complete_or_say_what_is_missing() {
        let t = table(&[
            ("phi_c", 0.655, ""),
            (
                "alpha",
                f64::NAN,
                "fit: 2 points cannot determine 2 parameters",
            ),
        ]);
        let e = Constants::from_table(&t).unwrap_err().to_string();
        assert!(
            e.contains("alpha") && e.contains("mu_i") && !e.contains("phi_c,"),
            "{e}"
        );
        // Filling from the paper: φ_c is ours, α is the paper's and named as borrowed.
        let (k, borrowed) = Constants::from_table_or_paper(&t).unwrap();
        assert_eq!(k.phi_c, 0.655);
        assert_eq!(k.alpha, 1.37);
        assert!(
            borrowed.contains(&"alpha".to_string()) && !borrowed.contains(&"phi_c".to_string())
        );
    }
}
