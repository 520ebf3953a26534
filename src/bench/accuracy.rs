//! `memjam bench accuracy`: run time against error for the study's isotropic protocol.
//!
//! One over-compression cycle φ_t → 0.82 → φ_t (the protocol behind Fig. 1a and Table 1),
//! run as a small scene through the ordinary pipeline (so the bench measures the code the
//! study runs, and a second bench run is a cache hit), varying one knob at a time around a
//! reference: dt/t_c, the peak rate ε̇·t_c, N (with seeds at each N), the rate profile, and
//! the Verlet skin (cost only: results must not change at all). Outputs per run: φ_J of the
//! unloading branch (eq:pstar), p and C* at φ_max, and ε_SJ (C* criterion) of the cycled
//! packing relaxed at φ = [`PHI_SJ`] and sheared once to ε_d = [`SHEAR_AMPLITUDE`]; their errors against
//! the knob's most converged run; wall time and particle-steps of the runs that computed them.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

use crate::pipeline::events::{read_all, EventKind, EventLog};
use crate::pipeline::plan::Plan;
use crate::pipeline::run::{run, RunOptions, RunSummary};
use crate::pipeline::store::Store;
use crate::pipeline::table::Table;
use crate::report::plot::{Figure, Mark, Panel, Series};

/// The volume fraction of the shear-jamming run: between φ_c (0.656 at N = 1000) and the
/// first-cycle φ_J of the settings (0.6609 at the reference, 0.6645 at the slowest rate),
/// so that the state is unjammed and jams under shear. Measured at the reference: φ = 0.659
/// jams only at ε_d = 0.45, φ = 0.66 at 0.18.
pub const PHI_SJ: f64 = 0.66;

/// How far the shear goes (quick.toml's amplitude). Measured: to ε_d = 1 the "for good"
/// crossing lands anywhere in 0.5…1 (C* of the sheared state hovers near C₀ = 6 in the
/// elongated box), so the longer window only adds noise.
pub const SHEAR_AMPLITUDE: f64 = 0.5;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Setting {
    /// The knob varied (`reference` for the reference itself).
    pub knob: &'static str,
    pub n: usize,
    pub seed: u64,
    pub dt_over_tc: f64,
    pub rate_tc: f64,
    /// Peak ε̇·t_c of the shear: half the isotropic rate (quick.toml's ratio), so that the
    /// rate knob slows both.
    pub shear_rate_tc: f64,
    pub profile: &'static str,
    pub skin: f64,
}

impl Setting {
    pub fn reference() -> Setting {
        Setting {
            knob: "reference",
            n: 1000,
            seed: 1,
            dt_over_tc: 0.02,
            rate_tc: 1e-4,
            shear_rate_tc: 5e-5,
            profile: "cosine",
            skin: 0.1,
        }
    }

    /// The knob's value, as a number for tables and plots.
    pub fn value(&self) -> f64 {
        match self.knob {
            "dt" => self.dt_over_tc,
            "rate" => self.rate_tc,
            "n" => self.n as f64,
            "profile" => f64::from(u8::from(self.profile == "cosine")),
            "skin" => self.skin,
            _ => 0.0,
        }
    }

    fn scene(&self) -> String {
        format!(
            "[pipeline]\nname = \"bench-accuracy\"\ntargets = [\"analysis\"]\n\n[scene]\nn = {}\nseeds = [{}]\nrate_tc = {:e}\nprepare_rate_tc = 1e-3\nprofile = \"{}\"\nphi_max = [0.82]\ncycles = 1\nmaterial = {{ dt_over_tc = {:e} }}\nengine = {{ skin = {:e} }}\n{}",
            self.n, self.seed, self.rate_tc, self.profile, self.dt_over_tc, self.skin,
            self.shear_scene()
        )
    }

    /// The shear-jamming run: quick.toml's relaxation before the shear; the saturation
    /// state (not measured here) gets one relaxation step.
    fn shear_scene(&self) -> String {
        format!(
            "relax = {{ ke_tol = 1e-10, max_steps = 60000, check_every = 1000 }}\nshear = [{{ phi_max = 0.82, phi = [{PHI_SJ}] }}]\nshear_rate_tc = {:e}\nshear_amplitude = {SHEAR_AMPLITUDE:?}\nshear_loading_only = true\nshear_relax = {{ ke_tol = 1e-9, max_steps = 1, check_every = 1 }}\n",
            self.shear_rate_tc
        )
    }
}

