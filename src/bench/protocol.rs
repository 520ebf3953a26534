//! `memjam bench accuracy --knob protocol`: the memory over many cycles against its cost, with
//! every cost multiplier of a protocol together — the time step, the law of the isotropic
//! legs and the law of the shears.
//!
//! Each setting runs, for seeds 1..=S in one scene through the ordinary pipeline (cached):
//! - [`FULL_CYCLES`] over-compression cycles to φ_max = 0.82 (or fewer, `--cycles`, for a
//!   short sweep): φ_J of the unloading branches of cycles 1, 5, 10, 15, and the branch's
//!   φ_J^∞ (eq:strexp fitted to that seed's φ_J(M), φ_c free);
//! - a first loading of the state saved at φ = 0.659 on the first unloading (ε_SJ);
//! - the state at φ = 0.662 through one full cycle of ±0.3 (ε_SJ, the re-jamming strain ε_SJ,R
//!   after the reversal, and β_s of the τ/p growth on the first loading).
//!
//! The reference (uniform ε̇·t_c = 10⁻⁵ everywhere, dt = t_c/50) always runs the full cycles,
//! so a short sweep is compared with the same cycles of it. A setting at the reference's dt
//! starts from the same prepared packings (differences paired by seed, with their standard
//! error); a different dt is a different realization (compared unpaired, with the seed sds).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::accuracy::{run_scene, stored_table};
use super::rate_law::{mean_sd, PHI_MAX};
use crate::fit::relations::{fit_strexp, StrexpData};
use crate::pipeline::events::{read_all, EventKind, EventLog};
use crate::pipeline::store::Store;
use crate::pipeline::table::Table;
use crate::report::plot::{Figure, Panel};
use crate::stages::id::StageId;

pub const N: usize = 1000;
pub const FULL_CYCLES: u64 = 15;
/// The cycles whose φ_J is compared.
pub const AT_CYCLES: [u64; 4] = [1, 5, 10, 15];
/// ε̇·t_c of the uniform reference, at dt = t_c/[`REFERENCE_DT`].
pub const REFERENCE_RATE: f64 = 1e-5;
pub const REFERENCE_DT: f64 = 50.0;
/// The loading-only state and the state through a full cycle (φ_c ≈ 0.6565 at N = 1000;
/// φ_J¹(0.82) ≈ 0.6645 at the reference's rate): both unjammed before the shear.
pub const LOADING_PHI: f64 = 0.659;
pub const CYCLE_PHI: f64 = 0.662;
pub const AMPLITUDE: f64 = 0.3;
pub const TOL_PHI_J: f64 = 5e-4;
pub const TOL_P: f64 = 0.01;
/// The target: at most this fraction of the reference's particle-steps.
pub const TARGET_COST: f64 = 0.2;

/// A leg's law: a TOML `profile` value and its rate (uniform rate, or the law's ceiling).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Law {
    pub profile: String,
    pub rate_tc: f64,
}

