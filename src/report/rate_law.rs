//! The rate-law bench's results as users read them: one seed's run ([`LawRun`]), its table
//! (Parquet, what `bench accuracy --out DIR` writes and `report --accuracy DIR` reads back),
//! the seed statistics against the reference ([`LawSummary`]) and their rows and words.
//! Here, below both the bench that measures them and the page that shows them.

use serde::Serialize;
use std::collections::BTreeMap;

use crate::pipeline::table::Table;

pub const CYCLES: u64 = 5;
pub const N: usize = 1000;
/// The over-compression the memory is measured on (the paper's largest φ_max).
pub const PHI_MAX: f64 = 0.82;

/// ε̇·t_c of the uniform reference (the "≤ 10⁻⁵").
pub const REFERENCE_RATE: f64 = 1e-5;

/// The fastest any law may go, ε̇·t_c.
pub const CEILING: f64 = 1e-3;

/// Shear states between φ_c (0.656 at N = 1000) and the first-cycle φ_J at slow rates
/// (0.6645 at 10⁻⁵, the one-knob bench): unjammed, and jammed by the shear.
pub const SHEAR_PHI: [f64; 2] = [0.659, 0.662];
pub const SHEAR_AMPLITUDE: f64 = 0.5;

/// Whether a setting's label is the reference's (the convention: "uniform…").
pub fn is_reference(label: &str) -> bool {
    label.starts_with("uniform")
}

/// One seed of one setting.
#[derive(Clone, Debug, Serialize)]
pub struct LawRun {
    pub knob: &'static str,
    pub setting: String,
    pub seed: u64,
    pub particle_steps: f64,
    /// Of those, the isotropic cycles' and the shears'.
    pub particle_steps_iso: f64,
    pub particle_steps_shear: f64,
    pub seconds: f64,
    /// φ_J of the first and of the last unloading branch (NaN where the fit failed).
    pub phi_j: f64,
    pub phi_j_last: f64,
    pub p_max: f64,
    pub c_star_max: f64,
    /// ε_SJ at each of SHEAR_PHI (0: jammed before the shear; NaN: not jammed for good).
    pub eps_sj: Vec<f64>,
    pub note: String,
}

/// Mean and sample standard deviation of the finite values.
pub fn mean_sd(x: impl Iterator<Item = f64>) -> (f64, f64, usize) {
    let v: Vec<f64> = x.filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (v.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        f64::NAN
    };
    (m, sd, n)
}

/// A setting's seed statistics against the reference's.
#[derive(Clone, Debug, Serialize)]
pub struct LawSummary {
    pub setting: String,
    pub seeds: usize,
    pub particle_steps: f64,
    /// Particle-steps over the reference's (seed means).
    pub cost_ratio: f64,
    /// Of the particle-steps, the isotropic cycles' and the shears', each over the
    /// reference's same part: where a law saves and where it cannot.
    pub cost_ratio_iso: f64,
    pub cost_ratio_shear: f64,
    pub phi_j: (f64, f64),
    pub phi_j_last: (f64, f64),
    pub p_max: (f64, f64),
    pub c_star_max: (f64, f64),
    /// Mean, sd and seeds that jammed for good, per shear state.
    pub eps_sj: Vec<(f64, f64, usize)>,
    /// |mean − reference mean| of φ_J first and last, and of ε_SJ per state.
    pub d_phi_j: f64,
    pub d_phi_j_last: f64,
    /// Setting − reference of φ_J first and last, paired by seed (every setting starts
    /// from the same prepared packing per seed): mean and standard error over the seeds
    /// both ran. The verdict is on |Δ| of the seed means; this says whether a Δ is resolved.
    pub paired_phi_j: (f64, f64),
    pub paired_phi_j_last: (f64, f64),
    pub d_eps_sj: Vec<f64>,
    /// |Δε_SJ| over the reference's seed sd, per state.
    pub d_eps_sj_sd: Vec<f64>,
    /// Within 5·10⁻⁴ in both φ_J's and within one reference seed spread in every ε_SJ.
    pub passes: bool,
    /// What failed, in words.
    pub verdict: String,
}

pub const TOL_PHI_J: f64 = 5e-4;

/// The target: at most this fraction of the reference's particle-steps.
pub const TARGET_COST: f64 = 0.2;