/// The sweeps: each knob around the reference, cheapest first within a knob.
pub fn settings(seeds: u64) -> Vec<Setting> {
    let r = Setting::reference();
    let mut v = vec![r.clone()];
    for dt in [0.1, 0.05, 0.01] {
        v.push(Setting {
            knob: "dt",
            dt_over_tc: dt,
            ..r.clone()
        });
    }
    for rate in [1e-3, 3e-4, 3e-5, 1e-5] {
        v.push(Setting {
            knob: "rate",
            rate_tc: rate,
            shear_rate_tc: rate / 2.0,
            ..r.clone()
        });
    }
    v.push(Setting {
        knob: "profile",
        profile: "constant",
        ..r.clone()
    });
    for skin in [0.05, 0.2, 0.4] {
        v.push(Setting {
            knob: "skin",
            skin,
            ..r.clone()
        });
    }
    for n in [300, 500, 1000, 2000, 4000] {
        for seed in 1..=seeds {
            if n == r.n && seed == r.seed {
                continue;
            }
            v.push(Setting {
                knob: "n",
                n,
                seed,
                ..r.clone()
            });
        }
    }
    v
}

#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub setting: Setting,
    pub phi_j: f64,
    pub p_max: f64,
    pub c_star_max: f64,
    /// ε_SJ by the C* criterion at φ = PHI_SJ (0 when the state was jammed already, NaN when
    /// it did not jam within ε_d = SHEAR_AMPLITUDE).
    pub eps_sj: f64,
    pub seconds: f64,
    pub particle_steps: f64,
    /// Errors against the knob's most converged run (NaN for that run itself).
    pub err_phi_j: f64,
    pub err_p: f64,
    pub err_c_star: f64,
    pub err_eps_sj: f64,
    pub skipped: Option<String>,
    /// Why an output is undefined (e.g. the eq:pstar fit of the branch failed).
    pub note: String,
}

/// Runs a bench scene through the ordinary pipeline into `store` (cached like any run); an
/// error names every stage that failed or did not run.
pub(super) fn run_scene(
    file: &str,
    text: &str,
    store: &Store,
    log: &EventLog,
) -> Result<RunSummary, String> {
    let plan =
        Plan::parse(Path::new(file), text, &crate::stages::Stages).map_err(|e| e.to_string())?;
    let code_hash = |k: &str| crate::stages::code_hash(k);
    let summary = run(&plan, store, log, &code_hash, &RunOptions::default())?;
    if summary.ok() {
        Ok(summary)
    } else {
        Err(format!(
            "{file}: the run failed: {}",
            summary.problems().join("; ")
        ))
    }
}

/// A stored object's table, checked against its manifest.
pub(super) fn stored_table(store: &Store, key: &str, table: &str) -> Result<Table, String> {
    let bytes = store
        .read_file(key, &format!("{table}.parquet"))
        .map_err(|e| e.to_string())?;
    Table::from_parquet(&bytes).map_err(|e| e.to_string())
}