impl Law {
    fn uniform(rate_tc: f64) -> Law {
        Law {
            profile: "\"constant\"".into(),
            rate_tc,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Protocol {
    /// The reference's starts with "uniform"; the others name dt, the iso law, the shear law.
    pub label: String,
    /// dt = t_c / `dt_div`.
    pub dt_div: f64,
    pub iso: Law,
    pub shear: Law,
}

/// The reference's naming convention, the rate-law bench's ("uniform…").
pub use super::rate_law::is_reference;

impl Protocol {
    pub fn is_reference(&self) -> bool {
        is_reference(&self.label)
    }

    /// The scene of all seeds at `cycles` cycles.
    pub fn scene(&self, seeds: u64, cycles: u64) -> String {
        let seeds: Vec<String> = (1..=seeds).map(|s| s.to_string()).collect();
        format!(
            "[pipeline]\nname = \"bench-protocol\"\ntargets = [\"analysis\"]\n\n[scene]\nn = {N}\n\
             seeds = [{}]\nmaterial = {{ dt_over_tc = {:?} }}\n\
             rate_tc = {:e}\nprepare_rate_tc = 1e-3\nprepare_profile = \"cosine\"\n\
             profile = {}\nphi_max = [{PHI_MAX}]\ncycles = {cycles}\n\
             relax = {{ ke_tol = 1e-10, max_steps = 60000, check_every = 1000 }}\n\
             shear = [{{ phi_max = {PHI_MAX}, phi = [{LOADING_PHI}], loading_only = true }}, \
             {{ phi_max = {PHI_MAX}, phi = [{CYCLE_PHI}], cycles = 1, loading_only = false }}]\n\
             shear_amplitude = {AMPLITUDE:?}\nshear_rate_tc = {:e}\nshear_profile = {}\n\
             shear_relax = {{ ke_tol = 1e-9, max_steps = 1, check_every = 1 }}\n",
            seeds.join(", "),
            1.0 / self.dt_div,
            self.iso.rate_tc,
            self.iso.profile,
            self.shear.rate_tc,
            self.shear.profile,
        )
    }
}

/// The agitation law of the isotropic legs (R = 10⁻², the rate-law bench's passing gate).
fn agitation(ceiling: f64) -> Law {
    Law {
        profile: format!("{{ agitation = {{ ratio = 1e-2, floor_tc = {REFERENCE_RATE:e} }} }}"),
        rate_tc: ceiling,
    }
}

/// The inertial-number law of the isotropic legs.
fn inertial(i: f64, ceiling: f64) -> Law {
    Law {
        profile: format!("{{ inertial = {{ i = {i:e}, floor_tc = {REFERENCE_RATE:e} }} }}"),
        rate_tc: ceiling,
    }
}

/// The shear law: fast only while jammed (I at the measured pressure), each leg — so each
/// reversal — from the floor, growing at most ×2 per evaluation, back to the floor as p → 0.
fn jammed_shear(i: f64, ceiling: f64) -> Law {
    Law {
        profile: format!(
            "{{ inertial = {{ i = {i:e}, floor_tc = {REFERENCE_RATE:e}, growth = 2.0 }} }}"
        ),
        rate_tc: ceiling,
    }
}

/// The rate-free protocol (athermal quasi-static): strain increments of `step`, each relaxed
/// by FIRE to max|F| ≤ `ftol`·⟨f_n⟩. Its rate is not used (the scene still names one).
fn quasistatic(step: f64, ftol: f64) -> Law {
    Law {
        profile: format!("{{ quasistatic = {{ step = {step:e}, ftol = {ftol:e} }} }}"),
        rate_tc: REFERENCE_RATE,
    }
}

fn name(dt_div: f64, iso: &str, shear: &str) -> String {
    format!("dt=t_c/{dt_div} iso {iso} shear {shear}")
}

/// The reference, each lever alone, then combined (cheapest last).
pub fn settings() -> Vec<Protocol> {
    let u = || Law::uniform(REFERENCE_RATE);
    let p = |dt_div: f64, (iso_l, iso): (&str, Law), (sh_l, shear): (&str, Law)| Protocol {
        label: name(dt_div, iso_l, sh_l),
        dt_div,
        iso,
        shear,
    };
    let uni = || ("uniform", u());
    let ag4 = || ("agitation ceiling=1e-4", agitation(1e-4));
    let ag34 = || ("agitation ceiling=3e-4", agitation(3e-4));
    let in4 = || ("inertial I=1e-3 ceiling=1e-4", inertial(1e-3, 1e-4));
    let js = || ("jammed I=1e-3 ceiling=1e-3", jammed_shear(1e-3, 1e-3));
    let qs = || ("quasistatic step=1e-4 ftol=1e-3", quasistatic(1e-4, 1e-3));
    let mut v = vec![Protocol {
        label: format!("uniform {REFERENCE_RATE:e} dt=t_c/{REFERENCE_DT}"),
        dt_div: REFERENCE_DT,
        iso: u(),
        shear: u(),
    }];
    v.extend([
        p(20.0, uni(), uni()),
        p(25.0, uni(), uni()),
        p(35.0, uni(), uni()),
        p(15.0, uni(), uni()),
        p(10.0, uni(), uni()),
        p(50.0, ag4(), uni()),
        p(50.0, ag34(), uni()),
        p(50.0, in4(), uni()),
        p(50.0, uni(), js()),
        p(20.0, ag4(), js()),
        p(25.0, ag4(), js()),
        p(20.0, ag34(), js()),
        p(15.0, uni(), js()),
        p(10.0, uni(), js()),
        p(50.0, qs(), uni()),
        p(50.0, qs(), qs()),
    ]);
    v
}

/// One seed of one setting.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProtocolRun {
    #[serde(skip_deserializing, default = "protocol_knob")]
    pub knob: &'static str,
    pub setting: String,
    pub seed: u64,
    pub cycles: u64,
    #[serde(deserialize_with = "nan_or")]
    pub dt_over_tc: f64,
    /// Particle-steps of everything but the preparation; of the cycles and of the shears.
    #[serde(deserialize_with = "nan_or")]
    pub particle_steps: f64,
    #[serde(deserialize_with = "nan_or")]
    pub particle_steps_iso: f64,
    #[serde(deserialize_with = "nan_or")]
    pub particle_steps_shear: f64,
    /// The cycles' particle-steps up to the end of each cycle 1..=cycles (so that a short
    /// sweep is priced against the same cycles of the reference).
    #[serde(deserialize_with = "nan_or_vec")]
    pub iso_steps_by_cycle: Vec<f64>,
    #[serde(deserialize_with = "nan_or")]
    pub seconds: f64,
    /// φ_J of the unloading branch of cycle 1, 5, 10, 15 (NaN where the fit failed or the
    /// setting ran fewer cycles).
    #[serde(deserialize_with = "nan_or")]
    pub phi_j: f64,
    #[serde(deserialize_with = "nan_or")]
    pub phi_j_c5: f64,
    #[serde(deserialize_with = "nan_or")]
    pub phi_j_c10: f64,
    #[serde(deserialize_with = "nan_or")]
    pub phi_j_last: f64,
    /// eq:strexp on this seed's φ_J(M), φ_c free (NaN when it does not converge: fifteen
    /// points rarely fix four parameters; the summary fits all seeds at once).
    #[serde(deserialize_with = "nan_or")]
    pub phi_j_inf: f64,
    /// φ_J of every cycle 1..=cycles (NaN where the branch's fit failed).
    #[serde(deserialize_with = "nan_or_vec")]
    pub phi_j_cycles: Vec<f64>,
    #[serde(deserialize_with = "nan_or")]
    pub p_max: f64,
    #[serde(deserialize_with = "nan_or")]
    pub c_star_max: f64,
    /// ε_SJ at LOADING_PHI and CYCLE_PHI (0: jammed before the shear; NaN: never jammed).
    #[serde(deserialize_with = "nan_or_vec")]
    pub eps_sj: Vec<f64>,
    /// Of the state through the cycle: ε_SJ,R after the reversal, β_s of the τ/p growth.
    #[serde(deserialize_with = "nan_or")]
    pub eps_sj_r: f64,
    #[serde(deserialize_with = "nan_or")]
    pub beta_s: f64,
    pub note: String,
}

fn protocol_knob() -> &'static str {
    "protocol"
}

/// JSON has no NaN: serde_json writes it as null, and a run read back gets it again.
fn nan_or<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nan_or_vec<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let v = Vec::<Option<f64>>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// The reference's runs of an earlier bench's protocol.json (`--reference-from`), seeds
/// 1..=`seeds`: its engine bits at dt = t_c/50 must be today's (the closing note of the run
/// that reuses them says how that was checked). Refused when the file lacks a seed.
pub fn reference_runs(json: &str, seeds: u64) -> Result<Vec<ProtocolRun>, String> {
    #[derive(Deserialize)]
    struct File {
        runs: Vec<ProtocolRun>,
    }
    let f: File = serde_json::from_str(json).map_err(|e| format!("not a protocol.json: {e}"))?;
    let reference = settings().swap_remove(0).label;
    let mut runs: Vec<ProtocolRun> = f
        .runs
        .into_iter()
        .filter(|r| r.setting == reference && (1..=seeds).contains(&r.seed))
        .collect();
    runs.sort_by_key(|r| r.seed);
    runs.dedup_by_key(|r| r.seed);
    if runs.len() as u64 != seeds {
        return Err(format!(
            "it holds {} of the reference's seeds 1..={seeds} ('{reference}')",
            runs.len()
        ));
    }
    if let Some(r) = runs.iter().find(|r| r.cycles != FULL_CYCLES) {
        return Err(format!(
            "its reference seed {} ran {} cycles, not {FULL_CYCLES}",
            r.seed, r.cycles
        ));
    }
    Ok(runs)
}

impl ProtocolRun {
    /// φ_J at cycle `c` of [`AT_CYCLES`].
    pub fn phi_j_at(&self, c: u64) -> f64 {
        match c {
            1 => self.phi_j,
            5 => self.phi_j_c5,
            10 => self.phi_j_c10,
            15 => self.phi_j_last,
            _ => f64::NAN,
        }
    }
}

fn measure_seed(
    s: &Protocol,
    seed: u64,
    cycles: u64,
    summary: &crate::pipeline::run::RunSummary,
    store: &Store,
    events: &[crate::pipeline::events::Event],
) -> Result<ProtocolRun, String> {
    let key = |name: &str| {
        summary
            .results
            .iter()
            .find(|r| r.name == name)
            .and_then(|r| r.key.clone())
            .ok_or_else(|| format!("no stage {name}"))
    };
    let read = |key: &str, t: &str| stored_table(store, key, t);
    let e = |x: crate::pipeline::table::TableError| x.to_string();
    let pj = read(
        &key(&StageId::analyse_iso(seed, PHI_MAX).to_string())?,
        "phi_j",
    )?;
    let (cy, ok, v) = (
        pj.get_u64("cycle").map_err(e)?,
        pj.get_bool("converged").map_err(e)?,
        pj.get_f64("phi_j").map_err(e)?,
    );
    let at = |c: u64| {
        (0..pj.rows())
            .find(|&i| cy[i] == c && ok[i])
            .map_or(f64::NAN, |i| v[i])
    };
    let mut note = Vec::new();
    let branch: Vec<(f64, f64)> = (1..=cycles)
        .map(|c| (c as f64, at(c)))
        .filter(|p| p.1.is_finite())
        .collect();
    let phi_j_inf = if branch.len() >= 6 {
        let (m, y): (Vec<f64>, Vec<f64>) = branch.iter().copied().unzip();
        let group = vec![0; m.len()];
        match fit_strexp(
            &StrexpData {
                group: &group,
                m: &m,
                phi_j: &y,
                sigma: None,
            },
            None,
        ) {
            Ok(f) => f.theta[3],
            Err(x) => {
                note.push(format!("φ_J^∞: {x}"));
                f64::NAN
            }
        }
    } else {
        f64::NAN
    };
    let comp = key(&StageId::overcompress(seed, PHI_MAX).to_string())?;
    let series = read(&comp, "series")?;
    let phi = series.get_f64("phi").map_err(e)?;
    let (step, cycle) = (
        series.get_u64("step").map_err(e)?,
        series.get_u64("cycle").map_err(e)?,
    );
    let top = (0..phi.len())
        .filter(|&i| cycle[i] == 1)
        .max_by(|&a, &b| phi[a].total_cmp(&phi[b]))
        .ok_or("empty series")?;
    let first = step.iter().copied().min().unwrap_or(0);
    // The step of a cycle's last sample; the series starts at the comp's first step.
    let iso_steps_by_cycle: Vec<f64> = (1..=cycles)
        .map(|c| {
            let last = (0..step.len())
                .filter(|&i| cycle[i] == c)
                .map(|i| step[i])
                .max()
                .unwrap_or(first);
            (last - first) as f64 * N as f64
        })
        .collect();
    let mut eps_sj = Vec::new();
    let (mut eps_sj_r, mut beta_s) = (f64::NAN, f64::NAN);
    for phi in [LOADING_PHI, CYCLE_PHI] {
        let sj = read(
            &key(&StageId::analyse_shear(seed, PHI_MAX, phi).to_string())?,
            "summary",
        )?;
        if sj.get_bool("jammed_initially").map_err(e)?[0] {
            note.push(format!("jammed at φ = {phi} before the shear"));
            eps_sj.push(0.0);
        } else {
            eps_sj.push(sj.get_f64("eps_sj_cstar").map_err(e)?[0]);
        }
        if phi == CYCLE_PHI {
            eps_sj_r = sj.get_f64("eps_sj_r").map_err(e)?[0];
            beta_s = sj.get_f64("beta_s").map_err(e)?[0];
        }
    }
    let (mut secs, mut iso, mut shear) = (0.0, 0.0, 0.0);
    // This seed's cycles, relaxations and shears (the prepared packing is shared).
    let own = |name: &str| {
        matches!(
            name.parse::<StageId>(),
            Ok(id @ (StageId::Overcompress(_) | StageId::Relax(_) | StageId::Shear(_)))
                if id.seed() == Some(seed)
        )
    };
    for r in summary.results.iter().filter(|r| own(&r.name)) {
        if let Some(f) = events
            .iter()
            .rev()
            .find(|f| f.event == EventKind::Finished && Some(&f.key) == r.key.as_ref())
        {
            secs += f.seconds.unwrap_or(0.0);
            let w = f.work.unwrap_or(0.0);
            if r.kind == "shear" || r.kind == "relax" {
                shear += w;
            } else {
                iso += w;
            }
        }
    }
    Ok(ProtocolRun {
        knob: "protocol",
        setting: s.label.clone(),
        seed,
        cycles,
        dt_over_tc: 1.0 / s.dt_div,
        particle_steps: iso + shear,
        particle_steps_iso: iso,
        particle_steps_shear: shear,
        iso_steps_by_cycle,
        seconds: secs,
        phi_j: at(1),
        phi_j_c5: at(5),
        phi_j_c10: at(10),
        phi_j_last: at(15),
        phi_j_inf,
        phi_j_cycles: (1..=cycles).map(at).collect(),
        p_max: series.get_f64("p").map_err(e)?[top],
        c_star_max: series.get_f64("c_star").map_err(e)?[top],
        eps_sj,
        eps_sj_r,
        beta_s,
        note: note.join("; "),
    })
}

/// Runs one setting (all seeds in one scene, stages side by side) and measures each seed.
pub fn measure(
    s: &Protocol,
    seeds: u64,
    cycles: u64,
    store: &Store,
    log: &EventLog,
) -> Result<Vec<ProtocolRun>, String> {
    let cycles = if s.is_reference() {
        FULL_CYCLES
    } else {
        cycles
    };
    let summary = run_scene(
        &format!("bench-protocol ({})", s.label),
        &s.scene(seeds, cycles),
        store,
        log,
    )?;
    let events = read_all(store, &mut |_| {});
    (1..=seeds)
        .map(|seed| measure_seed(s, seed, cycles, &summary, store, &events))
        .collect()
}

/// The settings named by `labels`, in that order, with the reference after them when it is
/// not named (every difference is against it); all settings when `labels` is empty.
pub fn select(labels: &[String]) -> Result<Vec<Protocol>, String> {
    super::rate_law::select_labelled(settings(), labels, "protocol", |s| &s.label)
}

/// A difference of seed means with its standard error: paired by seed where both share
/// the prepared packings, unpaired (√(sd₁²/n₁ + sd₂²/n₂)) where they do not.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Diff {
    pub mean: f64,
    pub se: f64,
    pub paired: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct ProtocolSummary {
    pub setting: String,
    pub seeds: usize,
    pub cycles: u64,
    pub particle_steps: f64,
    /// Over the reference's particle-steps for the same cycles and shears; of the cycles
    /// and of the shears alone.
    pub cost_ratio: f64,
    pub cost_ratio_iso: f64,
    pub cost_ratio_shear: f64,
    /// Seed mean and sd of φ_J at each of [`AT_CYCLES`] (NaN beyond the setting's cycles).
    pub phi_j: Vec<(f64, f64)>,
    pub d_phi_j: Vec<Diff>,
    pub phi_j_inf: (f64, f64),
    /// eq:strexp fitted to every seed's φ_J(M) at once (one φ_J^∞, μ, β, φ_c): φ_J^∞ and its
    /// standard error, μ and β; NaN where it does not converge (or fewer than 6 cycles).
    pub phi_j_inf_joint: (f64, f64),
    pub mu_beta_joint: (f64, f64),
    /// φ_J(cycle 5) − φ_J(cycle 1), seed mean and sd: the memory over the first cycles.
    pub growth_1_5: (f64, f64),
    pub p_max: (f64, f64),
    /// Relative difference of the p(φ_max) seed means.
    pub d_p_rel: f64,
    pub eps_sj: Vec<(f64, f64, usize)>,
    /// |Δε_SJ| over the reference's seed sd, per state.
    pub d_eps_sj_sd: Vec<f64>,
    pub eps_sj_r: (f64, f64, usize),
    pub beta_s: (f64, f64, usize),
    pub passes: bool,
    pub verdict: String,
}

/// The cycles a tolerance is checked at: 1, 5 and 15 (the issue's), where the setting ran them.
const CHECKED: [u64; 3] = [1, 5, 15];

struct Stats<'a> {
    runs: Vec<&'a ProtocolRun>,
    cycles: u64,
}

