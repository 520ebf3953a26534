//! `memjam bench criteria PIPELINE`: the shear-jamming strain of every stored first loading
//! by several readings of "C* crosses C₀" and of the strong network's percolation, and which
//! reading is reproducible across seeds (near φ_c "for good" is decided by the last noise
//! dip; analyse.shear's `reading` takes the one this measured best).
//!
//! Each criterion gives ε_SJ per state; the master curve eq:scalejamming is fitted to each
//! criterion's (x, ε_SJ) over all seeds, and two figures tell the criteria apart: the
//! scatter about that curve (RMS of ln(ε_SJ/fit)) and the seed-to-seed spread at equal φ
//! (the mean over φ of sd/mean across seeds).

use serde::Serialize;
use std::collections::BTreeMap;

use super::accuracy::stored_table;
use crate::fit::crossing::{first_above, interpolated, running_mean, stays_above};
use crate::fit::relations::{fit_master_curve, scaled, shear_jamming_strain};
use crate::fit::{mean_sd, names};
use crate::pipeline::plan::Plan;
use crate::pipeline::queries;
use crate::pipeline::store::Store;

/// One sheared state's first loading.
#[derive(Clone, Debug)]
pub struct Loading {
    pub seed: u64,
    pub phi: f64,
    /// φ_J after the first cycle of the packing it was taken from.
    pub phi_j: f64,
    /// ε_d from the start of the loading, and C* (NaN: no non-rattlers).
    pub eps: Vec<f64>,
    pub c_star: Vec<f64>,
    /// Per sample, along how many axes the strong-force network wraps (ξ/L = 1), where
    /// the series records percolation.
    pub wraps: Option<Vec<u8>>,
}

/// A reading of "C* ≥ C₀ for good".
#[derive(Clone, Copy, Debug, Serialize)]
pub enum Reading {
    /// The smoothed C* ≥ threshold from here to the end of the loading (analyse.shear's).
    ForGood { threshold: f64, smooth: usize },
    /// The first sample whose smoothed C* ≥ threshold.
    First { threshold: f64, smooth: usize },
    /// The first sample from which the smoothed C* stays ≥ threshold over `span` of strain.
    Sustained {
        threshold: f64,
        smooth: usize,
        span: f64,
    },
    /// The strong-force network wraps along at least `axes` axes, smoothed, for good.
    Wraps { axes: u8, smooth: usize },
}

impl Reading {
    pub fn label(&self) -> String {
        match *self {
            Reading::ForGood { threshold, smooth } => {
                format!("for good, C* ≥ {threshold}, ±{smooth} samples")
            }
            Reading::First { threshold, smooth } => {
                format!("first crossing, C* ≥ {threshold}, ±{smooth}")
            }
            Reading::Sustained {
                threshold,
                smooth,
                span,
            } => format!("sustained over Δε_d = {span}, C* ≥ {threshold}, ±{smooth}"),
            Reading::Wraps { axes, smooth } => {
                format!("strong network wraps ≥ {axes} axes, for good, ±{smooth}")
            }
        }
    }

    /// ε_SJ of one loading (None: not jammed by this reading).
    pub fn eps_sj(&self, l: &Loading) -> Option<f64> {
        let cs: Vec<f64> = l
            .c_star
            .iter()
            .map(|&c| if c.is_nan() { 0.0 } else { c })
            .collect();
        match *self {
            Reading::Wraps { axes, smooth } => {
                let w: Vec<f64> = l
                    .wraps
                    .as_ref()?
                    .iter()
                    .map(|&n| f64::from(u8::from(n >= axes)))
                    .collect();
                stays_above(&l.eps, &w, 0.5, smooth)
            }
            Reading::ForGood { threshold, smooth } => stays_above(&l.eps, &cs, threshold, smooth),
            Reading::First { threshold, smooth } => first_above(&l.eps, &cs, threshold, smooth),
            Reading::Sustained {
                threshold,
                smooth,
                span,
            } => {
                let s = running_mean(&cs, smooth);
                let n = s.len();
                (0..n)
                    .find(|&k| {
                        s[k] >= threshold
                            && l.eps[k] + span <= l.eps[n - 1]
                            && (k..n)
                                .take_while(|&j| l.eps[j] <= l.eps[k] + span)
                                .all(|j| s[j] >= threshold)
                    })
                    .map(|k| interpolated(&l.eps, &s, threshold, k))
            }
        }
    }
}

