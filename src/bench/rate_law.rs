//! `memjam bench accuracy --knob rate-law`: state-controlled strain rates against a uniform
//! slow reference, on the memory protocol, not one cycle only.
//!
//! Each setting runs, for every seed, M = [`CYCLES`] over-compression cycles to φ_max = 0.82
//! (φ_J of the first and of the last unloading branch, p and C* at φ_max) and a loading-only
//! shear of the packings saved on the first unloading at [`SHEAR_PHI`] (ε_SJ by the C*
//! criterion), as a scene through the ordinary pipeline (cached; one prepared packing per
//! seed for all settings). The reference is a uniform (constant-profile) rate of
//! [`REFERENCE_RATE`]·t_c⁻¹ everywhere; the laws run with that rate as their floor, or a
//! higher one, and 10⁻³ as their ceiling.

use serde::Serialize;

use super::accuracy::{run_scene, stored_table};
use crate::pipeline::events::{read_all, EventKind, EventLog};
use crate::pipeline::store::Store;
use crate::report::plot::{Figure, Guide, Mark, Panel, Series};
pub use crate::report::rate_law::{
    cheapest, is_reference, mean_sd, protocol, runs_from_table, summarise, summary_rows, table,
    verdict, LawRun, LawSummary, CEILING, CYCLES, N, PHI_MAX, REFERENCE_RATE, SHEAR_AMPLITUDE,
    SHEAR_PHI, TARGET_COST, TOL_PHI_J,
};
use crate::stages::id::StageId;

/// One rate law at one setting.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LawSetting {
    /// What the tables and plots call it; the reference's starts with "uniform".
    pub label: String,
    /// The scene's `profile` value (TOML).
    pub profile: String,
    /// Uniform rate, or the law's ceiling, ε̇·t_c.
    pub rate_tc: f64,
    /// The law on the isotropic legs only; the shears at the reference's uniform rate.
    pub shear_uniform: bool,
}

impl LawSetting {
    pub fn is_reference(&self) -> bool {
        is_reference(&self.label)
    }

    fn scene(&self, seed: u64) -> String {
        let phis: Vec<String> = SHEAR_PHI.iter().map(|p| format!("{p}")).collect();
        format!(
            "[pipeline]\nname = \"bench-rate-law\"\ntargets = [\"analysis\"]\n\n[scene]\nn = {N}\n\
             seeds = [{seed}]\nrate_tc = {:e}\nprepare_rate_tc = 1e-3\nprepare_profile = \"cosine\"\n\
             profile = {}\nphi_max = [{PHI_MAX}]\ncycles = {CYCLES}\n\
             relax = {{ ke_tol = 1e-10, max_steps = 60000, check_every = 1000 }}\n\
             shear = [{{ phi_max = {PHI_MAX}, phi = [{}] }}]\nshear_rate_tc = {:e}\n\
             shear_profile = {}\n\
             shear_amplitude = {SHEAR_AMPLITUDE:?}\nshear_loading_only = true\n\
             shear_relax = {{ ke_tol = 1e-9, max_steps = 1, check_every = 1 }}\n",
            self.rate_tc,
            self.profile,
            phis.join(", "),
            if self.shear_uniform { REFERENCE_RATE } else { self.rate_tc },
            if self.shear_uniform { "\"constant\"" } else { &self.profile },
        )
    }
}