impl<'a> Stats<'a> {
    fn f(&self, g: impl Fn(&ProtocolRun) -> f64) -> (f64, f64, usize) {
        mean_sd(self.runs.iter().map(|r| g(r)))
    }
    /// The cycles' particle-steps up to cycle `c`, seed mean.
    fn iso_to(&self, c: u64) -> f64 {
        self.f(|r| {
            r.iso_steps_by_cycle
                .get(c as usize - 1)
                .copied()
                .unwrap_or(f64::NAN)
        })
        .0
    }
    /// What the run after its cycles costs: the relaxations and shears.
    fn shear(&self) -> f64 {
        self.f(|r| r.particle_steps_shear).0
    }
}

pub fn summarise(runs: &[ProtocolRun]) -> Vec<ProtocolSummary> {
    let order: Vec<String> = settings().into_iter().map(|s| s.label).collect();
    let mut by: BTreeMap<(usize, String), Vec<&ProtocolRun>> = BTreeMap::new();
    for r in runs {
        let k = order
            .iter()
            .position(|l| *l == r.setting)
            .unwrap_or(usize::MAX);
        by.entry((k, r.setting.clone())).or_default().push(r);
    }
    let stats: Vec<(String, Stats)> = by
        .into_iter()
        .map(|((_, l), rs)| {
            let cycles = rs.iter().map(|r| r.cycles).min().unwrap_or(0);
            (l, Stats { runs: rs, cycles })
        })
        .collect();
    let reference = stats.iter().find(|(l, _)| is_reference(l)).map(|x| &x.1);
    stats
        .iter()
        .map(|(label, x)| {
            let is_ref = is_reference(label);
            let pj: Vec<(f64, f64, usize)> =
                AT_CYCLES.iter().map(|&c| x.f(|r| r.phi_j_at(c))).collect();
            let same_dt = reference.is_some_and(|r| {
                r.runs.first().map(|q| q.dt_over_tc) == x.runs.first().map(|q| q.dt_over_tc)
            });
            let diff = |g: &dyn Fn(&ProtocolRun) -> f64| -> Diff {
                let Some(r) = reference else {
                    return Diff {
                        mean: f64::NAN,
                        se: f64::NAN,
                        paired: false,
                    };
                };
                if same_dt {
                    let d = x.runs.iter().filter_map(|a| {
                        let q = r.runs.iter().find(|q| q.seed == a.seed)?;
                        Some(g(a) - g(q))
                    });
                    let (m, sd, n) = mean_sd(d);
                    Diff {
                        mean: m,
                        se: sd / (n as f64).sqrt(),
                        paired: true,
                    }
                } else {
                    let (a, b) = (x.f(g), r.f(g));
                    Diff {
                        mean: a.0 - b.0,
                        se: (a.1 * a.1 / a.2 as f64 + b.1 * b.1 / b.2 as f64).sqrt(),
                        paired: false,
                    }
                }
            };
            let d_phi_j: Vec<Diff> = AT_CYCLES
                .iter()
                .map(|&c| diff(&|r: &ProtocolRun| r.phi_j_at(c)))
                .collect();
            let p_max = x.f(|r| r.p_max);
            let eps: Vec<(f64, f64, usize)> = (0..2)
                .map(|q| x.f(|r| r.eps_sj.get(q).copied().unwrap_or(f64::NAN)))
                .collect();
            let (mut cost, mut cost_iso, mut cost_shear) = (f64::NAN, f64::NAN, f64::NAN);
            let mut d_p_rel = f64::NAN;
            let mut d_eps_sd = vec![f64::NAN; 2];
            let mut why = Vec::new();
            if let Some(r) = reference {
                let c = x.cycles.min(r.cycles);
                let (ri, rs) = (r.iso_to(c), r.shear());
                let (xi, xs) = (x.iso_to(c), x.shear());
                cost = (xi + xs) / (ri + rs);
                cost_iso = xi / ri;
                cost_shear = xs / rs;
                let rp = r.f(|q| q.p_max).0;
                d_p_rel = (p_max.0 - rp) / rp;
                for (k, &cyc) in AT_CYCLES.iter().enumerate() {
                    if !CHECKED.contains(&cyc) || cyc > x.cycles {
                        continue;
                    }
                    let d = (pj[k].0 - r.f(|q| q.phi_j_at(cyc)).0).abs();
                    // A NaN (a failed fit) is never within.
                    if !(d <= TOL_PHI_J) {
                        why.push(format!("φ_J cycle {cyc} off by {d:.1e}"));
                    }
                }
                if !(d_p_rel.abs() <= TOL_P) {
                    why.push(format!("p(φ_max) off by {:.1} %", 100.0 * d_p_rel));
                }
                for q in 0..2 {
                    let re = r.f(|z| z.eps_sj.get(q).copied().unwrap_or(f64::NAN));
                    let d = (eps[q].0 - re.0).abs();
                    d_eps_sd[q] = d / re.1;
                    if !(d <= re.1) {
                        why.push(format!(
                            "ε_SJ(φ = {}) off by {d:.3} > seed sd {:.3}",
                            [LOADING_PHI, CYCLE_PHI][q],
                            re.1
                        ));
                    }
                }
                if x.cycles < FULL_CYCLES && !is_ref {
                    why.push(format!("short sweep: {} of {FULL_CYCLES} cycles", x.cycles));
                }
            }
            let g = x.f(|r| r.phi_j_c5 - r.phi_j);
            let joint = joint_strexp(&x.runs);
            ProtocolSummary {
                setting: label.clone(),
                seeds: x.runs.len(),
                cycles: x.cycles,
                particle_steps: x.f(|r| r.particle_steps).0,
                cost_ratio: cost,
                cost_ratio_iso: cost_iso,
                cost_ratio_shear: cost_shear,
                phi_j: pj.iter().map(|p| (p.0, p.1)).collect(),
                d_phi_j,
                phi_j_inf: {
                    let p = x.f(|r| r.phi_j_inf);
                    (p.0, p.1)
                },
                phi_j_inf_joint: (joint[0], joint[1]),
                mu_beta_joint: (joint[2], joint[3]),
                growth_1_5: (g.0, g.1),
                p_max: (p_max.0, p_max.1),
                d_p_rel,
                eps_sj: eps,
                d_eps_sj_sd: d_eps_sd,
                eps_sj_r: x.f(|r| r.eps_sj_r),
                beta_s: x.f(|r| r.beta_s),
                passes: !is_ref && why.is_empty(),
                verdict: super::rate_law::verdict(is_ref, &why),
            }
        })
        .collect()
}