/// Runs one setting into `store`; its outputs and the cost of the runs that computed them.
/// The errors are left NaN: they need the other settings.
fn measure(s: &Setting, store: &Store, log: &EventLog) -> Result<Outcome, String> {
    let summary = run_scene("bench-accuracy.toml", &s.scene(), store, log)?;
    let key_of = |kind: &str| {
        summary
            .results
            .iter()
            .find(|r| r.kind == kind)
            .and_then(|r| r.key.clone())
    };
    let (comp, ana, ana_shear) = (
        key_of("overcompress").ok_or("no overcompress")?,
        key_of("analyse.iso").ok_or("no analyse")?,
        key_of("analyse.shear").ok_or("no analyse.shear")?,
    );
    let read = |key: &str, t: &str| stored_table(store, key, t);
    let pj = read(&ana, "phi_j")?;
    let (cy, ok, v) = (
        pj.get_u64("cycle").map_err(|e| e.to_string())?,
        pj.get_bool("converged").map_err(|e| e.to_string())?,
        pj.get_f64("phi_j").map_err(|e| e.to_string())?,
    );
    let phi_j = (0..pj.rows())
        .find(|&i| cy[i] == 1 && ok[i])
        .map_or(f64::NAN, |i| v[i]);
    let why = pj.get_str("error").map_err(|e| e.to_string())?;
    let mut note = (0..pj.rows())
        .find(|&i| cy[i] == 1 && !why[i].is_empty())
        .map(|i| format!("φ_J: {}", why[i]))
        .unwrap_or_default();
    let series = read(&comp, "series")?;
    let phi = series.get_f64("phi").map_err(|e| e.to_string())?;
    let top = (0..phi.len())
        .max_by(|&a, &b| phi[a].total_cmp(&phi[b]))
        .ok_or("empty series")?;
    let p = series.get_f64("p").map_err(|e| e.to_string())?[top];
    let c = series.get_f64("c_star").map_err(|e| e.to_string())?[top];
    let sj = read(&ana_shear, "summary")?;
    let initially = sj.get_bool("jammed_initially").map_err(|e| e.to_string())?[0];
    let eps_sj = if initially {
        note.push_str(&format!(" ε_SJ: jammed at φ = {PHI_SJ} before the shear"));
        0.0
    } else {
        let e = sj.get_f64("eps_sj_cstar").map_err(|e| e.to_string())?[0];
        if !e.is_finite() {
            note.push_str(&format!(
                " ε_SJ: did not jam for good at φ = {PHI_SJ} within ε_d = {SHEAR_AMPLITUDE}"
            ));
        }
        e
    };
    // Cost: the runs that computed every object of the scene (maybe earlier).
    let (mut secs, mut work) = (0.0, 0.0);
    let ev = read_all(store, &mut |_| {});
    for r in &summary.results {
        if let Some(e) = ev
            .iter()
            .rev()
            .find(|e| e.event == EventKind::Finished && Some(&e.key) == r.key.as_ref())
        {
            secs += e.seconds.unwrap_or(0.0);
            work += e.work.unwrap_or(0.0);
        }
    }
    Ok(Outcome {
        setting: s.clone(),
        phi_j,
        p_max: p,
        c_star_max: c,
        eps_sj,
        seconds: secs,
        particle_steps: work,
        err_phi_j: f64::NAN,
        err_p: f64::NAN,
        err_c_star: f64::NAN,
        err_eps_sj: f64::NAN,
        skipped: None,
        note: note.trim().to_string(),
    })
}

/// The most converged value of each knob: smallest dt, slowest rate, largest N (seed mean),
/// the cosine profile, and the reference skin.
fn references(out: &[Outcome]) -> BTreeMap<&'static str, [f64; 4]> {
    let ran: Vec<&Outcome> = out.iter().filter(|o| o.skipped.is_none()).collect();
    let reference = ran.iter().find(|o| o.setting.knob == "reference");
    let mut m = BTreeMap::new();
    for knob in ["dt", "rate", "n", "profile", "skin"] {
        let fam: Vec<&&Outcome> = ran
            .iter()
            .filter(|o| o.setting.knob == knob || o.setting.knob == "reference")
            .collect();
        let best = match knob {
            "dt" => fam
                .iter()
                .min_by(|a, b| a.setting.dt_over_tc.total_cmp(&b.setting.dt_over_tc))
                .map(|o| o.values()),
            "rate" => fam
                .iter()
                .min_by(|a, b| a.setting.rate_tc.total_cmp(&b.setting.rate_tc))
                .map(|o| o.values()),
            "n" => {
                let top = fam.iter().map(|o| o.setting.n).max();
                let at: Vec<&&&Outcome> = fam.iter().filter(|o| Some(o.setting.n) == top).collect();
                (!at.is_empty()).then(|| {
                    let k = at.len() as f64;
                    std::array::from_fn(|q| at.iter().map(|o| o.values()[q]).sum::<f64>() / k)
                })
            }
            _ => reference.map(|o| o.values()),
        };
        if let Some(b) = best {
            m.insert(knob, b);
        }
    }
    m
}

pub struct Options {
    pub budget_minutes: f64,
    pub seeds: u64,
    /// Engine throughput per core used to estimate what fits the budget.
    pub throughput: f64,
    /// Only this knob's settings (and the reference).
    pub knob: Option<String>,
}

impl Outcome {
    /// The measured outputs: φ_J, p(φ_max), C*(φ_max), ε_SJ.
    fn values(&self) -> [f64; 4] {
        [self.phi_j, self.p_max, self.c_star_max, self.eps_sj]
    }
}