/// The readings compared, the current one first.
pub fn readings(c0: f64) -> Vec<Reading> {
    vec![
        Reading::ForGood {
            threshold: c0,
            smooth: 2,
        },
        Reading::ForGood {
            threshold: c0,
            smooth: 0,
        },
        Reading::ForGood {
            threshold: c0,
            smooth: 5,
        },
        Reading::ForGood {
            threshold: c0 + 0.1,
            smooth: 2,
        },
        Reading::ForGood {
            threshold: c0 + 0.2,
            smooth: 2,
        },
        Reading::First {
            threshold: c0,
            smooth: 2,
        },
        Reading::Sustained {
            threshold: c0,
            smooth: 2,
            span: 0.05,
        },
        Reading::Sustained {
            threshold: c0,
            smooth: 2,
            span: 0.1,
        },
        Reading::Wraps { axes: 3, smooth: 2 },
        Reading::Wraps { axes: 2, smooth: 2 },
        Reading::Wraps { axes: 1, smooth: 2 },
    ]
}

/// What one reading gives over all loadings.
#[derive(Clone, Debug, Serialize)]
pub struct CriterionResult {
    pub criterion: String,
    /// States with 0 < x < 1 that this reading finds jammed, of those with 0 < x < 1.
    pub jammed: usize,
    pub states: usize,
    pub eps0: f64,
    pub eps0_se: f64,
    pub alpha: f64,
    pub alpha_se: f64,
    /// RMS of ln(ε_SJ / master curve) over the jammed states.
    pub log_scatter: f64,
    /// Mean over φ (with ≥ 2 seeds jammed) of the seed sd / mean of ε_SJ.
    pub seed_cv: f64,
    /// ε_SJ per (seed, φ), NaN where not jammed.
    pub eps_sj: Vec<(u64, f64, f64)>,
    pub note: String,
}

pub fn compare(loadings: &[Loading], phi_c: f64, c0: f64) -> Vec<CriterionResult> {
    let inside: Vec<(&Loading, f64)> = loadings
        .iter()
        .map(|l| (l, scaled(l.phi, phi_c, l.phi_j)))
        .filter(|(_, x)| *x > 0.0 && *x < 1.0)
        .collect();
    readings(c0)
        .into_iter()
        .map(|r| {
            let e: Vec<(u64, f64, f64, Option<f64>)> = inside
                .iter()
                .map(|(l, x)| (l.seed, l.phi, *x, r.eps_sj(l).filter(|&v| v > 0.0)))
                .collect();
            let (xs, es): (Vec<f64>, Vec<f64>) = e.iter().filter_map(|q| Some((q.2, q.3?))).unzip();
            let fit = fit_master_curve(&xs, &es);
            let (eps0, eps0_se, alpha, alpha_se, log_scatter, note) = match &fit {
                Ok(f) => {
                    let lr: Vec<f64> = xs
                        .iter()
                        .zip(&es)
                        .map(|(&x, &v)| (v / shear_jamming_strain(f.theta[0], f.theta[1], x)).ln())
                        .collect();
                    let rms = (lr.iter().map(|v| v * v).sum::<f64>() / lr.len() as f64).sqrt();
                    (
                        f.theta[0],
                        f.stderr[0],
                        f.theta[1],
                        f.stderr[1],
                        rms,
                        String::new(),
                    )
                }
                Err(err) => (
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                    err.to_string(),
                ),
            };
            let mut by_phi: BTreeMap<String, Vec<f64>> = BTreeMap::new();
            for q in &e {
                if let Some(v) = q.3 {
                    by_phi.entry(format!("{:.6}", q.1)).or_default().push(v);
                }
            }
            let cvs: Vec<f64> = by_phi
                .values()
                .filter(|v| v.len() >= 2)
                .map(|v| {
                    let (m, sd) = mean_sd(v);
                    sd / m
                })
                .collect();
            CriterionResult {
                criterion: r.label(),
                jammed: xs.len(),
                states: inside.len(),
                eps0,
                eps0_se,
                alpha,
                alpha_se,
                log_scatter,
                seed_cv: if cvs.is_empty() {
                    f64::NAN
                } else {
                    cvs.iter().sum::<f64>() / cvs.len() as f64
                },
                eps_sj: e
                    .iter()
                    .map(|q| (q.0, q.1, q.3.unwrap_or(f64::NAN)))
                    .collect(),
                note,
            }
        })
        .collect()
}