/// eq:strexp through every seed's φ_J(M): [φ_J^∞, its standard error, μ, β] (NaN when it
/// does not converge or a seed has fewer than 6 cycles). The error is the jackknife over
/// seeds (each seed left out once): the 8 × 15 points are not independent, a seed's offset
/// runs through all its cycles, so the fit's own error would be too small.
fn joint_strexp(runs: &[&ProtocolRun]) -> [f64; 4] {
    if runs.iter().any(|r| r.phi_j_cycles.len() < 6) || runs.is_empty() {
        return [f64::NAN; 4];
    }
    let fit = |rs: &[&ProtocolRun]| -> Option<[f64; 3]> {
        let (mut m, mut y) = (Vec::new(), Vec::new());
        for r in rs {
            for (k, v) in r.phi_j_cycles.iter().enumerate() {
                if v.is_finite() {
                    m.push((k + 1) as f64);
                    y.push(*v);
                }
            }
        }
        let group = vec![0; m.len()];
        let d = StrexpData {
            group: &group,
            m: &m,
            phi_j: &y,
            sigma: None,
        };
        // Parameters [φ_c, μ, β, φ_J^∞].
        fit_strexp(&d, None)
            .ok()
            .map(|f| [f.theta[3], f.theta[1], f.theta[2]])
    };
    let Some(all) = fit(runs) else {
        return [f64::NAN; 4];
    };
    let n = runs.len();
    let left_out: Vec<f64> = (0..n)
        .filter_map(|k| {
            let rest: Vec<&ProtocolRun> = (0..n).filter(|&j| j != k).map(|j| runs[j]).collect();
            fit(&rest).map(|f| f[0])
        })
        .collect();
    let se = if n >= 3 && left_out.len() == n {
        let mean = left_out.iter().sum::<f64>() / n as f64;
        ((n - 1) as f64 / n as f64 * left_out.iter().map(|x| (x - mean).powi(2)).sum::<f64>())
            .sqrt()
    } else {
        f64::NAN
    };
    [all[0], se, all[1], all[2]]
}