/// The reference and each law at a few settings, cheapest last within a law.
pub fn settings() -> Vec<LawSetting> {
    let mut v = vec![LawSetting {
        label: format!("uniform {REFERENCE_RATE:e}"),
        profile: "\"constant\"".into(),
        rate_tc: REFERENCE_RATE,
        shear_uniform: false,
    }];
    // I = 1e-4 keeps the rate at a 1e-5 floor nearly everywhere (ε̇·t_c = 0.57·I·√p for
    // this material: 1.8e-5 at p = 0.1; measured on seed 1, 0.92 of the reference's cost),
    // so the sweep starts at I = 1e-3; the most informative settings come first.
    let inertial = |i: f64, floor: f64| LawSetting {
        label: format!("inertial I={i:e} floor={floor:e}"),
        profile: format!("{{ inertial = {{ i = {i:e}, floor_tc = {floor:e} }} }}"),
        rate_tc: CEILING,
        shear_uniform: false,
    };
    let agitation = |ratio: f64, floor: f64| LawSetting {
        label: format!("agitation R={ratio:e} floor={floor:e}"),
        profile: format!("{{ agitation = {{ ratio = {ratio:e}, floor_tc = {floor:e} }} }}"),
        rate_tc: CEILING,
        shear_uniform: false,
    };
    let capped = |mut s: LawSetting, ceiling: f64| {
        s.label.push_str(&format!(" ceiling={ceiling:e}"));
        s.rate_tc = ceiling;
        s
    };
    // The same laws on the isotropic legs only: a faster shear after jamming makes the
    // "for good" of ε_SJ easier to satisfy, so the shears are also run at the reference's
    // rate to tell the packing's history from the shear's own rate.
    let iso_only = |mut s: LawSetting| {
        s.label.push_str(" shear-uniform");
        s.shear_uniform = true;
        s
    };
    v.extend([
        inertial(1e-3, 1e-5),
        inertial(3e-4, 1e-5),
        agitation(1e-2, 1e-5),
        iso_only(agitation(1e-2, 1e-5)),
        iso_only(inertial(1e-3, 1e-5)),
        agitation(1e-3, 1e-5),
        inertial(3e-3, 1e-5),
        inertial(1e-3, 3e-5),
        // The scenes' choice (the law on the cycles, the shears uniform) at a tighter gate and
        // at a lower ceiling: where the fast legs at high pressure lose φ_J.
        iso_only(agitation(1e-3, 1e-5)),
        iso_only(capped(agitation(1e-2, 1e-5), 1e-4)),
    ]);
    v
}