/// Runs the sweeps (until the budget is spent), computes the errors.
pub fn sweep(
    store: &Store,
    opts: &Options,
    progress: &mut dyn FnMut(&Outcome),
) -> Result<Vec<Outcome>, String> {
    let log = EventLog::create(store).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut spent = 0.0;
    let cores = crate::pipeline::run::cores() as f64;
    let chosen = settings(opts.seeds).into_iter().filter(|s| {
        opts.knob
            .as_deref()
            .is_none_or(|k| s.knob == k || s.knob == "reference")
    });
    for s in chosen {
        // The cost model: one cycle's steps ∝ N / (rate · dt), scaled from the reference run.
        let estimate = out.first().map_or(0.0, |r: &Outcome| {
            let base = r.setting.n as f64 / (r.setting.rate_tc * r.setting.dt_over_tc);
            r.particle_steps * (s.n as f64 / (s.rate_tc * s.dt_over_tc))
                / base
                / (opts.throughput * cores)
        });
        let o = if spent + estimate > opts.budget_minutes * 60.0 {
            Outcome {
                setting: s.clone(),
                phi_j: f64::NAN,
                p_max: f64::NAN,
                c_star_max: f64::NAN,
                eps_sj: f64::NAN,
                seconds: f64::NAN,
                particle_steps: f64::NAN,
                err_phi_j: f64::NAN,
                err_p: f64::NAN,
                err_c_star: f64::NAN,
                err_eps_sj: f64::NAN,
                skipped: Some(format!("over the budget (≈ {:.0} s more)", estimate)),
                note: String::new(),
            }
        } else {
            let t0 = std::time::Instant::now();
            let m = measure(&s, store, &log)?;
            spent += t0.elapsed().as_secs_f64();
            m
        };
        progress(&o);
        out.push(o);
    }
    let refs = references(&out);
    for o in out.iter_mut().filter(|o| o.skipped.is_none()) {
        let knob = o.setting.knob;
        // The reference run belongs to every family; its row carries the dt family's error.
        let fam = if knob == "reference" { "dt" } else { knob };
        if let Some(&[pj, p, c, e]) = refs.get(fam) {
            o.err_phi_j = (o.phi_j - pj).abs();
            o.err_p = ((o.p_max - p) / p).abs();
            o.err_c_star = (o.c_star_max - c).abs();
            o.err_eps_sj = (o.eps_sj - e).abs();
        }
    }
    Ok(out)
}

pub fn table(out: &[Outcome]) -> Table {
    let col = |f: fn(&Outcome) -> f64| out.iter().map(f).collect::<Vec<f64>>();
    Table::new()
        .str(
            "knob",
            out.iter().map(|o| o.setting.knob.to_string()).collect(),
        )
        .u64("n", "1", out.iter().map(|o| o.setting.n as u64).collect())
        .u64("seed", "1", out.iter().map(|o| o.setting.seed).collect())
        .f64("dt_over_tc", "1", col(|o| o.setting.dt_over_tc))
        .f64("rate_tc", "1", col(|o| o.setting.rate_tc))
        .f64("shear_rate_tc", "1", col(|o| o.setting.shear_rate_tc))
        .str(
            "profile",
            out.iter().map(|o| o.setting.profile.to_string()).collect(),
        )
        .f64("skin", "1", col(|o| o.setting.skin))
        .f64("phi_j", "1", col(|o| o.phi_j))
        .f64("p_max", "1", col(|o| o.p_max))
        .f64("c_star_max", "1", col(|o| o.c_star_max))
        .f64("eps_sj", "1", col(|o| o.eps_sj))
        .f64("seconds", "s", col(|o| o.seconds))
        .f64("particle_steps", "1", col(|o| o.particle_steps))
        .f64("err_phi_j", "1", col(|o| o.err_phi_j))
        .f64("err_p_rel", "1", col(|o| o.err_p))
        .f64("err_c_star", "1", col(|o| o.err_c_star))
        .f64("err_eps_sj", "1", col(|o| o.err_eps_sj))
        .str(
            "skipped",
            out.iter()
                .map(|o| o.skipped.clone().unwrap_or_default())
                .collect(),
        )
        .str("note", out.iter().map(|o| o.note.clone()).collect())
}

/// Mean and sample standard deviation of each output over the seeds at one N (finite
/// values only: a run whose φ_J did not fit or that did not shear-jam is left out).
#[derive(Clone, Debug, Serialize)]
pub struct Spread {
    pub n: usize,
    /// Seeds with a finite value, per output (φ_J, p, C*, ε_SJ).
    pub seeds: [usize; 4],
    pub mean: [f64; 4],
    pub sd: [f64; 4],
}