/// One setting's seed means and spreads.
struct Stats {
    steps: f64,
    steps_iso: f64,
    steps_shear: f64,
    phi_j: (f64, f64),
    phi_j_last: (f64, f64),
    p_max: (f64, f64),
    c_star_max: (f64, f64),
    eps_sj: Vec<(f64, f64, usize)>,
}

impl Stats {
    fn of(rs: &[&LawRun]) -> Stats {
        let f = |g: fn(&LawRun) -> f64| {
            let (m, s, _) = mean_sd(rs.iter().map(|r| g(r)));
            (m, s)
        };
        Stats {
            steps: f(|r| r.particle_steps).0,
            steps_iso: f(|r| r.particle_steps_iso).0,
            steps_shear: f(|r| r.particle_steps_shear).0,
            phi_j: f(|r| r.phi_j),
            phi_j_last: f(|r| r.phi_j_last),
            p_max: f(|r| r.p_max),
            c_star_max: f(|r| r.c_star_max),
            eps_sj: (0..SHEAR_PHI.len())
                .map(|q| {
                    mean_sd(
                        rs.iter()
                            .map(|r| r.eps_sj.get(q).copied().unwrap_or(f64::NAN)),
                    )
                })
                .collect(),
        }
    }
}

/// Per setting, in the order the runs first name them (the reference first), its seed
/// statistics against the reference's.
pub fn summarise(runs: &[LawRun]) -> Vec<LawSummary> {
    let mut by: BTreeMap<usize, (String, Vec<&LawRun>)> = BTreeMap::new();
    let mut order: Vec<&str> = Vec::new();
    for r in runs {
        if !order.contains(&r.setting.as_str()) {
            order.push(&r.setting);
        }
    }
    order.sort_by_key(|l| !is_reference(l));
    for r in runs {
        let k = order.iter().position(|l| *l == r.setting).unwrap_or(0);
        by.entry(k)
            .or_insert_with(|| (r.setting.clone(), Vec::new()))
            .1
            .push(r);
    }
    let reference_runs: Vec<&LawRun> = by
        .values()
        .find(|(l, _)| is_reference(l))
        .map(|(_, rs)| rs.clone())
        .unwrap_or_default();
    let reference = (!reference_runs.is_empty()).then(|| Stats::of(&reference_runs));
    let paired = |rs: &[&LawRun], g: fn(&LawRun) -> f64| {
        let d = rs.iter().filter_map(|r| {
            let q = reference_runs.iter().find(|q| q.seed == r.seed)?;
            Some(g(r) - g(q))
        });
        let (m, sd, n) = mean_sd(d);
        (m, sd / (n as f64).sqrt())
    };
    by.into_values()
        .map(|(label, rs)| {
            let x = Stats::of(&rs);
            let nan = f64::NAN;
            let (r_steps, r_iso, r_shear, r_pj, r_pjl, r_eps) = match &reference {
                Some(r) => (
                    r.steps,
                    r.steps_iso,
                    r.steps_shear,
                    r.phi_j.0,
                    r.phi_j_last.0,
                    r.eps_sj.clone(),
                ),
                None => (nan, nan, nan, nan, nan, Vec::new()),
            };
            let d_eps: Vec<f64> = x
                .eps_sj
                .iter()
                .zip(&r_eps)
                .map(|(a, b)| (a.0 - b.0).abs())
                .collect();
            let mut why = Vec::new();
            let (d1, d2) = ((x.phi_j.0 - r_pj).abs(), (x.phi_j_last.0 - r_pjl).abs());
            // A NaN (a fit that failed, a state that never jammed) is never within.
            let within = |d: f64, tol: f64| d <= tol;
            if !within(d1, TOL_PHI_J) {
                why.push(format!("φ_J first off by {d1:.1e}"));
            }
            if !within(d2, TOL_PHI_J) {
                why.push(format!("φ_J last off by {d2:.1e}"));
            }
            for (q, (d, r)) in d_eps.iter().zip(&r_eps).enumerate() {
                if !within(*d, r.1) {
                    why.push(format!(
                        "ε_SJ(φ = {}) off by {d:.3} > seed sd {:.3}",
                        SHEAR_PHI[q], r.1
                    ));
                }
            }
            let is_ref = is_reference(&label);
            LawSummary {
                setting: label,
                seeds: rs.len(),
                particle_steps: x.steps,
                cost_ratio: x.steps / r_steps,
                cost_ratio_iso: x.steps_iso / r_iso,
                cost_ratio_shear: x.steps_shear / r_shear,
                phi_j: x.phi_j,
                phi_j_last: x.phi_j_last,
                p_max: x.p_max,
                c_star_max: x.c_star_max,
                d_eps_sj_sd: d_eps.iter().zip(&r_eps).map(|(d, r)| d / r.1).collect(),
                eps_sj: x.eps_sj,
                d_phi_j: d1,
                d_phi_j_last: d2,
                paired_phi_j: paired(&rs, |r| r.phi_j),
                paired_phi_j_last: paired(&rs, |r| r.phi_j_last),
                d_eps_sj: d_eps,
                passes: !is_ref && why.is_empty(),
                verdict: verdict(is_ref, &why),
            }
        })
        .collect()
}