fn measure(s: &LawSetting, seed: u64, store: &Store, log: &EventLog) -> Result<LawRun, String> {
    let summary = run_scene(
        &format!("bench-rate-law ({} seed {seed})", s.label),
        &s.scene(seed),
        store,
        log,
    )?;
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
    let series = read(
        &key(&StageId::overcompress(seed, PHI_MAX).to_string())?,
        "series",
    )?;
    let phi = series.get_f64("phi").map_err(e)?;
    let top = (0..phi.len())
        .max_by(|&a, &b| phi[a].total_cmp(&phi[b]))
        .ok_or("empty series")?;
    let mut note = String::new();
    let mut eps_sj = Vec::new();
    for phi in SHEAR_PHI {
        let sj = read(
            &key(&StageId::analyse_shear(seed, PHI_MAX, phi).to_string())?,
            "summary",
        )?;
        if sj.get_bool("jammed_initially").map_err(e)?[0] {
            note.push_str(&format!("jammed at φ = {phi} before the shear; "));
            eps_sj.push(0.0);
        } else {
            eps_sj.push(sj.get_f64("eps_sj_cstar").map_err(e)?[0]);
        }
    }
    let ev = read_all(store, &mut |_| {});
    let (mut secs, mut iso, mut shear) = (0.0, 0.0, 0.0);
    for r in &summary.results {
        if r.kind == "prepare" {
            continue; // the same prepared packing for every setting
        }
        if let Some(f) = ev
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
    Ok(LawRun {
        knob: "rate-law",
        setting: s.label.clone(),
        seed,
        particle_steps: iso + shear,
        particle_steps_iso: iso,
        particle_steps_shear: shear,
        seconds: secs,
        phi_j: at(1),
        phi_j_last: at(CYCLES),
        p_max: series.get_f64("p").map_err(e)?[top],
        c_star_max: series.get_f64("c_star").map_err(e)?[top],
        eps_sj,
        note: note.trim().to_string(),
    })
}

/// The settings named by `labels`, in that order, and the reference after them when it is
/// not named (every Δ is against it); all settings when `labels` is empty.
pub fn select(labels: &[String]) -> Result<Vec<LawSetting>, String> {
    select_labelled(settings(), labels, "rate-law", |s| &s.label)
}

/// `labels` picked out of `all` (the reference, `all[0]`, added at the end when not named),
/// refusing an unknown or repeated label with the list of known ones: the one `--setting`
/// rule of the rate-law and protocol benches.
pub(super) fn select_labelled<T: Clone>(
    all: Vec<T>,
    labels: &[String],
    what: &str,
    label: fn(&T) -> &String,
) -> Result<Vec<T>, String> {
    if labels.is_empty() {
        return Ok(all);
    }
    let mut v: Vec<T> = Vec::new();
    for l in labels {
        match all.iter().find(|s| label(s) == l) {
            Some(s) if !v.iter().any(|x| label(x) == l) => v.push(s.clone()),
            Some(_) => return Err(format!("--setting '{l}' is given twice")),
            None => {
                let known: Vec<String> = all.iter().map(|s| format!("'{}'", label(s))).collect();
                return Err(format!(
                    "--setting '{l}': no such {what} setting; the settings are {}",
                    known.join(", ")
                ));
            }
        }
    }
    if !v.iter().any(|x| is_reference(label(x))) {
        v.push(all[0].clone());
    }
    Ok(v)
}

/// Runs each setting for seeds 1..=seeds (all seeds of one setting before the next).
pub fn sweep(
    store: &Store,
    settings: &[LawSetting],
    seeds: u64,
    progress: &mut dyn FnMut(&LawRun),
) -> Result<Vec<LawRun>, String> {
    let log = EventLog::create(store).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for s in settings {
        for seed in 1..=seeds {
            let r = measure(s, seed, store, &log)?;
            progress(&r);
            out.push(r);
        }
    }
    Ok(out)
}

/// One panel of a bench's error against cost: each (setting, particle-steps, error) a
/// marker, the error on fixed decades (a log axis over less than one shows no labels; a
/// value outside is drawn at the nearest edge), the tolerance, the reference's cost and the
/// target fraction of it as guides. The rate-law and protocol figures share it.
pub(super) fn cost_panel(
    name: &str,
    y: &str,
    (lo, hi): (f64, f64),
    tol: (f64, &str),
    points: Vec<(String, f64, f64)>,
    reference: Option<(&str, f64)>,
) -> Panel {
    let mut p = Panel::new(name, "particle-steps per seed (seed mean)", y)
        .log_x()
        .log_y();
    p.y_range = Some((lo, hi));
    for (k, (label, steps, v)) in points.into_iter().enumerate() {
        p.push(
            Series::new(
                &label,
                vec![(steps, v.clamp(lo, hi))],
                // A new marker every four settings: no two share colour and marker.
                [Mark::Circle, Mark::Square, Mark::Triangle, Mark::Cross][(k / 4) % 4],
                k,
            )
            .size(5),
        );
    }
    p.guide(Guide::H {
        y: tol.0,
        label: tol.1.into(),
    });
    if let Some((label, steps)) = reference {
        p.guide(Guide::V {
            x: steps,
            label: format!("{label} (reference)"),
        });
        p.guide(Guide::V {
            x: steps * TARGET_COST,
            label: format!("target {TARGET_COST} of its cost"),
        });
    }
    p
}

/// Per setting, seed means: |Δφ_J| (first, last) and the worst |Δε_SJ| in units of the
/// reference's seed spread, against particle-steps; the tolerances and the target cost as
/// guides.
pub fn figure(s: &[LawSummary]) -> Figure {
    let reference = s.iter().find(|x| is_reference(&x.setting));
    // Fixed decades (a log axis over less than one shows no labels); a difference outside
    // is drawn at the nearest edge.
    let points = |f: &dyn Fn(&LawSummary) -> f64| -> Vec<(String, f64, f64)> {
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
                 f: &dyn Fn(&LawSummary) -> f64| {
        cost_panel(name, y, range, tol, points(f), reference)
    };
    let tol = format!("tolerance {TOL_PHI_J:e}");
    Figure {
        id: "accuracy-rate-law".into(),
        title: "State-controlled rate laws against a uniform slow rate".into(),
        caption: protocol(),
        panels: vec![
            panel(
                "|Δφ_J| first cycle",
                "|Δφ_J|",
                (1e-5, 1e-2),
                (TOL_PHI_J, &tol),
                &|x| x.d_phi_j,
            ),
            panel(
                &format!("|Δφ_J| cycle {CYCLES}"),
                "|Δφ_J|",
                (1e-5, 1e-2),
                (TOL_PHI_J, &tol),
                &|x| x.d_phi_j_last,
            ),
            panel(
                "|Δε_SJ| (worst state)",
                "|Δε_SJ| / reference seed sd",
                (1e-2, 10.0),
                (1.0, "tolerance: one seed sd"),
                &|x| x.d_eps_sj_sd.iter().copied().fold(0.0, f64::max),
            ),
        ],
        cols: 3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::plan::Plan;
    use crate::pipeline::table::Table;
    use std::path::Path;

    fn run(setting: &str, seed: u64, phi_j: f64, eps: f64, steps: f64) -> LawRun {
        LawRun {
            knob: "rate-law",
            setting: setting.into(),
            seed,
            particle_steps: steps,
            particle_steps_iso: steps,
            particle_steps_shear: 0.0,
            seconds: 1.0,
            phi_j,
            phi_j_last: phi_j + 1e-3,
            p_max: 0.1,
            c_star_max: 9.0,
            eps_sj: vec![eps, eps],
            note: String::new(),
        }
    }

    #[test]
    fn every_setting_parses_as_a_scene_and_the_reference_comes_first() {
        let v = settings();
        assert!(v[0].is_reference() && v.iter().skip(1).all(|s| !s.is_reference()));
        for s in &v {
            let p = Plan::parse(Path::new("x.toml"), &s.scene(1), &crate::stages::Stages);
            assert!(p.is_ok(), "{}: {}", s.label, p.err().unwrap());
        }
        // One prepared packing per seed for every setting.
        let prep = |s: &LawSetting| {
            let p = Plan::parse(Path::new("x.toml"), &s.scene(2), &crate::stages::Stages).unwrap();
            p.get("prepare@s2").unwrap().params.clone()
        };
        assert!(v.iter().all(|s| prep(s) == prep(&v[0])));
    }

    #[test]
    fn a_setting_passes_only_within_both_tolerances() {
        let r = settings()[0].label.clone();
        let a = settings()[1].label.clone();
        let b = settings()[2].label.clone();
        let runs = vec![
            run(&r, 1, 0.6640, 0.20, 100.0),
            run(&r, 2, 0.6650, 0.30, 100.0),
            run(&a, 1, 0.6642, 0.22, 20.0),
            run(&a, 2, 0.6651, 0.31, 20.0),
            run(&b, 1, 0.6660, 0.25, 10.0),
            run(&b, 2, 0.6660, 0.25, 10.0),
        ];
        let s = summarise(&runs);
        assert_eq!(s.len(), 3);
        assert!(!s[0].passes && s[0].verdict == "reference");
        assert!(s[1].passes, "{}", s[1].verdict);
        assert!((s[1].cost_ratio - 0.2).abs() < 1e-12);
        assert!(
            !s[2].passes && s[2].verdict.contains("φ_J first"),
            "{}",
            s[2].verdict
        );
        assert_eq!(cheapest(&s).unwrap().setting, a);
        // Paired by seed: +2e-4 and +1e-4.
        let (m, se) = s[1].paired_phi_j;
        assert!(
            (m - 1.5e-4).abs() < 1e-12 && (se - 5e-5).abs() < 1e-12,
            "{m} {se}"
        );
        // ε_SJ off by 0.015, in units of the reference's seed sd √0.005.
        assert!((s[1].d_eps_sj_sd[0] - 0.015 / 0.005f64.sqrt()).abs() < 1e-9);
        assert!((s[1].cost_ratio_iso - 0.2).abs() < 1e-12 && s[1].cost_ratio_shear.is_nan());
        // The Parquet table reads back to the same runs, and so to the same summary.
        let bytes = table(&runs).to_parquet().unwrap();
        let back = runs_from_table(&Table::from_parquet(&bytes).unwrap()).unwrap();
        let again = summarise(&back);
        assert_eq!(again.len(), 3);
        assert_eq!(again[1].verdict, s[1].verdict);
        assert_eq!(again[2].d_phi_j, s[2].d_phi_j);
        let (head, rows) = summary_rows(&again);
        assert!(rows.iter().all(|r| r.len() == head.len()));
        assert_eq!(rows[1][3], "0.20");
        assert!(rows[2].last().unwrap().contains("φ_J first off by"));
    }

    #[test]
    fn a_selection_keeps_its_order_adds_the_reference_and_names_unknown_labels() {
        let all = settings();
        let pick = |i: usize| all[i].label.clone();
        let v = select(&[pick(3), pick(1)]).unwrap();
        let labels: Vec<&str> = v.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, [&pick(3), &pick(1), &pick(0)]);
        assert_eq!(select(&[pick(0), pick(2)]).unwrap().len(), 2);
        assert_eq!(select(&[]).unwrap(), all);
        let e = select(&["agitation R=5".into()]).unwrap_err();
        assert!(e.contains("'agitation R=5'") && e.contains(&pick(2)), "{e}");
        assert!(select(&[pick(1), pick(1)]).unwrap_err().contains("twice"));
    }
}