/// The cheapest passing setting, if any.
pub fn winner(s: &[ProtocolSummary]) -> Option<&ProtocolSummary> {
    s.iter()
        .filter(|x| x.passes)
        .min_by(|a, b| a.cost_ratio.total_cmp(&b.cost_ratio))
}

pub fn protocol() -> String {
    format!(
        "N = {N}, {FULL_CYCLES} cycles to φ_max = {PHI_MAX} (a short sweep: fewer, compared with the \
         same cycles of the reference), a first loading at φ = {LOADING_PHI} and a ±{AMPLITUDE} \
         cycle at φ = {CYCLE_PHI} from the first unloading; reference: uniform ε̇·t_c = \
         {REFERENCE_RATE:e} at dt = t_c/{REFERENCE_DT}; a setting passes within {TOL_PHI_J:e} \
         in φ_J at cycles 1, 5, 15, within one reference seed sd in both ε_SJ and within \
         {} % in p(φ_max); cost: particle-steps over the reference's.",
        100.0 * TOL_P
    )
}

/// |Δφ_J| at cycles 1, 5, 15 and the worst |Δε_SJ| / sd against particle-steps.
pub fn figure(s: &[ProtocolSummary]) -> Figure {
    let reference = s.iter().find(|x| is_reference(&x.setting));
    // A setting whose error is undefined (NaN) draws no marker and has no legend entry.
    let points = |f: &dyn Fn(&ProtocolSummary) -> f64| -> Vec<(String, f64, f64)> {
        s.iter()
            .filter(|x| !is_reference(&x.setting))
            .map(|x| (x.setting.clone(), x.particle_steps, f(x)))
            .collect()
    };
    let reference = reference.map(|r| (r.setting.as_str(), r.particle_steps));
    let panel = |name: &str,
                 y: &str,
                 range: (f64, f64),
                 tol: (f64, &str),
                 f: &dyn Fn(&ProtocolSummary) -> f64| {
        super::rate_law::cost_panel(name, y, range, tol, points(f), reference)
    };
    let tol = format!("tolerance {TOL_PHI_J:e}");
    let mut panels: Vec<Panel> = [1u64, 5, 15]
        .iter()
        .map(|&c| {
            let k = AT_CYCLES
                .iter()
                .position(|&a| a == c)
                .expect("checked cycle");
            panel(
                &format!("|Δφ_J| cycle {c}"),
                "|Δφ_J|",
                (1e-5, 1e-2),
                (TOL_PHI_J, &tol),
                &move |x: &ProtocolSummary| x.d_phi_j[k].mean.abs(),
            )
        })
        .collect();
    panels.push(panel(
        "|Δε_SJ| (worst state)",
        "|Δε_SJ| / reference seed sd",
        (1e-2, 10.0),
        (1.0, "tolerance: one seed sd"),
        &|x| x.d_eps_sj_sd.iter().copied().fold(f64::NAN, f64::max),
    ));
    Figure {
        id: "accuracy-protocol".into(),
        title: "Protocols (dt, isotropic law, shear law) against a uniform slow rate".into(),
        caption: protocol(),
        panels,
        cols: 2,
    }
}