/// Every stored first loading of `plan`'s shear stages, with the first-cycle φ_J of its
/// packing (from the analyse.iso stage of the over-compression it came from), φ_c and C₀
/// from the stored fit.
pub fn gather(plan: &Plan, store: &Store) -> Result<(Vec<Loading>, f64, f64), String> {
    let code_hash = |k: &str| crate::stages::code_hash(k);
    let (_, stored) = queries::current_keys(plan, store, &code_hash);
    let key = |name: &str| stored.get(name).map(|m| m.key.clone());
    let fit = plan
        .instances
        .iter()
        .find(|i| i.kind.name == "fit")
        .ok_or("the pipeline has no fit stage")?;
    let fit_key = key(&fit.name).ok_or("the fit is not stored with its current key: run it")?;
    let constants = stored_table(store, &fit_key, "constants")?;
    let (n, v) = (
        constants.get_str("name").map_err(|e| e.to_string())?,
        constants.get_f64("value").map_err(|e| e.to_string())?,
    );
    let phi_c = n
        .iter()
        .position(|x| x == names::PHI_C_USED)
        .map(|i| v[i])
        .filter(|x| x.is_finite())
        .ok_or("the fit has no φ_c")?;
    let c0 = stored_table(store, &fit_key, "thresholds")
        .ok()
        .and_then(|t| crate::model::constants::scene_threshold(&t, "c0"))
        .unwrap_or(names::C0);
    // φ_J after the first cycle, by over-compression stage.
    let mut phi_j: BTreeMap<&str, f64> = BTreeMap::new();
    for a in plan
        .instances
        .iter()
        .filter(|i| i.kind.name == "analyse.iso")
    {
        let (Some(k), Some(comp)) = (key(&a.name), a.inputs.get("series")) else {
            continue;
        };
        let t = stored_table(store, &k, "phi_j")?;
        let (cy, pj) = (
            t.get_u64("cycle").map_err(|e| e.to_string())?,
            t.get_f64("phi_j").map_err(|e| e.to_string())?,
        );
        if let Some(i) = cy.iter().position(|&c| c == 1) {
            phi_j.insert(comp.as_str(), pj[i]);
        }
    }
    let mut out = Vec::new();
    for sh in plan.instances.iter().filter(|i| i.kind.name == "shear") {
        let Some(k) = key(&sh.name) else { continue };
        // shear ← relax ← overcompress: the packing's φ_J.
        let comp = sh
            .inputs
            .values()
            .filter_map(|r| plan.get(r))
            .flat_map(|r| r.inputs.values())
            .find_map(|c| phi_j.get(c.as_str()).copied());
        let (Some(pj), Some(seed)) = (
            comp,
            queries::upstream_params(plan, sh)
                .iter()
                .find_map(|v| v.get("seed"))
                .and_then(|v| v.as_u64()),
        ) else {
            continue;
        };
        let t = stored_table(store, &k, "series")?;
        let col = |c: &str| t.get_f64(c).map_err(|e| e.to_string());
        let (eps, cs, phi) = (col("eps_d")?, col("c_star")?, col("phi")?);
        let (cy, br) = (
            t.get_u64("cycle").map_err(|e| e.to_string())?,
            t.get_i64("branch").map_err(|e| e.to_string())?,
        );
        let first: Vec<usize> = (0..t.rows())
            .filter(|&r| cy[r] == 1 && br[r] == 1)
            .collect();
        if first.is_empty() {
            continue;
        }
        let e0 = eps[first[0]];
        let xi: Option<Vec<&[f64]>> = ["xi_x", "xi_y", "xi_z"]
            .iter()
            .map(|c| t.get_f64(c).ok())
            .collect();
        let wraps = xi.map(|xi| {
            first
                .iter()
                .map(|&r| xi.iter().filter(|a| a[r] >= 1.0).count() as u8)
                .collect()
        });
        out.push(Loading {
            wraps,
            seed,
            phi: phi[first[0]],
            phi_j: pj,
            eps: first.iter().map(|&r| (eps[r] - e0).abs()).collect(),
            c_star: first.iter().map(|&r| cs[r]).collect(),
        });
    }
    Ok((out, phi_c, c0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_readings_tell_a_late_dip_from_the_transition() {
        // C* crosses 6 at ε = 0.1, dips to 5.9 at 0.3 for one sample, then stays at 6.5.
        let eps: Vec<f64> = (0..50).map(|k| k as f64 * 0.01).collect();
        let c_star: Vec<f64> = eps
            .iter()
            .map(|&e| match e {
                e if e < 0.1 => 5.0,
                e if (e - 0.3).abs() < 1e-9 => 5.0,
                _ => 6.5,
            })
            .collect();
        let l = Loading {
            seed: 1,
            phi: 0.66,
            phi_j: 0.664,
            eps,
            c_star,
            wraps: None,
        };
        let first = Reading::First {
            threshold: 6.0,
            smooth: 0,
        };
        let for_good = Reading::ForGood {
            threshold: 6.0,
            smooth: 0,
        };
        let sustained = Reading::Sustained {
            threshold: 6.0,
            smooth: 0,
            span: 0.1,
        };
        assert!((first.eps_sj(&l).unwrap() - 0.1).abs() < 0.011);
        assert!(for_good.eps_sj(&l).unwrap() > 0.3);
        // The 0.2 of strain from 0.1 to 0.3 is longer than the span: the transition counts.
        assert!((sustained.eps_sj(&l).unwrap() - 0.1).abs() < 0.011);
    }
}
