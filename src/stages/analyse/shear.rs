//! analyse.shear: what a shear series says about shear jamming (§3.3–3.4, §5.1.3).
//!
//! Per half cycle h (h = 0 is the first loading, every later one begins at a reversal):
//! - the strain, counted from the half cycle's start, at which the state jams by three
//!   criteria: C* ≥ C₀ (= 6), f_NR ≥ the percolation threshold (0.82), and the strong-force
//!   network wrapping in all three directions (when the series records it), read as the
//!   first crossing or the crossing for good (`reading`; see `fit::crossing`);
//! - for h ≥ 1: whether the state resisted the reversal (C* never fell below C₀), else the
//!   reversal strain ε_SJ,R needed to re-jam;
//! - the relaxed saturation state at the half cycle's end (p, τ, τ/p, C*, f_NR, C, F_v, F_d).
//!
//! On the first loading it fits `eq:stressratioeqn` to τ/p (on the samples from the C*
//! shear-jamming point on, where p > 0 and the ratio means something) and `eq:fabriceqn` to
//! F_d (on the whole loading).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::Labels;
use crate::fit::crossing::{running_mean, Reading};
use crate::fit::relations::fit_approach;
use crate::fit::{mean_sd, names, FitResult};
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;

pub static KIND: StageKind = StageKind {
    name: "analyse.shear",
    inputs: &["series"],
    params: normalise::<AnalyseShear>,
    run: analyse_shear,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyseShear {
    #[serde(default)]
    pub labels: Labels,
    /// C₀: the C* criterion's threshold (the scene's `c0`, default `names::C0`).
    #[serde(default = "crate::fit::names::c0")]
    pub c0: f64,
    /// The f_NR criterion's threshold (the scene's `fnr_threshold`, default
    /// `names::FNR_THRESHOLD`).
    #[serde(default = "crate::fit::names::fnr_threshold")]
    pub fnr_threshold: f64,
    /// Half-width of the running mean over samples before a crossing is looked for.
    #[serde(default = "smooth")]
    pub smooth: usize,
    /// How ε_SJ is read off the smoothed signal: `first` (the first crossing: "a transition
    /// in C* from below to above its isostatic limit", §3.3) or `for_good` (the crossing
    /// after which it stays above). `memjam bench criteria` on the converged scene: the first
    /// crossing scatters least about the master curve and between seeds (README).
    #[serde(default = "first")]
    pub reading: Reading,
    /// Minimum number of samples for a growth fit.
    #[serde(default = "min_points")]
    pub min_points: usize,
}

fn first() -> Reading {
    Reading::First
}
fn smooth() -> usize {
    2
}
fn min_points() -> usize {
    8
}

impl Params for AnalyseShear {
    fn check(&self) -> Result<(), String> {
        names::check_thresholds(self.c0, self.fnr_threshold)?;
        if self.smooth > 50 {
            return Err(format!("smooth = {} samples is more than 50", self.smooth));
        }
        if self.min_points < 4 {
            return Err(format!(
                "min_points = {} must be at least 4",
                self.min_points
            ));
        }
        Ok(())
    }
}

struct Half {
    cycle: u64,
    branch: i64,
    start: f64,
    /// Smoothed C* ≥ C₀ at every sample.
    throughout: bool,
    cstar: Option<f64>,
    fnr: Option<f64>,
    perc: Option<f64>,
}

fn nan(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

pub(super) fn analyse_shear(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let a: AnalyseShear = parse(v)?;
    let t = ctx.input_table("series", "series")?;
    let sat = ctx.input_table("series", "saturation")?;
    let s = Series::read(&t)?;
    if s.eps.is_empty() {
        return Err(StageError::Input("the shear series is empty".into()));
    }
    let halves = split_halves(s.cycle, s.branch);
    let out = crossings(&a, &s, &halves);
    let n = out.len();
    // Saturation rows are one per half cycle, in the same order.
    if sat.rows() != n {
        return Err(StageError::Input(format!(
            "{} saturation states for {n} half cycles",
            sat.rows()
        )));
    }
    let resisted: Vec<bool> = out
        .iter()
        .enumerate()
        .map(|(h, x)| h > 0 && x.throughout)
        .collect();
    let phi0 = s.phi[0];
    ctx.write_table("halves", &halves_table(&a, &out, phi0, &resisted, &sat)?)?;
    // Reversals: the strain to re-jam, over those that unjammed and re-jammed.
    let rev: Vec<f64> = out
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(h, _)| !resisted[*h])
        .filter_map(|(_, x)| x.cstar)
        .collect();
    let growth = first_loading_growth(&a, &s, &halves[0].2, out[0].cstar);
    let summary = summary_table(&a, &out, phi0, &resisted, &rev, &growth);
    ctx.write_table("summary", &summary)
}

/// The columns of the shear series this analysis reads.
struct Series<'t> {
    eps: &'t [f64],
    phi: &'t [f64],
    cycle: &'t [u64],
    branch: &'t [i64],
    /// C* with "no non-rattlers" (NaN) read as 0: undefined, and certainly below C₀.
    c_star: Vec<f64>,
    f_nr: &'t [f64],
    ratio: &'t [f64],
    fd: &'t [f64],
    p: &'t [f64],
    /// 1 where the strong network wraps in all three directions (when recorded).
    wrapped: Option<Vec<f64>>,
}