pub fn table(runs: &[ProtocolRun]) -> Table {
    let col = |f: fn(&ProtocolRun) -> f64| runs.iter().map(f).collect::<Vec<f64>>();
    let eps = |q: usize| {
        runs.iter()
            .map(|r| r.eps_sj.get(q).copied().unwrap_or(f64::NAN))
            .collect::<Vec<f64>>()
    };
    let mut t = Table::new()
        .str("knob", runs.iter().map(|r| r.knob.to_string()).collect())
        .str("setting", runs.iter().map(|r| r.setting.clone()).collect())
        .u64("seed", "1", runs.iter().map(|r| r.seed).collect())
        .u64("cycles", "1", runs.iter().map(|r| r.cycles).collect())
        .f64("dt_over_tc", "1", col(|r| r.dt_over_tc))
        .f64("particle_steps", "1", col(|r| r.particle_steps))
        .f64("particle_steps_iso", "1", col(|r| r.particle_steps_iso))
        .f64("particle_steps_shear", "1", col(|r| r.particle_steps_shear))
        .f64("seconds", "s", col(|r| r.seconds))
        .f64("phi_j", "1", col(|r| r.phi_j))
        .f64("phi_j_c5", "1", col(|r| r.phi_j_c5))
        .f64("phi_j_c10", "1", col(|r| r.phi_j_c10))
        .f64("phi_j_last", "1", col(|r| r.phi_j_last))
        .f64("phi_j_inf", "1", col(|r| r.phi_j_inf))
        .f64("p_max", "1", col(|r| r.p_max))
        .f64("c_star_max", "1", col(|r| r.c_star_max))
        .f64(&format!("eps_sj_{LOADING_PHI}"), "1", eps(0))
        .f64(&format!("eps_sj_{CYCLE_PHI}"), "1", eps(1))
        .f64("eps_sj_r", "1", col(|r| r.eps_sj_r))
        .f64("beta_s", "1", col(|r| r.beta_s));
    for c in 1..=FULL_CYCLES as usize {
        t = t.f64(
            &format!("phi_j_cycle_{c}"),
            "1",
            runs.iter()
                .map(|r| r.phi_j_cycles.get(c - 1).copied().unwrap_or(f64::NAN))
                .collect(),
        );
    }
    t.str("note", runs.iter().map(|r| r.note.clone()).collect())
}