/// The seed spread at every N of the N sweep (the reference run is seed 1 at its N).
pub fn seed_spread(out: &[Outcome]) -> Vec<Spread> {
    let mut by_n: BTreeMap<usize, Vec<[f64; 4]>> = BTreeMap::new();
    for o in out
        .iter()
        .filter(|o| o.skipped.is_none() && (o.setting.knob == "n" || o.setting.knob == "reference"))
    {
        by_n.entry(o.setting.n).or_default().push(o.values());
    }
    by_n.into_iter()
        .filter(|(_, v)| v.len() > 1)
        .map(|(n, v)| {
            let mut s = Spread {
                n,
                seeds: [0; 4],
                mean: [f64::NAN; 4],
                sd: [f64::NAN; 4],
            };
            for q in 0..4 {
                let x: Vec<f64> = v.iter().map(|r| r[q]).filter(|x| x.is_finite()).collect();
                s.seeds[q] = x.len();
                if x.len() > 1 {
                    let m = x.iter().sum::<f64>() / x.len() as f64;
                    s.mean[q] = m;
                    s.sd[q] = (x.iter().map(|y| (y - m).powi(2)).sum::<f64>()
                        / (x.len() - 1) as f64)
                        .sqrt();
                }
            }
            s
        })
        .collect()
}

/// One measured output of a run.
type Output = fn(&Outcome) -> f64;

/// Points not beaten in both cost and error by another (the Pareto front), by cost.
pub fn pareto(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in v {
        if front.last().is_none_or(|l| p.1 < l.1) {
            front.push(p);
        }
    }
    front
}

/// Error against particle-steps per output, one series per knob, with the Pareto front.
pub fn figure(out: &[Outcome]) -> Figure {
    let outputs: [(&str, Output); 4] = [
        ("|Δφ_J|", |o| o.err_phi_j),
        ("|Δp|/p at φ_max", |o| o.err_p),
        ("|ΔC*| at φ_max", |o| o.err_c_star),
        ("|Δε_SJ| at φ = 0.66", |o| o.err_eps_sj),
    ];
    let marks = [
        Mark::Circle,
        Mark::Square,
        Mark::Triangle,
        Mark::Cross,
        Mark::Circle,
    ];
    let mut panels = Vec::new();
    for (name, f) in outputs {
        let mut p = Panel::new(name, "particle-steps", name).log_x().log_y();
        let mut all = Vec::new();
        for (k, knob) in ["dt", "rate", "n", "profile", "skin"].iter().enumerate() {
            // The reference run belongs to every knob's family.
            let pts: Vec<(f64, f64)> = out
                .iter()
                .filter(|o| {
                    o.setting.knob == *knob || (o.setting.knob == "reference" && *knob != "skin")
                })
                .map(|o| (o.particle_steps, f(o)))
                .collect();
            all.extend(pts.iter().copied());
            p.push(Series::new(*knob, pts, marks[k], k).size(4));
        }
        p.push(Series::new(
            "Pareto front",
            pareto(&all.into_iter().filter(|q| q.1 > 0.0).collect::<Vec<_>>()),
            Mark::Dashed,
            7,
        ));
        panels.push(p);
    }
    Figure {
        id: "accuracy".into(),
        title: "Run time against error".into(),
        caption: "One over-compression cycle to φ_max = 0.82, then a shear to ε_d = 0.5 at φ = 0.66 (ε_SJ); each knob varied around N = 1000, dt = t_c/50, ε̇·t_c = 1e-4 (shear 5e-5), cosine, skin 0.1; errors against the knob's most converged run.".into(),
        panels,
        cols: 2,
    }
}