impl<'t> Series<'t> {
    fn read(t: &'t Table) -> Result<Series<'t>, StageError> {
        let c_star = t.get_f64("c_star")?;
        let wrapped = t.get_str("class").ok().map(|cl| {
            cl.iter()
                .map(|c| f64::from(u8::from(c.starts_with("shear_jammed"))))
                .collect()
        });
        Ok(Series {
            eps: t.get_f64("eps_d")?,
            phi: t.get_f64("phi")?,
            cycle: t.get_u64("cycle")?,
            branch: t.get_i64("branch")?,
            c_star: c_star
                .iter()
                .map(|&c| if c.is_nan() { 0.0 } else { c })
                .collect(),
            f_nr: t.get_f64("f_nr")?,
            ratio: t.get_f64("tau_over_p")?,
            fd: t.get_f64("fd")?,
            p: t.get_f64("p")?,
            wrapped,
        })
    }
}

/// Half cycles in series order: (cycle, branch, the samples' indices).
fn split_halves(cycle: &[u64], branch: &[i64]) -> Vec<(u64, i64, Vec<usize>)> {
    let mut halves: Vec<(u64, i64, Vec<usize>)> = Vec::new();
    for k in 0..cycle.len() {
        match halves.last_mut() {
            Some(h) if h.0 == cycle[k] && h.1 == branch[k] => h.2.push(k),
            _ => halves.push((cycle[k], branch[k], vec![k])),
        }
    }
    halves
}

/// Each half cycle's jamming strains by the three criteria, counted from its start (where
/// the previous one ended).
fn crossings(a: &AnalyseShear, s: &Series, halves: &[(u64, i64, Vec<usize>)]) -> Vec<Half> {
    let mut out: Vec<Half> = Vec::new();
    let mut origin = s.eps[0];
    for (h, (cy, br, idx)) in halves.iter().enumerate() {
        let reversal = h > 0;
        let x: Vec<f64> = idx.iter().map(|&k| (s.eps[k] - origin).abs()).collect();
        let sel = |v: &[f64]| idx.iter().map(|&k| v[k]).collect::<Vec<f64>>();
        let cs = sel(&s.c_star);
        out.push(Half {
            cycle: *cy,
            branch: *br,
            start: origin,
            throughout: running_mean(&cs, a.smooth).iter().all(|&c| c >= a.c0),
            cstar: a.reading.crossing(&x, &cs, a.c0, a.smooth, reversal),
            fnr: a
                .reading
                .crossing(&x, &sel(s.f_nr), a.fnr_threshold, a.smooth, reversal),
            perc: s
                .wrapped
                .as_ref()
                .and_then(|w| a.reading.crossing(&x, &sel(w), 0.5, a.smooth, reversal)),
        });
        origin = s.eps[*idx.last().expect("non-empty")];
    }
    out
}

/// One row per half cycle: its crossings and its relaxed saturation state.
fn halves_table(
    a: &AnalyseShear,
    out: &[Half],
    phi0: f64,
    resisted: &[bool],
    sat: &Table,
) -> Result<Table, StageError> {
    let n = out.len();
    let sat_col = |name: &str| -> Result<Vec<f64>, StageError> { Ok(sat.get_f64(name)?.to_vec()) };
    let relaxed = sat
        .get_bool("relaxed")
        .map(|v| v.to_vec())
        .unwrap_or(vec![false; n]);
    let t = Table::new()
        .u64("seed", "1", a.labels.seed_col(n))
        .f64("phi_max", "1", a.labels.phi_max_col(n))
        .f64("phi", "1", vec![phi0; n])
        .u64("half", "1", (0..n as u64).collect())
        .u64("cycle", "1", out.iter().map(|h| h.cycle).collect())
        .i64("branch", "1", out.iter().map(|h| h.branch).collect())
        .f64("eps_start", "1", out.iter().map(|h| h.start).collect())
        .f64(
            "eps_sj_cstar",
            "1",
            out.iter().map(|h| nan(h.cstar)).collect(),
        )
        .f64("eps_sj_fnr", "1", out.iter().map(|h| nan(h.fnr)).collect())
        .f64(
            "eps_sj_perc",
            "1",
            out.iter().map(|h| nan(h.perc)).collect(),
        )
        .bool("resisted", resisted.to_vec())
        .f64("sat_p", "1", sat_col("p")?)
        .f64("sat_tau", "1", sat_col("tau")?)
        .f64("sat_ratio", "1", sat_col("tau_over_p")?)
        .f64("sat_c_star", "1", sat_col("c_star")?)
        .f64("sat_f_nr", "1", sat_col("f_nr")?)
        .f64("sat_c", "1", sat_col("c")?)
        .f64("sat_fv", "1", sat_col("fv")?)
        .f64("sat_fd", "1", sat_col("fd")?)
        .bool("sat_relaxed", relaxed);
    Ok(columns::describe(
        t,
        &[
            ("cycle", "shear cycle of the half cycle, 1-based"),
            ("branch", "+1 towards +amplitude, -1 towards -amplitude"),
            (
                "eps_start",
                "eps_d at the half cycle's start (the strains of this row are counted from it)",
            ),
            (
                "resisted",
                "whether C* stayed >= C0 through the half cycle (a reversal it resisted)",
            ),
            ("sat_p", "p of the relaxed state at the half cycle's end"),
            (
                "sat_tau",
                "tau of the relaxed state at the half cycle's end",
            ),
            (
                "sat_ratio",
                "tau/p of the relaxed state at the half cycle's end",
            ),
            (
                "sat_c_star",
                "C* of the relaxed state at the half cycle's end",
            ),
            (
                "sat_f_nr",
                "f_NR of the relaxed state at the half cycle's end",
            ),
            ("sat_c", "C of the relaxed state at the half cycle's end"),
            (
                "sat_fv",
                "isotropic fabric of the relaxed state at the half cycle's end",
            ),
            (
                "sat_fd",
                "deviatoric fabric of the relaxed state at the half cycle's end",
            ),
            (
                "sat_relaxed",
                "whether that relaxation became calm before its step limit",
            ),
        ],
    ))
}

/// The growth fits of the first loading: τ/p from the C* shear-jamming point `from` on
/// (where p > 0), F_d over the whole loading (its sign follows the loading direction; the
/// first loading is positive).
struct Growth {
    ratio: Result<FitResult, String>,
    fd: Result<FitResult, String>,
}

fn first_loading_growth(
    a: &AnalyseShear,
    s: &Series,
    first: &[usize],
    from: Option<f64>,
) -> Growth {
    let x0: Vec<f64> = first.iter().map(|&k| (s.eps[k] - s.eps[0]).abs()).collect();
    let from = from.unwrap_or(f64::INFINITY);
    let jammed: Vec<usize> = (0..first.len())
        .filter(|&i| x0[i] >= from && s.p[first[i]] > 0.0 && s.ratio[first[i]].is_finite())
        .collect();
    let growth = |pts: &[usize], v: &[f64]| -> Result<FitResult, String> {
        if pts.len() < a.min_points {
            return Err(format!(
                "{} samples (at least {} needed)",
                pts.len(),
                a.min_points
            ));
        }
        let e: Vec<f64> = pts.iter().map(|&i| x0[i]).collect();
        let q: Vec<f64> = pts.iter().map(|&i| v[first[i]]).collect();
        fit_approach(&e, &q).map_err(|e| e.to_string())
    };
    let all: Vec<usize> = (0..first.len()).collect();
    Growth {
        ratio: growth(&jammed, s.ratio),
        fd: growth(&all, s.fd),
    }
}

/// The experiment in one row: the first loading's crossings and growth, the reversals.
fn summary_table(
    a: &AnalyseShear,
    out: &[Half],
    phi0: f64,
    resisted: &[bool],
    rev: &[f64],
    g: &Growth,
) -> Table {
    let n = out.len();
    let (rev_mean, rev_sd) = mean_sd(rev);
    let val = |g: &Result<FitResult, String>, k: usize, se: bool| match g {
        Ok(f) if se => f.stderr[k],
        Ok(f) => f.theta[k],
        Err(_) => f64::NAN,
    };
    let err = |g: &Result<FitResult, String>| g.as_ref().err().cloned().unwrap_or_default();
    let (g_ratio, g_fd) = (&g.ratio, &g.fd);
    let t = Table::new()
        .u64("seed", "1", a.labels.seed_col(1))
        .f64("phi_max", "1", a.labels.phi_max_col(1))
        .f64("phi", "1", vec![phi0])
        .bool("jammed_initially", vec![out[0].throughout])
        .f64("eps_sj_cstar", "1", vec![nan(out[0].cstar)])
        .f64("eps_sj_fnr", "1", vec![nan(out[0].fnr)])
        .f64("eps_sj_perc", "1", vec![nan(out[0].perc)])
        .u64("reversals", "1", vec![(n - 1) as u64])
        .u64(
            "resisted",
            "1",
            vec![resisted.iter().filter(|r| **r).count() as u64],
        )
        .u64("rejammed", "1", vec![rev.len() as u64])
        .f64("eps_sj_r", "1", vec![rev_mean])
        .f64("eps_sj_r_sd", "1", vec![rev_sd])
        .f64("ratio_max", "1", vec![val(g_ratio, 0, false)])
        .f64("ratio_max_se", "1", vec![val(g_ratio, 0, true)])
        .f64("ratio_0", "1", vec![val(g_ratio, 1, false)])
        .f64("beta_s", "1", vec![val(g_ratio, 2, false)])
        .f64("beta_s_se", "1", vec![val(g_ratio, 2, true)])
        .str("ratio_error", vec![err(g_ratio)])
        .f64("fd_max", "1", vec![val(g_fd, 0, false)])
        .f64("fd_max_se", "1", vec![val(g_fd, 0, true)])
        .f64("fd_0", "1", vec![val(g_fd, 1, false)])
        .f64("beta_f", "1", vec![val(g_fd, 2, false)])
        .f64("beta_f_se", "1", vec![val(g_fd, 2, true)])
        .str("fd_error", vec![err(g_fd)]);
    columns::describe(
        t,
        &[
            ("phi", "volume fraction of the sheared state"),
            (
                "jammed_initially",
                "whether C* >= C0 throughout the first loading (jammed before shear)",
            ),
            ("reversals", "number of reversals sheared through"),
            (
                "resisted",
                "reversals the state resisted (C* never below C0)",
            ),
            ("rejammed", "reversals after which the state re-jammed"),
            (
                "eps_sj_r",
                "mean strain after a reversal until the state re-jams",
            ),
            (
                "eps_sj_r_sd",
                "standard deviation of that strain over the reversals",
            ),
            (
                "ratio_max",
                "(tau/p)_max of eq:stressratioeqn on the first loading",
            ),
            ("ratio_max_se", "standard error of ratio_max"),
            ("ratio_0", "(tau/p) at the fit's start"),
            ("beta_s", "growth rate beta_s of eq:stressratioeqn"),
            ("beta_s_se", "standard error of beta_s"),
            (
                "ratio_error",
                "why the tau/p fit is missing (empty when there is one)",
            ),
            ("fd_max", "F_d,max of eq:fabriceqn on the first loading"),
            ("fd_max_se", "standard error of fd_max"),
            ("fd_0", "F_d at the fit's start"),
            ("beta_f", "growth rate beta_F of eq:fabriceqn"),
            ("beta_f_se", "standard error of beta_f"),
            (
                "fd_error",
                "why the F_d fit is missing (empty when there is one)",
            ),
        ],
    )
}