/// The summary as text: column heads and one row per setting.
pub fn summary_rows(s: &[ProtocolSummary]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut head: Vec<String> = [
        "setting",
        "seeds",
        "cycles",
        "cost",
        "of the cycles",
        "of the shears",
    ]
    .iter()
    .map(|h| h.to_string())
    .collect();
    for c in AT_CYCLES {
        head.push(format!("φ_J c{c}"));
        head.push(format!("Δ c{c} ·10⁻⁴"));
    }
    head.extend([
        "φ_J^∞ (seed mean)".to_string(),
        "φ_J^∞, μ, β (all seeds)".into(),
        "growth c1→c5 ·10⁻³".into(),
        "Δp/p".into(),
        format!("ε_SJ({LOADING_PHI})"),
        format!("ε_SJ({CYCLE_PHI})"),
        "ε_SJ,R".into(),
        "β_s".into(),
        "verdict".into(),
    ]);
    let pm = |(m, sd): (f64, f64), d: usize| {
        if !m.is_finite() {
            "—".to_string()
        } else if sd.is_finite() {
            format!("{m:.d$}\u{a0}±\u{a0}{sd:.d$}")
        } else {
            format!("{m:.d$}")
        }
    };
    let diff = |x: &Diff| {
        if x.mean.is_finite() && x.se.is_finite() && (x.mean != 0.0 || x.se != 0.0) {
            format!(
                "{:+.1}\u{a0}±\u{a0}{:.1}{}",
                x.mean * 1e4,
                x.se * 1e4,
                if x.paired { "" } else { " u" }
            )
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
                x.cycles.to_string(),
                format!("{:.3}", x.cost_ratio),
                format!("{:.3}", x.cost_ratio_iso),
                format!("{:.3}", x.cost_ratio_shear),
            ];
            for (k, _) in AT_CYCLES.iter().enumerate() {
                r.push(pm(x.phi_j[k], 5));
                r.push(diff(&x.d_phi_j[k]));
            }
            let e3 = |e: (f64, f64, usize)| pm((e.0, e.1), 3);
            r.extend([
                pm(x.phi_j_inf, 5),
                if x.phi_j_inf_joint.0.is_finite() {
                    format!(
                        "{}, {:.2}, {:.2}",
                        pm(x.phi_j_inf_joint, 5),
                        x.mu_beta_joint.0,
                        x.mu_beta_joint.1
                    )
                } else {
                    "—".into()
                },
                pm((x.growth_1_5.0 * 1e3, x.growth_1_5.1 * 1e3), 2),
                format!("{:+.2} %", 100.0 * x.d_p_rel),
                e3(x.eps_sj[0]),
                e3(x.eps_sj[1]),
                e3(x.eps_sj_r),
                pm((x.beta_s.0, x.beta_s.1), 1),
                x.verdict.clone(),
            ]);
            r
        })
        .collect();
    (head, rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::plan::Plan;
    use std::path::Path;

    fn run(setting: &str, seed: u64, dt: f64, phi_j: f64, steps: f64) -> ProtocolRun {
        ProtocolRun {
            knob: "protocol",
            setting: setting.into(),
            seed,
            cycles: 15,
            dt_over_tc: dt,
            particle_steps: steps,
            particle_steps_iso: 0.8 * steps,
            particle_steps_shear: 0.2 * steps,
            iso_steps_by_cycle: (1..=15).map(|c| 0.8 * steps * c as f64 / 15.0).collect(),
            seconds: 1.0,
            phi_j,
            phi_j_c5: phi_j + 2e-3,
            phi_j_c10: phi_j + 2.5e-3,
            phi_j_last: phi_j + 2.7e-3,
            phi_j_inf: phi_j + 3e-3,
            phi_j_cycles: (1..=15)
                .map(|m| phi_j + 3e-3 * (1.0 - (-(m as f64 - 1.0) / 4.0).exp()))
                .collect(),
            p_max: 0.1,
            c_star_max: 9.0,
            eps_sj: vec![0.12, 0.08],
            eps_sj_r: 0.2,
            beta_s: 30.0,
            note: String::new(),
        }
    }

    #[test]
    fn every_setting_is_a_scene_and_settings_at_one_dt_share_their_packings() {
        let v = settings();
        assert!(v[0].is_reference() && v.iter().skip(1).all(|s| !s.is_reference()));
        let prep = |s: &Protocol| {
            let p = Plan::parse(Path::new("x.toml"), &s.scene(2, 3), &crate::stages::Stages)
                .unwrap_or_else(|e| panic!("{}: {e}", s.label));
            assert!(p.get("shear@s2@0.82@0.662").is_some());
            p.get("prepare@s2").unwrap().params.clone()
        };
        for s in &v {
            assert_eq!(
                prep(s) == prep(&v[0]),
                s.dt_div == v[0].dt_div,
                "{}",
                s.label
            );
        }
    }

    #[test]
    fn differences_pair_by_seed_at_one_dt_and_not_across_dts() {
        let r = settings()[0].label.clone();
        let dt20 = settings()[1].label.clone();
        let law = settings()
            .into_iter()
            .find(|s| s.dt_div == REFERENCE_DT && s.label.contains("agitation ceiling=1e-4"))
            .unwrap()
            .label;
        let mut runs = vec![
            run(&r, 1, 0.02, 0.6640, 100.0),
            run(&r, 2, 0.02, 0.6650, 100.0),
            run(&dt20, 1, 0.05, 0.6642, 40.0),
            run(&dt20, 2, 0.05, 0.6651, 40.0),
            run(&law, 1, 0.02, 0.6641, 15.0),
            run(&law, 2, 0.02, 0.6653, 15.0),
        ];
        runs[5].eps_sj[0] = 0.5;
        let s = summarise(&runs);
        assert_eq!(s.len(), 3);
        assert_eq!(s[0].verdict, "reference");
        assert!(s[1].passes, "{}", s[1].verdict);
        assert!(!s[1].d_phi_j[0].paired && s[2].d_phi_j[0].paired);
        // Paired: +1e-4 and +3e-4 → 2e-4 ± 1e-4.
        let d = s[2].d_phi_j[0];
        assert!(
            (d.mean - 2e-4).abs() < 1e-12 && (d.se - 1e-4).abs() < 1e-12,
            "{d:?}"
        );
        assert!((s[1].cost_ratio - 0.4).abs() < 1e-12);
        assert!(
            !s[2].passes && s[2].verdict.contains("ε_SJ(φ = 0.659)"),
            "{}",
            s[2].verdict
        );
        assert_eq!(winner(&s).unwrap().setting, dt20);
        let (head, rows) = summary_rows(&s);
        assert!(rows.iter().all(|r| r.len() == head.len()));
    }

    #[test]
    fn the_joint_fit_recovers_the_asymptote_of_every_seeds_cycles() {
        use crate::fit::relations::strexp;
        let label = settings()[0].label.clone();
        let runs: Vec<ProtocolRun> = (0..8)
            .map(|k| {
                let mut r = run(&label, k + 1, 0.02, 0.664, 1.0);
                // Seed offsets ±2e-4 around eq:strexp at φ_J^∞ = 0.667, μ = 2, β = 0.6.
                let off = 2e-4 * (k as f64 - 3.5) / 3.5;
                r.phi_j_cycles = (1..=15)
                    .map(|m| strexp(0.667, 0.6565, 2.0, 0.6, m as f64) + off)
                    .collect();
                r
            })
            .collect();
        let refs: Vec<&ProtocolRun> = runs.iter().collect();
        let [inf, se, mu, beta] = joint_strexp(&refs);
        assert!(
            (inf - 0.667).abs() < 2e-4 && se > 1e-6 && se < 1e-3,
            "{inf} ± {se}"
        );
        assert!(
            (mu - 2.0).abs() < 0.5 && (beta - 0.6).abs() < 0.2,
            "{mu} {beta}"
        );
        // Fewer than six cycles: no fit.
        let mut short = runs[0].clone();
        short.phi_j_cycles.truncate(5);
        assert!(joint_strexp(&[&short]).iter().all(|x| x.is_nan()));
    }

    #[test]
    fn a_short_sweep_is_priced_against_the_same_cycles_and_never_passes() {
        let r = settings()[0].label.clone();
        let a = settings()[1].label.clone();
        let mut runs = vec![
            run(&r, 1, 0.02, 0.664, 150.0),
            run(&r, 2, 0.02, 0.665, 150.0),
        ];
        for seed in [1, 2] {
            let mut x = run(&a, seed, 0.05, 0.664 + 1e-3 * (seed - 1) as f64, 0.0);
            x.cycles = 5;
            x.iso_steps_by_cycle = (1..=5).map(|c| 2.0 * c as f64).collect();
            x.particle_steps_shear = 6.0;
            x.phi_j_c10 = f64::NAN;
            x.phi_j_last = f64::NAN;
            runs.push(x);
        }
        let s = summarise(&runs);
        // The reference's cycles to 5: 0.8·150·5/15 = 40, its shears 30; the setting's 10 + 6.
        assert!(
            (s[1].cost_ratio - 16.0 / 70.0).abs() < 1e-12,
            "{}",
            s[1].cost_ratio
        );
        assert!(
            !s[1].passes && s[1].verdict.contains("short sweep"),
            "{}",
            s[1].verdict
        );
    }

    /// A protocol.json's reference runs read back (`--reference-from`): NaN (written as
    /// null) comes back as NaN, the other settings are left out, a missing seed is refused.
    #[test]
    fn the_reference_runs_of_an_earlier_json_are_read_back() {
        let reference = settings().swap_remove(0).label;
        let mut a = run(&reference, 1, 0.02, 0.664, 1e10);
        a.phi_j_inf = f64::NAN;
        a.eps_sj = vec![0.1, f64::NAN];
        let b = run(&reference, 2, 0.02, 0.665, 1e10);
        let other = run("dt=t_c/10 iso uniform shear uniform", 1, 0.1, 0.663, 2e9);
        let json = serde_json::json!({ "runs": [b, other, a.clone()] }).to_string();
        let got = reference_runs(&json, 2).unwrap();
        assert_eq!(got.iter().map(|r| r.seed).collect::<Vec<_>>(), [1, 2]);
        assert!(got[0].phi_j_inf.is_nan() && got[0].eps_sj[1].is_nan());
        assert_eq!(got[0].phi_j, a.phi_j);
        assert_eq!(got[0].phi_j_cycles, a.phi_j_cycles);
        let err = reference_runs(&json, 3).unwrap_err();
        assert!(err.contains("2 of the reference's seeds 1..=3"), "{err}");
    }
}