/// For each output and tolerance: the cheapest setting within it, per knob. For N the
/// error is that of the seed mean at each N (single runs differ by realisation noise).
pub fn cheapest(out: &[Outcome], tol: [f64; 4]) -> Vec<String> {
    let mut lines = Vec::new();
    let outputs: [(&str, f64, Output, Output); 4] = [
        ("φ_J", tol[0], |o| o.err_phi_j, |o| o.phi_j),
        ("p(φ_max) (relative)", tol[1], |o| o.err_p, |o| o.p_max),
        ("C*(φ_max)", tol[2], |o| o.err_c_star, |o| o.c_star_max),
        ("ε_SJ(φ = 0.66)", tol[3], |o| o.err_eps_sj, |o| o.eps_sj),
    ];
    let refs = references(out);
    for (q, (name, t, err, val)) in outputs.into_iter().enumerate() {
        for knob in ["dt", "rate"] {
            let best = out
                .iter()
                // The knob's most converged run has error 0 by definition: it does not count.
                .filter(|o| {
                    o.setting.knob == knob && err(o).is_finite() && err(o) > 0.0 && err(o) <= t
                })
                .min_by(|a, b| a.particle_steps.total_cmp(&b.particle_steps));
            lines.push(match best {
                Some(o) => format!(
                    "{name} within {t:e}: cheapest {knob} = {} ({:.2e} particle-steps, error {:.2e})",
                    o.setting.value(),
                    o.particle_steps,
                    err(o)
                ),
                None => format!("{name} within {t:e}: no {knob} setting but the most converged meets it: not converged in {knob}"),
            });
        }
        // N: the seed mean at each N against the mean at the largest N.
        let Some(r) = refs.get("n") else {
            continue;
        };
        let reference = r[q];
        let mut by_n: BTreeMap<usize, (Vec<f64>, f64)> = BTreeMap::new();
        for o in out.iter().filter(|o| {
            o.skipped.is_none() && (o.setting.knob == "n" || o.setting.knob == "reference")
        }) {
            let e = by_n.entry(o.setting.n).or_default();
            e.0.push(val(o));
            e.1 = e.1.max(o.particle_steps);
        }
        let top = by_n.keys().max().copied();
        let pick = by_n.iter().filter(|(n, _)| Some(**n) != top).find_map(|(n, (v, cost))| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let e = if q == 1 { ((m - reference) / reference).abs() } else { (m - reference).abs() };
            (e <= t).then(|| format!("{name} within {t:e}: cheapest n = {n} (seed mean of {}; {cost:.2e} particle-steps per run, error {e:.2e})", v.len()))
        });
        lines.push(
            pick.unwrap_or_else(|| {
                format!("{name} within {t:e}: no smaller N's seed mean meets it")
            }),
        );
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pareto_front_keeps_only_unbeaten_points() {
        let f = pareto(&[
            (1.0, 5.0),
            (2.0, 6.0),
            (3.0, 1.0),
            (0.5, 9.0),
            (4.0, 1.0),
            (f64::NAN, 0.0),
        ]);
        assert_eq!(f, vec![(0.5, 9.0), (1.0, 5.0), (3.0, 1.0)]);
    }

    fn outcome(knob: &'static str, n: usize, seed: u64, phi_j: f64, eps_sj: f64) -> Outcome {
        Outcome {
            setting: Setting {
                knob,
                n,
                seed,
                ..Setting::reference()
            },
            phi_j,
            p_max: 0.1,
            c_star_max: 9.5,
            eps_sj,
            seconds: 1.0,
            particle_steps: n as f64,
            err_phi_j: f64::NAN,
            err_p: f64::NAN,
            err_c_star: f64::NAN,
            err_eps_sj: f64::NAN,
            skipped: None,
            note: String::new(),
        }
    }

    #[test]
    fn the_seed_spread_leaves_out_runs_without_a_value() {
        let out = [
            outcome("reference", 1000, 1, 0.660, 0.1),
            outcome("n", 1000, 2, 0.662, f64::NAN),
            outcome("n", 1000, 3, 0.664, 0.3),
            outcome("dt", 1000, 1, 0.7, 0.9),
            outcome("n", 300, 1, 0.65, 0.2),
        ];
        let s = seed_spread(&out);
        // N = 300 has one seed: no spread; the dt run is not a seed.
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].n, 1000);
        assert_eq!(s[0].seeds, [3, 3, 3, 2]);
        assert!((s[0].mean[0] - 0.662).abs() < 1e-12 && (s[0].sd[0] - 0.002).abs() < 1e-12);
        assert!((s[0].mean[3] - 0.2).abs() < 1e-12);
        assert!((s[0].sd[3] - 0.02f64.sqrt()).abs() < 1e-12);
        assert!(s[0].sd[1] < 1e-15);
    }

    #[test]
    fn every_knob_is_swept_around_one_reference() {
        let v = settings(2);
        assert_eq!(v[0], Setting::reference());
        let r = Setting::reference();
        for s in &v[1..] {
            // Exactly the knob's own field differs from the reference (N sweeps also seeds).
            let diffs = [
                s.dt_over_tc != r.dt_over_tc,
                s.rate_tc != r.rate_tc || s.shear_rate_tc != r.shear_rate_tc,
                s.n != r.n || s.seed != r.seed,
                s.profile != r.profile,
                s.skin != r.skin,
            ];
            assert_eq!(diffs.iter().filter(|d| **d).count(), 1, "{s:?}");
        }
        assert!(v
            .iter()
            .any(|s| s.knob == "n" && s.n == 1000 && s.seed == 2));
        assert!(Plan::parse(Path::new("x.toml"), &v[3].scene(), &crate::stages::Stages).is_ok());
    }
}