/// A setting's verdict in words: the reference, within tolerance, or what failed.
pub fn verdict(is_reference: bool, failed: &[String]) -> String {
    if is_reference {
        "reference".into()
    } else if failed.is_empty() {
        "within tolerance".into()
    } else {
        failed.join("; ")
    }
}

/// The cheapest setting that passes, if any.
pub fn cheapest(s: &[LawSummary]) -> Option<&LawSummary> {
    s.iter()
        .filter(|x| x.passes)
        .min_by(|a, b| a.particle_steps.total_cmp(&b.particle_steps))
}

/// What every setting runs, in words (the figure's caption, the report's note).
pub fn protocol() -> String {
    format!("N = {N}, {CYCLES} cycles to φ_max = {PHI_MAX}, shear states at φ = {SHEAR_PHI:?} on the first unloading sheared to ε_d = {SHEAR_AMPLITUDE}; seed means against the uniform ε̇·t_c = {REFERENCE_RATE:e} reference's; floors and ceilings in the labels (ceiling {CEILING:e} where none is named); a setting passes within {TOL_PHI_J:e} in both φ_J's and within one reference seed sd in every ε_SJ; cost: particle-steps over the reference's, in all, of the cycles and of the shears.")
}

pub fn table(runs: &[LawRun]) -> Table {
    let col = |f: fn(&LawRun) -> f64| runs.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new()
        .str("knob", runs.iter().map(|r| r.knob.to_string()).collect())
        .str("setting", runs.iter().map(|r| r.setting.clone()).collect())
        .u64("seed", "1", runs.iter().map(|r| r.seed).collect())
        .f64("particle_steps", "1", col(|r| r.particle_steps))
        .f64("particle_steps_iso", "1", col(|r| r.particle_steps_iso))
        .f64("particle_steps_shear", "1", col(|r| r.particle_steps_shear))
        .f64("seconds", "s", col(|r| r.seconds))
        .f64("phi_j", "1", col(|r| r.phi_j))
        .f64("phi_j_last", "1", col(|r| r.phi_j_last))
        .f64("p_max", "1", col(|r| r.p_max))
        .f64("c_star_max", "1", col(|r| r.c_star_max));
    for (q, phi) in SHEAR_PHI.iter().enumerate() {
        t = t.f64(
            &format!("eps_sj_{phi}"),
            "1",
            runs.iter()
                .map(|r| r.eps_sj.get(q).copied().unwrap_or(f64::NAN))
                .collect(),
        );
    }
    t.str("note", runs.iter().map(|r| r.note.clone()).collect())
}

/// The runs back from [`table`]'s Parquet (the report reads a bench's output directory).
pub fn runs_from_table(t: &Table) -> Result<Vec<LawRun>, String> {
    let e = |x: crate::pipeline::table::TableError| format!("rate_law.parquet: {x}");
    let f = |c: &str| t.get_f64(c).map_err(e);
    let (setting, seed, note) = (
        t.get_str("setting").map_err(e)?,
        t.get_u64("seed").map_err(e)?,
        t.get_str("note").map_err(e)?,
    );
    let (steps, iso, shear, secs) = (
        f("particle_steps")?,
        f("particle_steps_iso")?,
        f("particle_steps_shear")?,
        f("seconds")?,
    );
    let (pj, pjl, p, c) = (f("phi_j")?, f("phi_j_last")?, f("p_max")?, f("c_star_max")?);
    let eps: Vec<&[f64]> = SHEAR_PHI
        .iter()
        .map(|phi| f(&format!("eps_sj_{phi}")))
        .collect::<Result<_, _>>()?;
    Ok((0..t.rows())
        .map(|i| LawRun {
            knob: "rate-law",
            setting: setting[i].clone(),
            seed: seed[i],
            particle_steps: steps[i],
            particle_steps_iso: iso[i],
            particle_steps_shear: shear[i],
            seconds: secs[i],
            phi_j: pj[i],
            phi_j_last: pjl[i],
            p_max: p[i],
            c_star_max: c[i],
            eps_sj: eps.iter().map(|c| c[i]).collect(),
            note: note[i].clone(),
        })
        .collect())
}

/// The summary as a table of text: its column heads and one row per setting (the report's
/// section and the bench's own output print the same figures).
pub fn summary_rows(s: &[LawSummary]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut head: Vec<String> = [
        "setting",
        "seeds",
        "particle-steps",
        "cost",
        "of the cycles",
        "of the shears",
        "φ_J first cycle",
        &format!("φ_J cycle {CYCLES}"),
        "Δφ_J first, paired",
        &format!("Δφ_J cycle {CYCLES}, paired"),
    ]
    .iter()
    .map(|h| h.to_string())
    .collect();
    head.extend(SHEAR_PHI.iter().map(|phi| format!("ε_SJ({phi})")));
    head.push("verdict".into());
    let pm = |(m, sd): (f64, f64), digits: usize| {
        if sd.is_finite() {
            format!("{m:.digits$}\u{a0}±\u{a0}{sd:.digits$}")
        } else {
            format!("{m:.digits$}")
        }
    };
    // ×10⁻⁴, the tolerance's unit; the reference against itself is empty.
    let diff = |(m, se): (f64, f64)| {
        if m.is_finite() && se.is_finite() && (m != 0.0 || se != 0.0) {
            format!("{:+.1}\u{a0}±\u{a0}{:.1} ·10⁻⁴", m * 1e4, se * 1e4)
        } else {
            String::new()
        }
    };
    let rows = s
        .iter()
        .map(|x| {
            let mut r = vec![
                x.setting.clone(),
                x.seeds.to_string(),
                format!("{:.2e}", x.particle_steps),
                format!("{:.2}", x.cost_ratio),
                format!("{:.2}", x.cost_ratio_iso),
                format!("{:.2}", x.cost_ratio_shear),
                pm(x.phi_j, 5),
                pm(x.phi_j_last, 5),
                diff(x.paired_phi_j),
                diff(x.paired_phi_j_last),
            ];
            r.extend(x.eps_sj.iter().map(|e| {
                let jammed = if e.2 < x.seeds {
                    format!(" ({} of {} jammed)", e.2, x.seeds)
                } else {
                    String::new()
                };
                format!("{}{jammed}", pm((e.0, e.1), 3))
            }));
            r.push(x.verdict.clone());
            r
        })
        .collect();
    (head, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(setting: &str, seed: u64) -> LawRun {
        LawRun {
            knob: "rate-law",
            setting: setting.into(),
            seed,
            particle_steps: 1e9,
            particle_steps_iso: 5e8,
            particle_steps_shear: 5e8,
            seconds: 1.0,
            phi_j: 0.664,
            phi_j_last: 0.665,
            p_max: 1e-3,
            c_star_max: 6.0,
            eps_sj: vec![0.1, 0.05],
            note: String::new(),
        }
    }

    #[test]
    fn settings_summarise_apart_in_the_runs_order_with_the_reference_first() {
        // Labels no bench lists any more (a table from an older bench) stay apart.
        let runs: Vec<LawRun> = ["law B", "uniform 1e-5", "law A", "law B", "uniform 1e-5"]
            .iter()
            .zip(1..)
            .map(|(l, k)| run(l, k))
            .collect();
        let s = summarise(&runs);
        let names: Vec<&str> = s.iter().map(|x| x.setting.as_str()).collect();
        assert_eq!(names, ["uniform 1e-5", "law B", "law A"]);
        assert_eq!(s.iter().map(|x| x.seeds).collect::<Vec<_>>(), [2, 2, 1]);
    }
}
